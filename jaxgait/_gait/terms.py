"""The pieces of one step's criterion that the reference path (`_gait/evaluation.py`) and the
search objective's sample loop (`_gait/search_objective.py`) share: checked inputs and the step, the
constraint variables at a sample, the power integrands, the once-per-step constraints
(impact, end conditions) and penalties, and the final clamping of C_E (docs/model.md §7, 7b).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._model.drives import (
    MOMENT_ARM_FLOOR,
    drive_length,
    drive_power_terms,
    length_of_angle,
    length_of_angles,
)
from .._model.dynamics import SSPWrench, _safe_div
from .._model.friction import POWER_SMOOTHING, RATE_SMOOTHING, joint_extra_power
from .._model.kinematics import frames, tables
from .._model.robot import Actuators, Robot, check_single
from .._model.ssp_kernel import end_velocities_scalar, sample_dynamics, sample_table
from .._model.trig import ANGLE_MAX
from .._runtime.form import array_form
from .constraints import (
    DRIVE_ROWS,
    END_ROWS,
    IMPACT_ROWS,
    SSP_ROWS,
    DriveVars,
    EndVars,
    ImpactVars,
    SSPVars,
    once_penalty,
    penalty,
    values,
    zero_at_ends,
)
from .step import (
    N_PARAMS,
    build_step,
    coulomb_total_variation,
    lobatto_nodes,
    mapped_total_variation,
    sample_coefficients,
)

K_PENALTY = 1e6
T_MIN = 1e-2  # s: shorter periods are penalised (and clamped) to keep C_E finite
BIG = 1e300  # C_E's cap in float64; float32 (JAXGAIT_X64=0) caps at BIG_32
BIG_32 = 1e37
DEFAULT_SAMPLES = 33
LIMIT_CAP = 1e9  # a drive's limit is read as at most this (an infinite one among finite ones)


# each criterion's one name, and what it is made of: (Joule losses on the motor torque
# Gamma + Fv dtheta + Cs sign(dtheta) instead of the joint torque Gamma, the landing's
# kinetic-energy loss per metre added); docs/model.md §7b, docs/friction.md
CRITERIA = {
    "C": (False, False),  # the study's criterion: the actuators' losses per metre
    "C_motor": (True, False),  # C with the Joule losses on the motor torque
    "C_imp": (False, True),  # C + the impact loss per metre
    "supply": (True, True),  # the supply's energy per metre, with regeneration
    "supply_no_regen": (True, True),  # ... without: int sum_j max(P_j, 0) dt / L
}
NO_REGEN = "supply_no_regen"


def criterion_flags(criterion) -> tuple[bool, bool]:
    """(joule_on_motor, impact) of a criterion's name (`CRITERIA`); a ValueError naming
    the value otherwise. (NO_REGEN has the flags of "supply" and its own integrand,
    `no_regen_powers`: callers test `criterion == NO_REGEN`.)"""
    if not isinstance(criterion, str) or criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(map(repr, CRITERIA))}, "
                         f"got {criterion!r}")  # fmt: skip
    return CRITERIA[criterion]


def no_regen_criterion(robot, act, step, n_samples: int, samples=None):
    """The supply's energy without regeneration, int sum_j max(P_j, 0) dt / L [J/m]
    (`no_regen_powers`) on the n_samples Gauss-Lobatto nodes of the step; `samples`:
    their (q, dq, torque (n, 6)) where the caller has them (`sample_terms`), else
    computed here."""
    w = lobatto_nodes(n_samples)[1]
    if samples is None:
        table, G = sample_table(robot)
        s = jnp.asarray(lobatto_nodes(n_samples)[0])
        q, dq, ddq = sample_coefficients(step.a, step.b, 1.0 / step.period, s)

        def one(a, b, c):
            g = sample_dynamics(robot, table, G, a, b, c)[0]
            return jnp.stack([g[j] for j in range(6)])

        samples = (q, dq, jax.vmap(one)(q, dq, ddq))
    q, dq, tau = samples
    P = no_regen_powers(act, [tau[:, j] for j in range(6)], dq, robot, q)
    return step.period * jnp.sum(jnp.asarray(w) * P) / step.step_length


def _smooth_sign(x, eps):
    return x / jnp.sqrt(x * x + eps * eps)


def no_regen_powers(act, torque, dq, robot=None, q=None):
    """sum_j max(P_j, 0) [W] at a sample (or elementwise over samples; torque: 6 entries,
    dq, q: 7), P_j the electrical power of joint j's drive (docs/friction.md): a rotary
    drive's kJ Gamma_m^2 + Gamma_m dtheta with Gamma_m = Gamma + Fv dtheta + Cs sign
    (dtheta) (+ the transmission's extra friction power), a linear drive's
    kJ_lin F^2 + Gamma dtheta + Cs_lin |dl/dt| + Fv_lin (dl/dt)^2 (F = Gamma / r,
    dl/dt = r dtheta). The kinks are smoothed as the friction models' are: sign(x) as
    x / sqrt(x^2 + eps^2) with eps = RATE_SMOOTHING, max(P, 0) as
    (P + sqrt(P^2 + eps^2) - eps) / 2 with eps = POWER_SMOOTHING (below max(P, 0) by at
    most eps / 2 per joint)."""
    dtheta = joint_rates(dq)
    driven = {d.joint: d for d in act.drives}
    theta = joint_rates(q) if driven else None
    states = {}
    if multi_drives(act):  # each actuator's own torque (`actuator_torques`)
        torque, states = actuator_torques(robot, act.drives, theta, torque)
    total = 0.0
    for j in range(6):
        g, w = torque[j], dtheta[j]
        if j in driven:  # its force F and length rate dl/dt (F dl/dt = its joints' power)
            d = driven[j]
            if j in states:  # across several joints
                _, force, _, r = states[j]
                rate = sum(r[i] * dtheta[k] for i, k in enumerate(d.joints))
            else:
                _, r, force, _ = jnp.vectorize(lambda t, x, d=d: drive_state(robot, d, t, x))(
                    jnp.asarray(theta[j], float), g
                )
                rate = r * w
            P = (d.joule * force**2 + force * rate + d.viscous * rate**2
                 + d.coulomb * rate * _smooth_sign(rate, RATE_SMOOTHING))  # fmt: skip
        else:
            gm = g + act.viscous[j] * w + act.coulomb[j] * _smooth_sign(w, RATE_SMOOTHING)
            P = act.joule[j] * gm**2 + gm * w
            if act.friction is not None:
                fr = act.friction
                P = P + joint_extra_power(fr.load[j], fr.load_back[j], fr.static_excess[j],
                                          fr.stribeck_speed[j], g, w)  # fmt: skip
        e = POWER_SMOOTHING
        total = total + 0.5 * (P + jnp.sqrt(P * P + e * e) - e)
    return total


def point_terms(robot, cons, table, G, q, dq, ddq, s, keep=None):
    """The SSP constraint values (a list in SSP_CONSTRAINTS order, then the rows of the
    drives' limits, `drive_values`), torques (6) and [Fx, Fz, My] at one sample (q, dq,
    ddq: 7 angles each; s = t/T). `keep` (`_fusion.materialize`, for loops with many
    outputs) is applied to the wrench and the swing foot's heights, which every
    constraint reads."""
    torque, force, heights = sample_dynamics(robot, table, G, q, dq, ddq)
    torque, (fx, fz, my) = [torque[j] for j in range(6)], [force[j] for j in range(3)]
    heel, toe, hip = (heights[j] for j in range(3))
    if keep is not None:
        fx, fz, my, heel, toe, hip = (keep(x) for x in (fx, fz, my, heel, toe, hip))
    fz_safe = jnp.where(jnp.abs(fz) > 1e-12, fz, jnp.where(fz < 0, -1e-12, 1e-12))
    env = cons.clearance * envelope(s, cons.clearance_power)
    v = SSPVars(fx, fz, my, fz_safe, q, heel, toe, env, robot.heel_to_ankle,
                robot.foot_length, cons.mu, hip, cons.hip_min, cons.hip_max)  # fmt: skip
    psi = values(SSP_ROWS, v)
    if cons.drives:
        psi = psi + drive_values(robot, cons.drives, q, torque)
    return psi, torque, [fx, fz, my]


def drive_state(robot, drive, theta, torque):
    """(l [m], r = dl/dtheta [m], F = Gamma / r [N], the sign of r at the joint's zero
    angle) of a linear drive at its joint's angle theta and torque Gamma [N m]; F with
    |r| floored at `MOMENT_ARM_FLOOR` (finite where a gait turns the drive past its dead
    point; the moment arm's row is violated there)."""
    ell_of = lambda t: length_of_angle(robot, drive, t)  # noqa: E731
    ell, r = jax.jvp(ell_of, (theta,), (jnp.ones_like(theta),))
    sign = jnp.where(jax.grad(ell_of)(jnp.zeros_like(theta)) < 0, -1.0, 1.0)
    r_safe = jnp.where(jnp.abs(r) >= MOMENT_ARM_FLOOR, r, sign * MOMENT_ARM_FLOOR)
    return ell, r, torque / r_safe, sign


def multi_drives(act) -> tuple:
    """The linear drives that span several joints (bi-articular: a trunk-tibia knee drive
    spans the hip and the knee)."""
    return tuple(d for d in act.drives if len(d.joints) > 1)


def multi_state(robot, drive, theta, torque):
    """(l [m], F [N], r: the moment arms on `drive.joints` [m]) of a drive that spans
    several joints, at the joints' angles theta (6 entries) and its own joint's torque
    (scalars or arrays of samples): F = Gamma_own / r_own, |r_own| floored at
    `MOMENT_ARM_FLOOR` as for a drive on one joint."""
    J, own = drive.joints, drive.joints.index(drive.joint)

    def one(*args):
        th = jnp.stack(args[:-1])
        ell_of = lambda t: length_of_angles(robot, drive, t)  # noqa: E731
        ell, r = jax.value_and_grad(ell_of)(th)
        sign = jnp.where(jax.grad(ell_of)(jnp.zeros_like(th))[own] < 0, -1.0, 1.0)
        r_own = jnp.where(jnp.abs(r[own]) >= MOMENT_ARM_FLOOR, r[own], sign * MOMENT_ARM_FLOOR)
        return (ell, args[-1] / r_own, sign, *(r[i] for i in range(len(J))))

    out = jnp.vectorize(one)(*(jnp.asarray(theta[j], float) for j in J),
                             jnp.asarray(torque, float))  # fmt: skip
    return out[0], out[1], out[2], out[3:]


def actuator_torques(robot, drives, theta, torque):
    """(the torque each joint's own actuator gives (6 entries), {own joint: (l, F, sign,
    r) of each drive across several joints}): such a drive gives its own joint the whole
    torque, F r_own = Gamma_own, and each other joint k it spans F r_k, which k's own
    actuator does not then give (Gamma_k - F r_k). Without such drives: the torques."""
    torque, states = list(torque), {}
    for d in (d for d in drives if len(d.joints) > 1):
        ell, F, sign, r = multi_state(robot, d, theta, torque[d.joint])
        for i, k in enumerate(d.joints):
            if k != d.joint:
                torque[k] = torque[k] - F * r[i]
        states[d.joint] = (ell, F, sign, r)
    return torque, states


def drive_values(robot, drives, q, torque) -> list:
    """The rows of the drives' limits at one sample (`constraints.drive_rows` order) [SI],
    from the 7 angles q and the 6 joint torques Gamma (lists or arrays)."""
    theta = joint_rates(q)
    out = []
    multi = any(len(d.joints) > 1 for d in drives)
    if multi:  # (the actuators' own torques; the drives across several joints' states)
        torque, states = actuator_torques(robot, drives, theta, torque)
    for d in drives:
        if not d.limits:
            continue
        j = d.joint
        if multi and j in states:
            ell, force, sign, r = states[j]
            r = r[d.joints.index(j)]
        else:
            ell, r, force, sign = drive_state(robot, d, jnp.asarray(theta[j], float), torque[j])
        cap = lambda x: jnp.minimum(x, LIMIT_CAP)  # noqa: E731
        v = DriveVars(ell, r, force, sign, d.stroke_min, cap(d.stroke_max), cap(d.force_max))
        out += [row.value(v) for field, row in DRIVE_ROWS if field in d.limits]
    return out


def envelope(s, power):
    """The clearance envelope's shape (4 s (1 - s))^power at s = t/T (1 at mid-step, 0 at
    the ends); the default power 2 as a product (XLA's pow is exp(p log x))."""
    base = 4 * s * (1 - s)
    return jnp.where(power == 2.0, base * base, jnp.power(jnp.maximum(base, 0.0), power))


def traces(robot, cons, table, G, q, dq, ddq, s):
    """SSP constraint traces (n, N_SSP + the drives' rows) and the wrench at the samples
    (q, dq, ddq: (n, 7))."""
    psi, torque, force = jax.vmap(
        lambda a, b, c, t: point_terms(robot, cons, table, G, a, b, c, t)
    )(q, dq, ddq, s)
    force = jnp.stack(force, axis=-1)
    wrench = SSPWrench(jnp.stack(torque, axis=-1), force, _safe_div(force[:, 2], force[:, 1]))
    return jnp.stack(psi, axis=-1), wrench


def joint_rates(dq):
    """dtheta (6 entries of dq's shape minus its last axis): theta = S q (docs/model.md §1)."""
    d = list(dq) if isinstance(dq, list | tuple) else [dq[..., i] for i in range(7)]
    return [d[1] - d[0], d[2] - d[1], d[6] - d[2], d[6] - d[3], d[3] - d[4], d[4] - d[5]]


def power_terms(act, torque, dq, joule_on_motor, robot=None, q=None):
    """Joule and rate integrands sum_j kJ Gamma_j^2 and sum_j Fv dtheta_j^2 (+ the
    transmission's extra friction, `transmission_terms`, when `act.friction` is set),
    unrolled over the joints so that they fuse with the sample's arithmetic; torque: 6
    entries. A joint with a linear drive (`act.drives`: robot and q needed) loses the
    drive's terms instead (`drive_power_terms`)."""
    dtheta = joint_rates(dq)
    joule = viscous = 0.0
    driven = {d.joint: d for d in act.drives}
    theta = joint_rates(q) if driven else None
    states = {}
    if multi_drives(act):  # each actuator's own torque (`actuator_torques`)
        torque, states = actuator_torques(robot, act.drives, theta, torque)
    for j in range(6):
        if j in states:  # a drive across several joints: kJ_lin F^2, Fv_lin (dl/dt)^2
            d, (_, force, _, r) = driven[j], states[j]
            rate = sum(r[i] * dtheta[k] for i, k in enumerate(d.joints))
            joule, viscous = joule + d.joule * force**2, viscous + d.viscous * rate**2
            continue
        if j in driven:
            dj, dv = _drive_terms(robot, driven[j], theta[j], torque[j], dtheta[j])
            joule, viscous = joule + dj, viscous + dv
            continue
        gamma = torque[j]
        if joule_on_motor:  # Joule losses on the motor torque Gamma_m (docs/model.md §4)
            gamma = gamma + act.viscous[j] * dtheta[j] + act.coulomb[j] * jnp.sign(dtheta[j])
        joule = joule + act.joule[j] * gamma**2
        viscous = viscous + act.viscous[j] * dtheta[j] ** 2
    if act.friction is not None:
        viscous = viscous + transmission_terms(act.friction, torque, dtheta)
    return joule, viscous


def _drive_terms(robot, drive, theta, torque, rate):
    """`drive_power_terms` at one sample or elementwise over arrays of samples."""
    fn = jnp.vectorize(lambda t, g, w: drive_power_terms(robot, drive, t, g, w))
    return fn(theta, torque, rate)


def rotary_coulomb(act):
    """The rotary Coulomb coefficients, zero at the joints with a linear drive."""
    if not act.drives:
        return act.coulomb
    mask = np.isin(np.arange(6), [d.joint for d in act.drives])
    return jnp.where(mask, 0.0, act.coulomb)


MULTI_TV_SAMPLES = 1025  # the length of a drive across several joints is sampled this often
MULTI_TV_EPS = 1e-8  # m: each |l(s_i+1) - l(s_i)| smoothed as sqrt(dl^2 + eps^2)


def drive_coulomb(robot, a, b, act):
    """sum over the linear drives of Cs_lin x the total variation of their length over
    the step [J]: exact for a drive on one joint (`mapped_total_variation`: l is monotone
    in its joint's angle), sum |l(s_i+1) - l(s_i)| on MULTI_TV_SAMPLES uniform samples
    for a drive across several joints, each |dl| as sqrt(dl^2 + MULTI_TV_EPS^2) (below the
    exact variation by O(h^2) per turning point of l; the smoothing adds eps^2 / 2|dl|
    to a sample's |dl|, at most eps where dl ~ 0)."""
    total = 0.0
    for d in act.drives:
        if len(d.joints) > 1:
            q = sample_coefficients(a, b, 1.0, jnp.linspace(0.0, 1.0, MULTI_TV_SAMPLES))[0]
            ell = jax.vmap(lambda x, d=d: drive_length(robot, d, x))(q)
            dl = jnp.diff(ell)  # |dl| smoothed (MULTI_TV_EPS): SLSQP's certificate needs it
            total = total + d.coulomb * jnp.sum(jnp.sqrt(dl * dl + MULTI_TV_EPS**2))
        else:
            total = total + d.coulomb * mapped_total_variation(
                a, b, d.joint, lambda t, d=d: length_of_angle(robot, d, t))  # fmt: skip
    return total


def transmission_terms(friction, torque, dtheta):
    """sum_j of the load-dependent and Stribeck friction power (`joint_extra_power`,
    docs/friction.md) [W] at a sample (torque, dtheta: 6 entries each)."""
    fr = friction
    return sum(joint_extra_power(fr.load[j], fr.load_back[j], fr.static_excess[j],
                                 fr.stribeck_speed[j], torque[j], dtheta[j])
               for j in range(6))  # fmt: skip


def prepare(robot, p, speed):
    """Checked inputs, the step (period clamped at T_MIN), the raw period and whether p
    and speed are finite (shared by both criterion paths)."""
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


def angle_excess(step):
    """How far a bound on |q(s)| over the step exceeds ANGLE_MAX [rad] (0 when inside)."""
    half = jnp.asarray([1.0, 0.5, 0.25, 0.125])
    bound = jnp.maximum(jnp.abs(step.a) @ half, jnp.abs(step.b) @ half)
    return jnp.maximum(jnp.max(bound) - ANGLE_MAX, 0.0)


def end_velocities(robot, step) -> EndVars:
    """The swing heel's and toe's vertical velocities [m/s] at t = 0+ and t = T- (from the
    splines' values and slopes at s = 0 and s = 1; the support sole point is fixed)."""
    inv_T = 1.0 / step.period
    if not array_form():
        return EndVars(*end_velocities_scalar(robot, step.a, step.b, inv_T))
    tab = tables(robot, ("sole0", "heel5", "toe5"))

    def vz(q, dq):
        vel = tab.coef @ frames(tab.basis, q, dq).vel
        return vel[1:, 1] - vel[0, 1]

    start = vz(step.a[:, 0], step.a[:, 1] * inv_T)
    end = vz(step.b[:, 0], -step.b[:, 1] * inv_T)
    return EndVars(start[0], start[1], end[0], end[1])


def step_constraints(robot, cons, step):
    """The once-per-step constraint values: impact (5,) and end rows (6,: the end
    conditions [m/s], the step-length band [m]) [SI]."""
    ix, iz, my = step.impulse
    imp = ImpactVars(ix, iz, my, robot.heel_to_ankle, robot.foot_length, cons.mu)
    end = end_velocities(robot, step)._replace(step_length=step.step_length,
                                               target=cons.step_length)  # fmt: skip
    return jnp.stack(values(IMPACT_ROWS, imp)), jnp.stack(values(END_ROWS, end))


def gait_penalties(robot, cons, step, T_raw):
    """The once-per-step constraints (impact (5,), end rows (6,)) and the penalty
    terms that do not depend on the samples: K (exp(|c| - c) - 1) T / L of each enforced
    once-per-step condition c (margin-shifted), and the out-of-reach, too-short-period
    and angle-range terms. Returns (imp_psi, end_psi, penalty, angle excess)."""
    T, L = step.period, step.step_length
    imp_psi, end_psi = step_constraints(robot, cons, step)
    once = (once_penalty(cons, "impact", imp_psi) + once_penalty(cons, "end", end_psi)) * T / L
    err = jnp.minimum(step.out_of_reach, 1e6)
    err_pen = jnp.where(err > 0, K_PENALTY * (1.0 + err), 0.0)
    t_pen = jnp.where(T_raw < T_MIN, K_PENALTY * (1.0 + jnp.minimum(T_MIN - T_raw, 1e6)), 0.0)
    ang = jnp.minimum(angle_excess(step), 1e6)
    ang_pen = jnp.where(ang > 0, K_PENALTY * (1.0 + ang), 0.0)
    return imp_psi, end_psi, K_PENALTY * once + err_pen + t_pen + ang_pen, ang


class PerMetre(NamedTuple):
    """One step's criterion and its terms per metre [J/m] (docs/model.md §7)."""

    joule: Array
    coulomb: Array
    viscous: Array
    impact_loss: Array
    criterion: Array


def per_metre(step, act, joule_sum, viscous_sum, electrical: bool, robot=None) -> PerMetre:
    """The criterion from one step's quadrature sums, as `evaluate` and the search
    objective assemble it (the exact solve sums the same terms in its own order,
    `_solvers/exact._values`): joule_sum, viscous_sum are sum_k w_k f(s_k) of the
    integrands over s = t/T in [0, 1] (times T, their time integrals); the Coulomb term
    is exact (Cs . the total variation of theta, `coulomb_total_variation`); the impact
    loss is the landing's kinetic energy lost. C = joule + coulomb + viscous (+
    impact_loss with `electrical`: the criterion C_imp)."""
    T, L = step.period, step.step_length
    joule, viscous = T * joule_sum / L, T * viscous_sum / L
    coulomb = coulomb_total_variation(step.a, step.b, rotary_coulomb(act)) / L
    if act.drives:
        coulomb = coulomb + drive_coulomb(robot, step.a, step.b, act) / L
    impact_loss = step.impact_loss / L
    C = joule + coulomb + viscous + (impact_loss if electrical else 0.0)
    return PerMetre(joule, coulomb, viscous, impact_loss, C)


def finish(C, pen, p_finite):
    """C_E = C + penalties, never NaN (BIG when it would be), +inf for non-finite input."""
    CE = C + pen
    big = BIG if jnp.result_type(CE) == jnp.float64 else BIG_32
    CE = jnp.where(jnp.isnan(CE), big, jnp.minimum(CE, big))
    return jnp.where(p_finite, CE, jnp.inf)


def sample_terms(a, b, inv_T, robot, act, cons, n_samples, joule_on_motor):
    """Every sample at once (vectorised): q, dq, ddq, the traces psi (n, N_SSP), the wrench,
    and the Joule, viscous and (enforced, margin-shifted) penalty integrands (n,)."""
    table, G = sample_table(robot)
    s = jnp.asarray(lobatto_nodes(n_samples)[0])
    q, dq, ddq = sample_coefficients(a, b, inv_T, s)
    psi, wrench = traces(robot, cons, table, G, q, dq, ddq, s)
    joule_i, viscous_i = power_terms(act, list(wrench.torque.T), dq, joule_on_motor, robot, q)
    ends = zero_at_ends(lobatto_nodes(n_samples)[0], cons.drives)
    shift = jnp.where(jnp.asarray(ends), 0.0, cons.shift("ssp"))
    pen = jnp.sum(jnp.where(cons.active, penalty(psi - shift), 0.0), axis=-1)
    return (q, dq, ddq, psi, wrench), (joule_i, viscous_i, pen)


def check_inputs(robot, act, p, speed, n_samples):
    """ValueErrors naming the argument and its value, for concrete inputs."""
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a jaxgait.Robot, got {type(robot).__name__}")
    if not isinstance(act, Actuators):
        raise ValueError(f"actuators must be a jaxgait.Actuators, got {type(act).__name__}")
    if not isinstance(n_samples, int | np.integer) or n_samples < 5 or n_samples % 2 == 0:
        raise ValueError(f"n_samples must be an odd integer >= 5, got {n_samples!r}")
    lobatto_nodes(int(n_samples))
    for name, x in (("p", p), ("speed", speed)):
        # traced values, and arrays spread over several processes (jax.distributed: this
        # process cannot read the others' rows), are checked where they are concrete
        if isinstance(x, jax.core.Tracer) or not getattr(x, "is_fully_addressable", True):
            continue
        arr = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got {arr}")
        if name == "speed" and not np.all(arr > 0):
            raise ValueError(f"speed must be > 0 m/s, got {arr}")
