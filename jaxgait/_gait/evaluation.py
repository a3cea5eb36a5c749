"""`evaluate` and `evaluate_many`: one step's criterion, penalised criterion, feasibility
and (on request) traces (docs/model.md §7, 7b).

C(p) = (1/L) int_0^T sum_j [kJ_j Gamma_j^2 + Cs_j |dtheta_j| + Fv_j dtheta_j^2] dt  [J/m]

Quadrature (docs/gait.md): the Coulomb term is integrated *exactly* as Cs_j times the
total variation of theta_j (theta is piecewise cubic, so its extrema are roots of a
quadratic); the viscous term is a polynomial, integrated exactly by the composite
Gauss-Lobatto rule; the Joule term is smooth on each half-step, where the Lobatto rule
converges spectrally. Constraints (the table of `_gait/constraints.py`) are sampled on the
same nodes, and `feasible` is judged again on a check grid: uniform and 8x denser, plus
points refined towards both ends of the step (`END_POINTS`), with the end conditions.

The scalar results come from loops over the nodes and the check grid, one fused kernel
per point (`_gait/sample_sums.py`, `_gait/feasibility.py`), as the search objective's
(`_gait/search_objective.py`); the traces, when asked for, from the vectorised samples
(`_terms.traces`). Under jit, what a caller does not use is not computed. The readable,
all-vectorised form that these must equal to rounding is the test oracle
tests/oracles/evaluate_reference.py.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._model.robot import Actuators, Robot
from .._model.ssp_kernel import sample_table
from .._runtime.jit import (
    SMALL_BATCH,
    array_jit,
    batch_programs,
    one_gait_or_batch,
    one_gait_program,
)
from .constraints import constraint_set, with_drives
from .feasibility import dense_size, grid_min, grid_worst, judge
from .sample_sums import sample_sums
from .step import N_PARAMS, lobatto_nodes, sample_coefficients
from .terms import (
    DEFAULT_SAMPLES,
    NO_REGEN,
    check_inputs,
    criterion_flags,
    finish,
    gait_penalties,
    joint_rates,
    no_regen_criterion,
    per_metre,
    prepare,
    sample_terms,
    transmission_terms,
)
from .terms import traces as _sample_traces


class Evaluation(NamedTuple):
    """Everything `evaluate` computes for one gait (SI units; docs/model.md §7).

    N = n_samples (the quadrature nodes, 0 and T included); N_d = 8 (N - 1) + 1 (the
    uniform check grid). Scalars, always computed (`evaluate`'s sample loops):

    - ``criterion``: C = joule + coulomb + viscous + transmission (+ impact_loss_per_m for
      the criteria "C_imp" and "supply", `jg.CRITERIA`) [J/m].
    - ``penalized``: C_E = C + the penalties (docs/model.md §7) [J/m]; never NaN, +inf for
      non-finite input under jit.
    - ``cost_of_transport``: C / (M g) [dimensionless].
    - ``feasible``: every enforced constraint >= -1e-9 (in its SI unit) on the check grid
      (the N nodes, the N_d uniform points and `END_POINTS`), the impact and end
      conditions hold, both hips in reach, period >= 0.01 s, angles in the exact sin/cos
      range [bool].
    - ``max_violation``: the largest violation, in each constraint's scale
      (`jaxgait._gait.constraints.ROWS`: 1 = 100 N, 1 cm of ZMP, 2 mm of height, 1 cm/s, ...;
      an out-of-reach hip in units of 2 mm, a period below 0.01 s relative to 0.01 s, an
      angle beyond the range in units of 0.1 rad); 0 exactly when feasible
      [dimensionless]. Neither ``feasible`` nor ``max_violation`` carries a derivative
      (their check loop is cut from the tangents; differentiate ``psi_min*``).
    - ``active``: (K,) which SSP constraints (`jg.SSP_CONSTRAINTS` order, then the rows
      of the linear drives' limits, `jg.sample_constraints(actuators)`; K = 13 without
      drives) the set enforces [bool].
    - ``psi_min``: (K,) each SSP constraint's minimum over the N nodes [its SI unit:
      N, m, rad].
    - ``psi_min_dense``: (K,) its minimum over the nodes and the N_d uniform points
      (``psi_min`` when ``dense=False``) [SI].
    - ``psi_min_ends``: (K,) its minimum over `END_POINTS` (``psi_min`` when
      ``dense=False``) [SI].
    - ``impact_psi``: (5,) the impact conditions (`jg.IMPACT_CONSTRAINTS`) [N s, N m s].
    - ``end_psi``: (6,) the end rows (`jg.END_CONSTRAINTS`): the four end conditions
      [m/s] and the prescribed step length's band [m] (off unless
      `Constraints.step_length` > 0).
    - ``impulse``: (3,) the landing impulse [Ix N s, Iz N s, My N m s about the landing
      sole point].
    - ``impact_loss_per_m``: the kinetic energy lost at landing over L [J/m].
    - ``out_of_reach``: how far the hip is beyond the legs' reach, summed over both legs
      [m] (0 when both reach).
    - ``reach_slack``: (2,) the support and swing legs' reach slack at t = 0 (signed,
      smooth, > 0 inside the reach) [m].
    - ``step_length``: L = speed x T [m].
    - ``period``: T (clamped at 0.01 s) [s].
    - ``joule``, ``coulomb``, ``viscous``: the energy terms per metre [J/m];
      ``transmission``: the transmission's extra friction (`Actuators.friction`: load-
      dependent, Stribeck; docs/friction.md) per metre, 0 without it [J/m].

    Traces, computed when ``traces=True`` (the default; ``None`` otherwise):

    - ``t``: (N,) the node times, 0 to T inclusive [s].
    - ``q``, ``dq``, ``ddq``: (N, 7) the 7 angles and their time derivatives
      [rad, rad/s, rad/s^2]; q[:, 0] = 0 (the support foot is flat).
    - ``torque``: (N, 6) the joint torques Gamma [N m].
    - ``force``: (N, 3) the ground wrench [Fx N, Fz N, My N m about O0].
    - ``zmp``: (N,) the ZMP's x from O0 [m].
    - ``psi``: (N, K) the SSP constraint traces (`jg.SSP_CONSTRAINTS` order, then the
      drives' rows: a drive's stroke [m], force [N], moment arm [m] margins) [SI].
    - ``psi_dense``: (N_d, K) the traces on the uniform check grid (``psi`` when
      ``dense=False``) [SI].
    """

    criterion: Array
    penalized: Array
    cost_of_transport: Array
    feasible: Array
    max_violation: Array
    t: Array | None
    q: Array | None
    dq: Array | None
    ddq: Array | None
    torque: Array | None
    force: Array | None
    zmp: Array | None
    psi: Array | None
    active: Array
    psi_min: Array
    psi_min_dense: Array
    psi_min_ends: Array
    psi_dense: Array | None
    impact_psi: Array
    end_psi: Array
    impulse: Array
    impact_loss_per_m: Array
    out_of_reach: Array
    reach_slack: Array
    step_length: Array
    period: Array
    joule: Array
    coulomb: Array
    viscous: Array
    transmission: Array


TRACE_FIELDS = ("t", "q", "dq", "ddq", "torque", "force", "zmp", "psi", "psi_dense")

_check_inputs = check_inputs


def _no_tangent(tree):
    """`tree` with jax.lax.stop_gradient on its array leaves (others kept as they are)."""
    return jax.tree.map(lambda x: jax.lax.stop_gradient(x) if eqx.is_array(x) else x, tree)


def _evaluate(robot, act, cons, p, speed, n_samples, dense, joule_on_motor, electrical,
              traces=True, no_regen=False):  # fmt: skip
    """One gait's `Evaluation` (traced: the inputs are not checked; `evaluate` checks)."""
    cons = with_drives(cons, act.drives)  # the drives' limits: rows after the SSP rows
    step, T_raw, p_finite = prepare(robot, p, speed)
    T, L = step.period, step.step_length
    inv_T = 1.0 / T
    J, V, E = sample_sums(step.a, step.b, inv_T, robot, act, cons, n_samples,
                          joule_on_motor)  # fmt: skip
    terms = per_metre(step, act, J, V, electrical, robot)
    C, coulomb = terms.criterion, terms.coulomb
    transmission = (_transmission(step, inv_T, robot, act, cons, n_samples)
                    if act.friction is not None else jnp.zeros_like(C))  # fmt: skip
    extra = terms.impact_loss if electrical else 0.0
    # penalties (docs/model.md §7): SSP integral, impact and end conditions, reach, T, angles
    imp_psi, end_psi, gait_pen, ang = gait_penalties(robot, cons, step, T_raw)
    CE = finish(T * E / L + coulomb + extra, gait_pen, p_finite)
    if no_regen:  # the supply's energy without regeneration: its own integrand, in C and C_E
        C_nr = no_regen_criterion(robot, act, step, n_samples)
        CE, C = finish(C_nr + T * (E - J - V) / L, gait_pen, p_finite), C_nr
    judged = _verdict(robot, cons, step, inv_T, T_raw, p_finite, n_samples, dense, ang,
                     imp_psi, end_psi)  # fmt: skip
    sampled = _traces(robot, cons, step, inv_T, n_samples, dense) if traces else _NO_TRACES
    return Evaluation(
        criterion=C,
        penalized=CE,
        cost_of_transport=C / (robot.total_mass * robot.gravity),
        **judged,
        **sampled,
        active=cons.active,
        impact_psi=imp_psi,
        end_psi=end_psi,
        impulse=step.impulse,
        impact_loss_per_m=terms.impact_loss,
        out_of_reach=step.out_of_reach,
        reach_slack=step.reach_slack,
        step_length=L,
        period=T,
        joule=terms.joule,
        coulomb=coulomb,
        viscous=terms.viscous - transmission,
        transmission=transmission,
    )


