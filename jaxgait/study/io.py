"""A study's files: writing a results folder (gaits.json, summary.csv, figures,
report.md) and reading gaits.json back.

Every file goes through `atomic_write` (jaxgait.files: a temporary file in the same
folder, flushed to disk, then `os.replace`), so a reader never sees half a file, whatever
kills the writer.
Non-finite numbers are written to gaits.json as Python's json writes them (NaN,
Infinity), which `load_results` reads back.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Collection
from pathlib import Path
from typing import Any

from ..files import atomic_write
from .records import GaitRecord, as_records, to_plain

__all__ = [
    "atomic_write",
    "find_results",
    "load_results",
    "write_results",
    "csv_text",
    "CSV_COLUMNS",
    "RESULTS_ENV",
    "DEFAULT_RESULTS",
]

RESULTS_ENV = "JAXGAIT_RESULTS"  # names a results folder explicitly
DEFAULT_RESULTS = ("results/friction_study", "results/quick")  # looked for in this order

CSV_COLUMNS = (
    "knee", "r1", "r2", "coulomb", "constraints", "speed", "criterion", "cost_of_transport",
    "feasible", "source", "n_evals", "spread_min", "spread_median", "spread_max",
    "n_feasible_starts", "step_length", "period", "impact_loss_per_m", "max_violation",
    "n_starts", "n_lineages", "n_agree", "converged", "last_improvement", "agree_lo", "agree_hi",
)  # fmt: skip


def find_results(bases=(".", "..")) -> Path:
    """The results folder to read: $JAXGAIT_RESULTS when set (it must hold gaits.json),
    else the first of results/friction_study, results/quick (`DEFAULT_RESULTS`) that
    holds a gaits.json under one of `bases` (default: the working folder and its parent,
    so a notebook finds the repository's results from notebooks/ or from the root).
    FileNotFoundError saying what to run when there is none."""
    env = os.environ.get(RESULTS_ENV)
    if env:
        if not (Path(env) / "gaits.json").is_file():
            raise FileNotFoundError(f"${RESULTS_ENV} = {env!r} holds no gaits.json")
        return Path(env)
    for rel in DEFAULT_RESULTS:
        for base in bases:
            d = Path(base) / rel
            if (d / "gaits.json").is_file():
                return d
    raise FileNotFoundError(
        f"no results folder: none of {', '.join(DEFAULT_RESULTS)} holds a gaits.json. Run "
        "`make friction-study` (or `make friction-study QUICK=1` for a quick one), or set "
        f"${RESULTS_ENV} to a results folder."
    )


def load_results(out_dir) -> tuple[list[GaitRecord], dict]:
    """(records, run_info) from `out_dir`/gaits.json, the records as GaitRecords (what
    they do not model, such as seed and jaxgait_version, in `record.extra`).
    FileNotFoundError when the file is missing, ValueError when it is not valid JSON,
    lacks "run" / "records", or a record lacks a required key."""
    path = Path(out_dir) / "gaits.json"
    if not path.is_file():
        raise FileNotFoundError(f"no results file {str(path)!r} (run the study first)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict) or "run" not in data or "records" not in data:
        raise ValueError(f'{path}: expected an object with keys "run" and "records"')
    records, run_info = data["records"], data["run"]
    if not isinstance(records, list) or not isinstance(run_info, dict):
        raise ValueError(f'{path}: "records" must be a list and "run" an object')
    try:
        return as_records(records), run_info
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e


def csv_text(records) -> str:
    """summary.csv: one row per record, columns `CSV_COLUMNS` (empty where unknown)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in as_records(records):
        row = r.to_dict()
        sp = r.spread.to_dict() if r.spread else {}
        lo, hi = r.agree_range if r.agree_range else (None, None)
        row.update({
            "spread_min": sp.get("min"), "spread_median": sp.get("median"),
            "spread_max": sp.get("max"), "n_feasible_starts": sp.get("n_feasible"),
            "agree_lo": lo, "agree_hi": hi,
        })  # fmt: skip
        w.writerow(["" if row.get(c) is None else row[c] for c in CSV_COLUMNS])
    return buf.getvalue()


def write_results(
    out_dir, records, run_info, *, figures: bool | Collection[str] = True
) -> dict[str, Any]:
    """Write a study's results into `out_dir` (created if needed), each file atomically:

    gaits.json ({"run": run_info, "records": [record + seed + jaxgait_version]}),
    summary.csv (one row per record, columns `CSV_COLUMNS`), the figures of
    `report.FIGURES` whose data is present (`figures`: True for all, False for none, or
    the names of those to draw; Fig. 4 / 5 re-evaluate the gaits nearest 1 m/s of the
    "physical" set with Coulomb on, on `FIGURE_SAMPLES` nodes), and report.md. A figure whose data
    is absent is skipped and the report says why. `records`: dicts or GaitRecords.
    Returns {"files": [names written], "skipped": {figure: reason}, "summary":
    summarize(records, run_info) or None}.
    """
    from .figures import FIGURE_SAMPLES, FIGURES, draw_figures
    from .markdown import report_text
    from .records import GaitCache
    from .summary import summarize

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run_info = to_plain(dict(run_info))
    records = as_records(records)
    stored = [{**r.to_dict(), "seed": run_info.get("seed"),
               "jaxgait_version": run_info.get("jaxgait_version")} for r in records]  # fmt: skip
    text = json.dumps({"run": run_info, "records": stored}, indent=1, default=str)
    atomic_write(out / "gaits.json", text)
    atomic_write(out / "summary.csv", csv_text(records))
    files = ["gaits.json", "summary.csv"]

    gaits = GaitCache(FIGURE_SAMPLES)
    summary = summarize(records, run_info) if records else None
    if not records:
        written, skipped = {}, {name: "no records" for name in FIGURES}
    else:
        names = set(FIGURES) if figures is True else set(figures or ())
        written, skipped = draw_figures(out, records, gaits, names)
    files += list(written.values())
    atomic_write(out / "report.md", report_text(records, run_info, summary, written,
                                                skipped, gaits))  # fmt: skip
    files.append("report.md")
    return {"files": files, "skipped": skipped, "summary": summary}
