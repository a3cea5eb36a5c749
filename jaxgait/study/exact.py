"""The study's last stage: exact-constraint solves (`jg.solve_exact`) from each problem's
best distinct search results, their agreement, the KKT certificate and the sensitivities
of the optimum, and the repair of any dominance violation the solves leave. A function of
records to records (`exact_stage`: GaitRecords in, new GaitRecords out; `_apply`,
`_refresh` and the electrical stage make new records, never change one).

Each solve is memoised in the checkpoint (`ckpt.meta["exact"]`, saved after every solve,
or after every problem where the problems are solved in worker processes), so a killed run
resumes here without solving again. docs/study.md, "The exact stage".
"""

from __future__ import annotations

import dataclasses
import time
from types import SimpleNamespace

import numpy as np

import jaxgait as jg

from .problems import FIELDS, ORDERED, dense_eval, dominance_violations, friction_extra
from .records import GaitRecord, to_plain

CERTIFIED_KKT = jg.KKT_TOL  # certified: feasible and a KKT residual at most this
# relative: an exact solve this close to the search's value found the same optimum. Two
# certified points of one optimum differ by more than rounding (solve_exact keeps a point
# up to 1e-8 above its start, twice: solve and polish; a search gait may touch a
# constraint within the check's 1e-9 tolerance): measured 4e-9 to 1e-7 from stored optima
TIE = 1e-6
# The solver's version in the memo: a full solve memoised by an earlier version and not
# certified is continued from its end point (1: the KKT polish; 2: polished from the
# last solve's point too); one memoised before REFINED_CHECK, certified or not, too: its
# verdict was the check's samples alone, not each trace's minimum between them (3)
SOLVER_VERSION = 3
REFINED_CHECK = 3


def _distinct(xs: np.ndarray, fs: np.ndarray, k: int, rel: float = 1e-6) -> list[int]:
    """Indices of up to k rows of xs, by increasing f (-inf first: a row to keep in any
    case), no two within `rel` of each other; rows of f NaN or +inf are left out."""
    out: list[int] = []
    for j in np.argsort(fs, kind="stable"):
        if np.isnan(fs[j]) or fs[j] == np.inf:
            continue
        if all(np.max(np.abs(xs[j] - xs[i]) / (np.abs(xs[i]) + 1e-3)) > rel for i in out):
            out.append(int(j))
        if len(out) == k:
            break
    return out


def _summary(res: jg.ExactResult) -> dict:
    """What the checkpoint keeps of a solve (JSON; the keys of earlier versions: the
    certificate's binding rows are its "active")."""
    cert, stats = res.certificate, res.stats
    return {
        "p": [float(t) for t in res.p],
        "criterion": float(res.criterion),
        "feasible": bool(cert.feasible),
        "max_violation": float(cert.max_violation),
        "kkt_residual": float(cert.kkt_residual),
        "solve_criterion": float(stats.solve_criterion),
        "solve_feasible": bool(stats.solve_feasible),
        "active": [{"name": n, "t": t, "multiplier": m} for n, t, m in cert.binding],
        "sensitivities": None,
        "wall_time": float(stats.wall_time),
        "solver_version": SOLVER_VERSION,
    }


def _stale(entry: dict) -> bool:
    """A memoised full solve made by an earlier solver (`SOLVER_VERSION`; entries of
    version 1 say "polished") that did not end certified, or judged before the refined
    check (`REFINED_CHECK`)."""
    version = entry.get("solver_version", 1 if entry.get("polished") else 0)
    certified = entry["feasible"] and entry["kkt_residual"] <= CERTIFIED_KKT
    return version < REFINED_CHECK or (version < SOLVER_VERSION and not certified)


