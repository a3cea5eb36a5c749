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
from jax._src.interpreters import batching

from .env import ONE_GAIT_OPTIONS
from .form import traced_in_array_form
from .trace_cache import trace_cached

OPTIONS = {"xla_cpu_use_fusion_emitters": False} if ONE_GAIT_OPTIONS else None


def one_gait_jit(fn=None, **kwargs):
    """`jax.jit(fn, **kwargs)` compiled with `OPTIONS` (usable as a decorator)."""
    if fn is None:
        return lambda f: one_gait_jit(f, **kwargs)
    return jax.jit(traced_in_array_form(fn), compiler_options=OPTIONS, **kwargs)


def one_gait_program(fn, *, name: str, static_argnames=()):
    """`one_gait_jit(fn, static_argnames=...)` whose traced programs are kept on disk
    beside the compilation cache (jaxgait/_runtime/trace_cache.py); `name` names them."""
    return trace_cached(traced_in_array_form(fn), name=name, static_argnames=static_argnames,
                        compiler_options=OPTIONS)  # fmt: skip


# A batch entry point (`evaluate_many`, `objective(...).batched`) of at most this many
# gaits compiles the array form with `OPTIONS`: up to this size it compiles in about a
# third of the scalar form's time and runs each call up to about ten times slower, so it
# wins for a shape called a few times (up to about 25 calls), as the study's final check
# and cross-seeding and `optimize`'s scoring call theirs (measured: docs/benchmarks.md,
# "Batches that run a few times"). Larger batches take the scalar form.
SMALL_BATCH = 1024


def batch_programs(fn, *, name: str, static_argnames=(), filter: bool = False):
    """(small, large): `fn`, a function of a batch, kept on disk (`trace_cached`) in array
    form with `OPTIONS` (for at most `SMALL_BATCH` gaits) and in scalar form with XLA's
    defaults (for more)."""
    small = trace_cached(traced_in_array_form(fn), name=f"{name}_array", compiler_options=OPTIONS,
                         static_argnames=static_argnames, filter=filter)  # fmt: skip
    large = trace_cached(fn, name=name, static_argnames=static_argnames, filter=filter)
    return small, large


def _batched(x) -> bool:
    """x is (or a derivative tracer wraps) a value batched by `jax.vmap`."""
    while isinstance(x, jax.core.Tracer):
        if isinstance(x, batching.BatchTracer):
            return True
        x = getattr(x, "primal", None)  # JVPTracer, LinearizeTracer
    return False


def array_jit(fn, **kwargs):
    """`jax.jit` of `fn` traced in array form, with XLA's defaults: one gait's program
    inlined into a caller's traced program (which cannot take `OPTIONS`)."""
    return jax.jit(traced_in_array_form(fn), **kwargs)


def one_gait_or_batch(one, inline, batch, *args):
    """The program for `args`: `one` (`one_gait_program`: array form, `OPTIONS`) when every
    array leaf is concrete; `batch` (scalar form, XLA's defaults), which a batch runs
    several times faster, when a leaf is batched by `jax.vmap`; otherwise `inline`
    (`array_jit`): under the caller's `jax.jit`, `jax.grad` or `jax.make_jaxpr` alone the
    gait is still one. NOTE: a `jax.vmap` applied outside the caller's `jax.jit` is not
    seen (the jit traces one gait first): batch inside the jit (`jax.jit(jax.vmap(...))`)
    to get the scalar form."""
    leaves = jax.tree.leaves(args)
    if any(_batched(x) for x in leaves):
        return batch
    return inline if any(isinstance(x, jax.core.Tracer) for x in leaves) else one
