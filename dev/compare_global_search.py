"""CMA-ES (evosax) against the study's multistart Nelder-Mead as the global search stage:
which finds lower values of the search objective per evaluation and per CPU-second, and
does CMA-ES find basins that Nelder-Mead misses? (docs/global_search.md)

    PYTHONPATH=/tmp/evosax_pkgs .venv/bin/python dev/compare_global_search.py \
        [--budget 240000] [--seeds 3] [--pop 64] [--out results/global_search.json] \
        [--exact] [--cache DIR] [--methods nm,cma_centre,cma_box]

(About 8 minutes and 490 CPU-seconds on 2 shared cores with --exact, compiles included.)

evosax is not a dependency of jaxgait: install it out of the tree, without touching the
venv's jax (docs/global_search.md, "Reproducing"):

    .venv/bin/pip install --no-deps --target /tmp/evosax_pkgs evosax==0.3.2 flax dotmap \
        msgpack rich PyYAML

Problems: CK and RK, Coulomb on, "paper" and "physical" at 1.0 m/s, CK "paper" and RK
"physical" at 0.5 m/s. Objective: the study's search objective (`jg.objective(33)` with
the constraints tightened by the search margin 0.05, as jaxgait/study/search.py). Every
problem starts from the same information, which is NOT its own optimum: the centre c is
the stored CK, Coulomb-off, "paper" gait at its speed, and the box is the study's
space-filling box around it (search.BOX_HALF, spread 1).

- Method A, Nelder-Mead (the study's): K = 48 starts (c, then a Latin hypercube in the
  box, search.design_starts), adaptive, xatol = fatol = 1e-6, 3000 evaluations each; the
  best 8 end points become lineages, restarted from their end points with fresh simplices
  of relative size 0.2 (search.simplex_at), 3000 evaluations each, round after round,
  until the problem's budget is spent. All problems run in one batched call (the study's
  256 lanes). The multistart runs in chunks of 500 evaluations, each resuming from the
  previous chunk's simplices (same trajectory; the re-evaluation of the simplex, 17
  evaluations per resume, is not counted), to read off its anytime curve.
- Method B, CMA-ES (evosax.algorithms.CMA_ES, default settings) in normalised coordinates
  z (x = c + BOX_HALF z; the period relative: T = T_c (1 + 0.25 z_T)), mean 0 (the
  centre), sigma0 = 0.5, population 64 per problem, all problems' generations evaluated in
  one vmapped call; restarts (same population) when the best of a run has not improved by
  1e-7 relative for 10 + 30 n / lambda generations, or sigma max(D) < 1e-9, or
  cond(C) > 1e14. Two restart rules: from the centre (fresh random key) and from a
  uniform random point of the box. Same evaluation budget per problem as A. Then
  ("+polish") two Nelder-Mead restarts (scale 0.2, 3000 evaluations each) from
  its best, counted apart.
- (Method C, jaxgait's own CMA-ES `jg.cma_es`, "jg_cma_es", was removed with it; its
  numbers in docs/global_search.md came from this script at commit 16c312e.)
  `--methods` picks a subset of the methods; evosax is imported only for
  cma_centre/cma_box.

Reported per method, problem and seed: best value, the best at 25 %, 50 %, 100 % of the
budget, evaluations; per method: wall and process CPU seconds (compilation excluded and
reported apart), evaluations per second. References: the committed study's optimum
(docs/results/friction_study/gaits.json): its exact-constraint criterion C, its search
objective value at its p, and the study's own search best ("stage_best.cross"). Every
method's best is judged without the margin on `jg.evaluate`'s dense grid; with --exact,
`jg.solve_exact` runs from the seed-0 best of NM and of CMA-ES (box restarts).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg
from jaxgait.study.search import BOX_HALF, design_starts, simplex_at


def _evosax_cma():
    """evosax's CMA_ES class, imported only when an evosax method is run."""
    try:
        from evosax.algorithms import CMA_ES
    except ImportError as e:  # pragma: no cover - reported, not handled
        raise SystemExit(
            f"evosax is needed ({e}); see the module docstring: install it into "
            "/tmp/evosax_pkgs and run with PYTHONPATH=/tmp/evosax_pkgs"
        ) from e
    return CMA_ES


