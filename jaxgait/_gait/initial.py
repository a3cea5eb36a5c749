"""Starting gaits for searches: `initial_params(robot, speed, coulomb, constraints)`.

The stored table (`_initial_table.OPTIMA`) holds the friction study's best gaits, one
per configuration (CK or RK (0.05, 0.05) knees, Coulomb friction on or off, "paper" or
"physical" constraints) and speed (0.2 to 1.4 m/s every 0.1 m/s), written by
`sweeps/make_initial_table.py` from the study's gaits.json (`SOURCE` says which entries
are converged optima and which only the best feasible gaits found). At a stored speed
the entry is returned as it is, feasible for its configuration (tested on the
2,001-sample check). Between the stored speeds the nearest entry is moved to the speed
at constant step length (period T v_s / v): optima of neighbouring speeds lie in
different basins, so a linear blend of two is mostly infeasible, while a moved gait was
feasible at about 70 % of the speeds of a 0.025 m/s grid — a start for a search, not a
promise. Outside 0.2-1.4 m/s the nearest entry itself is returned, with an
`ExtrapolationWarning`. Robots other than the HYDROID get the entry of the nearer knee
type (CK when r1 + r2 = 0, else RK).
"""

from __future__ import annotations

import warnings

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._model.robot import Robot
from .._runtime.checks import as_real, fmt, is_traced
from .initial_table import OPTIMA


def table_arrays(table: dict) -> tuple[dict, dict]:
    """({config: sorted speeds}, {config: their gaits (k, 16)}) of a table of the form of
    `_initial_table.OPTIMA` ({config: {speed: p}})."""
    speeds = {k: np.array(sorted(table[k])) for k in table}
    return speeds, {k: np.array([table[k][v] for v in speeds[k]]) for k in table}


_SPEEDS, _PARAMS = table_arrays(OPTIMA)


#: The stored configurations: (knee, coulomb, constraints).
INITIAL_CONFIGS = tuple(sorted(OPTIMA))
INITIAL_SPEED_RANGE = (
    float(max(s[0] for s in _SPEEDS.values())),
    float(min(s[-1] for s in _SPEEDS.values())),
)  # m/s, the range every stored configuration covers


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
    lo, hi = INITIAL_SPEED_RANGE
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


def _interp(speeds, params, v):
    """The entry at the stored speed nearest v, moved to v at constant step length
    (period T v_s / v): optima of neighbouring speeds lie in different basins, so a
    linear blend of two of them is mostly infeasible, while one moved gait stays close
    to its own basin. speeds (k,), params (k, 16): one configuration's entries."""
    sp = jnp.asarray(speeds)
    i = jnp.argmin(jnp.abs(jnp.expand_dims(v, -1) - sp), axis=-1)
    p = jnp.asarray(params)[i]
    vs = sp[i]
    # outside the table the nearest entry itself (ExtrapolationWarning says so)
    return p.at[..., 15].multiply(vs / jnp.clip(v, speeds[0], speeds[-1]))


def initial_params(
    robot: Robot | None, speed, coulomb: bool = True, constraints: str = "physical"
) -> Float[Array, "16"]:
    """The stored starting gait p (16,) for `robot` at `speed` [m/s]: the friction
    study's best gait of the same configuration at the nearest stored speed, moved to
    `speed` (module doc; jit- and vmap-able in speed and robot).

    robot: a Robot (CK when r1 + r2 = 0, else RK; traced robots choose per element) or
    None (CK). coulomb, constraints: which stored optimum (Python values). speed: a number
    or an array (then p has its shape + (16,)). A concrete speed <= 0 or not finite raises
    a ValueError; one outside the table warns (ExtrapolationWarning) and gets the nearest
    entry.
    """
    if constraints not in ("paper", "physical"):
        raise ValueError(f"constraints must be 'paper' or 'physical', got {constraints!r}")
    if not isinstance(coulomb, bool | np.bool_):
        raise ValueError(f"coulomb must be True or False, got {coulomb!r}")
    _check_speed(speed)
    return from_table(_SPEEDS, _PARAMS, robot, speed, coulomb, constraints)


def from_table(speeds: dict, params: dict, robot, speed, coulomb: bool, constraints: str):
    """`initial_params`'s rule on any table (`table_arrays`), unchecked: the nearest
    entry of the configuration moved to `speed`, the RK entry where r1 + r2 > 0."""
    v = jnp.asarray(speed, dtype=float)

    def pick(knee):
        config = (knee, bool(coulomb), constraints)
        return _interp(speeds[config], params[config], v)

    ck = pick("ck")
    if robot is None:
        return ck
    rolling = (jnp.asarray(robot.r1) + jnp.asarray(robot.r2)) > 0
    return jnp.where(jnp.expand_dims(rolling, -1), pick("rk"), ck)
