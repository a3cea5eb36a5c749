"""Dynamics of the free 7-body robot, SSP inverse dynamics and the flat-foot impact.

Formulation (MODEL.md 5): the generalised force of the free robot
    tau(X, dX, ddX) = D(X) ddX + H(X, dX) + Q(X)
is computed as  sum_b J_b^T m_b (a_b + g e_z) + I_b ddq_b  from the closed-form
accelerations of the bodies' centres of mass (`_kinematics`), never forming D. The SSP
inverse dynamics then needs no linear solve: tau = B Gamma + A^T F is back-substituted
along the chain (Fx, Fz from the hip rows, the swing-leg torques from the foot up, the
support-leg torques, My last). The slow autodiff-of-the-Lagrangian version lives in the
tests as an oracle; docs/dynamics.md gives the measured throughput of both.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._kinematics import (
    BODY_ANGLE,
    COMS,
    _jacobian_rows,
    _kin_point,
    _psi,
    _to_q,
    _trig,
    _unit,
    point_jacobian,
    point_table,
    psi_matrix,
    relative_kinematics,
)
from ._robot import Robot, check_single

# theta = S X (MODEL.md 1): [q1-q0, q2-q1, q6-q2, q6-q3, q3-q4, q4-q5]
_S = jnp.array(
    [
        [-1, 1, 0, 0, 0, 0, 0, 0, 0],
        [0, -1, 1, 0, 0, 0, 0, 0, 0],
        [0, 0, -1, 0, 0, 0, 1, 0, 0],
        [0, 0, 0, -1, 0, 0, 1, 0, 0],
        [0, 0, 0, 1, -1, 0, 0, 0, 0],
        [0, 0, 0, 0, 1, -1, 0, 0, 0],
    ],
    dtype=float,
)
_RELABEL = (5, 4, 3, 2, 1, 0, 6)


def joint_matrix() -> Float[Array, "6 9"]:
    """S with theta = S X; the input matrix of the free robot is B = S^T."""
    return _S


def joint_angles(q: Float[Array, "... 7"]) -> Float[Array, "... 6"]:
    """Relative joint angles theta (MODEL.md 1) from the absolute angles q."""
    return q @ _S[:, :7].T


def relabel(x: Float[Array, "... n"]) -> Float[Array, "... n"]:
    """Swap the legs' roles (MODEL.md 1): [q0..q6] -> [q5, q4, q3, q2, q1, q0, q6].

    Accepts 7 angles or the 9 coordinates [q0..q6, xH, zH] (the hip is kept).
    NOTE: the map is its own inverse, and it reverses theta.
    """
    x = jnp.asarray(x)
    n = x.shape[-1]
    if n not in (7, 9):
        raise ValueError(f"relabel expects 7 angles or 9 coordinates, got shape {x.shape}")
    idx = _RELABEL + tuple(range(7, n))
    return x[..., jnp.array(idx)]


def _vec(name: str, x, n: int) -> Array:
    """x as an array of shape (n,), or a ValueError naming the argument."""
    x = jnp.asarray(x)
    if x.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (vmap for batches), got {x.shape}")
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(float)
    return x


def _masses(robot: Robot):
    r = robot
    m = jnp.stack(
        [
            r.foot_mass,
            r.tibia_mass,
            r.thigh_mass,
            r.thigh_mass,
            r.tibia_mass,
            r.foot_mass,
            r.trunk_mass,
        ]
    )
    i = jnp.stack(
        [
            r.foot_inertia,
            r.tibia_inertia,
            r.thigh_inertia,
            r.thigh_inertia,
            r.tibia_inertia,
            r.foot_inertia,
            r.trunk_inertia,
        ]
    )
    return m, i


def _generalized_forces(robot, table, G, trig, dpsi, ddpsi, ddq, ddhip):
    """tau = D ddX + H + Q (9,) from the bodies' CoM accelerations, unrolled:
    tau_psi_k = sum_b m_b (a_b + g e_z) . d(CoM_b)/d psi_k, then the chain rule to q."""
    m, inertia = _masses(robot)
    tau_psi = [None] * 9
    fx_tot = fz_tot = 0.0
    for b, name in enumerate(COMS):
        _, _, (ax, az) = _kin_point(table[name], trig, dpsi, ddpsi)
        fx = m[b] * (ax + ddhip[0])
        fz = m[b] * (az + ddhip[1] + robot.gravity)
        fx_tot, fz_tot = fx_tot + fx, fz_tot + fz
        for k, kind, coef in table[name]:
            _, (dx, dz) = _unit(trig, k, kind)
            t = coef * (dx * fx + dz * fz)
            tau_psi[k] = t if tau_psi[k] is None else tau_psi[k] + t
    tau_q = [t + inertia[i] * ddq[i] for i, t in enumerate(_to_q(G, tau_psi))]
    return jnp.stack(tau_q + [fx_tot, fz_tot])


def _kin(G, q, dq, ddq):
    trig = _trig(_psi(G, q))
    return trig, _psi(G, dq), _psi(G, ddq)


@jax.jit
def generalized_forces(robot: Robot, X, dX, ddX) -> Float[Array, "9"]:
    """D(X) ddX + H(X, dX) + Q(X) of the free robot [N m for angles, N for xH, zH]."""
    check_single(robot)
    X, dX, ddX = _vec("X", X, 9), _vec("dX", dX, 9), _vec("ddX", ddX, 9)
    table, G = point_table(robot), psi_matrix(robot)
    trig, dpsi, ddpsi = _kin(G, X[:7], dX[:7], ddX[:7])
    return _generalized_forces(robot, table, G, trig, dpsi, ddpsi, ddX[:7], ddX[7:9])


@jax.jit
def mass_matrix(robot: Robot, X) -> Float[Array, "9 9"]:
    """D(X) = sum_b m_b J_b^T J_b + I_b e_b e_b^T of the free robot (symmetric, > 0)."""
    check_single(robot)
    X = _vec("X", X, 9)
    table, G = point_table(robot), psi_matrix(robot)
    m, inertia = _masses(robot)
    jq = point_jacobian(table, G, X[:7], COMS)  # (7, 2, 7)
    eye = jnp.broadcast_to(jnp.eye(2, dtype=jq.dtype), (7, 2, 2))
    J = jnp.concatenate([jq, eye], axis=-1)  # (7, 2, 9)
    D = jnp.einsum("b,bxi,bxj->ij", m, J, J)
    rot = jnp.zeros(9, dtype=D.dtype).at[jnp.array(BODY_ANGLE)].set(inertia)
    return D + jnp.diag(rot)


@jax.jit
def gravity_forces(robot: Robot, X) -> Float[Array, "9"]:
    """Q(X) = dV/dX."""
    check_single(robot)
    X = _vec("X", X, 9)
    return generalized_forces(robot, X, X * 0, X * 0)


@jax.jit
def coriolis_forces(robot: Robot, X, dX) -> Float[Array, "9"]:
    """H(X, dX): the velocity-dependent part of the generalised forces."""
    check_single(robot)
    X, dX = _vec("X", X, 9), _vec("dX", dX, 9)
    return generalized_forces(robot, X, dX, X * 0) - gravity_forces(robot, X)


@jax.jit
def energy(robot: Robot, X, dX) -> tuple[Array, Array]:
    """(kinetic, potential) energy [J] of the 7 bodies; potential is zero at z = 0."""
    check_single(robot)
    X, dX = _vec("X", X, 9), _vec("dX", dX, 9)
    table, G = point_table(robot), psi_matrix(robot)
    m, inertia = _masses(robot)
    rel = relative_kinematics(table, G, X[:7], dX[:7], dX[:7] * 0, COMS)
    v = rel.vel + dX[7:9]
    z = rel.pos[:, 1] + X[8]
    kin = 0.5 * jnp.sum(m * jnp.sum(v**2, axis=-1)) + 0.5 * jnp.sum(
        inertia * dX[jnp.array(BODY_ANGLE)] ** 2
    )
    return kin, jnp.sum(m * robot.gravity * z)


class SSPWrench(NamedTuple):
    """SSP inverse dynamics: joint torques (6,) [N m] in theta order, the ground wrench on
    the support foot at its sole point O0 (3,) = [Fx, Fz, My] [N, N, N m] (My
    counter-clockwise) and the centre of pressure x_zmp = My / Fz [m]."""

    torque: Float[Array, "6"]
    force: Float[Array, "3"]
    zmp: Float[Array, ""]


def _back_substitute(tau, jac_sole):
    """Solve tau = S^T Gamma + A^T F for Gamma (6) and F (3), A the support-foot Jacobian.

    NOTE: S^T is bidiagonal along each leg and A's columns for xH, zH are the identity,
    so the 9 x 9 system is triangular after a permutation: no solve is needed.
    `jac_sole` = (x row, z row) of d(O0 - H)/dq (lists of scalars).
    """
    fx, fz = tau[7], tau[8]
    jx, jz = jac_sole
    fg = [fx * a + fz * b for a, b in zip(jx[:3], jz[:3], strict=True)]  # (A^T F)_q0..2
    g5 = -tau[5]
    g4 = g5 - tau[4]
    g3 = g4 - tau[3]
    g2 = tau[6] - g3
    g1 = tau[2] + g2 - fg[2]
    g0 = tau[1] + g1 - fg[1]
    my = tau[0] + g0 - fg[0]
    return jnp.stack([g0, g1, g2, g3, g4, g5]), jnp.stack([fx, fz, my])


def _safe_div(a, b, tiny=1e-12):
    return a / jnp.where(jnp.abs(b) > tiny, b, jnp.where(b < 0, -tiny, tiny))


@jax.jit
def ssp_inverse_dynamics(robot: Robot, q, dq, ddq) -> SSPWrench:
    """Joint torques and ground wrench in the single-support phase (MODEL.md 5).

    q, dq, ddq (7,): absolute angles [rad] and their time derivatives, with the support
    foot flat and at rest (q[0] = dq[0] = ddq[0] = 0) and its sole point O0 at the origin.
    """
    check_single(robot)
    q, dq, ddq = _vec("q", q, 7), _vec("dq", dq, 7), _vec("ddq", ddq, 7)
    wrench, _ = ssp_sample(robot, point_table(robot), psi_matrix(robot), q, dq, ddq)
    return wrench


def ssp_sample(robot, table, G, q, dq, ddq, names=("heel5", "toe5")):
    """SSP inverse dynamics and the absolute positions (len(names), 2) of the named points,
    for callers that precomputed the robot's table and G (the gait criterion)."""
    trig, dpsi, ddpsi = _kin(G, q, dq, ddq)
    (px, pz), _, (ax, az) = _kin_point(table["sole0"], trig, dpsi, ddpsi)
    hip, ddhip = (-px, -pz), (-ax, -az)  # O0 is fixed at the origin
    tau = _generalized_forces(robot, table, G, trig, dpsi, ddpsi, ddq, ddhip)
    jx, jz = _jacobian_rows(table["sole0"], trig, G)
    torque, force = _back_substitute(tau, (jx, jz))
    wrench = SSPWrench(torque=torque, force=force, zmp=_safe_div(force[2], force[1]))
    pos = [_kin_point(table[n], trig, dpsi, ddpsi)[0] for n in names]
    z = jnp.zeros_like(q[0])
    pos = jnp.stack([jnp.stack([hip[0] + x + z, hip[1] + y + z]) for x, y in pos])
    return wrench, pos


