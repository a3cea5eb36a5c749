"""Where a gait's SSP traces dip between the exact solve's grid points (docs/exact.md):
the points `jaxgait._solvers.exact` adds to its grid, from the 2,001-sample check
(`dips`) and from each trace's refined minima (`low_points`)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._gait.constraints import sample_zero, zero_at_ends
from .._gait.feasibility import grid_traces as _grid_traces
from .._runtime.jit import one_gait_program

MAX_DIPS = 16  # dips located again on a fine grid per call (one compiled shape)


def low_points(cons, low, at, known, below):
    """Normalised times of the enforced SSP rows' refined minima (`check_lows`: low [SI]
    at s) that come within `below` of 0 (scaled, the rows identically 0 at the ends
    divided by 4 s (1 - s) as in the solve) and are not points of the solve's grid yet: a
    trace that dips between the grid's points below the solve's margin gets a point at
    its lowest, so that the next solve holds it there. known: the grid's points."""
    near = 4.0 * at * (1.0 - at)
    g = low / cons.scale("ssp")
    g = np.where(sample_zero(cons.drives), g / np.maximum(near, 1e-300), g)
    pick = np.asarray(cons.mask("ssp")) & (g < below) & (near > 0)
    s = np.unique(at[pick])
    return s[[np.min(np.abs(known - x)) > 1e-12 for x in s]] if s.size else s


def dips(robot, cons, p, speed, rows, n_check=2001, below=0.0):
    """Normalised times where an enforced SSP trace dips below `below` (scaled units; 0:
    a violation) between the solve's samples: each run of such values on the check grid
    gives its lowest point, located again on a fine local grid."""
    s = np.linspace(0.0, 1.0, n_check)
    psi = np.asarray(_traces_at(robot, cons, jnp.asarray(p), speed, jnp.asarray(s)))
    psi = psi[:, list(rows[0])] / cons.scale("ssp")[list(rows[0])]  # scaled units
    psi[:, ~np.asarray(cons.mask("ssp"))[list(rows[0])]] = 1.0  # rows the set leaves off
    psi[zero_at_ends(s, cons.drives)[:, list(rows[0])]] = 1.0  # identically 0 at s = 0, 1
    h = s[1] - s[0]
    found = []  # (row, s of the run's lowest check point)
    for k in range(psi.shape[1]):
        idx = np.flatnonzero(psi[:, k] < below)
        for r in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []:
            found.append((k, s[int(r[np.argmin(psi[r, k])])]))
    if not found:
        return np.zeros(0)
    found = found[:MAX_DIPS]
    # each lowest point located again on a fine grid over its two neighbouring intervals
    fine = np.linspace(-h, h, 201)
    centre = np.full(MAX_DIPS, 0.5)
    centre[: len(found)] = [c for _, c in found]
    local = np.clip(centre[:, None] + fine, 1e-9, 1 - 1e-9)
    vals = np.asarray(_traces_at(robot, cons, jnp.asarray(p), speed, jnp.asarray(local.ravel())))
    vals = vals[:, list(rows[0])].reshape(MAX_DIPS, fine.size, -1)
    out = [local[j, np.argmin(vals[j, :, k])] for j, (k, _) in enumerate(found)]
    return np.unique(np.asarray(out, float))


def _traces_at(robot, cons, p, speed, s):
    """The SSP traces (len(s), 13 + the drives' rows of cons) of gait p at normalised
    times s."""
    from .._gait.terms import prepare

    step, _, _ = prepare(robot, p, speed)
    return _grid_traces(robot, cons, step, s)


_traces_at = one_gait_program(_traces_at, name="traces_at")
