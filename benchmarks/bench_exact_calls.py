"""The exact solve's calls: what one call of its compiled programs costs through their
public wrapper, and what a quick solve (the study's) costs, this checkout beside a
baseline commit.

    .venv/bin/python benchmarks/bench_exact_calls.py                  (about 3 minutes)
    .venv/bin/python benchmarks/bench_exact_calls.py --baseline <commit>

An exact solve calls its two compiled programs (the constraints and C, and the same
with their Jacobians) about 1,700 times (SLSQP's iterations and line searches), so the
Python work of each call (flattening the robot and the actuators, finding the program)
counts beside the computation. For each tree (this checkout's jaxgait/ and the package at
`BASELINE`, checked out with `git worktree`) a first child process fills an empty
compilation cache, and a second one, reading it, is measured: the time per call of
`_Solve.get` (the values; the values with Jacobians) at one point, and the wall time of
`QUICK` quick solves (`outer=1`, no certificate, as the study's agreement solves) of a
prescribed-step problem (CK, Coulomb on, "paper", 1.4 m/s, L = 0.55 m) from fixed
perturbed starts of a stored optimum. The solves' criteria must be equal bit for bit.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
from pathlib import Path

import _common as cm

BASELINE = "5cce084"  # before the trace cache's quick key (docs/benchmarks.md)
QUICK = 3

CHILD = r"""
import json, time
import numpy as np
import jaxgait as jg
from jaxgait._solvers import exact as ex
jg.enable_compilation_cache()
P = %(p)s
robot, act = jg.hydroid("ck"), jg.hydroid_actuators(True)
cons = ex.exact_constraints("paper", clearance=0.02, mu=0.8, step_length=0.55, hip_min=0.0,
                            hip_max=0.0, clearance_power=ex.CLEARANCE_POWER)
sv = ex._Solve(robot, act, cons, 1.4, 33, False)
u = ex._start(sv, np.asarray(P)).u
out = {}
for name, jac in (("value", False), ("value_and_jacobian", True)):
    sv.get(u + 1e-9, jac)
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for k in range(200):
            sv.cache.clear()
            sv.get(u, jac)
        best = min(best, (time.perf_counter() - t) / 200)
    out[name + "_ms"] = best * 1e3
rng = np.random.default_rng(0)
starts = [np.asarray(P) * (1 + 0.02 * rng.standard_normal(16)) for _ in range(%(n)d)]
t = time.perf_counter()
res = [jg.solve_exact(robot, act, s, 1.4, "paper", 33, maxiter=200, outer=1, certify=False,
                      step_length=0.55) for s in starts]
out["quick_solves_s"] = time.perf_counter() - t
out["criteria"] = [float(r.criterion).hex() for r in res]
out["calls"] = [int(r.stats.n_fun + r.stats.n_grad) for r in res]
print("RESULT " + json.dumps(out), flush=True)
"""


def stored_optimum() -> list[float]:
    path = cm.ROOT / "docs/results/published/step_length_speeds/records.json"
    for r in json.loads(path.read_text()):
        if (r["knee"], r["coulomb"], r["constraints"], r["speed"], r["prescribed_step"]) == (
            "ck", True, "paper", 1.4, 0.55):  # fmt: skip
            return r["p"]
    raise RuntimeError(f"no CK/on/paper/1.4 m/s/0.55 m record in {path}")


def run_child(tree: Path, code: str, cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR",
                                                            "PYTHONPATH")}  # fmt: skip
    env.update(PYTHONPATH=str(tree), JAXGAIT_CACHE=str(cache))
    return cm.child_result(code, tree, env)


def measure(tree: Path, where: Path, code: str) -> dict:
    cache = where / f"cache-{tree.name}"
    run_child(tree, code, cache)  # fills the caches
    return run_child(tree, code, cache)


FIGURES = (
    ("value_ms", "exact solve: one call of the values, ms"),
    ("value_and_jacobian_ms", "exact solve: one call of the values and Jacobians, ms"),
    ("quick_solves_s", f"exact solve: {QUICK} quick solves (L = 0.55 m, 1.4 m/s), s"),
)


def summary_rows(res: dict) -> list[dict]:
    """This benchmark's rows of `make bench`'s summary table, from its JSON `res`."""
    old, new = res["old"], res["new"]
    note = f"baseline: commit {res['baseline']}; bit for bit the same: {res['same']}"
    return [cm.row(label, new[k], old[k], old[k] / new[k], note) for k, label in FIGURES]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default=BASELINE)
    args = ap.parse_args()
    code = CHILD % {"p": repr(stored_optimum()), "n": QUICK}
    load = cm.uptime()
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(tmp)
        old_tree = where / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", "-f", str(old_tree), args.baseline],
                       cwd=cm.ROOT, check=True, capture_output=True)  # fmt: skip
        try:
            old = measure(old_tree, where, code)
            new = measure(cm.ROOT, where, code)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old_tree)], cwd=cm.ROOT,
                           capture_output=True)  # fmt: skip
    same = old["criteria"] == new["criteria"] and old["calls"] == new["calls"]
    print(f"baseline {args.baseline} (old) against this checkout (new); load before: {load}, "
          f"after: {cm.uptime()}")  # fmt: skip
    print(f"{'figure':62s} {'old':>9s} {'new':>9s} {'new/old':>8s}")
    for key, text in FIGURES:
        print(f"{text:62s} {old[key]:9.3f} {new[key]:9.3f} {new[key] / old[key]:8.2f}")
    print(f"the solves' criteria and call counts bit for bit the same: {same} "
          f"({sum(new['calls'])} calls)")  # fmt: skip
    cm.write_json("bench_exact_calls.json", {"meta": cm.meta(), "baseline": args.baseline,
                                             "old": old, "new": new, "same": same})  # fmt: skip


if __name__ == "__main__":
    main()
