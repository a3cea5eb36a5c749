"""Helpers shared by the benchmarks: machine description, peak FLOP/s, peak RSS, JSON."""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import platform
import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Where the benchmarks write their JSON: results/bench/ (git-ignored, like every run's
# output), or $JAXGAIT_BENCH_RESULTS. benchmarks/results/ holds the committed snapshot
# that docs/benchmarks.md cites; `make bench` never rewrites it.
RESULTS = os.environ.get("JAXGAIT_BENCH_RESULTS") or str(ROOT / "results" / "bench")
SNAPSHOT = str(ROOT / "benchmarks" / "results")

# Assumption behind the peak FLOP/s (see docs/benchmarks.md): two 512-bit FMA units per
# core, as Intel's Xeon Scalable parts with AVX-512 have (Skylake-SP Gold/Platinum and
# later; this VM's flags, AMX and AVX512-FP16, are those of Sapphire Rapids), at the
# nominal clock /proc/cpuinfo reports (the TSC rate under KVM; AVX-512 may run slower).
FMA_UNITS = 2


def cpu_info() -> dict:
    """CPU model, cores, nominal clock [GHz] and SIMD flags, from /proc/cpuinfo."""
    model, mhz, flags = "?", None, set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, val = line.partition(":")
                key, val = key.strip(), val.strip()
                if key == "model name":
                    model = val
                elif key == "cpu MHz" and mhz is None:
                    mhz = float(val)
                elif key == "flags" and not flags:
                    flags = set(val.split())
    except OSError:
        pass
    cores = os.cpu_count() or 1
    if "avx512f" in flags:
        simd_bits = 512
    elif "avx2" in flags or "avx" in flags:
        simd_bits = 256
    else:
        simd_bits = 128
    return {
        "model": model,
        "cores": cores,
        "ghz": (mhz or 0.0) / 1000.0,
        "avx512f": "avx512f" in flags,
        "avx2": "avx2" in flags,
        "fma": "fma" in flags,
        "simd_bits": simd_bits,
    }


def peak_flops(dtype_bits: int = 64, info: dict | None = None) -> dict:
    """cores x GHz x SIMD lanes x 2 (an FMA is 2 flops) x FMA_UNITS, in FLOP/s."""
    info = info or cpu_info()
    lanes = info["simd_bits"] // dtype_bits
    fma = FMA_UNITS if info["fma"] else 0.5  # no FMA: one add and one mul port
    peak = info["cores"] * info["ghz"] * 1e9 * lanes * 2 * fma
    how = (
        f"{info['cores']} cores x {info['ghz']:.2f} GHz x {lanes} lanes "
        f"({info['simd_bits']}-bit, float{dtype_bits}) x 2 (FMA) x {FMA_UNITS} FMA units"
    )
    return {"flops": peak, "how": how}


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "load average: " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def peak_rss_mib() -> float:
    """Peak resident set size of this process [MiB] (ru_maxrss is in KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def source_version() -> dict:
    """A short hash of jaxgait's source files and their latest modification time, so that
    figures measured on different versions of the code (edited between two benchmarks of
    one `make bench`) can be told apart."""
    mod = sys.modules.get("jaxgait")  # the copy this process imported (run_all --snapshot)
    if mod is not None and getattr(mod, "__file__", None):
        root = Path(mod.__file__).resolve().parent
    else:
        root = Path(__file__).resolve().parent.parent / "jaxgait"
    files = sorted(root.rglob("*.py"))
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    latest = max((f.stat().st_mtime for f in files), default=0.0)
    return {
        "path": str(root),
        "sha256": h.hexdigest()[:12],
        "latest_mtime": datetime.datetime.fromtimestamp(latest).isoformat(timespec="seconds"),
    }


# jaxgait is imported (its code loaded once) just before this module in every benchmark:
# the version read now is the one the process measures, whatever is edited later
SOURCE = source_version()


def meta() -> dict:
    import jax
    import numpy as np

    return {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "uptime": uptime(),
        "jaxgait_source": SOURCE,
        "jax": jax.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "cpu": cpu_info(),
        "devices": [str(d) for d in jax.devices()],
        "x64": bool(jax.config.jax_enable_x64),
    }


def write_json(name: str, obj, folder: str | None = None) -> str:
    """Write `obj` to `name` in `folder` (default RESULTS); returns the path."""
    folder = folder or RESULTS
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, name)
    with open(path, "w") as f:
        json.dump(obj, f, indent=1, default=float)
    return path


def as_json(obj):
    """`obj` as it reads back from its JSON file (string keys, floats)."""
    return json.loads(json.dumps(obj, default=float))


ROW_KEYS = ("figure", "jaxgait", "baseline", "ratio", "note")


def row(figure, jaxgait, baseline=None, ratio=None, note="") -> dict:
    """One row of `make bench`'s summary table (each benchmark's `summary_rows` returns
    its own; benchmarks/run_all.py prints them side by side)."""
    return dict(zip(ROW_KEYS, (figure, jaxgait, baseline, ratio, note), strict=True))


def cost(compiled, batch: int) -> dict:
    """XLA's operation count of a compiled batch, per item: flops (every add, mul, compare,
    select... counts 1 per element), transcendentals (exp, sin, cos, log, sqrt...)."""
    ca = compiled.cost_analysis()
    if isinstance(ca, list):  # older jax: one dict per computation
        ca = ca[0]
    return {
        "flops_per_item": float(ca.get("flops", float("nan"))) / batch,
        "transcendentals_per_item": float(ca.get("transcendentals", float("nan"))) / batch,
        "bytes_accessed_per_item": float(ca.get("bytes accessed", float("nan"))) / batch,
    }


def memory(compiled) -> dict:
    """XLA's buffer sizes of a compiled program [bytes]."""
    ma = compiled.memory_analysis()
    out = {
        k: int(getattr(ma, k + "_size_in_bytes", 0))
        for k in ("temp", "argument", "output", "alias", "generated_code")
    }
    out["total"] = out["temp"] + out["argument"] + out["output"]
    return out


