"""The commands' work, once `jaxgait_cli` has checked the arguments and said what runs.

Importing this module imports jaxgait (and JAX). Errors a user can act on (a study
that cannot run as asked, a bad configuration) become `UsageError`: one line, exit 2.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from pathlib import Path

import jaxgait as jg
from jaxgait.study.config import load_config, parse_config
from jaxgait.study.errors import ConfigError, StudyError
from jaxgait.study.lock import hold
from jaxgait.study.run import run_study

from ._common import EXIT_NOT_CONVERGED, EXIT_OK, UsageError, say
from ._format import gait_lines, verdict


@contextlib.contextmanager
def _study_errors():
    """A study that cannot run as asked (folder in use, unreadable checkpoint, folder
    that cannot be made) as a UsageError: one line, exit 2."""
    try:
        yield
    except StudyError as e:
        raise UsageError(str(e)) from None


def _run(cfg, out, fresh: bool, quiet: bool, report: bool) -> dict:
    jg.enable_compilation_cache()
    return run_study(cfg, output=out, fresh=fresh, progress=not quiet, report=report)


def _as_dict(record) -> dict:
    """A study record as a plain dict (run_study's records are dicts or GaitRecords)."""
    return record.to_dict() if hasattr(record, "to_dict") else dict(record)


def study(args, out: str) -> int:
    try:
        cfg = load_config(args.config)
    except ConfigError as e:
        raise UsageError(f"bad configuration: {e}") from None
    with _study_errors(), hold(out):  # run_study holds it too (the lock is re-entrant)
        res = _run(cfg, out, args.fresh, args.quiet, report=True)
    recs = [_as_dict(r) for r in res["records"]]
    n_bad = sum(not r["feasible"] for r in recs)
    n_conv = sum(bool(r.get("converged")) for r in recs)
    print(f"wrote {out}/report.md: {len(recs)} gaits, {n_bad} infeasible, {n_conv} converged, "
          f"{res['run_info']['wall_time_s']:.0f} s")  # fmt: skip
    return EXIT_OK


def _write_json(path: Path, data) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def optimize(args, doc: dict, out: str) -> int:
    try:
        cfg = parse_config(doc, "the arguments")
    except ConfigError as e:
        raise UsageError(f"bad argument: {e}") from None
    folder = Path(out)
    with _study_errors(), hold(folder):  # held while the gait files are written too
        res = _run(cfg, out, fresh=True, quiet=args.quiet, report=False)
        rec = _as_dict(res["records"][0])
        rec.update(seed=cfg.seed, n_samples=cfg.n_samples, jaxgait_version=jg.__version__,
                   wall_time_s=res["run_info"].get("wall_time_s"))  # fmt: skip
        say(args, "drawing gait.png")
        from jaxgait import plots
        from jaxgait.study.figures import FIGURE_SAMPLES
        from jaxgait.study.records import evaluate_record

        # the figure's curves on a fine resampling, not on the search's nodes, under the
        # record's own constraints (its set and gait limits); the verdict is the record's,
        # so no dense feasibility grid
        robot, ev = evaluate_record(rec, FIGURE_SAMPLES, dense=False)
        from jaxgait.study.records import record_actuators

        names = jg.sample_constraints(record_actuators(rec))  # (the drives' rows named)
        plots.gait_figure(robot, ev, path=folder / "gait.png", names=names)
        ranges = drive_ranges(rec)
        if ranges:
            rec["drive_ranges"] = ranges
        _write_json(folder / "gait.json", rec)
        # a fresh run's checkpoint is never resumed: the folder keeps the two results only
        (folder / "checkpoint.npz").unlink(missing_ok=True)
    print("\n".join(gait_lines(rec, f"{folder / 'gait.json'}, {folder / 'gait.png'}")))
    bad = verdict(rec)
    for line in bad:
        print(line, file=sys.stderr)
    return EXIT_NOT_CONVERGED if bad else EXIT_OK


DRIVE_SAMPLES = 2001  # uniform times of the step at which a drive's ranges are read


def drive_ranges(rec: dict) -> list[dict]:
    """Each linear drive's stroke [m], force [N] and moment arm [m] ranges over the gait
    of an optimize record (min and max on `DRIVE_SAMPLES` times), with its limits."""
    from jaxgait.study.records import record_actuators, record_drives

    specs = record_drives(rec)
    if not specs or rec.get("p") is None:
        return []
    robot = jg.hydroid(rec["knee"], r1=float(rec["r1"]), r2=float(rec["r2"]))
    traces = jg.drive_traces(robot, record_actuators(rec), rec["p"], float(rec["speed"]),
                             n=DRIVE_SAMPLES)  # fmt: skip
    span = lambda x: [float(min(x)), float(max(x))]  # noqa: E731
    return [{"joint": t.name, "stroke": span(t.length), "force": span(t.force),
             "moment_arm": span(t.moment_arm),
             "limits": {k: v for k, v in d.to_dict().items()
                        if k in ("stroke_min", "stroke_max", "force_max")}}
            for d, t in zip(specs, traces, strict=True)]  # fmt: skip


def show(args) -> int:
    from jaxgait.study.report import format_summary, load_results, summarize

    try:
        records, run_info = load_results(args.results)
    except (FileNotFoundError, ValueError) as e:
        raise UsageError(str(e)) from None
    if not records:
        raise UsageError(f"{args.results}/gaits.json holds no gaits")
    try:
        text = format_summary(summarize(records))
    except (KeyError, TypeError, ValueError) as e:
        raise UsageError(f"{args.results}/gaits.json: cannot summarise its records ({e})") from None
    print(text)
    wall = run_info.get("wall_time_s")
    took = f" in {float(wall):.0f} s" if isinstance(wall, int | float) else ""
    print(f"run finished {run_info.get('finished', '?')}{took}; full report: "
          f"{Path(args.results) / 'report.md'}")  # fmt: skip
    return EXIT_OK
