"""One walking step from the 16 gait parameters: splines, start posture, cyclic closure.

docs/model.md §6. Each angle q_i, i = 1..6, is a cubic f_i(s) = sum_j a_ij s^j on
s = t/T in [0, 1/2] and a cubic g_i(s) = sum_j b_ij (1 - s)^j on [1/2, 1]; q_0 = 0.

p = [xH(0), zH(0), a_60, b_11..b_61, a_12..a_62, T]  (16 numbers)
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._model.dynamics import joint_matrix, relabel
from .._model.kinematics import leg_inverse_geometry
from .._model.robot import Robot
from .._model.ssp_kernel import step_impact
from .._runtime.form import array_form

N_PARAMS = 16
PARAM_NAMES = (
    ("xH0", "zH0", "a60")
    + tuple(f"b{i}1" for i in range(1, 7))
    + tuple(f"a{i}2" for i in range(1, 7))
    + ("T",)
)

# Bounds that keep a search among walking gaits, in p's order [m, m, rad, rad/s^2 x 12, s]
# (the exact solve boxes the trunk angle a60 with them: docs/model.md 7).
PARAM_LOWER = np.array([-0.6, 0.45, -0.5] + [-4.0] * 6 + [-8.0] * 6 + [0.15])
PARAM_UPPER = np.array([0.3, 0.848, 0.5] + [4.0] * 6 + [8.0] * 6 + [1.5])

# NOTE: C0, C1, C2 continuity at s = 1/2 fixes (a3, b2, b3) linearly from
# (a0, a1, a2, b0, b1): M @ [a3, b2, b3] = N @ [a0, a1, a2, b0, b1]. With h = 1/2,
#   C0: a3 h^3 - b2 h^2 - b3 h^3 = b0 + b1 h - a0 - a1 h - a2 h^2
#   C1: 3 a3 h^2 + 2 b2 h + 3 b3 h^2 = -a1 - 2 a2 h - b1      (d/ds of (1-s)^j flips sign)
#   C2: 6 a3 h - 2 b2 - 6 b3 h = -2 a2
_H = 0.5
_M = np.array(
    [
        [_H**3, -(_H**2), -(_H**3)],
        [3 * _H**2, 2 * _H, 3 * _H**2],
        [6 * _H, -2.0, -6 * _H],
    ]
)
_N = np.array(
    [
        [-1.0, -_H, -(_H**2), 1.0, _H],
        [0.0, -1.0, -2 * _H, 0.0, -1.0],
        [0.0, 0.0, -2.0, 0.0, 0.0],
    ]
)
_CONT = np.linalg.solve(_M, _N)  # [a3, b2, b3] = _CONT @ [a0, a1, a2, b0, b1]


def close_splines(a0, a1, a2, b0, b1):
    """The C2-closing coefficients (a3, b2, b3), each shaped like the inputs."""
    rhs = jnp.stack([a0, a1, a2, b0, b1])
    a3, b2, b3 = jnp.tensordot(jnp.asarray(_CONT), rhs, axes=1)
    return a3, b2, b3


class Step(NamedTuple):
    """Spline coefficients of one step, and what the inverse geometry reported.

    a, b: (7, 4) coefficients for q0..q6 (row 0 is zero); period T [s]; step length
    L = v T [m]; out_of_reach [m] summed over both legs (0 when both are reachable),
    and each leg's signed reach slack [m] (smooth; > 0 inside the reach);
    the impact of the end state (from which the start velocities follow).
    """

    a: Float[Array, "7 4"]
    b: Float[Array, "7 4"]
    period: Array
    step_length: Array
    out_of_reach: Array
    impulse: Float[Array, "3"]
    impact_loss: Array
    dq_end: Float[Array, "7"]
    reach_slack: Float[Array, "2"]


def start_posture(robot: Robot, hip, step_length):
    """q(0) from the hip position, both feet flat: support sole at x = 0, swing at -L."""
    hp = robot.ankle_height
    z = 0.0 * hp
    # NOTE: one call per leg: the pair as an axis of 2 ran 2.3x slower in a batch, and
    # the two forms must round alike (a straight leg's angle amplifies rounding ~1e7x)
    sup = leg_inverse_geometry(robot, hip - jnp.stack([z, hp]))
    sw = leg_inverse_geometry(robot, hip - jnp.stack([-step_length, hp]))
    q = jnp.stack([z, sup.tibia, sup.thigh, sw.thigh, sw.tibia, z, z])
    return q, sup.out_of_reach + sw.out_of_reach, jnp.stack([sup.slack, sw.slack])


def build_step(robot: Robot, p: Float[Array, "16"], speed) -> Step:
    """Spline coefficients of the step defined by p at walking speed `speed` [m/s].

    NOTE: the gait is cyclic: the end posture is the relabelled start posture, and the
    start velocities are the relabelled post-impact velocities of the end state, which
    depend only on end quantities (b_i0, b_i1, T) — so the construction is explicit.
    """
    L = speed * p[15]
    q0, err, slack = start_posture(robot, p[0:2], L)
    return step_from_posture(robot, q0, p, speed, err, slack)


def step_from_posture(robot: Robot, q0, p, speed, err=0.0, slack=None) -> Step:
    """`build_step` from a start posture q0 (7,) already placed (both feet flat; q0[6] is
    replaced by p[2]): p[0:2] (the hip) are not read. The exact-constraint solve
    (`_solvers/exact.py`) places the posture from the knee angles instead of the hip."""
    T = p[15]
    L = speed * T
    slack = jnp.zeros(2, dtype=p.dtype) if slack is None else slack
    err = jnp.asarray(err, dtype=p.dtype)
    q0 = q0.at[6].set(p[2])
    b0 = relabel(q0)  # end posture
    z1 = jnp.zeros(1, dtype=p.dtype)
    b1 = jnp.concatenate([z1, p[3:9]])
    a2 = jnp.concatenate([z1, p[9:15]])
    # dq(T-) = -b1 / T; guard T <= 0 (C_E penalises it; values must stay finite)
    T_safe = jnp.where(T > 1e-3, T, 1e-3)
    dq_end = -b1 / T_safe
    imp = step_impact(robot, b0, dq_end)
    a1 = T_safe * relabel(imp.dX[:7])
    a3, b2, b3 = close_splines(q0, a1, a2, b0, b1)
    a = jnp.stack([q0, a1, a2, a3], axis=-1)
    b = jnp.stack([b0, b1, b2, b3], axis=-1)
    return Step(a, b, T, L, err, imp.impulse, imp.kinetic_energy_loss, dq_end, slack)


def _poly(c, x):
    """c (7, 4) cubic coefficients at x (...): value, d/dx, d2/dx2, each (..., 7)."""
    x = x[..., None]
    val = c[:, 0] + x * (c[:, 1] + x * (c[:, 2] + x * c[:, 3]))
    d1 = c[:, 1] + x * (2 * c[:, 2] + 3 * x * c[:, 3])
    d2 = 2 * c[:, 2] + 6 * x * c[:, 3]
    return val, d1, d2


def sample(step: Step, s: Float[Array, " n"]):
    """q, dq, ddq (n, 7) at normalised times s in [0, 1] (time derivatives, 1/s, 1/s^2)."""
    T = jnp.where(step.period > 1e-3, step.period, 1e-3)
    return sample_coefficients(step.a, step.b, 1.0 / T, s)


sample_step = sample  # its public name (jg.sample_step)


def sample_coefficients(a, b, inv_T, s):
    """`sample` from the spline coefficients a, b (7, 4) and 1/T."""
    fa = _poly(a, s)
    fb = _poly(b, 1.0 - s)
    first = (s <= 0.5)[..., None]
    q = jnp.where(first, fa[0], fb[0])
    dq = jnp.where(first, fa[1], -fb[1]) * inv_T
    ddq = jnp.where(first, fa[2], fb[2]) * inv_T**2
    return q, dq, ddq


@functools.lru_cache(maxsize=32)
def lobatto_nodes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Lobatto rule on [0, 1/2] and [1/2, 1], n = 2m - 1 nodes in all.

    Nodes include 0, 1/2 and 1 (so the SSP's ends and the spline joint are sampled).
    Each half is exact for polynomials of degree 2m - 3.
    """
    if n < 5 or n % 2 == 0:
        raise ValueError(f"n_samples must be an odd integer >= 5, got {n}")
    m = (n + 1) // 2
    P = np.polynomial.legendre.Legendre.basis(m - 1)
    inner = np.sort(P.deriv().roots().real)
    x = np.concatenate([[-1.0], inner, [1.0]])
    w = 2.0 / (m * (m - 1) * P(x) ** 2)
    half_x, half_w = (x + 1) / 4, w / 4  # mapped to [0, 1/2]
    s = np.concatenate([half_x, half_x[1:] + 0.5])
    wt = np.concatenate([half_w, half_w[1:]])
    wt[m - 1] += half_w[0]
    return s, wt


