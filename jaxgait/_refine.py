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

from ._criterion import DEFAULT_SAMPLES, N_PAPER, _evaluate_jit, constraint_set

# constraint units (N, m, m, rad, rad, m, m, m, m, N, N) and the impact's (N s, N m s)
SSP_SCALE = np.array([100.0, 0.01, 0.01, 0.02, 0.02, 0.002, 0.002, 0.002, 0.002, 20.0, 20.0])
IMPACT_SCALE = np.array([1.0, 1.0, 1.0, 0.05, 0.05])
# feet heights and clearances are identically 0 at both ends: not imposed there
_END_ZERO = np.array([False] * 5 + [True] * 4 + [False] * 2)

# Parameter bounds that keep a search among walking gaits [m, m, rad, rad, rad/s^2.., s].
LOWER = np.array([-0.6, 0.45, -0.5] + [-4.0] * 6 + [-8.0] * 6 + [0.15])
UPPER = np.array([0.3, 0.848, 0.5] + [4.0] * 6 + [8.0] * 6 + [1.5])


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


def _parts(robot, act, cons, p, speed, n_samples, margin):
    ev = _evaluate_jit(robot, act, cons, p, speed, n_samples, False, False, False)
    g = ev.psi / SSP_SCALE - margin  # (n, 11)
    n = g.shape[0]
    keep = np.ones((n, 11), bool)
    keep[0, _END_ZERO] = keep[-1, _END_ZERO] = False
    g = jnp.where(jnp.asarray(keep), g, 1.0)
    # inactive SSP constraints become a constant +1 (always satisfied)
    g = jnp.where(ev.active[None, :], g, 1.0)
    gi = ev.impact_psi / IMPACT_SCALE - margin
    gi = jnp.where(cons.physical > 0.5, gi, 1.0)
    cons_vec = jnp.concatenate([g.ravel(), gi, -ev.out_of_reach[None]])
    return ev.criterion, cons_vec


def _make_fns(n_samples, margin):
    def fun(robot, act, cons, p, speed):
        return _parts(robot, act, cons, p, speed, n_samples, margin)

    value = jax.jit(fun)
    jac = jax.jit(jax.jacfwd(fun, argnums=3))
    return value, jac


_FNS: dict = {}


def refine(
    robot,
    actuators,
    p0,
    speed,
    constraints="physical",
    n_samples: int = DEFAULT_SAMPLES,
    margin: float = 0.0,
    maxiter: int = 200,
    bounds: bool = True,
) -> RefineResult:
    """Minimise C subject to the constraint set, from p0, with SLSQP (scipy).

    `margin` asks each scaled constraint to be >= margin (SSP_SCALE units) instead of 0.
    `bounds` keeps p within LOWER/UPPER (walking gaits). Returns the best feasible point
    met (p0 if none improves on it and p0 is feasible).
    """
    from scipy.optimize import minimize  # edge dependency, imported on use

    from ._criterion import evaluate

    cons = constraint_set(constraints)
    key = (int(n_samples), float(margin))
    if key not in _FNS:
        _FNS[key] = _make_fns(*key)
    value, jac = _FNS[key]
    speed = float(speed)
    counts = {"f": 0, "g": 0}
    cache: dict = {}

    def get(x, want_jac):
        k = x.tobytes()
        if k not in cache or (want_jac and "J" not in cache[k]):
            xj = jnp.asarray(x)
            entry = cache.get(k, {})
            if "v" not in entry:
                c, g = value(robot, actuators, cons, xj, speed)
                entry["v"] = (float(c), np.asarray(g))
                counts["f"] += 1
            if want_jac:
                dc, dg = jac(robot, actuators, cons, xj, speed)
                entry["J"] = (np.asarray(dc), np.asarray(dg))
                counts["g"] += 1
            cache.clear()
            cache[k] = entry
        return cache[k]

    t0 = time.perf_counter()
    x0 = np.clip(np.asarray(p0, dtype=float), LOWER, UPPER) if bounds else np.asarray(p0, float)
    res = minimize(
        lambda x: get(x, False)["v"][0],
        x0,
        jac=lambda x: get(x, True)["J"][0],
        method="SLSQP",
        bounds=list(zip(LOWER, UPPER, strict=True)) if bounds else None,
        constraints=[
            {
                "type": "ineq",
                "fun": lambda x: get(x, False)["v"][1],
                "jac": lambda x: get(x, True)["J"][1],
            }
        ],
        options={"maxiter": maxiter, "ftol": 1e-10},
    )
    wall = time.perf_counter() - t0
    candidates = [np.asarray(res.x), np.asarray(p0, dtype=float)]
    best = None
    for x in candidates:
        ev = evaluate(robot, actuators, jnp.asarray(x), speed, n_samples, cons)
        if bool(ev.feasible) and (best is None or float(ev.criterion) < best[1]):
            best = (x, float(ev.criterion), True)
    if best is None:
        ev = evaluate(robot, actuators, jnp.asarray(res.x), speed, n_samples, cons)
        best = (np.asarray(res.x), float(ev.criterion), False)
    return RefineResult(
        p=best[0],
        criterion=best[1],
        feasible=best[2],
        success=bool(res.success),
        message=str(res.message),
        n_fun=counts["f"],
        n_grad=counts["g"],
        wall_time=wall,
    )


__all__ = ["refine", "RefineResult", "N_PAPER"]
