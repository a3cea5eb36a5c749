"""One gait's programs compiled with and without XLA's CPU fusion emitters, side by side.

    .venv/bin/python benchmarks/bench_compile.py     (about 6 minutes on 2 cores)

jaxgait compiles the programs that evaluate one gait at a time (a single `jg.evaluate`,
the exact stage's values and Jacobians, `jg.sensitivities`) with XLA's classic CPU
emitters (`one_gait_jit`, jaxgait/_runtime/jit.py); the batched programs keep XLA's defaults.
This benchmark runs the same work in two fresh processes, one per setting
(JAXGAIT_ONE_GAIT_OPTIONS=1, the default, and =0, XLA's defaults everywhere), with no
persistent compilation cache, one after the other, and reports for each: the first
`jg.evaluate` of a gait (compile and run), a later call, the first `jg.solve_exact`
(its programs' compiles included), a second solve from another start, the first
`jg.sensitivities`, and the criteria they reached (which must agree). It also times the
batched search objective at 1,024 gaits both ways (XLA's defaults are the faster there,
which is why the search keeps them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import _common as cm

CHILD = r"""
import json, time
t0 = time.perf_counter()
import jax, jax.numpy as jnp, numpy as np
import jaxgait as jg
from jaxgait._runtime.jit import one_gait_jit
out = {"import_s": time.perf_counter() - t0}
RK, ON = jg.hydroid("rk"), jg.hydroid_actuators(True)
p = jg.initial_params(RK, 0.8)
t = time.perf_counter(); ev = jg.evaluate(RK, ON, p, 0.8); jax.block_until_ready(ev.criterion)
out["evaluate_first_s"] = time.perf_counter() - t
t = time.perf_counter()
for _ in range(20):
    jax.block_until_ready(jg.evaluate(RK, ON, p, 0.8).criterion)
out["evaluate_ms"] = 1e3 * (time.perf_counter() - t) / 20
out["evaluate_C"] = float(ev.criterion)
t = time.perf_counter(); r = jg.solve_exact(RK, ON, jg.initial_params(RK, 0.6), 0.6)
out["solve_first_s"], out["solve_first_C"] = time.perf_counter() - t, float(r.criterion)
t = time.perf_counter(); r = jg.solve_exact(RK, ON, jg.initial_params(RK, 1.1), 1.1)
out["solve_again_s"], out["solve_again_C"] = time.perf_counter() - t, float(r.criterion)
out["certified"] = bool(r.certified)
t = time.perf_counter(); s = jg.sensitivities(RK, ON, r, 1.1)
out["sensitivities_first_s"] = time.perf_counter() - t
f = jax.jit(jax.vmap(jg.objective(jg.DEFAULT_SAMPLES), (0, None, None, None, None)))
P = jnp.asarray(p) * (1 + 0.01 * jax.random.normal(jax.random.key(0), (1024, 16)))
args = (P, RK, ON, jg.constraint_set("physical"), 0.8)
t = time.perf_counter(); jax.block_until_ready(f(*args))
out["batch_first_s"] = time.perf_counter() - t
t = time.perf_counter()
for _ in range(20):
    jax.block_until_ready(f(*args))
out["batch_per_s"] = 20 * 1024 / (time.perf_counter() - t)
# the batch compiled as one gait's programs are (what the search does not do)
g = one_gait_jit(jax.vmap(jg.objective(jg.DEFAULT_SAMPLES), (0, None, None, None, None)))
jax.block_until_ready(g(*args))
t = time.perf_counter()
for _ in range(20):
    jax.block_until_ready(g(*args))
out["batch_one_gait_per_s"] = 20 * 1024 / (time.perf_counter() - t)
print("RESULT " + json.dumps(out), flush=True)
"""

FIELDS = (  # (key, label): times, lower is better
    ("evaluate_first_s", "first jg.evaluate (compile + run), s"),
    ("evaluate_ms", "jg.evaluate of one gait, ms"),
    ("solve_first_s", "first jg.solve_exact (compiles included), s"),
    ("solve_again_s", "second jg.solve_exact, s"),
    ("sensitivities_first_s", "first jg.sensitivities (compile + run), s"),
    ("batch_first_s", "batched C_E first call (same program both ways: noise), s"),
)


def run_child(options: bool) -> dict:
    env = {**os.environ, "JAXGAIT_ONE_GAIT_OPTIONS": "1" if options else "0"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)  # every program compiled in the process
    proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"the benchmark's child process failed:\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT ") :])


def summary_rows(res: dict) -> list[dict]:
    """This benchmark's rows of `make bench`'s summary table, from its JSON `res`."""
    new, old = res["one_gait_options"], res["xla_defaults"]
    rows = [cm.row(f"one gait: {label}", new[k], old[k], old[k] / new[k],
                   "baseline: XLA's default CPU emitters (JAXGAIT_ONE_GAIT_OPTIONS=0)")
            for k, label in FIELDS[:5]]  # fmt: skip
    rows.append(cm.row("batched C_E at 1,024 gaits/s, XLA's defaults (the search's)",
                       new["batch_per_s"], new["batch_one_gait_per_s"],
                       new["batch_per_s"] / new["batch_one_gait_per_s"],
                       "baseline: the same batch compiled with one_gait_jit"))  # fmt: skip
    return rows


def main():
    t0 = time.perf_counter()
    up = cm.uptime()
    res = {"one_gait_options": run_child(True), "xla_defaults": run_child(False)}
    res["wall_s"] = time.perf_counter() - t0
    res["meta"] = {**cm.meta(), "uptime_start": up, "peak_rss_mib": cm.peak_rss_mib()}
    new, old = res["one_gait_options"], res["xla_defaults"]
    print(f"{'':52s} {'one_gait_jit':>13s} {'XLA defaults':>13s} {'ratio':>7s}")
    for k, label in FIELDS:
        print(f"{label:52s} {new[k]:13.3f} {old[k]:13.3f} {old[k] / new[k]:7.2f}")
    print(f"{'batched C_E gaits/s (XLA defaults / one_gait_jit)':52s} "
          f"{new['batch_per_s']:13.0f} {new['batch_one_gait_per_s']:13.0f} "
          f"{new['batch_per_s'] / new['batch_one_gait_per_s']:7.2f}")  # fmt: skip
    for k in ("evaluate_C", "solve_first_C", "solve_again_C"):
        print(f"{k}: {new[k]!r} against {old[k]!r} (relative {new[k] / old[k] - 1:+.1e})")
    print(f"certified: {new['certified']} / {old['certified']}; wall {res['wall_s']:.0f} s")
    print("wrote", cm.write_json("bench_compile.json", res))


if __name__ == "__main__":
    main()
