"""Nelder-Mead alone vs Nelder-Mead + SLSQP refinement vs SLSQP alone, at 1 m/s, CK and
RK, Coulomb on and off, "physical" constraints, from the same 16 starts: does a gradient
refinement after the search find lower feasible gaits (docs/gait.md)?

    .venv/bin/python dev/compare_refine.py [--starts 16] [--max-evals 3000]

Prints a Markdown table: best criterion reached among the feasible results, how many of
the 16 results are feasible on the dense grid, function / gradient evaluations per
start, wall time (compilation excluded, reported apart).
"""

# ruff: noqa: B023 (the closures are called inside the loop iteration that defines them)

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg
from jaxgait._criterion import _evaluate

V = 1.0
N = 33


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--max-evals", type=int, default=3000)
    ap.add_argument("--refine-iters", type=int, default=40)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for knee in ("ck", "rk"):
        robot = jg.hydroid(knee)
        for coulomb in (False, True):
            act = jg.hydroid_actuators(coulomb)
            cons = jg.constraint_set("physical", margin=0.05)
            p0 = np.asarray(jg.initial_params(robot, V))
            starts = p0 * (1 + 0.05 * rng.normal(size=(args.starts, 16)))
            starts[0] = p0

            def f(x):
                return _evaluate(robot, act, cons, x, V, N, False, False, False).penalized

            kw = dict(args_in_axes=None, adaptive=True, max_evals=args.max_evals,
                      xatol=1e-6, fatol=1e-6)  # fmt: skip
            t0 = time.perf_counter()
            jax.block_until_ready(jg.nelder_mead(f, jnp.asarray(starts), max_iters=1, **kw).f)
            t_compile = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = jg.nelder_mead(f, jnp.asarray(starts), **kw)
            jax.block_until_ready(res.f)
            t_nm = time.perf_counter() - t0
            nm_x = np.asarray(res.x)
            nm_evals = float(np.mean(np.asarray(res.n_evals)))

            def judge(xs):
                out = [jg.evaluate(robot, act, jnp.asarray(x), V, N) for x in xs]
                crit = np.array([float(e.criterion) for e in out])
                feas = np.array([bool(e.feasible) for e in out])
                return crit, feas

            def refine_all(xs):
                t0 = time.perf_counter()
                rr = [jg.refine(robot, act, x, V, "physical", N, maxiter=args.refine_iters)
                      for x in xs]  # fmt: skip
                t = time.perf_counter() - t0
                return rr, t

            jg.refine(robot, act, p0, V, "physical", N, maxiter=1)  # compile
            nm_c, nm_f = judge(nm_x)
            rr_nm, t_rnm = refine_all(nm_x)
            rr_0, t_r0 = refine_all(starts)
            for name, crit, feas, fev, gev, wall in (
                ("NM alone", nm_c, nm_f, nm_evals, 0.0, t_nm),
                ("NM + refine", np.array([r.criterion for r in rr_nm]),
                 np.array([r.feasible for r in rr_nm]),
                 nm_evals + np.mean([r.n_fun for r in rr_nm]),
                 np.mean([r.n_grad for r in rr_nm]), t_nm + t_rnm),
                ("refine alone", np.array([r.criterion for r in rr_0]),
                 np.array([r.feasible for r in rr_0]), np.mean([r.n_fun for r in rr_0]),
                 np.mean([r.n_grad for r in rr_0]), t_r0),
            ):  # fmt: skip
                best = float(np.min(np.where(feas, crit, np.inf)))
                rows.append(dict(knee=knee, coulomb=coulomb, method=name, best=best,
                                 feasible=int(feas.sum()), f_evals=float(fev),
                                 g_evals=float(gev), wall=wall, compile=t_compile))  # fmt: skip
                print(rows[-1], flush=True)
    print()
    print(
        "| knee | Coulomb | method | best feasible C [J/m] | feasible / starts | "
        "f evals / start | grad evals / start | wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['knee'].upper()} | {'on' if r['coulomb'] else 'off'} | {r['method']} | "
            f"{r['best']:.1f} | {r['feasible']}/{args.starts} | {r['f_evals']:.0f} | "
            f"{r['g_evals']:.0f} | {r['wall']:.1f} |"
        )
    out = Path(__file__).resolve().parent.parent / "results" / "dev" / "compare_refine.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
