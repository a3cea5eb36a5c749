"""Sharding the batch over devices gives the same results as one device."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import json, sys
import jax, jax.numpy as jnp, numpy as np
import jaxgait as jg
B = 8
r = jg.stack([jg.hydroid("ck"), jg.hydroid("rk")] * 4)
a = jg.stack([jg.hydroid_actuators(True), jg.hydroid_actuators(False)] * 4)
c = jg.stack([jg.constraint_set("physical"), jg.constraint_set("paper")] * 4)
v = jnp.linspace(0.5, 1.2, B)
x0 = jax.vmap(lambda s: jg.initial_params(None, s))(v)
f = jg.objective(9)  # the study's objective (no margin here), f(x, robot, act, cons, v)

def run(x0, r, a, c, v):
    res = jg.nelder_mead(f, x0, r, a, c, v, max_iters=40)
    ev = jg.evaluate_many(r, a, res.x, v, 9, dense=False, traces=False)
    return {"shards": len(res.x.sharding.device_set), "x": np.asarray(res.x).tolist(),
            "f": np.asarray(res.f).tolist(), "n_evals": np.asarray(res.n_evals).tolist(),
            "criterion": np.asarray(ev.criterion).tolist()}

# the same batch on the first device alone, then sharded over every device (one
# process: the programs are traced once)
out = {"devices": len(jax.devices()), "one": run(x0, r, a, c, v)}
out["all"] = run(*jg.shard_batch((x0, r, a, c, v)))
json.dump(out, sys.stdout)
"""


def _run(n_devices, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # the session's XLA_FLAGS (tests/conftest.py) and the devices
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={n_devices}"
    env["XLA_FLAGS"] = flags.strip()
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600, cwd=tmp_path)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


def test_two_devices_give_identical_results(tmp_path):
    res = _run(2, tmp_path)
    one, two = res["one"], res["all"]
    assert res["devices"] == 2 and one["shards"] == 1 and two["shards"] == 2
    # the searches are bit-identical; a sharded evaluation may round its last bit apart
    for key in ("x", "f", "n_evals"):
        assert one[key] == two[key], key
    np.testing.assert_allclose(one["criterion"], two["criterion"], rtol=1e-13, atol=0)
