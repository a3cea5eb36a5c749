"""Forward and inverse kinematics of the planar biped in array form, one code path for CK
and RK knees.

Every point of the robot is, relative to the hip H (docs/model.md §2),

    P - H = sum_k  cu[P, k] u(ang_k) + cv[P, k] v(ang_k),

with u(a) = (-sin a, cos a) (a link's direction), v(a) = (cos a, sin a) (a sole's
direction) and the angle basis ang = W q (9,): the seven absolute angles and the rolling
knees' bar angles g1 = w1 q1 + w2 q2, g2 = w1 q4 + w2 q3, w_i = r_i / (r1 + r2). The
coefficients are linear in the robot's lengths, so the whole table is one product of a
constant pattern (`_PATTERN`, built once from `_TERMS`) with the vector of lengths, and
every position, velocity, acceleration and Jacobian is a product of that table with the
9 x 2 arrays of the angles' unit vectors: the traced program does not grow with the
number of points. CK is r1 = r2 = 0: the bar has zero length and w = 1/2.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._runtime.form import array_form
from .robot import Robot, check_single
from .trig import sincos

N_ANG = 9  # angle basis: q0..q6, g1, g2
G1, G2 = 7, 8

# Robot fields the kinematic table is linear in, in this order.
LENGTHS = ("tibia_length", "thigh_length", "r1", "r2", "ankle_height", "heel_to_ankle",
           "foot_length", "foot_com_x", "foot_com_z", "tibia_com", "thigh_com", "trunk_com",
           "trunk_length")  # fmt: skip
_L = {name: i for i, name in enumerate(LENGTHS)}


def _lin(**coefs) -> np.ndarray:
    """A linear form over `LENGTHS` (a vector of coefficients)."""
    out = np.zeros(len(LENGTHS))
    for name, c in coefs.items():
        out[_L[name]] = c
    return out


# The leg from the hip down: H - l2' u(thigh) - R u(bar) - l1' u(tibia) = ankle, with
# l1' = l1 - r1, l2' = l2 - r2, R = r1 + r2 (docs/model.md §2).
_L2P = _lin(thigh_length=-1.0, r2=1.0)  # -l2'
_RR = _lin(r1=-1.0, r2=-1.0)  # -R
_L1P = _lin(tibia_length=-1.0, r1=1.0)  # -l1'


def _leg(thigh, bar, tibia, upto=3):
    return (("u", thigh, _L2P), ("u", bar, _RR), ("u", tibia, _L1P))[:upto]


def _foot(leg, k, x, z):  # the point (x, z) of foot k's frame (origin at its ankle)
    return leg + (("v", k, x), ("u", k, z))


_A1, _A2 = _leg(2, G1, 1), _leg(3, G2, 4)
_HP = _lin(ankle_height=-1.0)
_TOE = _lin(foot_length=1.0, heel_to_ankle=-1.0)
_FOOT_COM = (_lin(foot_com_x=1.0), _lin(foot_com_z=1.0, ankle_height=-1.0))
_TIBIA_COM = _lin(r1=1.0, tibia_com=-1.0)  # l1 - tibia_com - l1' along the tibia
_ZERO = _lin()

# Points of the kinematic table, in this order: (name, terms (kind, angle, linear form)).
_TERMS = (
    ("com_foot0", _foot(_A1, 0, *_FOOT_COM)),
    ("com_tibia1", _leg(2, G1, 1, 2) + (("u", 1, _TIBIA_COM),)),
    ("com_thigh2", (("u", 2, _lin(thigh_com=-1.0)),)),
    ("com_thigh3", (("u", 3, _lin(thigh_com=-1.0)),)),
    ("com_tibia4", _leg(3, G2, 4, 2) + (("u", 4, _TIBIA_COM),)),
    ("com_foot5", _foot(_A2, 5, *_FOOT_COM)),
    ("com_trunk6", (("u", 6, _lin(trunk_com=1.0)),)),
    ("ankle0", _A1),  # support ankle A1
    ("knee_c1", _leg(2, G1, 1, 2)),  # support knee: centre of the tibia's rolling surface
    ("knee_c2", _leg(2, G1, 1, 1)),  # support knee: centre of the thigh's rolling surface
    ("hip", ()),
    ("knee_c2_swing", _leg(3, G2, 4, 1)),
    ("knee_c1_swing", _leg(3, G2, 4, 2)),
    ("ankle5", _A2),  # swing ankle A2
    ("trunk_top", (("u", 6, _lin(trunk_length=1.0)),)),
    ("sole0", _foot(_A1, 0, _ZERO, _HP)),  # support sole point O0 (below the ankle)
    ("heel0", _foot(_A1, 0, _lin(heel_to_ankle=-1.0), _HP)),
    ("toe0", _foot(_A1, 0, _TOE, _HP)),
    ("sole5", _foot(_A2, 5, _ZERO, _HP)),  # swing sole point O5
    ("heel5", _foot(_A2, 5, _lin(heel_to_ankle=-1.0), _HP)),
    ("toe5", _foot(_A2, 5, _TOE, _HP)),
)
POINTS = tuple(name for name, _ in _TERMS)
IDX = {name: i for i, name in enumerate(POINTS)}
COMS = POINTS[:7]  # body i's CoM; body i turns with q_i (for RK too)


def _pattern() -> np.ndarray:
    """(points, 2 N_ANG, lengths): table[P, k] = pattern[P, k] @ lengths, columns 0..8 the
    u(ang_k) terms and 9..17 the v(ang_k) terms."""
    out = np.zeros((len(POINTS), 2 * N_ANG, len(LENGTHS)))
    for i, (_, terms) in enumerate(_TERMS):
        for kind, k, form in terms:
            out[i, k + (N_ANG if kind == "v" else 0)] += form
    return out


_PATTERN = _pattern()

# ang = W q, W = _W0 + w1 _W1 + w2 _W2 (the knee weights of `knee_weights`)
_W0 = np.eye(N_ANG, 7)
_W1 = np.zeros((N_ANG, 7))
_W2 = np.zeros((N_ANG, 7))
_W1[G1, 1] = _W1[G2, 4] = 1.0
_W2[G1, 2] = _W2[G2, 3] = 1.0


def knee_weights(robot: Robot) -> tuple[Array, Array]:
    """w1 = r1/(r1+r2), w2 = r2/(r1+r2), and 1/2, 1/2 when r1 + r2 = 0.

    NOTE: double-where so that values *and* gradients stay finite at r1 = r2 = 0.
    """
    rs = robot.r1 + robot.r2
    ok = rs > 0
    safe = jnp.where(ok, rs, 1.0)
    w1 = jnp.where(ok, robot.r1 / safe, 0.5)
    return w1, 1.0 - w1


class Tables(NamedTuple):
    """The robot's kinematic table for a set of points: `coef` (P, 18), the u and v
    coefficients of each point over the angle basis, and `basis` W (9, 7), ang = W q."""

    coef: Float[Array, "P 18"]
    basis: Float[Array, "9 7"]


def tables(robot: Robot, names=POINTS) -> Tables:
    """The kinematic table of the named points (docs/model.md §2)."""
    lengths = jnp.stack([getattr(robot, n) for n in LENGTHS])
    rows = np.array([IDX[n] for n in names], dtype=int)
    w1, w2 = knee_weights(robot)
    return Tables(jnp.asarray(_PATTERN[rows]) @ lengths, _W0 + w1 * _W1 + w2 * _W2)


class Frames(NamedTuple):
    """The unit vectors of the angle basis stacked as (18, 2) (u rows, then v rows) and
    their first and second time derivatives: a point's position, velocity and
    acceleration relative to the hip are `coef @ pos`, `coef @ vel`, `coef @ acc`.
    `du`, `dv` (9, 2): d u_k / d ang_k = -v_k and d v_k / d ang_k = u_k."""

    pos: Array
    vel: Array
    acc: Array
    du: Array  # (9, 2): u'(ang_k)
    dv: Array  # (9, 2): v'(ang_k)


def frames(basis, q, dq=None, ddq=None) -> Frames:
    """`Frames` at the angles q (7,) with rates dq and accelerations ddq (None: not asked
    for, left None)."""
    ang = basis @ q
    s, c = sincos(ang)
    u = jnp.stack([-s, c], axis=-1)
    v = jnp.stack([c, s], axis=-1)
    du, dv = -v, u
    pos = jnp.concatenate([u, v])
    vel = acc = None
    if dq is not None:
        w = jnp.tile(basis @ dq, 2)[:, None]  # the rate of each row's angle
        dpos = jnp.concatenate([du, dv])
        vel = dpos * w
        if ddq is not None:
            al = jnp.tile(basis @ ddq, 2)[:, None]
            # d2/dt2 e(ang) = e'(ang) ddang - e(ang) dang^2 (e'' = -e for u and v)
            acc = dpos * al - pos * (w * w)
    return Frames(pos, vel, acc, du, dv)


def jacobian(coef, basis, fr: Frames) -> Float[Array, "P 2 7"]:
    """d(point - hip)/dq of each row of `coef` (P, 18): (P, 2, 7)."""
    j_ang = (coef[:, :N_ANG, None] * fr.du) + (coef[:, N_ANG:, None] * fr.dv)  # (P, 9, 2)
    return jnp.einsum("pkc,kj->pcj", j_ang, basis)


def joint_force(coef, basis, fr: Frames, force) -> Float[Array, "7"]:
    """sum_P J_P^T f_P over q (7,): the generalised force of the forces f (P, 2) applied
    at the rows of `coef`, without forming the Jacobians."""
    g = coef.T @ force  # (18, 2)
    tau_ang = jnp.sum(g[:N_ANG] * fr.du + g[N_ANG:] * fr.dv, axis=-1)
    return tau_ang @ basis


def points(robot: Robot, X: Float[Array, "9"]) -> dict[str, Float[Array, "2"]]:
    """Positions (x, z) [m] of every named point for the 9 coordinates X = [q0..q6, xH, zH]."""
    check_single(robot)
    X = jnp.asarray(X)
    tab = tables(robot)
    rel = tab.coef @ frames(tab.basis, X[:7]).pos
    pos = X[7:9] + rel
    return {name: pos[i] for i, name in enumerate(POINTS)}


def ssp_coordinates(robot: Robot, q, dq=None):
    """X (9,) and, if dq is given, dX (9,) of the SSP state with O0 at the origin."""
    check_single(robot)
    q = jnp.asarray(q)
    dq = jnp.zeros_like(q) if dq is None else jnp.asarray(dq)
    tab = tables(robot, ("sole0",))
    fr = frames(tab.basis, q, dq)
    hip, dhip = -(tab.coef @ fr.pos)[0], -(tab.coef @ fr.vel)[0]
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
_COS_SERIES = np.array([(-1.0) ** n / math.factorial(2 * n) for n in range(_N_SERIES)])
_SIN_SERIES = np.array([(-1.0) ** n / math.factorial(2 * n + 1) for n in range(_N_SERIES)])
_SERIES = np.stack([_COS_SERIES, _SIN_SERIES], axis=-1)  # (n, 2)


def _cos_sqrt(y):
    """(cos sqrt(y), sin sqrt(y) / sqrt(y)) for 0 <= y <= pi^2, elementwise, by Horner
    over both series at once (a last axis of 2)."""
    y = y[..., None]
    acc = _SERIES[-1] + 0.0 * y
    for coefs in _SERIES[-2::-1]:
        acc = coefs + y * acc
    return acc[..., 0], acc[..., 1]


def _cos_sqrt_scalar(y):
    """`_cos_sqrt` with no added axis: under a batch's vmap, a last axis of 2 would be
    a small axis inside every batch element (the form batched programs avoid)."""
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
    In array form the three series are one array (last axis: phi, w2 phi, w1 phi).
    """
    if array_form():
        scale = jnp.stack([jnp.ones_like(w1), w2 * w2, w1 * w1], axis=-1)
        c3, s3 = _cos_sqrt(u[..., None] * scale)
        c, c2, c1 = c3[..., 0], c3[..., 1], c3[..., 2]
        s, s2, s1 = s3[..., 0], s3[..., 1], s3[..., 2]
    else:  # the batched programs' scalar form (`_runtime/form`)
        (c, s), (c2, s2), (c1, s1) = (_cos_sqrt_scalar(w * w * u) for w in (1.0, w2, w1))
    x_over_phi = -(R * w2 * s2 + l2p * s)
    z = l1p + R * c2 + l2p * c
    f = l1p**2 + R**2 + l2p**2 + 2 * (l1p * R * c2 + l1p * l2p * c + R * l2p * c1)
    df = -(l1p * R * w2**2 * s2 + l1p * l2p * s + R * l2p * w1**2 * s1)
    return x_over_phi, z, f, df


