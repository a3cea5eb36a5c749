"""Dynamics of the free 7-body robot, SSP inverse dynamics and the flat-foot impact.

Formulation (docs/model.md §5): the generalised force of the free robot
    tau(X, dX, ddX) = D(X) ddX + H(X, dX) + Q(X)
is computed as  sum_b J_b^T m_b (a_b + g e_z) + I_b ddq_b  from the closed-form
accelerations of the bodies' centres of mass (`_kinematics`), never forming D. The SSP
inverse dynamics then needs no linear solve: tau = B Gamma + A^T F is back-substituted
along the chain (Fx, Fz from the hip rows, the swing-leg torques from the foot up, the
support-leg torques, My last). The slow autodiff-of-the-Lagrangian version lives in the
tests as an oracle; docs/dynamics.md gives the measured throughput of both.
"""

from __future__ import annotations

import functools
import inspect
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._checks import check_finite
from ._fusion import materialize
from ._kinematics import (
    BODY_ANGLE,
    COMS,
    _angles,
    _jacobian_rows,
    _kin_point,
    _to_q,
    _trig,
    _unit,
    knee_weights,
    point_table,
    relative_kinematics,
)
from ._robot import Robot, check_single

# theta = S X (docs/model.md §1): [q1-q0, q2-q1, q6-q2, q6-q3, q3-q4, q4-q5]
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


def _checked(fn):
    """`jax.jit(fn)` behind a plain-Python check of its concrete inputs: the robot is one
    `Robot` and every state array is finite, else a ValueError naming the argument (as
    `evaluate` does). Traced inputs (under jit, vmap, grad) pass unchecked."""
    jitted = jax.jit(fn)
    sig = inspect.signature(fn)

    @functools.wraps(fn)
    def public(*args, **kwargs):
        bound = sig.bind(*args, **kwargs).arguments
        check_single(bound.pop("robot"))
        check_finite(**bound)
        return jitted(*args, **kwargs)

    # the jitted function's tools (lower, trace, eval_shape, _cache_size, ...) stay at hand
    for name in ("lower", "trace", "eval_shape", "clear_cache", "_cache_size"):
        if hasattr(jitted, name):
            setattr(public, name, getattr(jitted, name))
    return public


def joint_matrix() -> Float[Array, "6 9"]:
    """S with theta = S X; the input matrix of the free robot is B = S^T."""
    return _S


def joint_angles(q: Float[Array, "... 7"]) -> Float[Array, "... 6"]:
    """Relative joint angles theta (docs/model.md §1) from the absolute angles q."""
    check_finite(q=q)
    return q @ _S[:, :7].T


def relabel(x: Float[Array, "... n"]) -> Float[Array, "... n"]:
    """Swap the legs' roles (docs/model.md §1): [q0..q6] -> [q5, q4, q3, q2, q1, q0, q6].

    Accepts 7 angles or the 9 coordinates [q0..q6, xH, zH] (the hip is kept).
    NOTE: the map is its own inverse, and it reverses theta.
    """
    check_finite(x=x)
    x = jnp.asarray(x)
    n = x.shape[-1] if x.ndim else 0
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


def _generalized_forces(robot, table, G, trig, dang, ddang, ddq, ddhip):
    """tau = D ddX + H + Q (9,) from the bodies' CoM accelerations, unrolled:
    tau_ang_k = sum_b m_b (a_b + g e_z) . d(CoM_b)/d ang_k, then the chain rule to q."""
    m, inertia = _masses(robot)
    tau_ang = [None] * 9
    fx_tot = fz_tot = 0.0
    for b, name in enumerate(COMS):
        _, _, (ax, az) = _kin_point(table[name], trig, dang, ddang, pos=False, vel=False)
        fx = m[b] * (ax + ddhip[0])
        fz = m[b] * (az + ddhip[1] + robot.gravity)
        fx_tot, fz_tot = fx_tot + fx, fz_tot + fz
        for k, kind, coef in table[name]:
            _, (dx, dz) = _unit(trig, k, kind)
            t = coef * (dx * fx + dz * fz)
            tau_ang[k] = t if tau_ang[k] is None else tau_ang[k] + t
    tau_q = [t + inertia[i] * ddq[i] for i, t in enumerate(_to_q(G, tau_ang))]
    return tau_q + [fx_tot, fz_tot]


def _kin(G, q, dq, ddq):
    trig = _trig(_angles(G, q))
    return trig, _angles(G, dq), _angles(G, ddq)


