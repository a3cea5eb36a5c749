"""The study's global search: many starts per problem, restarts until they stop
improving, and cross-seeding over the whole pool of problems until no problem changes.

Every problem keeps `lineages` independent lineages: a lineage is a search that began
at its own start (a space-filling design around the stored starting gait, or another
problem's best gait moved to this speed) and is then restarted from its end point with
a fresh simplex, round after round. The convergence evidence of a problem is read off
its lineages: how many independent ones end within `agree_tol` of the best, and how
much the last restart round improved the best.

Stages (docs/study.md, "How the search works"):
1. multistart: `starts` searches per problem from a Latin hypercube in a box of
   plausible gaits around the stored start (the first is the stored start itself);
   the best `lineages` become the problem's lineages.
2. restarts: every lineage of an unsettled problem restarts from its end point; a
   problem settles when a round improves its best by less than `restart_tol` (and its
   lineages agree, or stop improving too), or after `restart_rounds` rounds.
3. cross-seeding: every problem's best gait, moved to each other problem's speed, is
   scored on that problem's objective; where it beats the problem's best, the best
   three distinct candidates replace the problem's worst lineages and stage 2 runs
   again for the problems that changed. Repeated until no problem changes (at most
   `cross_rounds` times). Since a Coulomb-on gait costs less with Coulomb off and a
   "physical" gait satisfies the "paper" set, this is also what removes dominance
   violations.

The work is cut into solver calls of exactly `batch` searches (one compiled shape),
each memoised in the checkpoint under a key fixed by the config: a resumed run replays
the same sequence, reading finished calls back instead of computing them.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg

#: Half-widths of the box of the space-filling design around the stored start
#: (xH0, zH0 [m], a60 [rad], b_i1 [rad], a_i2 [rad], T relative), scaled by start_spread.
BOX_HALF = np.array([0.08, 0.04, 0.15] + [0.6] * 6 + [1.5] * 6 + [0.25])
# Where a lineage's start came from. (Records of studies run with the CMA-ES stage, since
# removed, may name "cmaes" as their source: a record keeps the name, not the index.)
ORIGINS = ("table", "design", "cross", "stored")
# A solver call of at most SMALL_BATCH searches runs on SMALL_LANES lanes: every lane is
# evaluated at every pass, so a round of a few restarts on the large shape's lanes would
# cost as much as a full one.
SMALL_BATCH = 64
SMALL_LANES = 32


def latin_hypercube(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """n points in [-1, 1]^d, one per stratum of every coordinate (jittered)."""
    u = (np.stack([rng.permutation(n) for _ in range(d)], axis=1) + rng.random((n, d))) / n
    return 2.0 * u - 1.0


def design_starts(p0: np.ndarray, n: int, spread: float, rng) -> np.ndarray:
    """(n, 16) starts: p0, then n - 1 Latin-hypercube points in the box around it."""
    if n == 1:
        return p0[None].copy()
    u = latin_hypercube(rng, n - 1, 16)
    pts = p0[None] + spread * BOX_HALF[None] * u
    pts[:, 15] = p0[15] * (1.0 + spread * BOX_HALF[15] * u[:, 15])
    return np.concatenate([p0[None], pts])


def move_to_speed(x: np.ndarray, v_from, v_to) -> np.ndarray:
    """A gait found at speed v_from moved to v_to: same step length v T, so the same
    path in normalised time walked faster or slower (T scaled by v_from / v_to)."""
    out = np.array(x, dtype=float, copy=True)
    out[..., 15] *= np.asarray(v_from) / np.asarray(v_to)
    return out


def simplex_at(x0: np.ndarray, scale: float) -> np.ndarray:
    """(N, 17, 16) initial simplices: x0 and, per coordinate k, x0 with x_k scaled by
    1 + scale (set to 0.005 scale where x_k = 0). scale = 0.05 is scipy's simplex
    (`jg.initial_simplex`); the restarts use a larger one (`restart_scale`): on the study's
    problems it escapes the kinks of the penalty where a restart at 0.05 stalls."""
    if scale == 0.05:
        return np.asarray(jg.initial_simplex(jnp.asarray(x0)))
    x0 = np.asarray(x0, dtype=float)
    bumped = np.where(x0 != 0, (1 + scale) * x0, 0.005 * scale)
    sim = np.repeat(x0[:, None], 17, axis=1)
    k = np.arange(16)
    sim[:, k + 1, k] = bumped
    return sim


@dataclasses.dataclass
class Lineages:
    """K lineages per problem: end points x (P, K, 16), their objective values f
    (P, K), where each began (origin (P, K), index into ORIGINS; source (P, K): the
    problem a "cross" start came from, else -1)."""

    x: np.ndarray
    f: np.ndarray
    origin: np.ndarray
    source: np.ndarray

    @property
    def best(self) -> np.ndarray:
        return np.argmin(self.f, axis=1)

    @property
    def best_f(self) -> np.ndarray:
        return self.f.min(axis=1)

    @property
    def best_x(self) -> np.ndarray:
        return self.x[np.arange(len(self.x)), self.best]

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}{k}": v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_arrays(cls, arrays, prefix: str) -> Lineages:
        return cls(**{k: np.array(arrays[f"{prefix}{k}"]) for k in ("x", "f", "origin", "source")})


def _finite(f: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(f), f, np.inf)


def relative_gain(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(old - new) / |old|, 0 where both are infinite, 1 where old alone is."""
    with np.errstate(invalid="ignore", divide="ignore"):
        g = (old - new) / np.maximum(np.abs(old), 1e-300)
    g = np.where(np.isfinite(old), g, np.where(np.isfinite(new), 1.0, 0.0))
    return np.nan_to_num(g, nan=0.0)


