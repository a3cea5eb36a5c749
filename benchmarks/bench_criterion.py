"""Criterion throughput: jaxgait's penalised criterion C_E (jit + vmap) beside the
plain-NumPy per-gait loop of tests/oracles/numpy_criterion.py, in one run.

    .venv/bin/python benchmarks/bench_criterion.py             (float64)
    .venv/bin/python benchmarks/bench_criterion.py --float32   (sets JAXGAIT_X64=0)

Prints, for CK and RK (HYDROID, Coulomb on, "physical" set, 33 samples): C_E evaluations/s
of `jax.jit(jax.vmap(lambda p, v: jg.penalized(robot, act, p, v)))` at batch sizes 1, 64,
1024, 8192; gradients/s of C_E w.r.t. p (jax.grad, vmapped) at 1024 and the
gradient/value cost ratio (float64 only); NumPy per-gait evaluations/s (always float64);
jaxgait/NumPy ratios. Best of 3 rounds (each call repeated for >= 0.3 s; rounds interleave
all cases, as the machine is shared). Compile time: trace + lower + compile of each
jitted function (`jax.jit(f).lower(...).compile()`, whose executable the timed calls then
reuse); for `jg.evaluate` and `jg.evaluate_many` (float64, CK), the first call less the
second. From the same compiled objects: XLA's operation count (`cost_analysis()`: flops
and transcendentals, divided by the batch; XLA counts a while loop's body once, so the
other 32 iterations of C_E's sample loop are added from the body compiled alone) and
buffer sizes (`memory_analysis()`), and
the achieved FLOP/s against the machine's peak (benchmarks/_common.py). Gaits: perturbed
starting gaits, all in reach.
The public API's batched evaluation (float64, CK): `jax.jit(jax.vmap(...))` of
`jg.evaluate(robot, act, p, v)` reading `.criterion` alone, `.feasible` alone, and every
scalar (`traces=False`), at batch 1024, beside C_E in the same rounds; then (float64)
benchmarks/bench_pinocchio.py's comparison with a Pinocchio-based per-gait criterion.
Writes results/bench/bench_criterion.json (or bench_criterion_f32.json).
"""

import os
import sys
import time
import warnings

FLOAT32 = "--float32" in sys.argv
if FLOAT32:  # must precede the import of jaxgait, which turns x64 on otherwise
    os.environ["JAXGAIT_X64"] = "0"
    # jaxgait's C_E cap (1e300) does not fit a float32: numpy warns when it is cast
    warnings.filterwarnings("ignore", "overflow encountered in cast", RuntimeWarning)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxgait as jg  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))  # the oracles
sys.path.insert(0, os.path.dirname(__file__))
import _common as cm  # noqa: E402
from oracles import numpy_criterion as nc  # noqa: E402

BATCHES = (1, 64, 1024, 8192)
GRAD_BATCH = 1024
PUBLIC_BATCH = 1024  # batch of the public evaluation's figures (`public_evaluations`)
PUBLIC = ("evaluate_criterion", "evaluate_feasible", "evaluate_scalars")
MEM_BATCH = 1024  # batch of the memory and FLOP figures of the summary
N_NUMPY = 60  # gaits timed per NumPy repeat
REPEATS = 3
OUT = "bench_criterion_f32.json" if FLOAT32 else "bench_criterion.json"


def first_call(fn):
    """Seconds of the first call (compile + one run) and of the second (one run)."""
    out = []
    for _ in range(2):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        out.append(time.perf_counter() - t0)
    return out


def aot(jitted, *args):
    """Compile `jitted` for args ahead of time: (seconds of trace + lower + compile,
    compiled object). Later calls of `jitted` with such args reuse the executable."""
    t0 = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    return time.perf_counter() - t0, compiled


def loop_body_cost(robot, act, batch=1024):
    """XLA's count of one iteration of C_E's sample loop (one sample of every gait), per
    gait: the body `_integrand` compiled alone, vmapped over the batch."""
    from jaxgait._gait.search_objective import _integrand

    cons = jg.constraint_set("physical")
    coef = jnp.zeros((batch, 7, 4))

    def one(a, b, t):
        return _integrand(a, b, t, robot, act, cons, 5, jg.DEFAULT_SAMPLES, False)

    f = jax.jit(jax.vmap(one))
    return cm.cost(f.lower(coef, coef, jnp.ones(batch)).compile(), batch)