@_checked
def generalized_forces(robot: Robot, X, dX, ddX) -> Float[Array, "9"]:
    """D(X) ddX + H(X, dX) + Q(X) of the free robot [N m for angles, N for xH, zH]."""
    check_single(robot)
    X, dX, ddX = _vec("X", X, 9), _vec("dX", dX, 9), _vec("ddX", ddX, 9)
    table, G = point_table(robot), knee_weights(robot)
    trig, dang, ddang = _kin(G, X[:7], dX[:7], ddX[:7])
    tau = _generalized_forces(robot, table, G, trig, dang, ddang, ddX[:7], ddX[7:9])
    z = jnp.zeros_like(X[0])
    return jnp.stack([t + z for t in tau])


def _mass_entries(robot, table, G, trig):
    """D(X) as 9 x 9 nested lists of scalars: sum_b m_b J_b^T J_b + I_b e_b e_b^T, J_b the
    CoM Jacobian over [q0..q6, xH, zH] (its xH, zH columns are the identity)."""
    m, inertia = _masses(robot)
    D = [[0.0] * 9 for _ in range(9)]
    for b, name in enumerate(COMS):
        jx, jz = _jacobian_rows(table[name], trig, G)
        jx, jz = list(jx) + [1.0, None], list(jz) + [None, 1.0]
        for i in range(9):
            for j in range(i, 9):
                t = None
                if jx[i] is not None and jx[j] is not None:
                    t = jx[i] * jx[j]
                if jz[i] is not None and jz[j] is not None:
                    t = jz[i] * jz[j] if t is None else t + jz[i] * jz[j]
                if t is not None:
                    D[i][j] = D[i][j] + m[b] * t
    for i, k in enumerate(BODY_ANGLE):
        D[k][k] = D[k][k] + inertia[i]
    for i in range(9):
        for j in range(i):
            D[i][j] = D[j][i]
    return D


@_checked
def mass_matrix(robot: Robot, X) -> Float[Array, "9 9"]:
    """D(X) = sum_b m_b J_b^T J_b + I_b e_b e_b^T of the free robot (symmetric, > 0)."""
    check_single(robot)
    X = _vec("X", X, 9)
    table, G = point_table(robot), knee_weights(robot)
    trig = _trig(_angles(G, X[:7]))
    z = jnp.zeros_like(X[0])
    rows = _mass_entries(robot, table, G, trig)
    return jnp.stack([jnp.stack([z + e for e in row]) for row in rows])


@_checked
def gravity_forces(robot: Robot, X) -> Float[Array, "9"]:
    """Q(X) = dV/dX."""
    check_single(robot)
    X = _vec("X", X, 9)
    return generalized_forces(robot, X, X * 0, X * 0)


@_checked
def coriolis_forces(robot: Robot, X, dX) -> Float[Array, "9"]:
    """H(X, dX): the velocity-dependent part of the generalised forces."""
    check_single(robot)
    X, dX = _vec("X", X, 9), _vec("dX", dX, 9)
    return generalized_forces(robot, X, dX, X * 0) - gravity_forces(robot, X)


@_checked
def energy(robot: Robot, X, dX) -> tuple[Array, Array]:
    """(kinetic, potential) energy [J] of the 7 bodies; potential is zero at z = 0."""
    check_single(robot)
    X, dX = _vec("X", X, 9), _vec("dX", dX, 9)
    table, G = point_table(robot), knee_weights(robot)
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
    return [g0, g1, g2, g3, g4, g5], [fx, fz, my]


def _safe_div(a, b, tiny=1e-12):
    return a / jnp.where(jnp.abs(b) > tiny, b, jnp.where(b < 0, -tiny, tiny))


@_checked
def ssp_inverse_dynamics(robot: Robot, q, dq, ddq) -> SSPWrench:
    """Joint torques and ground wrench in the single-support phase (docs/model.md §5).

    q, dq, ddq (7,): absolute angles [rad] and their time derivatives, with the support
    foot flat and at rest (q[0] = dq[0] = ddq[0] = 0) and its sole point O0 at the origin.
    """
    check_single(robot)
    q, dq, ddq = _vec("q", q, 7), _vec("dq", dq, 7), _vec("ddq", ddq, 7)
    wrench, _ = ssp_sample(robot, point_table(robot), knee_weights(robot), q, dq, ddq)
    return wrench


def ssp_point(robot, table, G, q, dq, ddq, names=("heel5", "toe5")):
    """SSP inverse dynamics as plain lists of scalars: torques (6), [Fx, Fz, My] (3), and
    the absolute (x, z) of the named points. Nothing is stacked, so that a caller's
    arithmetic on the results fuses with them (the criterion's sample loop)."""
    trig, dang, ddang = _kin(G, q, dq, ddq)
    (px, pz), _, (ax, az) = _kin_point(table["sole0"], trig, dang, ddang, vel=False)
    hip, ddhip = (-px, -pz), (-ax, -az)  # O0 is fixed at the origin
    tau = _generalized_forces(robot, table, G, trig, dang, ddang, ddq, ddhip)
    jx, jz = _jacobian_rows(table["sole0"], trig, G)
    torque, force = _back_substitute(tau, (jx, jz))
    pos = [_kin_point(table[n], trig, dang, ddang, vel=False, acc=False)[0] for n in names]
    return torque, force, [(hip[0] + x, hip[1] + y) for x, y in pos]


