"""Robot and actuator parameters: `eqx.Module` pytrees whose numbers are array leaves.

A batch of robots is a stacked pytree (`jaxgait.stack`), so CK and RK robots of any
radii go through `jax.vmap` together: the knee type is data (CK is RK with r1 = r2 = 0),
never a Python branch. Values follow docs/model.md sections 3 and 4.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

# Fields of Robot that must be strictly positive, and those that must be >= 0.
_POSITIVE = (
    "foot_length",
    "ankle_height",
    "foot_mass",
    "foot_inertia",
    "tibia_length",
    "tibia_mass",
    "tibia_inertia",
    "thigh_length",
    "thigh_mass",
    "thigh_inertia",
    "trunk_length",
    "trunk_mass",
    "trunk_inertia",
    "gravity",
)
_NONNEGATIVE = ("heel_to_ankle", "tibia_com", "thigh_com", "trunk_com", "r1", "r2")
_ANY = ("foot_com_x", "foot_com_z")


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _as_leaf(name: str, value) -> Array:
    if isinstance(value, jax.core.Tracer):
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a real number or array, got {value!r}") from e
    return jnp.asarray(arr, dtype=float)


def _value_text(value) -> str:
    arr = np.asarray(value)
    return f"{arr.item():g}" if arr.ndim == 0 else np.array2string(arr, precision=6)


class Robot(eqx.Module):
    """Geometry and mass properties of the 7-link planar biped (SI units).

    Every field is an array leaf (a scalar, or an array with a leading batch shape
    shared by all fields). Lengths in m, masses in kg, inertias about the CoM in kg m^2.

    Feet: sole length `foot_length` (Lp), heel-to-ankle horizontal distance
    `heel_to_ankle` (lp), ankle height `ankle_height` (hp); CoM at (`foot_com_x`,
    `foot_com_z`) in the foot frame measured from the sole point below the ankle.
    Tibia: CoM `tibia_com` from its knee end. Thigh: CoM `thigh_com` from the hip.
    Trunk: CoM `trunk_com` above the hip. Knee radii `r1` (tibia), `r2` (thigh):
    r1 = r2 = 0 is the conventional revolute knee (CK), otherwise a rolling knee (RK).

    Change fields with `robot.replace(tibia_length=0.4)`, which validates the result like
    the constructor. NOTE: `eqx.tree_at` (and any other pytree surgery) bypasses that
    validation, so a negative mass or a knee radius longer than the tibia set that way
    goes unnoticed; use it only for traced values (e.g. to differentiate w.r.t. a field).
    """

    foot_length: Float[Array, "*batch"]
    heel_to_ankle: Float[Array, "*batch"]
    ankle_height: Float[Array, "*batch"]
    foot_mass: Float[Array, "*batch"]
    foot_inertia: Float[Array, "*batch"]
    foot_com_x: Float[Array, "*batch"]
    foot_com_z: Float[Array, "*batch"]
    tibia_length: Float[Array, "*batch"]
    tibia_mass: Float[Array, "*batch"]
    tibia_inertia: Float[Array, "*batch"]
    tibia_com: Float[Array, "*batch"]
    thigh_length: Float[Array, "*batch"]
    thigh_mass: Float[Array, "*batch"]
    thigh_inertia: Float[Array, "*batch"]
    thigh_com: Float[Array, "*batch"]
    trunk_length: Float[Array, "*batch"]
    trunk_mass: Float[Array, "*batch"]
    trunk_inertia: Float[Array, "*batch"]
    trunk_com: Float[Array, "*batch"]
    r1: Float[Array, "*batch"]
    r2: Float[Array, "*batch"]
    gravity: Float[Array, "*batch"]

    def __init__(self, **fields):
        names = [f for f in self.__dataclass_fields__]
        missing = [n for n in names if n not in fields]
        unknown = [n for n in fields if n not in names]
        if unknown:
            raise ValueError(f"unknown Robot field(s) {unknown}; valid fields are {names}")
        if missing:
            raise ValueError(f"missing Robot field(s) {missing}")
        for n in names:
            setattr(self, n, _as_leaf(n, fields[n]))

    def __check_init__(self):
        leaves = {n: getattr(self, n) for n in self.__dataclass_fields__}
        concrete = {n: np.asarray(v) for n, v in leaves.items() if _is_concrete(v)}
        shapes = {v.shape for v in concrete.values()}
        if len(shapes) > 1:
            detail = ", ".join(f"{n}: {v.shape}" for n, v in concrete.items())
            raise ValueError(f"Robot fields must all have the same shape, got {detail}")
        for n, v in concrete.items():
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Robot.{n} must be finite, got {_value_text(v)}")
            if n in _POSITIVE and not np.all(v > 0):
                raise ValueError(f"Robot.{n} must be > 0, got {_value_text(v)}")
            if n in _NONNEGATIVE and not np.all(v >= 0):
                raise ValueError(f"Robot.{n} must be >= 0, got {_value_text(v)}")
        pairs = (
            ("r1", "tibia_length", "knee radius r1 must be smaller than the tibia length"),
            ("r2", "thigh_length", "knee radius r2 must be smaller than the thigh length"),
            ("heel_to_ankle", "foot_length", "heel_to_ankle must be smaller than foot_length"),
            ("tibia_com", "tibia_length", "tibia_com must not exceed tibia_length"),
            ("thigh_com", "thigh_length", "thigh_com must not exceed thigh_length"),
        )
        for small, big, msg in pairs:
            if small in concrete and big in concrete:
                s, b = concrete[small], concrete[big]
                strict = small in ("r1", "r2", "heel_to_ankle")
                bad = s >= b if strict else s > b
                if np.any(bad):
                    raise ValueError(
                        f"{msg}: Robot.{small}={_value_text(s)}, Robot.{big}={_value_text(b)}"
                    )

    @property
    def total_mass(self) -> Float[Array, "*batch"]:
        """Sum of the 7 bodies' masses [kg] (2 feet, 2 tibias, 2 thighs, trunk)."""
        return 2 * (self.foot_mass + self.tibia_mass + self.thigh_mass) + self.trunk_mass

    @property
    def leg_length(self) -> Float[Array, "*batch"]:
        """Hip height above the ankle with a straight leg, l1 + l2 (CK and RK alike)."""
        return self.tibia_length + self.thigh_length

    def replace(self, **changes) -> Robot:
        """A copy with some fields changed, validated like a new Robot."""
        fields = {n: getattr(self, n) for n in self.__dataclass_fields__}
        fields.update(changes)
        return Robot(**fields)