class ExactStage:
    """Runs and memoises the exact solves of one study; `pool` (a `_workers.Workers` or
    None): where the solves run (None: in this process)."""

    def __init__(self, problems, cfg, ckpt, say=print, pool=None, memo=None):
        self.problems = problems
        self.cfg = cfg
        self.ckpt = ckpt
        self.say = say
        self.pool = pool
        if memo is not None:  # a worker's: its problem's entries, saved by the parent
            self.memo = memo
            return
        settings = {k: getattr(cfg, k) for k in ("refine_starts", "refine_maxiter",
                                                 "n_samples")}  # fmt: skip
        settings["version"] = jg.__version__
        if ckpt.meta.get("exact_settings") != settings:  # solved with other settings
            ckpt.meta["exact"], ckpt.meta["exact_settings"] = {}, settings
        self.memo = ckpt.meta["exact"]

    def solve(self, key: str, i: int, p0, quick: bool, sens: bool = False,
              electrical: bool = False) -> dict:  # fmt: skip
        old = self.memo.get(key)
        if old is not None and not quick and _stale(old):
            p0 = old["p"]  # continued from its end point
            del self.memo[key]
        if key not in self.memo:
            args = (self.problems[i], np.asarray(p0, float), quick, sens, electrical,
                    self.cfg.n_samples, self.cfg.refine_maxiter)  # fmt: skip
            self.memo[key] = self.pool.run(solve_one, *args) if self.pool else solve_one(*args)
            if self.ckpt is not None:
                self.ckpt.save()
        return self.memo[key]


def _criterion(electrical) -> str:
    """The criterion a solve minimises: the electrical stage's (`search.electrical`: true
    is "C_imp", or a criterion's name), else C."""
    if isinstance(electrical, str):
        return electrical
    return "C_imp" if electrical else "C"


def _prefix(name: str) -> str:
    """The electrical stage's memo prefix for criterion `name` (C_imp's as before)."""
    return "E" if name == "C_imp" else f"E:{name}:"


def solve_one(pr, p0, quick: bool, sens: bool, electrical: bool, n_samples: int,
              maxiter: int) -> dict:  # fmt: skip
    """One exact solve of problem `pr` from p0, as the memo keeps it (`_summary`), with
    the sensitivities of a certified full solve where `sens`."""
    robot = jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2)
    act = pr.actuators()  # (its friction models too)
    res = jg.solve_exact(robot, act, p0, pr.speed, pr.constraints, n_samples,
                         maxiter=maxiter, **({"outer": 1} if quick else {}),
                         criterion=_criterion(electrical), certify=not quick,
                         **pr.limits())  # fmt: skip
    out = _summary(res)
    if sens and res.certified:  # (the problem as solve_exact was given it)
        out["sensitivities"] = jg.sensitivities(robot, act, res, pr.speed, pr.constraints,
                                                n_samples, criterion=_criterion(electrical),
                                                **pr.limits()).as_dict()  # fmt: skip
    return out


def solve_problem(pr, i: int, rec: GaitRecord, x: np.ndarray, f: np.ndarray, cfg, memo: dict,
                  prefix: str = "", sens: bool = False, electrical: bool = False):  # fmt: skip
    """`_best_of_starts` for problem i alone (in a worker process): (its memo entries after
    the solves, which replace `memo`; the full solve; the quick solves' criteria)."""
    stage = ExactStage({i: pr}, cfg, None, print, memo=dict(memo))
    lineages = SimpleNamespace(x={i: x}, f={i: f})
    full, vals = _best_of_starts(stage, i, rec, lineages, cfg, prefix, sens, electrical)
    return stage.memo, full, vals


def precompile(pr, p, n_samples: int, electrical: bool, part: str) -> None:
    """`jg.precompile_exact` for problem pr's shapes (in a worker)."""
    robot = jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2)
    jg.precompile_exact(robot, pr.actuators(), p, pr.speed, pr.constraints, n_samples,
                        criterion=_criterion(electrical), part=part)  # fmt: skip


def n_workers(cfg, n_problems: int) -> int:
    """How many worker processes solve the problems: `cfg.exact_workers`, 0 for one per
    usable CPU core (at most 8); fewer than 2 (or a single problem): none, in this
    process."""
    from ._workers import usable_cores

    n = cfg.exact_workers or min(len(usable_cores()), 8)
    n = min(n, n_problems)
    return n if n >= 2 else 0


