"""Worker processes for the exact stage, one per CPU core, each pinned to its core with
XLA on one thread.

A solve is a chain of small compiled calls (SLSQP asks for one value and Jacobian at a
time), which XLA's thread pool does not speed up: two such processes side by side, each
pinned to a core, solve 2.3x faster than one process with both cores (benchmarks/NOTES.md
§28). The workers are started with the "spawn" method (a fork of a process that holds
XLA's threads is unsafe), read the same persistent compilation cache as this process, and
die with it (Linux: `PR_SET_PDEATHSIG`), so an interrupted study leaves none behind.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

from .errors import StudyError

# XLA on one thread in each worker (read when the worker's XLA client starts)
ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
_PR_SET_PDEATHSIG = 1


def usable_cores() -> list[int]:
    """The CPU cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def _start_worker(cores, parent: int, cache_dir: str | None, min_compile_s: float) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent answers an interrupt
    try:  # killed when the parent dies, however it dies (Linux only)
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl
        os._exit(1)
    core = cores.get()
    if core is not None and hasattr(os, "sched_setaffinity"):
        _pin(core)
    import jax

    if cache_dir:
        jax.config.update("jax_compilation_cache_dir", cache_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", min_compile_s)


def _pin(core: int) -> None:
    """Every thread of this process onto `core`: XLA's threads, started when jaxgait was
    imported (before this), as well as this one (threads started later inherit it)."""
    try:
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    for t in threads:
        try:
            os.sched_setaffinity(t, {core})
        except OSError:  # a thread that has ended since
            pass


class Workers:
    """A context manager holding `n` worker processes (n = 0: none; `run` and
    `map_unordered` are then not to be called)."""

    def __init__(self, n: int):
        self.n = int(n)
        self._pool: ProcessPoolExecutor | None = None
        self._flags: str | None = None

    def __enter__(self) -> Workers:
        if not self.n:
            return self
        import jax

        ctx = multiprocessing.get_context("spawn")
        # multiprocessing's resource tracker (a process of its own, started by the first
        # queue below with this process's warning options) removes the queues'
        # semaphores when a study is interrupted (os._exit) and would warn about each:
        # the interrupt says one line
        quiet = "ignore::UserWarning:multiprocessing.resource_tracker"
        sys.warnoptions.append(quiet)
        try:
            cores = ctx.Queue()
        finally:
            sys.warnoptions.remove(quiet)
        allowed = usable_cores()
        for k in range(self.n):  # one core each while there are enough of them
            cores.put(allowed[k] if self.n <= len(allowed) else None)
        # the workers are spawned on demand while the pool is used: the variable stays
        # set for them until __exit__ (this process's XLA client has started already)
        self._flags = os.environ.get("XLA_FLAGS")
        os.environ["XLA_FLAGS"] = f"{self._flags} {ONE_THREAD}" if self._flags else ONE_THREAD
        cache = jax.config.jax_compilation_cache_dir
        min_s = float(jax.config.jax_persistent_cache_min_compile_time_secs)
        self._pool = ProcessPoolExecutor(self.n, mp_context=ctx, initializer=_start_worker,
                                         initargs=(cores, os.getpid(), cache, min_s))  # fmt: skip
        return self

    def __exit__(self, kind, value, tb) -> None:
        if self._pool is None:
            return
        # after an error the running solves are not waited for: the workers die with
        # this process
        self._pool.shutdown(wait=kind is None, cancel_futures=True)
        self._pool = None
        if self._flags is None:
            os.environ.pop("XLA_FLAGS", None)
        else:
            os.environ["XLA_FLAGS"] = self._flags

    def run(self, fn, *args):
        """fn(*args) in a worker, waited for."""
        try:
            return self._pool.submit(fn, *args).result()
        except BrokenProcessPool:
            raise StudyError(_BROKEN) from None

    def map_unordered(self, fn, jobs, first=()):
        """fn(*job) for every job, on the workers: yields (index of the job, result) in
        the order they finish. `first`: (function, args) pairs queued before the jobs,
        whose results are dropped (their errors are raised)."""
        futures = {self._pool.submit(g, *args): None for g, args in first}
        futures.update({self._pool.submit(fn, *job): k for k, job in enumerate(jobs)})
        try:
            for fut in as_completed(futures):
                out = fut.result()
                if futures[fut] is not None:
                    yield futures[fut], out
        except BrokenProcessPool:
            raise StudyError(_BROKEN) from None


_BROKEN = ("a worker process of the exact stage died (out of memory?); run the study "
           "again to resume it, with search.exact_workers = 1 to solve in one process")  # fmt: skip