def public_evaluations(robot, act):
    """`jg.evaluate` batched through the public API, jit of vmap, by what the caller reads:
    the criterion alone, `feasible` alone, and every scalar (traces=False)."""

    def field(name):
        return jax.jit(jax.vmap(lambda p, v: getattr(jg.evaluate(robot, act, p, v), name)))

    scalars = jax.jit(jax.vmap(lambda p, v: jg.evaluate(robot, act, p, v, traces=False)))
    return {"evaluate_criterion": field("criterion"), "evaluate_feasible": field("feasible"),
            "evaluate_scalars": scalars}  # fmt: skip


def setup(knee, with_grad, entry_points):
    """The timed callables of one robot: name -> (fn, items per call), compile times [s],
    XLA costs and buffer sizes, one run [s], and the agreement of C_E with NumPy."""
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(True)
    value = jax.jit(jax.vmap(lambda p, v: jg.penalized(robot, act, p, v)))
    grad = jax.jit(jax.vmap(jax.grad(lambda p, v: jg.penalized(robot, act, p, v))))
    pa, va = cm.gaits(robot, max(BATCHES))
    fns, compile_s, one_run, costs, mem = {}, {}, {}, {}, {}
    body = loop_body_cost(robot, act)
    for b in BATCHES:
        p, v = jnp.asarray(pa[:b]), jnp.asarray(va[:b])
        compile_s[b], c = aot(value, p, v)
        costs[b], mem[b] = cm.cost(c, b), cm.memory(c)
        # NOTE: XLA's cost analysis counts a while loop's body once; C_E's sample loop
        # runs it n_samples times, so the other n_samples - 1 iterations are added
        for k in ("flops", "transcendentals"):
            costs[b][k + "_per_item_xla"] = costs[b][k + "_per_item"]
            costs[b][k + "_per_item"] += (jg.DEFAULT_SAMPLES - 1) * body[k + "_per_item"]
        costs[b]["loop_body_per_sample"] = body
        fns[b] = (lambda p=p, v=v: value(p, v), b)
    if with_grad:
        p, v = jnp.asarray(pa[:GRAD_BATCH]), jnp.asarray(va[:GRAD_BATCH])
        compile_s["grad"], c = aot(grad, p, v)
        costs["grad"], mem["grad"] = cm.cost(c, GRAD_BATCH), cm.memory(c)
        fns["grad"] = (lambda: grad(p, v), GRAD_BATCH)
    if entry_points:  # the public evaluation, batched as a user would (jit of vmap)
        pe, ve = jnp.asarray(pa[:PUBLIC_BATCH]), jnp.asarray(va[:PUBLIC_BATCH])
        for name, f in public_evaluations(robot, act).items():
            compile_s[name], c = aot(f, pe, ve)
            fns[name] = (lambda c=c: c(pe, ve), PUBLIC_BATCH)
    for name, (fn, _) in fns.items():
        one_run[name] = first_call(fn)[1]
    if entry_points:  # the public, internally jitted functions: first call less the second
        p1, v1 = jnp.asarray(pa[0]), float(va[0])
        first, second = first_call(lambda: jg.evaluate(robot, act, p1, v1).penalized)
        compile_s["evaluate"] = first - second
        pm, vm = jnp.asarray(pa[:1024]), jnp.asarray(va[:1024])
        first, second = first_call(lambda: jg.evaluate_many(robot, act, pm, vm).penalized)
        compile_s["evaluate_many_1024"] = first - second
    # NumPy: one gait at a time (C_E only, as a search calls it), always float64
    m = nc.Model(robot, act)
    pn, vn = pa[:N_NUMPY], va[:N_NUMPY]
    fns["numpy"] = (lambda: [nc.penalized(m, a, b) for a, b in zip(pn, vn, strict=True)], N_NUMPY)
    t0 = time.perf_counter()
    ce_np = np.asarray(fns["numpy"][0]())
    one_run["numpy"] = time.perf_counter() - t0
    ce_jx = np.asarray(value(jnp.asarray(pn), jnp.asarray(vn)), dtype=float)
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
    return fns, compile_s, one_run, costs, mem, check