@functools.partial(jax.custom_jvp, nondiff_argnums=(8,))
def _knee_u(l1p, l2p, R, w1, w2, l1, l2, dc2, newton_steps):
    """u = phi^2 with |leg vector(phi)|^2 = dc2 (dc2 within the reach), by Newton's method.

    NOTE: the derivative is the implicit one, -dF / (dF/du) of the residual F = f(u) - dc2
    at the solution, instead of autodiff through the iterations."""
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

    def newton(_, u):
        _, _, f, df = _leg_terms(l1p, l2p, R, w1, w2, u)
        return jnp.clip(u - (f - dc2) / jnp.minimum(df, -1e-12), 0.0, u_max)

    if array_form():  # one traced step
        return jax.lax.fori_loop(0, newton_steps, newton, u)
    for i in range(newton_steps):  # unrolled: a batch's step stays one elementwise kernel
        u = newton(i, u)
    return u


@_knee_u.defjvp
def _knee_u_jvp(newton_steps, primals, tangents):
    u = _knee_u(*primals, newton_steps)
    l1p, l2p, R, w1, w2, _, _, dc2 = primals
    dl1p, dl2p, dR, dw1, dw2, _, _, ddc2 = tangents

    def residual(l1p, l2p, R, w1, w2, dc2):
        _, _, f, df = _leg_terms(l1p, l2p, R, w1, w2, u)
        return f - dc2, df

    (_, df), (dF, _) = jax.jvp(
        residual, (l1p, l2p, R, w1, w2, dc2), (dl1p, dl2p, dR, dw1, dw2, ddc2)
    )
    return u, -dF / jnp.minimum(df, -1e-12)


