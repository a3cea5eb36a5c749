"""Linear drives: a drive between two attachment points on two bodies, its length, its
moment arms and its losses at one sample (docs/drives.md).

A point of body i is given in the body's own frame, origin at the body's lower joint
(the ankle for a tibia and a foot, the thigh's rolling-surface centre C2 for a thigh,
which is the knee for CK, the hip for the trunk), x along v(q_i) and z along u(q_i)
(docs/model.md §1: for a link, z points along it towards its upper joint). A drive
between points A (on `base`) and B (on `tip`) has the length l(q) = |B - A|; it spans
the joints on the bodies' path through the chain 0 - 1 - 2 - 6 - 3 - 4 - 5 (joint j
between the j-th and (j+1)-th body of that path), and its moment arms are

    r_j(q) = d l / d theta_j    (6,), zero for the joints it does not span,

so that a force F along it (positive when it pushes A and B apart) gives the joint
torques Gamma = F r and the power F dl/dt = Gamma . dtheta/dt. l depends on relative
angles only (turning the whole robot leaves it), so d l / d q = S^T r with theta = S q
has the unique solution r (S of `joint_matrix`, rank 6). The rolling knee's contact is
in the kinematic table, so a drive across an RK knee has the moment arm that the rolling
gives it.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .dynamics import joint_matrix
from .kinematics import frames, tables
from .robot import Robot, _as_leaf, _is_concrete, _value_text, check_single

BODIES = ("support foot", "support tibia", "support thigh", "swing thigh", "swing tibia",
          "swing foot", "trunk")  # fmt: skip
DRIVE_BODIES = BODIES  # (its public name)
# the origin of each body's frame: its lower joint (a point of the kinematic table)
ORIGINS = ("ankle0", "ankle0", "knee_c2", "knee_c2_swing", "ankle5", "ankle5", "hip")
CHAIN = (0, 1, 2, 6, 3, 4, 5)  # joint j lies between CHAIN[j] and CHAIN[j + 1]
MIN_MOMENT_ARM = 5e-3  # m: a drive whose |r_j| falls below this on its range is refused
_S7 = np.asarray(joint_matrix())[:, :7]


def spanned_joints(base: int, tip: int) -> tuple[int, ...]:
    """The joints on the chain's path between bodies `base` and `tip`."""
    a, b = sorted((CHAIN.index(base), CHAIN.index(tip)))
    return tuple(range(a, b))


class LinearDrive(eqx.Module):
    """A linear drive for joint `joint` (0..5, `jg.JOINTS` order) between a point of body
    `base` and a point of body `tip` (0..6, `BODIES` order; points (x, z) [m] in each
    body's frame), with losses in its own units: `joule` kJ_lin [W/N^2] (the winding's
    loss per squared force), `coulomb` [N], `viscous` [N s/m] on the stroke speed; the
    stroke's range [stroke_min, stroke_max] [m] and the largest force `force_max` [N].

    Bad values fail here, naming the field: coefficients must be finite and >= 0, the
    two bodies must differ and the drive must span its joint. Whether its attachment
    points give it a moment arm over the joint's range, and whether its stroke reaches,
    depends on the robot: `check_drive`.

    `limits` (static, read here from the values given): the limits that are constraints
    of a gait (docs/drives.md): "stroke_min" when stroke_min > 0, "stroke_max" and
    "force_max" when finite (a traced value counts as a limit). A drive with none adds
    no constraint. NOTE: `eqx.tree_at` keeps `limits` as it was; build a new drive to
    add or remove a limit.
    """

    joint: int = eqx.field(static=True)
    base: int = eqx.field(static=True)
    tip: int = eqx.field(static=True)
    base_point: Float[Array, "2"]
    tip_point: Float[Array, "2"]
    joule: Array
    coulomb: Array
    viscous: Array
    stroke_min: Array
    stroke_max: Array
    force_max: Array
    limits: tuple = eqx.field(static=True)

    def __init__(self, joint, base, tip, base_point, tip_point, joule, coulomb=0.0,
                 viscous=0.0, stroke_min=0.0, stroke_max=math.inf, force_max=math.inf):  # fmt: skip
        for name, v in (("joint", joint), ("base", base), ("tip", tip)):
            hi = 5 if name == "joint" else 6
            if not isinstance(v, int | np.integer) or not 0 <= v <= hi:
                raise ValueError(f"LinearDrive.{name} must be an integer in 0..{hi}, got {v!r}")
        if base == tip:
            raise ValueError(f"LinearDrive.base and tip must be two bodies, got {base} twice")
        if joint not in spanned_joints(base, tip):
            raise ValueError(
                f"LinearDrive.joint {joint} is not between {BODIES[base]} and {BODIES[tip]}"
                f" (they span joints {list(spanned_joints(base, tip))})"
            )
        self.joint, self.base, self.tip = int(joint), int(base), int(tip)
        self.base_point = _as_leaf("base_point", base_point)
        self.tip_point = _as_leaf("tip_point", tip_point)
        for name, v in (("joule", joule), ("coulomb", coulomb), ("viscous", viscous),
                        ("stroke_min", stroke_min), ("stroke_max", stroke_max),
                        ("force_max", force_max)):  # fmt: skip
            setattr(self, name, _as_leaf(name, v))
        self.limits = _limits(self.stroke_min, self.stroke_max, self.force_max)

    def __check_init__(self):
        for n in ("base_point", "tip_point"):
            v = getattr(self, n)
            if _is_concrete(v) and (np.shape(v) != (2,) or not np.all(np.isfinite(v))):
                raise ValueError(f"LinearDrive.{n} must be 2 finite numbers (x, z) [m], "
                                 f"got {_value_text(v)}")  # fmt: skip
        for n in ("joule", "coulomb", "viscous", "stroke_min", "stroke_max", "force_max"):
            v = getattr(self, n)
            if not _is_concrete(v):
                continue
            finite = n in ("joule", "coulomb", "viscous", "stroke_min")
            if np.any(np.isnan(v)) or (finite and not np.all(np.isfinite(v))):
                raise ValueError(f"LinearDrive.{n} must be a finite number, got {_value_text(v)}")
            if not np.all(np.asarray(v) >= 0):
                raise ValueError(f"LinearDrive.{n} must be >= 0, got {_value_text(v)}")
        lo, hi = self.stroke_min, self.stroke_max
        if _is_concrete(lo) and _is_concrete(hi) and not np.all(np.asarray(hi) > lo):
            raise ValueError(f"LinearDrive.stroke_max must exceed stroke_min, got "
                             f"{_value_text(hi)} <= {_value_text(lo)}")  # fmt: skip

    @property
    def joints(self) -> tuple[int, ...]:
        """The joints the drive spans (it gives each a torque F r_j)."""
        return spanned_joints(self.base, self.tip)