def bench_all(knees=("ck", "rk"), with_grad=True, entry_points=True):
    setups = {kn: setup(kn, with_grad, entry_points and kn == knees[0]) for kn in knees}
    fns = {(kn, k): f for kn, st in setups.items() for k, f in st[0].items()}
    one = {(kn, k): t for kn, st in setups.items() for k, t in st[2].items()}
    rates = cm.rates(fns, one, REPEATS)
    peak = cm.peak_flops(32 if FLOAT32 else 64)
    rows = []
    for knee, (_, compile_s, _, costs, mem, check) in setups.items():
        row = {"knee": knee, "value": {b: rates[knee, b] for b in BATCHES}}
        if with_grad:
            row["grad"] = rates[knee, "grad"]
            row["grad_value_cost"] = row["value"][GRAD_BATCH] / row["grad"]
        row["public"] = {k: rates[knee, k] for k in PUBLIC if (knee, k) in rates}
        row["numpy"] = rates[knee, "numpy"]
        row["ratio_numpy"] = {b: row["value"][b] / row["numpy"] for b in BATCHES}
        row["compile_s"] = compile_s
        row["cost"] = costs
        row["memory"] = mem
        fl = costs[MEM_BATCH]["flops_per_item"]
        achieved = {b: costs[b]["flops_per_item"] * row["value"][b] for b in BATCHES}
        row["flops"] = {
            "per_eval": fl,
            "transcendentals_per_eval": costs[MEM_BATCH]["transcendentals_per_item"],
            "achieved": achieved,
            "achieved_best": max(achieved.values()),
            "peak": peak["flops"],
            "fraction_of_peak_best": max(achieved.values()) / peak["flops"],
        }
        row.update(check)
        rows.append(row)
    return rows, peak


def summary_rows(res: dict) -> list[dict]:
    """This benchmark's rows of `make bench`'s summary table, from its JSON `res`."""
    rows, row = [], lambda *r: rows.append(cm.row(*r))
    dt, f64 = res["meta"]["dtype"], res["meta"]["dtype"] == "float64"
    for r in res["rows"]:
        for b, rate in r["value"].items():
            note = "baseline: NumPy per-gait loop (float64), same process"
            row(f"C_E evals/s {dt} {r['knee'].upper()} batch {b}", rate, r["numpy"],
                rate / r["numpy"], note)  # fmt: skip
    for r in res["rows"]:
        for k in (k for k in PUBLIC if k in r.get("public", {})):
            rate, base = r["public"][k], r["value"][str(PUBLIC_BATCH)]
            row(f"evals/s jg.evaluate {k[9:]} {dt} {r['knee'].upper()} batch {PUBLIC_BATCH}",
                rate, base, rate / base,
                "jit(vmap(...)) of the public API (scalars: traces=False); baseline: "
                "jit(vmap(jg.penalized)) at the same batch, same rounds")  # fmt: skip
    for r in res["rows"]:
        if "grad" in r:
            row(f"gradients/s {dt} {r['knee'].upper()} batch 1024", r["grad"],
                r["value"]["1024"], r["grad_value_cost"],
                "baseline: C_E evals/s at 1024; ratio = cost of a gradient in values "
                "(forward differences: 17)")  # fmt: skip
    if f64:
        ck = res["rows"][0]["compile_s"]
        rk = res["rows"][1]["compile_s"] if len(res["rows"]) > 1 else {}
        row("compile s jg.evaluate (CK, one gait, dense)", ck.get("evaluate"), None, None,
            "first call less second")  # fmt: skip
        for r in res["rows"]:
            cs = [r["compile_s"][b] for b in r["value"]]
            row(f"compile s jit(vmap(jg.penalized)) {r['knee'].upper()}",
                f"{min(cs):.1f}–{max(cs):.1f}", None, None,
                "batches 1–8192; trace + lower + compile")  # fmt: skip
        row("compile s jg.evaluate_many (CK, batch 1024, dense)", ck.get("evaluate_many_1024"),
            None, None, "first call less second")  # fmt: skip
        row("compile s jit(vmap(jax.grad(C_E))) batch 1024",
            f"{ck.get('grad', float('nan')):.1f} / {rk.get('grad', float('nan')):.1f}",
            None, None, "CK / RK")  # fmt: skip
    if "pinocchio" in res:
        import bench_pinocchio

        rows += bench_pinocchio.summary_rows(res["pinocchio"])
    for r in res["rows"]:
        mem = r["memory"]["1024"]
        row(f"XLA buffers MiB, C_E {dt} {r['knee'].upper()} batch 1024",
            mem["total"] / 2**20, None, None,
            f"temp {mem['temp'] / 2**20:.2f} + arguments {mem['argument'] / 2**20:.2f} + "
            f"output {mem['output'] / 2**20:.3f} (memory_analysis)")  # fmt: skip
    for r in res["rows"]:
        f = r["flops"]
        row(f"XLA flops per C_E eval {dt} {r['knee'].upper()}", f["per_eval"], None, None,
            f"+ {f['transcendentals_per_eval']:.0f} transcendentals (cost_analysis / "
            "batch 1024)")  # fmt: skip
        how = res["meta"]["peak"]["how"]
        row(f"achieved GFLOP/s C_E {dt} {r['knee'].upper()}", f["achieved_best"] / 1e9,
            f["peak"] / 1e9, f["fraction_of_peak_best"],
            f"best batch; baseline: peak ({how}); ratio = fraction")  # fmt: skip
    return rows


