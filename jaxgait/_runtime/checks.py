"""Input checks shared by the public functions.

A concrete input (a number, a NumPy or JAX array) is checked in plain Python and a bad
one raises a ValueError naming the argument and its value. A traced one (under `jit`,
`vmap`, `grad`) carries no numbers yet and passes through unchecked, as in `evaluate`:
inside traced code the numerics are made safe instead (NaN in, NaN out, never a crash).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def is_traced(x) -> bool:
    """True for a JAX tracer (a value under jit, vmap or grad)."""
    return isinstance(x, jax.core.Tracer)


def fmt(value) -> str:
    """A short rendering of a number or an array for an error message."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        return f"{arr.item():g}" if np.issubdtype(arr.dtype, np.number) else repr(arr.item())
    return np.array2string(arr, precision=6, threshold=20)


def as_real(name: str, x) -> np.ndarray:
    """`x` as a float NumPy array, or a ValueError naming `name`."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a real number or array, got {x!r}") from e
    return arr


def check_finite(**inputs) -> None:
    """Raise a ValueError for the first concrete input that is not all finite.

    `check_finite(q=q, dq=dq)` -> "dq must be finite, got [0 nan ...]". Tracers are skipped.
    """
    for name, x in inputs.items():
        if is_traced(x):
            continue
        arr = as_real(name, x)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got {fmt(arr)}")


def args_axes(args: tuple, args_in_axes, B: int) -> tuple:
    """Each argument's vmap axis (0 or None) from `args_in_axes` (one for all, or a tuple
    of one per argument), checked: ValueError naming the argument whose batched leaf has
    no leading axis of length B (jg.nelder_mead)."""
    multi = isinstance(args_in_axes, tuple)
    in_axes = args_in_axes if multi else (args_in_axes,) * len(args)
    if len(in_axes) != len(args) or any(a not in (0, None) for a in in_axes):
        raise ValueError(
            f"args_in_axes must be 0, None or a tuple of {len(args)} entries each 0 or None, "
            f"got {args_in_axes!r}"
        )
    for i, (a, ax) in enumerate(zip(args, in_axes, strict=True)):
        if ax == 0:
            for leaf in jax.tree_util.tree_leaves(a):
                shape = jnp.shape(leaf)
                if len(shape) == 0 or shape[0] != B:
                    raise ValueError(
                        f"args[{i}] is batched (args_in_axes=0) but has a leaf of shape "
                        f"{shape}; expected leading axis B = {B}"
                    )
    return in_axes


def check_tol(name: str, value) -> jax.Array:
    """A non-negative scalar tolerance as a float array (ValueError naming `name` for a
    negative, NaN or non-scalar concrete value; traced values pass)."""
    if not isinstance(value, jax.core.Tracer):
        v = np.asarray(value, dtype=float)
        if v.shape != () or not (v >= 0):  # also rejects NaN
            raise ValueError(f"{name} must be a non-negative scalar, got {value!r}")
    return jnp.asarray(value, dtype=jnp.result_type(float))
