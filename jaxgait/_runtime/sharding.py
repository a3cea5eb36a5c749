"""Spreading a batch over devices: the leading (batch) axis of every array leaf is
sharded over a 1-D device mesh with `jax.sharding`; jitted code then runs each device's
slice where it lies. Single-instance code is unchanged (vmap-based batching is
embarrassingly parallel), and results are identical with 1 and n devices
(tests/test_sharding.py), or with several processes joined by `jax.distributed`
(tests/test_distributed.py), when every device's slice holds a multiple of 4 searches
(slices of 4 and 8 agree there; a slice of 2 rounds the objective apart, docs/scaling.md).

With several processes the mesh spans every process's devices (`batch_mesh(jax.devices())`),
every process builds the same whole batch and passes it to `shard_batch`, which keeps each
process's slice; `gather_batch` brings a result back whole to every process.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh named "batch" over `devices` (default: all local devices; pass
    `jax.devices()` for the devices of every process under `jax.distributed`)."""
    devices = list(jax.local_devices() if devices is None else devices)
    return Mesh(np.array(devices), ("batch",))


def shard_batch(tree, mesh: Mesh | None = None):
    """Place every array leaf of `tree` with its leading axis split over `mesh`.

    Leaves whose leading axis does not divide evenly by the number of devices, and
    scalars, are replicated. With one device this is a no-op. When `mesh` spans several
    processes (`jax.distributed`), every process passes the same whole `tree`:
    `jax.device_put` checks that it is the same on each (a collective, so every process
    must call this) and keeps this process's slice.
    """
    mesh = batch_mesh() if mesh is None else mesh
    n = mesh.devices.size
    if n == 1:
        return tree
    split = NamedSharding(mesh, PartitionSpec("batch"))
    whole = NamedSharding(mesh, PartitionSpec())

    def put(x):
        x = jax.numpy.asarray(x)
        ok = x.ndim >= 1 and x.shape[0] % n == 0
        return jax.device_put(x, split if ok else whole)

    return jax.tree.map(put, tree)


def gather_batch(tree):
    """Every array leaf of `tree` as one whole NumPy array, on every process.

    The way back from `shard_batch`: a leaf spread over the devices of several processes
    (`jax.distributed`), which NumPy cannot read where it lies, is gathered from all of
    them (`multihost_utils.process_allgather`, a collective: every process must call
    this with the same tree); a leaf this process holds whole (always, with one process)
    is copied to the host, as `np.asarray` does.
    """

    def get(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return multihost_utils.process_allgather(x, tiled=True)
        return np.asarray(x)

    return jax.tree.map(get, tree)
