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
`one_gait_jit` gives one gait's programs in jaxgait (jaxgait/_jit.py): the suite's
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


# Scheduling (`make test`: pytest -n 2 --dist loadgroup --no-loadscope-reorder): every
# file is one xdist group (as --dist loadfile: a module's fixtures and compiled programs
# stay in one process), except the files in SPLIT, whose tests are dealt round-robin
# into that many groups (their tests share nothing costly); the groups are then queued
# longest first (SECONDS: their serial time on 2 busy cores, measured with
# --durations), so that the two workers finish together.
SPLIT: dict[str, int] = {}
# The tests that run the study's pipeline in subprocesses (the search, the final check,
# the report's re-evaluation) on the same settings (n_samples, batch, lanes): one xdist
# group, in this order, so that the first compiles the programs into the session's cache
# and the others read them back (two workers compiling them at once would each pay).
PIPELINE = "study-pipeline"
PIPELINE_TESTS = (
    "tests/test_study.py::test_killed_run_resumes_to_the_same_results",
    "tests/test_cli.py::test_optimize_writes_one_gait_and_says_not_converged",
    "tests/test_install.py::",  # every test of the file (they share a fresh venv)
)
# Files that compile the same programs in-process (tests/helpers.py's derivative
# programs): one xdist group, so that one worker compiles them once.
JOINED = {
    "tests/test_gait.py": "derivatives",
    "tests/test_fast_gradients.py": "derivatives",
    "tests/test_feasibility.py": "derivatives",
}
SECONDS = {  # test_exact / test_evaluate_fast: guesses (new files, not yet measured here)
    "tests/test_evaluate_fast.py": 350, PIPELINE: 300, "tests/test_exact.py": 250,
    "derivatives": 200, "tests/test_nelder_mead.py": 90,
    "tests/test_sharding.py": 70, "tests/test_fast_criterion.py": 60, "tests/test_cma_es.py": 45,
    "tests/test_dynamics.py": 40, "tests/test_doc_examples.py": 35,
    "tests/test_notebooks.py": 30, "tests/test_numpy_reference.py": 30,
    "tests/test_cli.py": 30, "tests/test_robot_kinematics.py": 25, "tests/test_plots.py": 25,
    "tests/test_report.py": 20, "tests/test_cache.py": 10,
}  # fmt: skip


def pytest_collection_modifyitems(config, items):
    # The workers collect too, and they are the ones whose xdist_group marks count; xdist
    # sets their option.dist to "no" and option.loadgroup to True (--dist loadgroup).
    if not getattr(config.option, "loadgroup", False) and (
        getattr(config.option, "dist", "no") != "loadgroup"
    ):  # not distributed by group (or no xdist)
        return
    index, groups = {}, {}
    rank = lambda it: next(  # noqa: E731
        (k for k, t in enumerate(PIPELINE_TESTS) if it.nodeid.startswith(t)), None
    )
    pipeline = sorted((it for it in items if rank(it) is not None), key=rank)  # stable
    if pipeline:
        groups[PIPELINE] = pipeline
        for item in pipeline:
            item.add_marker(pytest.mark.xdist_group(PIPELINE))
    for item in items:
        if rank(item) is not None:
            continue
        path = item.nodeid.split("::")[0]
        i = index[path] = index.get(path, -1) + 1
        name = path if SPLIT.get(path, 1) == 1 else f"{path}[{i % SPLIT[path]}]"
        name = JOINED.get(path, name)
        groups.setdefault(name, []).append(item)
        if not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(name))
    order = sorted(groups, key=lambda g: -SECONDS.get(g, SECONDS.get(g.split("[")[0], 1.0)))
    items[:] = [it for g in order for it in groups[g]]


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
