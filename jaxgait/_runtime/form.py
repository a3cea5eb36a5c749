"""Which form of the per-sample dynamics a program is traced in.

The model has two forms of one computation (docs/dynamics.md): arrays (`_model/kinematics`,
`_model/dynamics`: small programs, quick to compile) and scalars (`_model/ssp_kernel`: a loop body
XLA's CPU backend fuses into one kernel per sample, several times faster over a batch).
A program that evaluates one gait is traced in array form (`one_gait_jit`,
`one_gait_program`, `array_jit` in `_runtime/jit.py` trace under `traced_in_array_form`;
`one_gait_or_batch` picks among them); everything else, what a `jax.vmap` batches and
the search's loops, in scalar form.
Both give the same numbers to rounding (tests/test_ssp_kernel.py).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools

_ARRAY = contextvars.ContextVar("jaxgait_array_form", default=False)


def array_form() -> bool:
    """True while a program is traced in array form."""
    return _ARRAY.get()


@contextlib.contextmanager
def array_form_tracing(on: bool = True):
    """Trace what runs inside in array form (`on`) or in scalar form."""
    token = _ARRAY.set(on)
    try:
        yield
    finally:
        _ARRAY.reset(token)


def traced_in_array_form(fn):
    """`fn` whose body is traced in array form (for `jax.jit(traced_in_array_form(fn))`)."""

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with array_form_tracing():
            return fn(*args, **kwargs)

    return wrapped
