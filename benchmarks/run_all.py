"""`make bench`: every product benchmark, one after the other, then ONE summary table.

    .venv/bin/python benchmarks/run_all.py                  (about 30 minutes on 2 cores)
    .venv/bin/python benchmarks/run_all.py --summary-only   (re-read the JSON files)
    .venv/bin/python benchmarks/run_all.py --only study     (run some, re-read the rest)
    .venv/bin/python benchmarks/run_all.py --summary-only --results benchmarks/results
                                                            (the committed snapshot's table)

Each benchmark runs in its own process, in turn (never two at once: they share the two
cores), prints its own table and writes its JSON to results/bench/ (git-ignored; or
--results / $JAXGAIT_BENCH_RESULTS): bench_dynamics.py, bench_criterion.py (float64),
bench_criterion.py --float32 (with JAXGAIT_X64=0 set before jaxgait is imported),
bench_nelder_mead.py, bench_nm_efficiency.py, bench_study.py, bench_compile.py,
bench_warm_start.py, bench_program.py (program sizes and compile times against the
scalar-unrolled model's commit), bench_exact_calls.py (the exact solve's calls against
the commit before the trace cache's quick key). This script then prints one table of
the figures side by side, each benchmark's rows from its own `summary_rows(result)`,
and writes it, with the per-script results, to bench.json in the same folder. A run never rewrites
benchmarks/results/, the committed snapshot that docs/benchmarks.md cites. How each
figure is measured: docs/benchmarks.md. The benchmarks import a copy of
jaxgait/ taken when this script starts (first on PYTHONPATH), so that all of them
measure one version of the code even if it is edited meanwhile; each JSON records the
hash of the sources it imported.
"""

import argparse
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import _common as cm  # noqa: E402

RUNS = (  # (name, script, arguments, extra environment, JSON it writes)
    ("dynamics", "bench_dynamics.py", [], {}, "bench_dynamics.json"),
    ("criterion_f64", "bench_criterion.py", [], {}, "bench_criterion.json"),
    (
        "criterion_f32",
        "bench_criterion.py",
        ["--float32"],
        {"JAXGAIT_X64": "0"},
        "bench_criterion_f32.json",
    ),
    ("nelder_mead", "bench_nelder_mead.py", [], {}, "bench_nelder_mead.json"),
    ("nm_efficiency", "bench_nm_efficiency.py", [], {}, "bench_nm_efficiency.json"),
    ("study", "bench_study.py", [], {}, "bench_study.json"),
    ("compile", "bench_compile.py", [], {}, "bench_compile.json"),
    ("warm_start", "bench_warm_start.py", [], {}, "bench_warm_start.json"),
    ("program", "bench_program.py", [], {}, "bench_program.json"),
    ("exact_calls", "bench_exact_calls.py", [], {}, "bench_exact_calls.json"),
)