JOINTS = ("support ankle", "support knee", "support hip", "swing hip", "swing knee", "swing ankle")


class Friction(eqx.Module):
    """Per-joint coefficients (6,) of the extra friction models, in theta order: `load`
    mu and `load_back` mu_back [dimensionless], `static_excess` Cst - Cs [N m] and
    `stribeck_speed` v_s [rad/s]. Each must be finite and >= 0 (`stribeck_speed` > 0);
    a bad value fails here, naming the field."""

    load: Float[Array, "*batch 6"]
    load_back: Float[Array, "*batch 6"]
    static_excess: Float[Array, "*batch 6"]
    stribeck_speed: Float[Array, "*batch 6"]

    def __init__(self, load=0.0, load_back=0.0, static_excess=0.0, stribeck_speed=0.1):
        for name, v in (("load", load), ("load_back", load_back),
                        ("static_excess", static_excess),
                        ("stribeck_speed", stribeck_speed)):  # fmt: skip
            leaf = _as_leaf(name, v)
            if _is_concrete(leaf) and np.ndim(leaf) == 0:
                leaf = np.full(6, float(leaf))
            setattr(self, name, leaf)

    def __check_init__(self):
        for n in ("load", "load_back", "static_excess", "stribeck_speed"):
            v = getattr(self, n)
            if not _is_concrete(v):
                continue
            v = np.asarray(v)
            text = f"{v.flat[0]:g}" if v.size and np.all(v == v.flat[0]) else _value_text(v)
            if v.shape[-1:] != (6,):
                raise ValueError(f"Friction.{n} must have shape (..., 6), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Friction.{n} must be finite, got {text}")
            if n == "stribeck_speed" and not np.all(v > 0):
                raise ValueError(f"Friction.stribeck_speed must be > 0, got {text}")
            if not np.all(v >= 0):
                raise ValueError(f"Friction.{n} must be >= 0, got {text}")


