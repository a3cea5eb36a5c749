"""What `import jaxgait` reads from the environment, before JAX is imported.

JAXGAIT_X64 (default on): float64 mode. JAXGAIT_XLA_FLAGS (default on): append
``--xla_cpu_prefer_vector_width=512`` to XLA_FLAGS unless a width is set there
(benchmarks/NOTES.md, change 11). "0", "false", "no" turn either off.
"""

import os

FALSE = ("0", "false", "False", "no")


def _on(name: str) -> bool:
    return os.environ.get(name, "1") not in FALSE


X64 = _on("JAXGAIT_X64")
if _on("JAXGAIT_XLA_FLAGS"):
    _flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_prefer_vector_width" not in _flags:
        os.environ["XLA_FLAGS"] = (_flags + " --xla_cpu_prefer_vector_width=512").strip()

# JAXGAIT_ONE_GAIT_OPTIONS (default on): the programs that evaluate one gait at a time
# (the exact stage's values and Jacobians, a single `evaluate`, `check_feasible`, the
# derivative programs) are compiled without XLA's CPU fusion emitters (`one_gait_jit`).
ONE_GAIT_OPTIONS = _on("JAXGAIT_ONE_GAIT_OPTIONS")