def _transmission(step, inv_T, robot, act, cons, n_samples):
    """The transmission's extra friction per metre [J/m] (`Actuators.friction`: its part
    of the rate integrand's sum), from the vectorised samples."""
    (_, dq, _, _, wrench), _ = sample_terms(step.a, step.b, inv_T, robot, act, cons,
                                            n_samples, False)  # fmt: skip
    power = transmission_terms(act.friction, list(wrench.torque.T), joint_rates(dq))
    w = jnp.asarray(lobatto_nodes(n_samples)[1])
    return step.period * jnp.sum(w * power) / step.step_length


def _verdict(robot, cons, step, inv_T, T_raw, p_finite, n_samples, dense, ang, imp_psi, end_psi):
    """`evaluate`'s verdict on its check grid (the nodes; with `dense` also the uniform
    grid 8x denser and `END_POINTS`) and each SSP row's minima over the grid's parts:
    the fields feasible, max_violation, psi_min, psi_min_dense, psi_min_ends."""
    n_u = dense_size(n_samples)
    grid = (("nodes", n_samples), ("uniform", n_u), ("ends",)) if dense else (("nodes", n_samples),)
    # feasible and max_violation carry no derivative (a flag and a max of minima): their
    # loop's inputs are cut from the tangents, so a derivative program never traces it
    ssp_worst = grid_worst(*_no_tangent((step.a, step.b, inv_T, robot, cons)), grid)
    feasible, worst = judge(cons, step, T_raw, p_finite, ang, ssp_worst, imp_psi, end_psi)
    if dense:
        psi_min, uniform, psi_min_ends = grid_min(step.a, step.b, inv_T, robot, cons, grid)
        psi_min_dense = jnp.minimum(uniform, psi_min)
    else:
        (psi_min,) = grid_min(step.a, step.b, inv_T, robot, cons, grid)
        psi_min_dense, psi_min_ends = psi_min, psi_min
    return dict(feasible=feasible, max_violation=worst, psi_min=psi_min,
                psi_min_dense=psi_min_dense, psi_min_ends=psi_min_ends)  # fmt: skip