class Solver:
    """Runs Nelder-Mead over lists of (problem index, start) in calls of exactly `batch`
    searches, each memoised in the checkpoint (`ckpt.arrays`, saved after every call)."""

    def __init__(self, problems, batch_args, cfg, ckpt, report: Callable | None = None):
        self.problems = problems
        self.args = batch_args  # robots, actuators, constraints, speeds: leading axis P
        self.cfg = cfg
        self.ckpt = ckpt
        self.report = report or (lambda *a, **k: None)
        self.f = search_objective(cfg.n_samples)
        self.n_evals = np.zeros(len(problems), np.int64)
        self.seconds = 0.0  # wall time in finished (not memoised) solver calls
        self.evals_timed = 0

    def _take(self, idx):
        return jax.tree.map(lambda a: a[jnp.asarray(idx)], self.args)

    def minimize(self, tag: str, idx: np.ndarray, x0: np.ndarray, max_evals: int,
                 scale: float = 0.05):  # fmt: skip
        """End points (N, 16), values (N,) and evaluations (N,) of N searches, each from
        the simplex of relative size `scale` at its start (`simplex_at`)."""
        n, Q, L = len(idx), self.cfg.batch, min(self.cfg.lanes, self.cfg.batch)
        if n <= SMALL_BATCH < Q:  # few searches: a second, small compiled shape
            Q, L = SMALL_BATCH, min(L, SMALL_LANES)
        n_calls = max(1, -(-n // Q))
        pad = n_calls * Q - n
        # a prescribed step length fixes T = L0 / v: every vertex has that period, so
        # every point the search makes has it too (its moves are affine combinations)
        x0 = np.stack([self.problems[i].fit(x) for i, x in zip(idx, x0, strict=True)])
        sim = np.array(simplex_at(x0, scale))
        fixed = np.array([self.problems[i].prescribed_step > 0 for i in idx])
        sim[fixed, :, 15] = x0[fixed, None, 15]
        # padding: degenerate simplices (all vertices equal) stop after their first
        # n + 1 evaluations (both tolerances hold at once)
        sim = np.concatenate([sim, np.repeat(sim[:1, :1], pad, axis=0).repeat(17, axis=1)])
        idx_p = np.concatenate([idx, np.full(pad, idx[0])])
        xs, fs, ns = [], [], []
        for k in range(n_calls):
            key = f"{tag}#{k}"
            sl = slice(k * Q, (k + 1) * Q)
            if key + "/x" not in self.ckpt.arrays:
                self.report(tag, k + 1, n_calls, False)
                t0 = time.perf_counter()
                res = jg.nelder_mead(
                    self.f, jnp.asarray(sim[sl]), *self._take(idx_p[sl]), lanes=L,
                    adaptive=self.cfg.adaptive,
                    xatol=self.cfg.xatol, fatol=self.cfg.fatol, max_evals=max_evals,
                )  # fmt: skip
                out = {"x": np.asarray(res.x), "f": _finite(np.asarray(res.f)),
                       "n": np.asarray(res.n_evals, np.int64)}  # fmt: skip
                dt = time.perf_counter() - t0
                if self.seconds or k or self.ckpt.meta.get("calls", 0):  # not the compile
                    self.seconds += dt
                    self.evals_timed += int(out["n"].sum())
                for name, v in out.items():
                    self.ckpt.arrays[f"{key}/{name}"] = v
                self.ckpt.meta["calls"] = self.ckpt.meta.get("calls", 0) + 1
                self.ckpt.save()
            xs.append(self.ckpt.arrays[key + "/x"])
            fs.append(self.ckpt.arrays[key + "/f"])
            ns.append(self.ckpt.arrays[key + "/n"])
            self.report(tag, k + 1, n_calls, True)
        x, f, ne = (np.concatenate(a)[:n] for a in (xs, fs, ns))
        np.add.at(self.n_evals, idx, ne)
        return x, f, ne

    def values(self, idx: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The search objective at N points, in calls of `batch` (cheap: not memoised)."""
        n, Q = len(idx), self.cfg.batch
        fn = search_objective(self.cfg.n_samples).batched  # its trace kept on disk
        out = []
        for k in range(0, n, Q):
            i = idx[k : k + Q]
            xx = x[k : k + Q]
            m = len(i)
            if m < Q:
                i = np.concatenate([i, np.full(Q - m, i[0])])
                xx = np.concatenate([xx, np.repeat(xx[:1], Q - m, axis=0)])
            out.append(np.asarray(fn(jnp.asarray(xx), *self._take(i)))[:m])
        return _finite(np.concatenate(out))


def search_objective(n_samples: int):
    """C_E with the search's margin (`jg.objective`: one function object per
    configuration, so jg.nelder_mead, which hashes f, does not recompile)."""
    return jg.objective(n_samples)


# ----------------------------------------------------------------------------------
# The stages.


def multistart(solver: Solver, starts: np.ndarray, K: int,
               kinds: np.ndarray | None = None) -> tuple[Lineages, np.ndarray]:  # fmt: skip
    """Stage 1: every start of every problem; the best K of each become its lineages.
    `kinds` (S,): each start's origin (index into ORIGINS; default: start 0 "table",
    the rest "design"). Returns the lineages and every search's final value (P, S)."""
    P, S, _ = starts.shape
    idx = np.repeat(np.arange(P), S)
    x, f, _ = solver.minimize("multistart", idx, starts.reshape(P * S, 16),
                              solver.cfg.max_evals)  # fmt: skip
    x, f = x.reshape(P, S, 16), f.reshape(P, S)
    order = np.argsort(f, axis=1, kind="stable")[:, :K]
    rows = np.arange(P)[:, None]
    if kinds is None:
        kinds = np.where(np.arange(S) == 0, 0, 1)
    kinds = np.broadcast_to(np.asarray(kinds), (P, S))
    origin = kinds[rows, order]
    lin = Lineages(x[rows, order], f[rows, order], origin, np.full((P, K), -1))
    return lin, f


def restart_rounds(solver: Solver, lin: Lineages, active: np.ndarray, tag: str):
    """Stage 2: every lineage of the problems marked active restarts from its end point
    (a fresh simplex), round after round, until a restart improves it by less than
    `restart_tol` (or `restart_rounds` rounds). Returns, per problem, the relative
    improvement of its best in the last round one of its lineages ran (0 if none ran)."""
    cfg = solver.cfg
    P, K = lin.f.shape
    last = np.zeros(P)
    run = np.repeat(active[:, None], K, axis=1)  # (P, K): lineages still improving
    for r in range(cfg.restart_rounds):
        if not run.any():
            break
        pi, ki = np.nonzero(run)
        x, f, _ = solver.minimize(f"{tag}.r{r}", pi, lin.x[pi, ki], cfg.restart_evals,
                                  cfg.restart_scale)  # fmt: skip
        old_best = lin.best_f.copy()
        old = lin.f[pi, ki]
        better = f < old
        lin.x[pi, ki] = np.where(better[:, None], x, lin.x[pi, ki])
        lin.f[pi, ki] = np.where(better, f, old)
        probs = np.unique(pi)
        last[probs] = relative_gain(old_best[probs], lin.best_f[probs])
        run[:] = False
        run[pi, ki] = relative_gain(old, lin.f[pi, ki]) >= cfg.restart_tol
    return last


def cross_candidates(problems, lin: Lineages) -> tuple[np.ndarray, np.ndarray]:
    """Every problem's best gait moved to every problem's speed (and prescribed step
    length): (P, P, 16), source j."""
    v = np.array([p.speed for p in problems])
    best = lin.best_x  # (P, 16)
    cand = np.repeat(best[None], len(problems), axis=0)  # cand[i, j] = best of j
    cand = move_to_speed(cand, v[None, :, None][..., 0], v[:, None])
    cand = np.stack([pr.fit(c) for pr, c in zip(problems, cand, strict=True)])
    return cand, np.arange(len(problems))


def cross_seed(solver: Solver, lin: Lineages, tol: float, n_new: int = 3,
               near: float = 0.0) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Stage 3: put other problems' best gaits (moved to each problem's speed) into its
    lineages: the `n_new` best distinct candidates, each replacing a worse lineage, when
    the best of them beats the problem's best by more than `tol` — or, with `near` > 0,
    when they come within `near` of it (independent starts near the best: evidence of
    agreement, not only of improvement). Returns the masks (improved, seeded)."""
    problems = solver.problems
    P, K = lin.f.shape
    cand, _ = cross_candidates(problems, lin)
    idx = np.repeat(np.arange(P), P)
    vals = solver.values(idx, cand.reshape(P * P, 16)).reshape(P, P)
    vals[np.arange(P), np.arange(P)] = np.inf  # a problem's own best is already there
    improved, seeded = np.zeros(P, bool), np.zeros(P, bool)
    for i in range(P):
        order = np.argsort(vals[i], kind="stable")
        best = lin.best_f[i]
        improved[i] = vals[i, order[0]] < best * (1 - tol)
        if not (improved[i] or vals[i, order[0]] < best * (1 + near)):
            continue
        picked = []
        for j in order:
            if len(picked) == n_new or not vals[i, j] < max(best * (1 + near), best):
                break
            x = cand[i, j]
            if min(np.max(np.abs(x - y)) for y in list(lin.x[i]) + picked) > 1e-9:
                picked.append(x)
                worst = int(np.argmax(lin.f[i]))
                if lin.f[i, worst] <= vals[i, j] or worst == int(np.argmin(lin.f[i])):
                    break
                lin.x[i, worst], lin.f[i, worst] = x, vals[i, j]
                lin.origin[i, worst], lin.source[i, worst] = 2, j
                seeded[i] = True
    return improved, seeded


@dataclasses.dataclass
class SearchOutcome:
    """What the global search leaves per problem (leading axis P)."""

    lineages: Lineages
    last_gain: np.ndarray  # relative improvement of the best in its last restart round
    stage_best: dict  # stage name -> (P,) best objective value after that stage
    multistart_f: np.ndarray  # (P, S) final values of the first stage's searches
    n_evals: np.ndarray
    cross_changes: list  # number of problems changed by each cross-seeding round
    pending: np.ndarray  # (P,) a cross-seeding round would still change it (out of rounds)


def global_search(solver: Solver, starts: np.ndarray, kinds=None) -> SearchOutcome:
    """Stages 1-3 (module doc). starts (P, S, 16); kinds (S,) as for `multistart`."""
    cfg = solver.cfg
    P = starts.shape[0]
    K = min(cfg.lineages, starts.shape[1])
    lin, f_multi = multistart(solver, starts, K, kinds)
    stage_best = {"multistart": lin.best_f.copy()}
    last = restart_rounds(solver, lin, np.ones(P, bool), "restart0")
    stage_best["restarts"] = lin.best_f.copy()
    changes = []
    pending = np.zeros(P, bool)
    for c in range(1, cfg.cross_rounds + 2):
        trial = dataclasses.replace(lin, **{k: v.copy() for k, v in
                                            dataclasses.asdict(lin).items()})  # fmt: skip
        # the first round also seeds candidates within 5 % of a problem's best
        improved, seeded = cross_seed(solver, trial, cfg.restart_tol,
                                      near=0.05 if c == 1 else 0.0)  # fmt: skip
        if c > cfg.cross_rounds:  # out of rounds: what would still change is not settled
            pending = improved
            break
        changes.append(int(improved.sum()))
        if not seeded.any():
            break
        lin = trial
        gain = restart_rounds(solver, lin, seeded, f"restart{c}")
        last = np.where(seeded, gain, last)
    stage_best["cross"] = lin.best_f.copy()
    return SearchOutcome(lin, last, stage_best, f_multi, solver.n_evals.copy(), changes,
                         pending)  # fmt: skip
