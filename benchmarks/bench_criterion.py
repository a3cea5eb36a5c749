"""Criterion throughput: jaxgait's penalised criterion C_E (jit + vmap, float64) beside the
plain-NumPy per-gait loop of numpy_criterion.py, in one run.

    .venv/bin/python benchmarks/bench_criterion.py

Prints, for CK and RK (HYDROID, Coulomb on, "physical" set, 33 samples): C_E evaluations/s
of `jax.jit(jax.vmap(lambda p, v: jg.penalized(robot, act, p, v)))` at batch sizes 1, 64,
1024, 8192; gradients/s of C_E w.r.t. p (jax.grad, vmapped) at 1024 and the
gradient/value cost ratio; NumPy per-gait evaluations/s; jaxgait/NumPy ratios. Best of 3
rounds (each call repeated for >= 0.3 s; rounds interleave all cases, as the machine is
shared) after a first call whose time less one run (the compile time) is reported
separately. Gaits: perturbed starting gaits, all in reach.
Writes the table to benchmarks/results/bench_criterion.json.
"""

import datetime
import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg

sys.path.insert(0, os.path.dirname(__file__))
import numpy_criterion as nc  # noqa: E402

BATCHES = (1, 64, 1024, 8192)
GRAD_BATCH = 1024
N_NUMPY = 60  # gaits timed per NumPy repeat
REPEATS = 3
OUT = os.path.join(os.path.dirname(__file__), "results", "bench_criterion.json")