ROOT = Path(__file__).resolve().parents[1]
GAITS = ROOT / "docs/results/friction_study/gaits.json"
# (knee, speed [m/s], constraint set); Coulomb friction on for all
PROBLEMS = (
    ("ck", 1.0, "paper"),
    ("rk", 1.0, "paper"),
    ("ck", 1.0, "physical"),
    ("rk", 1.0, "physical"),
    ("ck", 0.5, "paper"),
    ("rk", 0.5, "physical"),
)
N_SAMPLES = 33  # the study's n_samples
MARGIN = 0.05  # the study's search margin
# the study's Nelder-Mead settings (jaxgait/study/config.py)
K_STARTS, LINEAGES, MAX_EVALS, RESTART_SCALE = 48, 8, 3000, 0.2
XATOL = FATOL = 1e-6
RESTART_TOL = 1e-3
LANES = 256
CHUNK = 500  # multistart chunk (evaluations per search per call), for the anytime curve
N_DIM = 16
FRACTIONS = (0.25, 0.5, 1.0)
METHODS = ("nm", "cma_centre", "cma_box")


# ----------------------------------------------------------------------------------
# Problems and coordinates


def problem_args():
    """Stacked (robots, actuators, constraints, speeds), one entry per problem."""
    robots = jg.stack([jg.hydroid(k) for k, _, _ in PROBLEMS])
    acts = jg.stack([jg.hydroid_actuators(True) for _ in PROBLEMS])
    cons = jg.stack([jg.constraint_set(c, margin=MARGIN) for _, _, c in PROBLEMS])
    speeds = jnp.asarray([v for _, v, _ in PROBLEMS])
    return robots, acts, cons, speeds


def centres() -> np.ndarray:
    """(P, 16): the stored CK, Coulomb-off, "paper" gait at each problem's speed."""
    ck = jg.hydroid("ck")
    return np.stack([np.asarray(jg.initial_params(ck, v, False, "paper")) for _, v, _ in PROBLEMS])


def to_x(z, c):
    """Gait parameters from normalised coordinates (design_starts' map, any leading axes)."""
    x = c + BOX_HALF * z
    return x.at[..., 15].set(c[..., 15] * (1.0 + BOX_HALF[15] * z[..., 15]))


