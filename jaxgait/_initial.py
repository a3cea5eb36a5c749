"""Starting gaits for searches: `initial_params(robot, speed)`.

A small stored table (`_initial_table.INITIAL_TABLE`, one p every 0.05 m/s from 0.2 to
1.4 m/s), interpolated linearly in speed. Each entry was found by
`sweeps/make_initial_table.py`: a feasibility search (L-BFGS-B on JAX gradients of the
squared constraint shortfalls, with a margin inside every constraint, for CK and RK
together, in a box of normal walking starts: hip high, trunk near upright), then an
SLSQP descent of the criterion keeping the margin. Every speed in [0.2, 1.4] m/s
(tested on a 0.025 m/s grid) gives a gait feasible under both constraint sets for the
HYDROID with CK and RK (r1 = r2 = 0.05) knees; outside that range the nearest entry
is returned, with an `ExtrapolationWarning`, and feasibility is not promised, nor for
other robots.
"""

from __future__ import annotations

import warnings

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._checks import as_real, fmt, is_traced
from ._initial_table import INITIAL_TABLE
from ._robot import Robot

_SPEEDS = np.array(sorted(INITIAL_TABLE))
_PARAMS = np.array([INITIAL_TABLE[v] for v in _SPEEDS])
SPEED_RANGE = (float(_SPEEDS[0]), float(_SPEEDS[-1]))  # m/s, the stored table's range


class ExtrapolationWarning(UserWarning):
    """A starting gait was asked for outside the stored table's speeds (0.2-1.4 m/s): the
    nearest entry is used, and it may be far from feasible at that speed."""


def _check_speed(speed) -> None:
    """ValueError for a concrete speed <= 0 or not finite; ExtrapolationWarning outside
    the table. Tracers pass unchecked (no numbers yet)."""
    if is_traced(speed):
        return
    v = as_real("speed", speed)
    if not np.all(np.isfinite(v)) or not np.all(v > 0):
        raise ValueError(f"speed must be a finite number > 0 m/s, got {fmt(v)}")
    lo, hi = SPEED_RANGE
    outside = (v < lo - 1e-9) | (v > hi + 1e-9)
    if np.any(outside):
        out = v if v.ndim == 0 else v[outside]
        nearest = np.where(out < lo, lo, hi)
        warnings.warn(
            f"speed {fmt(out)} m/s is outside the stored starting gaits' range "
            f"{lo:g}-{hi:g} m/s: starting from the nearest entry ({fmt(nearest)} m/s), "
            "which may be far from feasible",
            ExtrapolationWarning,
            stacklevel=3,
        )


def initial_params(robot: Robot | None, speed) -> Float[Array, "16"]:
    """A feasible starting p (16,) for `robot` at `speed` [m/s] (jit- and vmap-able).

    speed: a number or an array (then p has its shape + (16,)). A concrete speed <= 0 or
    not finite raises a ValueError; one outside 0.2-1.4 m/s warns (ExtrapolationWarning)
    and gets the nearest table entry. `robot` is unused (one table serves CK and RK).
    """
    del robot  # one table serves CK and RK (see the module doc)
    _check_speed(speed)
    v = jnp.clip(jnp.asarray(speed, dtype=float), _SPEEDS[0], _SPEEDS[-1])
    cols = [jnp.interp(v, jnp.asarray(_SPEEDS), jnp.asarray(_PARAMS[:, j])) for j in range(16)]
    return jnp.stack(cols, axis=-1)
