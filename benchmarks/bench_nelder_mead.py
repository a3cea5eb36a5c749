"""Benchmark: B independent 5-D Rosenbrock searches with jaxgait.nelder_mead, scipy, optimistix.

Run: ``.venv/bin/python benchmarks/bench_nelder_mead.py`` (about 45 s on 2 CPU cores).
The efficiency on the study's objective (useful evaluations per second against C_E's raw
throughput) is benchmarks/bench_nm_efficiency.py.
Starts are uniform in [-2, 2]^5 (seed 0); every method stops on its own tolerance or at
``MAX_EVALS`` / ``MAX_STEPS``. Times are wall-clock seconds, best of ``REPEATS``.
Writes the table to benchmarks/results/bench_nelder_mead.json.
"""

import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from scipy.optimize import minimize, rosen

jax.config.update("jax_enable_x64", True)

from jaxgait._solvers.simplex import nelder_mead  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
import _common as cm  # noqa: E402

N = 5
SIZES = (1, 64, 1024)
REPEATS = 3
MAX_EVALS = 5000  # per search (scipy's default 200 n = 1000 stops many 5-D searches early)
MAX_STEPS = 5000  # optimistix steps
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


solver = optx.NelderMead(rtol=0.0, atol=1e-4)  # absolute tolerances like scipy's defaults


@jax.jit
def run_optx(x0):
    def one(y0):
        sol = optx.minimise(lambda y, _: rosen_j(y), solver, y0, max_steps=MAX_STEPS, throw=False)
        st = sol.stats
        # 2 evaluations per step, n+1 per shrink (its first step evaluates the simplex,
        # counted as a shrink with num_shrinkages starting at -1).
        evals = 2 * st["num_steps"] + (N + 1) * (st["num_shrinkages"] + 1)
        return (
            sol.value,
            rosen_j(sol.value),
            st["num_steps"],
            evals,
            sol.result == optx.RESULTS.successful,
        )

    return jax.vmap(one)(x0)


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

        t = time.perf_counter()
        jax.block_until_ready(run_optx(x0))
        t_ox_first = time.perf_counter() - t
        t_ox, (_, fo, steps, ev, ok) = best_of(run_optx, x0)
        rows.append(
            dict(
                B=B, t_ours=t_ours, compile=t_first - t_ours, ours_evals=ours_evals,
                ours_conv=ours_conv, passes=int(np.max(np.asarray(r.n_evals))),
                t_sc=t_sc, sc_m=m, sc_evals=sc_evals, sc_conv=sc_conv,
                t_ox=t_ox, ox_compile=t_ox_first - t_ox, ox_steps=float(np.mean(steps)),
                ox_evals=float(np.mean(ev)), ox_conv=float(np.mean(np.asarray(ok))),
                f=[np.median(ours_f), np.median(sc_f), np.median(np.asarray(fo))],
                glob=[np.mean(ours_f < 1e-6), np.mean(sc_f < 1e-6), np.mean(np.asarray(fo) < 1e-6)],
                same=same,
            )
        )  # fmt: skip

    hdr = (
        "| B | nelder_mead s | compile s | scipy s | optimistix s | scipy/ours | optx/ours "
        "| evals/search ours | scipy | optx (steps) | stopped on tol ours/scipy/optx "
        "| median final f ours/scipy/optx | share f<1e-6 ours/scipy/optx |"
    )
    print(hdr)
    print("|" + "---|" * 13)
    for w in rows:
        sc = f"{w['t_sc']:.3f}" + ("" if w["sc_m"] == w["B"] else f" (extrap. from {w['sc_m']})")
        print(
            f"| {w['B']} | {w['t_ours']:.3f} | {w['compile']:.2f} | {sc} | {w['t_ox']:.3f} "
            f"| {w['t_sc'] / w['t_ours']:.1f} | {w['t_ox'] / w['t_ours']:.1f} "
            f"| {w['ours_evals']:.0f} | {w['sc_evals']:.0f} | {w['ox_evals']:.0f} "
            f"({w['ox_steps']:.0f}) | {w['ours_conv']:.2f}/{w['sc_conv']:.2f}/{w['ox_conv']:.2f} "
            f"| {'/'.join(f'{v:.2g}' for v in w['f'])} "
            f"| {'/'.join(f'{v:.2f}' for v in w['glob'])} |"
        )
    for w in rows:
        print(f"B={w['B']}: n_evals equal to scipy's on the {w['sc_m']} scipy starts: {w['same']}")
    ox_compile = ", ".join(f"{w['ox_compile']:.2f}" for w in rows)
    print(f"optimistix compile s (B = {SIZES}): {ox_compile}")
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
    print(f"wrote {os.path.relpath(cm.write_json('bench_nelder_mead.json', out))}")


if __name__ == "__main__":
    main()
