"""Running a study: a pipeline of stages over one record type (`records.GaitRecord`),
checkpointed so that a killed run resumes where it stopped (`_run_locked`):

    search_stage   the problems of a config -> the global search's lineages (search.py)
    check_stage    lineages -> records: the final check of every lineage on the refined
                   grid, each problem's best feasible gait and its evidence (`final_check`)
    refine_stage   records -> records: the exact stage (exact.py), where `refine`
    report_stage   records -> the results folder (io.write_results)

Determinism: the work is cut into solver calls fixed by the config (`batch` searches
each), never by the wall clock, so a resumed run performs exactly the computations of
an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path

import jax
import numpy as np

import jaxgait as jg

from .checkpoint import Checkpoint
from .config import FRICTION_DEFAULTS, LIMIT_DEFAULTS, StudyConfig
from .errors import StudyError
from .exact import exact_stage
from .lock import hold
from .problems import (
    FIELDS,
    FRICTION_FIELDS,
    Problem,
    build_problems,
    dense_eval,
    dominance_violations,
    friction_extra,
    problem_batch,
)
from .problems import robot_of as _robot
from .records import GaitRecord, Spread
from .search import ORIGINS, SearchOutcome, Solver, design_starts, global_search, move_to_speed

__all__ = [
    "Checkpoint",
    "run_study",
    "search_stage",
    "check_stage",
    "refine_stage",
    "report_stage",
    "final_check",
    "Search",
    "build_problems",
    "Problem",
    "problem_batch",
    "dominance_violations",
]


EXACT_KEYS = ("refine", "refine_starts", "refine_maxiter", "electrical", "exact_workers")


def fingerprint(cfg: StudyConfig) -> str:
    """What the search's checkpoint depends on: every setting but the names and the exact
    stage's (whose memo, `exact.py`, keeps its own settings), so that a study run again
    with other exact-stage settings reuses its searches."""
    d = cfg.to_dict()
    for k in ("output", "name") + EXACT_KEYS:
        d.pop(k, None)
    if not d.get("step_lengths"):  # free: the fingerprint of earlier studies
        d.pop("step_lengths", None)
    for key, default in LIMIT_DEFAULTS.items():
        if d.get(key) == default:
            d.pop(key, None)
    if cfg.friction is None:  # the study's model: the fingerprint of earlier studies
        for key in FRICTION_DEFAULTS:
            d.pop(key, None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def start_design(problems: list[Problem], cfg: StudyConfig) -> tuple[np.ndarray, np.ndarray]:
    """(P, S, 16) starts per problem: the stored starting gait of its own configuration
    (`jg.initial_params`), the stored gaits of the other configurations at its speed,
    then a Latin hypercube around its own (seeded by cfg.seed and the problem's
    position: reproducible); and each start's kind (S,), an index into search.ORIGINS."""
    out, kinds = [], []
    for i, p in enumerate(problems):
        rng = np.random.default_rng([cfg.seed, i])
        own = (p.knee, p.coulomb, p.constraints)
        p0 = np.asarray(jg.initial_params(_robot(p), p.speed, p.coulomb, p.constraints), float)
        stored = [p0]  # distinct stored gaits only: equal starts are not independent
        cands = [(jg.hydroid(k), p.speed, c, s) for k, c, s in jg.INITIAL_CONFIGS
                 if (k, c, s) != own]  # fmt: skip
        lo, hi = jg.INITIAL_SPEED_RANGE
        cands += [(_robot(p), w, p.coulomb, p.constraints) for w in (p.speed - 0.1,
                  p.speed + 0.1) if lo <= w <= hi]  # fmt: skip
        for robot, w, c, s in cands:  # neighbouring speeds' gaits moved to this speed
            q = move_to_speed(np.asarray(jg.initial_params(robot, w, c, s), float), w, p.speed)
            if min(np.max(np.abs(q - x)) for x in stored) > 1e-9:
                stored.append(q)
        stored = stored[: max(1, (cfg.starts + 1) // 2)]
        lhs = design_starts(p0, cfg.starts - len(stored) + 1, cfg.start_spread, rng)[1:]
        out.append(p.fit(np.concatenate([np.asarray(stored), lhs.reshape(-1, 16)])))
        kinds.append([0] + [3] * (len(stored) - 1) + [1] * len(lhs))
    return np.stack(out), np.asarray(kinds)


# ----------------------------------------------------------------------------------
# Progress: a line per solver call, and a heartbeat while one runs.


class Progress:
    """Lines on stderr: what runs now (stage, call k of n), elapsed time, and a
    heartbeat every `every` seconds while a call (or its compilation) runs."""

    def __init__(self, enabled: bool = True, stream=None, every: float = 10.0):
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.every = every
        self.status = "starting"
        self._stop = threading.Event()
        self._thread = None

    def say(self, text: str) -> None:
        if self.enabled:
            el = time.perf_counter() - self.t0
            self.stream.write(f"[{el:6.0f} s] {text}\n")
            self.stream.flush()

    def set(self, status: str) -> None:
        self.status = status

    def __enter__(self):
        if self.enabled:
            self._thread = threading.Thread(target=self._beat, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()

    def _beat(self):
        last = time.perf_counter()
        while not self._stop.wait(1.0):
            if time.perf_counter() - last >= self.every:
                last = time.perf_counter()
                self.say(f"... {self.status}")


# ----------------------------------------------------------------------------------
# The final check: every lineage, and the same-speed problems' best gaits, on the
# dense check grid with each problem's own settings.


def _same_speed(problems) -> list[list[int]]:
    """For each problem, the other problems at its speed and prescribed step length (their
    gaits are candidates)."""
    by_speed: dict = {}
    at = lambda p: (round(p.speed, 9), p.prescribed_step)  # noqa: E731
    for i, p in enumerate(problems):
        by_speed.setdefault(at(p), []).append(i)
    return [[j for j in by_speed[at(p)] if j != i] for i, p in enumerate(problems)]


def final_check(problems, outcome: SearchOutcome, starts: np.ndarray, cfg) -> list[GaitRecord]:
    """Judge every lineage on the dense check grid, pick each problem's best feasible gait
    (its own lineages, the stored start, and the same-speed problems' best gaits, so that
    the dominance relations hold by construction), and read off the evidence."""
    lin = outcome.lineages
    P, K = lin.f.shape
    size = max(64, min(cfg.batch, 1024))
    idx = np.repeat(np.arange(P), K)
    ev = dense_eval(problems, idx, lin.x.reshape(P * K, 16), cfg.n_samples, size)
    crit = np.where(ev["feasible"], ev["criterion"], np.inf).reshape(P, K)
    own = np.argmin(crit, axis=1)
    best_x = lin.x[np.arange(P), own]
    # foreign candidates: the stored start, and the same-speed problems' own bests
    others = _same_speed(problems)
    fi, fx, fsrc = [], [], []
    for i in range(P):
        fi.append(i), fx.append(starts[i, 0]), fsrc.append(-1)
        for j in others[i]:
            fi.append(i), fx.append(best_x[j]), fsrc.append(j)
    fi, fsrc = np.asarray(fi), np.asarray(fsrc)
    v = np.array([p.speed for p in problems])
    fx = move_to_speed(np.asarray(fx), v[np.where(fsrc >= 0, fsrc, fi)], v[fi])
    fx = np.stack([problems[i].fit(x) for i, x in zip(fi, fx, strict=True)])
    evf = dense_eval(problems, fi, fx, cfg.n_samples, size)
    crit_f = np.where(evf["feasible"], evf["criterion"], np.inf)

    records = []
    for i in range(P):
        mine = np.flatnonzero(fi == i)
        c_own = crit[i, own[i]]
        j = mine[np.argmin(crit_f[mine])]
        take_foreign = crit_f[j] < c_own * (1 - 1e-9) or not np.isfinite(c_own)
        if take_foreign and np.isfinite(crit_f[j]):
            pick = {k: evf[k][j] for k in FIELDS + FRICTION_FIELDS}
            x = fx[j]
            source = "start" if fsrc[j] < 0 else "final-check"
        else:
            pick = {k: ev[k][i * K + own[i]] for k in FIELDS + FRICTION_FIELDS}
            x = best_x[i]
            source = ORIGINS[lin.origin[i, own[i]]]
            source = {"table": "multistart", "design": "multistart",
                      "stored": "multistart"}.get(source, source)  # fmt: skip
        records.append(_record(problems[i], x, pick, source, crit[i], i, outcome, starts, cfg))
    return records


def _record(problem, x, pick, source, crit_i, i, outcome, starts, cfg) -> GaitRecord:
    """One problem's record: its gait, the FIELDS of the pick, and the search's evidence
    (crit_i: its lineages' feasible criteria, inf where infeasible)."""
    best = float(pick["criterion"]) if bool(pick["feasible"]) else np.inf
    agree = np.isfinite(crit_i) & (crit_i <= best * (1 + cfg.agree_tol))
    agree_vals = crit_i[agree]
    n_agree = int(agree.sum())
    gain = float(outcome.last_gain[i])
    ok = np.isfinite(crit_i)
    at = problem.record_fields()  # the problem; what GaitRecord does not type: `extra`
    return GaitRecord(
        knee=str(at.pop("knee")).lower(), r1=float(at.pop("r1")), r2=float(at.pop("r2")),
        coulomb=bool(at.pop("coulomb")), constraints=str(at.pop("constraints")).lower(),
        speed=float(at.pop("speed")),
        p=tuple(float(t) for t in x),
        **{k: (bool(pick[k]) if k == "feasible" else float(pick[k])) for k in FIELDS},
        source=source,
        n_evals=int(outcome.n_evals[i]),
        n_starts=int(starts.shape[1]),
        n_lineages=int(crit_i.size),
        n_agree=n_agree,
        last_improvement=gain,
        converged=bool(n_agree >= 3 and gain < cfg.restart_tol and np.isfinite(best)
                       and not outcome.pending[i]
                       and source not in ("start", "final-check")),
        agree_range=((float(agree_vals.min()), float(agree_vals.max()))
                     if n_agree else None),
        spread=Spread(
            min=float(crit_i[ok].min()) if ok.any() else None,
            median=float(np.median(crit_i[ok])) if ok.any() else None,
            max=float(crit_i[ok].max()) if ok.any() else None,
            n_feasible=int(ok.sum()),
        ),
        extra={
            **at,  # prescribed_step, the gait limits where not the defaults, friction
            **friction_extra(problem, pick),  # its transmission loss, if any
            "cross_pending": bool(outcome.pending[i]),
            "lineages": sorted(float(t) for t in crit_i[ok]),
            "stage_best": {k: float(s[i]) for k, s in outcome.stage_best.items()},
        },
    )  # fmt: skip


# ----------------------------------------------------------------------------------


def _prepare_output(out: Path, fresh: bool) -> Path:
    if out.exists() and not out.is_dir():
        raise StudyError(f"output {out} exists and is not a folder; choose another --output")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StudyError(f"cannot create the output folder {out}: {e.strerror}") from None
    # temporary files of a process killed while writing (SIGKILL leaves them behind);
    # the files they were to replace are intact, as every write is an os.replace
    for stale in list(out.glob(".*.tmp-*")) + list(out.glob(".tmp-*")):
        stale.unlink(missing_ok=True)
    ckpt_path = out / "checkpoint.npz"
    if fresh and ckpt_path.exists():
        ckpt_path.unlink()
    return ckpt_path


def run_study(
    cfg: StudyConfig,
    output: str | Path | None = None,
    fresh: bool = False,
    progress: bool = True,
    report: bool = True,
) -> dict:
    """Run (or resume) a study and, with `report`, write its results folder.
    Returns {"records", "run_info"}."""
    out = Path(output or cfg.output)
    ckpt_path = _prepare_output(out, fresh)
    with hold(out), Progress(progress) as bar:
        return _run_locked(cfg, out, ckpt_path, bar, report)


def _run_info(cfg, records: list[GaitRecord], ckpt, resumed, wall, search: Search) -> dict:
    """gaits.json's "run": settings, timing, machine, and the counts the report checks."""
    stages: dict = {}
    for r in records:
        stages[r.source] = stages.get(r.source, 0) + 1
    settings = cfg.to_dict()
    if cfg.friction is None:  # the study's model: the settings of earlier studies
        for key in FRICTION_DEFAULTS:
            del settings[key]
    return {
        "settings": settings,
        "seed": cfg.seed,
        "jaxgait_version": jg.__version__,
        "wall_time_s": wall,
        "started": ckpt.meta["started"],
        "finished": datetime.datetime.now().isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, jax {jax.__version__}, "
        f"{jax.devices()[0].platform}",
        "total_mass": float(jg.hydroid("ck").total_mass),
        "resumed": bool(resumed),
        "n_converged": int(sum(bool(r.converged) for r in records)),
        "dominance_violations": len(dominance_violations(records)),
        "n_certified": int(sum(bool(r.certified) for r in records)),
        "stages": stages,
        "cross_changes": search.outcome.cross_changes,
        "search_evals_per_s": search.evals_per_s,
    }


def _run_locked(cfg, out, ckpt_path, bar: Progress, report: bool) -> dict:
    """The pipeline: problems -> search -> final check -> exact stage -> report."""
    ckpt, resumed, elapsed = _open_checkpoint(cfg, ckpt_path)
    problems = build_problems(cfg)
    _say_plan(bar, problems, cfg, ckpt, resumed)
    search = search_stage(problems, cfg, ckpt, bar)
    records = check_stage(problems, search, cfg, bar)
    records = refine_stage(problems, records, search, cfg, ckpt, bar)
    run_info = _run_info(cfg, records, ckpt, resumed, elapsed(), search)
    bar.say(f"{sum(bool(r.converged) for r in records)} of {len(problems)} problems converged; "
            f"{sum(r.feasible for r in records)} feasible")  # fmt: skip
    if report:
        report_stage(out, records, run_info, bar)
    return {"records": records, "run_info": run_info}


def _open_checkpoint(cfg, ckpt_path: Path):
    """(the run's checkpoint, whether it resumes one, the wall time so far [s] as a
    function): the time of earlier runs travels with the checkpoint, saved with it."""
    ckpt = Checkpoint(ckpt_path, fingerprint(cfg))
    resumed = ckpt.load()
    ckpt.meta.setdefault("started", datetime.datetime.now().isoformat(timespec="seconds"))
    ckpt.meta.setdefault("elapsed", 0.0)
    t_start, elapsed0 = time.perf_counter(), ckpt.meta["elapsed"]
    save = ckpt.save

    def save_with_elapsed():  # the wall time so far travels with the checkpoint
        ckpt.meta["elapsed"] = elapsed0 + time.perf_counter() - t_start
        save()

    ckpt.save = save_with_elapsed
    return ckpt, resumed, lambda: elapsed0 + time.perf_counter() - t_start


def _say_plan(bar: Progress, problems, cfg, ckpt, resumed: bool) -> None:
    if resumed:
        bar.say(f"resuming from {ckpt.path} ({ckpt.meta.get('calls', 0)} solver calls done)")
    bar.say(f"{len(problems)} problems x {cfg.starts} starts, {cfg.lineages} lineages each; "
            "the first solver call compiles the batched search (about a minute on 2 cores, "
            "cached afterwards)")  # fmt: skip


# ----------------------------------------------------------------------------------
# The stages


@dataclasses.dataclass(frozen=True)
class Search:
    """What the search stage leaves: its outcome (lineages and evidence), the starts it
    searched from (P, S, 16), and the solver's evaluations per second (None when every
    call was read from the checkpoint)."""

    outcome: SearchOutcome
    starts: np.ndarray
    evals_per_s: float | None


def search_stage(problems, cfg, ckpt, bar: Progress) -> Search:
    """The global search (search.py) from the start design, a progress line per solver
    call (`checkpoint.npz` memoises every call)."""
    t_calls = {"t": time.perf_counter()}

    def on_call(tag, k, n, done):
        if not done:
            first = "" if solver.seconds or ckpt.meta.get("calls", 0) else " (compiling first)"
            bar.set(f"{tag}: solver call {k}/{n} running{first}")
            return
        now = time.perf_counter()
        rate = solver.evals_timed / solver.seconds if solver.seconds else 0.0
        speed = f", {rate / 1e3:.0f} k evaluations/s" if rate else ""
        bar.say(f"{tag}: solver call {k}/{n} done ({now - t_calls['t']:.0f} s{speed})")
        t_calls["t"] = now
        bar.set(f"after {tag}: scoring candidates")

    solver = Solver(problems, problem_batch(problems, cfg.margin), cfg, ckpt, report=on_call)
    starts, kinds = start_design(problems, cfg)
    outcome = global_search(solver, starts, kinds)
    rate = solver.evals_timed / solver.seconds if solver.seconds else None
    return Search(outcome, starts, rate)


def check_stage(problems, search: Search, cfg, bar: Progress) -> list[GaitRecord]:
    """The search's lineages -> one record per problem (`final_check`)."""
    bar.set("final check of every lineage on the dense check grid (compiling first)")
    bar.say("final check of every lineage on the dense check grid")
    return final_check(problems, search.outcome, search.starts, cfg)


def refine_stage(problems, records: list[GaitRecord], search: Search, cfg, ckpt,
                 bar: Progress) -> list[GaitRecord]:  # fmt: skip
    """Records -> records: the exact stage (exact.py; memoised in the checkpoint) where
    `cfg.refine`, else the records as they are."""
    if not cfg.refine:
        return records
    bar.set("exact-constraint solves (compiling first)")
    bar.say(f"exact-constraint solves from the {cfg.refine_starts} best distinct search "
            "results of each problem")  # fmt: skip
    return exact_stage(problems, records, search.outcome.lineages, cfg, ckpt, bar.say, bar.set)


def report_stage(out: Path, records: list[GaitRecord], run_info: dict, bar: Progress) -> None:
    """Records -> the results folder: gaits.json, summary.csv, the figures, report.md."""
    from .report import write_results

    bar.set("writing the report and its figures")
    write_results(out, records, run_info)
