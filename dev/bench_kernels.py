"""The performance changes of benchmarks/NOTES.md, each new kernel beside the one it
replaced, in one run (float64, batch 1,024, best of 5 rounds of >= 0.2 s each):

* sin and cos of 33 x 9 angles per gait: `jaxgait._model.trig.sincos` vs jnp.sin + jnp.cos;
* the flat-foot impact: the batched programs' 6 x 6 L D L^T form in scalars
  (`_ssp_kernel.impact_scalar`) vs the 12 x 12 KKT solve (`_dynamics._impact_kkt`), and the
  gradient of each;
* C_E: the sample loop (`jg.penalized`) vs the vectorised reference
  (`jg.evaluate(..., dense=False).penalized`), and their gradients.

    .venv/bin/python dev/bench_kernels.py
A development tool (old kernels beside new; not part of `make bench`). Writes
results/dev/bench_kernels.json (the committed snapshot: benchmarks/results/).
"""

import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg
from jaxgait._model.dynamics import _impact_kkt
from jaxgait._model.ssp_kernel import impact_scalar as _impact
from jaxgait._model.trig import sincos

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
import _common as cm  # noqa: E402
from bench_criterion import gaits  # noqa: E402

B = 1024
OUT = os.path.join(os.path.dirname(__file__), "..", "results", "dev", "bench_kernels.json")


def rate(fn, *args, rounds=5, min_s=0.2):
    """Calls per second, best of `rounds` (each long enough to last `min_s`)."""
    jax.block_until_ready(fn(*args))
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    n = max(1, int(np.ceil(min_s / max(time.perf_counter() - t0, 1e-6))))
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(n):
            jax.block_until_ready(fn(*args))
        best = min(best, (time.perf_counter() - t0) / n)
    return 1.0 / best


def main():
    robot, act = jg.hydroid("rk"), jg.hydroid_actuators(True)
    p, v = (jnp.asarray(a) for a in gaits(robot, B))
    steps = jax.vmap(lambda p, v: jg.build_step(robot, p, v))(p, v)
    q, dq = steps.b[:, :, 0], steps.dq_end
    x = jnp.asarray(np.random.default_rng(0).uniform(-3, 3, B * 33 * 9))

    def ke(imp):
        return lambda q, dq: jnp.sum(jax.vmap(lambda a, b: imp(robot, a, b).dX ** 2)(q, dq))

    ce_new = lambda p, v: jg.penalized(robot, act, p, v)
    ce_ref = lambda p, v: jg.evaluate(robot, act, p, v, dense=False).penalized
    cases = {  # name: (new, baseline, args)
        "sin+cos of 33 x 9 angles x 1024": (
            jax.jit(lambda x: sum(sincos(x))),
            jax.jit(lambda x: jnp.sin(x) + jnp.cos(x)),
            (x,),
        ),
        "impact x 1024": (
            jax.jit(jax.vmap(lambda a, b: _impact(robot, a, b))),
            jax.jit(jax.vmap(lambda a, b: _impact_kkt(robot, a, b))),
            (q, dq),
        ),
        "impact gradient x 1024": (
            jax.jit(jax.grad(ke(_impact), argnums=(0, 1))),
            jax.jit(jax.grad(ke(_impact_kkt), argnums=(0, 1))),
            (q, dq),
        ),
        "C_E x 1024": (jax.jit(jax.vmap(ce_new)), jax.jit(jax.vmap(ce_ref)), (p, v)),
        "grad C_E x 1024": (
            jax.jit(jax.vmap(jax.grad(ce_new))),
            jax.jit(jax.vmap(jax.grad(ce_ref))),
            (p, v),
        ),
    }
    rows = []
    print(f"{'kernel':34} {'new [ms]':>9} {'baseline [ms]':>14} {'speed-up':>9}")
    for name, (new, base, args) in cases.items():
        r_new, r_base = rate(new, *args), rate(base, *args)
        rows.append({"kernel": name, "new_ms": 1e3 / r_new, "baseline_ms": 1e3 / r_base,
                     "speedup": r_new / r_base})  # fmt: skip
        print(f"{name:34} {1e3 / r_new:9.3f} {1e3 / r_base:14.3f} {r_new / r_base:8.2f}x")
    meta = cm.meta() | {"batch": B, "peak_rss_mib": cm.peak_rss_mib()}
    path = cm.write_json(os.path.basename(OUT), {"meta": meta, "rows": rows}, os.path.dirname(OUT))
    print(f"wrote {os.path.relpath(path)}")


if __name__ == "__main__":
    main()
