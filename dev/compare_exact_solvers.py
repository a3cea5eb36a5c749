"""IPOPT (through casadi) against SLSQP (scipy) on the exact-constraint solve: which
solver `jg.solve_exact` should use (docs/exact_solvers.md).

    .venv/bin/python dev/compare_exact_solvers.py [--speeds 1.0] [--maxiter 300]

Both solvers get the same problem as the first grid solve of `jg.solve_exact`: the same
compiled JAX functions (`_kkt._compiled`: C, the scaled constraint vector g >= 0 and
their exact Jacobians), the same bounds in knee coordinates, the criterion divided by
the same scale, the uniform grid and END_POINTS without added points (no dip exchange),
from the same start (the friction study's stored gait). SLSQP is run as `solve_exact`
runs it (the working set of the constraints below KEEP at the start, grown when a left-out
constraint is violated); IPOPT gets every non-constant constraint at once (an interior
method needs no working set), with a limited-memory Hessian, the functions and Jacobians
as casadi `Callback`s. The final points are judged alike: C, the largest violation of
the grid constraints, and `_kkt.kkt_certificate` (NNLS on the active set).

Prints a Markdown table; compilation is done before the clocks start.
"""

# ruff: noqa: B023 (the closures are called inside the loop iteration that defines them)

import argparse
import json
import time
from pathlib import Path

import casadi as ca
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

import jaxgait as jg
from jaxgait._gait.constraints import END_ROWS, IMPACT_ROWS, SSP_ROWS
from jaxgait._solvers import exact as _kkt

N = 33
GAITS = Path(__file__).resolve().parents[1] / "docs/results/friction_study/gaits.json"


class Problem:
    """The grid problem of one gait: counted, cached calls of the compiled functions."""

    def __init__(self, knee, coulomb, constraints, speed, p0):
        self.robot = jg.hydroid(knee)
        self.act = jg.hydroid_actuators(coulomb)
        self.cons = jg.constraint_set(constraints)
        self.speed = float(speed)
        self.fn, self.fn_value, self.layout, self.rows = _kkt._compiled(
            N, _kkt.N_GRID, _kkt.N_EXTRA, False
        )
        self.s_extra = np.full(_kkt.N_EXTRA, 0.5)
        self.extra_on = np.zeros(_kkt.N_EXTRA, bool)
        self.lo, self.hi = _kkt._bounds()
        u0 = np.asarray(_kkt.to_knee_coordinates(self.robot, jnp.asarray(p0), self.speed))
        self.u0 = np.clip(u0, self.lo, self.hi)
        self.scale = 1.0
        self.reset()
        c0 = self.get(self.u0, False)[0]
        self.scale = max(abs(float(c0)), 1.0)
        self.keep = self._non_constant()

    def reset(self):
        self.cache = {}
        self.counts = {"f": 0, "jac": 0}

    def get(self, x, jac=True):
        """(C, g) at x, with dC/du and dg/du when asked for (as `solve_exact`'s cache)."""
        x = np.asarray(x, dtype=float).ravel()
        k = x.tobytes()
        if k not in self.cache or (jac and len(self.cache[k]) == 2):
            args = (self.robot, self.act, self.cons, jnp.asarray(x), self.speed,
                    jnp.asarray(self.s_extra), jnp.asarray(self.extra_on))  # fmt: skip
            out = self.fn(*args) if jac else self.fn_value(*args)
            self.cache.clear()
            self.cache[k] = tuple(np.asarray(t) for t in out)
            self.counts["jac" if jac else "f"] += 1
        return self.cache[k]

    def _non_constant(self):
        """The entries of g that are not constants: rows the set enforces, on the grid
        (not the unused extra slots); the rows identically 0 at s = 0, 1 stay in (1.0)."""
        lay = self.layout
        n_ssp = len(self.rows[0])
        keep = np.ones(lay.kind.size, bool)
        mask = {w: np.asarray(self.cons.mask(w)) for w in ("ssp", "impact", "end")}
        is_ssp = lay.kind == "ssp"
        keep[is_ssp] = mask["ssp"][lay.row[is_ssp]]
        n_fixed = _kkt._grid(_kkt.N_GRID).size * n_ssp
        keep[n_fixed : n_fixed + _kkt.N_EXTRA * n_ssp] = False  # extra slots off
        for w in ("impact", "end"):
            sel = lay.kind == w
            keep[sel] = mask[w][lay.row[sel]]
        return keep

    def judge(self, u):
        """C, the largest violation of the grid constraints (scaled, 0 when met, the
        solve's margin counted as met), the KKT residual and active-set size at u."""
        u = np.clip(np.asarray(u, float), self.lo, self.hi)
        C, g, dC, dg = self.fn(self.robot, self.act, self.cons, jnp.asarray(u), self.speed,
                               jnp.asarray(self.s_extra), jnp.asarray(self.extra_on))  # fmt: skip
        C, g, dC, dg = (np.asarray(t) for t in (C, g, dC, dg))
        viol = max(0.0, -float(np.min(g + _kkt.SOLVE_MARGIN)))
        rel, act, lam, bidx, _ = _kkt.kkt_certificate(dC, g, dg, self.lo, self.hi, u)
        return float(C), viol, float(rel), act.size + bidx.size