def _checked_drives(drives) -> tuple:
    """`drives` as a tuple of linear drives, at most one per joint, no joint spanned by
    two drives that each span several (a bi-articular drive gives its other joints a
    torque that their own actuators then take up: docs/drives.md), or a ValueError naming
    the entry."""
    if not isinstance(drives, tuple | list):
        raise ValueError(f"Actuators.drives must be a tuple of LinearDrive, got {drives!r}")
    seen, spanned = set(), {}
    for k, d in enumerate(drives):
        if type(d).__name__ != "LinearDrive":
            raise ValueError(f"Actuators.drives[{k}] must be a LinearDrive, got {d!r}")
        if d.joint in seen:
            raise ValueError(f"Actuators.drives has two drives for joint {d.joint}")
        seen.add(d.joint)
        for j in d.joints if len(d.joints) > 1 else ():
            if j in spanned:
                raise ValueError(
                    f"Actuators.drives[{k}] and drives[{spanned[j]}] both span joint {j} and "
                    "other joints: at most one drive across several joints per joint"
                )
            spanned[j] = k
    return tuple(drives)


class Actuators(eqx.Module):
    """Per-joint actuator and friction coefficients, in the theta order of docs/model.md §1.

    `joule` kJ [W/(N m)^2], `coulomb` Cs [N m], `viscous` Fv [N m s]; each (*batch, 6)
    for [support ankle, support knee, support hip, swing hip, swing knee, swing ankle].

    `friction`: the transmission's extra friction models (`Friction`: load-dependent,
    Stribeck; docs/friction.md) or None, the study's model (the default). `drives`: linear
    drives (`LinearDrive`, docs/drives.md), at most one per joint, each spanning its joint
    alone; a joint with one loses the drive's Joule, viscous and Coulomb terms instead of
    its rotary coefficients here (which are then ignored).

    Every coefficient must be finite and >= 0. Change fields with
    `act.replace(joule=...)`, which validates the result like the constructor. NOTE:
    `eqx.tree_at` bypasses that validation (a negative Joule factor set that way yields a
    negative, "feasible" criterion); use it only for traced values.
    """

    joule: Float[Array, "*batch 6"]
    coulomb: Float[Array, "*batch 6"]
    viscous: Float[Array, "*batch 6"]
    friction: Friction | None
    drives: tuple

    def __init__(self, joule, coulomb, viscous, friction=None, drives=()):
        self.joule = _as_leaf("joule", joule)
        self.coulomb = _as_leaf("coulomb", coulomb)
        self.viscous = _as_leaf("viscous", viscous)
        if friction is not None and not isinstance(friction, Friction):
            raise ValueError(
                f"Actuators.friction must be a jaxgait Friction or None, got {friction!r}"
            )
        self.friction = friction
        self.drives = _checked_drives(drives)

    def __check_init__(self):
        for n in ("joule", "coulomb", "viscous"):
            v = getattr(self, n)
            if not _is_concrete(v):
                continue
            v = np.asarray(v)
            if v.ndim == 0 or v.shape[-1] != 6:
                raise ValueError(f"Actuators.{n} must have shape (..., 6), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Actuators.{n} must be finite, got {_value_text(v)}")
            if not np.all(v >= 0):
                raise ValueError(f"Actuators.{n} must be >= 0, got {_value_text(v)}")
        shapes = {np.shape(getattr(self, n)) for n in ("joule", "coulomb", "viscous")}
        if self.friction is not None:
            shapes.add(np.shape(self.friction.load))
        if len(shapes) > 1:
            raise ValueError(f"Actuators fields must have the same shape, got {shapes}")

    def replace(self, **changes) -> Actuators:
        """A copy with some of `joule`, `coulomb`, `viscous`, `friction`, `drives` changed,
        validated like new Actuators (finite, >= 0, shape (..., 6))."""
        names = ("joule", "coulomb", "viscous", "friction", "drives")
        unknown = [n for n in changes if n not in names]
        if unknown:
            raise ValueError(
                f"unknown Actuators field(s) {unknown}; valid fields are {list(names)}"
            )
        fields = {n: getattr(self, n) for n in names}
        fields.update(changes)
        return Actuators(**fields)


