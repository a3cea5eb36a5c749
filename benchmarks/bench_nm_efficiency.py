"""Benchmark: how much of C_E's raw throughput the batched Nelder-Mead turns into search.

Run: ``.venv/bin/python benchmarks/bench_nm_efficiency.py`` (``--quick``: B = 512,
max_evals = 300). On the study's objective (``_penalized`` with 33 samples, the 104 problems
of the friction study: CK/RK x Coulomb off/on x "paper"/"physical" with
margin 0.05 x 13 speeds 0.2..1.4, starts ``jg.initial_params`` perturbed by 5 %), B searches
with ``adaptive=True, xatol=fatol=1e-6, max_evals=3000`` run with

- ``jg.nelder_mead`` (one evaluation per lane per pass), with ``lanes = B`` ("new") and
  with a queue (``lanes < B``, "new, lanes=B/4");
- RAW: ``jit(vmap(objective))`` on a (L, 16) batch, evaluations/s.

The lockstep solver that ``jg.nelder_mead`` replaced ("old" in benchmarks/results/ and
docs/nelder_mead.md) was timed here too until it was removed: ``_nm_lockstep.py`` in
this folder, added in commit 099b0ad and unchanged until its last commit, 16c312e.

Useful evaluations/s = sum(n_evals) / wall (the evaluations scipy would make). Compile time
is excluded: each solver is first called with max_evals = 40 (same program: the limits are
traced), then timed on one full call. Writes bench_nm_efficiency.json (to _common.RESULTS).
"""

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg
from jaxgait._gait.search_objective import _penalized
from jaxgait.study.run import Problem, problem_batch

sys.path.insert(0, os.path.dirname(__file__))
import _common as cm  # noqa: E402

N_SAMPLES = 33
OPTS = dict(adaptive=True, xatol=1e-6, fatol=1e-6)
RAW_PASSES = 100


def objective(x, robot, act, cons, speed):
    return _penalized(robot, act, cons, x, speed, N_SAMPLES)


def problems():
    return [
        Problem(knee, r, r, coulomb, cset, float(v))
        for knee, r in (("ck", 0.0), ("rk", 0.05))
        for coulomb in (False, True)
        for cset in ("paper", "physical")
        for v in np.round(np.arange(0.2, 1.41, 0.1), 2)
    ]


def batch(B, seed=0):
    """B searches: problem b % 104, start initial_params x (1 + 0.05 N(0, 1))."""
    probs = problems()
    pick = [probs[b % len(probs)] for b in range(B)]
    args = problem_batch(pick, margin=0.05)
    base = {p: np.asarray(jg.initial_params(jg.hydroid(p.knee, r1=p.r1, r2=p.r2), p.speed))
            for p in probs}  # fmt: skip
    x0 = np.stack([base[p] for p in pick])
    x0 = x0 * (1 + 0.05 * np.random.default_rng(seed).normal(size=x0.shape))
    return jnp.asarray(x0), args


def timed(fn):
    """(wall s, process CPU s, output) of one call."""
    t, c = time.perf_counter(), time.process_time()
    out = jax.block_until_ready(fn())
    return time.perf_counter() - t, time.process_time() - c, out


_RAW = {}


def raw_loop(passes):
    """jit of a fori_loop of `passes` vmapped C_E evaluations: the solver's loop without the
    solver (the points move by 1e-9 per pass so that nothing is hoisted out of the loop)."""
    if passes not in _RAW:

        @jax.jit
        def loop(x0, args):
            def body(i, acc):
                return acc + jax.vmap(objective)(x0 + 1e-9 * i, *args)

            return jax.lax.fori_loop(0, passes, body, jnp.zeros(x0.shape[0]))

        _RAW[passes] = loop
    return _RAW[passes]


def raw_rate(x0, args, passes=RAW_PASSES):
    """C_E evaluations per wall second and per CPU second on a (L, 16) batch, in a loop."""
    fn = raw_loop(passes)
    jax.block_until_ready(fn(x0, args))
    t, c, _ = timed(lambda: fn(x0, args))
    n = passes * x0.shape[0]
    return n / t, n / c


def run(solver, x0, args, max_evals, **kw):
    """(compile + 40-evaluation call s, full-run wall s, CPU s, result)."""
    t_c, _, _ = timed(lambda: solver(objective, x0, *args, max_evals=40, **OPTS, **kw))
    t, c, r = timed(lambda: solver(objective, x0, *args, max_evals=max_evals, **OPTS, **kw))
    return t_c, t, c, r