def leg_inverse_geometry(robot: Robot, hip_minus_ankle: Float[Array, "... 2"], newton_steps=5):
    """Tibia and thigh angles placing the hip at `hip_minus_ankle` = (dx, dz) from the ankle
    (one leg, or several along leading axes: each field then has those axes).

    Works for CK and RK with any r1, r2, l1, l2. NOTE: the squared leg length is an even
    function of the knee angle phi, so it is solved for in u = phi^2, where it is smooth,
    decreasing and convex on [0, pi^2] (power series, `_leg_terms`): Newton's method,
    started from the CK closed form (its arcsin from a short series), converges to
    rounding in 4 steps up to 2.5 rad and in 5 (the default) up to nearly folded
    (tests/test_robot_kinematics.py). Out of reach (too far or too close) it returns the
    closest reachable posture (the leg straight, or folded) and the distance in
    `out_of_reach`; never NaN.
    """
    check_single(robot)
    hip_minus_ankle = jnp.asarray(hip_minus_ankle)
    dx, dz = hip_minus_ankle[..., 0], hip_minus_ankle[..., 1]
    l1, l2 = robot.tibia_length, robot.thigh_length
    l1p, l2p, R = l1 - robot.r1, l2 - robot.r2, robot.r1 + robot.r2
    w1, w2 = knee_weights(robot)
    u_max = jnp.pi**2

    d2 = dx**2 + dz**2
    d_ok = d2 > 0
    d = jnp.where(d_ok, jnp.sqrt(jnp.where(d_ok, d2, 1.0)), 0.0)
    _, _, f_pi, _ = _leg_terms(l1p, l2p, R, w1, w2, u_max + 0.0 * l1)
    d_max = l1p + R + l2p
    d_min = jnp.sqrt(jnp.maximum(f_pi, 0.0))
    out = jnp.maximum(d - d_max, 0.0) + jnp.maximum(d_min - d, 0.0)
    dc2 = jnp.clip(d, d_min, d_max) ** 2

    u = _knee_u(l1p, l2p, R, w1, w2, l1, l2, dc2, newton_steps)
    phi = jnp.sqrt(jnp.maximum(u, 1e-28))  # finite derivative at u = 0 (straight)
    x_over_phi, z, _, _ = _leg_terms(l1p, l2p, R, w1, w2, u)
    # direction of the hip from the ankle, and of the leg vector in the tibia frame
    beta = jnp.arctan2(-jnp.where(d_ok, dx, 0.0), jnp.where(d_ok, dz, 1.0))
    delta = jnp.arctan2(-x_over_phi * phi, z)
    tibia = beta - delta
    slack = jnp.minimum(d_max - d, d - d_min)
    return LegIK(tibia=tibia, thigh=tibia + phi, knee=phi, out_of_reach=out, slack=slack)
