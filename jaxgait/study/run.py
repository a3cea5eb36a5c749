"""The batched sweep: every (knee, Coulomb, constraint set, speed) problem x its starts in
one jitted Nelder-Mead, continued from neighbouring speeds, refined by SLSQP, with
checkpoints after every chunk so that a killed run resumes where it stopped.

Determinism: the work is cut into chunks fixed by the config (`chunk_iters` Nelder-Mead
iterations per chunk, one problem per refinement step), never by the wall clock, so a
resumed run performs exactly the computations of an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg
from jaxgait._criterion import _evaluate, _penalized

from .config import StudyConfig


class StudyError(Exception):
    """A study cannot run as asked (unreadable checkpoint, folder locked by another run):
    the command line prints the message in one line and exits with code 2."""


def enable_compilation_cache(path: str | Path | None = None) -> None:
    """Keep compiled XLA programs on disk (default ~/.cache/jaxgait/xla, or the
    JAXGAIT_CACHE environment variable) so that a second run skips the compilation of
    the batched search (tens of seconds on 2 cores)."""
    path = path or os.environ.get("JAXGAIT_CACHE") or Path.home() / ".cache/jaxgait/xla"
    Path(path).mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


@dataclasses.dataclass(frozen=True)
class Problem:
    knee: str
    r1: float
    r2: float
    coulomb: bool
    constraints: str
    speed: float

    def key(self) -> tuple:
        return (self.knee, self.r1, self.r2, self.coulomb, self.constraints)


def build_problems(cfg: StudyConfig) -> list[Problem]:
    """All problems of a config, in a fixed order (radii/knees, Coulomb, set, speed)."""
    if cfg.radii:
        legs = [("ck" if r1 == 0 and r2 == 0 else "rk", r1, r2) for r1, r2 in cfg.radii]
    else:
        legs = [(k, 0.0, 0.0) if k == "ck" else (k, cfg.r1, cfg.r2) for k in cfg.knees]
    return [
        Problem(knee, r1, r2, c, s, v)
        for knee, r1, r2 in legs
        for c in cfg.coulomb
        for s in cfg.constraints
        for v in cfg.speeds
    ]


def _robot(pr: Problem) -> jg.Robot:
    return jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2)


def problem_batch(problems: list[Problem], margin: float = 0.0):
    """Stacked Robot, Actuators, Constraints pytrees and speeds, one entry per problem.
    `margin` tightens the constraints inside the search's penalty (jg.Constraints)."""
    robots = jg.stack([_robot(p) for p in problems])
    acts = jg.stack([jg.hydroid_actuators(p.coulomb) for p in problems])
    cons = jg.stack([jg.constraint_set(p.constraints, margin=margin) for p in problems])
    speeds = jnp.asarray([p.speed for p in problems])
    return robots, acts, cons, speeds


def _take(tree, idx):
    return jax.tree.map(lambda x: x[idx], tree)


