"""How jaxgait's programs are compiled and run: float64 and XLA flags (`env`, imported
first, before JAX starts its backend), the one-gait and batched jit wrappers (`jit`,
`form`, `fusion`), the traced-program and compilation caches (`trace_cache`, `cache`),
sharding a batch over devices (`sharding`) and input checks (`checks`). No model here."""

from . import env as env  # first: it sets XLA_FLAGS before JAX starts its backend

# isort: split
from .cache import enable_compilation_cache as enable_compilation_cache
from .sharding import batch_mesh as batch_mesh
from .sharding import gather_batch as gather_batch
from .sharding import shard_batch as shard_batch
