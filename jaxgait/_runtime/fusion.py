"""Control over what XLA's CPU compiler computes once and stores.

NOTE: XLA's CPU backend has no multi-output fusion: a kernel computes each element of
its one output from that element's own expression tree, and a tree of cheap operations
shared by several outputs is copied into each of their kernels. For the step of a gait
(the inverse geometry and the impact feed ~50 spline coefficients) that copying made
the step several times more expensive than its arithmetic (benchmarks/NOTES.md).
XLA does not copy an expensive operation (a division) into several kernels: it stores
its result once and the kernels read it. `materialize` uses that.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


@jax.custom_jvp
def materialize(x):
    """x, unchanged (bit for bit; NaN stays NaN; subnormals flush to zero, as in all of
    XLA's CPU arithmetic), computed once and stored by XLA instead
    of being recomputed in every kernel that uses it: x / d with d = 1 + 0 min(|x|, 1),
    a division by exactly 1 that XLA cannot fold away. The derivative is the identity,
    written as the same division (linear in the tangent), so that in reverse mode the
    cotangent, too, is computed once and stored."""
    return x / _one(x)


def _one(x):
    return 1.0 + 0.0 * jnp.minimum(jnp.abs(x), 1.0)


@materialize.defjvp
def _materialize_jvp(primals, tangents):
    (x,), (t,) = primals, tangents
    return materialize(x), t / _one(x)