def ssp_sample(robot, table, G, q, dq, ddq, names=("heel5", "toe5")):
    """SSP inverse dynamics and the absolute positions (len(names), 2) of the named points,
    for callers that precomputed the robot's table and G (the gait criterion)."""
    torque, force, pos = ssp_point(robot, table, G, q, dq, ddq, names)
    torque, force = jnp.stack(torque), jnp.stack(force)
    wrench = SSPWrench(torque=torque, force=force, zmp=_safe_div(force[2], force[1]))
    z = jnp.zeros_like(q[0])
    return wrench, jnp.stack([jnp.stack([x + z, y + z]) for x, y in pos])


class Impact(NamedTuple):
    """Rigid flat-foot impact of the swing foot (docs/model.md §5).

    dX (9,): post-impact velocities [q0..q6, xH, zH]; impulse (3,) = [Ix, Iz, My]
    [N s, N s, N m s], My about the landing sole point O5; kinetic_energy_loss [J] >= 0.
    """

    dX: Float[Array, "9"]
    impulse: Float[Array, "3"]
    kinetic_energy_loss: Float[Array, ""]


@_checked
def impact(robot: Robot, q, dq) -> Impact:
    """Impact of the swing foot landing flat at the end of the SSP.

    q, dq (7,): the SSP state just before landing (support foot at rest, O0 at the
    origin). NOTE: perfectly inelastic, no slip, the old support foot leaves with no
    impulse: D (dX+ - dX-) = A^T I, A dX+ = 0, A = d[x, z of O5, q5]/dX (3 x 9), solved
    in the 6 angles left free (a 6 x 6 L D L^T solve; the 12 x 12 KKT form gives the
    derivatives).
    """
    check_single(robot)
    q, dq = _vec("q", q, 7), _vec("dq", dq, 7)
    return _impact(robot, q, dq)


def _landing_system(robot, q, dq):
    """The impact's mass matrix D (9 x 9), the rows A (3 x 9) of the landing foot's
    constraint d[x, z of O5, q5]/dX, and the pre-impact velocities dX- (9), as nested
    lists of scalars."""
    table, G = point_table(robot), knee_weights(robot)
    trig, dang, ddang = _kin(G, q, dq, dq * 0)
    _, (vx, vz), _ = _kin_point(table["sole0"], trig, dang, ddang, pos=False, acc=False)
    dXm = [dq[i] for i in range(7)] + [-vx, -vz]
    jx, jz = _jacobian_rows(table["sole5"], trig, G)
    rows = [list(jx) + [1.0, None], list(jz) + [None, 1.0], [None] * 5 + [1.0] + [None] * 3]
    A = [[0.0 if e is None else e for e in r] for r in rows]
    return _mass_entries(robot, table, G, trig), A, dXm


_FREE = (0, 1, 2, 3, 4, 6)  # the angles left free once the landing foot 5 is at rest


def _ldl_solve(M, b):
    """Solve M x = b for a symmetric positive definite M (nested lists of scalars) by
    L D L^T with one reciprocal per pivot (no square roots)."""
    n = len(M)
    L = [[None] * n for _ in range(n)]
    d, inv = [None] * n, [None] * n
    for j in range(n):
        d[j] = M[j][j] - sum((L[j][k] * L[j][k] * d[k] for k in range(j)), 0.0)
        inv[j] = 1.0 / jnp.maximum(d[j], 1e-300)
        for i in range(j + 1, n):
            L[i][j] = (M[i][j] - sum((L[i][k] * L[j][k] * d[k] for k in range(j)), 0.0)) * inv[j]
    y = [None] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), 0.0)
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] * inv[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), 0.0)
    return x


def _row(r):
    return [0.0 if e is None else e for e in r]