def gaits(robot, n: int, seed: int = 0):
    """n (p, speed) pairs: starting gaits at speeds in [0.3, 1.0] m/s, perturbed by 1 %
    (the hip height only lowered, by 5 mm rms, so that both legs stay in reach)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxgait as jg

    rng = np.random.default_rng(seed)
    v = rng.uniform(0.3, 1.0, n)
    p0 = np.asarray(jax.vmap(lambda s: jg.initial_params(robot, s))(jnp.asarray(v)), float)
    p = p0 * (1 + rng.normal(0.0, 0.01, p0.shape))
    p[:, 1] = p0[:, 1] - np.abs(rng.normal(0.0, 0.005, n))
    return p, v


def rates(fns: dict, one_run: dict | None = None, repeats: int = 3, min_s: float = 0.3) -> dict:
    """Items per second of each callable of `fns` (name -> (fn, items per call)): best of
    `repeats` rounds, each of enough calls to last about `min_s`. Rounds go over all
    callables in turn, so that the load of the shared machine falls on all of them alike.
    `one_run` (name -> seconds of one call) sizes the rounds; timed here when not given."""
    import math
    import time

    import jax

    if one_run is None:
        one_run = {}
        for k, (fn, _) in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            one_run[k] = time.perf_counter() - t0
    calls = {k: max(1, math.ceil(min_s / max(one_run[k], 1e-9))) for k in fns}
    best = {k: float("inf") for k in fns}
    for _ in range(repeats):
        for k, (fn, _) in fns.items():
            t0 = time.perf_counter()
            for _ in range(calls[k]):
                jax.block_until_ready(fn())
            best[k] = min(best[k], (time.perf_counter() - t0) / calls[k])
    return {k: fns[k][1] / best[k] for k in fns}


def child_result(code: str, tree, env: dict) -> dict:
    """Run `code` with `python -c` in folder `tree` with environment `env` and return the
    JSON of its "RESULT " line; a child that prints none raises, with its output's end."""
    proc = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, text=True,
                          capture_output=True, timeout=1800)  # fmt: skip
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"child failed in {tree}:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
