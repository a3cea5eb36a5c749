"""Program size, compile time and throughput: the array-form model beside the scalar one.

    .venv/bin/python benchmarks/bench_program.py            (about 6 minutes on 2 cores)
    .venv/bin/python benchmarks/bench_program.py --baseline <commit>

The same measurements run on two source trees, each in fresh processes with no
persistent compilation cache: this checkout's jaxgait/ and the package as it was at
`BASELINE` (the last commit of the scalar-unrolled model, checked out with `git
worktree`). For each of `jg.evaluate` (its criterion, CK, 1 m/s), the search objective,
its gradient and the exact solve's value-and-Jacobian program it reports the jaxpr's
equations (nested jaxprs counted), the optimised HLO's size in lines, the time to trace
and lower, and the time XLA takes to compile (one gait's programs, `jg.evaluate` and the
exact solve's, in the array form they are compiled in; the search's in its scalar form);
then the first `jg.evaluate` and the first `jg.solve_exact` of a new process
(compilation included), and the throughput of the batched public `evaluate` and of the
search objective at 1,024 and 8,192 gaits, with the gradient's cost in evaluations.
The ratios new / old are printed beside each pair. The last row times jaxgait's
polynomial sin/cos against XLA's (the reason it is kept).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import _common as cm

BASELINE = "de9082f"  # the scalar-unrolled model: the last commit before the array form

CHILD_SIZES = r"""
import json, time
import jax, jax.numpy as jnp, numpy as np
import jaxgait as jg
try:  # the package grouped by stage; older commits have flat modules
    from jaxgait._solvers import exact as _kkt
except ImportError:
    from jaxgait import _kkt
try:  # the one-gait programs are traced in array form (jaxgait/_runtime/form.py)
    from jaxgait._runtime.form import traced_in_array_form as one_gait
except ImportError:  # the baseline has one form
    one_gait = lambda fn: fn

def count(jaxpr):
    n = 0
    for e in jaxpr.eqns:
        n += 1
        for v in e.params.values():
            for sub in (v if isinstance(v, (list, tuple)) else [v]):
                if hasattr(sub, "jaxpr") and hasattr(sub.jaxpr, "eqns"):
                    n += count(sub.jaxpr)
                elif hasattr(sub, "eqns"):
                    n += count(sub)
    return n

R, A = jg.hydroid("ck"), jg.hydroid_actuators(False)
cons = jg.constraint_set("physical")
p = jnp.asarray(jg.initial_params(R, 1.0))
f = jg.objective(jg.DEFAULT_SAMPLES)
u = jnp.asarray(_kkt.to_knee_coordinates(R, p, 1.0))
rows = _kkt._rows()
s_extra, extra_on = jnp.full(_kkt.N_EXTRA, 0.5), jnp.zeros(_kkt.N_EXTRA, bool)

def values(x):
    return _kkt._values(R, A, cons, x, 1.0, s_extra, extra_on, jg.DEFAULT_SAMPLES,
                        _kkt.N_GRID, rows, False)

def exact_both(x):
    primal, tangents = jax.vmap(lambda t: jax.jvp(values, (x,), (t,)), out_axes=(None, 0))(
        jnp.eye(16, dtype=x.dtype))
    return primal[0], primal[1], tangents[0], tangents[1].T

programs = {
    # what a user's jax.make_jaxpr of the public call's criterion sees
    "evaluate": (lambda x: jg.evaluate(R, A, x, 1.0).criterion, p),
    "objective": (lambda x: f(x, R, A, cons, 1.0), p),
    "gradient": (jax.grad(lambda x: f(x, R, A, cons, 1.0)), p),
    "exact_value_jacobian": (one_gait(exact_both), u),
}
out = {}
for name, (fn, x) in programs.items():
    n = count(jax.make_jaxpr(fn)(x).jaxpr)
    t = time.perf_counter(); lowered = jax.jit(fn).lower(x); t_lower = time.perf_counter() - t
    t = time.perf_counter(); compiled = lowered.compile(); t_compile = time.perf_counter() - t
    hlo = compiled.as_text().count("\n")
    out[name] = {"eqns": n, "hlo_lines": hlo, "lower_s": t_lower, "compile_s": t_compile}