def hydroid(knee: str = "ck", r1: float = 0.05, r2: float = 0.05) -> Robot:
    """The HYDROID biped of docs/model.md section 3, with revolute ("ck") or rolling ("rk") knees.

    `r1`, `r2` (m) are the rolling-knee radii on the tibia and on the thigh; they are
    ignored (set to 0) for knee="ck".
    """
    if knee not in ("ck", "rk"):
        raise ValueError(f"knee must be 'ck' or 'rk', got {knee!r}")
    for name, r in (("r1", r1), ("r2", r2)):
        if not isinstance(r, int | float | np.floating | np.integer) or not math.isfinite(r):
            raise ValueError(f"{name} must be a finite number, got {r!r}")
    if knee == "ck":
        r1 = r2 = 0.0
    return Robot(
        foot_length=0.207,
        heel_to_ankle=0.072,
        ankle_height=0.064,
        foot_mass=0.678,
        foot_inertia=0.001,
        foot_com_x=0.013,
        foot_com_z=0.032,
        tibia_length=0.392,
        tibia_mass=2.188,
        tibia_inertia=0.028,
        tibia_com=0.168,
        thigh_length=0.392,
        thigh_mass=5.025,
        thigh_inertia=0.066,
        thigh_com=0.168,
        trunk_length=0.543,
        trunk_mass=29.270,
        trunk_inertia=0.81,
        trunk_com=0.192,
        r1=r1,
        r2=r2,
        gravity=9.81,
    )


def hydroid_actuators(coulomb: bool = True) -> Actuators:
    """HYDROID's actuators (docs/model.md section 4); `coulomb=False` sets Cs = 0."""
    if not isinstance(coulomb, bool | np.bool_):
        raise ValueError(f"coulomb must be True or False, got {coulomb!r}")
    # ankle, knee, hip, hip, knee, ankle
    kj = [0.016, 0.039, 0.010, 0.010, 0.039, 0.016]
    cs = [1.608, 1.260, 2.204, 2.204, 1.260, 1.608]
    fv = [0.367, 0.207, 0.902, 0.902, 0.207, 0.367]
    return Actuators(joule=kj, coulomb=cs if coulomb else [0.0] * 6, viscous=fv)


def stack(items: Sequence[eqx.Module]) -> eqx.Module:
    """Stack Robots (or Actuators) into one batched pytree with a leading axis."""
    items = list(items)
    if not items:
        raise ValueError("stack needs at least one item, got an empty sequence")
    structures = [jax.tree.structure(x) for x in items]
    if any(s != structures[0] for s in structures[1:]):
        k = next(i for i, s in enumerate(structures) if s != structures[0])
        hint = (
            (
                " (one Actuators has a Friction and another none: give each one a Friction;"
                " Friction() is the study's model)"
            )
            if isinstance(items[0], Actuators)
            else ""
        )
        raise ValueError(f"stack needs items of one kind and structure; item {k} differs "
                         f"from item 0{hint}")  # fmt: skip
    return jax.tree.map(lambda *xs: jnp.stack(xs), *items)


def check_single(robot: Robot, name: str = "robot") -> Robot:
    """Raise a ValueError if `robot` carries a batch axis (functions take one robot)."""
    if not isinstance(robot, Robot):
        raise ValueError(f"{name} must be a jaxgait.Robot, got {type(robot).__name__}")
    shape = jnp.shape(robot.r1)
    if shape != ():
        raise ValueError(
            f"{name} has batch shape {shape}; functions take one robot: use jax.vmap over a "
            "stacked batch"
        )
    return robot
