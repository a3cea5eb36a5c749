"""The sums behind `evaluate`'s scalar results, as loops over the quadrature nodes
(docs/model.md §7): the weighted sums of the Joule, viscous and SSP-penalty integrands and
each SSP constraint's minimum over the nodes.

The same loop as the search objective's (`_gait/search_objective.py`): under vmap each iteration is
one elementwise kernel over the batch and nothing is stored per sample. Derivatives come
from forward mode through the vectorised samples (`sample_terms`, the form `evaluate`
differentiated before), restricted to the inputs whose tangents are not zero
(`reference_derivative`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from .._model.ssp_kernel import sample_table
from .constraints import sample_penalty
from .search_objective import _coefficient_rows, _sample_state
from .step import lobatto_nodes
from .terms import K_PENALTY, point_terms, power_terms, sample_terms


def _is_zero(x):
    return isinstance(x, SymbolicZero)


def reference_derivative(fast, reference, primals, tangents, statics):
    """A custom_jvp rule: the value from `fast(*primals, *statics)`, the tangent that of
    `reference` (the same function, vectorised) by jax.jvp, with respect to the arguments
    whose tangents are not all symbolic zeros (their zero leaves instantiated)."""
    out = fast(*primals, *statics)
    live = [k for k, t in enumerate(tangents)
            if not all(_is_zero(x) for x in jax.tree.leaves(t, is_leaf=_is_zero))]  # fmt: skip
    if not live:
        return out, jax.tree.map(jnp.zeros_like, out)

    def part(*xs):
        args = list(primals)
        for k, x in zip(live, xs, strict=True):
            args[k] = x
        return reference(*args, *statics)

    def instantiate(t):
        return jax.tree.map(
            lambda x: jnp.zeros(x.aval.shape, x.aval.dtype) if _is_zero(x) else x,
            t, is_leaf=_is_zero,
        )  # fmt: skip

    _, tan = jax.jvp(part, [primals[k] for k in live], [instantiate(tangents[k]) for k in live])
    return out, tan


@functools.partial(jax.custom_jvp, nondiff_argnums=(6, 7))
def sample_sums(a, b, inv_T, robot, act, cons, n_samples, joule_on_motor):
    """(J, V, E) over the composite Gauss-Lobatto nodes s_i, weights w_i:
    J = sum_i w_i sum_j kJ_j Gamma_j^2, V = sum_i w_i sum_j Fv_j dtheta_j^2,
    E = sum_i w_i (Joule + viscous + K_PENALTY x the enforced, margin-shifted SSP
    penalties) (C_E's integrand, as the search objective sums it). a, b: (7, 4) spline
    coefficients; inv_T = 1/T. The integrals are T x these sums (the constraints' minima
    over the nodes: `_feasibility.grid_min`).
    NOTE: E is carried whole, not as J + V + K P: XLA's CPU backend computes each of a
    loop body's outputs in its own kernel (`_runtime/fusion.py`), and J and P would each
    recompute the sample's dynamics; under jit only the outputs a caller uses are
    computed (benchmarks/NOTES.md 22)."""
    first, second = _coefficient_rows(a), _coefficient_rows(b)
    table, G = sample_table(robot)
    s_np, w_np = lobatto_nodes(n_samples)
    nodes, weights = jnp.asarray(s_np), jnp.asarray(w_np)

    def body(i, carry):
        J, V, E = carry
        s, w = nodes[i], weights[i]
        q, dq, ddq, _, _ = _sample_state(first, second, inv_T, s)
        psi, torque, _ = point_terms(robot, cons, table, G, q, dq, ddq, s)
        joule, viscous = power_terms(act, torque, dq, joule_on_motor, robot, q)
        pen = sample_penalty(cons, psi, (i == 0) | (i == n_samples - 1))
        E = E + w * (joule + viscous + K_PENALTY * pen)
        return J + w * joule, V + w * viscous, E

    z = jnp.zeros_like(inv_T)
    return jax.lax.fori_loop(0, n_samples, body, (z, z, z))


def reference_sums(a, b, inv_T, robot, act, cons, n_samples, joule_on_motor):
    """`sample_sums` with the samples vectorised (`sample_terms`): its derivative."""
    _, (joule, viscous, pen) = sample_terms(
        a, b, inv_T, robot, act, cons, n_samples, joule_on_motor
    )
    w = jnp.asarray(lobatto_nodes(n_samples)[1])
    E = jnp.sum(w * (joule + viscous + K_PENALTY * pen))
    return jnp.sum(w * joule), jnp.sum(w * viscous), E


def _sample_sums_jvp(n_samples, joule_on_motor, primals, tangents):
    return reference_derivative(sample_sums, reference_sums, primals, tangents,
                                (n_samples, joule_on_motor))  # fmt: skip


sample_sums.defjvp(_sample_sums_jvp, symbolic_zeros=True)
