"""Continue a study's committed optima under the current exact solver and feasibility
judge, and write its results again (a maintenance step: run it when the judge or the
solver changes, so that committed gaits meet the rules the library now applies).

    .venv/bin/python dev/recertify.py docs/results/friction_study [--workers 2]

Each record (a `GaitRecord`, as the study's stages pass them) has its gait, and its
electrical gait where the study solved one, solved to the end again by the exact stage's
own solve (`jaxgait.study.exact.solve_one`, the study's settings, sensitivities included)
from where it stands. The record is replaced by one that takes the new point as the exact
stage would (`_apply`, judged against the search's own criterion, with the quick solves'
criteria of the original run as its agreement evidence); an electrical gait is replaced
when the new one is feasible and certified. Every derived field is then evaluated again
(`_refresh`) and the results written by `jaxgait.study.io.write_results`.
Prints, per record, the relative change of C* and the verdicts before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

# the gait limits and the transmission friction a record carries (in `extra`) when set
PROBLEM_EXTRAS = (
    "hip_min",
    "hip_max",
    "clearance",
    "clearance_power",
    "friction_load",
    "friction_load_back",
    "friction_static_excess",
    "friction_stribeck_speed",
)


def _config(settings: dict):
    from jaxgait.study.config import StudyConfig

    known = StudyConfig.__dataclass_fields__
    kw = {k: tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list)
          else v for k, v in settings.items() if k in known}  # fmt: skip
    return StudyConfig(**kw)


def _problem(r):
    """The problem of a GaitRecord (its gait limits and friction models from `extra`)."""
    from jaxgait.study.run import Problem

    limits = {k: float(r.extra[k]) for k in PROBLEM_EXTRAS if r.extra.get(k) is not None}
    return Problem(r.knee, r.r1, r.r2, r.coulomb, r.constraints, r.speed, r.prescribed_step,
                   **limits)  # fmt: skip


def _solve(args):
    """(index, the C solve, the electrical solve or None) of one record (a worker)."""
    import jaxgait as jg
    from jaxgait.study.exact import solve_one

    jg.enable_compilation_cache()
    from jaxgait.study.exact import CERTIFIED_KKT, _better_end

    i, r, n_samples, maxiter = args
    pr = _problem(r)
    full = solve_one(pr, np.asarray(r.p, float), False, True, False, n_samples, maxiter)
    if full["feasible"] and full["kkt_residual"] > CERTIFIED_KKT:  # as the exact stage:
        again = solve_one(pr, np.asarray(full["p"], float), False, True, False, n_samples,
                          maxiter)  # once more from its own end point  # fmt: skip
        full = again if _better_end(again, full) else full
    e = r.electrical
    full_e, ok_old = None, False
    if e and e.get("p") is not None:
        robot, act = jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2), jg.hydroid_actuators(pr.coulomb)
        ok_old = bool(jg.check_feasible(robot, act, np.asarray(e["p"], float), pr.speed,
                                        pr.cons())[0])  # under the current judge  # fmt: skip
        full_e = solve_one(pr, np.asarray(e["p"], float), False, False, True, n_samples, maxiter)
        if full_e["feasible"] and full_e["kkt_residual"] > CERTIFIED_KKT:
            again = solve_one(pr, np.asarray(full_e["p"], float), False, False, True,
                              n_samples, maxiter)  # fmt: skip
            full_e = again if _better_end(again, full_e) else full_e
    return i, full, full_e, ok_old


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="a study's results folder (its gaits.json)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--uncertified",
        action="store_true",
        help="only the records whose C or electrical optimum is not certified "
        "(an electrical gait kept infeasible is not: run once without it)",
    )
    ap.add_argument(
        "--only",
        default="",
        metavar="I,J,...",
        help="only these records (0-based positions in gaits.json)",
    )
    args = ap.parse_args(argv)
    only = {int(x) for x in args.only.split(",") if x.strip()}
    from jaxgait.study.exact import CERTIFIED_KKT, _apply, _electrical_record, _refresh
    from jaxgait.study.io import write_results
    from jaxgait.study.records import as_records

    folder = Path(args.folder)
    doc = json.loads((folder / "gaits.json").read_text())
    run, records = doc["run"], as_records(doc["records"])
    cfg = _config(run["settings"])
    before = [(r.criterion, r.feasible, r.certified) for r in records]
    certified = lambda r: r.certified and (r.electrical or {}).get("certified", True)  # noqa: E731
    jobs = [(i, r, cfg.n_samples, cfg.refine_maxiter) for i, r in enumerate(records)
            if not (args.uncertified and certified(r)) and (not only or i in only)]  # fmt: skip
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        for i, full, full_e, ok_old in pool.map(_solve, jobs):
            r = records[i]
            pr = _problem(r)
            search_c, solves = r.extra["exact"]["search_criterion"], r.extra["exact"]["solves"]
            at_search = dataclasses.replace(r, criterion=search_c,
                                            feasible=bool(np.isfinite(search_c)))  # fmt: skip
            # (where the gait came from: unchanged by continuing it)
            r = dataclasses.replace(_apply(at_search, full, np.asarray(solves, float), cfg),
                                    source=r.source)  # fmt: skip
            e = r.electrical
            # the electrical gait: continued when the new one is certified, or feasible
            # where the old one no longer is
            ok_e = (
                full_e is not None
                and full_e["feasible"]
                and (full_e["kkt_residual"] <= CERTIFIED_KKT or not ok_old)
            )
            if ok_e:
                new = _electrical_record(pr, full_e, np.asarray(e["solves"], float), cfg,
                                         e["source"])  # fmt: skip
                r = dataclasses.replace(r, electrical=new)
            elif e and not ok_old:  # kept, and no longer feasible under the current judge
                gone = {"feasible": False, "certified": False, "converged": False}
                r = dataclasses.replace(r, electrical={**e, **gone})
            records[i] = r
            print(f"[{time.perf_counter() - t0:5.0f} s] record {i + 1} of {len(records)}: "
                  f"{pr.knee} {'on' if pr.coulomb else 'off'} {pr.constraints} {pr.speed:g}: C* "
                  f"{before[i][0]:.10g} -> {full['criterion']:.10g} (feasible "
                  f"{full['feasible']}, KKT {full['kkt_residual']:.2g}); electrical "
                  f"{'kept' if not ok_e else 'continued'}", flush=True)  # fmt: skip
    problems = [_problem(r) for r in records]
    records = _refresh(problems, records, cfg)
    run["n_certified"] = int(sum(bool(r.certified) for r in records))
    run["n_converged"] = int(sum(bool(r.converged) for r in records))
    write_results(folder, records, run)
    rel = [(r.criterion - b[0]) / b[0] for r, b in zip(records, before, strict=True)]
    print(f"{sum(r.feasible for r in records)} of {len(records)} feasible, "
          f"{run['n_certified']} certified; C* changed by {min(rel):.2g} to {max(rel):.2g} "
          f"(relative)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
