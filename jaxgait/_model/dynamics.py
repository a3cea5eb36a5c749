"""Dynamics of the free 7-body robot, SSP inverse dynamics and the flat-foot impact.

Formulation (docs/model.md §5): the generalised force of the free robot
    tau(X, dX, ddX) = D(X) ddX + H(X, dX) + Q(X)
is computed as  sum_b J_b^T m_b (a_b + g e_z) + I_b ddq_b  from the accelerations of
the bodies' centres of mass, all of them one product of the kinematic table with the
angles' frames (`_model/kinematics`), never forming D. The SSP inverse dynamics then needs no
linear solve: tau = B Gamma + A^T F is triangular along the chain, so Gamma and the
support wrench are constant linear maps of tau and of the support Jacobian's rows
(`_BACK_TAU`, `_BACK_F`). The impact solves the 6 x 6 mass matrix of the chain pivoting
on the landing sole by a Gauss-Jordan elimination over arrays. The autodiff-of-the-
Lagrangian version lives in the tests as an oracle, Pinocchio in benchmarks/.
"""

from __future__ import annotations

import functools
import inspect
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._runtime.checks import check_finite
from .kinematics import COMS, Tables, frames, jacobian, joint_force, tables
from .robot import Robot, check_single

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
    """Masses (7,) and inertias about the CoM (7,) of the bodies, in `COMS` order."""
    r = robot
    m = jnp.stack([r.foot_mass, r.tibia_mass, r.thigh_mass, r.thigh_mass, r.tibia_mass,
                   r.foot_mass, r.trunk_mass])  # fmt: skip
    i = jnp.stack([r.foot_inertia, r.tibia_inertia, r.thigh_inertia, r.thigh_inertia,
                   r.tibia_inertia, r.foot_inertia, r.trunk_inertia])  # fmt: skip
    return m, i


class Bodies(NamedTuple):
    """What the dynamics reads of a robot: the kinematic table of the bodies' CoMs then
    of `extra` points, the masses and inertias (7,) and gravity."""

    tab: Tables
    mass: Array
    inertia: Array
    gravity: Array


def bodies(robot: Robot, extra=()) -> Bodies:
    """`Bodies` of `robot`, the table's rows the 7 CoMs followed by the points `extra`."""
    m, i = _masses(robot)
    return Bodies(tables(robot, COMS + tuple(extra)), m, i, robot.gravity)


def _gravity_load(model: Bodies, com_acc, ddhip):
    """m_b (a_b + ddhip + g e_z) (7, 2) for the CoM accelerations relative to the hip."""
    g = jnp.stack([jnp.zeros_like(model.gravity), model.gravity])
    return model.mass[:, None] * (com_acc + ddhip + g)


def _tau(model: Bodies, fr, com_acc, ddq, ddhip):
    """tau = D ddX + H + Q (9,) from the CoM accelerations (7, 2) relative to the hip."""
    f = _gravity_load(model, com_acc, ddhip)
    tau_q = joint_force(model.tab.coef[:7], model.tab.basis, fr, f) + model.inertia * ddq
    return jnp.concatenate([tau_q, jnp.sum(f, axis=0)])


@_checked
def generalized_forces(robot: Robot, X, dX, ddX) -> Float[Array, "9"]:
    """D(X) ddX + H(X, dX) + Q(X) of the free robot [N m for angles, N for xH, zH]."""
    check_single(robot)
    X, dX, ddX = _vec("X", X, 9), _vec("dX", dX, 9), _vec("ddX", ddX, 9)
    model = bodies(robot)
    fr = frames(model.tab.basis, X[:7], dX[:7], ddX[:7])
    return _tau(model, fr, model.tab.coef @ fr.acc, ddX[:7], ddX[7:9])


def _com_jacobians(model: Bodies, fr):
    """d(CoM_b)/dX (7, 2, 9): the angle columns, then the identity for xH, zH."""
    j = jacobian(model.tab.coef[:7], model.tab.basis, fr)
    eye = jnp.broadcast_to(jnp.eye(2, dtype=j.dtype), (7, 2, 2))
    return jnp.concatenate([j, eye], axis=-1)


def _mass_matrix(model: Bodies, fr):
    """D = sum_b m_b J_b^T J_b + I_b e_b e_b^T (9, 9)."""
    j = _com_jacobians(model, fr)
    rot = jnp.pad(model.inertia, (0, 2))
    return jnp.einsum("b,bci,bcj->ij", model.mass, j, j) + jnp.diag(rot)