def gaits(robot, n, seed=0):
    """n (p, speed) pairs: starting gaits at speeds in [0.3, 1.0] m/s, perturbed by 1 %
    (the hip height only lowered, by 5 mm rms, so that both legs stay in reach)."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.3, 1.0, n)
    p0 = np.asarray(jax.vmap(lambda s: jg.initial_params(robot, s))(jnp.asarray(v)))
    p = p0 * (1 + rng.normal(0.0, 0.01, p0.shape))
    p[:, 1] = p0[:, 1] - np.abs(rng.normal(0.0, 0.005, n))
    return p, v


def first_call(fn):
    """Seconds of the first call (compile + one run) and of the second (one run)."""
    out = []
    for _ in range(2):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        out.append(time.perf_counter() - t0)
    return out


def setup(knee):
    """The timed callables of one robot: name -> (fn, items per call), compile times [s],
    and the agreement of C_E between NumPy and jaxgait."""
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(True)
    value = jax.jit(jax.vmap(lambda p, v: jg.penalized(robot, act, p, v)))
    grad = jax.jit(jax.vmap(jax.grad(lambda p, v: jg.penalized(robot, act, p, v))))
    pa, va = gaits(robot, max(BATCHES))
    fns, compile_s, one_run = {}, {}, {}
    for b in BATCHES:
        p, v = jnp.asarray(pa[:b]), jnp.asarray(va[:b])
        fns[b] = (lambda p=p, v=v: value(p, v), b)
    p, v = jnp.asarray(pa[:GRAD_BATCH]), jnp.asarray(va[:GRAD_BATCH])
    fns["grad"] = (lambda: grad(p, v), GRAD_BATCH)
    for name, (fn, _) in fns.items():
        first, second = first_call(fn)
        compile_s[name], one_run[name] = first - second, second
    # NumPy: one gait at a time (C_E only, as a search calls it)
    m = nc.Model(robot, act)
    pn, vn = pa[:N_NUMPY], va[:N_NUMPY]
    fns["numpy"] = (lambda: [nc.penalized(m, a, b) for a, b in zip(pn, vn, strict=True)], N_NUMPY)
    t0 = time.perf_counter()
    ce_np = np.asarray(fns["numpy"][0]())
    one_run["numpy"] = time.perf_counter() - t0
    ce_jx = np.asarray(value(jnp.asarray(pn), jnp.asarray(vn)))
    # out of reach, jaxgait's straight knee is 1.4e-7 rad (a clip for finite gradients):
    # agreement is then ~1e-7; judge the 1e-9 agreement on the gaits in reach
    oor = [nc.build_step(m, a, b)["out_of_reach"] for a, b in zip(pn, vn, strict=True)]
    reach = np.asarray(oor) == 0
    rel = np.abs(ce_jx - ce_np) / np.abs(ce_jx)
    check = {
        "numpy_in_reach": int(reach.sum()),
        "max_rel_diff_numpy_in_reach": float(np.max(rel[reach], initial=0.0)),
        "max_rel_diff_numpy": float(np.max(rel)),
    }
    return fns, compile_s, one_run, check


def measure(fns, one_run, repeats=REPEATS, min_s=0.3):
    """Items per second of each callable: best of `repeats` rounds, each of enough calls to
    last about `min_s`. Rounds go over all callables in turn, so that the load of the shared
    machine falls on all of them alike."""
    calls = {k: max(1, int(np.ceil(min_s / one_run[k]))) for k in fns}
    best = {k: np.inf for k in fns}
    for _ in range(repeats):
        for k, (fn, _) in fns.items():
            t0 = time.perf_counter()
            for _ in range(calls[k]):
                jax.block_until_ready(fn())
            best[k] = min(best[k], (time.perf_counter() - t0) / calls[k])
    return {k: fns[k][1] / best[k] for k in fns}


def bench_all(knees=("ck", "rk")):
    setups = {knee: setup(knee) for knee in knees}
    fns = {(kn, k): f for kn, st in setups.items() for k, f in st[0].items()}
    one = {(kn, k): t for kn, st in setups.items() for k, t in st[2].items()}
    rates = measure(fns, one)
    rows = []
    for knee, (_, compile_s, _, check) in setups.items():
        row = {"knee": knee, "value": {b: rates[knee, b] for b in BATCHES}}
        row["grad"] = rates[knee, "grad"]
        row["grad_value_cost"] = row["value"][GRAD_BATCH] / row["grad"]
        row["numpy"] = rates[knee, "numpy"]
        row["compile_s"] = compile_s
        row.update(check)
        rows.append(row)
    return rows


def main():
    print(f"jax {jax.__version__}, devices {jax.devices()}, x64 {jax.config.jax_enable_x64}")
    rows = bench_all()
    head = f"{'knee':4} {'batch':>6} {'C_E evals/s':>12} {'x NumPy':>9} {'compile s':>9}"
    print(head)
    for r in rows:
        for b in BATCHES:
            rate, ratio, comp = r["value"][b], r["value"][b] / r["numpy"], r["compile_s"][b]
            print(f"{r['knee']:4} {b:6d} {rate:12.4g} {ratio:9.3g} {comp:9.2f}")
        print(
            f"{r['knee']:4} {'grad':>6} {r['grad']:12.4g} {r['grad'] / r['numpy']:9.3g} "
            f"{r['compile_s']['grad']:9.2f}   (batch {GRAD_BATCH}; grad/value cost "
            f"{r['grad_value_cost']:.2f})"
        )
        print(
            f"{r['knee']:4} {'numpy':>6} {r['numpy']:12.4g} {1.0:9.3g} {'':>9}   (per gait, "
            f"{N_NUMPY} gaits; C_E vs jaxgait: max rel. diff {r['max_rel_diff_numpy']:.1e}, "
            f"{r['max_rel_diff_numpy_in_reach']:.1e} on the {r['numpy_in_reach']} in reach)"
        )
    meta = {
        "date": datetime.date.today().isoformat(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "machine": f"{os.cpu_count()} shared CPU cores, {platform.machine()}",
        "devices": [str(d) for d in jax.devices()],
        "x64": bool(jax.config.jax_enable_x64),
        "n_samples": jg.DEFAULT_SAMPLES,
        "setup": "HYDROID, Coulomb on, constraints='physical', best of 3, evals/s; "
        "value/grad: jit(vmap(...)) at the batch size, numpy: per-gait loop",
    }
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        json.dump({"meta": meta, "rows": rows}, f, indent=1)
    print(f"wrote {os.path.relpath(OUT)}")


if __name__ == "__main__":
    main()
