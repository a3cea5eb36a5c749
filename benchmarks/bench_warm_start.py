"""A later process's first results, with and without the traced programs kept on disk.

    .venv/bin/python benchmarks/bench_warm_start.py     (about 9 minutes on 2 cores)

JAX's compilation cache keeps XLA's compiled programs, so a second process skips
compiling, but it still traces and lowers every program afresh. jaxgait also keeps the
traced programs of its main entry points beside that cache (jaxgait/_runtime/trace_cache.py).
This benchmark measures what that saves: for each setting (JAXGAIT_TRACE_CACHE=1, the
default, and =0) it makes an empty cache folder, runs the same child process twice on
it (the first fills the caches, the second is the one measured) and reports the second
run's times: importing jaxgait, the first `jg.evaluate`, `jg.penalized` and
`jg.check_feasible` of a gait, a Nelder-Mead search on `jg.objective`, a batch of
`jg.evaluate_many`, and a tiny study (sweeps/tiny.toml, the test suite's). The values the
child computes must be equal, bit for bit, in all four runs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common as cm

TINY = (Path(__file__).resolve().parents[1] / "sweeps" / "tiny.toml").read_text()

CHILD = r"""
import json, sys, time
from pathlib import Path
t0 = time.perf_counter()
import jax, jax.numpy as jnp
import jaxgait as jg
jg.enable_compilation_cache(sys.argv[1])
out, values = {"import_s": time.perf_counter() - t0}, {}

def timed(name, fn):
    t = time.perf_counter()
    r = jax.block_until_ready(fn())
    out[name] = time.perf_counter() - t
    return r

RK, ON = jg.hydroid("rk"), jg.hydroid_actuators(True)
p = jg.initial_params(RK, 0.8)
ev = timed("evaluate_s", lambda: jg.evaluate(RK, ON, p, 0.8))
values["evaluate"] = [float(ev.criterion).hex(), float(jnp.sum(ev.torque)).hex()]
values["penalized"] = float(timed("penalized_s", lambda: jg.penalized(RK, ON, p, 0.8))).hex()
ok, worst = timed("check_feasible_s", lambda: jg.check_feasible(RK, ON, p, 0.8))
values["check_feasible"] = [bool(ok), float(worst).hex()]
B = 8
x0 = jnp.asarray(p) * (1 + 0.02 * jax.random.normal(jax.random.PRNGKey(0), (B, 16)))
args = (jg.stack([RK] * B), jg.stack([ON] * B),
        jg.stack([jg.constraint_set("physical", margin=0.05)] * B), jnp.full(B, 0.8))
res = timed("nelder_mead_s", lambda: jg.nelder_mead(jg.objective(17), x0, *args,
                                                    max_evals=300, lanes=B))
values["nelder_mead"] = [float(v).hex() for v in res.f]
robots = jg.stack([jg.hydroid("ck"), RK])
knees = jax.tree.map(lambda x: x[:, None], robots)
speeds = jnp.linspace(0.2, 1.4, 13)
many = timed("evaluate_many_s", lambda: jg.evaluate_many(knees, ON, jnp.stack([p] * 13), speeds))
values["evaluate_many"] = [float(v).hex() for v in many.criterion.ravel()]
from jaxgait import cli
t = time.perf_counter()
try:
    cli.main(["study", sys.argv[2], "--output", sys.argv[3], "--fresh"])
except SystemExit as e:
    if e.code not in (0, None):
        raise
out["tiny_study_s"] = time.perf_counter() - t
records = json.loads((Path(sys.argv[3]) / "gaits.json").read_text())["records"]
values["tiny_study"] = [float(r["criterion"]).hex() for r in records]
print("RESULT " + json.dumps({"times": out, "values": values}), flush=True)
"""

FIELDS = (  # (key, label): seconds in the second process, lower is better
    ("import_s", "import jaxgait"),
    ("evaluate_s", "first jg.evaluate"),
    ("penalized_s", "first jg.penalized"),
    ("check_feasible_s", "first jg.check_feasible"),
    ("nelder_mead_s", "8 Nelder-Mead searches x 300 evaluations"),
    ("evaluate_many_s", "jg.evaluate_many over 2 knees x 13 speeds"),
    ("tiny_study_s", "a tiny study (4 problems x 3 starts)"),
)


def run_child(traces: bool, folder: str) -> dict:
    env = {**os.environ, "JAXGAIT_TRACE_CACHE": "1" if traces else "0"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    config = os.path.join(folder, "tiny.toml")
    with open(config, "w") as fh:
        fh.write(TINY)
    cmd = [sys.executable, "-c", CHILD, os.path.join(folder, "cache"), config,
           os.path.join(folder, "out")]  # fmt: skip
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"the benchmark's child process failed:\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT ") :])


def summary_rows(res: dict) -> list[dict]:
    """This benchmark's rows of `make bench`'s summary table, from its JSON `res`."""
    new, old = res["kept_traces"]["times"], res["no_kept_traces"]["times"]
    total_new = sum(new[k] for k, _ in FIELDS[1:])
    total_old = sum(old[k] for k, _ in FIELDS[1:])
    rows = [cm.row(f"later process: {label}, s", new[k], old[k], old[k] / new[k],
                   "baseline: the same process without kept traces (JAXGAIT_TRACE_CACHE=0)")
            for k, label in FIELDS[1:]]  # fmt: skip
    rows.append(cm.row("later process: all of the above, s", total_new, total_old,
                       total_old / total_new, "both with a warm compilation cache"))  # fmt: skip
    return rows


def main():
    t0 = time.perf_counter()
    up = cm.uptime()
    res = {}
    for name, traces in (("kept_traces", True), ("no_kept_traces", False)):
        with tempfile.TemporaryDirectory(prefix="jaxgait-warm-") as folder:
            first = run_child(traces, folder)  # fills the caches
            res[name] = run_child(traces, folder)
            res[name]["first_run_times"] = first["times"]
            res[name]["same_as_first_run"] = first["values"] == res[name]["values"]
    res["same_values"] = res["kept_traces"]["values"] == res["no_kept_traces"]["values"]
    res["wall_s"] = time.perf_counter() - t0
    res["meta"] = {**cm.meta(), "uptime_start": up, "peak_rss_mib": cm.peak_rss_mib()}
    new, old = res["kept_traces"]["times"], res["no_kept_traces"]["times"]
    print(f"{'second process, s':44s} {'kept traces':>12s} {'without':>10s} {'ratio':>7s}")
    for k, label in FIELDS:
        print(f"{label:44s} {new[k]:12.2f} {old[k]:10.2f} {old[k] / new[k]:7.2f}")
    for row in summary_rows(res)[-1:]:
        print(f"{row['figure']:44s} {row['jaxgait']:12.2f} {row['baseline']:10.2f} "
              f"{row['ratio']:7.2f}")  # fmt: skip
    runs = ("kept_traces", "no_kept_traces")
    same = [res["same_values"]] + [res[k]["same_as_first_run"] for k in runs]
    print(f"values equal in all four runs: {all(same)}")
    print(f"wall {res['wall_s']:.0f} s")
    print("wrote", cm.write_json("bench_warm_start.json", res))
    if not all(same):
        raise SystemExit("the kept traces changed a value")


if __name__ == "__main__":
    main()