def _tv_cubic_half(c):
    """Total variation of c0 + c1 x + c2 x^2 + c3 x^3 over x in [0, 1/2]; c (..., 4)."""
    return _tv_cubic(c[..., 0], c[..., 1], c[..., 2], c[..., 3])


def _turning_values(c0, c1, c2, c3):
    """The cubic's piece boundaries on [0, 1/2] (the ends and its turning points, clipped
    and sorted: 4 points xs) and its values v there; between two of them it is monotone."""
    qa, qb, qc = 3 * c3, 2 * c2, c1
    disc = qb**2 - 4 * qa * qc
    real = disc > 0
    sq = jnp.sqrt(jnp.where(real, disc, 1.0))
    qq = -0.5 * (qb + jnp.where(qb >= 0, sq, -sq))  # stable roots: qq / qa and qc / qq
    ok1 = real & (jnp.abs(qa) > 1e-300)
    ok2 = real & (jnp.abs(qq) > 1e-300)
    root1 = jnp.where(ok1, qq / jnp.where(ok1, qa, 1.0), 0.0)
    root2 = jnp.where(ok2, qc / jnp.where(ok2, qq, 1.0), 0.0)
    # the clipped roots lie in [0, 1/2]: sorting the four points is one min and one max
    x1, x2 = jnp.clip(root1, 0, 0.5), jnp.clip(root2, 0, 0.5)
    xs = (0.0, jnp.minimum(x1, x2), jnp.maximum(x1, x2), 0.5)
    v = [c0 + x * (c1 + x * (c2 + x * c3)) for x in xs]
    return xs, v