def _each_problem(stage: ExactStage, records, lineages, cfg, prefix, sens, electrical, status):
    """`_best_of_starts` for every problem, in order here or in any order on the workers:
    yields (i, full, quick criteria) as each problem is done (its memo saved)."""
    P = len(records)
    if stage.pool is None:
        for i, rec in enumerate(records):
            status(f"{'electrical criterion' if electrical else 'exact-constraint solves'}: "
                   f"problem {i + 1}/{P}")  # fmt: skip
            yield (i, *_best_of_starts(stage, i, rec, lineages, cfg, prefix, sens, electrical))
        return
    pre = [f"{prefix}{i}/" for i in range(P)]
    jobs = [(stage.problems[i], i, rec, np.asarray(lineages.x[i]), np.asarray(lineages.f[i]),
             cfg, {k: v for k, v in stage.memo.items() if k.startswith(pre[i])},
             prefix, sens, electrical) for i, rec in enumerate(records)]  # fmt: skip
    # the workers compile half of the programs each first, and read the other half from
    # the persistent cache (benchmarks/NOTES.md §28); not where every problem has its full
    # solve memoised (a resumed run that has little or nothing left to solve)
    warm = []
    if any(f"{pre[i]}full" not in stage.memo for i in range(P)):
        status(f"{'electrical criterion' if electrical else 'exact-constraint solves'} on "
               f"{stage.pool.n} worker processes (compiling first)")  # fmt: skip
        warm = [(precompile, (stage.problems[0], list(records[0].p), cfg.n_samples, electrical,
                              ("solve", "check")[k % 2])) for k in range(stage.pool.n)]  # fmt: skip
    done = stage.pool.map_unordered(solve_problem, jobs, first=warm)
    for n, (i, (memo, full, vals)) in enumerate(done):
        for k in [k for k in stage.memo if k.startswith(pre[i])]:
            del stage.memo[k]
        stage.memo.update(memo)
        stage.ckpt.save()
        status(f"{'electrical criterion' if electrical else 'exact-constraint solves'}: "
               f"{n + 1}/{P} problems done on {stage.pool.n} worker processes")  # fmt: skip
        yield i, full, vals


def exact_stage(problems, records: list[GaitRecord], lineages, cfg, ckpt, say=print,
                status=lambda text: None) -> list[GaitRecord]:  # fmt: skip
    """Records -> records: each record's gait replaced by its exact optimum where that is
    lower and feasible (new GaitRecords; those given are left as they are), with the
    evidence: `n_agree` counts the solves from distinct search results that end
    within `agree_tol` of the best (quick solves: one round on the solve's grid), the
    best is solved to the end (points added until the 2,001-sample check passes) and
    certified, and the dominance relations are restored by solving a dominated problem
    again from the dominating gait."""
    from ._workers import Workers

    P = len(problems)
    with Workers(n_workers(cfg, P)) as pool:
        stage = ExactStage(problems, cfg, ckpt, say, pool if pool.n else None)
        records = _exact_problems(stage, problems, records, lineages, cfg, say, status)
        records = _refresh(problems, records, cfg)  # the criteria the dominance check compares
        records, changed = _repair_dominance(problems, records, stage, cfg, say)
        if changed:
            records = _refresh(problems, records, cfg)
        if cfg.electrical:
            records = electrical_stage(problems, records, lineages, cfg, stage, say, status)
    return records