# ----------------------------------------------------------------------------------
# Checkpoints: one .npz of arrays + JSON metadata, replaced atomically.


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Checkpoint:
    """The state of a run: a dict of numpy arrays and a JSON-able dict, in one file."""

    def __init__(self, path: Path, fingerprint: str):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.arrays: dict[str, np.ndarray] = {}
        self.meta: dict[str, Any] = {"fingerprint": fingerprint}

    def load(self) -> bool:
        if not self.path.exists():
            return False
        with np.load(self.path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            if meta.get("fingerprint") != self.fingerprint:
                raise RuntimeError(
                    f"checkpoint {self.path} belongs to a different configuration; "
                    "rerun with --fresh to start over"
                )
            self.arrays = {k: z[k] for k in z.files if k != "__meta__"}
        self.meta = meta
        return True

    def save(self) -> None:
        import io

        buf = io.BytesIO()
        np.savez(buf, __meta__=np.array(json.dumps(self.meta)), **self.arrays)
        atomic_write_bytes(self.path, buf.getvalue())


def fingerprint(cfg: StudyConfig) -> str:
    d = cfg.to_dict()
    d.pop("output", None)
    d.pop("name", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------------
# Progress bar (stderr), no dependency.


class Progress:
    """One line on stderr: phase, fraction done, problems finished, best criteria, ETA."""

    def __init__(self, total_units: float, enabled: bool = True, stream=None):
        self.total = total_units
        self.done = 0.0
        self.t0 = time.perf_counter()
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self._last = 0.0

    def update(self, done_units: float, phase: str, finished: int, n: int, best: str) -> None:
        self.done = done_units
        if not self.enabled:
            return
        now = time.perf_counter()
        if not self.tty and now - self._last < 2.0 and done_units < self.total:
            return
        self._last = now
        frac = min(self.done / max(self.total, 1e-12), 1.0)
        el = now - self.t0
        eta = el * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        eta_s = "?" if not math.isfinite(eta) else str(datetime.timedelta(seconds=int(eta)))
        line = (
            f"[{bar}] {100 * frac:5.1f}% {phase:<13} problems {finished}/{n} | "
            f"best {best} | {el:6.0f}s elapsed, ETA {eta_s}"
        )
        self.stream.write(("\r" if self.tty else "") + line + ("" if self.tty else "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")


# ----------------------------------------------------------------------------------
# The search.


def _objective(n_samples: int):
    def f(x, robot, act, cons, speed):
        return _penalized(robot, act, cons, x, speed, n_samples)

    return f


_OBJECTIVES: dict = {}


def objective(n_samples: int):
    """The cached C_E objective (one function object per n_samples: no recompilation)."""
    if n_samples not in _OBJECTIVES:
        _OBJECTIVES[n_samples] = _objective(n_samples)
    return _OBJECTIVES[n_samples]


def start_points(problems: list[Problem], cfg: StudyConfig) -> np.ndarray:
    """(P, S, 16): the stored starting gait, then seeded multiplicative perturbations."""
    rng = np.random.default_rng(cfg.seed)
    base = np.stack([np.asarray(jg.initial_params(_robot(p), p.speed)) for p in problems])
    noise = rng.normal(size=(len(problems), cfg.starts, 16)) * cfg.start_spread
    noise[:, 0] = 0.0
    return base[:, None, :] * (1.0 + noise)


def _best_summary(best_f: np.ndarray) -> str:
    ok = best_f[np.isfinite(best_f) & (best_f < 1e5)]
    if ok.size == 0:
        return "-"
    return f"C_E min {ok.min():.1f} median {np.median(ok):.1f} J/m"


def nm_phase(name, ckpt, x0, args, cfg, progress, offset, n_problems, per_problem):
    """Nelder-Mead on C_E over a batch, in chunks of cfg.chunk_iters iterations, with
    the state checkpointed after every chunk. Returns (x, f, n_evals) per search."""
    B = x0.shape[0]
    f = objective(cfg.n_samples)
    n_chunks = max(1, math.ceil(cfg.max_evals / cfg.chunk_iters))
    pre = f"{name}_"
    if pre + "simplex" not in ckpt.arrays:
        ckpt.arrays[pre + "x0"] = np.asarray(jg.initial_simplex(jnp.asarray(x0)))
        ckpt.arrays[pre + "evals"] = np.zeros(B, np.int64)
        ckpt.arrays[pre + "done"] = np.zeros(B, bool)
        ckpt.meta[pre + "chunk"] = 0
    chunk = ckpt.meta[pre + "chunk"]
    while chunk < n_chunks and not ckpt.arrays[pre + "done"].all():
        start = ckpt.arrays.get(pre + "simplex", ckpt.arrays[pre + "x0"])
        # the batch axis is sharded over all local devices (a no-op with one)
        start_d, args_d = jg.shard_batch((jnp.asarray(start), args))
        res = jg.nelder_mead(
            f,
            start_d,
            *args_d,
            adaptive=cfg.adaptive,
            xatol=cfg.xatol,
            fatol=cfg.fatol,
            max_iters=cfg.chunk_iters,
        )
        done = ckpt.arrays[pre + "done"]
        simplex = np.asarray(res.simplex)
        if pre + "simplex" in ckpt.arrays:
            simplex = np.where(done[:, None, None], ckpt.arrays[pre + "simplex"], simplex)
            sf = np.where(done[:, None], ckpt.arrays[pre + "simplex_f"], np.asarray(res.simplex_f))
        else:
            sf = np.asarray(res.simplex_f)
        evals = ckpt.arrays[pre + "evals"] + np.where(done, 0, np.asarray(res.n_evals))
        done = done | np.asarray(res.converged) | (evals >= cfg.max_evals)
        chunk += 1
        ckpt.arrays.update({pre + "simplex": simplex, pre + "simplex_f": sf,
                            pre + "evals": evals, pre + "done": done})  # fmt: skip
        ckpt.meta[pre + "chunk"] = chunk
        ckpt.save()
        best = sf[:, 0].reshape(n_problems, per_problem).min(axis=1)
        finished = int(done.reshape(n_problems, per_problem).all(axis=1).sum())
        progress.update(offset + chunk / n_chunks, name, finished, n_problems, _best_summary(best))
    sf = ckpt.arrays[pre + "simplex_f"]
    return ckpt.arrays[pre + "simplex"][:, 0], sf[:, 0], ckpt.arrays[pre + "evals"]


def _dense_eval(problems, xs, cfg, size=None):
    """Dense evaluation of one candidate per problem: criterion, C_E, feasible, extras.

    The batch is padded to `size` (the run's one evaluation shape: one compilation)."""
    n = len(problems)
    size = max(size or n, n)
    idx = np.arange(size) % n
    robots, acts, cons, speeds = problem_batch([problems[i] for i in idx])
    fn = _dense_fn(cfg.n_samples)
    out = fn(robots, acts, cons, jnp.asarray(np.asarray(xs)[idx]), speeds)
    return {k: np.asarray(v)[:n] for k, v in out.items()}


_DENSE: dict = {}


def _dense_fn(n_samples):
    if n_samples not in _DENSE:

        def one(r, a, c, p, v):
            ev = _evaluate(r, a, c, p, v, n_samples, True, False, False)
            return {k: getattr(ev, k) for k in (
                "criterion", "penalized", "cost_of_transport", "feasible",
                "impact_loss_per_m", "step_length", "period")}  # fmt: skip

        _DENSE[n_samples] = jax.jit(jax.vmap(one))
    return _DENSE[n_samples]


def pool_indices(problems: list[Problem]) -> np.ndarray:
    """(P, K) indices of the problems whose best gaits are candidates for each one:
    itself, the neighbouring speeds (same legs, friction, set), the other friction
    setting (the constraints do not depend on the actuators), for the "paper" set the
    "physical" problems (their gaits satisfy the paper set too), and the other knees or
    radii at the same speed (the dense check decides). Padded with itself.
    """
    index = {(p.key(), p.speed): i for i, p in enumerate(problems)}
    speeds_of: dict = {}
    for p in problems:
        speeds_of.setdefault(p.key(), []).append(p.speed)
    legs = sorted({(p.knee, p.r1, p.r2) for p in problems})
    out = []
    for i, p in enumerate(problems):
        sp = sorted(speeds_of[p.key()])
        j = sp.index(p.speed)
        cand = [i]
        for s in (sp[j - 1] if j > 0 else None, sp[j + 1] if j + 1 < len(sp) else None):
            if s is not None:
                cand.append(index[(p.key(), s)])
        sets = ("paper", "physical") if p.constraints == "paper" else ("physical",)
        for leg in [(p.knee, p.r1, p.r2)] + [g for g in legs if g != (p.knee, p.r1, p.r2)]:
            for c in (p.coulomb, not p.coulomb):
                for cs in sets:
                    k = ((*leg, c, cs), p.speed)
                    if k in index and index[k] not in cand:
                        cand.append(index[k])
        out.append(cand)
    K = max(len(c) for c in out)
    return np.asarray([(c + [c[0]] * K)[:K] for c in out])


def transfer(xs, pool, problems):
    """Candidate gaits of the pool, moved to each problem's speed: a gait found at speed
    v' keeps its step length at v when its period becomes T v' / v (the same path in
    normalised time, walked faster): (P, K, 16)."""
    v = np.array([p.speed for p in problems])
    out = np.array(xs)[pool]
    out[..., 15] *= v[pool] / v[:, None]
    return out


def _rank(ev):
    """Sort key per candidate: feasible ones by criterion first, then the rest by C_E."""
    return np.where(ev["feasible"], ev["criterion"], 1e200 + np.minimum(ev["penalized"], 1e250))


def run_study(
    cfg: StudyConfig,
    output: str | Path | None = None,
    fresh: bool = False,
    progress: bool = True,
) -> dict:
    """Run (or resume) a study and write its results. Returns {"records", "run_info"}."""
    from .report import write_results

    out = Path(output or cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / "checkpoint.npz"
    # temporary files of a process killed while writing (SIGKILL leaves them behind);
    # the files they were to replace are intact, as every write is an os.replace
    for stale in list(out.glob(".*.tmp-*")) + list(out.glob(".tmp-*")):
        stale.unlink(missing_ok=True)
    if fresh and ckpt_path.exists():
        ckpt_path.unlink()
    ckpt = Checkpoint(ckpt_path, fingerprint(cfg))
    resumed = ckpt.load()
    if "started" not in ckpt.meta:
        ckpt.meta["started"] = datetime.datetime.now().isoformat(timespec="seconds")
        ckpt.meta["elapsed"] = 0.0
    t_start = time.perf_counter()
    elapsed0 = ckpt.meta["elapsed"]

    problems = build_problems(cfg)
    P, S = len(problems), cfg.starts
    robots, acts, cons, speeds = problem_batch(problems, cfg.margin)
    rep = np.repeat(np.arange(P), S)
    args = (_take(robots, rep), _take(acts, rep), _take(cons, rep), speeds[rep])
    total_units = 1.0 + (1.0 if cfg.continuation else 0.0) + (1.0 if cfg.refine else 0.0)
    bar = Progress(total_units, enabled=progress)
    if resumed:
        print(f"resuming from {ckpt_path}", file=sys.stderr)

    save = ckpt.save

    def save_with_elapsed():  # the wall time so far travels with the checkpoint
        ckpt.meta["elapsed"] = elapsed0 + time.perf_counter() - t_start
        save()

    ckpt.save = save_with_elapsed

    x_start = start_points(problems, cfg)  # (P, S, 16)
    x1, f1, e1 = nm_phase("nelder-mead", ckpt, x_start.reshape(P * S, 16), args, cfg, bar,
                          0.0, P, S)  # fmt: skip
    f1 = f1.reshape(P, S)
    x1 = x1.reshape(P, S, 16)
    evals = e1.reshape(P, S).sum(axis=1)
    best1 = x1[np.arange(P), np.nanargmin(np.where(np.isfinite(f1), f1, np.inf), axis=1)]

    pool = pool_indices(problems)  # (P, K)
    K = pool.shape[1]
    size = P * max(S, K + 2)
    flat_pr = [problems[i] for i in np.repeat(np.arange(P), K)]
    sources = np.array(["start", "nelder-mead", "continuation", "cross"])
    if cfg.continuation:
        # S searches per problem (the batch shape of phase 1: no recompilation) from the
        # best candidates of its pool, judged with the problem's own settings
        moved = transfer(best1, pool, problems)  # (P, K, 16)
        ev = _dense_eval(flat_pr, moved.reshape(P * K, 16), cfg, size)
        order = np.argsort(_rank(ev).reshape(P, K), axis=1, kind="stable")
        x2_start = moved[np.arange(P)[:, None], order[:, np.arange(S) % K]]
        x2, f2, e2 = nm_phase("continuation", ckpt, x2_start.reshape(P * S, 16), args, cfg,
                              bar, 1.0, P, S)  # fmt: skip
        f2 = f2.reshape(P, S)
        x2 = x2.reshape(P, S, 16)
        evals = evals + e2.reshape(P, S).sum(axis=1)
        best2 = x2[np.arange(P), np.argmin(np.where(np.isfinite(f2), f2, np.inf), axis=1)]
    else:
        best2 = best1
    # final candidates: the start, the two phases' bests, and the pool's phase-2 bests
    cands_x = np.concatenate([x_start[:, :1], best1[:, None], best2[:, None],
                              transfer(best2, pool, problems)[:, 1:]], axis=1)  # fmt: skip
    n_c = cands_x.shape[1]
    ev = _dense_eval([problems[i] for i in np.repeat(np.arange(P), n_c)],
                     cands_x.reshape(P * n_c, 16), cfg, size)  # fmt: skip
    pick = np.argmin(_rank(ev).reshape(P, n_c), axis=1)
    rows = np.arange(P)
    x_best = cands_x[rows, pick]
    chosen = {k: v.reshape(P, n_c)[rows, pick] for k, v in ev.items()}
    sources = list(sources[np.minimum(pick, 3)])

    # spread of the starts' final criteria (phase 1), feasible ones only
    spread_eval = _dense_eval([problems[i] for i in rep], x1.reshape(P * S, 16), cfg, size)
    sp_crit = spread_eval["criterion"].reshape(P, S)
    sp_feas = spread_eval["feasible"].reshape(P, S)

    if cfg.refine:
        done_ref = ckpt.meta.get("refined", 0)
        if "refine_x" not in ckpt.arrays:
            ckpt.arrays["refine_x"] = x_best.copy()
            ckpt.arrays["refine_n"] = np.zeros(P, np.int64)
            ckpt.arrays["refine_ok"] = np.zeros(P, bool)
        for i in range(done_ref, P):
            pr = problems[i]
            rr = jg.refine(_robot(pr), jg.hydroid_actuators(pr.coulomb), x_best[i], pr.speed,
                           pr.constraints, cfg.n_samples, maxiter=cfg.refine_maxiter)  # fmt: skip
            improved = rr.feasible and (not chosen["feasible"][i] or
                                        rr.criterion < chosen["criterion"][i] - 1e-9)  # fmt: skip
            ckpt.arrays["refine_x"][i] = rr.p if improved else x_best[i]
            ckpt.arrays["refine_ok"][i] = improved
            ckpt.arrays["refine_n"][i] = rr.n_fun + rr.n_grad
            ckpt.meta["refined"] = i + 1
            ckpt.save()
            bar.update(total_units - 1 + (i + 1) / P, "refine", i + 1, P,
                       f"C {np.nanmin(chosen['criterion']):.1f} J/m")  # fmt: skip
        refined = ckpt.arrays["refine_ok"]
        x_final = ckpt.arrays["refine_x"]
        final = _dense_eval(problems, x_final, cfg, size)
        sources = ["refine" if refined[i] else sources[i] for i in range(P)]
        evals = evals + ckpt.arrays["refine_n"]
    else:
        x_final, final = x_best, chosen
    bar.close()

    records = []
    for i, pr in enumerate(problems):
        ok = sp_feas[i]
        spread = {
            "min": float(np.min(sp_crit[i][ok])) if ok.any() else None,
            "median": float(np.median(sp_crit[i][ok])) if ok.any() else None,
            "max": float(np.max(sp_crit[i][ok])) if ok.any() else None,
            "n_feasible": int(ok.sum()),
        }
        records.append({
            **dataclasses.asdict(pr),
            "p": [float(v) for v in x_final[i]],
            "criterion": float(final["criterion"][i]),
            "penalized": float(final["penalized"][i]),
            "cost_of_transport": float(final["cost_of_transport"][i]),
            "feasible": bool(final["feasible"][i]),
            "impact_loss_per_m": float(final["impact_loss_per_m"][i]),
            "step_length": float(final["step_length"][i]),
            "period": float(final["period"][i]),
            "source": sources[i],
            "n_evals": int(evals[i]),
            "spread": spread,
        })  # fmt: skip
    wall = elapsed0 + time.perf_counter() - t_start
    run_info = {
        "settings": cfg.to_dict(),
        "seed": cfg.seed,
        "jaxgait_version": jg.__version__,
        "wall_time_s": wall,
        "started": ckpt.meta["started"],
        "finished": datetime.datetime.now().isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, jax {jax.__version__}, "
        f"{jax.devices()[0].platform}",
        "total_mass": float(jg.hydroid("ck").total_mass),
        "resumed": bool(resumed),
    }
    write_results(out, records, run_info)
    return {"records": records, "run_info": run_info}
