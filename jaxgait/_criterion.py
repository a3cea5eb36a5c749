"""Energy criterion, constraints and the penalised criterion of one step (MODEL.md 7, 7b):
`evaluate` (everything, samples vectorised), `evaluate_many` and `check_feasible`.

C(p) = (1/L) int_0^T sum_j [kJ_j Gamma_j^2 + Cs_j |dtheta_j| + Fv_j dtheta_j^2] dt  [J/m]

Quadrature (docs/gait.md): the Coulomb term is integrated *exactly* as Cs_j times the
total variation of theta_j (theta is piecewise cubic, so its extrema are roots of a
quadratic); the viscous term is a polynomial, integrated exactly by the composite
Gauss-Lobatto rule; the Joule term is smooth on each half-step, where the Lobatto rule
converges spectrally. Constraints (the table of `_constraints.py`) are sampled on the
same nodes, and `feasible` is judged again on a check grid: uniform and 8x denser, plus
points refined towards both ends of the step (`END_POINTS`), with the end conditions.
The search objective C_E alone has its own, faster code path (`_objective.py`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._constraints import constraint_set, violation
from ._dynamics import joint_matrix
from ._gait import N_PARAMS, joint_total_variation, lobatto_nodes, sample
from ._kinematics import point_table, psi_matrix
from ._objective import (  # noqa: F401  (re-exported: the modules that import them here)
    _coefficient_rows,
    _integrand,
    _penalized,
    _penalized_jit,
    _sample_sum,
    _sample_sum_grad,
    penalized,
)
from ._robot import Actuators, Robot
from ._terms import (
    DEFAULT_SAMPLES,
    K_PENALTY,
    T_MIN,
    check_inputs,
    finish,
    gait_penalties,
    prepare,
    sample_terms,
    traces,
)

_prepare, _sample_terms = prepare, sample_terms  # the names other modules import
# The check grid's points refined towards both ends of the step: t/T = 10^-k, 1 - 10^-k.
END_POINTS = np.array([10.0**-k for k in range(2, 7)] + [1.0 - 10.0**-k for k in range(2, 7)])
REACH_SCALE = 0.002  # m: the unit of an out-of-reach hip in `max_violation`
ANGLE_SCALE = 0.1  # rad: the unit of an angle beyond the exact sin/cos range


class Evaluation(NamedTuple):
    """Everything `evaluate` computes for one gait (units: SI; see MODEL.md 7).

    criterion C [J/m]; penalized C_E [J/m]; cost_of_transport C / (M g); feasible (every
    enforced constraint >= -1e-9 on the check grid, the impact and end conditions, the
    hip in reach); max_violation: the largest violation, in each constraint's scale
    (`jaxgait._constraints.ROWS`: 1 = 100 N, 1 cm of ZMP, 2 mm of height, 1 cm/s, ...;
    an out-of-reach hip in units of 2 mm, a period below 0.01 s relative to 0.01 s),
    0 exactly when feasible; t (N,) [s] from 0 to T inclusive; q, dq, ddq (N, 7);
    torque (N, 6) [N m]; force (N, 3) = [Fx, Fz, My] at O0; zmp (N,) [m]; psi (N, 11)
    the SSP constraint traces (SSP_CONSTRAINTS order; `active` says which the set
    enforces); psi_min (11,) on the search samples, psi_min_dense (11,) with the 8x
    denser uniform grid (traces psi_dense), psi_min_ends (11,) on `END_POINTS`;
    impact_psi (5,) (IMPACT_CONSTRAINTS); end_psi (4,) (END_CONSTRAINTS) [m/s];
    impulse (3,) [N s, N s, N m s]; impact_loss_per_m [J/m] (the kinetic energy lost at
    landing over L); out_of_reach [m]; reach_slack (2,) [m] of the support and swing
    legs at t = 0 (signed, smooth); step_length [m]; period [s]; energy terms per
    metre: joule, coulomb, viscous [J/m].
    """

    criterion: Array
    penalized: Array
    cost_of_transport: Array
    feasible: Array
    max_violation: Array
    t: Array
    q: Array
    dq: Array
    ddq: Array
    torque: Array
    force: Array
    zmp: Array
    psi: Array
    active: Array
    psi_min: Array
    psi_min_dense: Array
    psi_min_ends: Array
    psi_dense: Array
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


def _judge(cons, step, T_raw, p_finite, ang, psi_min, imp_psi, end_psi):
    """(feasible, max_violation) from the SSP traces' minima over a check grid (11,),
    the impact (5,) and end (4,) conditions and the gait's own limits."""
    viol = jnp.concatenate([
        violation("ssp", psi_min, cons.active),
        violation("impact", imp_psi, cons.mask("impact")),
        violation("end", end_psi, cons.mask("end")),
        jnp.stack([step.out_of_reach / REACH_SCALE, jnp.maximum(T_MIN - T_raw, 0.0) / T_MIN,
                   ang / ANGLE_SCALE]),
    ])  # fmt: skip
    ok_gait = (step.out_of_reach == 0) & (T_raw >= T_MIN) & (ang == 0) & p_finite
    feasible = jnp.all(viol == 0) & ok_gait
    worst = jnp.max(viol)
    worst = jnp.where(jnp.isnan(worst) | ~p_finite, jnp.inf, worst)
    return feasible, jnp.where(feasible, 0.0, worst)