def _exact_problems(stage, problems, records, lineages, cfg, say, status) -> list[GaitRecord]:
    """Every problem's exact solves (`_best_of_starts`): the records with their outcome."""
    P = len(problems)
    t0 = time.perf_counter()
    out = list(records)
    for i, full, vals in _each_problem(stage, records, lineages, cfg, "", True, False, status):
        pr = problems[i]
        out[i] = rec = _apply(records[i], full, vals, cfg)
        ex = rec.extra["exact"]
        new = full["criterion"] if ex["improved"] else rec.criterion
        kkt = f"KKT {rec.kkt_residual:.1e}" if rec.kkt_residual is not None else "no KKT"
        say(f"exact {i + 1}/{P} {pr.knee} Coulomb {'on' if pr.coulomb else 'off'} "
            f"{pr.constraints} {pr.speed:g} m/s: {ex['search_criterion']:.4g} -> "
            f"{new:.4g} J/m, {rec.n_agree} of {vals.size} agree, {kkt} "
            f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return out


def _best_of_starts(stage: ExactStage, i, rec, lineages, cfg, prefix: str, sens=False,
                    electrical=False) -> tuple[dict, np.ndarray]:  # fmt: skip
    """Quick solves from the record's gait and the search's next best distinct results
    (`refine_starts` in all; then the further lineages' ends, one at a time, while fewer
    than 3 (or `refine_starts`, if smaller) agree), the best of them solved to the end:
    (the full solve, the quick solves' criteria, inf where one ended off its grid's
    constraints). A full solve that ends feasible but not certified is solved once more
    from its end point. Memo keys `{prefix}{i}/q{n}`, `{prefix}{i}/full`,
    `{prefix}{i}/again` and `{prefix}{i}/own`."""
    xs = np.concatenate([np.asarray(rec.p)[None], lineages.x[i]])
    fs = np.concatenate([[-np.inf], lineages.f[i]])  # the record's gait first
    quick, vals = [], np.zeros(0)
    for n, j in enumerate(_distinct(xs, fs, len(xs))):
        if n >= cfg.refine_starts and _n_agree(vals, cfg.agree_tol) >= min(3, cfg.refine_starts):
            break
        quick.append(stage.solve(f"{prefix}{i}/q{n}", i, xs[j], quick=True,
                                 electrical=electrical))  # fmt: skip
        q = quick[-1]
        vals = np.append(vals, q["solve_criterion"] if q["solve_feasible"] else np.inf)
    b = int(np.argmin(vals)) if np.isfinite(vals).any() else 0
    start = quick[b]["p"] if quick[b]["solve_feasible"] else rec.p
    full = stage.solve(f"{prefix}{i}/full", i, start, quick=False, sens=sens,
                       electrical=electrical)  # fmt: skip
    if full["feasible"] and full["kkt_residual"] > CERTIFIED_KKT:
        # feasible, not certified: solved once more from its own end point (the last
        # bits of a solve move its active set's multipliers: benchmarks/NOTES.md §28)
        again = stage.solve(f"{prefix}{i}/again", i, full["p"], quick=False, sens=sens,
                            electrical=electrical)  # fmt: skip
        if _better_end(again, full):
            full = again
    if not electrical and rec.feasible and not _takes(full, float(rec.criterion)):
        # the best quick solve's basin, once every dip is checked, ends above the search:
        # the search's own gait solved to the end (it may be the optimum already)
        own = stage.solve(f"{prefix}{i}/own", i, rec.p, quick=False, sens=sens)
        if own["feasible"] and (not full["feasible"] or own["criterion"] < full["criterion"]):
            full = own
    return full, vals


def _better_end(new: dict, old: dict) -> bool:
    """Whether a feasible full solve `new` replaces `old`: lower by more than `TIE`, or
    at the same value (within TIE) with a smaller KKT residual."""
    if not new["feasible"]:
        return False
    c, c_old = new["criterion"], old["criterion"]
    return c < c_old * (1 - TIE) or (c <= c_old * (1 + TIE) and
                                     new["kkt_residual"] < old["kkt_residual"])  # fmt: skip


def _agreeing(vals: np.ndarray, best: float, tol: float) -> np.ndarray:
    """Which quick solves' criteria (inf: ended off their grid) lie within `tol` of best."""
    return np.isfinite(vals) & (vals <= best * (1 + tol))


def _n_agree(vals: np.ndarray, tol: float) -> int:
    """How many of the quick solves' criteria lie within `tol` of their own best."""
    ok = np.isfinite(vals)
    return int(_agreeing(vals, vals[ok].min(), tol).sum()) if ok.any() else 0


def _takes(full: dict, search_c: float) -> bool:
    """Whether a full solve replaces a search's gait of criterion `search_c`: feasible and
    not above it (within `TIE`: a tie is the same optimum, now certified)."""
    return bool(full["feasible"] and full["criterion"] <= search_c * (1 + TIE))


def electrical_stage(problems, records: list[GaitRecord], lineages, cfg, stage: ExactStage,
                     say=print, status=lambda text: None) -> list[GaitRecord]:  # fmt: skip
    """Each problem solved again for the electrical criterion C_imp = C + impact loss / L
    (the kinetic energy lost at landing, which the motors must restore), by the same
    exact solves: quick ones from the C optimum and the search's next best distinct
    results, the best solved to the end and certified. Written to each record as
    `electrical` (`_electrical_record`); the rest of the record is left as it is."""
    P = len(problems)
    t0 = time.perf_counter()
    out = list(records)
    name = _criterion(cfg.electrical)
    pre = _prefix(name)
    # (from the C optimum first)
    for i, full, vals in _each_problem(stage, records, lineages, cfg, pre, False, name, status):
        pr, rec = problems[i], records[i]
        at_c = _at_c_optimum(pr, rec, name, cfg)  # the criterion at C's optimum
        if not (full["feasible"] and full["criterion"] <= at_c * (1 + 1e-9)):
            # worse than the C optimum itself (whose quick solve ended off its grid):
            # solved to the end from there
            again = stage.solve(f"{pre}{i}/fromC", i, rec.p, quick=False, electrical=name)
            if again["feasible"] and (not full["feasible"] or
                                      again["criterion"] < full["criterion"]):  # fmt: skip
                full = again
        e = _electrical_record(pr, full, vals, cfg)
        if name != "C_imp":  # (C_imp's entries as the committed studies wrote them)
            e = {**e, "criterion_name": name, "at_c_optimum": at_c}
        out[i] = dataclasses.replace(rec, electrical=e)
        say(f"electrical {i + 1}/{P} {pr.knee} Coulomb {'on' if pr.coulomb else 'off'} "
            f"{pr.constraints} {pr.speed:g} m/s: {name} {e['criterion']:.4g} J/m (C "
            f"{e['criterion_C']:.4g} + impact {e['impact_loss_per_m']:.4g}), "
            f"{e['n_agree']} of {e['n_exact']} agree, KKT {e['kkt_residual']:.1e} "
            f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    out = _cross_electrical(problems, out, stage, cfg, say, status)
    return _repair_electrical(problems, out, stage, cfg, say)


def _at_c_optimum(pr, rec: GaitRecord, name: str, cfg) -> float:
    """The electrical criterion `name` at the C optimum's gait [J/m]."""
    if name == "C_imp":  # (as the committed studies computed it)
        return float(rec.criterion) + float(rec.impact_loss_per_m)
    robot = jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2)
    ev = jg.evaluate(robot, pr.actuators(), np.asarray(rec.p), pr.speed, cfg.n_samples,
                     pr.cons(), dense=False, criterion=name, traces=False)  # fmt: skip
    return float(ev.criterion)


def _with_electrical(records: list[GaitRecord], i: int, e: dict) -> None:
    """records[i] (a list of the stage's own) replaced by a record with `electrical` e
    (the criterion's name and its value at the C optimum carried over)."""
    old = records[i].electrical or {}
    keep = {k: old[k] for k in ("criterion_name", "at_c_optimum") if k in old}
    records[i] = dataclasses.replace(records[i], electrical={**e, **keep})


def _cross_electrical(problems, records, stage: ExactStage, cfg, say, status):
    """The problems whose C_imp* did not converge, solved again from the C_imp optima of
    every other problem of the same speed (quick solves, the best solved to the end):
    their own starts are C's optima and search results, which may all lie in C's basin.
    Returns the records, the problems solved again with their new `electrical`."""
    records = list(records)
    name = _criterion(cfg.electrical)
    pre = _prefix(name)
    todo = [i for i, r in enumerate(records) if not r.electrical["converged"]]
    for n, i in enumerate(todo):
        status(f"electrical criterion, cross round: problem {n + 1}/{len(todo)}")
        pr, old = problems[i], records[i].electrical
        others = [
            j
            for j, q in enumerate(problems)
            if j != i and (q.speed, q.prescribed_step) == (pr.speed, pr.prescribed_step)
        ]
        quick = [stage.solve(f"{pre}{i}/x{j}", i, records[j].electrical["p"], quick=True,
                             electrical=name) for j in others]  # fmt: skip
        vals = np.array([q["solve_criterion"] if q["solve_feasible"] else np.inf for q in quick])
        all_vals = np.concatenate([np.asarray(old["solves"], float), vals])
        if not np.isfinite(vals).any() or vals.min() >= old["criterion"] * (1 - 1e-6):
            e = _electrical_record(pr, _as_full(old), all_vals, cfg, old.get("source", "exact"))
        else:
            full = stage.solve(f"{pre}{i}/xfull", i, quick[int(np.argmin(vals))]["p"],
                               quick=False, electrical=name)  # fmt: skip
            better = full["feasible"] and full["criterion"] < old["criterion"]
            source = "exact-cross" if better else old.get("source", "exact")
            e = _electrical_record(pr, full if better else _as_full(old), all_vals, cfg, source)
        _with_electrical(records, i, e)
    if todo:
        now = sum(records[i].electrical["converged"] for i in todo)
        say(f"electrical cross round: {now} of {len(todo)} unconverged problems converged")
    return records


def _as_full(e: dict) -> dict:
    """An `electrical` entry read back as the solve it came from."""
    return {"criterion": e["criterion"], "feasible": e["feasible"], "p": e["p"],
            "kkt_residual": e["kkt_residual"]}  # fmt: skip


def _repair_electrical(problems, records, stage: ExactStage, cfg, say, rounds: int = 3):
    """C_imp*'s own dominance relations (Coulomb on >= off, physical >= paper), restored
    as for C (`run.dominance_violations` on the records' C_imp* entries): the dominated
    problem solved again from the dominating gait. Returns the records."""
    records = list(records)
    name = _criterion(cfg.electrical)
    for rnd in range(rounds):
        proxies = [dataclasses.replace(r, criterion=float(r.electrical["criterion"]),
                                       feasible=bool(r.electrical["feasible"]),
                                       p=tuple(r.electrical["p"])) for r in records]  # fmt: skip
        bad = dominance_violations(proxies, kinds=ORDERED[name])
        if not bad:
            break
        say(f"electrical: {len(bad)} dominance violations; solving the dominated problems "
            "again from the dominating gaits")  # fmt: skip
        index = {id(x): i for i, x in enumerate(proxies)}
        for cheap, dear in bad:
            j = index[id(dear)]
            full = stage.solve(f"{_prefix(name)}{j}/from{index[id(cheap)]}r{rnd}", j, cheap.p,
                               quick=False, electrical=name)  # fmt: skip
            lo = records[j].electrical
            if full["feasible"] and (not lo["feasible"] or full["criterion"] < lo["criterion"]):
                vals = np.asarray(lo["solves"], float)  # judged against the new best
                e = _electrical_record(problems[j], full, vals, cfg, "exact-cross")
                _with_electrical(records, j, e)
    return records


def _electrical_record(pr, full: dict, quick_vals: np.ndarray, cfg,
                       source: str = "exact") -> dict:  # fmt: skip
    """A record's `electrical` entry: C_imp* and its gait p, the criterion C and the impact
    loss per metre of that gait (C_imp = C + impact), its certificate and agreement, and
    where it came from (`source`: "exact", or "exact-cross" from another problem's)."""
    robot = jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2)
    ev = jg.evaluate(robot, pr.actuators(), np.asarray(full["p"]), pr.speed, cfg.n_samples,
                     pr.cons(), dense=False)  # fmt: skip
    best = float(full["criterion"]) if full["feasible"] else float("inf")
    agree = _agreeing(quick_vals, best, cfg.agree_tol)
    certified = bool(full["feasible"] and full["kkt_residual"] <= CERTIFIED_KKT)
    return to_plain({
        "criterion": float(full["criterion"]),
        "criterion_C": float(ev.criterion),
        "impact_loss_per_m": float(ev.impact_loss_per_m),
        **friction_extra(pr, {"transmission": ev.transmission}),  # with friction models
        "feasible": bool(full["feasible"]),
        "kkt_residual": float(full["kkt_residual"]),
        "certified": certified,
        "n_exact": int(quick_vals.size),
        "n_agree": int(agree.sum()),
        "converged": bool(certified and agree.sum() >= 3),
        "solves": [float(v) for v in quick_vals],
        "source": source,
        "p": full["p"],
    })  # fmt: skip