def to_z(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    z = (x - c) / BOX_HALF
    z[..., 15] = (x[..., 15] / c[..., 15] - 1.0) / BOX_HALF[15]
    return z


def take(args, idx):
    return jax.tree.map(lambda a: a[jnp.asarray(idx)], args)


def references(f_batch, args) -> list[dict]:
    """The committed study's record of every problem and its search value."""
    recs = json.loads(GAITS.read_text())["records"]
    out = []
    for knee, v, cs in PROBLEMS:
        (r,) = [
            r
            for r in recs
            if r["knee"] == knee
            and r["coulomb"]
            and r["constraints"] == cs
            and abs(r["speed"] - v) < 1e-9
        ]
        out.append(
            {
                "criterion": r["criterion"],
                "penalized": r["penalized"],
                "p": r["p"],
                "study_search_best": r["stage_best"]["cross"],
                "study_search_evals": r["n_evals"],
            }
        )
    p = jnp.asarray([r["p"] for r in out])
    vals = np.asarray(f_batch(p, *args))
    for r, val in zip(out, vals, strict=True):
        r["search_value_at_p"] = float(val)
    return out


def finite(f):
    f = np.asarray(f, float)
    return np.where(np.isfinite(f), f, np.inf)


class Clock:
    """Wall and process-CPU seconds of the timed (compiled) work of one method."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    def __enter__(self):
        self._w, self._c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall += time.perf_counter() - self._w
        self.cpu += time.process_time() - self._c


# ----------------------------------------------------------------------------------
# Method A: the study's multistart Nelder-Mead, within a fixed budget


def _degenerate(x: np.ndarray) -> np.ndarray:
    """(N, 17, 16) simplices with all vertices at x: stop after 17 evaluations."""
    return np.repeat(x[:, None], N_DIM + 1, axis=1)


def nm_call(f, sim, args, max_evals):
    lanes = min(LANES, len(sim))
    res = jg.nelder_mead(
        f,
        jnp.asarray(sim),
        *args,
        lanes=lanes,
        adaptive=True,
        xatol=XATOL,
        fatol=FATOL,
        max_evals=int(max_evals),
    )
    return res


def nm_compile(f, args, c0):
    """Compile the two shapes (multistart, restarts): degenerate simplices, timed."""
    P = len(c0)
    t = {}
    for name, n in (("multistart", K_STARTS), ("restarts", LINEAGES)):
        idx = np.repeat(np.arange(P), n)
        t0 = time.perf_counter()
        r = nm_call(f, _degenerate(c0[idx]), take(args, idx), 1)
        r.f.block_until_ready()
        t[name] = time.perf_counter() - t0
    return t


def run_nm(f, args, c0, budget, seed) -> dict:
    P = len(c0)
    clock = Clock()
    used = np.zeros(P, np.int64)
    curve = []  # (evals per problem (P,), best (P,), wall, cpu) after every call

    def mark(best):
        curve.append((used.copy(), best.copy(), clock.wall, clock.cpu))

    # stage 1: the multistart, in chunks
    starts = np.concatenate(
        [design_starts(c0[i], K_STARTS, 1.0, np.random.default_rng([seed, i])) for i in range(P)]
    )
    idx = np.repeat(np.arange(P), K_STARTS)
    a_ms = take(args, idx)
    sim = simplex_at(starts, 0.05)
    run = np.ones(len(starts), bool)
    end_x, end_f = starts.copy(), np.full(len(starts), np.inf)
    for k in range(-(-MAX_EVALS // CHUNK)):
        cap = min(CHUNK, MAX_EVALS - k * CHUNK) + (N_DIM + 1 if k else 0)
        sim_in = np.where(run[:, None, None], sim, _degenerate(end_x))
        with clock:
            res = nm_call(f, sim_in, a_ms, cap)
            res.f.block_until_ready()
        n = np.asarray(res.n_evals) - (N_DIM + 1 if k else 0)
        np.add.at(used, idx[run], n[run])
        fr = finite(res.f)
        end_x = np.where(run[:, None], np.asarray(res.x), end_x)
        end_f = np.where(run, fr, end_f)
        sim = np.asarray(res.simplex)
        run &= np.asarray(res.result) == 2  # stopped by the evaluation limit: go on
        mark(end_f.reshape(P, K_STARTS).min(1))
        if not run.any():
            break
    ms_f = end_f.reshape(P, K_STARTS)
    order = np.argsort(ms_f, axis=1, kind="stable")[:, :LINEAGES]
    rows = np.arange(P)[:, None]
    lin_x = end_x.reshape(P, K_STARTS, N_DIM)[rows, order]
    lin_f = ms_f[rows, order]
    after_ms = {"evals": used.tolist(), "best": lin_f.min(1).tolist()}

    # stage 2: restart rounds of every lineage until the budget is spent
    idx = np.repeat(np.arange(P), LINEAGES)
    a_rs = take(args, idx)
    settled = [None] * P  # where the study's rule (restart_tol) would have stopped
    rounds = 0
    while True:
        left = budget - used
        act = left >= LINEAGES * 100
        if not act.any():
            break
        cap = int(min(MAX_EVALS, (left[act] // LINEAGES).min()))
        x0 = lin_x.reshape(-1, N_DIM)
        sim_in = np.where(
            np.repeat(act, LINEAGES)[:, None, None], simplex_at(x0, RESTART_SCALE), _degenerate(x0)
        )
        with clock:
            res = nm_call(f, sim_in, a_rs, cap)
            res.f.block_until_ready()
        rounds += 1
        n = np.asarray(res.n_evals).reshape(P, LINEAGES)
        used += np.where(act[:, None], n, 0).sum(1)
        fr = finite(res.f).reshape(P, LINEAGES)
        xr = np.asarray(res.x).reshape(P, LINEAGES, N_DIM)
        better = act[:, None] & (fr < lin_f)
        with np.errstate(invalid="ignore", divide="ignore"):
            gain = np.where(better, (lin_f - fr) / np.abs(lin_f), 0.0)
        lin_x = np.where(better[..., None], xr, lin_x)
        lin_f = np.where(better, fr, lin_f)
        for i in np.flatnonzero(act):
            if settled[i] is None and np.all(np.nan_to_num(gain[i]) < RESTART_TOL):
                settled[i] = {
                    "evals": int(used[i]),
                    "best": float(lin_f[i].min()),
                    "rounds": rounds,
                }
        mark(lin_f.min(1))
    best = lin_f.argmin(1)
    return {
        "best_f": lin_f.min(1).tolist(),
        "best_x": lin_x[np.arange(P), best].tolist(),
        "lineages_x": lin_x.tolist(),
        "lineages_f": lin_f.tolist(),
        "multistart_f": ms_f.tolist(),
        "after_multistart": after_ms,
        "study_rule_settled": settled,
        "restart_rounds": rounds,
        "evals": used.tolist(),
        "wall_s": clock.wall,
        "cpu_s": clock.cpu,
        "curve": [(u.tolist(), b.tolist(), w, c) for u, b, w, c in curve],
    }


# ----------------------------------------------------------------------------------
# Method B: CMA-ES (evosax), all problems' generations in one vmapped call


class CMA:
    """evosax's CMA-ES over P problems at once, with restarts, run `gens` generations
    per compiled call (lax.scan); the best of every generation is returned."""

    def __init__(self, f, pop, sigma0, restart, gens=25):
        self.es = _evosax_cma()(population_size=pop, solution=jnp.zeros(N_DIM))
        self.params = self.es.default_params.replace(std_init=jnp.asarray(sigma0))
        self.pop, self.restart, self.gens = pop, restart, gens
        self.stall_gens = 10 + math.ceil(30 * N_DIM / pop)
        f_pop = jax.vmap(f, in_axes=(0, None, None, None, None))  # one problem's population
        self.f_all = jax.vmap(f_pop)  # every problem
        self._chunk = jax.jit(self._run_chunk)

    def _init_states(self, key, mean):
        P = mean.shape[0]
        return jax.vmap(self.es.init, in_axes=(0, 0, None))(
            jax.random.split(key, P), mean, self.params
        )

    def init(self, key, P):
        k1, k2 = jax.random.split(key)
        return {
            "key": k2,
            "state": self._init_states(k1, jnp.zeros((P, N_DIM))),
            "ref": jnp.full(P, jnp.inf),  # best of the run at its last real improvement
            "stall": jnp.zeros(P, jnp.int32),
            "best_f": jnp.full(P, jnp.inf),
            "best_z": jnp.zeros((P, N_DIM)),
            "run_best": jnp.full(P, jnp.inf),
            "restarts": jnp.zeros(P, jnp.int32),
        }

    def _step(self, carry, _, args, c0):
        es, params = self.es, self.params
        key, k_ask, k_tell, k_new, k_mean = jax.random.split(carry["key"], 5)
        P = c0.shape[0]
        z, state = jax.vmap(es.ask, in_axes=(0, 0, None))(
            jax.random.split(k_ask, P), carry["state"], params
        )
        fit = self.f_all(to_x(z, c0[:, None]), *args)
        fit = jnp.where(jnp.isfinite(fit), fit, jnp.inf)
        state, _ = jax.vmap(es.tell, in_axes=(0, 0, 0, 0, None))(
            jax.random.split(k_tell, P), z, fit, state, params
        )
        i = jnp.argmin(fit, axis=1)
        g_best = fit[jnp.arange(P), i]
        g_z = z[jnp.arange(P), i]
        better = g_best < carry["best_f"]
        best_f = jnp.where(better, g_best, carry["best_f"])
        best_z = jnp.where(better[:, None], g_z, carry["best_z"])
        run_best = jnp.minimum(carry["run_best"], g_best)
        real = run_best < carry["ref"] * (1 - 1e-7)
        ref = jnp.where(real, run_best, carry["ref"])
        stall = jnp.where(real, 0, carry["stall"] + 1)
        spread = state.std * jnp.max(state.D, axis=1)
        cond = (jnp.max(state.D, axis=1) / jnp.min(state.D, axis=1)) ** 2
        again = (stall > self.stall_gens) | (spread < 1e-9) | (cond > 1e14)
        if self.restart == "centre":
            mean = jnp.zeros((P, N_DIM))
        else:  # a uniform random point of the box
            mean = jax.random.uniform(k_mean, (P, N_DIM), minval=-1.0, maxval=1.0)
        fresh = self._init_states(k_new, mean)
        state = jax.tree.map(
            lambda a, b: jnp.where(again.reshape((P,) + (1,) * (a.ndim - 1)), a, b), fresh, state
        )
        carry = {
            "key": key,
            "state": state,
            "ref": jnp.where(again, jnp.inf, ref),
            "stall": jnp.where(again, 0, stall),
            "best_f": best_f,
            "best_z": best_z,
            "run_best": jnp.where(again, jnp.inf, run_best),
            "restarts": carry["restarts"] + again,
        }
        return carry, best_f

    def _run_chunk(self, carry, args, c0):
        return jax.lax.scan(lambda c, _: self._step(c, _, args, c0), carry, None, length=self.gens)

    def compile(self, carry, args, c0) -> float:
        t0 = time.perf_counter()
        self._chunk = self._chunk.lower(carry, args, jnp.asarray(c0)).compile()
        return time.perf_counter() - t0

    def run(self, args, c0, budget, seed) -> dict:
        P = len(c0)
        c0j = jnp.asarray(c0)
        carry = self.init(jax.random.key(seed), P)
        n_calls = budget // (self.pop * self.gens)
        clock = Clock()
        per_gen, walls = [], []
        for _ in range(n_calls):
            with clock:
                carry, bests = self._chunk(carry, args, c0j)
                bests = np.asarray(bests)
            per_gen.append(bests)
            walls.append((clock.wall, clock.cpu))
        per_gen = finite(np.concatenate(per_gen))  # (gens, P)
        evals = self.pop * self.gens * n_calls
        g_idx = np.arange(self.gens, len(per_gen) + 1, self.gens) - 1
        curve = [
            ([int(self.pop * (g + 1))] * P, per_gen[g].tolist(), w, c)
            for g, (w, c) in zip(g_idx, walls, strict=True)
        ]
        best_z = np.asarray(carry["best_z"])
        return {
            "best_f": finite(carry["best_f"]).tolist(),
            "best_x": np.asarray(to_x(jnp.asarray(best_z), c0j)).tolist(),
            "restarts": np.asarray(carry["restarts"]).tolist(),
            "evals": [evals] * P,
            "wall_s": clock.wall,
            "cpu_s": clock.cpu,
            "curve": curve,
        }


def polish(f, args, x, rounds=2) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Nelder-Mead restarts (scale 0.2, 3000 evaluations) from x (P, 16)."""
    P = len(x)
    x = np.asarray(x, float)
    fx = np.full(P, np.inf)
    used = np.zeros(P, np.int64)
    t0 = time.perf_counter()
    for _ in range(rounds):
        res = nm_call(f, simplex_at(x, RESTART_SCALE), args, MAX_EVALS)
        fr = finite(res.f)
        used += np.asarray(res.n_evals)
        better = fr < fx
        x = np.where(better[:, None], np.asarray(res.x), x)
        fx = np.where(better, fr, fx)
    return x, fx, used, time.perf_counter() - t0


# ----------------------------------------------------------------------------------
# Reading the runs


def anytime(run: dict, budget: int) -> list[list[float]]:
    """(P, len(FRACTIONS)) best value at each fraction of the budget (inf: none yet)."""
    P = len(run["best_f"])
    out = np.full((P, len(FRACTIONS)), np.inf)
    for used, best, _, _ in run["curve"]:
        for j, q in enumerate(FRACTIONS):
            ok = np.asarray(used) <= q * budget
            out[:, j] = np.where(ok, np.minimum(out[:, j], best), out[:, j])
    return out.tolist()


def time_to(run: dict, target: np.ndarray) -> list[float | None]:
    """Per problem, the process-CPU seconds (all problems together) at which the run's
    best first came within 1 % of `target` (None: never)."""
    out = [None] * len(target)
    for _, best, _, cpu in run["curve"]:
        for i, b in enumerate(best):
            if out[i] is None and b <= target[i] * 1.01:
                out[i] = cpu
    return out


def dense_check(xs: np.ndarray) -> dict[str, np.ndarray]:
    """C, feasibility and largest violation of gaits xs (N, P, 16) with the exact
    (margin-free) constraint sets and `jg.evaluate`'s dense check grid, as the study's
    final check judges its lineages."""
    robots, acts, _, speeds = problem_args()
    cons = jg.stack([jg.constraint_set(c) for _, _, c in PROBLEMS])
    ev = jg.evaluate_many(robots, acts, jnp.asarray(xs), speeds, N_SAMPLES, cons, traces=False)
    return {k: np.asarray(getattr(ev, k)) for k in ("criterion", "feasible", "max_violation")}


def exact_solves(xs: np.ndarray) -> list[dict]:
    """`jg.solve_exact` (the study's exact stage) from each problem's gait xs (P, 16)."""
    out = []
    for (knee, v, cs), x in zip(PROBLEMS, xs, strict=True):
        t0, c0 = time.perf_counter(), time.process_time()
        r = jg.solve_exact(jg.hydroid(knee), jg.hydroid_actuators(True), np.asarray(x), v, cs)
        out.append(
            {
                "criterion": float(r.criterion),
                "certified": bool(r.certified),
                "p": np.asarray(r.p).tolist(),
                "wall_s": time.perf_counter() - t0,
                "cpu_s": time.process_time() - c0,
            }
        )
    return out


def fmt(v, nd=2):
    if v is None:
        return "-"
    if not np.isfinite(v):
        return "inf"
    return f"{v:.{nd}f}" if abs(v) < 1e5 else f"{v:.2e}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--budget", type=int, default=240_000, help="evaluations per problem")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--pop", type=int, default=64, help="CMA-ES population per problem")
    ap.add_argument("--sigma", type=float, default=0.5, help="CMA-ES sigma0 (box units)")
    ap.add_argument("--out", default=str(ROOT / "results/global_search.json"))
    ap.add_argument("--cache", default=None, help="persistent compilation cache folder")
    ap.add_argument(
        "--exact",
        action="store_true",
        help="also solve exactly (jg.solve_exact) from the seed-0 best of nm and cma_box "
        "(those run)",
    )
    ap.add_argument(
        "--methods",
        default=",".join(METHODS),
        help=f"comma-separated subset of {','.join(METHODS)} (cma_*: evosax)",
    )
    a = ap.parse_args()
    methods = tuple(m for m in METHODS if m in a.methods.split(","))
    unknown = set(a.methods.split(",")) - set(METHODS)
    if unknown or not methods:
        ap.error(f"--methods: unknown {sorted(unknown)}; choose from {METHODS}")
    if a.budget < K_STARTS * MAX_EVALS:
        print(f"note: a budget under {K_STARTS * MAX_EVALS} cuts Nelder-Mead's multistart short")
    if a.cache:
        jg.enable_compilation_cache(a.cache)
    load0 = os.getloadavg()
    P = len(PROBLEMS)
    f = jg.objective(N_SAMPLES)  # = jaxgait.study.search.search_objective(33)
    f_batch = jax.jit(jax.vmap(f))
    args = problem_args()
    c0 = centres()
    refs = references(f_batch, args)
    centre_vals = np.asarray(f_batch(jnp.asarray(c0), *args)).tolist()

    compile_s = {}
    if "nm" in methods:
        t = nm_compile(f, args, c0)
        compile_s.update({f"nm_{k}": v for k, v in t.items()})
    cmas = {
        name: CMA(f, a.pop, a.sigma, rule)
        for name, rule in (("cma_centre", "centre"), ("cma_box", "box"))
        if name in methods
    }
    for name, cma in cmas.items():
        compile_s[name] = cma.compile(cma.init(jax.random.key(0), P), args, c0)
    if cmas:
        t0 = time.perf_counter()
        polish(f, args, c0, rounds=1)
        compile_s["polish"] = time.perf_counter() - t0  # compile + one short polish
    print("compile [s]:", {k: round(v, 1) for k, v in compile_s.items()}, flush=True)

    runs = {m: [] for m in methods}
    for seed in range(a.seeds):
        if "nm" in methods:
            runs["nm"].append(run_nm(f, args, c0, a.budget, seed))
        for name, cma in cmas.items():
            r = cma.run(args, c0, a.budget, seed)
            x, fx, used, dt = polish(f, args, np.asarray(r["best_x"]))
            r["polish"] = {
                "best_f": np.minimum(fx, r["best_f"]).tolist(),
                "x": x.tolist(),
                "evals": used.tolist(),
                "wall_s": dt,
            }
            runs[name].append(r)
        line = "  ".join(
            f"{m}: " + " ".join(fmt(v, 1) for v in runs[m][-1]["best_f"]) for m in methods
        )
        print(f"seed {seed}: {line}", flush=True)

    # the best gaits judged without margin on the dense grid; optional exact solves
    t0 = time.perf_counter()
    for m in methods:
        for r in runs[m]:
            xb = [r["best_x"]] + ([r["polish"]["x"]] if "polish" in r else [])
            chk = dense_check(np.asarray(xb))
            r["dense"] = {k: v[0].tolist() for k, v in chk.items()}
            if "polish" in r:
                r["polish"]["dense"] = {k: v[1].tolist() for k, v in chk.items()}
    print(f"dense checks: {time.perf_counter() - t0:.1f} s (with compilation)", flush=True)
    if a.exact:
        for m in [m for m in ("nm", "cma_box") if m in methods]:
            r = runs[m][0]
            r["exact"] = exact_solves(
                np.asarray(r["polish"]["x"] if "polish" in r else r["best_x"])
            )
            print(
                f"exact solves from {m}: " + " ".join(fmt(e["criterion"]) for e in r["exact"]),
                flush=True,
            )

    # the best value any method reached, per problem: the target of time_to
    best_any = np.min([[r["best_f"] for r in runs[m]] for m in methods], axis=(0, 1))
    summary = {"problems": [], "methods": {}}
    for m in methods:
        rs = runs[m]
        ev = sum(sum(r["evals"]) for r in rs)
        summary["methods"][m] = {
            "wall_s": [r["wall_s"] for r in rs],
            "cpu_s": [r["cpu_s"] for r in rs],
            "evals_per_wall_s": ev / sum(r["wall_s"] for r in rs),
            "evals_per_cpu_s": ev / sum(r["cpu_s"] for r in rs),
        }
        for r in rs:
            r["anytime"] = anytime(r, a.budget)
            r["cpu_to_1pct_of_best_any"] = time_to(r, best_any)
    for i, (knee, v, cs) in enumerate(PROBLEMS):
        row = {
            "knee": knee,
            "speed": v,
            "constraints": cs,
            "coulomb": True,
            "centre_value": centre_vals[i],
            **{
                k: refs[i][k]
                for k in (
                    "criterion",
                    "search_value_at_p",
                    "study_search_best",
                    "study_search_evals",
                )
            },
        }
        for m in methods:
            rs = runs[m]
            row[m] = {
                "best": [r["best_f"][i] for r in rs],
                "anytime": [r["anytime"][i] for r in rs],
                "evals": [r["evals"][i] for r in rs],
                "cpu_to_1pct": [r["cpu_to_1pct_of_best_any"][i] for r in rs],
                "C_dense": [r["dense"]["criterion"][i] for r in rs],
                "feasible": [r["dense"]["feasible"][i] for r in rs],
            }
            if "exact" in rs[0]:
                row[m]["exact_seed0"] = {
                    k: rs[0]["exact"][i][k] for k in ("criterion", "certified")
                }
            if m != "nm":
                row[m]["polished"] = [r["polish"]["best_f"][i] for r in rs]
                row[m]["polish_evals"] = [r["polish"]["evals"][i] for r in rs]
                row[m]["restarts"] = [r["restarts"][i] for r in rs]
                row[m]["polished_C_dense"] = [r["polish"]["dense"]["criterion"][i] for r in rs]
                row[m]["polished_feasible"] = [r["polish"]["dense"]["feasible"][i] for r in rs]
        # distinct gaits: distance (box units, max norm) of each CMA best to NM's best
        # and to the nearest of NM's 8 lineages, per seed
        for m in methods if "nm" in methods else ():
            if m == "nm":
                continue
            d_best, d_lin = [], []
            for rn, rc in zip(runs["nm"], runs[m], strict=True):
                zc = to_z(np.asarray(rc["best_x"][i]), c0[i])
                zn = to_z(np.asarray(rn["best_x"][i]), c0[i])
                zl = to_z(np.asarray(rn["lineages_x"][i]), c0[i][None])
                d_best.append(float(np.max(np.abs(zc - zn))))
                d_lin.append(float(np.min(np.max(np.abs(zl - zc), axis=1))))
            row[m]["dist_to_nm_best"] = d_best
            row[m]["dist_to_nearest_nm_lineage"] = d_lin
        zs = to_z(np.asarray(refs[i]["p"]), c0[i])
        row["dist_study_p"] = {
            m: [
                float(np.max(np.abs(to_z(np.asarray(r["best_x"][i]), c0[i]) - zs))) for r in runs[m]
            ]
            for m in methods
        }
        summary["problems"].append(row)

    load1 = os.getloadavg()
    out = {
        "settings": vars(a)
        | {
            "problems": PROBLEMS,
            "n_samples": N_SAMPLES,
            "margin": MARGIN,
            "K": K_STARTS,
            "lineages": LINEAGES,
            "max_evals": MAX_EVALS,
            "restart_scale": RESTART_SCALE,
            "chunk": CHUNK,
            "methods": methods,
        },
        "machine": {
            "cpus": os.cpu_count(),
            "jax": jax.__version__,
            "loadavg_start": load0,
            "loadavg_end": load1,
        },
        "compile_s": compile_s,
        "centres": c0.tolist(),
        "summary": summary,
        "runs": runs,
    }
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    print_table(summary, methods)
    print(f"load average at start {load0}, at end {load1}; results: {a.out}")


