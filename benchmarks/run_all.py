"""`make bench`: every benchmark, one after the other, then ONE summary table.

    .venv/bin/python benchmarks/run_all.py                  (about 15 minutes on 2 cores)
    .venv/bin/python benchmarks/run_all.py --summary-only   (re-read the JSON files)
    .venv/bin/python benchmarks/run_all.py --only study     (run some, re-read the rest)

Each benchmark runs in its own process, in turn (never two at once: they share the two
cores), prints its own table and writes its JSON under benchmarks/results/:
bench_dynamics.py, bench_criterion.py (float64), bench_criterion.py --float32 (with
JAXGAIT_X64=0 set before jaxgait is imported), bench_nelder_mead.py,
bench_nm_efficiency.py, bench_study.py, bench_kernels.py, bench_versions.py.
This script then prints one table of the figures side by side and writes it, with the
per-script results, to benchmarks/results/bench.json. How each figure is measured:
docs/benchmarks.md. The benchmarks import a copy of jaxgait/ taken when this script
starts (first on PYTHONPATH), so that all of them measure one version of the code even
if it is edited meanwhile; each JSON records the hash of the sources it imported.
"""

import argparse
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
    ("kernels", "bench_kernels.py", [], {}, "bench_kernels.json"),
    ("versions", "bench_versions.py", [], {}, "bench_versions.json"),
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
        # NOTE: base_env (the snapshot's PYTHONPATH) was once dropped here, and every
        # benchmark imported the working copy (the editable install) instead
        subprocess.run(
            [sys.executable, str(HERE / script), *args],
            check=True,
            env={**os.environ, **(base_env or {}), **env},
        )
        walls[name] = time.perf_counter() - t0
    return walls


def load():
    out = {}
    for name, *_, js in RUNS:
        path = Path(cm.RESULTS) / js
        out[name] = json.loads(path.read_text()) if path.exists() else None
    return out


def _g(x):
    if x is None:
        return "–"
    return x if isinstance(x, str) else f"{x:.4g}"


