"""The friction study's Nelder-Mead batch: jaxgait's batched `jg.nelder_mead` against
scipy's Nelder-Mead looped over the same searches on the plain-NumPy criterion.

    .venv/bin/python benchmarks/bench_study.py [--max-evals 800] [--subset 6]

The batch is built exactly as `jaxgait.study.run.run_study` builds its first phase:
sweeps/friction_study.toml through the config loader, `build_problems`,
`problem_batch(problems, margin=cfg.margin)`, `start_points`: 104 problems x 3 starts =
312 searches of 16 parameters on C_E with 33 samples (the study's `objective`), adaptive
Nelder-Mead, xatol = fatol = 1e-6, initial simplices `jg.initial_simplex`. Every search
gets a budget of MAX_EVALS evaluations (the study gives 3000 per phase, in chunks).

jaxgait: one call over all 312 searches. Its compilation is timed apart: a first call with
max_evals=1 compiles the program (the limits are runtime arrays: the timed call reuses
it) and a second call of the same gives the run time to subtract.

scipy: `scipy.optimize.minimize(method="Nelder-Mead", options=dict(adaptive=True, xatol,
fatol, maxfev=MAX_EVALS, initial_simplex=<the same simplex>))` on `numpy_criterion.
penalized` with each problem's robot, actuators, constraint set and margin, for a subset
of the searches spread over knees, friction, constraint sets, speeds and starts (the
NumPy criterion, one gait at a time, is too slow to run all of them); its mean time per
search is extrapolated to all 312 (said in the output). Final criteria of the subset are
compared at each method's best vertex, and cross-evaluated with the other implementation.
Writes bench_study.json (to _common.RESULTS).
"""

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

import jaxgait as jg
from jaxgait.study import run as sr
from jaxgait.study.config import load_config

HERE = os.path.dirname(__file__)
sys.path.insert(0, os.path.join(HERE, "..", "tests"))  # the oracles
sys.path.insert(0, HERE)
import _common as cm  # noqa: E402
from oracles import numpy_criterion as nc  # noqa: E402

CONFIG = os.path.join(HERE, "..", "sweeps", "friction_study.toml")
MAX_EVALS = 800
# (knee, coulomb, constraints, speed, start): spread over every axis of the study
SUBSET = (
    ("ck", False, "paper", 0.2, 0),
    ("ck", True, "physical", 0.8, 1),
    ("ck", False, "physical", 1.4, 2),
    ("rk", True, "paper", 0.5, 0),
    ("rk", False, "physical", 1.1, 1),
    ("rk", True, "physical", 1.3, 2),
    ("ck", True, "paper", 1.1, 0),
    ("rk", False, "paper", 0.7, 2),
)


def study_batch():
    """(cfg, problems, args per search, initial simplices (B, 17, 16)) as run_study has
    them for its Nelder-Mead phase."""
    cfg = load_config(CONFIG)
    problems = sr.build_problems(cfg)
    P, S = len(problems), cfg.starts
    robots, acts, cons, speeds = sr.problem_batch(problems, margin=cfg.margin)
    rep = np.repeat(np.arange(P), S)
    args = (sr._take(robots, rep), sr._take(acts, rep), sr._take(cons, rep), speeds[rep])
    x0 = sr.start_points(problems, cfg).reshape(P * S, 16)
    simplex = jg.initial_simplex(jnp.asarray(x0))
    return cfg, problems, args, simplex


def run_jaxgait(cfg, args, simplex, max_evals):
    f = sr.objective(cfg.n_samples)

    def call(me):
        r = jg.nelder_mead(
            f, simplex, *args, adaptive=cfg.adaptive, xatol=cfg.xatol, fatol=cfg.fatol, max_evals=me
        )
        return jax.block_until_ready(r)

    t0 = time.perf_counter()
    call(1)
    t1 = time.perf_counter()
    call(1)
    t2 = time.perf_counter()
    res = call(max_evals)
    t3 = time.perf_counter()
    return res, {"compile_s": (t1 - t0) - (t2 - t1), "wall_s": t3 - t2, "init_s": t2 - t1}


