"""C_E throughput of this tree beside earlier commits of jaxgait, in one run.

    .venv/bin/python dev/bench_versions.py [--rounds 3] [--commits A B ...]

Each version's jaxgait/ (from `git archive`; this tree's from the working copy) is put
first on PYTHONPATH of a fresh process that times `jax.jit(jax.vmap(penalized))` at batch
1,024 (HYDROID CK and RK, Coulomb on, "physical", 33 samples, the gaits of
bench_criterion.py) and its parts: the step alone (`build_step`) and C_E with the sample
loop replaced by zero. The processes run in turns, `--rounds` times, and each figure is
the best over all rounds (the machine is shared). Every commit runs twice: with XLA_FLAGS
as that commit leaves it, and with `--xla_cpu_prefer_vector_width=512` (or without it,
for the commits that set it), so that the flag's effect is measured apart from the code.
Then the gradient: `jax.jit(jax.vmap(jax.grad(penalized)))` at batch 1,024 beside the
value, for this tree and the `--grad-commits` (default: e10a680, the end of session 3),
with XLA_FLAGS as each leaves them, in turns; the cost ratio gradient / value is printed.
A development tool (it names commits; not part of `make bench`). Writes
results/dev/bench_versions.json (the committed snapshot: benchmarks/results/);
benchmarks/NOTES.md sections 10 and 18 explain which change each commit made.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HERE = ROOT / "benchmarks"  # the children import bench_criterion from there
sys.path.insert(0, str(HERE))
import _common as cm  # noqa: E402

# (commit, what it is): the end of session 2, then session 3's changes
COMMITS = (
    ("e953146", "before: polynomial sincos, 9 x 9 Cholesky impact, arccos inverse geometry"),
    ("f88a7d7", "step: series inverse geometry, 6 x 6 impact, materialize, 512-bit flag"),
)
# the gradient before session 4: reverse mode through the vectorised samples
GRAD_COMMITS = (("e10a680", "end of session 3: vectorised reverse-mode gradient"),)
WIDTH = "--xla_cpu_prefer_vector_width=512"
DEV_RESULTS = str(ROOT / "results" / "dev")

CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import jax, jax.numpy as jnp
import jaxgait as jg
try:  # the package grouped by stage; older commits have flat modules
    from jaxgait._gait import evaluation as C
except ImportError:
    from jaxgait import _criterion as C
import bench_criterion as bc
out = {"xla_flags": __import__("os").environ.get("XLA_FLAGS", "")}


def best_of(fn, p, v, rounds=5):
    jax.block_until_ready(fn(p, v))
    best = float("inf")
    for _ in range(rounds):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < 0.2:
            jax.block_until_ready(fn(p, v))
            n += 1
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e3


if sys.argv[2] == "grad":
    for knee in ("ck", "rk"):
        robot, act = jg.hydroid(knee), jg.hydroid_actuators(True)
        p, v = (jnp.asarray(a) for a in bc.gaits(robot, 1024))
        value = jax.jit(jax.vmap(lambda p, v: jg.penalized(robot, act, p, v)))
        grad = jax.jit(jax.vmap(jax.grad(lambda p, v: jg.penalized(robot, act, p, v))))
        t0 = time.perf_counter()
        grad = grad.lower(p, v).compile()
        out[f"{knee} grad compile [s]"] = time.perf_counter() - t0
        # in turns, so that both see the same machine
        for _ in range(2):
            for name, fn in (("C_E", value), ("grad", grad)):
                ms = best_of(fn, p, v, 3)
                key = f"{knee} {name} [ms]"
                out[key] = min(ms, out.get(key, ms))
    print("RESULT " + json.dumps(out))
    sys.exit(0)
for knee in ("ck", "rk"):
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(True)
    cons = jg.constraint_set("physical")
    p, v = (jnp.asarray(a) for a in bc.gaits(robot, 1024))
    full = jax.jit(jax.vmap(lambda p, v: jg.penalized(robot, act, p, v)))
    step = jax.jit(jax.vmap(lambda p, v: jg.build_step(robot, p, v)))
    loop = C._sample_sum
    C._sample_sum = lambda a, b, t, *r: 0.0 * t
    no_loop = jax.jit(jax.vmap(lambda p, v: C._penalized(robot, act, cons, p, v, 33)))
    no_loop = no_loop.lower(p, v).compile()
    C._sample_sum = loop
    for name, fn in (("C_E", full), ("step", step), ("C_E without samples", no_loop)):
        out[f"{knee} {name} [ms]"] = best_of(fn, p, v)
print("RESULT " + json.dumps(out))
"""


def extract(commit: str, dest: Path) -> Path:
    """jaxgait/ of `commit` under dest/commit (via git archive)."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "jaxgait"], check=True,
                          capture_output=True).stdout  # fmt: skip
    target = dest / commit
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(target, filter="data")
    return target


def flags_for(sets_width: bool, flip: bool) -> dict:
    """Environment of one run: the commit's own XLA_FLAGS behaviour, or the flag flipped."""
    base = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "vector_width" not in f)
    if sets_width:  # jaxgait appends the flag itself unless JAXGAIT_XLA_FLAGS=0
        return {"XLA_FLAGS": base, "JAXGAIT_XLA_FLAGS": "0" if flip else "1"}
    return {"XLA_FLAGS": (base + " " + WIDTH).strip() if flip else base}


def run_one(path: Path, env: dict, what: str = "value") -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, str(path), what], capture_output=True,
                          text=True, cwd=str(HERE), env={**os.environ, **env})  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark of {path} failed:\n{proc.stderr[-3000:]}")
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT ") :])


def merge_best(old: dict | None, res: dict) -> dict:
    """The best (smallest) of each timing over two rounds' results; other entries from res."""
    if old is None:
        return res
    return {k: (min(v, old[k]) if isinstance(v, float) else v) for k, v in res.items()}