@jax.custom_jvp
def _impact(robot, q, dq):
    # NOTE: reduced to the 6 free angles (benchmarks/NOTES.md). After landing, foot 5 is
    # at rest: dq5+ = 0 and the hip moves with vH+ = -J5 dq+ (J5 = d(O5 - H)/dq), so
    # dX+ = N nu for the free rates nu. N^T A^T = 0, hence N^T D N nu = N^T D dX-: a 6 x 6
    # system whose matrix is the mass matrix of the chain pivoting on O5 (CoM Jacobians
    # relative to O5) and whose right side is the pre-impact momentum about it. The
    # impulse is read off rows xH, zH and q5 of D (dX+ - dX-) = A^T I (A's columns for
    # xH, zH are the identity), with no further solve. `_impact_kkt` is the 12 x 12 form.
    table, G = point_table(robot), knee_weights(robot)
    m, inertia = _masses(robot)
    trig = _trig(_angles(G, q))
    trig = type(trig)([materialize(x) for x in trig.s], [materialize(x) for x in trig.c])
    j5 = [_row(r) for r in _jacobian_rows(table["sole5"], trig, G)]
    j0 = [_row(r) for r in _jacobian_rows(table["sole0"], trig, G)]
    nq = len(_FREE)
    jac = [[_row(r) for r in _jacobian_rows(table[name], trig, G)] for name in COMS]
    rel, v_minus = [], []
    for jb in jac:
        rel.append([[jb[a][k] - j5[a][k] for k in _FREE] for a in range(2)])
        # pre-impact CoM velocity: the support sole O0 is at rest
        v_minus.append([sum((jb[a][k] - j0[a][k]) * dq[k] for k in range(7)) for a in range(2)])
    M = [[None] * nq for _ in range(nq)]
    for i in range(nq):
        for j in range(i, nq):
            e = sum(m[b] * (rel[b][0][i] * rel[b][0][j] + rel[b][1][i] * rel[b][1][j])
                    for b in range(7))  # fmt: skip
            if i == j:
                e = e + inertia[_FREE[i]]  # body k turns with q_k (BODY_ANGLE)
            M[i][j] = M[j][i] = e
    rhs = [
        sum(m[b] * (rel[b][0][i] * v_minus[b][0] + rel[b][1][i] * v_minus[b][1]) for b in range(7))
        + inertia[_FREE[i]] * dq[_FREE[i]]
        for i in range(nq)
    ]
    nu = [materialize(x) for x in _ldl_solve(M, rhs)]
    z = jnp.zeros_like(q[0])
    dq_plus = [z] * 7
    for i, k in enumerate(_FREE):
        dq_plus[k] = nu[i]
    v_plus = [[sum(rel[b][a][i] * nu[i] for i in range(nq)) for a in range(2)] for b in range(7)]
    ix = sum(m[b] * (v_plus[b][0] - v_minus[b][0]) for b in range(7))
    iz = sum(m[b] * (v_plus[b][1] - v_minus[b][1]) for b in range(7))
    # row q5 of D (dX+ - dX-): only foot 5's CoM moves with q5
    jf5 = jac[5]
    row5 = m[5] * (jf5[0][5] * (v_plus[5][0] - v_minus[5][0])
                   + jf5[1][5] * (v_plus[5][1] - v_minus[5][1])) - inertia[5] * dq[5]  # fmt: skip
    my = row5 - j5[0][5] * ix - j5[1][5] * iz
    ke_minus = sum(m[b] * (v_minus[b][0] ** 2 + v_minus[b][1] ** 2) + inertia[b] * dq[b] ** 2
                   for b in range(7))  # fmt: skip
    ke_plus = sum(m[b] * (v_plus[b][0] ** 2 + v_plus[b][1] ** 2) for b in range(7)) + sum(
        inertia[k] * dq_plus[k] ** 2 for k in _FREE
    )
    # the hip's velocity after landing: vH+ = -J5 dq+
    vh = [-sum(j5[a][k] * dq_plus[k] for k in range(7)) for a in range(2)]
    return Impact(
        dX=jnp.stack([z + e for e in dq_plus + vh]),
        impulse=jnp.stack([ix, iz, my]),
        kinetic_energy_loss=0.5 * (ke_minus - ke_plus),
    )


def _impact_kkt(robot, q, dq):
    """The same impact from the 12 x 12 KKT system (jnp.linalg.solve): the derivatives of
    `_impact`, and a second implementation for the tests (reverse mode through the
    unrolled factorisation made XLA emit kernels that recompute it per output: 80x
    slower than this, benchmarks/NOTES.md)."""
    z = jnp.zeros_like(q[0])
    D, A, dXm = _landing_system(robot, q, dq)
    D = jnp.stack([jnp.stack([z + e for e in row]) for row in D])
    A = jnp.stack([jnp.stack([z + e for e in row]) for row in A])
    dXm = jnp.stack([z + e for e in dXm])
    kkt = jnp.block([[D, -A.T], [A, jnp.zeros((3, 3), dtype=D.dtype)]])
    rhs = jnp.concatenate([D @ dXm, jnp.zeros(3, dtype=D.dtype)])
    sol = jnp.linalg.solve(kkt, rhs)
    dXp = sol[:9].at[5].set(0.0)
    loss = 0.5 * (dXm @ D @ dXm - dXp @ D @ dXp)
    return Impact(dX=dXp, impulse=sol[9:], kinetic_energy_loss=loss)


@_impact.defjvp
def _impact_jvp(primals, tangents):
    _, tan = jax.jvp(_impact_kkt, primals, tangents)
    return _impact(*primals), tan