def _limits(stroke_min, stroke_max, force_max) -> tuple[str, ...]:
    """`LinearDrive.limits` from its values (traced values count as limits)."""

    def on(v, test):
        return not _is_concrete(v) or bool(np.any(test(np.asarray(v))))

    return tuple(n for n, v, test in (("stroke_min", stroke_min, lambda x: x > 0),
                                      ("stroke_max", stroke_max, np.isfinite),
                                      ("force_max", force_max, np.isfinite))
                 if on(v, test))  # fmt: skip


def _point(robot: Robot, q, body: int, xz) -> Float[Array, "2"]:
    """Point xz of body `body`'s frame, relative to the hip, at the angles q (7,)."""
    tab = tables(robot, (ORIGINS[body],))
    origin = (tab.coef @ frames(tab.basis, q).pos)[0]
    s, c = jnp.sin(q[body]), jnp.cos(q[body])
    return origin + xz[0] * jnp.stack([c, s]) + xz[1] * jnp.stack([-s, c])


def drive_length(robot: Robot, drive: LinearDrive, q: Float[Array, "7"]) -> Array:
    """l(q) [m]: the distance between the drive's attachment points at the angles q."""
    d = _point(robot, q, drive.tip, drive.tip_point) - _point(
        robot, q, drive.base, drive.base_point
    )
    return jnp.sqrt(d @ d)


def moment_arms(robot: Robot, drive: LinearDrive, q: Float[Array, "7"]) -> Float[Array, "6"]:
    """r = d l / d theta (6,) [m]: the torque on each joint per newton of drive force."""
    dl_dq = jax.grad(lambda x: drive_length(robot, drive, x))(jnp.asarray(q, float))
    # dl/dq = S^T r and dl/dq is orthogonal to the null space of S (a whole-robot turn):
    # r = (S S^T)^-1 S dl/dq
    return jnp.linalg.solve(_S7 @ _S7.T, _S7 @ dl_dq)


# q for a unit angle of each joint alone (q0 = 0): l(theta_j) = l(theta_j * this row)
_JOINT_DIRECTIONS = np.stack(
    [np.concatenate([[0.0], np.linalg.solve(_S7[:, 1:], e)]) for e in np.eye(6)]
)


# the other leg's body of each body (the trunk is its own): a step's relabelling
OTHER_LEG = (5, 4, 3, 2, 1, 0, 6)


def mirrored_drive(drive: LinearDrive) -> LinearDrive:
    """The same drive on the other leg: joint j -> 5 - j, each body to its counterpart
    (support tibia <-> swing tibia, ...), the same points in the bodies' own frames and
    the same coefficients. A physical robot's drive serves one joint of each role in
    turn (the support knee in one step, the swing knee in the next), so a leg's drive is
    the pair (drive, mirrored_drive(drive)): at equal joint angles the two have the same length
    and moment arm."""
    return LinearDrive(5 - drive.joint, OTHER_LEG[drive.base], OTHER_LEG[drive.tip],
                       drive.base_point, drive.tip_point, drive.joule, drive.coulomb,
                       drive.viscous, drive.stroke_min, drive.stroke_max,
                       drive.force_max)  # fmt: skip