print("RESULT " + json.dumps(out), flush=True)
"""

CHILD_FIRST_EVALUATE = r"""
import json, time
import jax
import jaxgait as jg
R, A = jg.hydroid("ck"), jg.hydroid_actuators(False)
p = jg.initial_params(R, 1.0)
t = time.perf_counter(); e = jg.evaluate(R, A, p, 1.0); jax.block_until_ready(e.criterion)
print("RESULT " + json.dumps({"first_evaluate_s": time.perf_counter() - t,
                              "criterion": float(e.criterion)}), flush=True)
"""

CHILD_FIRST_SOLVE = r"""
import json, time
import jaxgait as jg
R, A = jg.hydroid("rk"), jg.hydroid_actuators(True)
t = time.perf_counter(); r = jg.solve_exact(R, A, jg.initial_params(R, 0.6), 0.6)
print("RESULT " + json.dumps({"first_solve_exact_s": time.perf_counter() - t,
                              "criterion": float(r.criterion),
                              "certified": bool(r.certified)}), flush=True)
"""

CHILD_THROUGHPUT = r"""
import json, time
import jax, jax.numpy as jnp, numpy as np
import jaxgait as jg
R, A = jg.hydroid("ck"), jg.hydroid_actuators(True)
cons = jg.constraint_set("physical")
f = jg.objective(jg.DEFAULT_SAMPLES)
p0 = np.asarray(jg.initial_params(R, 1.0))

def rate(fn, P, V, min_s=1.0):
    jax.block_until_ready(fn(P, V))
    best, n_total, t_total = 0.0, 0, 0.0
    for _ in range(5):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < min_s / 5:
            jax.block_until_ready(fn(P, V)); n += 1
        best = max(best, n * P.shape[0] / (time.perf_counter() - t0))
    return best

evaluate = jax.jit(jax.vmap(lambda p, v: jg.evaluate(R, A, p, v).criterion))
objective = jax.jit(jax.vmap(lambda p, v: f(p, R, A, cons, v)))
gradient = jax.jit(jax.vmap(jax.grad(lambda p, v: f(p, R, A, cons, v))))
out = {}
for batch in (1024, 8192):
    rng = np.random.default_rng(0)
    P = jnp.asarray(p0 * (1 + 0.01 * rng.standard_normal((batch, 16))))
    V = jnp.full(batch, 1.0)
    out[f"evaluate_{batch}"] = rate(evaluate, P, V)
    out[f"objective_{batch}"] = rate(objective, P, V)
    if batch == 1024:
        out["gradient_1024"] = rate(gradient, P, V)
print("RESULT " + json.dumps(out), flush=True)
"""


CHILD_TRIG = r"""
import json, time
import jax, jax.numpy as jnp
import jaxgait as jg
from jaxgait._model.trig import sincos
x = jax.random.uniform(jax.random.key(0), (1024 * 33, 9), minval=-2.0, maxval=2.0)
fns = {"sincos_polynomial": jax.jit(lambda x: (lambda sc: jnp.sum(sc[0] + 1.3 * sc[1]))(sincos(x))),
       "jnp_sin_cos": jax.jit(lambda x: jnp.sum(jnp.sin(x) + 1.3 * jnp.cos(x)))}
out = {}
for name, fn in fns.items():
    fn(x).block_until_ready()
    best = 0.0
    for _ in range(5):
        t = time.perf_counter(); fn(x).block_until_ready()
        best = max(best, x.size / (time.perf_counter() - t))
    out[name] = best