def _grid_traces(robot, cons, step, s):
    """The SSP traces (len(s), 11) at normalised times s."""
    q, dq, ddq = sample(step, s)
    psi, _ = traces(robot, cons, point_table(robot), psi_matrix(robot), q, dq, ddq, s)
    return psi


def _evaluate(robot, act, cons, p, speed, n_samples, dense, joule_on_motor, electrical):
    step, T_raw, p_finite = prepare(robot, p, speed)
    T, L = step.period, step.step_length
    S7 = joint_matrix()[:, :7]

    s_np, w_np = lobatto_nodes(n_samples)
    s, w = jnp.asarray(s_np), jnp.asarray(w_np)
    (q, dq, ddq, psi, wrench), (joule_i, viscous_i, pen) = sample_terms(
        step.a, step.b, 1.0 / T, robot, act, cons, n_samples, joule_on_motor
    )
    joule = T * jnp.sum(w * joule_i) / L
    viscous = T * jnp.sum(w * viscous_i) / L
    coulomb = jnp.sum(act.coulomb * joint_total_variation(step, S7)) / L
    impact_loss = step.impact_loss / L
    C = joule + coulomb + viscous + (impact_loss if electrical else 0.0)

    # penalties (MODEL.md 7): SSP integral, impact and end conditions, reach, T, angles
    ssp_pen = T * jnp.sum(w * pen) / L
    imp_psi, end_psi, gait_pen, ang = gait_penalties(robot, cons, step, T_raw)
    CE = finish(C, K_PENALTY * ssp_pen + gait_pen, p_finite)

    psi_min = jnp.min(psi, axis=0)
    if dense:
        n_u = 8 * (n_samples - 1) + 1
        sd = jnp.concatenate([jnp.linspace(0.0, 1.0, n_u), jnp.asarray(END_POINTS)])
        psi_all = _grid_traces(robot, cons, step, sd)
        psi_d = psi_all[:n_u]
        psi_min_dense = jnp.minimum(jnp.min(psi_d, axis=0), psi_min)
        psi_min_ends = jnp.min(psi_all[n_u:], axis=0)
    else:
        psi_d, psi_min_dense, psi_min_ends = psi, psi_min, psi_min
    psi_check = jnp.minimum(psi_min_dense, psi_min_ends)
    feasible, worst = _judge(cons, step, T_raw, p_finite, ang, psi_check, imp_psi, end_psi)

    return Evaluation(
        criterion=C,
        penalized=CE,
        cost_of_transport=C / (robot.total_mass * robot.gravity),
        feasible=feasible,
        max_violation=worst,
        t=s * T,
        q=q,
        dq=dq,
        ddq=ddq,
        torque=wrench.torque,
        force=wrench.force,
        zmp=wrench.zmp,
        psi=psi,
        active=cons.active,
        psi_min=psi_min,
        psi_min_dense=psi_min_dense,
        psi_min_ends=psi_min_ends,
        psi_dense=psi_d,
        impact_psi=imp_psi,
        end_psi=end_psi,
        impulse=step.impulse,
        impact_loss_per_m=impact_loss,
        out_of_reach=step.out_of_reach,
        reach_slack=step.reach_slack,
        step_length=L,
        period=T,
        joule=joule,
        coulomb=coulomb,
        viscous=viscous,
    )


_STATIC = ("n_samples", "dense", "joule_on_motor", "electrical")
_evaluate_jit = jax.jit(_evaluate, static_argnames=_STATIC)
_check_inputs = check_inputs


