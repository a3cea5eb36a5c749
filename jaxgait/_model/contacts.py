"""Inverse dynamics for any set of contacts with the ground, from the free robot's
equations (docs/contacts.md):

    tau(X, dX, ddX) = D ddX + H + Q = B Gamma + A_c^T F_c,    B = S^T (9 x 6),

A_c the Jacobian of what the contacts hold. A contact is a foot flat on the ground (its
sole point's x and z and its angle held: three rows, the wrench [Fx, Fz, My] about the
sole point) or one point of a foot, its heel or its toe (x and z held: two rows, the
force [Fx, Fz] and no moment). With m rows there are 6 + m unknowns for 9 equations:

* m = 3 (one flat foot, the study's single support): one solution;
* m < 3 (a foot on its heel or toe alone): one more equation than unknowns, the
  unactuated one: the motion must satisfy it (its residual is returned: a gait must
  keep it zero), and then the torques are unique;
* m > 3 (both feet on the ground): a (m - 3)-dimensional family; the torques chosen are
  those of least Joule loss sum_j kJ_j Gamma_j^2, the minimiser of the criterion's
  integrand when no unilateral condition binds (the Coulomb and viscous terms do not
  depend on the torques) — a closed form, the KKT system of an equality-constrained
  least squares. The unilateral conditions (`contact_conditions`) are then checked, not
  imposed: a sample that breaks one is infeasible.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .dynamics import generalized_forces, joint_matrix, mass_matrix
from .kinematics import frames, jacobian, tables
from .robot import Robot

# What each contact holds: the point (a row of the kinematic table) and whether the
# foot's angle is held too (a flat foot), with the foot's body index.
CONTACTS = {
    "flat0": ("sole0", 0, True),  # the support foot flat
    "toe0": ("toe0", 0, False),  # the support foot on its toe
    "heel0": ("heel0", 0, False),
    "flat5": ("sole5", 5, True),  # the swing foot flat
    "toe5": ("toe5", 5, False),
    "heel5": ("heel5", 5, False),  # the swing foot on its heel
}
_B = np.asarray(joint_matrix()).T  # (9, 6)


def contact_rows(contacts: tuple[str, ...]) -> int:
    """The number of rows m that `contacts` hold (3 per flat foot, 2 per point)."""
    unknown = [c for c in contacts if c not in CONTACTS]
    if unknown or not contacts or len(set(contacts)) != len(contacts):
        raise ValueError(
            f"contacts must be distinct names of {sorted(CONTACTS)}, got {list(contacts)}"
        )
    return sum(3 if CONTACTS[c][2] else 2 for c in contacts)


def contact_jacobian(robot: Robot, X, dX, contacts) -> tuple[Array, Array]:
    """A (m, 9), the Jacobian of the held coordinates w.r.t. X, and A' dX (m,), the
    time derivative of A along the motion times dX (the contact's acceleration at
    ddX = 0: holding means A ddX + A' dX = 0)."""
    contact_rows(contacts)
    names = tuple(CONTACTS[c][0] for c in contacts)
    tab = tables(robot, names)
    fr = frames(tab.basis, X[:7], dX[:7], jnp.zeros(7, X.dtype))
    jac = jacobian(tab.coef, tab.basis, fr)  # (k, 2, 7)
    drift = tab.coef @ fr.acc  # (k, 2): the points' accelerations at ddq = 0
    rows, bias = [], []
    for i, c in enumerate(contacts):
        rows.append(jnp.concatenate([jac[i], jnp.eye(2, dtype=X.dtype)], axis=1))
        bias.append(drift[i])
        body, flat = CONTACTS[c][1], CONTACTS[c][2]
        if flat:
            rows.append(jnp.eye(9, dtype=X.dtype)[body][None])
            bias.append(jnp.zeros(1, X.dtype))
    return jnp.concatenate(rows), jnp.concatenate(bias)


class ContactWrench(NamedTuple):
    """Inverse dynamics with a set of contacts: torques (6,) [N m] in theta order, the
    contact forces (m,) in the contacts' order ([Fx, Fz, My] [N, N, N m] per flat foot,
    My about its sole point, counter-clockwise; [Fx, Fz] per point) and the residual (9,)
    of tau - B Gamma - A^T F (zero unless the contacts leave the robot under-actuated and
    the motion breaks the unactuated equation) [N m, N]."""

    torque: Float[Array, "6"]
    force: Array
    residual: Float[Array, "9"]


def contact_inverse_dynamics(robot: Robot, joule, X, dX, ddX, contacts) -> ContactWrench:
    """Torques and contact forces that produce the motion (X, dX, ddX) (9,) with
    `contacts` held (see the module's docstring); `joule` (6,) the Joule factors kJ
    that weigh the torques when the contacts leave a choice."""
    m = contact_rows(contacts)
    X, dX, ddX = (jnp.asarray(x, float) for x in (X, dX, ddX))
    tau = generalized_forces(robot, X, dX, ddX)
    A, _ = contact_jacobian(robot, X, dX, contacts)
    E = jnp.concatenate([jnp.asarray(_B, X.dtype), A.T], axis=1)  # (9, 6 + m)
    if m == 3:
        z = jnp.linalg.solve(E, tau)
    elif m < 3:
        z = jnp.linalg.lstsq(E, tau)[0]
    else:
        # min 1/2 Gamma^T K Gamma s.t. E z = tau: [[W, E^T], [E, 0]] [z, lam] = [0, tau]
        w = jnp.concatenate([jnp.asarray(joule, X.dtype), jnp.zeros(m, X.dtype)])
        n = 6 + m
        kkt = jnp.block([[jnp.diag(w), E.T], [E, jnp.zeros((9, 9), X.dtype)]])
        z = jnp.linalg.solve(kkt, jnp.concatenate([jnp.zeros(n, X.dtype), tau]))[:n]
    return ContactWrench(torque=z[:6], force=z[6:], residual=tau - E @ z)


def contact_conditions(robot: Robot, force, contacts, mu: float) -> Array:
    """The unilateral conditions of each contact, every row >= 0 when it holds [N, N m]:
    Fz >= 0; friction mu Fz -+ Fx >= 0; for a flat foot the centre of pressure on the
    sole, (toe - x_sole) Fz - My >= 0 and My + x_heel Fz >= 0 with the sole from the
    heel (-heel_to_ankle) to the toe (foot_length - heel_to_ankle) about the sole point
    below the ankle. Rows in the contacts' order."""
    contact_rows(contacts)
    out, k = [], 0
    toe = robot.foot_length - robot.heel_to_ankle
    heel = robot.heel_to_ankle
    for c in contacts:
        fx, fz = force[k], force[k + 1]
        out += [fz, mu * fz - fx, mu * fz + fx]
        if CONTACTS[c][2]:
            my = force[k + 2]
            out += [toe * fz - my, my + heel * fz]
            k += 3
        else:
            k += 2
    return jnp.stack(out)


class ContactImpact(NamedTuple):
    """A rigid, inelastic impact after which `contacts` hold: the velocities dX+ (9,),
    the impulses (m,) in the contacts' order (as `ContactWrench.force`, in N s and
    N m s) and the kinetic energy lost [J] (>= 0)."""

    dX: Float[Array, "9"]
    impulse: Array
    kinetic_energy_loss: Array


def contact_impact(robot: Robot, X, dX_minus, contacts) -> ContactImpact:
    """The impact at X that brings the contacts `contacts` (those arriving and those that
    stay) to rest: D (dX+ - dX-) = A^T I, A dX+ = 0, every other contact released
    without an impulse (docs/contacts.md). Whether it is physical — each impulse within
    its contact's conditions, `contact_conditions` applied to `impulse` — is the
    caller's check."""
    m = contact_rows(contacts)
    X, dXm = jnp.asarray(X, float), jnp.asarray(dX_minus, float)
    D = mass_matrix(robot, X)
    A, _ = contact_jacobian(robot, X, dXm, contacts)
    kkt = jnp.block([[D, -A.T], [A, jnp.zeros((m, m), X.dtype)]])
    sol = jnp.linalg.solve(kkt, jnp.concatenate([D @ dXm, jnp.zeros(m, X.dtype)]))
    dXp = sol[:9]
    loss = 0.5 * (dXm @ D @ dXm - dXp @ D @ dXp)
    return ContactImpact(dX=dXp, impulse=sol[9:], kinetic_energy_loss=loss)
