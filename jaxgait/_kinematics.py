"""Forward and inverse kinematics of the planar biped, one code path for CK and RK knees.

NOTE: every point of the robot is written as
    P = H + sum_k cu[k] u(ang_k) + cv[k] v(ang_k),
with u(a) = (-sin a, cos a) (the link direction of docs/model.md §1), v(a) = (cos a, sin a)
(the sole direction of a foot), and the angle basis ang = [q0..q6, g1, g2], where the
rolling-knee bar angles g1 = w1 q1 + w2 q2 and g2 = w1 q4 + w2 q3, w_i = r_i / (r1 + r2)
(docs/model.md §2). The coefficients depend only on the robot; which (point, angle) pairs
are non-zero is fixed, so a point's table is a short static list of terms and every
position, velocity, acceleration and Jacobian is unrolled into scalar arithmetic.
Under vmap that is elementwise work XLA fuses into a few loops (docs/dynamics.md and
benchmarks/NOTES.md give the measured effect). CK is r1 = r2 = 0: the bar has zero
length and w = 1/2.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._fusion import materialize
from ._robot import Robot, check_single
from ._trig import sincos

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
COMS = POINTS[:7]  # body i's CoM
COM_ROWS = tuple(range(7))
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


def _angles(G, q):
    """The angle basis ang (9 scalars) from q (7,) and the knee weights G = (w1, w2)."""
    w1, w2 = G
    qs = [q[i] for i in range(7)]
    return qs + [w1 * qs[1] + w2 * qs[2], w1 * qs[4] + w2 * qs[3]]


def _to_q(G, d_ang):
    """Chain rule: a row over ang (9 entries, None = 0) -> a row over q (7 entries)."""
    w1, w2 = G
    out = list(d_ang[:7])

    def add(i, x):
        out[i] = x if out[i] is None else out[i] + x

    if d_ang[G1] is not None:
        add(1, w1 * d_ang[G1])
        add(2, w2 * d_ang[G1])
    if d_ang[G2] is not None:
        add(4, w1 * d_ang[G2])
        add(3, w2 * d_ang[G2])
    return out


Table = dict  # point name -> tuple of (angle index k, "u" | "v", coefficient)


def point_table(robot: Robot) -> Table:
    """The terms (k, kind, coefficient) of every point of `POINTS` relative to the hip."""
    r = robot
    R = r.r1 + r.r2
    l1p = r.tibia_length - r.r1  # l1'
    l2p = r.thigh_length - r.r2  # l2'
    hp, lp, Lp = r.ankle_height, r.heel_to_ankle, r.foot_length
    sx, sz = r.foot_com_x, r.foot_com_z
    tib = r.tibia_length - r.tibia_com  # tibia CoM from the ankle
    # Support leg, from the hip down: H - l2' u(q2) - R u(g1) - l1' u(q1) = A1.
    a1 = ((2, "u", -l2p), (G1, "u", -R), (1, "u", -l1p))
    # Swing leg: H - l2' u(q3) - R u(g2) - l1' u(q4) = A2.
    a2 = ((3, "u", -l2p), (G2, "u", -R), (4, "u", -l1p))

    def foot(ankle, k, x, z):  # the point (x, z) of foot k's frame (origin at its ankle)
        return ankle + ((k, "v", x), (k, "u", z))

    return {
        "com_foot0": foot(a1, 0, sx, sz - hp),
        "com_tibia1": a1[:2] + ((1, "u", tib - l1p),),
        "com_thigh2": ((2, "u", -r.thigh_com),),
        "com_thigh3": ((3, "u", -r.thigh_com),),
        "com_tibia4": a2[:2] + ((4, "u", tib - l1p),),
        "com_foot5": foot(a2, 5, sx, sz - hp),
        "com_trunk6": ((6, "u", r.trunk_com),),
        "ankle0": a1,
        "knee_c1": a1[:2],
        "knee_c2": a1[:1],
        "hip": (),
        "knee_c2_swing": a2[:1],
        "knee_c1_swing": a2[:2],
        "ankle5": a2,
        "trunk_top": ((6, "u", r.trunk_length),),
        "sole0": foot(a1, 0, 0.0, -hp),
        "heel0": foot(a1, 0, -lp, -hp),
        "toe0": foot(a1, 0, Lp - lp, -hp),
        "sole5": foot(a2, 5, 0.0, -hp),
        "heel5": foot(a2, 5, -lp, -hp),
        "toe5": foot(a2, 5, Lp - lp, -hp),
    }


class PointKinematics(NamedTuple):
    """Positions, velocities and accelerations of points, each (P, 2) as (x, z) [m, m/s, m/s^2]."""

    pos: Float[Array, "P 2"]
    vel: Float[Array, "P 2"]
    acc: Float[Array, "P 2"]


class _Trig:
    """sin and cos of the angle basis (lists of scalars), and their negations, each
    negated once where first asked for (`_unit`)."""

    def __init__(self, s: list, c: list):
        self.s, self.c = s, c
        self._neg: dict = {}

    def neg(self, which: str, k: int):
        key = (which, k)
        if key not in self._neg:
            self._neg[key] = -(self.s if which == "s" else self.c)[k]
        return self._neg[key]


def _trig(ang):
    sc = [sincos(a) for a in ang]
    return _Trig([x[0] for x in sc], [x[1] for x in sc])


def _unit(trig, k, kind):
    """(x, z) of u(ang_k) or v(ang_k), and of its derivative d/dang_k."""
    s, c = trig.s[k], trig.c[k]
    if kind == "u":  # u = (-s, c), u' = -v = (-c, -s)
        return (trig.neg("s", k), c), (trig.neg("c", k), trig.neg("s", k))
    return (c, s), (trig.neg("s", k), c)  # v = (c, s), v' = u


def _kin_point(terms, trig, dang, ddang, pos=True, vel=True, acc=True):
    """pos, vel, acc (each an (x, z) pair of scalars, or None where not asked for) of
    one point, unrolled: a caller that needs one of them traces only its operations."""
    px = pz = vx = vz = ax = az = 0.0
    for k, kind, coef in terms:
        (ex, ez), (dx, dz) = _unit(trig, k, kind)
        w, al = dang[k], ddang[k]
        if pos:
            px, pz = px + coef * ex, pz + coef * ez
        if vel:
            cw = coef * w
            vx, vz = vx + cw * dx, vz + cw * dz
        if acc:
            cw2 = coef * w * w
            # d2/dt2 e(ang) = e'(ang) ddang - e(ang) dang^2  (e'' = -e for u and v)
            ax, az = ax + coef * al * dx - cw2 * ex, az + coef * al * dz - cw2 * ez
    return (px, pz) if pos else None, (vx, vz) if vel else None, (ax, az) if acc else None


def _stack_pairs(pairs, like):
    z = jnp.zeros_like(like)
    return jnp.stack([jnp.stack([z + x, z + y]) for x, y in pairs])


def relative_kinematics(table, G, q, dq, ddq, names=POINTS) -> PointKinematics:
    """Kinematics of the named points relative to the hip (the hip's own motion excluded).

    `table` = point_table(robot), `G` = knee_weights(robot); q, dq, ddq are the 7 angles.
    """
    trig = _trig(_angles(G, q))
    dang, ddang = _angles(G, dq), _angles(G, ddq)
    out = [_kin_point(table[n], trig, dang, ddang) for n in names]
    return PointKinematics(*(_stack_pairs([o[i] for o in out], q[0]) for i in range(3)))


def _jacobian_rows(terms, trig, G):
    """d(point - hip)/dq as two rows (x, z) of 7 entries each (None = 0)."""
    jx, jz = [None] * N_PSI, [None] * N_PSI
    for k, kind, coef in terms:
        _, (dx, dz) = _unit(trig, k, kind)
        jx[k] = coef * dx if jx[k] is None else jx[k] + coef * dx
        jz[k] = coef * dz if jz[k] is None else jz[k] + coef * dz
    return _to_q(G, jx), _to_q(G, jz)


def points(robot: Robot, X: Float[Array, "9"]) -> dict[str, Float[Array, "2"]]:
    """Positions (x, z) [m] of every named point for the 9 coordinates X = [q0..q6, xH, zH]."""
    check_single(robot)
    X = jnp.asarray(X)
    q, hip = X[:7], X[7:9]
    rel = relative_kinematics(point_table(robot), knee_weights(robot), q, q * 0, q * 0).pos
    return {name: hip + rel[i] for i, name in enumerate(POINTS)}


def support_hip(table, G, q, dq, ddq, names=POINTS):
    """Hip position, velocity, acceleration when the support sole point O0 is fixed at the
    origin (the single-support phase), plus the relative kinematics of the named points
    (which must include "sole0")."""
    rel = relative_kinematics(table, G, q, dq, ddq, names)
    i = names.index("sole0")
    return -rel.pos[i], -rel.vel[i], -rel.acc[i], rel


def ssp_coordinates(robot: Robot, q, dq=None):
    """X (9,) and, if dq is given, dX (9,) of the SSP state with O0 at the origin."""
    check_single(robot)
    q = jnp.asarray(q)
    dq = jnp.zeros_like(q) if dq is None else jnp.asarray(dq)
    hip, dhip, _, _ = support_hip(point_table(robot), knee_weights(robot), q, dq, dq * 0)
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
    slack: Array  # signed, smooth: min(d_max - d, d - d_min) [m], > 0 inside the reach


# cos(sqrt y) and sin(sqrt y) / sqrt y as power series in y: entire functions, so the
# knee angle can be solved for in u = phi^2 without arccos, sqrt or a division by sin
# (truncation below 3e-16 on y in [0, pi^2], the whole knee range).
_N_SERIES = 14
_COS_SERIES = tuple((-1.0) ** n / math.factorial(2 * n) for n in range(_N_SERIES))
_SIN_SERIES = tuple((-1.0) ** n / math.factorial(2 * n + 1) for n in range(_N_SERIES))


def _cos_sqrt(y):
    """(cos sqrt(y), sin sqrt(y) / sqrt(y)) for 0 <= y <= pi^2, by Horner."""
    c, s = _COS_SERIES[-1], _SIN_SERIES[-1]
    for a, b in zip(_COS_SERIES[-2::-1], _SIN_SERIES[-2::-1], strict=True):
        c, s = a + y * c, b + y * s
    return c, s


def _leg_terms(l1p, l2p, R, w1, w2, u):
    """The leg vector (docs/model.md §2) for a knee angle phi = sqrt(u): (x / phi, z), the
    squared length |(x, z)|^2 and its derivative d/du (< 0 for 0 <= u < pi^2).

    x = -(R sin(w2 phi) + l2' sin(phi)),  z = l1' + R cos(w2 phi) + l2' cos(phi),
    |(x, z)|^2 = l1'^2 + R^2 + l2'^2 + 2 l1' R cos(w2 phi) + 2 l1' l2' cos(phi)
                 + 2 R l2' cos(w1 phi).
    """
    c, s = _cos_sqrt(u)
    c2, s2 = _cos_sqrt(w2 * w2 * u)
    c1, s1 = _cos_sqrt(w1 * w1 * u)
    x_over_phi = -(R * w2 * s2 + l2p * s)
    z = l1p + R * c2 + l2p * c
    f = l1p**2 + R**2 + l2p**2 + 2 * (l1p * R * c2 + l1p * l2p * c + R * l2p * c1)
    df = -(l1p * R * w2**2 * s2 + l1p * l2p * s + R * l2p * w1**2 * s1)
    return x_over_phi, z, f, df


@functools.partial(jax.custom_jvp, nondiff_argnums=(8,))
def _knee_u(l1p, l2p, R, w1, w2, l1, l2, dc2, newton_steps):
    """u = phi^2 with |leg vector(phi)|^2 = dc2 (dc2 within the reach), by Newton's method.

    NOTE: the derivative is the implicit one, -dF / (dF/du) of the residual F = f(u) - dc2
    at the solution, instead of autodiff through the iterations (a smaller graph: the
    gradient of C_E compiled in less time, at the same values to rounding)."""
    u_max = jnp.pi**2
    # seed: CK's knee phi = 2 arcsin(t), t^2 = (1 - cos phi) / 2, from the series
    # arcsin(t)^2 = t^2 + t^4/3 + 8 t^6/45 + ... for t^2 <= 1/2, and otherwise
    # phi = pi - 2 arcsin(x), x = sqrt(1 - t^2), arcsin(x) = x + x^3/6 + 3 x^5/40 + ...
    t2 = jnp.clip(((l1 + l2) ** 2 - dc2) / (4 * l1 * l2), 0.0, 1.0)
    u_small = 4 * t2 * (1 + t2 * (1 / 3 + t2 * (8 / 45 + t2 * (4 / 35 + t2 * (128 / 1575)))))
    x2 = 1.0 - t2
    x = jnp.sqrt(jnp.maximum(x2, 0.0))
    arcsin_x = x * (1 + x2 * (1 / 6 + x2 * (3 / 40 + x2 * (5 / 112 + x2 * (35 / 1152)))))
    u = jnp.where(t2 <= 0.5, u_small, (jnp.pi - 2 * arcsin_x) ** 2)
    for _ in range(newton_steps):
        _, _, f, df = _leg_terms(l1p, l2p, R, w1, w2, u)
        u = jnp.clip(u - (f - dc2) / jnp.minimum(df, -1e-12), 0.0, u_max)
    return u


@_knee_u.defjvp
def _knee_u_jvp(newton_steps, primals, tangents):
    u = _knee_u(*primals, newton_steps)
    l1p, l2p, R, w1, w2, _, _, dc2 = primals
    dl1p, dl2p, dR, dw1, dw2, _, _, ddc2 = tangents

    def residual(l1p, l2p, R, w1, w2, dc2):
        return _leg_terms(l1p, l2p, R, w1, w2, u)[2] - dc2

    _, dF = jax.jvp(residual, (l1p, l2p, R, w1, w2, dc2), (dl1p, dl2p, dR, dw1, dw2, ddc2))
    df = _leg_terms(l1p, l2p, R, w1, w2, u)[3]
    return u, -dF / jnp.minimum(df, -1e-12)


def leg_inverse_geometry(robot: Robot, hip_minus_ankle: Float[Array, "2"], newton_steps=5):
    """Tibia and thigh angles placing the hip at `hip_minus_ankle` = (dx, dz) from the ankle.

    Works for CK and RK with any r1, r2, l1, l2. NOTE: the squared leg length is an even
    function of the knee angle phi, so it is solved for in u = phi^2, where it is smooth,
    decreasing and convex on [0, pi^2] (power series, `_leg_terms`): Newton's method,
    started from the CK closed form (its arcsin from a short series), converges to
    rounding in 4 steps up to 2.5 rad and in 5 (the default) up to nearly folded
    (tests/test_robot_kinematics.py). The
    arithmetic is multiplications and additions (no arccos, no sin/cos), which XLA fuses
    into a couple of kernels (benchmarks/NOTES.md). Out of reach (too far
    or too close) it returns the closest reachable posture (the leg straight, or folded)
    and the distance in `out_of_reach`; never NaN.
    """
    check_single(robot)
    dx, dz = hip_minus_ankle[0], hip_minus_ankle[1]
    l1, l2 = robot.tibia_length, robot.thigh_length
    l1p, l2p, R = l1 - robot.r1, l2 - robot.r2, robot.r1 + robot.r2
    w1, w2 = knee_weights(robot)
    u_max = jnp.pi**2

    d2 = dx**2 + dz**2
    d_ok = d2 > 0
    d = jnp.where(d_ok, jnp.sqrt(jnp.where(d_ok, d2, 1.0)), 0.0)
    _, _, f_pi, _ = _leg_terms(l1p, l2p, R, w1, w2, u_max)
    d_max = l1p + R + l2p
    d_min = jnp.sqrt(jnp.maximum(f_pi, 0.0))
    out = jnp.maximum(d - d_max, 0.0) + jnp.maximum(d_min - d, 0.0)
    dc2 = jnp.clip(d, d_min, d_max) ** 2

    u = _knee_u(l1p, l2p, R, w1, w2, l1, l2, dc2, newton_steps)
    u = materialize(u)  # computed once: every output below reads it
    phi = jnp.sqrt(jnp.maximum(u, 1e-28))  # finite derivative at u = 0 (straight)
    x_over_phi, z, _, _ = _leg_terms(l1p, l2p, R, w1, w2, u)
    # direction of the hip from the ankle, and of the leg vector in the tibia frame
    beta = jnp.arctan2(-jnp.where(d_ok, dx, 0.0), jnp.where(d_ok, dz, 1.0))
    delta = jnp.arctan2(-x_over_phi * phi, z)
    tibia = beta - delta
    slack = jnp.minimum(d_max - d, d - d_min)
    return LegIK(tibia=tibia, thigh=tibia + phi, knee=phi, out_of_reach=out, slack=slack)
