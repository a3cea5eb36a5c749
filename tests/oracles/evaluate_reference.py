"""`jg.evaluate` in its readable form: every sample, and every point of the check grid,
vectorised; the scalars summed from the stacked traces.

Unlike the other oracles this one is built from jaxgait's own per-sample pieces
(`prepare`, `sample_terms`, `traces`, `gait_penalties`, `judge`): it pins the loop kernels
that `jg.evaluate` and `jg.penalized` take their scalars from (jaxgait/_gait/sample_sums.py,
jaxgait/_gait/feasibility.py, jaxgait/_gait/search_objective.py) and their assembly, to
rounding; the physics itself is pinned by `numpy_criterion` (tests/test_numpy_reference.py).
docs/model.md §7 and 7b define what is computed; the quadrature is docs/gait.md's.

`evaluate(robot, act, cons, p, speed, n_samples, dense, joule_on_motor, electrical)`
returns the full `jaxgait._gait.evaluation.Evaluation` (every trace); `_evaluate` is the same
function (the name tests import).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxgait._gait.constraints import violation
from jaxgait._gait.evaluation import Evaluation
from jaxgait._gait.feasibility import END_POINTS, dense_size, grid_traces, judge
from jaxgait._gait.step import joint_total_variation, lobatto_nodes
from jaxgait._gait.terms import K_PENALTY, finish, gait_penalties, prepare, sample_terms
from jaxgait._model.dynamics import joint_matrix
from jaxgait._model.friction import extra_power


def evaluate(robot, act, cons, p, speed, n_samples, dense, joule_on_motor, electrical):
    step, T_raw, p_finite = prepare(robot, p, speed)
    T, L = step.period, step.step_length
    S7 = joint_matrix()[:, :7]

    s_np, w_np = lobatto_nodes(n_samples)
    s, w = jnp.asarray(s_np), jnp.asarray(w_np)
    (q, dq, ddq, psi, wrench), (joule_i, viscous_i, pen) = sample_terms(
        step.a, step.b, 1.0 / T, robot, act, cons, n_samples, joule_on_motor
    )
    # C = (1/L) [int (Joule + viscous) dt + sum_j Cs_j TV(theta_j)] (+ impact loss / L)
    joule = T * jnp.sum(w * joule_i) / L
    viscous = T * jnp.sum(w * viscous_i) / L
    coulomb = jnp.sum(act.coulomb * joint_total_variation(step, S7)) / L
    impact_loss = step.impact_loss / L
    C = joule + coulomb + viscous + (impact_loss if electrical else 0.0)
    # the transmission's extra friction (its part of viscous_i), from the wrench and rates
    transmission = jnp.zeros_like(C)
    if act.friction is not None:
        rates = dq @ S7.T  # (n, 6)
        extra = jax.vmap(lambda g, d: extra_power(act.friction, g, d))(wrench.torque, rates)
        transmission = T * jnp.sum(w * jnp.sum(extra, axis=-1)) / L
        viscous = viscous - transmission

    # penalties: the SSP integral, impact and end conditions, reach, T, angle range
    ssp_pen = T * jnp.sum(w * pen) / L
    imp_psi, end_psi, gait_pen, ang = gait_penalties(robot, cons, step, T_raw)
    CE = finish(C, K_PENALTY * ssp_pen + gait_pen, p_finite)

    psi_min = jnp.min(psi, axis=0)
    if dense:
        n_u = dense_size(n_samples)
        sd = jnp.concatenate([jnp.linspace(0.0, 1.0, n_u), jnp.asarray(END_POINTS)])
        psi_all = grid_traces(robot, cons, step, sd)
        psi_d = psi_all[:n_u]
        psi_min_dense = jnp.minimum(jnp.min(psi_d, axis=0), psi_min)
        psi_min_ends = jnp.min(psi_all[n_u:], axis=0)
    else:
        psi_d, psi_min_dense, psi_min_ends = psi, psi_min, psi_min
    psi_check = jnp.minimum(psi_min_dense, psi_min_ends)
    ssp_worst = jnp.max(violation("ssp", psi_check, cons.active))
    feasible, worst = judge(cons, step, T_raw, p_finite, ang, ssp_worst, imp_psi, end_psi)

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
        transmission=transmission,
    )


_evaluate = evaluate
evaluate_jit = jax.jit(
    evaluate, static_argnames=("n_samples", "dense", "joule_on_motor", "electrical")
)
