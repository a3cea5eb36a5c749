"""Energy criterion, constraints and the penalised criterion of one step (MODEL.md 7, 7b).

C(p) = (1/L) int_0^T sum_j [kJ_j Gamma_j^2 + Cs_j |dtheta_j| + Fv_j dtheta_j^2] dt  [J/m]

Quadrature (docs/gait.md): the Coulomb term is integrated *exactly* as Cs_j times the
total variation of theta_j (theta is piecewise cubic, so its extrema are roots of a
quadratic); the viscous term is a polynomial, integrated exactly by the composite
Gauss-Lobatto rule; the Joule term is smooth on each half-step, where the Lobatto rule
converges spectrally. Constraints are sampled on the same nodes, and `feasible` is
judged again on a uniform grid 8x denser.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ._dynamics import SSPWrench, _safe_div, joint_matrix, ssp_point
from ._fusion import materialize
from ._gait import (
    N_PARAMS,
    build_step,
    coefficient_lists,
    coulomb_total_variation,
    joint_total_variation,
    lobatto_nodes,
    sample,
    sample_coefficients,
)
from ._kinematics import point_table, psi_matrix
from ._robot import Actuators, Robot, check_single
from ._trig import ANGLE_MAX

K_PENALTY = 1e6
EXP_CLIP = 600.0  # float64; float32 (JAXGAIT_X64=0) clips at EXP_CLIP_32 and caps at BIG_32
EXP_CLIP_32 = 50.0
FEAS_TOL = -1e-9
T_MIN = 1e-2  # s: shorter periods are penalised (and clamped) to keep C_E finite
BIG = 1e300
BIG_32 = 1e37
DEFAULT_SAMPLES = 33

SSP_CONSTRAINTS = (
    "Fz",  # Psi1
    "zmp_heel",  # Psi2 = x_zmp + lp
    "zmp_toe",  # Psi3 = (Lp - lp) - x_zmp
    "support_knee",  # Psi4 = q2 - q1
    "swing_knee",  # Psi5 = q3 - q4
    "swing_heel_z",  # Psi6
    "swing_toe_z",  # Psi7
    "heel_clearance",  # Psi8  = z heel - e(s)            (physical)
    "toe_clearance",  # Psi8' = z toe - e(s)              (physical)
    "no_slip_forward",  # Psi9  = mu Fz - Fx              (physical)
    "no_slip_backward",  # Psi9' = mu Fz + Fx             (physical)
)
IMPACT_CONSTRAINTS = (
    "impact_Iz",
    "impact_no_slip_forward",  # mu Iz - Ix
    "impact_no_slip_backward",  # mu Iz + Ix
    "impact_cop_heel",  # My + lp Iz
    "impact_cop_toe",  # (Lp - lp) Iz - My
)
N_PAPER = 7
# Units in which a constraint's margin is counted (N, m, m, rad, rad, m, m, m, m, N, N)
# and the impact's (N s, N s, N s, N m s, N m s): 1 = 100 N, 1 cm of ZMP, 0.1 rad of
# knee, 2 mm of foot height, 20 N of friction margin, 1 N s, 5 cm N s.
SSP_SCALE = np.array([100.0, 0.01, 0.01, 0.1, 0.1, 0.002, 0.002, 0.002, 0.002, 20.0, 20.0])
IMPACT_SCALE = np.array([1.0, 1.0, 1.0, 0.05, 0.05])
# foot heights and clearances are identically 0 at both ends of the step
END_ZERO = np.array([False] * 5 + [True] * 4 + [False] * 2)


class Constraints(eqx.Module):
    """A constraint set as data, so one batch can mix sets (MODEL.md 7 and 7b).

    `physical` = 1 adds swing-foot clearance (envelope `clearance` (4 s (1-s))^2, m), no
    slip with friction coefficient `mu`, and a possible impact; 0 is the study's "paper"
    set. The extra traces are always computed; `physical` switches their penalties and
    their part in `feasible`. `margin` (default 0) tightens the constraints *inside the
    penalty only* by margin x SSP_SCALE / IMPACT_SCALE: an exterior penalty's minimiser
    sits slightly outside its constraints, and a search on C_E with a small margin ends
    inside them, where the dense feasibility check (always at margin 0) passes.
    """

    physical: Float[Array, "*batch"]
    clearance: Float[Array, "*batch"]
    mu: Float[Array, "*batch"]
    margin: Float[Array, "*batch"]

    def __init__(self, physical, clearance=0.02, mu=0.8, margin=0.0):
        self.physical = jnp.asarray(physical, dtype=float)
        self.clearance = jnp.asarray(clearance, dtype=float)
        self.mu = jnp.asarray(mu, dtype=float)
        self.margin = jnp.asarray(margin, dtype=float)

    def __check_init__(self):
        for n in ("physical", "clearance", "mu", "margin"):
            v = getattr(self, n)
            if isinstance(v, jax.core.Tracer):
                continue
            v = np.asarray(v)
            if not np.all(np.isfinite(v)) or not np.all(v >= 0):
                raise ValueError(f"Constraints.{n} must be finite and >= 0, got {v}")
        if not isinstance(self.physical, jax.core.Tracer):
            if not np.all(np.isin(np.asarray(self.physical), (0.0, 1.0))):
                raise ValueError(f"Constraints.physical must be 0 or 1, got {self.physical}")

    @property
    def active(self) -> Bool[Array, "11"]:
        """Mask of the SSP constraints of SSP_CONSTRAINTS that this set enforces."""
        on = self.physical > 0.5
        return jnp.concatenate([jnp.ones(N_PAPER, bool), jnp.broadcast_to(on, (4,))])


def constraint_set(
    name="physical", clearance: float = 0.02, mu: float = 0.8, margin: float = 0.0
) -> Constraints:
    """ "paper" (the study's Psi1..Psi7) or "physical" (the default: + 7b's conditions)."""
    if isinstance(name, Constraints):
        return name
    if name not in ("paper", "physical"):
        raise ValueError(f"constraints must be 'paper' or 'physical', got {name!r}")
    return Constraints(physical=float(name == "physical"), clearance=clearance, mu=mu,
                       margin=margin)  # fmt: skip


class Evaluation(NamedTuple):
    """Everything `evaluate` computes for one gait (units: SI; see MODEL.md 7).

    criterion C [J/m]; penalized C_E [J/m]; cost_of_transport C / (M g); feasible;
    t (N,) [s] from 0 to T inclusive; q, dq, ddq (N, 7); torque (N, 6) [N m];
    force (N, 3) = [Fx, Fz, My] at O0; zmp (N,) [m]; psi (N, 11) the SSP constraint
    traces (SSP_CONSTRAINTS order; `active` says which the set enforces); psi_min (11,)
    on the search samples, psi_min_dense (11,) on the 8x denser grid; impact_psi (5,)
    (IMPACT_CONSTRAINTS); impulse (3,) [N s, N s, N m s]; impact_loss_per_m [J/m] (the
    kinetic energy lost at landing over L); out_of_reach [m]; reach_slack (2,) [m] of the
    support and swing legs at t = 0 (signed, smooth); step_length [m]; period [s];
    energy terms per metre: joule, coulomb, viscous [J/m].
    """

    criterion: Array
    penalized: Array
    cost_of_transport: Array
    feasible: Array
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
    psi_dense: Array
    impact_psi: Array
    impulse: Array
    impact_loss_per_m: Array
    out_of_reach: Array
    reach_slack: Array
    step_length: Array
    period: Array
    joule: Array
    coulomb: Array
    viscous: Array


def _point(robot, cons, table, G, q, dq, ddq, s):
    """SSP constraint traces (a list of 11 scalars), torques (6) and [Fx, Fz, My] at one
    sample. NOTE: the two ZMP traces are two different quotients by Fz, not one x_zmp
    used twice: XLA does not duplicate a division into two consumers, and a shared one
    splits the sample loop into several kernels that each recompute the dynamics."""
    torque, (fx, fz, my), ((_, heel), (_, toe)) = ssp_point(robot, table, G, q, dq, ddq)
    lp, Lp = robot.heel_to_ankle, robot.foot_length
    fz_safe = jnp.where(jnp.abs(fz) > 1e-12, fz, jnp.where(fz < 0, -1e-12, 1e-12))
    env = cons.clearance * (4 * s * (1 - s)) ** 2
    psi = [
        fz,
        (my + lp * fz_safe) / fz_safe,  # x_zmp + lp
        ((Lp - lp) * fz_safe - my) / fz_safe,  # (Lp - lp) - x_zmp
        q[2] - q[1],
        q[3] - q[4],
        heel,
        toe,
        heel - env,
        toe - env,
        cons.mu * fz - fx,
        cons.mu * fz + fx,
    ]
    return psi, torque, [fx, fz, my]


def _traces(robot, cons, table, G, q, dq, ddq, s):
    """SSP constraint traces (n, 11) and the wrench at the samples (q, dq, ddq: (n, 7))."""
    psi, torque, force = jax.vmap(lambda a, b, c, t: _point(robot, cons, table, G, a, b, c, t))(
        q, dq, ddq, s
    )
    force = jnp.stack(force, axis=-1)
    wrench = SSPWrench(jnp.stack(torque, axis=-1), force, _safe_div(force[:, 2], force[:, 1]))
    return jnp.stack(psi, axis=-1), wrench


def _joint_rates(dq):
    """dtheta (6 entries of dq's shape minus its last axis): theta = S q (MODEL.md 1)."""
    d = list(dq) if isinstance(dq, list | tuple) else [dq[..., i] for i in range(7)]
    return [d[1] - d[0], d[2] - d[1], d[6] - d[2], d[6] - d[3], d[3] - d[4], d[4] - d[5]]


def _power_terms(act, torque, dq, joule_on_motor):
    """Joule and viscous integrands sum_j kJ Gamma_j^2, sum_j Fv dtheta_j^2 (unrolled over
    the joints, so that they fuse with the sample's arithmetic); torque: 6 entries."""
    dtheta = _joint_rates(dq)
    joule = viscous = 0.0
    for j in range(6):
        gamma = torque[j]
        if joule_on_motor:  # Joule losses on the motor torque Gamma_m (MODEL.md 4)
            gamma = gamma + act.viscous[j] * dtheta[j] + act.coulomb[j] * jnp.sign(dtheta[j])
        joule = joule + act.joule[j] * gamma**2
        viscous = viscous + act.viscous[j] * dtheta[j] ** 2
    return joule, viscous


def _penalty(psi):
    """exp(|psi| - psi) - 1 with the exponent clipped (never overflows)."""
    clip = EXP_CLIP if jnp.result_type(psi) == jnp.float64 else EXP_CLIP_32
    return jnp.exp(jnp.minimum(jnp.abs(psi) - psi, clip)) - 1.0


def _prepare(robot, p, speed):
    """Checked inputs, the clamped period and the step (shared by both criterion paths)."""
    check_single(robot)
    p = jnp.asarray(p, dtype=float)
    if p.shape != (N_PARAMS,):
        raise ValueError(f"p must have shape ({N_PARAMS},) (vmap for batches), got {p.shape}")
    speed = jnp.asarray(speed, dtype=float)
    if speed.shape != ():
        raise ValueError(f"speed must be a scalar (vmap for batches), got shape {speed.shape}")
    p_finite = jnp.all(jnp.isfinite(p)) & jnp.isfinite(speed)
    p = jnp.where(jnp.isfinite(p), p, 0.0)
    T_raw = p[15]
    p = p.at[15].set(jnp.maximum(T_raw, T_MIN))
    v = jnp.where(speed > 1e-6, speed, 1e-6)
    return build_step(robot, p, v), T_raw, p_finite


def _angle_excess(step):
    """How far a bound on |q(s)| over the step exceeds ANGLE_MAX [rad] (0 when inside)."""
    half = jnp.asarray([1.0, 0.5, 0.25, 0.125])
    bound = jnp.maximum(jnp.abs(step.a) @ half, jnp.abs(step.b) @ half)
    return jnp.maximum(jnp.max(bound) - ANGLE_MAX, 0.0)


def _gait_penalties(robot, cons, step, T_raw):
    """The impact conditions (5,) and the penalty terms that do not depend on the samples:
    K (impact penalty), and the out-of-reach, too-short-period and angle-range terms."""
    T, L = step.period, step.step_length
    Ix, Iz, My = step.impulse
    lp, Lp = robot.heel_to_ankle, robot.foot_length
    imp_psi = jnp.stack(
        [Iz, cons.mu * Iz - Ix, cons.mu * Iz + Ix, My + lp * Iz, (Lp - lp) * Iz - My]
    )
    imp_shift = cons.margin * jnp.asarray(IMPACT_SCALE)
    imp_pen = cons.physical * jnp.sum(_penalty(imp_psi - imp_shift)) * T / L
    err = jnp.minimum(step.out_of_reach, 1e6)
    err_pen = jnp.where(err > 0, K_PENALTY * (1.0 + err), 0.0)
    t_pen = jnp.where(T_raw < T_MIN, K_PENALTY * (1.0 + jnp.minimum(T_MIN - T_raw, 1e6)), 0.0)
    ang = jnp.minimum(_angle_excess(step), 1e6)
    ang_pen = jnp.where(ang > 0, K_PENALTY * (1.0 + ang), 0.0)
    return imp_psi, K_PENALTY * imp_pen + err_pen + t_pen + ang_pen, ang


def _finish(C, pen, p_finite):
    """C_E = C + penalties, never NaN (BIG when it would be), +inf for non-finite input."""
    CE = C + pen
    big = BIG if jnp.result_type(CE) == jnp.float64 else BIG_32
    CE = jnp.where(jnp.isnan(CE), big, jnp.minimum(CE, big))
    return jnp.where(p_finite, CE, jnp.inf)


def _sample_terms(a, b, inv_T, robot, act, cons, n_samples, joule_on_motor):
    """Every sample at once (vectorised): q, dq, ddq, the traces psi (n, 11), the wrench,
    and the Joule, viscous and (active, margin-shifted) penalty integrands (n,)."""
    table, G = point_table(robot), psi_matrix(robot)
    s_np, _ = lobatto_nodes(n_samples)
    s = jnp.asarray(s_np)
    q, dq, ddq = sample_coefficients(a, b, inv_T, s)
    psi, wrench = _traces(robot, cons, table, G, q, dq, ddq, s)
    joule_i, viscous_i = _power_terms(act, list(wrench.torque.T), dq, joule_on_motor)
    ends = np.zeros((n_samples, 11), bool)
    ends[0], ends[-1] = END_ZERO, END_ZERO
    shift = jnp.where(jnp.asarray(ends), 0.0, cons.margin * jnp.asarray(SSP_SCALE))
    pen = jnp.sum(jnp.where(cons.active, _penalty(psi - shift), 0.0), axis=-1)
    return (q, dq, ddq, psi, wrench), (joule_i, viscous_i, pen)


def _evaluate(robot, act, cons, p, speed, n_samples, dense, joule_on_motor, electrical):
    step, T_raw, p_finite = _prepare(robot, p, speed)
    T, L = step.period, step.step_length
    table, G = point_table(robot), psi_matrix(robot)
    S7 = joint_matrix()[:, :7]

    s_np, w_np = lobatto_nodes(n_samples)
    s, w = jnp.asarray(s_np), jnp.asarray(w_np)
    (q, dq, ddq, psi, wrench), (joule_i, viscous_i, pen) = _sample_terms(
        step.a, step.b, 1.0 / T, robot, act, cons, n_samples, joule_on_motor
    )
    joule = T * jnp.sum(w * joule_i) / L
    viscous = T * jnp.sum(w * viscous_i) / L
    coulomb = jnp.sum(act.coulomb * joint_total_variation(step, S7)) / L
    impact_loss = step.impact_loss / L
    C = joule + coulomb + viscous + (impact_loss if electrical else 0.0)

    # penalties (MODEL.md 7): SSP integral, impact conditions, out of reach, T too small
    active = cons.active
    ssp_pen = T * jnp.sum(w * pen) / L
    imp_psi, gait_pen, ang = _gait_penalties(robot, cons, step, T_raw)
    CE = _finish(C, K_PENALTY * ssp_pen + gait_pen, p_finite)

    psi_min = jnp.min(psi, axis=0)
    if dense:
        sd = jnp.linspace(0.0, 1.0, 8 * (n_samples - 1) + 1)
        qd, dqd, ddqd = sample(step, sd)
        psi_d, _ = _traces(robot, cons, table, G, qd, dqd, ddqd, sd)
        psi_min_dense = jnp.minimum(jnp.min(psi_d, axis=0), psi_min)
    else:
        psi_d, psi_min_dense = psi, psi_min
    ok_ssp = jnp.all(jnp.where(active, psi_min_dense >= FEAS_TOL, True))
    ok_imp = jnp.all(imp_psi >= FEAS_TOL) | (cons.physical < 0.5)
    ok_gait = (step.out_of_reach == 0) & (T_raw >= T_MIN) & (ang == 0) & p_finite
    feasible = ok_ssp & ok_imp & ok_gait

    return Evaluation(
        criterion=C,
        penalized=CE,
        cost_of_transport=C / (robot.total_mass * robot.gravity),
        feasible=feasible,
        t=s * T,
        q=q,
        dq=dq,
        ddq=ddq,
        torque=wrench.torque,
        force=wrench.force,
        zmp=wrench.zmp,
        psi=psi,
        active=active,
        psi_min=psi_min,
        psi_min_dense=psi_min_dense,
        psi_dense=psi_d,
        impact_psi=imp_psi,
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


def _coefficient_rows(c):
    """Rows 1..6 of spline coefficients c (7, 4) as lists of 4 scalars; row 0 (q0, zero
    in single support) as Python zeros, so that its terms drop out of the traced code."""
    return [[0.0] * 4] + coefficient_lists(c)[1:]


def _sample_state(first, second, inv_T, s):
    """q, dq, ddq (lists of 7; q0's entries Python zeros) at node s from the coefficient
    rows (`_coefficient_rows`) of the two half-steps: `first` (cubics in s, for s <= 1/2)
    and `second` (cubics in 1 - s); also x (the cubics' variable) and ds/dt x dx/ds."""
    in_first = s <= 0.5
    x = jnp.where(in_first, s, 1.0 - s)
    sg = jnp.where(in_first, inv_T, -inv_T)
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
    table, G = point_table(robot), psi_matrix(robot)
    psi, torque, _ = _point(robot, cons, table, G, q, dq, ddq, s)
    if keep is not None:
        psi, torque = [keep(x) for x in psi], [keep(x) for x in torque]
    joule, viscous = _power_terms(act, torque, dq, joule_on_motor)
    end = (i == 0) | (i == n_samples - 1)
    shift = cons.margin * jnp.asarray(SSP_SCALE)
    phys = cons.physical > 0.5
    pen = 0.0
    for k in range(11):
        sh = jnp.where(end, 0.0, shift[k]) if END_ZERO[k] else shift[k]
        term = _penalty(psi[k] - sh)
        pen = pen + (term if k < N_PAPER else jnp.where(phys, term, 0.0))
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
    of the ~50 gradient outputs' kernels. With it, the gradient of C_E is 4x faster than
    with reverse mode through the vectorised samples (16 against 64 ms per 1,024 gaits,
    `benchmarks/bench_kernels.py`; benchmarks/NOTES.md 18)."""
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
    strided), and q0's row, zero in single support, is dropped: 1.7x faster
    (benchmarks/NOTES.md)."""
    first, second = _coefficient_rows(a), _coefficient_rows(b)

    def body(i, acc):
        return acc + _integrand(first, second, inv_T, robot, act, cons, i, n_samples,
                                joule_on_motor)  # fmt: skip

    return jax.lax.fori_loop(0, n_samples, body, jnp.zeros_like(inv_T))


def _sample_sum_jvp(n_samples, joule_on_motor, primals, tangents):
    """The derivative as a gradient dotted with the tangents (linear in them, so that
    jax.grad transposes it), restricted to the inputs whose tangents are not symbolic
    zeros. When only the spline coefficients and 1/T vary (derivatives w.r.t. p, what a
    search or `refine` takes), the gradient comes from `_sample_sum_grad`'s loop; when
    the robot, actuators or constraints vary too, from reverse mode through
    `_sample_terms` (the samples vectorised, as `_evaluate` computes them; for p, 4x
    slower, `benchmarks/bench_kernels.py`).
    NOTE: autodiff through the loop itself made XLA's CPU backend recompute each
    sample's dynamics once per output: 10-20x slower (benchmarks/NOTES.md).
    """

    def live(t):
        return not all(
            isinstance(x, jax.custom_derivatives.SymbolicZero) for x in jax.tree.leaves(t)
        )

    argnums = tuple(k for k, t in enumerate(tangents) if live(t))

    def total(*args):
        _, (joule, viscous, pen) = _sample_terms(*args, n_samples, joule_on_motor)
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


def _penalized(robot, act, cons, p, speed, n_samples, joule_on_motor=False, electrical=False):
    """C_E alone, the search objective: equal to `_evaluate(...).penalized` to rounding.

    NOTE: written for speed (benchmarks/NOTES.md): the samples go through `_sample_sum`
    instead of `_evaluate`'s vectorised traces; the tests check that the two agree.
    """
    step, T_raw, p_finite = _prepare(robot, p, speed)
    T, L = step.period, step.step_length
    integral = _sample_sum(step.a, step.b, 1.0 / T, robot, act, cons, n_samples, joule_on_motor)
    coulomb = coulomb_total_variation(step.a, step.b, act.coulomb) / L
    C = T * integral / L + coulomb + (step.impact_loss / L if electrical else 0.0)
    _, gait_pen, _ = _gait_penalties(robot, cons, step, T_raw)
    return _finish(C, gait_pen, p_finite)


_penalized_jit = jax.jit(_penalized, static_argnames=("n_samples", "joule_on_motor", "electrical"))


def _check_inputs(robot, act, p, speed, n_samples):
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a jaxgait.Robot, got {type(robot).__name__}")
    if not isinstance(act, Actuators):
        raise ValueError(f"actuators must be a jaxgait.Actuators, got {type(act).__name__}")
    if not isinstance(n_samples, int | np.integer) or n_samples < 5 or n_samples % 2 == 0:
        raise ValueError(f"n_samples must be an odd integer >= 5, got {n_samples!r}")
    lobatto_nodes(int(n_samples))
    for name, x in (("p", p), ("speed", speed)):
        if isinstance(x, jax.core.Tracer):
            continue
        arr = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got {arr}")
        if name == "speed" and not np.all(arr > 0):
            raise ValueError(f"speed must be > 0 m/s, got {arr}")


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
    `Constraints`. `dense=False` skips the 8x resampling behind `feasible` (cheaper:
    `psi_min_dense` then equals `psi_min`). `joule_on_motor` charges Joule losses on the
    motor torque Gamma + Fv dtheta + Cs sign(dtheta) instead of Gamma; `electrical` adds
    the impact's kinetic-energy loss per metre to C (MODEL.md 7b).

    Non-finite p or speed: a ValueError when they are concrete; under jit/vmap, where
    values cannot be inspected, C_E = +inf (worst for searches).
    """
    _check_inputs(robot, actuators, p, speed, n_samples)
    cons = constraint_set(constraints)
    return _evaluate_jit(
        robot, actuators, cons, p, speed,
        n_samples=int(n_samples), dense=dense, joule_on_motor=joule_on_motor,
        electrical=electrical,
    )  # fmt: skip


def penalized(robot, actuators, p, speed, n_samples=DEFAULT_SAMPLES, constraints="physical"):
    """C_E alone (no traces, no dense resampling): the objective a search minimises.

    Equal to `evaluate(...).penalized` to rounding, several times faster (a separate
    code path for the samples, benchmarks/NOTES.md). One gait; vmap for batches."""
    _check_inputs(robot, actuators, p, speed, n_samples)
    cons = constraint_set(constraints)
    return _penalized_jit(robot, actuators, cons, p, speed, n_samples=int(n_samples))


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
    _check_inputs(robot, actuators, p, speed, n_samples)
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