def _refresh(problems, records: list[GaitRecord], cfg) -> list[GaitRecord]:
    """The records with their derived fields (problems.FIELDS, and the transmission loss
    of a problem with friction models) re-evaluated at their gaits."""
    idx = np.arange(len(records))
    xs = np.array([r.p for r in records], float)
    ev = dense_eval(problems, idx, xs, cfg.n_samples, max(64, min(cfg.batch, 1024)))
    out = []
    for i, r in enumerate(records):
        more = friction_extra(problems[i], {k: v[i] for k, v in ev.items()})
        out.append(dataclasses.replace(r.with_extra(**more) if more else r,
                                       **{k: bool(ev[k][i]) if k == "feasible"
                                          else float(ev[k][i]) for k in FIELDS}))  # fmt: skip
    return out


def _plain_sensitivities(s: dict | None, rec: GaitRecord) -> dict | None:
    """The stored sensitivities with R (both radii together, r1 = r2 = R / 2), mass per
    body (7) beside mass_pairs (4), and r1, r2 None at the revolute knee
    (`jg.Sensitivities`; solves memoised before R or the per-body masses existed)."""
    if s is None:
        return None
    s = dict(s)
    if len(s.get("mass") or ()) == 4:
        s["mass_pairs"] = s["mass"]
        s["mass"] = jg.body_masses(s["mass"]).tolist()
    if s.get("R") is None and s.get("r1") is not None and s.get("r2") is not None:
        s["R"] = 0.5 * (s["r1"] + s["r2"])
    if float(rec.r1) == 0 and float(rec.r2) == 0:
        s["r1"] = s["r2"] = None
    return s