def summary_rows(result):
    """Rows of `make bench`'s summary table (benchmarks/run_all.py) from this script's JSON."""
    return [
        cm.row(
            f"NM on C_E useful evals/s, {w['B']} searches, {w['solver']}",
            w["useful_per_s"],
            w["raw_per_s"],
            w["eff"],
            f"baseline: raw jit(vmap(C_E)) in a loop at batch {w['lanes']}; ratio = share "
            f"of raw ({w['eff_cpu']:.2f} by CPU time); max_evals {w['max_evals']}",
        )
        for w in result.get("rows", [])
    ]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--max-evals", type=int, default=3000)
    ap.add_argument("--quick", action="store_true", help="B = 512, max_evals = 300")
    a = ap.parse_args()
    sizes, max_evals = ([512], 300) if a.quick else (a.sizes, a.max_evals)
    print(f"C_E ({N_SAMPLES} samples), adaptive, xatol=fatol=1e-6, max_evals={max_evals}, "
          f"{jax.devices()[0]}; {cm.uptime()}")  # fmt: skip
    rows, same = [], {}
    for B in sizes:
        x0, args = batch(B)
        variants = [
            ("new", jg.nelder_mead, {}, B, max_evals),
            ("new, lanes=B/4", jg.nelder_mead, {"lanes": B // 4}, B // 4, max_evals),
        ]
        res = {}
        for name, solver, kw, L, me in variants:
            sub = (x0[:L], jax.tree.map(lambda v, L=L: v[:L], args))
            raw0 = raw_rate(*sub)
            t_c, t, c, r = run(solver, x0, args, me, **kw)
            raw1 = raw_rate(*sub)
            raw_w, raw_c = (raw0[0] + raw1[0]) / 2, (raw0[1] + raw1[1]) / 2
            useful = int(np.sum(np.asarray(r.n_evals, np.int64)))
            res[name] = r
            row = dict(B=B, solver=name, lanes=L, max_evals=me, compile_s=t_c, wall_s=t,
                       cpu_s=c, useful=useful, useful_per_s=useful / t, raw_per_s=raw_w,
                       raw_per_s_range=[raw0[0], raw1[0]], eff=useful / t / raw_w,
                       eff_cpu=useful / c / raw_c,
                       converged=float(np.mean(np.asarray(r.converged))),
                       median_f=float(np.median(np.asarray(r.f))),
                       mean_evals=useful / B)  # fmt: skip
            rows.append(row)
            print(f"B={B} {name:>15} (max_evals {me}): {t:7.2f} s, compile+40 evals "
                  f"{t_c:5.1f} s, {useful / t / 1e3:6.1f} k useful evals/s; raw C_E at {L} "
                  f"{raw_w / 1e3:6.1f} k/s ({raw0[0] / 1e3:.0f}..{raw1[0] / 1e3:.0f}) -> "
                  f"{100 * row['eff']:5.1f} % of raw ({100 * row['eff_cpu']:5.1f} % by CPU "
                  f"time); converged {row['converged']:.2f}, mean n_evals {useful / B:.0f}",
                  flush=True)  # fmt: skip
        same[B] = all(
            np.array_equal(np.asarray(getattr(res["new"], k)),
                           np.asarray(getattr(res["new, lanes=B/4"], k)))
            for k in ("simplex", "simplex_f", "n_evals", "n_iters"))  # fmt: skip
        print(f"B={B}: results with lanes=B/4 bit-identical to lanes=B: {same[B]}")
        get = lambda name, B=B: next(w for w in rows if w["B"] == B and w["solver"] == name)
        n_new, n_q = get("new"), get("new, lanes=B/4")
        print(f"B={B}: new/raw {n_new['eff']:.2f} (queue {n_q['eff']:.2f})", flush=True)
    meta = {**cm.meta(), "max_evals": max_evals, **OPTS,
            "uptime_end": cm.uptime(), "identical_lanes": same}  # fmt: skip
    out = {"meta": meta, "rows": rows}
    print(f"wrote {os.path.relpath(cm.write_json('bench_nm_efficiency.json', out))}")


if __name__ == "__main__":
    main()