def _tv_cubic(c0, c1, c2, c3, with_grad=False):
    """`_tv_cubic_half` with the four coefficients as separate (broadcasting) arrays.
    `with_grad`: also the derivatives w.r.t. c1, c2, c3 (that w.r.t. c0 is 0).

    NOTE: the variation is summed between the interval ends and the real roots of the
    derivative (clipped into the interval; a spurious point on a monotone piece adds
    nothing), so it is exact, and differentiable wherever no root sits on a boundary.
    There the points' own motion does not change the sum (the derivative of the cubic
    vanishes at an interior root; a clipped point is fixed), so the gradient is the sum
    of sign(v_k - v_{k-1}) (x_k^n - x_{k-1}^n) over the pieces.
    """
    xs, v = _turning_values(c0, c1, c2, c3)
    tv = jnp.abs(v[1] - v[0]) + jnp.abs(v[2] - v[1]) + jnp.abs(v[3] - v[2])
    if not with_grad:
        return tv
    sg = [jnp.sign(v[k + 1] - v[k]) for k in range(3)]
    grad = [sum(sg[k] * (xs[k + 1] ** n - xs[k] ** n) for k in range(3)) for n in (1, 2, 3)]
    return tv, grad


def joint_total_variation(step: Step, S7: Float[Array, "6 7"]) -> Float[Array, "6"]:
    """Exact total variation of each joint angle theta_j = S7 q over the step [rad]."""
    return _tv_cubic_half(S7 @ step.a) + _tv_cubic_half(S7 @ step.b)


def mapped_total_variation(a, b, joint: int, fn):
    """The total variation over the step of fn(theta_joint(t)) for a function fn monotone
    in the joint angle (a linear drive's length l(theta)), exactly: theta is monotone
    between its turning points, so the variation is sum_k |fn(v_k+1) - fn(v_k)| over them."""
    total = 0.0
    for c in (a, b):
        cj = _S7[joint] @ c
        _, v = _turning_values(cj[0], cj[1], cj[2], cj[3])
        f = [fn(x) for x in v]
        total = total + jnp.abs(f[1] - f[0]) + jnp.abs(f[2] - f[1]) + jnp.abs(f[3] - f[2])
    return total


