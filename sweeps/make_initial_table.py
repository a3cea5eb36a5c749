"""Regenerate the table of starting gaits behind `jaxgait.initial_params`.

For each speed 0.2, 0.3, ..., 1.4 m/s, find one p that is feasible for CK *and* RK
(r1 = r2 = 0.05) under the "physical" constraint set (which contains "paper"), with a
margin inside every constraint, and cheap: L-BFGS-B (scipy) on JAX gradients of
    sum over knees of C(p)  +  W * sum of squared scaled margin violations,
continued from the neighbouring speed. Prints the table as Python.

    .venv/bin/python sweeps/make_initial_table.py
"""

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

import jaxgait as jg
from jaxgait._refine import LOWER, UPPER, refine

ROBOTS = [jg.hydroid("ck"), jg.hydroid("rk")]
ACT = jg.hydroid_actuators(True)
N = jg.DEFAULT_SAMPLES
# constraint units: N, m, m, rad, rad, m, m, m, m, N, N  and the impact's N s / N m s
SCALE = jnp.array([100.0, 0.01, 0.01, 0.02, 0.02, 0.002, 0.002, 0.002, 0.002, 20.0, 20.0])
# the feet heights are exactly 0 at both ends: no margin asked there
MARGIN_ON = jnp.array([1, 1, 1, 1, 1, 0, 0, 1, 1, 1, 1.0])
IMPACT_SCALE = jnp.array([1.0, 1.0, 1.0, 0.05, 0.05])


def violation(p, v, margin):
    w = jnp.asarray(jg.lobatto_nodes(N)[1])
    total = 0.0
    for robot in ROBOTS:
        ev = jg.evaluate(robot, ACT, p, v, N, "physical", dense=False)
        short = jnp.maximum(margin * MARGIN_ON - ev.psi / SCALE, 0.0)
        total += jnp.sum(w[:, None] * short**2)
        total += jnp.sum(jnp.maximum(margin - ev.impact_psi / IMPACT_SCALE, 0.0) ** 2)
        total += 1e8 * ev.out_of_reach**2
    return total


@functools.partial(jax.jit, static_argnums=2)
def stage1(p, v, margin):
    return jax.value_and_grad(violation)(p, v, margin)


def feasible_everywhere(p, v):
    return all(
        bool(jg.evaluate(r, ACT, jnp.asarray(p), v, N, c).feasible)
        for r in ROBOTS
        for c in ("paper", "physical")
    )


def solve(p0, v):
    """Feasibility (L-BFGS-B, both knees, a box of normal walking starts: hip high, trunk
    near upright), then SLSQP on C for CK with a margin; the first candidate feasible for
    both knees and both sets wins, the cheap one first."""
    lo, hi = LOWER.copy(), UPPER.copy()
    lo[1], hi[1], lo[2], hi[2] = 0.72, 0.84, -0.15, 0.15
    bounds = list(zip(lo, hi, strict=True))
    candidates = []
    for margin in (0.5, 1.0, 2.0):
        fg = lambda x, m=margin: tuple(np.asarray(y, float) for y in stage1(jnp.asarray(x), v, m))
        r1 = minimize(
            fg,
            np.clip(p0, lo, hi),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxiter": 3000},
        )
        r2 = refine(ROBOTS[0], ACT, r1.x, v, "physical", N, margins=(0.3,), maxiter=300)
        for cand in (r2.p, r1.x):
            if feasible_everywhere(cand, v):
                return cand
        candidates.append(r1.x)
    print(f"# WARNING: no feasible start found at v={v}")
    return candidates[-1]


def report(p, v):
    out = []
    for robot in ROBOTS:
        for cons in ("paper", "physical"):
            ev = jg.evaluate(robot, ACT, jnp.asarray(p), v, N, cons)
            out.append((bool(ev.feasible), round(float(ev.criterion), 1)))
    return out


def main():
    speeds = np.round(np.arange(0.2, 1.401, 0.05), 2)
    table = {}
    T = 0.55
    p_start = np.array([-0.5 * T, 0.78, 0.0] + [0.0] * 12 + [T])
    order = [float(x) for x in speeds if x >= 1.0] + [float(x) for x in speeds[::-1] if x < 1.0]
    ok = {}
    for v in order:
        t0 = time.perf_counter()
        good = [s for s in table if ok[s]]
        nearest = min(good, key=lambda s: abs(s - v)) if good else None
        p0 = table[nearest] if nearest is not None else p_start
        table[v] = solve(p0, float(v))
        ok[v] = feasible_everywhere(table[v], v)
        print(f"# v={v}: {report(table[v], v)}  ({time.perf_counter() - t0:.1f} s)", flush=True)
    # retry the failures from each feasible neighbour, nearest first
    for _ in range(3):
        for v in [s for s in table if not ok[s]]:
            for nb in sorted((s for s in table if ok[s]), key=lambda s: abs(s - v))[:4]:
                cand = solve(table[nb], float(v))
                if feasible_everywhere(cand, v):
                    table[v], ok[v] = cand, True
                    print(f"# v={v}: fixed from {nb}: {report(cand, v)}", flush=True)
                    break
    # linear interpolation must stay feasible: check the midpoints, add a node where not
    for a, b in zip(speeds[:-1], speeds[1:], strict=True):
        a, b = float(a), float(b)
        mid = round((a + b) / 2, 4)
        p_mid = 0.5 * (table[a] + table[b])
        if not feasible_everywhere(p_mid, mid):
            cand = solve(p_mid, mid)
            table[mid] = cand
            print(f"# midpoint {mid} added: {report(cand, mid)}", flush=True)
    speeds = np.array(sorted(table))
    print("INITIAL_TABLE = {")
    for v in speeds:
        print(f"    {float(v)}: [{', '.join(f'{x:.10g}' for x in table[float(v)])}],")
    print("}")


if __name__ == "__main__":
    main()
