"""Forward and inverse kinematics of the planar biped, one code path for CK and RK knees.

NOTE: every point of the robot is written as
    P = H + sum_k cu[k] u(psi_k) + cv[k] v(psi_k),
with u(a) = (-sin a, cos a) (the link direction of MODEL.md 1), v(a) = (cos a, sin a)
(the sole direction of a foot), and the angle basis psi = [q0..q6, g1, g2], where the
rolling-knee bar angles g1 = w1 q1 + w2 q2 and g2 = w1 q4 + w2 q3, w_i = r_i / (r1 + r2)
(MODEL.md 2). The coefficients depend only on the robot, so a table of them (one row
per point) is built once and positions, velocities, accelerations and Jacobians are
small matrix products. CK is r1 = r2 = 0: the bar has zero length and w = 1/2.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, Float

from ._robot import Robot, check_single

N_PSI = 9  # angle basis: q0..q6, g1, g2
G1, G2 = 7, 8

# Points of the kinematic table, in this order.
POINTS = (
    "com_foot0",
    "com_tibia1",
    "com_thigh2",
    "com_thigh3",
    "com_tibia4",
    "com_foot5",
    "com_trunk6",
    "ankle0",  # support ankle A1
    "knee_c1",  # support knee: centre of the tibia's rolling surface C1
    "knee_c2",  # support knee: centre of the thigh's rolling surface C2
    "hip",
    "knee_c2_swing",
    "knee_c1_swing",
    "ankle5",  # swing ankle A2
    "trunk_top",
    "sole0",  # support sole point O0 (below the ankle)
    "heel0",
    "toe0",
    "sole5",  # swing sole point O5
    "heel5",
    "toe5",
)
IDX = {name: i for i, name in enumerate(POINTS)}
COM_ROWS = tuple(range(7))  # body i's CoM is row i
BODY_ANGLE = (0, 1, 2, 3, 4, 5, 6)  # body i rotates with q_i (for RK too)


def knee_weights(robot: Robot) -> tuple[Array, Array]:
    """w1 = r1/(r1+r2), w2 = r2/(r1+r2), and 1/2, 1/2 when r1 + r2 = 0.

    NOTE: double-where so that values *and* gradients stay finite at r1 = r2 = 0.
    """
    rs = robot.r1 + robot.r2
    ok = rs > 0
    safe = jnp.where(ok, rs, 1.0)
    w1 = jnp.where(ok, robot.r1 / safe, 0.5)
    return w1, 1.0 - w1


def psi_matrix(robot: Robot) -> Float[Array, "9 7"]:
    """G with psi = G q: the 7 absolute angles followed by the two bar angles g1, g2."""
    w1, w2 = knee_weights(robot)
    z = jnp.zeros_like(w1)
    top = jnp.eye(7, dtype=w1.dtype)
    g1 = jnp.stack([z, w1, w2, z, z, z, z])
    g2 = jnp.stack([z, z, z, w2, w1, z, z])
    return jnp.concatenate([top, g1[None], g2[None]], axis=0)


def point_table(robot: Robot) -> tuple[Float[Array, "P 9"], Float[Array, "P 9"]]:
    """Coefficients (cu, cv) of every point of `POINTS` relative to the hip (module doc)."""
    r = robot
    R = r.r1 + r.r2
    l1p = r.tibia_length - r.r1  # l1'
    l2p = r.thigh_length - r.r2  # l2'
    hp, lp, Lp = r.ankle_height, r.heel_to_ankle, r.foot_length
    sx, sz = r.foot_com_x, r.foot_com_z
    tib = r.tibia_length - r.tibia_com  # tibia CoM from the ankle
    zero = jnp.zeros_like(R)

    def row(**terms):
        """terms like u2=-l2p, v0=sx: coefficient of u(psi_2), v(psi_0)."""
        coef = {"u": [zero] * N_PSI, "v": [zero] * N_PSI}
        for key, val in terms.items():
            coef[key[0]][int(key[1:])] = coef[key[0]][int(key[1:])] + val
        return jnp.stack(coef["u"]), jnp.stack(coef["v"])

    # Support leg, from the hip down: H - l2' u(q2) - R u(g1) - l1' u(q1) = A1.
    a1 = dict(u2=-l2p, u7=-R, u1=-l1p)
    # Swing leg: H - l2' u(q3) - R u(g2) - l1' u(q4) = A2.
    a2 = dict(u3=-l2p, u8=-R, u4=-l1p)

    def plus(base, **more):
        out = dict(base)
        for k, v in more.items():
            out[k] = out.get(k, 0.0) + v
        return out

    rows = {
        "com_foot0": plus(a1, v0=sx, u0=sz - hp),
        "com_tibia1": plus(a1, u1=tib),
        "com_thigh2": dict(u2=-r.thigh_com),
        "com_thigh3": dict(u3=-r.thigh_com),
        "com_tibia4": plus(a2, u4=tib),
        "com_foot5": plus(a2, v5=sx, u5=sz - hp),
        "com_trunk6": dict(u6=r.trunk_com),
        "ankle0": a1,
        "knee_c1": dict(u2=-l2p, u7=-R),
        "knee_c2": dict(u2=-l2p),
        "hip": {},
        "knee_c2_swing": dict(u3=-l2p),
        "knee_c1_swing": dict(u3=-l2p, u8=-R),
        "ankle5": a2,
        "trunk_top": dict(u6=r.trunk_length),
        "sole0": plus(a1, u0=-hp),
        "heel0": plus(a1, v0=-lp, u0=-hp),
        "toe0": plus(a1, v0=Lp - lp, u0=-hp),
        "sole5": plus(a2, u5=-hp),
        "heel5": plus(a2, v5=-lp, u5=-hp),
        "toe5": plus(a2, v5=Lp - lp, u5=-hp),
    }
    cu, cv = zip(*(row(**rows[name]) for name in POINTS), strict=True)
    return jnp.stack(cu), jnp.stack(cv)


class PointKinematics(NamedTuple):
    """Positions, velocities and accelerations of points, each (P, 2) as (x, z) [m, m/s, m/s^2]."""

    pos: Float[Array, "P 2"]
    vel: Float[Array, "P 2"]
    acc: Float[Array, "P 2"]


def _basis(psi):
    s, c = jnp.sin(psi), jnp.cos(psi)
    U = jnp.stack([-s, c], axis=-1)  # u(psi_k), (9, 2)
    V = jnp.stack([c, s], axis=-1)  # v(psi_k)
    return U, V


def relative_kinematics(table, G, q, dq, ddq) -> PointKinematics:
    """Kinematics of every table point relative to the hip (the hip's own motion excluded).

    `table` = point_table(robot), `G` = psi_matrix(robot); q, dq, ddq are the 7 angles.
    """
    cu, cv = table
    psi, dpsi, ddpsi = G @ q, G @ dq, G @ ddq
    U, V = _basis(psi)
    # d/dt u = -v dpsi, d/dt v = u dpsi; second derivatives add the centripetal terms.
    dU, dV = -V * dpsi[:, None], U * dpsi[:, None]
    w2 = (dpsi**2)[:, None]
    ddU = -V * ddpsi[:, None] - U * w2
    ddV = U * ddpsi[:, None] - V * w2
    return PointKinematics(cu @ U + cv @ V, cu @ dU + cv @ dV, cu @ ddU + cv @ ddV)


def point_jacobian(table, G, q) -> Float[Array, "P 2 7"]:
    """d(point - hip)/dq for every table point, (P, 2, 7)."""
    cu, cv = table
    U, V = _basis(G @ q)
    # d u(psi_k)/d psi_k = -v(psi_k), d v/d psi_k = u(psi_k).
    jpsi = -cu[:, None, :] * V.T[None] + cv[:, None, :] * U.T[None]  # (P, 2, 9)
    return jpsi @ G


def points(robot: Robot, X: Float[Array, "9"]) -> dict[str, Float[Array, "2"]]:
    """Positions (x, z) [m] of every named point for the 9 coordinates X = [q0..q6, xH, zH]."""
    check_single(robot)
    X = jnp.asarray(X)
    q, hip = X[:7], X[7:9]
    rel = relative_kinematics(point_table(robot), psi_matrix(robot), q, q * 0, q * 0).pos
    return {name: hip + rel[i] for i, name in enumerate(POINTS)}


def support_hip(table, G, q, dq, ddq):
    """Hip position, velocity, acceleration when the support sole point O0 is fixed at the
    origin (the single-support phase), plus the relative kinematics of all points."""
    rel = relative_kinematics(table, G, q, dq, ddq)
    i = IDX["sole0"]
    return -rel.pos[i], -rel.vel[i], -rel.acc[i], rel


def ssp_coordinates(robot: Robot, q, dq=None):
    """X (9,) and, if dq is given, dX (9,) of the SSP state with O0 at the origin."""
    check_single(robot)
    q = jnp.asarray(q)
    dq = jnp.zeros_like(q) if dq is None else jnp.asarray(dq)
    hip, dhip, _, _ = support_hip(point_table(robot), psi_matrix(robot), q, dq, dq * 0)
    return jnp.concatenate([q, hip]), jnp.concatenate([dq, dhip])


# --------------------------------------------------------------------------------------
# Inverse geometry of one leg.


class LegIK(NamedTuple):
    """Inverse geometry of one leg: tibia and thigh absolute angles [rad], the knee angle
    thigh - tibia (>= 0, bent forward), and how far the hip was out of reach [m] (0 when
    reachable; otherwise the returned posture is the closest reachable one)."""

    tibia: Array
    thigh: Array
    knee: Array
    out_of_reach: Array


def _leg_vector(l1p, l2p, R, w1, w2, phi):
    """Hip minus ankle, in the tibia frame, for knee angle phi (MODEL.md 2)."""
    x = -(R * jnp.sin(w2 * phi) + l2p * jnp.sin(phi))
    z = l1p + R * jnp.cos(w2 * phi) + l2p * jnp.cos(phi)
    return x, z


def _sinc(x):
    """sin(x)/x, smooth and finite at 0."""
    return jnp.sinc(x / jnp.pi)


def leg_inverse_geometry(robot: Robot, hip_minus_ankle: Float[Array, "2"], newton_steps=6):
    """Tibia and thigh angles placing the hip at `hip_minus_ankle` = (dx, dz) from the ankle.

    Works for CK and RK with any r1, r2, l1, l2. The squared leg length as a function of
    c = cos(knee) is monotone, linear for CK and nearly so for RK: Newton's method in c,
    started from the CK closed form, converges in a few steps (exact in one for CK). Out
    of reach (too far or too close) it returns the closest reachable posture (the leg
    straight, or folded) and the distance in `out_of_reach`; never NaN.
    """
    check_single(robot)
    dx, dz = hip_minus_ankle[0], hip_minus_ankle[1]
    l1, l2 = robot.tibia_length, robot.thigh_length
    l1p, l2p, R = l1 - robot.r1, l2 - robot.r2, robot.r1 + robot.r2
    w1, w2 = knee_weights(robot)

    d2 = dx**2 + dz**2
    d_ok = d2 > 0
    d = jnp.where(d_ok, jnp.sqrt(jnp.where(d_ok, d2, 1.0)), 0.0)
    fx, fz = _leg_vector(l1p, l2p, R, w1, w2, jnp.pi)
    d_max = l1p + R + l2p
    d_min = jnp.sqrt(fx**2 + fz**2)
    out = jnp.maximum(d - d_max, 0.0) + jnp.maximum(d_min - d, 0.0)
    dc = jnp.clip(d, d_min, d_max)

    def safe_arccos(c):
        # NOTE: arccos has infinite slope at c = +-1 (straight or folded knee); clipping
        # keeps gradients finite there, at a knee-angle error below 2e-7 rad.
        return jnp.arccos(jnp.clip(c, -1.0 + 1e-14, 1.0 - 1e-14))

    def f_and_df(c):
        phi = safe_arccos(c)
        x, z = _leg_vector(l1p, l2p, R, w1, w2, phi)
        s = _sinc(phi)
        safe_s = jnp.where(s > 1e-6, s, 1e-6)
        # d/dc cos(w phi) = w^2 sinc(w phi) / sinc(phi)
        df = 2 * (
            l1p * l2p
            + l1p * R * w2**2 * _sinc(w2 * phi) / safe_s
            + R * l2p * w1**2 * _sinc(w1 * phi) / safe_s
        )
        return x**2 + z**2 - dc**2, df

    c = jnp.clip((dc**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    for _ in range(newton_steps):
        f, df = f_and_df(c)
        c = jnp.clip(c - f / df, -1.0, 1.0)
    phi = safe_arccos(c)
    x, z = _leg_vector(l1p, l2p, R, w1, w2, phi)
    # direction of the hip from the ankle, and of the leg vector in the tibia frame
    beta = jnp.arctan2(-jnp.where(d_ok, dx, 0.0), jnp.where(d_ok, dz, 1.0))
    delta = jnp.arctan2(-x, z)
    tibia = beta - delta
    return LegIK(tibia=tibia, thigh=tibia + phi, knee=phi, out_of_reach=out)