_S7 = np.asarray(joint_matrix())[:, :7]  # theta = S7 q


@jax.custom_jvp
def coulomb_total_variation(a, b, coulomb):
    """sum_j coulomb_j x (total variation of theta_j over the step): the same as
    `coulomb @ joint_total_variation(step, S7)`, with its closed-form derivative."""
    return _coulomb_tv(a, b, coulomb, False)


def _coulomb_tv(a, b, coulomb, with_grad):
    """coulomb_total_variation and (with_grad) its gradient w.r.t. a, b, coulomb, in the
    form being traced (`_runtime/form`)."""
    fn = _coulomb_tv_array if array_form() else _coulomb_tv_scalar
    return fn(a, b, coulomb, with_grad)


def _coulomb_tv_array(a, b, coulomb, with_grad):
    """`_coulomb_tv` with the 12 cubics (6 joints, 2 half-steps) as one array."""
    c = jnp.concatenate([_S7 @ a, _S7 @ b])  # (12, 4)
    out = _tv_cubic(c[:, 0], c[:, 1], c[:, 2], c[:, 3], with_grad=with_grad)
    tv, dtv = out if with_grad else (out, None)
    weight = jnp.concatenate([coulomb, coulomb])
    total = jnp.sum(weight * tv)
    if not with_grad:
        return total
    g = weight[:, None] * jnp.stack([jnp.zeros_like(tv), *dtv], axis=-1)  # (12, 4)
    return total, (_S7.T @ g[:6], _S7.T @ g[6:], tv[:6] + tv[6:])


# theta_j = q[_PLUS[j]] - q[_MINUS[j]]: the rows of joint_matrix() over q0..q6
_PLUS = tuple(int(i) for i in np.argmax(_S7 == 1.0, axis=1))
_MINUS = tuple(int(i) for i in np.argmax(_S7 == -1.0, axis=1))


def _coulomb_tv_scalar(a, b, coulomb, with_grad):
    """`_coulomb_tv` joint by joint in scalars (one elementwise kernel over a batch: the
    array form ran the batched objective's step 1.8x slower)."""
    total = 0.0
    grads, g_coulomb = [], []
    for c in (a, b):
        rows = coefficient_lists(c)
        g = [[0.0] * 4 for _ in range(7)]
        for j in range(6):
            i, k = _PLUS[j], _MINUS[j]
            out = _tv_cubic(*(rows[i][n] - rows[k][n] for n in range(4)), with_grad=with_grad)
            tv, dtv = out if with_grad else (out, None)
            total = total + coulomb[j] * tv
            if with_grad:
                g_coulomb.append(tv)
                for n in (1, 2, 3):
                    g[i][n] = g[i][n] + coulomb[j] * dtv[n - 1]
                    g[k][n] = g[k][n] - coulomb[j] * dtv[n - 1]
        if with_grad:
            z = jnp.zeros_like(total + c[0, 0])
            grads.append(jnp.stack([jnp.stack([z + x for x in row]) for row in g]))
    if not with_grad:
        return total
    g_coulomb = jnp.stack([g_coulomb[j] + g_coulomb[6 + j] for j in range(6)])
    return total, (grads[0], grads[1], g_coulomb)


def coefficient_lists(c):
    """c (7, 4) as 7 lists of 4 scalars (by jnp.unstack, whose reverse-mode derivative is
    one stack), for the scalar loops over a step's samples."""
    return [jnp.unstack(row) for row in jnp.unstack(c)]


@coulomb_total_variation.defjvp
def _coulomb_tv_jvp(primals, tangents):
    """The closed-form gradient (`_tv_cubic`) dotted with the tangents (linear in them, so
    that jax.grad transposes it)."""
    total, grads = _coulomb_tv(*primals, True)
    tan = sum(jnp.sum(g * t) for g, t in zip(grads, tangents, strict=True))
    return total, tan