def run_scipy(cfg, problems, simplex, picks, max_evals):
    out = []
    for pi, s in picks:
        pr = problems[pi]
        robot = jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2)
        m = nc.Model(robot, jg.hydroid_actuators(pr.coulomb))

        def fun(x, m=m, pr=pr):
            return nc.penalized(m, x, pr.speed, cfg.n_samples, pr.constraints, margin=cfg.margin)

        sim = np.asarray(simplex[pi * cfg.starts + s], dtype=float)
        opts = dict(
            adaptive=cfg.adaptive,
            xatol=cfg.xatol,
            fatol=cfg.fatol,
            maxfev=max_evals,
            initial_simplex=sim,
        )
        t0 = time.perf_counter()
        r = minimize(fun, sim[0], method="Nelder-Mead", options=opts)
        out.append((r, time.perf_counter() - t0, fun))
    return out


def summary_rows(st: dict) -> list[dict]:
    """This benchmark's rows of `make bench`'s summary table, from its JSON `st`."""
    j, s = st["jaxgait"], st["scipy"]
    n, m, me = j["searches"], s["searches_timed"], st["meta"]["max_evals"]
    return [
        cm.row("study batch NM iterations/s", j["iterations_per_s"], s["iterations_per_s"],
               j["iterations_per_s"] / s["iterations_per_s"],
               f"baseline: scipy NM on the NumPy C_E, {m} searches; sum of completed "
               "iterations / wall"),
        cm.row(f"study batch NM time s ({n} searches, budget {me})", j["wall_s"],
               s["extrapolated_s"], st["ratio"],
               f"baseline: scipy's mean over {m} searches x {n} (extrapolated); jaxgait "
               f"compile apart; converged jaxgait {j['converged']}/{n}, scipy "
               f"{s['converged']}/{m}"),
        cm.row("study batch NM evaluations/s", j["evaluations_per_s"], s["evaluations_per_s"],
               j["evaluations_per_s"] / s["evaluations_per_s"],
               "evaluations counted per search (what each search asked for)"),
        cm.row(f"study subset: jaxgait C_E <= scipy's ({m} searches)",
               f"{st['jaxgait_better_or_equal']}/{m}", None, None,
               "both at their best vertex, each on its own implementation; see bench_study.json"),
        cm.row("compile s jg.nelder_mead on C_E (312 searches)", j["compile_s"], None, None,
               "first call (max_evals=1) less second"),
    ]  # fmt: skip


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-evals", type=int, default=MAX_EVALS)
    ap.add_argument("--subset", type=int, default=6, help=f"scipy searches (<= {len(SUBSET)})")
    a = ap.parse_args()
    t_start = time.perf_counter()
    cfg, problems, args, simplex = study_batch()
    B = simplex.shape[0]
    index = {(p.knee, p.coulomb, p.constraints, p.speed): i for i, p in enumerate(problems)}
    picks = [(index[k[:4]], k[4]) for k in SUBSET[: a.subset]]
    print(f"jax {jax.__version__}, devices {jax.devices()}, x64 {jax.config.jax_enable_x64}")
    print(
        f"study batch: {len(problems)} problems x {cfg.starts} starts = {B} searches, "
        f"n = 16, {cfg.n_samples} samples, margin {cfg.margin}, adaptive {cfg.adaptive}, "
        f"xatol = fatol = {cfg.xatol:g}, budget {a.max_evals} evaluations per search"
    )

    res, tj = run_jaxgait(cfg, args, simplex, a.max_evals)
    it = np.asarray(res.n_iters) - 1  # scipy's nit starts at 1: completed iterations
    ev = np.asarray(res.n_evals)
    fj = np.asarray(res.f)
    jx = {
        **tj,
        "searches": B,
        "iterations": int(it.sum()),
        "evaluations": int(ev.sum()),
        "iterations_per_s": float(it.sum() / tj["wall_s"]),
        "evaluations_per_s": float(ev.sum() / tj["wall_s"]),
        "converged": int(np.asarray(res.converged).sum()),
        "result_counts": dict(
            zip(*(x.tolist() for x in np.unique(res.result, return_counts=True)), strict=True)
        ),
        "median_f": float(np.median(fj)),
    }
    print(
        f"jaxgait: {B} searches in {tj['wall_s']:.1f} s (compile {tj['compile_s']:.1f} s apart)"
        f", {jx['iterations']} iterations = {jx['iterations_per_s']:.4g} it/s, "
        f"{jx['evaluations']} evaluations = {jx['evaluations_per_s']:.4g} evals/s, "
        f"{jx['converged']} converged"
    )

    sc = run_scipy(cfg, problems, simplex, picks, a.max_evals)
    t_sc = np.array([t for _, t, _ in sc])
    nit = np.array([r.nit - 1 for r, _, _ in sc])
    nfev = np.array([r.nfev for r, _, _ in sc])
    per_search = float(t_sc.mean())
    extrap = per_search * B
    ratio = extrap / tj["wall_s"]
    f_obj = jax.jit(sr.objective(cfg.n_samples))
    rows = []
    for (pi, s), (r, t, fun) in zip(picks, sc, strict=True):
        b = pi * cfg.starts + s
        pr = problems[pi]
        a_b = jax.tree.map(lambda x, b=b: x[b], args)
        xj = np.asarray(res.x[b])
        rows.append(
            {
                "problem": {
                    "knee": pr.knee,
                    "coulomb": pr.coulomb,
                    "constraints": pr.constraints,
                    "speed": pr.speed,
                    "start": s,
                    "search": int(b),
                },
                "jaxgait_f": float(fj[b]),
                "jaxgait_evals": int(ev[b]),
                "jaxgait_iters": int(it[b]),
                "jaxgait_result": int(res.result[b]),
                "scipy_f": float(r.fun),
                "scipy_evals": int(r.nfev),
                "scipy_iters": int(r.nit - 1),
                "scipy_status": int(r.status),
                "scipy_s": t,
                # cross-check: each best vertex under the other implementation
                "numpy_f_at_jaxgait_x": float(fun(xj)),
                "jaxgait_f_at_scipy_x": float(f_obj(jnp.asarray(r.x), *a_b)),
                "start_f": float(fun(np.asarray(simplex[b, 0]))),
            }
        )
    print(
        f"scipy (NumPy C_E): {len(sc)} of the searches in {t_sc.sum():.1f} s, "
        f"{per_search:.2f} s per search ({nfev.mean():.0f} evaluations, "
        f"{1e3 * t_sc.sum() / nfev.sum():.1f} ms each), {nit.sum() / t_sc.sum():.4g} it/s; "
        f"extrapolated to all {B}: {extrap:.0f} s"
    )
    print(
        f"ratio scipy (extrapolated) / jaxgait: {ratio:.1f}x   (per evaluation: "
        f"{jx['evaluations_per_s'] * t_sc.sum() / nfev.sum():.1f}x)"
    )
    print()
    print(
        "| knee | Coulomb | set | v m/s | start | C_E start | jaxgait C_E | evals | scipy C_E "
        "| evals | NumPy C_E at jaxgait x | jaxgait C_E at scipy x |"
    )
    print("|" + "---|" * 12)
    for w in rows:
        q = w["problem"]
        print(
            f"| {q['knee']} | {'on' if q['coulomb'] else 'off'} | {q['constraints']} "
            f"| {q['speed']:.1f} | {q['start']} | {w['start_f']:.5g} | {w['jaxgait_f']:.8g} "
            f"| {w['jaxgait_evals']} | {w['scipy_f']:.8g} | {w['scipy_evals']} "
            f"| {w['numpy_f_at_jaxgait_x']:.8g} | {w['jaxgait_f_at_scipy_x']:.8g} |"
        )
    tol = 1e-9
    better = sum(w["jaxgait_f"] <= w["scipy_f"] * (1 + tol) for w in rows)
    print(f"jaxgait's C_E <= scipy's (to 1e-9 relative) on {better} of {len(rows)}")
    out = {
        "meta": {
            **cm.meta(),
            "config": os.path.relpath(CONFIG, os.path.join(HERE, "..")),
            "max_evals": a.max_evals,
            "n_samples": cfg.n_samples,
            "margin": cfg.margin,
            "xatol": cfg.xatol,
            "fatol": cfg.fatol,
            "adaptive": cfg.adaptive,
            "scipy_extrapolated": f"scipy timed on {len(sc)} searches, mean time per search x {B}",
            "wall_s": time.perf_counter() - t_start,
            "peak_rss_mib": cm.peak_rss_mib(),
        },
        "jaxgait": jx,
        "scipy": {
            "searches_timed": len(sc),
            "wall_s": float(t_sc.sum()),
            "per_search_s": per_search,
            "extrapolated_s": extrap,
            "iterations": int(nit.sum()),
            "evaluations": int(nfev.sum()),
            "iterations_per_s": float(nit.sum() / t_sc.sum()),
            "evaluations_per_s": float(nfev.sum() / t_sc.sum()),
            "converged": int(sum(r.status == 0 for r, _, _ in sc)),
        },
        "ratio": ratio,
        "jaxgait_better_or_equal": int(better),
        "rows": rows,
    }
    out["summary"] = summary_rows(cm.as_json(out))
    print(f"wrote {os.path.relpath(cm.write_json('bench_study.json', out))}")


if __name__ == "__main__":
    main()