class Impact(NamedTuple):
    """Rigid flat-foot impact of the swing foot (MODEL.md 5).

    dX (9,): post-impact velocities [q0..q6, xH, zH]; impulse (3,) = [Ix, Iz, My]
    [N s, N s, N m s], My about the landing sole point O5; kinetic_energy_loss [J] >= 0.
    """

    dX: Float[Array, "9"]
    impulse: Float[Array, "3"]
    kinetic_energy_loss: Float[Array, ""]


@jax.jit
def impact(robot: Robot, q, dq) -> Impact:
    """Impact of the swing foot landing flat at the end of the SSP.

    q, dq (7,): the SSP state just before landing (support foot at rest, O0 at the
    origin). NOTE: perfectly inelastic, no slip, the old support foot leaves with no
    impulse: D (dX+ - dX-) = A^T I, A dX+ = 0, A = d[x, z of O5, q5]/dX (3 x 9), solved as
    one 12 x 12 linear system.
    """
    check_single(robot)
    q, dq = _vec("q", q, 7), _vec("dq", dq, 7)
    table, G = point_table(robot), psi_matrix(robot)
    trig, dpsi, ddpsi = _kin(G, q, dq, dq * 0)
    (px, pz), (vx, vz), _ = _kin_point(table["sole0"], trig, dpsi, ddpsi)
    hip, dhip = -jnp.stack([px, pz]), -jnp.stack([vx, vz])
    X = jnp.concatenate([q, hip])
    dXm = jnp.concatenate([dq, dhip])
    D = mass_matrix(robot, X)
    jsole = point_jacobian(table, G, q, ("sole5",))[0]  # (2, 7)
    A = jnp.zeros((3, 9), dtype=D.dtype)
    A = A.at[:2, :7].set(jsole).at[:2, 7:].set(jnp.eye(2)).at[2, 5].set(1.0)
    kkt = jnp.block([[D, -A.T], [A, jnp.zeros((3, 3), dtype=D.dtype)]])
    rhs = jnp.concatenate([D @ dXm, jnp.zeros(3, dtype=D.dtype)])
    sol = jnp.linalg.solve(kkt, rhs)
    dXp = sol[:9]
    loss = 0.5 * (dXm @ D @ dXm - dXp @ D @ dXp)
    return Impact(dX=dXp, impulse=sol[9:], kinetic_energy_loss=loss)
