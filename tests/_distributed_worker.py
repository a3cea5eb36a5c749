"""One process of tests/test_distributed.py: a batch of Nelder-Mead searches and their
evaluations, run alone (the reference) or as one of several processes joined by
`jax.distributed`, the batch axis sharded over the devices of every process.

    python _distributed_worker.py OUT.json                        # one process
    python _distributed_worker.py OUT.json HOST:PORT N_PROCS RANK   # one of N_PROCS

Every process builds the same batch, shards it over the global mesh (`jg.shard_batch`
keeps each process's slice), runs the searches, gathers the results to every process
(`jg.gather_batch`) and writes them as JSON to OUT.json. The evaluations run twice:
`jg.evaluate_many` on the global arrays (it checks that its inputs are finite on the
host, which a global array does not allow: the error is recorded instead), and
`jg.evaluate_many` on each process's own slice of the searches' results (fully
addressable arrays), reassembled into one global array and gathered.

`jax.distributed.initialize` must come before any JAX computation, so it runs before
jaxgait (which builds arrays when imported) is imported.
"""

import json
import sys

import jax

OUT = sys.argv[1]
if len(sys.argv) > 2:
    jax.distributed.initialize(
        coordinator_address=sys.argv[2], num_processes=int(sys.argv[3]),
        process_id=int(sys.argv[4]), initialization_timeout=120,
    )  # fmt: skip

import jax.numpy as jnp  # noqa: E402
from jax.experimental import multihost_utils  # noqa: E402
from jax.sharding import PartitionSpec  # noqa: E402

import jaxgait as jg  # noqa: E402

# searches, 4 per device: with 2 per device the objective's values (not the points) came
# out apart from the one-process run's batch of 4, by up to 4e-6 relative (docs/scaling.md)
B = 8
r = jg.stack([jg.hydroid("ck"), jg.hydroid("rk")] * (B // 2))
a = jg.stack([jg.hydroid_actuators(True), jg.hydroid_actuators(False)] * (B // 2))
c = jg.stack([jg.constraint_set("physical"), jg.constraint_set("paper")] * (B // 2))
v = jnp.linspace(0.5, 1.2, B)
x0 = jax.vmap(lambda s: jg.initial_params(None, s))(v)
f = jg.objective(9)  # the study's objective (no margin here), f(x, robot, act, cons, v)

mesh = jg.batch_mesh(jax.devices())  # the devices of every process
x0, r, a, c, v = jg.shard_batch((x0, r, a, c, v), mesh)
res = jg.nelder_mead(f, x0, r, a, c, v, max_iters=20)
out = {
    "processes": jax.process_count(),
    "devices": len(jax.devices()),
    "local_devices": len(jax.local_devices()),
    "shards": len(res.x.sharding.device_set),
    "local_rows": sum(s.data.shape[0] for s in res.x.addressable_shards),
    "fully_addressable": res.x.is_fully_addressable,
}


def evaluate(r, a, p, v):
    """The searches' results evaluated (the scalars only)."""
    return jg.evaluate_many(r, a, p, v, 9, dense=False, traces=False).criterion


try:  # on the global arrays
    out["criterion_global"] = jg.gather_batch(evaluate(r, a, res.x, v)).tolist()
except RuntimeError as e:
    out["global_error"] = str(e).splitlines()[0]

# on each process's slice: host-local arrays in, one global array out
split = PartitionSpec("batch")
local = multihost_utils.global_array_to_host_local_array((r, a, res.x, v), mesh, split)
crit = multihost_utils.host_local_array_to_global_array(evaluate(*local), mesh, split)
out["criterion_local"] = jg.gather_batch(crit).tolist()

x, fx, n_evals = jg.gather_batch((res.x, res.f, res.n_evals))
out.update(x=x.tolist(), f=fx.tolist(), n_evals=n_evals.tolist())
with open(OUT, "w") as fh:
    json.dump(out, fh)