def run_slsqp(pb: Problem, maxiter):
    """The first grid solve of `solve_exact`, as it runs it."""
    pb.reset()
    t0 = time.perf_counter()
    u = pb.u0.copy()
    ws = pb.get(u)[1] < _kkt.KEEP
    nit = 0
    for _ in range(4):
        res = minimize(
            lambda x: pb.get(x, False)[0] / pb.scale,
            u,
            jac=lambda x: pb.get(x)[2] / pb.scale,
            method="SLSQP",
            bounds=list(zip(pb.lo, pb.hi, strict=True)),
            constraints=[{"type": "ineq", "fun": lambda x, w=ws: pb.get(x, False)[1][w],
                          "jac": lambda x, w=ws: pb.get(x)[3][w]}],
            options={"maxiter": maxiter, "ftol": _kkt.FTOL},
        )  # fmt: skip
        nit += res.nit
        g_new = pb.get(np.asarray(res.x), False)[1]
        missed = (g_new < 0) & ~ws
        if not missed.any():
            break
        ws = ws | (g_new < _kkt.KEEP)
        u = np.asarray(res.x)
    wall = time.perf_counter() - t0
    return np.asarray(res.x), dict(it=nit, wall=wall, status=res.message, **pb.counts)


class _Fun(ca.Callback):
    """x (16,) -> one output of the problem (C / scale, or g on the kept rows), with its
    Jacobian as a second Callback."""

    def __init__(self, name, pb: Problem, which, opts=None):
        ca.Callback.__init__(self)
        self.pb, self.which = pb, which
        self.m = 1 if which == "f" else int(pb.keep.sum())
        self.construct(name, opts or {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(16, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        C, g = self.pb.get(np.asarray(arg[0]), False)[:2]
        return [C / self.pb.scale] if self.which == "f" else [g[self.pb.keep]]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Jac(name, self.pb, self.which, self.m, opts)
        return self._jac


class _Jac(ca.Callback):
    """(x, nominal output) -> d output / dx (m, 16)."""

    def __init__(self, name, pb, which, m, opts):
        ca.Callback.__init__(self)
        self.pb, self.which, self.m = pb, which, m
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(16, 1) if i == 0 else ca.Sparsity.dense(self.m, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, 16)

    def eval(self, arg):
        _, _, dC, dg = self.pb.get(np.asarray(arg[0]))
        if self.which == "f":
            return [dC[None, :] / self.pb.scale]
        return [dg[self.pb.keep]]


def make_ipopt(pb: Problem, maxiter, tol, extra=None):
    f_cb = _Fun("f", pb, "f")
    g_cb = _Fun("g", pb, "g")
    x = ca.MX.sym("x", 16)
    nlp = {"x": x, "f": f_cb(x), "g": g_cb(x)}
    opts = {
        "ipopt": {
            "hessian_approximation": "limited-memory",
            "max_iter": maxiter,
            "tol": tol,
            "print_level": 0,
            "sb": "yes",
            **(extra or {}),
        },
        "print_time": False,
    }
    solver = ca.nlpsol("ipopt", "ipopt", nlp, opts)
    return solver, (f_cb, g_cb)


def run_ipopt(pb: Problem, maxiter, tol, extra=None):
    solver, keep_alive = make_ipopt(pb, maxiter, tol, extra)
    m = int(pb.keep.sum())
    big = 1e19  # IPOPT's infinity
    lbx = np.where(np.isfinite(pb.lo), pb.lo, -big)
    ubx = np.where(np.isfinite(pb.hi), pb.hi, big)
    pb.reset()
    t0 = time.perf_counter()
    sol = solver(x0=pb.u0, lbx=lbx, ubx=ubx, lbg=np.zeros(m), ubg=np.full(m, big))
    wall = time.perf_counter() - t0
    st = solver.stats()
    del keep_alive
    return np.asarray(sol["x"]).ravel(), dict(
        it=int(st["iter_count"]), wall=wall, status=st["return_status"], **pb.counts
    )


def load_gaits():
    recs = json.loads(GAITS.read_text())["records"]
    return {(r["knee"], r["coulomb"], r["constraints"], round(r["speed"], 3)): r for r in recs}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0])
    ap.add_argument("--knees", nargs="+", default=["ck", "rk"])
    ap.add_argument("--sets", nargs="+", default=["paper", "physical"])
    ap.add_argument("--coulomb", nargs="+", default=["off", "on"])
    ap.add_argument("--maxiter", type=int, default=300)
    ap.add_argument("--tol", type=float, default=1e-8)
    ap.add_argument(
        "--ipopt",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="more IPOPT options (numbers parsed), e.g. mu_strategy=adaptive",
    )
    args = ap.parse_args()
    gaits = load_gaits()
    extra = {}
    for kv in args.ipopt:
        k, v = kv.split("=", 1)
        try:
            extra[k] = int(v) if v.lstrip("-").isdigit() else float(v)
        except ValueError:
            extra[k] = v
    rows = []
    print(f"constraint vector: {len(SSP_ROWS)} SSP rows x grid, {len(IMPACT_ROWS)} impact, "
          f"{len(END_ROWS)} end, 1 geometry")  # fmt: skip
    for speed in args.speeds:
        for knee in args.knees:
            for cou in args.coulomb:
                coulomb = cou == "on"
                for cset in args.sets:
                    rec = gaits[(knee, coulomb, cset, round(speed, 3))]
                    pb = Problem(knee, coulomb, cset, speed, np.asarray(rec["p"], float))
                    pb.get(pb.u0)  # compile (both programs) before the clocks
                    c_start, v_start, _, _ = pb.judge(pb.u0)
                    name = f"{knee.upper()} Coulomb {cou} {cset} {speed:g}"
                    for solver in ("SLSQP", "IPOPT"):
                        if solver == "SLSQP":
                            u, info = run_slsqp(pb, args.maxiter)
                        else:
                            u, info = run_ipopt(pb, args.maxiter, args.tol, extra)
                        C, viol, kkt, n_act = pb.judge(u)
                        row = dict(problem=name, solver=solver, C=C, viol=viol, kkt=kkt,
                                   n_act=n_act, start=c_start, start_viol=v_start,
                                   **info)  # fmt: skip
                        rows.append(row)
                        print(json.dumps(row, default=str), flush=True)
    print()
    print("| problem | solver | C [J/m] | max violation | KKT residual | active | iterations "
          "| C, g calls | Jacobian calls | wall [s] | status |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['problem']} (start {r['start']:.4f}) | {r['solver']} | {r['C']:.6f} "
              f"| {r['viol']:.1e} | {r['kkt']:.1e} | {r['n_act']} | {r['it']} | {r['f']} "
              f"| {r['jac']} | {r['wall']:.1f} | {r['status']} |")  # fmt: skip


if __name__ == "__main__":
    main()