def _apply(rec: GaitRecord, full: dict, quick_vals: np.ndarray, cfg) -> GaitRecord:
    """The record with an exact solve's outcome: its gait where the solve takes it, the
    certificate, the agreement of the quick solves (`extra["exact"]`: the search's
    criterion, the quick solves', whether the solve improved on the search)."""
    search_c = float(rec.criterion) if rec.feasible else float("inf")
    # a tie is the same optimum, now with its certificate: the search may start at an
    # exact optimum (the stored starts are the committed study's)
    better = _takes(full, search_c)
    best = min(full["criterion"], search_c) if better else search_c
    agree = _agreeing(quick_vals, best, cfg.agree_tol)
    certified = bool(better and full["kkt_residual"] <= CERTIFIED_KKT)
    vals = quick_vals[agree]
    exact = {"search_criterion": search_c, "solves": [float(v) for v in quick_vals],
             "improved": bool(better and full["criterion"] < search_c)}  # fmt: skip
    return dataclasses.replace(
        rec.with_extra(exact=exact, active=full["active"] if better else []),
        p=tuple(float(x) for x in full["p"]) if better else rec.p,
        source="exact" if better else rec.source,
        kkt_residual=float(full["kkt_residual"]) if better else None,
        # (memo entries made before sensitivities needed a certificate may carry some)
        sensitivities=(to_plain(_plain_sensitivities(full["sensitivities"], rec))
                       if certified else None),
        certified=certified,
        n_exact=int(len(quick_vals)),
        n_agree=int(agree.sum()),
        agree_range=(float(vals.min()), float(vals.max())) if vals.size else None,
        converged=bool(certified and agree.sum() >= 3),
    )  # fmt: skip