@_checked
def mass_matrix(robot: Robot, X) -> Float[Array, "9 9"]:
    """D(X) = sum_b m_b J_b^T J_b + I_b e_b e_b^T of the free robot (symmetric, > 0)."""
    check_single(robot)
    X = _vec("X", X, 9)
    model = bodies(robot)
    return _mass_matrix(model, frames(model.tab.basis, X[:7]))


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
    model = bodies(robot)
    fr = frames(model.tab.basis, X[:7], dX[:7])
    v = model.tab.coef @ fr.vel + dX[7:9]
    z = (model.tab.coef @ fr.pos)[:, 1] + X[8]
    kin = 0.5 * jnp.sum(model.mass * jnp.sum(v**2, axis=-1)) + 0.5 * jnp.sum(
        model.inertia * dX[:7] ** 2
    )
    return kin, jnp.sum(model.mass * model.gravity * z)


class SSPWrench(NamedTuple):
    """SSP inverse dynamics: joint torques (6,) [N m] in theta order, the ground wrench on
    the support foot at its sole point O0 (3,) = [Fx, Fz, My] [N, N, N m] (My
    counter-clockwise) and the centre of pressure x_zmp = My / Fz [m]."""

    torque: Float[Array, "6"]
    force: Float[Array, "3"]
    zmp: Float[Array, ""]


def _back_substitution():
    """tau = S^T Gamma + A^T F solved for [Gamma (6), My]: S^T is bidiagonal along each
    leg and A's columns for xH, zH are the identity, so (Fx, Fz) are the hip rows of tau
    and the rest is triangular: [Gamma, My] = _BACK_TAU tau_q + _BACK_F (A^T F)_q0..q2,
    constant matrices, found here by running the substitution on unit vectors."""

    def solve(t, fg):
        g5 = -t[5]
        g4 = g5 - t[4]
        g3 = g4 - t[3]
        g2 = t[6] - g3
        g1 = t[2] + g2 - fg[2]
        g0 = t[1] + g1 - fg[1]
        return np.array([g0, g1, g2, g3, g4, g5, t[0] + g0 - fg[0]])

    by_tau = np.stack([solve(e, np.zeros(3)) for e in np.eye(7)], axis=1)
    by_f = np.stack([solve(np.zeros(7), e) for e in np.eye(3)], axis=1)
    return by_tau, by_f


_BACK_TAU, _BACK_F = _back_substitution()


def _safe_div(a, b, tiny=1e-12):
    return a / jnp.where(jnp.abs(b) > tiny, b, jnp.where(b < 0, -tiny, tiny))


SSP_POINTS = ("sole0", "heel5", "toe5")  # rows 7, 8, 9 of the SSP model's table


def ssp_model(robot: Robot) -> Bodies:
    """The bodies with the points the single support reads (`SSP_POINTS`)."""
    return bodies(robot, SSP_POINTS)


def ssp_point(model: Bodies, q, dq, ddq):
    """SSP inverse dynamics at one sample (support sole O0 fixed at the origin): torques
    (6,), [Fx, Fz, My] (3,) and the heights of the swing heel, the swing toe and the hip
    (3,), for a model from `ssp_model` and q, dq, ddq (7,)."""
    tab = model.tab
    fr = frames(tab.basis, q, dq, ddq)
    pos, acc = tab.coef @ fr.pos, tab.coef @ fr.acc
    hip, ddhip = -pos[7], -acc[7]  # O0 is fixed at the origin
    tau = _tau(model, fr, acc[:7], ddq, ddhip)
    j_sole = jacobian(tab.coef[7:8], tab.basis, fr)[0, :, :3]  # (2, 3)
    fg = tau[7:9] @ j_sole  # (A^T F) over q0..q2
    sol = _BACK_TAU @ tau[:7] + _BACK_F @ fg
    force = jnp.concatenate([tau[7:9], sol[6:]])
    return sol[:6], force, jnp.concatenate([hip[1] + pos[8:10, 1], hip[1:2]])