def joint_posture(theta_j: float, joint: int) -> np.ndarray:
    """Absolute angles q (7,) with every joint angle 0 but `joint`'s, theta_j [rad] (the
    bodies beyond the joint from the support foot turned by it; theta = S7 q, q0 = 0)."""
    return theta_j * _JOINT_DIRECTIONS[joint]


def check_drive(robot: Robot, drive: LinearDrive, theta_min: float, theta_max: float,
                n: int = 65) -> tuple[float, float]:  # fmt: skip
    """Raise a ValueError if, over the joint's range [theta_min, theta_max] [rad] (the
    other joints straight), the moment arm |r_j| falls below `MIN_MOMENT_ARM` or changes
    sign, or the length leaves [stroke_min, stroke_max]; else return the length's range
    (l_min, l_max) [m]."""
    check_single(robot)
    if not theta_max > theta_min:
        raise ValueError(f"theta_max must exceed theta_min, got {theta_max} <= {theta_min}")
    grid = np.linspace(theta_min, theta_max, n)
    qs = jnp.asarray(np.stack([joint_posture(t, drive.joint) for t in grid]))
    r = np.asarray(jax.vmap(lambda q: moment_arms(robot, drive, q))(qs))[:, drive.joint]
    ell = np.asarray(jax.vmap(lambda q: drive_length(robot, drive, q))(qs))
    k = int(np.argmin(np.abs(r)))
    if abs(r[k]) < MIN_MOMENT_ARM:
        raise ValueError(
            f"LinearDrive for joint {drive.joint}: moment arm {r[k]:.3g} m at theta = "
            f"{grid[k]:.3g} rad (|r| must stay >= {MIN_MOMENT_ARM} m over "
            f"[{theta_min:g}, {theta_max:g}] rad): move base_point or tip_point off the joint"
        )
    flips = np.flatnonzero(np.sign(r) != np.sign(r[0]))
    if flips.size:
        raise ValueError(
            f"LinearDrive for joint {drive.joint}: its moment arm changes sign near theta = "
            f"{grid[flips[0]]:.3g} rad (the drive's line passes through the joint there, on "
            f"[{theta_min:g}, {theta_max:g}] rad): move base_point or tip_point off the joint"
        )
    lo, hi = float(ell.min()), float(ell.max())
    if lo < float(drive.stroke_min) or hi > float(drive.stroke_max):
        raise ValueError(
            f"LinearDrive for joint {drive.joint}: its length spans [{lo:.4g}, {hi:.4g}] m "
            f"over the range, beyond its stroke [{float(drive.stroke_min):.4g}, "
            f"{float(drive.stroke_max):.4g}] m"
        )
    return lo, hi


def screw_drive_joule(resistance: float, torque_constant: float, lead: float,
                      efficiency: float = 1.0) -> float:  # fmt: skip
    """kJ_lin [W/N^2] of a motor driving a screw: the motor torque for a force F is
    F lead / (2 pi efficiency), its current that over the torque constant k_t [N m/A],
    the winding's loss R i^2 (R [ohm]): kJ_lin = R (lead / (2 pi efficiency k_t))^2."""
    for name, v in (("resistance", resistance), ("torque_constant", torque_constant),
                    ("lead", lead), ("efficiency", efficiency)):  # fmt: skip
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if efficiency > 1:
        raise ValueError(f"efficiency must be <= 1, got {efficiency!r}")
    return resistance * (lead / (2 * math.pi * efficiency * torque_constant)) ** 2


# |r| below which the drive's force F = Gamma / r is taken at this moment arm (finite
# losses for a drive the gait turns past its dead point; check_drive refuses such drives
# beforehand, on the joint's range)
MOMENT_ARM_FLOOR = 1e-3  # m


def length_of_angle(robot: Robot, drive: LinearDrive, theta) -> Array:
    """l [m] of a drive that spans its joint alone, as a function of that joint's angle
    theta [rad] (it depends on no other angle)."""
    return drive_length(robot, drive, theta * _JOINT_DIRECTIONS[drive.joint])


def length_of_angles(robot: Robot, drive: LinearDrive, theta) -> Array:
    """l [m] of any drive as a function of the angles theta (len(drive.joints),) [rad] of
    the joints it spans (`LinearDrive.joints` order; it depends on no other angle)."""
    q = sum(theta[i] * _JOINT_DIRECTIONS[j] for i, j in enumerate(drive.joints))
    return drive_length(robot, drive, q)


def drive_power_terms(robot: Robot, drive: LinearDrive, theta, torque, rate):
    """(Joule, viscous) loss power [W] of the drive at one sample from its joint's angle,
    torque and rate: kJ_lin (Gamma / r)^2 and Fv_lin (r dtheta)^2, r = dl/dtheta (its
    Coulomb loss Cs_lin |dl/dt| is integrated exactly, `mapped_total_variation`)."""
    r = jax.grad(lambda t: length_of_angle(robot, drive, t))(theta)
    r2 = jnp.maximum(r * r, MOMENT_ARM_FLOOR**2)
    return drive.joule * torque**2 / r2, drive.viscous * r2 * rate**2
