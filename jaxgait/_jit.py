"""`one_gait_jit`: `jax.jit` with the XLA options of the programs that evaluate one gait.

A gait's dynamics is thousands of scalar operations inside a loop over its samples. On
the CPU, XLA's fusion emitters (its default code generator) turn them into many small
kernels that take long to compile; its classic emitters compile the same program in
less time (1.3x for a first exact solve, up to 2.5x for one program alone, in
benchmarks/NOTES.md §29), and a solve's later calls run no slower. For a batch of gaits
(the search's 1,024 lanes) the fusion emitters' vector code runs 1.7-2x as fast, so the
batched programs keep XLA's defaults. benchmarks/bench_compile.py measures both ways
side by side. The option is one of XLA's CPU settings (not measured on a GPU here).
JAXGAIT_ONE_GAIT_OPTIONS=0 turns it off.
"""

from __future__ import annotations

import jax

from ._env import ONE_GAIT_OPTIONS
from ._form import traced_in_array_form
from ._trace_cache import trace_cached

OPTIONS = {"xla_cpu_use_fusion_emitters": False} if ONE_GAIT_OPTIONS else None


def one_gait_jit(fn=None, **kwargs):
    """`jax.jit(fn, **kwargs)` compiled with `OPTIONS` (usable as a decorator)."""
    if fn is None:
        return lambda f: one_gait_jit(f, **kwargs)
    return jax.jit(traced_in_array_form(fn), compiler_options=OPTIONS, **kwargs)


def one_gait_program(fn, *, name: str, static_argnames=()):
    """`one_gait_jit(fn, static_argnames=...)` whose traced programs are kept on disk
    beside the compilation cache (jaxgait/_trace_cache.py); `name` names them."""
    return trace_cached(traced_in_array_form(fn), name=name, static_argnames=static_argnames,
                        compiler_options=OPTIONS)  # fmt: skip


def one_gait_or_batch(one, batch, *args):
    """`one` (compiled by `one_gait_jit`) when every array leaf of `args` is concrete,
    `batch` (XLA's defaults) when one is traced: under `jax.vmap` the call becomes a
    batched program, under the caller's `jax.jit` it is inlined into theirs."""
    traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(args))
    return batch if traced else one
