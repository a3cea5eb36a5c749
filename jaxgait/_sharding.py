"""Spreading a batch over devices: the leading (batch) axis of every array leaf is
sharded over a 1-D device mesh with `jax.sharding`; jitted code then runs each device's
slice where it lies. Single-instance code is unchanged (vmap-based batching is
embarrassingly parallel), and results are identical with 1 and n devices.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh named "batch" over `devices` (default: all local devices)."""
    devices = list(jax.local_devices() if devices is None else devices)
    return Mesh(np.array(devices), ("batch",))


def shard_batch(tree, mesh: Mesh | None = None):
    """Place every array leaf of `tree` with its leading axis split over `mesh`.

    Leaves whose leading axis does not divide evenly by the number of devices, and
    scalars, are replicated. With one device this is a no-op.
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