_NO_TRACES = dict.fromkeys(TRACE_FIELDS)


def _traces(robot, cons, step, inv_T, n_samples, dense):
    """The trace fields of `Evaluation` (`TRACE_FIELDS`): the nodes and, with `dense`, the
    uniform check grid, in one vectorised call."""
    s = jnp.asarray(lobatto_nodes(n_samples)[0])
    grid = jnp.concatenate([s, jnp.linspace(0.0, 1.0, dense_size(n_samples))]) if dense else s
    qa, dqa, ddqa = sample_coefficients(step.a, step.b, inv_T, grid)
    psi_all, wrench = _sample_traces(robot, cons, *sample_table(robot), qa, dqa, ddqa, grid)
    n = n_samples
    q, dq, ddq, psi = qa[:n], dqa[:n], ddqa[:n], psi_all[:n]
    t, torque, force, zmp = s * step.period, wrench.torque[:n], wrench.force[:n], wrench.zmp[:n]
    psi_dense = psi_all[n:] if dense else psi
    return dict(t=t, q=q, dq=dq, ddq=ddq, torque=torque, force=force, zmp=zmp, psi=psi,
                psi_dense=psi_dense)  # fmt: skip


_STATIC = ("n_samples", "dense", "joule_on_motor", "electrical", "traces", "no_regen")
_evaluate_jit = jax.jit(_evaluate, static_argnames=_STATIC)
# a concrete gait (its traced programs kept on disk, jaxgait/_runtime/trace_cache.py)
_evaluate_one = one_gait_program(_evaluate, name="evaluate", static_argnames=_STATIC)
# inside a caller's jit or grad (not batched): one gait, inlined
_evaluate_inline = array_jit(_evaluate, static_argnames=_STATIC)