def _repair_dominance(problems, records: list[GaitRecord], stage: ExactStage, cfg, say,
                      rounds: int = 3) -> tuple[list[GaitRecord], bool]:  # fmt: skip
    """The dominance relations restored: each dominated problem solved again from the
    dominating gait, taken where lower (source "exact-cross"). Returns (the records,
    whether any changed)."""
    records, changed = list(records), False
    for rnd in range(rounds):
        bad = dominance_violations(records)
        if not bad:
            break
        say(f"exact: {len(bad)} dominance violations; solving the dominated problems again "
            "from the dominating gaits")  # fmt: skip
        index = {id(r): i for i, r in enumerate(records)}
        for i, j in [(index[id(dear)], index[id(cheap)]) for cheap, dear in bad]:
            dear = records[i]  # (as this round has left them)
            full = stage.solve(f"{i}/from{j}r{rnd}", i, records[j].p, quick=False, sens=True)
            if full["feasible"] and full["criterion"] < float(dear.criterion):
                old = dear.extra["exact"]
                new = _apply(dear, full, np.asarray(old["solves"], float), cfg)
                exact = {**new.extra["exact"], "search_criterion": old["search_criterion"]}
                records[i] = dataclasses.replace(new.with_extra(exact=exact),
                                                 criterion=float(full["criterion"]),
                                                 source="exact-cross")  # fmt: skip
                changed = True
    return records, changed