def evaluate(
    robot: Robot,
    actuators: Actuators,
    p: Float[Array, "16"],
    speed,
    n_samples: int = DEFAULT_SAMPLES,
    constraints="physical",
    *,
    dense: bool = True,
    joule_on_motor: bool = False,
    electrical: bool = False,
) -> Evaluation:
    """Evaluate one gait: criterion, penalised criterion, constraints, trajectory, wrench.

    robot, actuators: one of each (vmap for batches); p: the 16 gait parameters of
    MODEL.md 6; speed [m/s] > 0; n_samples: odd number of quadrature nodes (composite
    Gauss-Lobatto, 0 and T included); constraints: "paper", "physical" or a
    `Constraints`. `dense=False` skips the check grid behind `feasible` (cheaper:
    `feasible` then reads the samples, and `psi_min_dense`, `psi_min_ends` equal
    `psi_min`). `joule_on_motor` charges Joule losses on the motor torque
    Gamma + Fv dtheta + Cs sign(dtheta) instead of Gamma; `electrical` adds the impact's
    kinetic-energy loss per metre to C (MODEL.md 7b).

    Non-finite p or speed: a ValueError when they are concrete; under jit/vmap, where
    values cannot be inspected, C_E = +inf (worst for searches).
    """
    check_inputs(robot, actuators, p, speed, n_samples)
    cons = constraint_set(constraints)
    return _evaluate_jit(
        robot, actuators, cons, p, speed,
        n_samples=int(n_samples), dense=dense, joule_on_motor=joule_on_motor,
        electrical=electrical,
    )  # fmt: skip


def evaluate_many(
    robot,
    actuators,
    p,
    speed,
    n_samples=DEFAULT_SAMPLES,
    constraints="physical",
    *,
    dense: bool = True,
    joule_on_motor: bool = False,
    electrical: bool = False,
):
    """`evaluate` over broadcast batches, NumPy style, in one jitted call.

    The leading (batch) shapes of robot (its leaves' shape), actuators (leaves' shape
    minus the trailing 6), p (minus the trailing 16), speed and constraints broadcast
    together; every output field gets that batch shape in front. For example robots
    stacked as (2, 1, 1), actuators as (1, 2, 1), p as (13, 16) and speeds (13,) give
    results of shape (2, 2, 13). The same is available through nested `jax.vmap`.
    """
    cons = constraint_set(constraints) if isinstance(constraints, str) else constraints
    if not isinstance(robot, Robot) or not isinstance(actuators, Actuators):
        raise ValueError("evaluate_many needs a jaxgait.Robot and a jaxgait.Actuators")
    p = jnp.asarray(p, dtype=float)
    speed = jnp.asarray(speed, dtype=float)
    if p.ndim == 0 or p.shape[-1] != N_PARAMS:
        raise ValueError(f"p must have shape (..., {N_PARAMS}), got {p.shape}")
    check_inputs(robot, actuators, p, speed, n_samples)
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
    a = jax.tree.map(lambda x: flat(x, (6,)), actuators)
    c = jax.tree.map(flat, cons)
    out = _evaluate_many_jit(r, a, c, flat(p, (N_PARAMS,)), flat(speed), int(n_samples), dense,
                             joule_on_motor, electrical)  # fmt: skip
    return jax.tree.map(lambda x: x.reshape(batch + x.shape[1:]), out)


@functools.partial(jax.jit, static_argnums=(5, 6, 7, 8))
def _evaluate_many_jit(r, a, c, p, v, n_samples, dense, joule_on_motor, electrical):
    fn = lambda r, a, c, p, v: _evaluate(r, a, c, p, v, n_samples, dense, joule_on_motor,
                                         electrical)  # fmt: skip
    return jax.vmap(fn)(r, a, c, p, v)


def _check_feasible(robot, cons, p, speed, n_uniform):
    step, T_raw, p_finite = prepare(robot, p, speed)
    s = jnp.concatenate([jnp.linspace(0.0, 1.0, n_uniform), jnp.asarray(END_POINTS)])
    psi_min = jnp.min(_grid_traces(robot, cons, step, s), axis=0)
    imp_psi, end_psi, _, ang = gait_penalties(robot, cons, step, T_raw)
    return _judge(cons, step, T_raw, p_finite, ang, psi_min, imp_psi, end_psi)


_check_feasible_jit = jax.jit(_check_feasible, static_argnames=("n_uniform",))


def check_feasible(robot, actuators, p, speed, constraints="physical", n_uniform: int = 2001):
    """(feasible, max_violation) of one gait judged on its own grid: `n_uniform` uniform
    samples of the step (0 and T included) plus `END_POINTS` (t/T = 10^-k, 1 - 10^-k,
    k = 2..6), with the impact and end conditions and the reach — the same rules, and
    the same units of max_violation, as `evaluate`'s `feasible` on its 8x grid; the two
    must agree (tests/test_feasibility.py). `actuators` does not enter (it is taken so
    that the call reads like `evaluate`'s). One gait; jit- and vmap-able."""
    check_inputs(robot, actuators, p, speed, DEFAULT_SAMPLES)
    if isinstance(n_uniform, bool) or not isinstance(n_uniform, int | np.integer) or n_uniform < 2:
        raise ValueError(f"n_uniform must be an integer >= 2, got {n_uniform!r}")
    return _check_feasible_jit(robot, constraint_set(constraints), p, speed,
                               n_uniform=int(n_uniform))  # fmt: skip