print("RESULT " + json.dumps(out), flush=True)
"""


def run_child(tree: Path, code: str) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("JAX_COMPILATION_CACHE_DIR", "JAXGAIT_CACHE", "PYTHONPATH")}  # fmt: skip
    env["PYTHONPATH"] = str(tree)
    env["JAXGAIT_TRACE_CACHE"] = "0"
    return cm.child_result(code, tree, env)


def baseline_tree(commit: str, where: Path) -> Path:
    """The package at `commit`, checked out (detached) under `where`."""
    path = where / "baseline"
    subprocess.run(["git", "worktree", "add", "--detach", "-f", str(path), commit], cwd=cm.ROOT,
                   check=True, capture_output=True)  # fmt: skip
    return path


def measure(tree: Path) -> dict:
    res = {"programs": run_child(tree, CHILD_SIZES)}
    res.update(run_child(tree, CHILD_FIRST_EVALUATE))
    res["first_evaluate_criterion"] = res.pop("criterion")
    res.update(run_child(tree, CHILD_FIRST_SOLVE))
    res["throughput"] = run_child(tree, CHILD_THROUGHPUT)
    return res


def rows(old: dict, new: dict) -> list[tuple[str, float, float]]:
    out = []
    for name in new["programs"]:
        for key, label in (
            ("eqns", "jaxpr equations"),
            ("hlo_lines", "optimised HLO lines"),
            ("lower_s", "trace + lower, s"),
            ("compile_s", "XLA compile, s"),
        ):
            out.append((f"{name}: {label}", old["programs"][name][key], new["programs"][name][key]))
    out.append(
        ("first jg.evaluate in a new process, s", old["first_evaluate_s"], new["first_evaluate_s"])
    )
    out.append(
        (
            "first jg.solve_exact in a new process, s",
            old["first_solve_exact_s"],
            new["first_solve_exact_s"],
        )
    )
    for key, val in new["throughput"].items():
        out.append((f"{key} per s", old["throughput"][key], val))
    for res in (old, new):
        t = res["throughput"]
        res["gradient_cost_evaluations"] = t["objective_1024"] / t["gradient_1024"]
    out.append(
        (
            "gradient cost, objective evaluations",
            old["gradient_cost_evaluations"],
            new["gradient_cost_evaluations"],
        )
    )
    return out


def summary_rows(res: dict) -> list[dict]:
    return [cm.row(label, b, a, b / a if a else float("nan"), f"baseline {res['baseline']}")
            for label, a, b in res["rows"]]  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help="commit of the old model")
    args = ap.parse_args()
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = baseline_tree(args.baseline, Path(tmp))
        try:
            t0 = time.perf_counter()
            new = measure(cm.ROOT)
            old = measure(old_tree)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old_tree)], cwd=cm.ROOT,
                           capture_output=True)  # fmt: skip
    trig = run_child(cm.ROOT, CHILD_TRIG)
    table = rows(old, new)
    table.append(
        (
            "sin+cos of angles per s: jnp.sin, jnp.cos | jaxgait._model.trig.sincos",
            trig["jnp_sin_cos"],
            trig["sincos_polynomial"],
        )
    )
    print(f"\nbaseline {args.baseline} (old) against this checkout (new); load before "
          f"{load[0]:.2f}, {time.perf_counter() - t0:.0f} s in all")  # fmt: skip
    print(f"{'figure':58s} {'old':>12s} {'new':>12s} {'new/old':>8s}")
    for label, a, b in table:
        print(f"{label:58s} {a:12.4g} {b:12.4g} {b / a if a else float('nan'):8.3f}")
    for key in ("first_evaluate_criterion",):
        print(f"{key}: old {old[key]!r}, new {new[key]!r}")
    print(f"first solve_exact: old C {old['criterion']!r} certified {old['certified']}, "
          f"new C {new['criterion']!r} certified {new['certified']}")  # fmt: skip
    result = {"baseline": args.baseline, "old": old, "new": new, "rows": table, "trig": trig,
              "load_before": load, "machine": cm.cpu_info()}  # fmt: skip
    print("written", cm.write_json("bench_program.json", result))


if __name__ == "__main__":
    main()
