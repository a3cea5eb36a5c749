"""The search objective C_E through its own code path: a loop over the samples whose body
is one fused kernel (under vmap, over the whole batch), with a custom derivative.

Equal to `evaluate(...).penalized` to rounding (tests/test_fast_criterion.py); written
for speed (benchmarks/NOTES.md): nothing is stacked or stored between samples.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .._model.ssp_kernel import sample_table
from .._runtime.form import array_form
from .._runtime.fusion import materialize
from .._runtime.jit import (
    SMALL_BATCH,
    array_jit,
    batch_programs,
    one_gait_or_batch,
    one_gait_program,
)
from .constraints import Constraints, constraint_set, sample_penalty, with_drives
from .step import coefficient_lists, lobatto_nodes
from .terms import (
    CRITERIA,
    DEFAULT_SAMPLES,
    K_PENALTY,
    NO_REGEN,
    check_inputs,
    criterion_flags,
    finish,
    gait_penalties,
    no_regen_criterion,
    per_metre,
    point_terms,
    power_terms,
    prepare,
    sample_terms,
)


def _coefficient_rows(c):
    """Rows 1..6 of spline coefficients c (7, 4) as lists of 4 scalars; row 0 (q0, zero
    in single support) as Python zeros, so that its terms drop out of the traced code.
    In array form (`_runtime/form`), c itself."""
    if array_form():
        return c
    return [[0.0] * 4] + coefficient_lists(c)[1:]


def _sample_state(first, second, inv_T, s):
    """q, dq, ddq (7 entries; lists whose q0 entries are Python zeros, or arrays in array
    form) at node s from the coefficient rows (`_coefficient_rows`) of the two half-steps:
    `first` (cubics in s, for s <= 1/2) and `second` (cubics in 1 - s); also x (the
    cubics' variable) and ds/dt x dx/ds."""
    in_first = s <= 0.5
    x = jnp.where(in_first, s, 1.0 - s)
    sg = jnp.where(in_first, inv_T, -inv_T)
    if array_form():
        c = jnp.where(in_first, first, second)
        c0, c1, c2, c3 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
        q = c0 + x * (c1 + x * (c2 + x * c3))
        dq = sg * (c1 + x * (2 * c2 + 3 * x * c3))
        ddq = (2 * c2 + 6 * x * c3) * inv_T**2
        return q, dq, ddq, x, sg
    q, dq, ddq = [0.0] * 7, [0.0] * 7, [0.0] * 7
    for j in range(1, 7):
        c = [jnp.where(in_first, u, v) for u, v in zip(first[j], second[j], strict=True)]
        q[j] = c[0] + x * (c[1] + x * (c[2] + x * c[3]))
        dq[j] = sg * (c[1] + x * (2 * c[2] + 3 * x * c[3]))
        ddq[j] = (2 * c[2] + 6 * x * c[3]) * inv_T**2
    return q, dq, ddq, x, sg


def _sample_value(q, dq, ddq, i, robot, act, cons, n_samples, joule_on_motor, keep=None):
    """w_i (Joule + viscous + K x SSP penalties) at sample i from q, dq, ddq there.
    `keep` (the gradient's loop: `materialize`) is applied to the constraint traces and
    the torques, so that they and their cotangents are computed once."""
    s_np, w_np = lobatto_nodes(n_samples)
    s, w = jnp.asarray(s_np)[i], jnp.asarray(w_np)[i]
    table, G = sample_table(robot)
    psi, torque, _ = point_terms(robot, cons, table, G, q, dq, ddq, s)
    if keep is not None:
        psi, torque = [keep(x) for x in psi], [keep(x) for x in torque]
    joule, viscous = power_terms(act, torque, dq, joule_on_motor, robot, q)
    pen = sample_penalty(cons, psi, (i == 0) | (i == n_samples - 1))
    return w * (joule + viscous + K_PENALTY * pen)


def _integrand(first, second, inv_T, robot, act, cons, i, n_samples, joule_on_motor):
    """`_sample_value` at sample i of the composite rule, from the coefficient rows."""
    s = jnp.asarray(lobatto_nodes(n_samples)[0])[i]
    q, dq, ddq, _, _ = _sample_state(first, second, inv_T, s)
    return _sample_value(q, dq, ddq, i, robot, act, cons, n_samples, joule_on_motor)


def _sample_sum_grad(a, b, inv_T, robot, act, cons, n_samples, joule_on_motor):
    """`_sample_sum` and its gradient w.r.t. a, b (7, 4) and inv_T, by a loop over the
    samples that runs each sample's reverse pass (from q, dq, ddq there) and carries the
    gradient of the coefficients: nothing is stored per sample.

    NOTE: the cotangents of q, dq, ddq, the constraint traces and the torques are stored
    (`materialize`): XLA's CPU backend otherwise recomputes the sample's dynamics in each
    of the ~50 gradient outputs' kernels (benchmarks/NOTES.md 18)."""
    first, second = _coefficient_rows(a), _coefficient_rows(b)
    nodes = jnp.asarray(lobatto_nodes(n_samples)[0])

    def body(i, carry):
        val, ga, gb, gT = carry
        s = nodes[i]
        q, dq, ddq, x, sg = _sample_state(first, second, inv_T, s)

        def f(*v):
            z = [0.0]
            q, dq, ddq = z + list(v[0:6]), z + list(v[6:12]), z + list(v[12:18])
            return _sample_value(q, dq, ddq, i, robot, act, cons, n_samples, joule_on_motor,
                                 materialize)  # fmt: skip

        v, pull = jax.vjp(f, *q[1:], *dq[1:], *ddq[1:])
        g = [materialize(t) for t in pull(jnp.ones_like(v))]
        in_first = s <= 0.5
        it2 = inv_T**2
        ga, gb = list(ga), list(gb)
        dT = 0.0
        for j in range(6):
            gq, gdq, gddq = g[j], sg * g[6 + j], it2 * g[12 + j]
            dc = [gq, x * gq + gdq, x * (x * gq + 2 * gdq) + 2 * gddq,
                  x * x * (x * gq + 3 * gdq) + 6 * x * gddq]  # fmt: skip
            for k in range(4):
                ga[4 * j + k] = ga[4 * j + k] + jnp.where(in_first, dc[k], 0.0)
                gb[4 * j + k] = gb[4 * j + k] + jnp.where(in_first, 0.0, dc[k])
            dT = dT + g[6 + j] * dq[j + 1] + 2 * g[12 + j] * ddq[j + 1]
        return val + v, ga, gb, gT + dT / inv_T

    z = jnp.zeros_like(inv_T)
    val, ga, gb, gT = jax.lax.fori_loop(0, n_samples, body, (z, [z] * 24, [z] * 24, z))

    def rows(g):
        return jnp.stack([jnp.zeros(4, z.dtype)] + [jnp.stack(g[4 * j : 4 * j + 4])
                                                    for j in range(6)])  # fmt: skip

    return val, (rows(ga), rows(gb), gT)


@functools.partial(jax.custom_jvp, nondiff_argnums=(6, 7))
def _sample_sum(a, b, inv_T, robot, act, cons, n_samples, joule_on_motor):
    """sum_i _integrand(i): a loop over the samples; under vmap each iteration is one
    elementwise kernel over the batch, and nothing is stacked or stored between samples.
    NOTE: the spline coefficients enter the loop as 48 separate arrays, contiguous over
    the batch (sliced from the (batch, 7, 4) stacks inside the loop, every read was
    strided), and q0's row, zero in single support, is dropped (benchmarks/NOTES.md)."""
    first, second = _coefficient_rows(a), _coefficient_rows(b)

    def body(i, acc):
        return acc + _integrand(first, second, inv_T, robot, act, cons, i, n_samples,
                                joule_on_motor)  # fmt: skip

    return jax.lax.fori_loop(0, n_samples, body, jnp.zeros_like(inv_T))


def _sample_sum_jvp(n_samples, joule_on_motor, primals, tangents):
    """The derivative as a gradient dotted with the tangents (linear in them, so that
    jax.grad transposes it), restricted to the inputs whose tangents are not symbolic
    zeros. When only the spline coefficients and 1/T vary (derivatives w.r.t. p, what a
    search or the exact solve takes), the gradient comes from `_sample_sum_grad`'s loop; when
    the robot, actuators or constraints vary too, from reverse mode through
    `sample_terms` (the samples vectorised, as `evaluate` computes them).
    NOTE: autodiff through the loop itself made XLA's CPU backend recompute each
    sample's dynamics once per output: 10-20x slower (benchmarks/NOTES.md).
    """

    def live(t):
        return not all(
            isinstance(x, jax.custom_derivatives.SymbolicZero) for x in jax.tree.leaves(t)
        )

    argnums = tuple(k for k, t in enumerate(tangents) if live(t))

    def total(*args):
        _, (joule, viscous, pen) = sample_terms(*args, n_samples, joule_on_motor)
        w = jnp.asarray(lobatto_nodes(n_samples)[1])
        return jnp.sum(w * (joule + viscous + K_PENALTY * pen))

    if not argnums:
        return _sample_sum(*primals, n_samples, joule_on_motor), jnp.zeros_like(primals[2])
    if set(argnums) <= {0, 1, 2}:
        val, grads = _sample_sum_grad(*primals, n_samples, joule_on_motor)
        grads = [grads[k] for k in argnums]
    else:
        val, grads = jax.value_and_grad(total, argnums=argnums)(*primals)
    tan = 0.0
    for g, k in zip(grads, argnums, strict=True):
        for gl, tl in zip(jax.tree.leaves(g), jax.tree.leaves(tangents[k]), strict=True):
            if not isinstance(tl, jax.custom_derivatives.SymbolicZero):
                tan = tan + jnp.sum(gl * tl)
    return val, tan


_sample_sum.defjvp(_sample_sum_jvp, symbolic_zeros=True)


def _penalized(robot, act, cons, p, speed, n_samples, joule_on_motor=False, electrical=False,
               no_regen=False):  # fmt: skip
    """C_E alone, the search objective: equal to `_evaluate(...).penalized` to rounding."""
    cons = with_drives(cons, act.drives)  # the drives' limits: rows after the SSP rows
    step, T_raw, p_finite = prepare(robot, p, speed)
    T = step.period
    if no_regen:  # the supply's energy without regeneration (vectorised samples)
        (q, dq, _, _, wr), (_, _, pen) = sample_terms(step.a, step.b, 1.0 / T, robot, act,
                                                      cons, n_samples, True)  # fmt: skip
        w = jnp.asarray(lobatto_nodes(n_samples)[1])
        C = no_regen_criterion(robot, act, step, n_samples, (q, dq, wr.torque))
        C = C + T * jnp.sum(w * K_PENALTY * pen) / step.step_length
        return finish(C, gait_penalties(robot, cons, step, T_raw)[2], p_finite)
    integral = _sample_sum(step.a, step.b, 1.0 / T, robot, act, cons, n_samples, joule_on_motor)
    # the integral holds the penalties' samples too: C here is C_E before `finish`
    C = per_metre(step, act, integral, 0.0, electrical, robot).criterion
    _, _, gait_pen, _ = gait_penalties(robot, cons, step, T_raw)
    return finish(C, gait_pen, p_finite)


_STATIC = ("n_samples", "joule_on_motor", "electrical", "no_regen")
_penalized_jit = jax.jit(_penalized, static_argnames=_STATIC)
# a concrete gait (its traced programs kept on disk, jaxgait/_runtime/trace_cache.py)
_penalized_one = one_gait_program(_penalized, name="penalized", static_argnames=_STATIC)
# inside a caller's jit or grad (not batched): one gait, inlined
_penalized_inline = array_jit(_penalized, static_argnames=_STATIC)


def penalized(robot, actuators, p, speed, n_samples=DEFAULT_SAMPLES, constraints="physical"):
    """C_E alone (no traces, no dense resampling): the objective a search minimises.

    Equal to `evaluate(...).penalized` to rounding, several times faster (a separate
    code path for the samples, benchmarks/NOTES.md). One gait; vmap for batches."""
    check_inputs(robot, actuators, p, speed, n_samples)
    cons = constraint_set(constraints)
    fn = one_gait_or_batch(
        _penalized_one, _penalized_inline, _penalized_jit, robot, actuators, cons, p, speed
    )
    return fn(robot, actuators, cons, p, speed, n_samples=int(n_samples))


class Objective:
    """C_E as `f(p, robot, actuators, constraints, speed)`: p (16,) first, as
    `jg.nelder_mead(f, x0, *args)` and `jax.grad` take it; one gait (vmap for batches);
    `constraints` a `Constraints` (its margin tightens the penalty). Made by `objective`,
    which returns the same object for the same configuration (so a jitted search that
    hashes f compiles once). Hashable and comparable by its configuration."""

    def __init__(self, n_samples: int, joule_on_motor: bool, electrical: bool,
                 no_regen: bool = False):  # fmt: skip
        self.n_samples, self.joule_on_motor, self.electrical = n_samples, joule_on_motor, electrical
        self.no_regen = no_regen

    def __call__(self, p, robot, actuators, constraints: Constraints, speed):
        return _penalized(robot, actuators, constraints, p, speed, self.n_samples,
                          self.joule_on_motor, self.electrical, self.no_regen)  # fmt: skip

    def _key(self):  # (as before NO_REGEN, which is appended)
        return (self.n_samples, self.joule_on_motor, self.electrical) + (True,) * self.no_regen

    def _trace_key(self):  # what identifies it in a kept trace (jaxgait/_runtime/trace_cache.py)
        return repr(self._key())

    def batched(self, p, robot, actuators, constraints: Constraints, speed):
        """f over a batch of B gaits in one compiled call: p (B, 16) and every other
        argument batched along a leading axis of size B (`jax.vmap` of f, jitted). Up to
        `SMALL_BATCH` gaits it runs the array form (quick to compile, slower per gait),
        beyond it the scalar form (jaxgait/_runtime/jit.py). Its traced program is kept beside the
        compilation cache (jaxgait/_runtime/trace_cache.py), so a later process that evaluates the
        same shapes skips tracing it."""
        small = jnp.shape(p)[0] <= SMALL_BATCH
        fn = _batched_small if small else _batched_large
        return fn(self, p, robot, actuators, constraints, speed)

    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, Objective) and self._key() == other._key()

    def __repr__(self):
        name = NO_REGEN if self.no_regen else next(k for k, v in CRITERIA.items()
                                                   if v == self._key()[1:])  # fmt: skip
        return f"jaxgait.objective(n_samples={self.n_samples}, criterion={name!r})"


def _batch(f, p, robot, actuators, constraints, speed):
    return jax.vmap(f)(p, robot, actuators, constraints, speed)


_batched_small, _batched_large = batch_programs(_batch, name="objective_batch", filter=True)


@functools.cache
def _objective(n_samples, joule_on_motor, electrical, no_regen=False):
    return Objective(n_samples, joule_on_motor, electrical, no_regen)


def objective(n_samples: int = DEFAULT_SAMPLES, criterion: str = "C") -> Objective:
    """The search objective C_E as a function `f(p, robot, actuators, constraints, speed)`
    (the fast sample loop of `penalized`; `jax.grad`/`jax.jacfwd` of it work).

    The same function object for the same configuration. n_samples: odd >= 5;
    criterion: the criterion's name, as in `evaluate` (`jg.CRITERIA`)."""
    if not isinstance(n_samples, int) or isinstance(n_samples, bool):
        raise ValueError(f"n_samples must be an odd integer >= 5, got {n_samples!r}")
    lobatto_nodes(n_samples)  # ValueError naming n_samples when it is not odd >= 5
    return _objective(n_samples, *criterion_flags(criterion), criterion == NO_REGEN)