def snapshot():
    """Copy jaxgait/ to a temporary folder put first on PYTHONPATH, so that every benchmark
    of this run measures the same code even while jaxgait/ is being edited."""
    tmp = Path(tempfile.mkdtemp(prefix="jaxgait-snapshot-"))
    shutil.copytree(HERE.parent / "jaxgait", tmp / "jaxgait",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    path = os.pathsep.join(p for p in (str(tmp), os.environ.get("PYTHONPATH")) if p)
    return tmp, {"PYTHONPATH": path}


def run_benchmarks(only=None, base_env=None):
    """Run every benchmark (or those named in `only`); returns {name: wall seconds}."""
    walls = {}
    for name, script, args, env, _ in RUNS:
        if only and name not in only:
            continue
        print(f"\n===== {script} {' '.join(args)} =====", flush=True)
        t0 = time.perf_counter()
        # NOTE: base_env (the snapshot's PYTHONPATH) must reach the child: without it a
        # benchmark imports the working copy (the editable install), not the snapshot
        subprocess.run(
            [sys.executable, str(HERE / script), *args],
            check=True,
            env={**os.environ, **(base_env or {}), **env},
        )
        walls[name] = time.perf_counter() - t0
    return walls


def load(folder):
    out = {}
    for name, *_, js in RUNS:
        path = Path(folder) / js
        out[name] = json.loads(path.read_text()) if path.exists() else None
    return out


def _g(x):
    if x is None:
        return "–"
    return x if isinstance(x, str) else f"{x:.4g}"


def summary_rows(script, result):
    """The rows of one benchmark's result: its script's `summary_rows`, imported."""
    return importlib.import_module(Path(script).stem).summary_rows(result)


def table(res):
    """Rows (figure, jaxgait, baseline, ratio, note): each benchmark's own, in turn, then
    the peak RSS of every benchmark process."""
    rows = []
    for name, script, *_ in RUNS:
        if res.get(name):
            rows += summary_rows(script, res[name])
    for name, r in res.items():
        if r:
            rss = r.get("meta", {}).get("peak_rss_mib")
            how = "resource.getrusage(RUSAGE_SELF).ru_maxrss"
            rows.append(cm.row(f"peak RSS MiB, {name} process", rss, None, None, how))
    return rows


def print_table(rows):
    print("| figure | jaxgait | baseline | ratio | note |")
    print("|---|---:|---:|---:|---|")
    for r in rows:
        print(
            f"| {r['figure']} | {_g(r['jaxgait'])} | {_g(r['baseline'])} | "
            f"{_g(r['ratio'])} | {r['note']} |"
        )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--summary-only", action="store_true", help="do not run, re-read JSON")
    names = [r[0] for r in RUNS]
    ap.add_argument("--only", nargs="+", choices=names, help="run these, re-read the rest")
    ap.add_argument(
        "--no-snapshot",
        dest="snapshot",
        action="store_false",
        help="import jaxgait/ itself in every benchmark, not the copy taken at the start "
        "(which keeps one version of the code for the whole run)",
    )
    ap.add_argument(
        "--results",
        default=cm.RESULTS,
        help="the folder the benchmarks write their JSON to and the summary reads "
        f"(default {os.path.relpath(cm.RESULTS)}, or $JAXGAIT_BENCH_RESULTS; the committed "
        f"snapshot, {os.path.relpath(cm.SNAPSHOT)}, with --summary-only only)",
    )
    a = ap.parse_args()
    if os.path.realpath(a.results) == os.path.realpath(cm.SNAPSHOT) and not a.summary_only:
        ap.error(f"{cm.SNAPSHOT} is the committed snapshot: runs write elsewhere")
    up0 = cm.uptime()
    t0 = time.perf_counter()
    tmp, base_env = snapshot() if a.snapshot and not a.summary_only else (None, None)
    base_env = {**(base_env or {}), "JAXGAIT_BENCH_RESULTS": os.path.abspath(a.results)}
    if tmp:
        print(f"jaxgait/ copied to {tmp} at {time.strftime('%H:%M:%S')}", flush=True)
    try:
        walls = {} if a.summary_only else run_benchmarks(a.only, base_env)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    total = time.perf_counter() - t0
    res = load(a.results)
    rows = table(res)
    prev_path = Path(a.results) / "bench.json"
    prev = json.loads(prev_path.read_text())["meta"] if prev_path.exists() else {}
    if a.summary_only or a.only:  # keep the run's own start and wall times
        up0 = prev.get("uptime_start", up0) if a.summary_only else up0
        walls = {**(prev.get("wall_s") or {}), **walls}
        total = prev.get("total_wall_s") if a.summary_only else None
    meta = {k: r.get("meta", {}) for k, r in res.items() if r}
    versions = {k: m.get("jaxgait_source", {}).get("sha256") for k, m in meta.items()}
    print(f"\n===== summary ({up0}) =====")
    print_table(rows)
    for k, m in meta.items():
        src = m.get("jaxgait_source", {})
        la = m.get("uptime", "").partition("load average:")[2].strip()
        print(
            f"{k}: {m.get('date')}, load average at its end {la or '?'}, "
            f"jaxgait source {src.get('sha256')} ({src.get('latest_mtime')})"
        )
    if len(set(versions.values())) > 1:
        print(
            "WARNING: the benchmarks measured different versions of jaxgait's source "
            f"(sha256 prefix per benchmark): {versions}"
        )
    if walls:
        tot = f"; total {total:.0f}" if total else ""
        print("wall s: " + ", ".join(f"{k} {v:.0f}" for k, v in walls.items()) + tot)
    out = {
        "meta": {
            **cm.meta(),
            "uptime_start": up0,
            "wall_s": walls or None,
            "total_wall_s": total if walls else None,
            "summary_written": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "peak_f64": cm.peak_flops(64),
            "peak_f32": cm.peak_flops(32),
        },
        "jaxgait_source": versions,
        "table": rows,
        "results": res,
    }
    if a.summary_only and os.path.realpath(a.results) == os.path.realpath(cm.SNAPSHOT):
        return  # the snapshot is only read
    print(f"wrote {os.path.relpath(cm.write_json('bench.json', out, a.results))}")


if __name__ == "__main__":
    main()