def table(res):
    """Rows (figure, jaxgait, baseline, ratio, note)."""
    rows = []
    add = lambda *r: rows.append(
        dict(zip(("figure", "jaxgait", "baseline", "ratio", "note"), r, strict=True))
    )
    crit = {k: res[k] for k in ("criterion_f64", "criterion_f32") if res.get(k)}
    for c in crit.values():
        dt = c["meta"]["dtype"]
        for r in c["rows"]:
            for b, rate in r["value"].items():
                add(
                    f"C_E evals/s {dt} {r['knee'].upper()} batch {b}",
                    rate,
                    r["numpy"],
                    rate / r["numpy"],
                    "baseline: NumPy per-gait loop (float64), same process",
                )
    c64 = res.get("criterion_f64")
    if c64:
        for r in c64["rows"]:
            if "grad" in r:
                add(
                    f"gradients/s float64 {r['knee'].upper()} batch 1024",
                    r["grad"],
                    r["value"]["1024"],
                    r["grad_value_cost"],
                    "baseline: C_E evals/s at 1024; ratio = cost of a gradient in values "
                    "(forward differences: 17)",
                )
    st = res.get("study")
    if st:
        j, s = st["jaxgait"], st["scipy"]
        n, m = j["searches"], s["searches_timed"]
        me = st["meta"]["max_evals"]
        add(
            "study batch NM iterations/s",
            j["iterations_per_s"],
            s["iterations_per_s"],
            j["iterations_per_s"] / s["iterations_per_s"],
            f"baseline: scipy NM on the NumPy C_E, {m} searches; sum of completed "
            "iterations / wall",
        )
        add(
            f"study batch NM time s ({n} searches, budget {me})",
            j["wall_s"],
            s["extrapolated_s"],
            st["ratio"],
            f"baseline: scipy's mean over {m} searches x {n} (extrapolated); jaxgait "
            f"compile apart; converged jaxgait {j['converged']}/{n}, scipy "
            f"{s['converged']}/{m}",
        )
        add(
            "study batch NM evaluations/s",
            j["evaluations_per_s"],
            s["evaluations_per_s"],
            j["evaluations_per_s"] / s["evaluations_per_s"],
            "evaluations counted per search (what each search asked for)",
        )
        add(
            f"study subset: jaxgait C_E <= scipy's ({m} searches)",
            f"{st['jaxgait_better_or_equal']}/{m}",
            None,
            None,
            "both at their best vertex, each on its own implementation; see bench_study.json",
        )
    if c64:
        ck = c64["rows"][0]["compile_s"]
        rk = c64["rows"][1]["compile_s"] if len(c64["rows"]) > 1 else {}
        add(
            "compile s jg.evaluate (CK, one gait, dense)",
            ck.get("evaluate"),
            None,
            None,
            "first call less second",
        )
        for r in c64["rows"]:
            cs = [r["compile_s"][b] for b in r["value"]]
            add(
                f"compile s jit(vmap(jg.penalized)) {r['knee'].upper()}",
                f"{min(cs):.1f}–{max(cs):.1f}",
                None,
                None,
                "batches 1–8192; trace + lower + compile",
            )
        add(
            "compile s jg.evaluate_many (CK, batch 1024, dense)",
            ck.get("evaluate_many_1024"),
            None,
            None,
            "first call less second",
        )
        add(
            "compile s jit(vmap(jax.grad(C_E))) batch 1024",
            f"{ck.get('grad', float('nan')):.1f} / {rk.get('grad', float('nan')):.1f}",
            None,
            None,
            "CK / RK",
        )
    if st:
        add(
            "compile s jg.nelder_mead on C_E (312 searches)",
            st["jaxgait"]["compile_s"],
            None,
            None,
            "first call (max_evals=1) less second",
        )
    dy = res.get("dynamics")
    if dy:
        cd = dy["compile_s"]
        add(
            "compile s jit(vmap(jg.ssp_inverse_dynamics)) batch 1000",
            f"{cd.get('ck_1000', float('nan')):.1f} / {cd.get('rk_1000', float('nan')):.1f}",
            None,
            None,
            "CK / RK",
        )
        for r in dy["rows"]:
            if r["batch"] == 100000:
                add(
                    f"SSP inverse dynamics states/s {r['knee'].upper()} batch 100000",
                    r["jaxgait"],
                    r["numpy_loop"],
                    r["jaxgait"] / r["numpy_loop"],
                    "baseline: NumPy per-state loop",
                )
    for c in crit.values():
        dt = c["meta"]["dtype"]
        for r in c["rows"]:
            mem = r["memory"]["1024"]
            add(
                f"XLA buffers MiB, C_E {dt} {r['knee'].upper()} batch 1024",
                mem["total"] / 2**20,
                None,
                None,
                f"temp {mem['temp'] / 2**20:.2f} + arguments {mem['argument'] / 2**20:.2f} + "
                f"output {mem['output'] / 2**20:.3f} (memory_analysis)",
            )
    for name, r in res.items():
        if r:
            add(
                f"peak RSS MiB, {name} process",
                r["meta"].get("peak_rss_mib"),
                None,
                None,
                "resource.getrusage(RUSAGE_SELF).ru_maxrss",
            )
    for c in crit.values():
        dt = c["meta"]["dtype"]
        for r in c["rows"]:
            f = r["flops"]
            add(
                f"XLA flops per C_E eval {dt} {r['knee'].upper()}",
                f["per_eval"],
                None,
                None,
                f"+ {f['transcendentals_per_eval']:.0f} transcendentals (cost_analysis / "
                "batch 1024)",
            )
            add(
                f"achieved GFLOP/s C_E {dt} {r['knee'].upper()}",
                f["achieved_best"] / 1e9,
                f["peak"] / 1e9,
                f["fraction_of_peak_best"],
                f"best batch; baseline: peak ({c['meta']['peak']['how']}); ratio = fraction",
            )
    for k in (res.get("kernels") or {}).get("rows", []):
        add(
            f"{k['kernel']}, ms",
            k["new_ms"],
            k["baseline_ms"],
            k["speedup"],
            "baseline: the kernel it replaced (benchmarks/NOTES.md); ratio = speed-up",
        )
    ver = (res.get("versions") or {}).get("rows", [])
    for v in ver[1:]:
        for knee in ("ck", "rk"):
            add(
                f"C_E ms {knee.upper()} batch 1024, {v['version']} "
                f"(512-bit flag {'on' if v['512-bit flag'] else 'off'})",
                v[f"{knee} C_E [ms]"],
                ver[0][f"{knee} C_E [ms]"],
                v[f"{knee} speed-up"],
                f"baseline: commit {ver[0]['version']}, same run; ratio = speed-up",
            )
    grad = (res.get("versions") or {}).get("gradient", [])
    for g in grad[1:]:
        for knee in ("ck", "rk"):
            add(
                f"grad C_E ms {knee.upper()} batch 1024, {g['version']}",
                g[f"{knee} grad [ms]"],
                grad[0][f"{knee} grad [ms]"],
                g[f"{knee} grad speed-up"],
                f"baseline: commit {grad[0]['version']}, same run; ratio = speed-up; "
                f"grad/value {g[f'{knee} grad/value']:.2f} (was "
                f"{grad[0][f'{knee} grad/value']:.2f})",
            )
    eff = res.get("nm_efficiency")
    for w in (eff or {}).get("rows", []):
        add(
            f"NM on C_E useful evals/s, {w['B']} searches, {w['solver']}",
            w["useful_per_s"],
            w["raw_per_s"],
            w["eff"],
            f"baseline: raw jit(vmap(C_E)) in a loop at batch {w['lanes']}; ratio = share "
            f"of raw ({w['eff_cpu']:.2f} by CPU time); max_evals {w['max_evals']}",
        )
    nm = res.get("nelder_mead")
    if nm:
        for w in nm["rows"]:
            if w["B"] == max(x["B"] for x in nm["rows"]):
                add(
                    f"Rosenbrock 5-D NM, {w['B']} searches, s",
                    w["t_ours"],
                    w["t_sc"],
                    w["t_sc"] / w["t_ours"],
                    "baseline: scipy loop",
                )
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
    a = ap.parse_args()
    up0 = cm.uptime()
    t0 = time.perf_counter()
    tmp, base_env = snapshot() if a.snapshot and not a.summary_only else (None, None)
    if tmp:
        print(f"jaxgait/ copied to {tmp} at {time.strftime('%H:%M:%S')}", flush=True)
    try:
        walls = {} if a.summary_only else run_benchmarks(a.only, base_env)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    total = time.perf_counter() - t0
    res = load()
    rows = table(res)
    prev_path = Path(cm.RESULTS) / "bench.json"
    prev = json.loads(prev_path.read_text())["meta"] if prev_path.exists() else {}
    if a.summary_only or a.only:  # keep the run's own start and wall times
        up0 = prev.get("uptime_start", up0) if a.summary_only else up0
        walls = {**(prev.get("wall_s") or {}), **walls}
        total = prev.get("total_wall_s") if a.summary_only else None
    versions = {k: r["meta"].get("jaxgait_source", {}).get("sha256") for k, r in res.items() if r}
    print(f"\n===== summary ({up0}) =====")
    print_table(rows)
    for k, r in res.items():
        if r:
            src = r["meta"].get("jaxgait_source", {})
            la = r["meta"].get("uptime", "").partition("load average:")[2].strip()
            print(
                f"{k}: {r['meta'].get('date')}, load average at its end {la or '?'}, "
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
    print(f"wrote {os.path.relpath(cm.write_json('bench.json', out))}")


if __name__ == "__main__":
    main()