def print_table(title: str, head: str, lines: list[str]) -> None:
    print(f"\n{title}")
    print(head)
    print("-" * len(head))
    for line in lines:
        print(line)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--commits", nargs="*", default=[c for c, _ in COMMITS])
    ap.add_argument("--grad-commits", nargs="*", default=[c for c, _ in GRAD_COMMITS])
    a = ap.parse_args()
    if a.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {a.rounds}")
    notes = dict(COMMITS) | dict(GRAD_COMMITS)
    with tempfile.TemporaryDirectory(prefix="jaxgait-versions-") as tmp:
        versions = [(c, extract(c, Path(tmp)), c != "e953146") for c in a.commits]
        grad_versions = [(c, extract(c, Path(tmp)) if c not in a.commits else Path(tmp) / c)
                         for c in a.grad_commits]  # fmt: skip
        # this tree: the jaxgait on the import path (run_all.py's snapshot, or the checkout)
        spec = importlib.util.find_spec("jaxgait")
        here = Path(spec.origin).parent.parent if spec and spec.origin else ROOT
        versions.append(("this tree", here, True))
        grad_versions.append(("this tree", here))
        runs = [(name, path, sets, flip) for name, path, sets in versions for flip in (False, True)]
        best: dict[tuple, dict] = {}
        for r in range(a.rounds):
            for name, path, sets, flip in runs:
                print(f"round {r + 1}/{a.rounds}: {name}, flag {'flipped' if flip else 'as is'}",
                      flush=True)  # fmt: skip
                res = run_one(path, flags_for(sets, flip))
                best[name, flip] = merge_best(best.get((name, flip)), res)
        grad_best: dict[str, dict] = {}
        for r in range(a.rounds):
            for name, path in grad_versions:
                print(f"round {r + 1}/{a.rounds}: gradient, {name}", flush=True)
                res = run_one(path, flags_for(True, False), "grad")
                grad_best[name] = merge_best(grad_best.get(name), res)
    ref = best[(versions[0][0], False)]
    rows = []
    for name, _, sets in versions:
        for flip in (False, True):
            res = best[(name, flip)]
            width = (not flip) if sets else flip
            row = {"version": name, "512-bit flag": width, "note": notes.get(name, "")}
            for knee in ("ck", "rk"):
                ms = res[f"{knee} C_E [ms]"]
                row[f"{knee} C_E [ms]"] = ms
                row[f"{knee} C_E [k/s]"] = 1024 / ms
                row[f"{knee} speed-up"] = ref[f"{knee} C_E [ms]"] / ms
                row[f"{knee} step [ms]"] = res[f"{knee} step [ms]"]
                row[f"{knee} samples [ms]"] = ms - res[f"{knee} C_E without samples [ms]"]
            rows.append(row)
    print_table(
        f"C_E at batch 1,024 (float64), best of {a.rounds} rounds; speed-up against "
        f"{versions[0][0]} as it was",
        f"{'version':>10} {'512':>5} | {'CK ms':>6} {'k/s':>5} {'x':>5} | "
        f"{'RK ms':>6} {'k/s':>5} {'x':>5} | {'RK step':>7} {'RK samples':>10}",
        [f"{r['version']:>10} {str(r['512-bit flag']):>5} | "
         f"{r['ck C_E [ms]']:6.2f} {r['ck C_E [k/s]']:5.0f} {r['ck speed-up']:5.2f} | "
         f"{r['rk C_E [ms]']:6.2f} {r['rk C_E [k/s]']:5.0f} {r['rk speed-up']:5.2f} | "
         f"{r['rk step [ms]']:7.2f} {r['rk samples [ms]']:10.2f}" for r in rows],
    )  # fmt: skip
    grad_rows = []
    for name, _ in grad_versions:
        res = grad_best[name]
        row = {"version": name, "note": notes.get(name, "")}
        for knee in ("ck", "rk"):
            row[f"{knee} C_E [ms]"] = res[f"{knee} C_E [ms]"]
            row[f"{knee} grad [ms]"] = res[f"{knee} grad [ms]"]
            row[f"{knee} grad/value"] = res[f"{knee} grad [ms]"] / res[f"{knee} C_E [ms]"]
            row[f"{knee} grad compile [s]"] = res[f"{knee} grad compile [s]"]
        grad_rows.append(row)
    g0 = grad_rows[0]
    lines = []
    for r in grad_rows:
        for knee in ("ck", "rk"):
            up = g0[f"{knee} grad [ms]"] / r[f"{knee} grad [ms]"]
            r[f"{knee} grad speed-up"] = up
            lines.append(f"{r['version']:>10} | {knee:>4} {r[f'{knee} C_E [ms]']:8.2f} "
                         f"{r[f'{knee} grad [ms]']:8.2f} {r[f'{knee} grad/value']:10.2f} "
                         f"{up:8.2f} {r[f'{knee} grad compile [s]']:9.1f}")  # fmt: skip
    print_table(
        f"Gradient of C_E w.r.t. p at batch 1,024 (float64), best of {a.rounds} rounds; "
        f"speed-up against {g0['version']}",
        f"{'version':>10} | {'knee':>4} {'value ms':>8} {'grad ms':>8} {'grad/value':>10} "
        f"{'speed-up':>8} {'compile s':>9}",
        lines,
    )
    # peak RSS: of the largest child process (the timing runs), in MiB
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    meta = cm.meta() | {"rounds": a.rounds, "peak_rss_mib": rss}
    out = {"meta": meta, "rows": rows, "gradient": grad_rows}
    print(f"wrote {os.path.relpath(cm.write_json('bench_versions.json', out, DEV_RESULTS))}")


if __name__ == "__main__":
    main()
