"""Test configuration: float64 everywhere (jaxgait also enables it on import), and one
persistent XLA compilation cache for the whole test session.

The cache folder (`.pytest_cache/jax-xla` in the repository, git-ignored; or
$JAXGAIT_TEST_CACHE) is shared by the xdist workers and by every subprocess a test
starts: `JAX_COMPILATION_CACHE_DIR` is inherited by any Python that imports jax, and
`JAXGAIT_CACHE` by the command line (`enable_compilation_cache`), unless a test sets its
own. On a fresh clone it starts empty, so a program is compiled once per session instead
of once per process that needs it; later sessions reuse it (its entries are keyed by the
program, the jax version and the machine, so an edit never reads a stale entry).

The session compiles with XLA's classic CPU emitters (`--xla_cpu_use_fusion_emitters=false`
in XLA_FLAGS, set here before jax starts and inherited by the subprocesses), the option
`one_gait_jit` gives one gait's programs in jaxgait (jaxgait/_runtime/jit.py): the suite's
programs compile faster and its batches are small (benchmarks/NOTES.md §30). The
cache's keys hold XLA_FLAGS, so these entries are never read by a run with XLA's
defaults. The test that compares the two settings asks for the defaults per
program. JAXGAIT_TEST_XLA_DEFAULTS=1 runs the session on XLA's defaults.
"""

import os
from pathlib import Path

CLASSIC = "--xla_cpu_use_fusion_emitters=false"
_flags = os.environ.get("XLA_FLAGS", "")
if os.environ.get("JAXGAIT_TEST_XLA_DEFAULTS", "0") in ("0", "") and CLASSIC not in _flags:
    os.environ["XLA_FLAGS"] = (_flags + " " + CLASSIC).strip()

import jax  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CACHE = Path(os.environ.get("JAXGAIT_TEST_CACHE") or ROOT / ".pytest_cache" / "jax-xla")
MIN_COMPILE_S = 0.5  # cache programs that took longer than this to compile

CACHE.mkdir(parents=True, exist_ok=True)
os.environ["JAXGAIT_CACHE"] = str(CACHE)
os.environ["JAX_COMPILATION_CACHE_DIR"] = str(CACHE)
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(MIN_COMPILE_S)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", str(CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)


def pytest_configure(config):
    # Two processes may write and read one entry at once (the cache writes its files in
    # place): a torn read is reported as a warning and the program compiled again.
    for what in ("reading", "writing"):
        config.addinivalue_line(
            "filterwarnings", f"ignore:Error {what} persistent compilation cache entry"
        )


# Profiling aid: JAXGAIT_COMPILE_LOG=<folder> writes, per test process, one line per
# trace / lowering / XLA compile (test, stage, program, seconds) to <folder>/<pid>.tsv.
_LOG = os.environ.get("JAXGAIT_COMPILE_LOG")
_NODE = ["(collection)"]
if _LOG:
    import jax.monitoring

    Path(_LOG).mkdir(parents=True, exist_ok=True)
    _FILE = open(Path(_LOG) / f"{os.getpid()}.tsv", "a", buffering=1)  # noqa: SIM115

    def _record(event, duration, **kw):
        if event.startswith("/jax/core/compile/"):
            stage = event.rsplit("/", 1)[1].removesuffix("_duration")
            _FILE.write(f"{_NODE[0]}\t{stage}\t{kw.get('fun_name', '?')}\t{duration:.3f}\n")

    jax.monitoring.register_event_duration_secs_listener(_record)

    @pytest.hookimpl(tryfirst=True)
    def pytest_runtest_setup(item):
        _NODE[0] = item.nodeid
