"""Gradient-based constrained refinement of a gait: SLSQP on exact JAX gradients.

The study's simplex search sees the constraints only through exponential penalties.
Here the criterion C is minimised with every constraint of the chosen set imposed as an
inequality on the quadrature nodes (scaled to comparable units), through scipy's SLSQP
fed with JAX values, gradients and constraint Jacobians (one jitted call gives all of
them). This is a host-side loop per problem (an "edge" module): the numerical core does
not import it.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._constraints import END_SCALE, END_ZERO, IMPACT_SCALE, SSP_SCALE, constraint_set
from ._criterion import _evaluate_jit
from ._jit import one_gait_jit
from ._terms import DEFAULT_SAMPLES

# Parameter bounds that keep a search among walking gaits [m, m, rad, rad, rad/s^2.., s].
LOWER = np.array([-0.6, 0.45, -0.5] + [-4.0] * 6 + [-8.0] * 6 + [0.15])
UPPER = np.array([0.3, 0.848, 0.5] + [4.0] * 6 + [8.0] * 6 + [1.5])
PARAM_LOWER, PARAM_UPPER = LOWER, UPPER  # public names (jg.PARAM_LOWER, jg.PARAM_UPPER)


class RefineResult(NamedTuple):
    """p (16,), its criterion [J/m], feasible (dense check), SLSQP's success flag and
    message, function and gradient evaluations, wall time [s]."""

    p: np.ndarray
    criterion: float
    feasible: bool
    success: bool
    message: str
    n_fun: int
    n_grad: int
    wall_time: float


# the rows identically zero at the step's ends (foot heights, clearances) are also imposed
# on the dense uniform grid, where they can dip between nodes, and at the end points
_DENSE_ROWS = np.flatnonzero(END_ZERO)


def _parts(robot, act, cons, p, speed, n_samples, margin):
    ev = _evaluate_jit(robot, act, cons, p, speed, n_samples, True, False, False)  # inlined
    g = ev.psi / SSP_SCALE - margin  # (n, 11)
    keep = np.ones(g.shape, bool)
    keep[0, END_ZERO] = keep[-1, END_ZERO] = False
    g = jnp.where(jnp.asarray(keep), g, 1.0)
    # SSP constraints the set does not enforce become a constant +1 (always satisfied)
    g = jnp.where(ev.active[None, :], g, 1.0)
    gd = ev.psi_dense[1:-1, _DENSE_ROWS] / SSP_SCALE[_DENSE_ROWS] - margin
    gd = jnp.where(ev.active[None, _DENSE_ROWS], gd, 1.0)
    gi = jnp.where(cons.mask("impact"), ev.impact_psi / IMPACT_SCALE - margin, 1.0)
    ge = jnp.where(cons.mask("end"), ev.end_psi / END_SCALE - margin, 1.0)
    # the minima at the end points (t/T = 10^-k, 1 - 10^-k), without a margin: heights
    # there are ~10^-k T of the foot's speed
    gm = ev.psi_min_ends[_DENSE_ROWS] / SSP_SCALE[_DENSE_ROWS]
    gm = jnp.where(ev.active[_DENSE_ROWS], gm, 1.0)
    reach = ev.reach_slack / 0.002 - margin  # both legs inside their reach, smoothly
    cons_vec = jnp.concatenate([g.ravel(), gd.ravel(), gi, ge, gm, reach])
    return ev.criterion, cons_vec


def _make_fn(n_samples):
    """One compiled function giving C, the constraints and both Jacobians (forward mode:
    16 tangents, the primal computed once). The margin is traced: no recompilation."""

    def both(robot, act, cons, p, speed, margin):
        f = lambda x: _parts(robot, act, cons, x, speed, n_samples, margin)
        primal, tangents = jax.vmap(lambda t: jax.jvp(f, (p,), (t,)), out_axes=(None, 0))(
            jnp.eye(p.shape[0], dtype=p.dtype)
        )
        return primal[0], primal[1], tangents[0], tangents[1].T

    return one_gait_jit(both)


_FNS: dict = {}


def refine(
    robot,
    actuators,
    p0,
    speed,
    constraints="physical",
    n_samples: int = DEFAULT_SAMPLES,
    margins=(0.05, 0.3, 1.0),
    maxiter: int = 200,
    bounds: bool = True,
) -> RefineResult:
    """Minimise C subject to the constraint set, from p0, with SLSQP (scipy).

    Each scaled constraint (in the units of its row of `jaxgait._constraints.ROWS`:
    1 = 100 N, 1 cm of ZMP, 0.1 rad, 2 mm of foot height, 20 N of friction margin, 1 cm/s
    of foot velocity at lift-off and touch-down, ...) is asked to be >= margin on the
    quadrature nodes, the foot heights also on the dense grid; the result must then pass
    the feasibility check of `evaluate`, which a solution pressed against a constraint
    between nodes can fail — so the margins are tried in turn (each from the best point
    so far) until one passes. `bounds` keeps p within LOWER/UPPER (walking gaits).
    Returns the best feasible point met (p0 itself when nothing improves on it and p0 is
    feasible).
    """
    from scipy.optimize import minimize  # edge dependency, imported on use

    from ._criterion import evaluate

    cons = constraint_set(constraints)
    if int(n_samples) not in _FNS:
        _FNS[int(n_samples)] = _make_fn(int(n_samples))
    both = _FNS[int(n_samples)]
    speed = float(speed)
    counts = {"f": 0, "g": 0}
    cache: dict = {}

    def get(x, margin, want_jac=False):
        k = (x.tobytes(), margin)
        if k not in cache:
            c, g, dc, dg = both(robot, actuators, cons, jnp.asarray(x), speed, margin)
            cache.clear()
            cache[k] = (float(c), np.asarray(g), np.asarray(dc), np.asarray(dg))
            counts["f"] += 1
        counts["g"] += int(want_jac)
        return cache[k]

    def check(x):
        ev = evaluate(robot, actuators, jnp.asarray(x), speed, n_samples, cons)
        return bool(ev.feasible), float(ev.criterion)

    t0 = time.perf_counter()
    p0 = np.asarray(p0, dtype=float)
    ok0, c0 = check(p0)
    best = (p0, c0, ok0)
    scale = max(abs(c0), 1.0)
    x = np.clip(p0, LOWER, UPPER) if bounds else p0
    res = None
    for margin in margins:
        m = float(margin)
        res = minimize(
            lambda x, m=m: get(x, m)[0] / scale,
            x,
            jac=lambda x, m=m: get(x, m, True)[2] / scale,
            method="SLSQP",
            bounds=list(zip(LOWER, UPPER, strict=True)) if bounds else None,
            constraints=[{
                "type": "ineq",
                "fun": lambda x, m=m: get(x, m)[1],
                "jac": lambda x, m=m: get(x, m, True)[3],
            }],
            options={"maxiter": maxiter, "ftol": 1e-10},
        )  # fmt: skip
        ok, c = check(res.x)
        if ok and (not best[2] or c < best[1]):
            best = (np.asarray(res.x), c, True)
        if ok:
            break
        x = np.asarray(res.x)  # the next, larger margin starts from here
    return RefineResult(
        p=best[0],
        criterion=best[1],
        feasible=best[2],
        success=bool(res.success) if res is not None else False,
        message=str(res.message) if res is not None else "no margin given",
        n_fun=counts["f"],
        n_grad=counts["g"],
        wall_time=time.perf_counter() - t0,
    )
