"""Knee coordinates: the exact solve's variables (docs/exact.md, "The problem solved").

In p, the start posture comes from the hip position by the legs' inverse geometry, whose
knee angle has an infinite derivative at full extension (d phi / d|leg|
~ 1 / sqrt(d_max - |leg|)), and optima press the support leg straight there. The exact
solve therefore works in *knee coordinates* u: p with (xH0, zH0) replaced by the two knee
angles (phi_sup, phi_sw) >= 0 at t = 0. Each leg's hip-to-ankle length is a smooth
function of its knee angle (`_leg_terms`), the hip is where the two circles around the
ankles meet, and a straight knee becomes the plain bound phi = 0. The two are the same
gait: `to_knee_coordinates` and `from_knee_coordinates` map one to the other.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._gait.step import PARAM_LOWER, PARAM_UPPER, start_posture
from .._gait.terms import T_MIN
from .._model.kinematics import _leg_terms, knee_weights
from .._runtime.jit import one_gait_jit

PHI_MAX = 2.5  # rad: the knee angles' upper bound in the solve
T_MAX = 3.0  # s

# the names of u's entries (the bounds of the certificate are "bound:<name>")
U_NAMES = (
    ("phi_sup", "phi_sw", "a60")
    + tuple(f"b{i}1" for i in range(1, 7))
    + tuple(f"a{i}2" for i in range(1, 7))
    + ("T",)
)


def _leg_length2(robot, phi):
    """|hip - ankle|^2 [m^2] of a leg with knee angle phi, and the leg terms (x/phi, z)."""
    l1, l2 = robot.tibia_length, robot.thigh_length
    l1p, l2p, R = l1 - robot.r1, l2 - robot.r2, robot.r1 + robot.r2
    w1, w2 = knee_weights(robot)
    x_over_phi, z, f, _ = _leg_terms(l1p, l2p, R, w1, w2, phi * phi)
    return f, x_over_phi, z


def posture_from_knees(robot, phi_sup, phi_sw, step_length):
    """q(0) (7,) with both feet flat (support sole at x = 0, swing at -L) and the given
    knee angles, and the hip's height above the ankles squared [m^2] (> 0 when the two
    legs can meet: the circles around the ankles intersect)."""
    hp = robot.ankle_height
    L = step_length
    fs, xs, zs = _leg_length2(robot, phi_sup)
    fw, xw, zw = _leg_length2(robot, phi_sw)
    x = (fw - fs - L * L) / (2 * L)  # the hip's x, from |H - A_sup|^2 and |H - A_sw|^2
    h2 = fs - x * x
    h = jnp.sqrt(jnp.maximum(h2, 1e-12))
    zero = 0.0 * hp
    tib_s = jnp.arctan2(-x, h) - jnp.arctan2(-xs * phi_sup, zs)
    tib_w = jnp.arctan2(-(x + L), h) - jnp.arctan2(-xw * phi_sw, zw)
    q = jnp.stack([zero, tib_s, tib_s + phi_sup, tib_w + phi_sw, tib_w, zero, zero])
    return q, jnp.stack([x, hp + h]), h2


def to_knee_coordinates(robot, p, speed):
    """u (16,): p with (xH0, zH0) replaced by the start's (support, swing) knee angles."""
    p = jnp.asarray(p, dtype=float)
    q, _, _ = start_posture(robot, p[0:2], speed * p[15])  # the step's own placement
    return jnp.concatenate([jnp.stack([q[2] - q[1], q[3] - q[4]]), p[2:]])


def from_knee_coordinates(robot, u, speed):
    """p (16,) of the gait with knee coordinates u (the inverse of `to_knee_coordinates`
    where both legs are within reach)."""
    u = jnp.asarray(u, dtype=float)
    _, hip, _ = posture_from_knees(robot, u[0], u[1], speed * u[15])
    return jnp.concatenate([hip, u[2:]])


# the solve's own calls, compiled: run eagerly, each is hundreds of small dispatches
_to_u = one_gait_jit(to_knee_coordinates)
_from_u = one_gait_jit(from_knee_coordinates)


def _bounds():
    """(lo, hi) (16,) of u in the solve: the knee angles in [0, PHI_MAX], an upright
    trunk (|a60| within PARAM_LOWER/UPPER, docs/model.md 7), T in [T_MIN, T_MAX]."""
    lo = np.full(16, -np.inf)
    hi = np.full(16, np.inf)
    lo[0:2], hi[0:2] = 0.0, PHI_MAX
    lo[2], hi[2] = PARAM_LOWER[2], PARAM_UPPER[2]  # an upright trunk (docs/model.md 7)
    lo[15], hi[15] = T_MIN, T_MAX
    return lo, hi
