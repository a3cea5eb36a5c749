"""Starting gaits for searches: `initial_params(robot, speed)`.

A small stored table (`_initial_table.INITIAL_TABLE`, one p every 0.05 m/s from 0.2 to
1.4 m/s), interpolated linearly in speed. Each entry was found by
`sweeps/make_initial_table.py`: a feasibility search (L-BFGS-B on JAX gradients of the
squared constraint shortfalls, with a margin inside every constraint, for CK and RK
together, in a box of normal walking starts: hip high, trunk near upright), then an
SLSQP descent of the criterion keeping the margin. Every speed in [0.2, 1.4] m/s
(tested on a 0.025 m/s grid) gives a gait feasible under both constraint sets for the
HYDROID with CK and RK (r1 = r2 = 0.05) knees; outside that range the nearest entry
is returned, and feasibility is not promised, nor for other robots.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._initial_table import INITIAL_TABLE
from ._robot import Robot

_SPEEDS = np.array(sorted(INITIAL_TABLE))
_PARAMS = np.array([INITIAL_TABLE[v] for v in _SPEEDS])


def initial_params(robot: Robot, speed) -> Float[Array, "16"]:
    """A feasible starting p (16,) for `robot` at `speed` [m/s] (jit- and vmap-able)."""
    del robot  # one table serves CK and RK (see the module doc)
    v = jnp.clip(jnp.asarray(speed, dtype=float), _SPEEDS[0], _SPEEDS[-1])
    cols = [jnp.interp(v, jnp.asarray(_SPEEDS), jnp.asarray(_PARAMS[:, j])) for j in range(16)]
    return jnp.stack(cols, axis=-1)