def _flag(name, x):
    if not isinstance(x, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {x!r}")
    return bool(x)


def _flags(dense, criterion, traces) -> dict:
    """The static flags of `_evaluate` from the public arguments (each checked)."""
    joule_on_motor, electrical = criterion_flags(criterion)
    flags = {"dense": _flag("dense", dense), "joule_on_motor": joule_on_motor,
             "electrical": electrical, "traces": _flag("traces", traces)}  # fmt: skip
    if criterion == NO_REGEN:  # (the programs of the other criteria keep their keys)
        flags["no_regen"] = True
    return flags


def evaluate(
    robot: Robot,
    actuators: Actuators,
    p: Float[Array, "16"],
    speed,
    n_samples: int = DEFAULT_SAMPLES,
    constraints="physical",
    *,
    dense: bool = True,
    criterion: str = "C",
    traces: bool = True,
) -> Evaluation:
    """Evaluate one gait: criterion, penalised criterion, feasibility, constraints and, by
    default, the trajectory and the wrench (`Evaluation` lists every field, with units).

    robot, actuators: one of each (vmap for batches); p: the 16 gait parameters of
    docs/model.md §6; speed [m/s] > 0; n_samples: odd number of quadrature nodes
    (composite Gauss-Lobatto, 0 and T included); constraints: "paper", "physical" or a
    `Constraints`. `dense=False` skips the check grid behind `feasible` (cheaper:
    `feasible` then reads the samples, and `psi_min_dense`, `psi_min_ends` equal
    `psi_min`). `criterion` names what `criterion` holds (`jg.CRITERIA`): "C", the
    study's losses; "C_motor", C with the Joule losses on the motor torque
    Gamma + Fv dtheta + Cs sign(dtheta) instead of Gamma; "C_imp", C plus the impact's
    kinetic-energy loss per metre (docs/model.md §7b); "supply", the supply's energy per
    metre with regeneration (both; `jg.supply_energy`). `traces=False` leaves the
    traces (t, q, dq, ddq, torque, force, zmp, psi, psi_dense) as None and computes the
    scalars only; under jit, fields the caller does not use are not computed either way.

    Non-finite p or speed: a ValueError when they are concrete; under jit/vmap, where
    values cannot be inspected, C_E = +inf (worst for searches).
    """
    check_inputs(robot, actuators, p, speed, n_samples)
    flags = _flags(dense, criterion, traces)
    cons = constraint_set(constraints)
    fn = one_gait_or_batch(
        _evaluate_one, _evaluate_inline, _evaluate_jit, robot, actuators, cons, p, speed
    )
    return fn(robot, actuators, cons, p, speed, n_samples=int(n_samples), **flags)


def evaluate_many(
    robot,
    actuators,
    p,
    speed,
    n_samples=DEFAULT_SAMPLES,
    constraints="physical",
    *,
    dense: bool = True,
    criterion: str = "C",
    traces: bool = True,
):
    """`evaluate` over broadcast batches, NumPy style, in one jitted call.

    The leading (batch) shapes of robot (its leaves' shape), actuators (leaves' shape
    minus the trailing 6), p (minus the trailing 16), speed and constraints broadcast
    together; every output field gets that batch shape in front. For example robots
    stacked as (2, 1, 1), actuators as (1, 2, 1), p as (13, 16) and speeds (13,) give
    results of shape (2, 2, 13). The same is available through nested `jax.vmap`.
    `traces=False`: the scalars only (the trace fields None), as in `evaluate`.
    """
    cons = constraint_set(constraints) if isinstance(constraints, str) else constraints
    if not isinstance(robot, Robot) or not isinstance(actuators, Actuators):
        raise ValueError("evaluate_many needs a jaxgait.Robot and a jaxgait.Actuators")
    p = jnp.asarray(p, dtype=float)
    speed = jnp.asarray(speed, dtype=float)
    if p.ndim == 0 or p.shape[-1] != N_PARAMS:
        raise ValueError(f"p must have shape (..., {N_PARAMS}), got {p.shape}")
    check_inputs(robot, actuators, p, speed, n_samples)
    flags = _flags(dense, criterion, traces)
    shapes = [jnp.shape(robot.r1), jnp.shape(actuators.joule)[:-1], p.shape[:-1], speed.shape,
              jnp.shape(cons.physical)]  # fmt: skip
    try:
        batch = np.broadcast_shapes(*shapes)
    except ValueError as e:
        raise ValueError(
            f"batch shapes do not broadcast: robot {shapes[0]}, actuators {shapes[1]}, "
            f"p {shapes[2]}, speed {shapes[3]}, constraints {shapes[4]}"
        ) from e
    size = int(np.prod(batch)) if batch else 1

    def flat(x, tail=()):
        return jnp.broadcast_to(x, batch + tail).reshape((size,) + tail)

    r = jax.tree.map(flat, robot)
    a = jax.tree_util.tree_map_with_path(lambda k, x: flat(x, _actuator_tail(k)), actuators)
    c = jax.tree.map(flat, cons)
    fn = _evaluate_many_small if size <= SMALL_BATCH else _evaluate_many_large
    out = fn(r, a, c, flat(p, (N_PARAMS,)), flat(speed), n_samples=int(n_samples), **flags)
    return jax.tree.map(lambda x: x.reshape(batch + x.shape[1:]), out)


def _actuator_tail(path) -> tuple:
    """A leaf's shape of one problem in `Actuators`, from its path: (6,) per joint, a
    linear drive's (2,) for a point, () for a coefficient or limit."""
    names = [getattr(k, "name", None) for k in path]
    if "drives" not in names:
        return (6,)
    return (2,) if names[-1] in ("base_point", "tip_point") else ()


def _evaluate_batch(r, a, c, p, v, n_samples, dense, joule_on_motor, electrical, traces,
                    no_regen=False):  # fmt: skip
    fn = lambda r, a, c, p, v: _evaluate(r, a, c, p, v, n_samples, dense, joule_on_motor,
                                         electrical, traces, no_regen)  # fmt: skip
    return jax.vmap(fn)(r, a, c, p, v)


_evaluate_many_small, _evaluate_many_large = batch_programs(
    _evaluate_batch, name="evaluate_many", static_argnames=_STATIC
)
