"""Benchmark: B independent 5-D Rosenbrock searches with jaxgait.nelder_mead and with
scipy's Nelder-Mead looped over them, in one run (the solver's own cost on a cheap f).

Run: ``.venv/bin/python benchmarks/bench_nelder_mead.py`` (about 45 s on 2 CPU cores).
The efficiency on the study's objective (useful evaluations per second against C_E's raw
throughput) is benchmarks/bench_nm_efficiency.py.
Starts are uniform in [-2, 2]^5 (seed 0); both methods stop on their own tolerance or at
``MAX_EVALS``. Times are wall-clock seconds, best of ``REPEATS``. (optimistix's
NelderMead was a third column until its comparison was settled: docs/nelder_mead.md.)
Writes bench_nelder_mead.json (to _common.RESULTS).
"""

import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize, rosen

jax.config.update("jax_enable_x64", True)

from jaxgait._solvers.simplex import nelder_mead  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
import _common as cm  # noqa: E402

N = 5
SIZES = (1, 64, 1024)
REPEATS = 3
MAX_EVALS = 5000  # per search (scipy's default 200 n = 1000 stops many 5-D searches early)
SCIPY_SUBSET = 128  # scipy is timed on at most this many starts and extrapolated


def rosen_j(x):
    return jnp.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2)


def best_of(fn, *args, repeats=REPEATS):
    """Best wall time (s) of ``fn(*args)`` over ``repeats`` calls, and its last output."""
    out, best = None, np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best, out


def run_ours(x0):
    r = nelder_mead(rosen_j, x0, max_iters=MAX_EVALS, max_evals=MAX_EVALS)
    jax.block_until_ready(r)
    return r


def run_scipy(x0):
    opts = dict(maxiter=MAX_EVALS, maxfev=MAX_EVALS)
    return [minimize(rosen, x, method="Nelder-Mead", options=opts) for x in x0]


def summary_rows(res: dict) -> list[dict]:
    """This benchmark's rows of `make bench`'s summary table, from its JSON `res`."""
    top = max(w["B"] for w in res["rows"])
    return [cm.row(f"Rosenbrock 5-D NM, {w['B']} searches, s", w["t_ours"], w["t_sc"],
                   w["t_sc"] / w["t_ours"], "baseline: scipy loop")
            for w in res["rows"] if w["B"] == top]  # fmt: skip


def main():
    t_start = time.perf_counter()
    rng = np.random.default_rng(0)
    x_all = rng.uniform(-2.0, 2.0, size=(max(SIZES), N))
    print(f"5-D Rosenbrock, starts U(-2,2)^5 seed 0, best of {REPEATS}, {jax.devices()[0]}")
    rows = []
    for B in SIZES:
        x0 = x_all[:B]
        t = time.perf_counter()
        r = run_ours(x0)
        t_first = time.perf_counter() - t
        t_ours, r = best_of(run_ours, x0)
        ours_conv = float(np.mean(np.asarray(r.converged)))
        ours_evals = float(np.mean(np.asarray(r.n_evals)))
        ours_f = np.asarray(r.f)

        m = min(B, SCIPY_SUBSET)
        t_sc, res = best_of(run_scipy, x0[:m])
        t_sc *= B / m
        sc_evals = float(np.mean([s.nfev for s in res]))
        sc_conv = float(np.mean([s.status == 0 for s in res]))
        sc_f = np.array([s.fun for s in res])
        same = [s.nfev for s in res] == np.asarray(r.n_evals[:m]).tolist()
        rows.append(
            dict(
                B=B, t_ours=t_ours, compile=t_first - t_ours, ours_evals=ours_evals,
                ours_conv=ours_conv, passes=int(np.max(np.asarray(r.n_evals))),
                t_sc=t_sc, sc_m=m, sc_evals=sc_evals, sc_conv=sc_conv,
                f=[np.median(ours_f), np.median(sc_f)],
                glob=[np.mean(ours_f < 1e-6), np.mean(sc_f < 1e-6)],
                same=same,
            )
        )  # fmt: skip

    hdr = (
        "| B | nelder_mead s | compile s | scipy s | scipy/ours | evals/search ours | scipy "
        "| stopped on tol ours/scipy | median final f ours/scipy | share f<1e-6 ours/scipy |"
    )
    print(hdr)
    print("|" + "---|" * 10)
    for w in rows:
        sc = f"{w['t_sc']:.3f}" + ("" if w["sc_m"] == w["B"] else f" (extrap. from {w['sc_m']})")
        print(
            f"| {w['B']} | {w['t_ours']:.3f} | {w['compile']:.2f} | {sc} "
            f"| {w['t_sc'] / w['t_ours']:.1f} | {w['ours_evals']:.0f} | {w['sc_evals']:.0f} "
            f"| {w['ours_conv']:.2f}/{w['sc_conv']:.2f} "
            f"| {'/'.join(f'{v:.2g}' for v in w['f'])} "
            f"| {'/'.join(f'{v:.2f}' for v in w['glob'])} |"
        )
    for w in rows:
        print(f"B={w['B']}: n_evals equal to scipy's on the {w['sc_m']} scipy starts: {w['same']}")
    out = {"meta": {**cm.meta(), "problem": f"{N}-D Rosenbrock", "max_evals": MAX_EVALS,
                    "repeats": REPEATS}, "rows": rows}  # fmt: skip

    # One loop pass evaluates one point per search (lanes = B), so the loop runs for as many
    # passes as the longest search has evaluations; the others idle once they are done.
    for w in rows:
        print(f"B={w['B']}: {w['passes']} loop passes, {w['ours_evals'] * w['B']:.0f} useful "
              f"evaluations of {w['passes'] * w['B']} made "
              f"({100 * w['ours_evals'] / w['passes']:.0f} %)")  # fmt: skip
    out["meta"]["wall_s"] = time.perf_counter() - t_start
    out["meta"]["peak_rss_mib"] = cm.peak_rss_mib()
    out["summary"] = summary_rows(cm.as_json(out))
    print(f"wrote {os.path.relpath(cm.write_json('bench_nelder_mead.json', out))}")


if __name__ == "__main__":
    main()