@_checked
def ssp_inverse_dynamics(robot: Robot, q, dq, ddq) -> SSPWrench:
    """Joint torques and ground wrench in the single-support phase (docs/model.md §5).

    q, dq, ddq (7,): absolute angles [rad] and their time derivatives, with the support
    foot flat and at rest (q[0] = dq[0] = ddq[0] = 0) and its sole point O0 at the origin.
    """
    check_single(robot)
    q, dq, ddq = _vec("q", q, 7), _vec("dq", dq, 7), _vec("ddq", ddq, 7)
    torque, force, _ = ssp_point(ssp_model(robot), q, dq, ddq)
    return SSPWrench(torque=torque, force=force, zmp=_safe_div(force[2], force[1]))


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
    in the 6 angles left free (a 6 x 6 symmetric positive definite solve).
    """
    check_single(robot)
    q, dq = _vec("q", q, 7), _vec("dq", dq, 7)
    return _impact(robot, q, dq)


_FREE = np.array([0, 1, 2, 3, 4, 6])  # the angles left free once the landing foot 5 is at rest
_SPREAD = np.eye(7)[:, _FREE]  # (7, 6): dq = _SPREAD @ nu


def spd_solve(M, b):
    """M x = b for a symmetric positive definite M (n, n), by Gauss-Jordan elimination
    without pivoting (stable for such M): one array update per pivot."""
    n = M.shape[-1]
    A = jnp.concatenate([M, b[:, None]], axis=1)
    for j in range(n):
        row = A[j] / A[j, j]
        A = jnp.where((jnp.arange(n) == j)[:, None], row, A - A[:, j : j + 1] * row)
    return A[:, n]


def _impact(robot, q, dq):
    # After landing, foot 5 is at rest: dq5+ = 0 and the hip moves with vH+ = -J5 dq+
    # (J5 = d(O5 - H)/dq), so dX+ = N nu for the free rates nu. N^T A^T = 0, hence
    # N^T D N nu = N^T D dX-: a 6 x 6 system whose matrix is the mass matrix of the chain
    # pivoting on O5 (CoM Jacobians relative to O5) and whose right side is the
    # pre-impact momentum about it. The impulse is read off rows xH, zH and q5 of
    # D (dX+ - dX-) = A^T I (A's columns for xH, zH are the identity), with no further
    # solve. `_impact_kkt` is the 12 x 12 form.
    model = bodies(robot, ("sole0", "sole5"))
    m, inertia = model.mass, model.inertia
    fr = frames(model.tab.basis, q)
    jac = jacobian(model.tab.coef, model.tab.basis, fr)  # (9, 2, 7)
    j_com, j0, j5 = jac[:7], jac[7], jac[8]
    rel = (j_com - j5) @ _SPREAD  # (7, 2, 6): CoM Jacobians relative to O5, free rates
    v_minus = (j_com - j0) @ dq  # (7, 2): pre-impact CoM velocities (O0 at rest)
    i_free = inertia[_FREE]
    M = jnp.einsum("b,bci,bcj->ij", m, rel, rel) + jnp.diag(i_free)
    rhs = jnp.einsum("b,bci,bc->i", m, rel, v_minus) + i_free * dq[_FREE]
    nu = spd_solve(M, rhs)
    dq_plus = _SPREAD @ nu
    v_plus = rel @ nu  # (7, 2)
    dp = m[:, None] * (v_plus - v_minus)  # the change of each body's momentum
    ix_iz = jnp.sum(dp, axis=0)
    # row q5 of D (dX+ - dX-): only foot 5's CoM moves with q5
    row5 = dp[5] @ j_com[5, :, 5] - inertia[5] * dq[5]
    my = row5 - j5[:, 5] @ ix_iz
    ke_minus = jnp.sum(m * jnp.sum(v_minus**2, axis=-1)) + jnp.sum(inertia * dq**2)
    ke_plus = jnp.sum(m * jnp.sum(v_plus**2, axis=-1)) + jnp.sum(inertia * dq_plus**2)
    vh = -(j5 @ dq_plus)  # the hip's velocity after landing
    return Impact(
        dX=jnp.concatenate([dq_plus, vh]),
        impulse=jnp.concatenate([ix_iz, my[None]]),
        kinetic_energy_loss=0.5 * (ke_minus - ke_plus),
    )


def impact_from_kkt(D, A, dXm) -> Impact:
    """The impact from the 12 x 12 KKT system D (dX+ - dX-) = A^T I, A dX+ = 0 of the free
    robot (D (9, 9), A (3, 9), dX- (9,)), by jnp.linalg.solve."""
    kkt = jnp.block([[D, -A.T], [A, jnp.zeros((3, 3), dtype=D.dtype)]])
    rhs = jnp.concatenate([D @ dXm, jnp.zeros(3, dtype=D.dtype)])
    sol = jnp.linalg.solve(kkt, rhs)
    dXp = sol[:9].at[5].set(0.0)
    loss = 0.5 * (dXm @ D @ dXm - dXp @ D @ dXp)
    return Impact(dX=dXp, impulse=sol[9:], kinetic_energy_loss=loss)


def _impact_kkt(robot, q, dq):
    """`_impact` from the KKT system, D, A and dX- from the array form: a second
    implementation, for the tests."""
    model = bodies(robot, ("sole0", "sole5"))
    fr = frames(model.tab.basis, q)
    D = _mass_matrix(model, fr)
    jac = jacobian(model.tab.coef[7:], model.tab.basis, fr)
    dXm = jnp.concatenate([dq, -(jac[0] @ dq)])
    eye = jnp.eye(2, dtype=D.dtype)
    A = jnp.concatenate([jnp.concatenate([jac[1], eye], axis=1), jnp.eye(9, dtype=D.dtype)[5:6]])
    return impact_from_kkt(D, A, dXm)
