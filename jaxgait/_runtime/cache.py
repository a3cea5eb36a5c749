"""Opt-in persistent compilation cache: `enable_compilation_cache()`.

jaxgait's programs take seconds to compile (tens of seconds for a batched search, and
much longer on a busy machine), and JAX compiles them again in every new process.
JAX can keep compiled programs on disk and read them back in later processes; this
module turns that on with jaxgait's defaults. Entries are keyed by the program, the
jax/jaxlib version, the XLA flags and the machine, so an edited function or an upgrade
never reads a stale entry: it compiles again and adds a new one.

While it is on, jaxgait also keeps the traced programs of its entry points in the
folder's `traces/` (jaxgait/_runtime/trace_cache.py), so that a later process skips tracing and
lowering them as well; an edit of any jaxgait source file or an upgrade starts new ones.

The cache is trusted code: anyone who can write to its folder can make your process
run their programs (JAX's warning). Keep it in a folder only you can write to.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
from jax.experimental.compilation_cache import compilation_cache as _jax_cache

DEFAULT_DIR = "~/.cache/jaxgait/xla"
ENV_VAR = "JAXGAIT_CACHE"
# Store every program, however quick its compilation: the first evaluation of a gait
# also compiles ~30 small helper programs, each quick alone but together a noticeable part
# of a first call, and reading one back is far cheaper than compiling it
# (docs/benchmarks.md, "Time to first result").
MIN_COMPILE_TIME_S = 0.0


def default_cache_dir() -> Path:
    """`$JAXGAIT_CACHE` if set (and not empty), else ~/.cache/jaxgait/xla."""
    return Path(os.environ.get(ENV_VAR) or DEFAULT_DIR).expanduser()


def enable_compilation_cache(
    path: str | os.PathLike | None = None, min_compile_time_s: float = MIN_COMPILE_TIME_S
) -> Path:
    """Keep compiled XLA programs in `path` so that later processes skip compiling them.

    path: the cache folder (created if missing); None: `$JAXGAIT_CACHE`, else
    ~/.cache/jaxgait/xla. min_compile_time_s [s]: programs that compiled faster than
    this are not stored. Sets JAX's `jax_compilation_cache_dir` and
    `jax_persistent_cache_min_compile_time_secs` for this process; call it once, before
    the first computation you want cached (programs compiled earlier are not written).
    Calling it again with another folder switches to that folder. jaxgait's traced
    programs are kept in its `traces/` subfolder (JAXGAIT_TRACE_CACHE=0: not kept).
    Returns the folder.
    """
    if isinstance(min_compile_time_s, bool) or not isinstance(min_compile_time_s, int | float):
        raise ValueError(f"min_compile_time_s must be a number >= 0, got {min_compile_time_s!r}")
    if not min_compile_time_s >= 0:
        raise ValueError(f"min_compile_time_s must be a number >= 0, got {min_compile_time_s!r}")
    folder = Path(path).expanduser() if path is not None else default_cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    folder = folder.resolve()
    if jax.config.jax_compilation_cache_dir not in (None, str(folder)):
        # NOTE: JAX opens its cache once, on the first compilation after a folder is
        # set; a folder set later is read only after the open cache is dropped.
        _jax_cache.reset_cache()
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    return folder