def main():
    dt = "float32" if FLOAT32 else "float64"
    print(f"jax {jax.__version__}, devices {jax.devices()}, x64 {jax.config.jax_enable_x64}")
    t_start = time.perf_counter()
    print(cm.uptime())
    rows, peak = bench_all(with_grad=not FLOAT32, entry_points=not FLOAT32)
    pin = None
    if not FLOAT32:  # the public evaluation against Pinocchio per gait (float64, CK)
        import bench_pinocchio

        pin = bench_pinocchio.run()
        for line in bench_pinocchio.report(pin):
            print(line)
    print(cm.uptime())
    print(f"C_E, {dt}, 33 samples, HYDROID, Coulomb on, 'physical'; NumPy per gait (float64)")
    head = f"{'knee':4} {'batch':>6} {'C_E evals/s':>12} {'x NumPy':>9} {'compile s':>9}"
    print(head + f" {'GFLOP/s':>8}")
    for r in rows:
        for b in BATCHES:
            rate, ratio, comp = r["value"][b], r["ratio_numpy"][b], r["compile_s"][b]
            gf = r["flops"]["achieved"][b] / 1e9
            print(f"{r['knee']:4} {b:6d} {rate:12.4g} {ratio:9.3g} {comp:9.2f} {gf:8.3g}")
        if "grad" in r:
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
        f = r["flops"]
        mb = r["memory"][MEM_BATCH]
        print(
            f"{r['knee']:4} XLA count per C_E: {f['per_eval']:.4g} flops + "
            f"{f['transcendentals_per_eval']:.4g} transcendentals; best "
            f"{f['achieved_best'] / 1e9:.3g} GFLOP/s = {100 * f['fraction_of_peak_best']:.2g} % "
            f"of peak; batch {MEM_BATCH} buffers {mb['total'] / 2**20:.1f} MiB "
            f"(temp {mb['temp'] / 2**20:.1f})"
        )
    for r in rows:
        for k, rate in r.get("public", {}).items():
            base = r["value"][PUBLIC_BATCH]
            print(f"{r['knee']:4} {'jg.evaluate(...).' + k[9:]:28} batch {PUBLIC_BATCH}: "
                  f"{rate:.4g}/s = {rate / base:.2f}x jg.penalized (time ratio "
                  f"{base / rate:.2f})")  # fmt: skip
    for k in ("evaluate", "evaluate_many_1024"):
        if k in rows[0]["compile_s"]:
            print(f"compile {k} (CK, dense=True): {rows[0]['compile_s'][k]:.2f} s")
    print(f"peak {peak['flops'] / 1e9:.4g} GFLOP/s ({peak['how']})")
    out = {
        "meta": {
            **cm.meta(),
            "dtype": dt,
            "n_samples": jg.DEFAULT_SAMPLES,
            "setup": "HYDROID, Coulomb on, constraints='physical', best of 3, evals/s; "
            "value/grad: jit(vmap(...)) at the batch size, numpy: per-gait loop (float64)",
            "peak": peak,
            "wall_s": time.perf_counter() - t_start,
            "peak_rss_mib": cm.peak_rss_mib(),
        },
        "rows": rows,
    }
    if pin is not None:
        out["pinocchio"] = pin
    out["summary"] = summary_rows(cm.as_json(out))
    print(f"wrote {os.path.relpath(cm.write_json(OUT, out))}")


if __name__ == "__main__":
    main()
