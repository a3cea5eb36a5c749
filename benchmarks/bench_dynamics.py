"""SSP inverse dynamics throughput: jaxgait (closed form, jit + vmap) beside a plain
NumPy per-state loop and the autodiff-of-the-Lagrangian oracle, in one run.

    make bench            (or: .venv/bin/python benchmarks/bench_dynamics.py)

Compile time: trace + lower + compile of `jax.jit(jax.vmap(jg.ssp_inverse_dynamics))` at
each batch size (`.lower(...).compile()`; the timed calls reuse the executable).
Writes bench_dynamics.json (to _common.RESULTS).
"""

import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))  # the oracles
sys.path.insert(0, os.path.dirname(__file__))
import _common as cm  # noqa: E402
from oracles import lagrangian as oracle  # noqa: E402
from oracles import numpy_reference as npref  # noqa: E402


def best_of(fn, repeats=5):
    fn()  # warm up / compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def states(n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.6, 0.6, (n, 7))
    dq = rng.normal(0, 2, (n, 7))
    ddq = rng.normal(0, 10, (n, 7))
    for a in (q, dq, ddq):
        a[:, 0] = 0.0
    return q, dq, ddq


def summary_rows(res: dict) -> list[dict]:
    """This benchmark's rows of `make bench`'s summary table, from its JSON `res`."""
    cd = res["compile_s"]
    rows = [cm.row("compile s jit(vmap(jg.ssp_inverse_dynamics)) batch 1000",
                   f"{cd.get('ck_1000', float('nan')):.1f} / {cd.get('rk_1000', float('nan')):.1f}",
                   None, None, "CK / RK")]  # fmt: skip
    for r in res["rows"]:
        if r["batch"] == 100000:
            rows.append(cm.row(f"SSP inverse dynamics states/s {r['knee'].upper()} batch 100000",
                               r["jaxgait"], r["numpy_loop"], r["jaxgait"] / r["numpy_loop"],
                               "baseline: NumPy per-state loop"))  # fmt: skip
    return rows


def main():
    print(f"jax {jax.__version__}, devices {jax.devices()}, x64 {jax.config.jax_enable_x64}")
    t_start = time.perf_counter()
    rows, compile_s = [], {}
    for knee in ("ck", "rk"):
        robot = jg.hydroid(knee)
        nr = npref.NumpyRobot(robot)
        fast = jax.jit(jax.vmap(jg.ssp_inverse_dynamics, in_axes=(None, 0, 0, 0)))
        slow = jax.jit(jax.vmap(oracle.inverse_dynamics, in_axes=(None, 0, 0, 0)))
        # NumPy per-state loop: time 2,000 states, report per-state rate
        q, dq, ddq = states(2000)
        t0 = time.perf_counter()
        for i in range(len(q)):
            npref.ssp_inverse_dynamics(nr, q[i], dq[i], ddq[i])
        np_rate = len(q) / (time.perf_counter() - t0)
        # check agreement once
        w = fast(robot, q[:5], dq[:5], ddq[:5])
        t_np, f_np = npref.ssp_inverse_dynamics(nr, q[0], dq[0], ddq[0])
        assert np.allclose(w.torque[0], t_np, atol=1e-9) and np.allclose(w.force[0], f_np)
        for n in (1, 1000, 100_000):
            q, dq, ddq = (jnp.asarray(a) for a in states(n))
            t0 = time.perf_counter()
            fast.lower(robot, q, dq, ddq).compile()
            compile_s[f"{knee}_{n}"] = time.perf_counter() - t0
            t = best_of(lambda: jax.block_until_ready(fast(robot, q, dq, ddq)))
            if n <= 1000:
                ts = best_of(lambda: jax.block_until_ready(slow(robot, q, dq, ddq)), 3)
                slow_rate = n / ts
            else:
                slow_rate = float("nan")
            rows.append((knee, n, n / t, slow_rate, np_rate))
    print()
    print("SSP inverse dynamics, states/s (float64, this machine)")
    hdr = f"{'knee':4} {'batch':>8} {'jaxgait':>12} {'autodiff-L':>12} {'numpy loop':>12} "
    print(hdr + f"{'x numpy':>9} {'x autodiff':>11}")
    for knee, n, fast_rate, slow_rate, np_rate in rows:
        print(
            f"{knee:4} {n:8d} {fast_rate:12.4g} {slow_rate:12.4g} {np_rate:12.4g} "
            f"{fast_rate / np_rate:9.1f} {fast_rate / slow_rate:11.1f}"
        )
    print(
        "(numpy: a per-state Python loop over 2,000 states; autodiff-L: the test oracle, "
        "jit+vmap, dense 9x9 solve; not run at 100,000)"
    )
    comp = ", ".join(f"{k} {v:.2f}" for k, v in compile_s.items())
    print(f"compile s, jit(vmap(jg.ssp_inverse_dynamics)) (knee_batch): {comp}")
    keys = ("knee", "batch", "jaxgait", "autodiff_lagrangian", "numpy_loop")
    out = {
        "meta": {**cm.meta(), "wall_s": time.perf_counter() - t_start,
                 "peak_rss_mib": cm.peak_rss_mib()},
        "rows": [dict(zip(keys, r, strict=True)) for r in rows],
        "compile_s": compile_s,
    }  # fmt: skip
    out["summary"] = summary_rows(cm.as_json(out))
    print(f"wrote {os.path.relpath(cm.write_json('bench_dynamics.json', out))}")


if __name__ == "__main__":
    main()