def print_table(summary, methods):
    def med(xs):
        return float(np.median(xs))

    print("\nbest search-objective value C_E (margin 0.05): median over seeds [min, max]")
    head = (
        "| problem | study C | C_E at study p | study search best | method | best | "
        "25 % | 50 % | 100 % | +polish | CPU s to 1 % |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for row in summary["problems"]:
        name = f"{row['knee'].upper()} {row['constraints']} {row['speed']:g}"
        for j, m in enumerate(methods):
            r = row[m]
            b = r["best"]
            at = np.asarray(r["anytime"])
            pol = fmt(med(r["polished"])) if "polished" in r else "-"
            tt = [t for t in r["cpu_to_1pct"] if t is not None]
            tts = f"{med(tt):.1f} ({len(tt)}/{len(b)})" if tt else f"- (0/{len(b)})"
            lead = (
                f"| {name} | {fmt(row['criterion'])} | {fmt(row['search_value_at_p'])} | "
                f"{fmt(row['study_search_best'])} "
                if j == 0
                else "| | | | "
            )
            print(
                lead
                + f"| {m} | {fmt(med(b))} [{fmt(min(b))}, {fmt(max(b))}] | "
                + " | ".join(fmt(med(at[:, k])) for k in range(len(FRACTIONS)))
                + f" | {pol} | {tts} |"
            )
    print("\nper method: CPU s per seed (all 6 problems), evaluations per CPU s / per wall s")
    for m, s in summary["methods"].items():
        print(
            f"  {m}: cpu {[round(x, 1) for x in s['cpu_s']]}, wall "
            f"{[round(x, 1) for x in s['wall_s']]}, {s['evals_per_cpu_s']:.0f} evals/cpu-s, "
            f"{s['evals_per_wall_s']:.0f} evals/wall-s"
        )
    print(
        "\nthe best gaits without margin (dense grid): C median [feasible/seeds]; polished; "
        "exact solve from seed 0 (certified)"
    )
    for row in summary["problems"]:
        name = f"{row['knee'].upper()} {row['constraints']} {row['speed']:g}"
        parts = []
        for m in methods:
            r = row[m]
            txt = f"{m} {fmt(med(r['C_dense']))} [{sum(r['feasible'])}/{len(r['feasible'])}]"
            if "polished_C_dense" in r:
                txt += (
                    f", pol {fmt(med(r['polished_C_dense']))} "
                    f"[{sum(r['polished_feasible'])}/{len(r['polished_feasible'])}]"
                )
            if "exact_seed0" in r:
                e = r["exact_seed0"]
                txt += f", exact {fmt(e['criterion'])}{'' if e['certified'] else ' (uncert.)'}"
            parts.append(txt)
        print(f"  {name} (study C {fmt(row['criterion'])}): " + "; ".join(parts))
    if "nm" not in methods or len(methods) < 2:
        return
    print("\ndistance (box units, max norm) of the CMA best to NM's best / nearest lineage")
    for row in summary["problems"]:
        name = f"{row['knee'].upper()} {row['constraints']} {row['speed']:g}"
        parts = [
            f"{m}: "
            + ",".join(f"{d:.2f}" for d in row[m]["dist_to_nm_best"])
            + " / "
            + ",".join(f"{d:.2f}" for d in row[m]["dist_to_nearest_nm_lineage"])
            for m in methods
            if m != "nm" and "dist_to_nm_best" in row[m]
        ]
        print(f"  {name}: " + "; ".join(parts))


if __name__ == "__main__":
    main()
