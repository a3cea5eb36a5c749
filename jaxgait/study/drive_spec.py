"""Linear drives in a study's configuration (`[[drives]]`) and on the command line
(`jaxgait optimize --drive`), validated before any work starts (docs/drives.md, "In a
study and on the command line").

A drive is a `DriveSpec`: its joint by name (`JOINTS`, as `jg.JOINTS`; "_" for a space;
"knee", "hip" or "ankle" for the same drive in both legs: two specs),
its two bodies by name (`BODIES`, as `jg.DRIVE_BODIES`, or a short name, "foot", "tibia",
"thigh" or "trunk": the body of that kind next to the joint), its attachment points and
its coefficients and limits, the keyword arguments of `jg.LinearDrive`. Bad values raise
`ConfigError` naming the field and the value.

NOTE: like config.py, this module imports only the standard library and errors.py (the
command line loads them before JAX); the names are jaxgait's, checked equal by
tests/test_drive_config.py.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .errors import ConfigError

JOINTS = ("support ankle", "support knee", "support hip", "swing hip", "swing knee",
          "swing ankle")  # fmt: skip
BODIES = ("support foot", "support tibia", "support thigh", "swing thigh", "swing tibia",
          "swing foot", "trunk")  # fmt: skip
CHAIN = (0, 1, 2, 6, 3, 4, 5)  # joint j lies between bodies CHAIN[j] and CHAIN[j + 1]
SHORT = ("foot", "tibia", "thigh", "trunk")
LEGS = ("ankle", "knee", "hip")  # a joint named without its role: both legs' drives
REQUIRED = ("joint", "base", "tip", "base_point", "tip_point", "joule")
OPTIONAL = {"coulomb": 0.0, "viscous": 0.0, "stroke_min": 0.0, "stroke_max": math.inf,
            "force_max": math.inf}  # fmt: skip
KEYS = REQUIRED + tuple(OPTIONAL)
EXAMPLE = "support_knee:tibia=-0.08,0.19:thigh=-0.08,0.15:joule=2.5e-4:force_max=800"
UNITS = {"joule": "W/N^2", "coulomb": "N", "viscous": "N s/m", "stroke_min": "m",
         "stroke_max": "m", "force_max": "N"}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class DriveSpec:
    """One linear drive (`jg.LinearDrive`'s fields, with names for the joint and the
    bodies): points (x, z) [m] in each body's frame; joule [W/N^2], coulomb [N], viscous
    [N s/m]; stroke_min, stroke_max [m] and force_max [N] (inf: no limit)."""

    joint: str
    base: str
    tip: str
    base_point: tuple[float, float]
    tip_point: tuple[float, float]
    joule: float
    coulomb: float = 0.0
    viscous: float = 0.0
    stroke_min: float = 0.0
    stroke_max: float = math.inf
    force_max: float = math.inf

    def linear_drive_args(self) -> dict[str, Any]:
        """The keyword arguments of `jg.LinearDrive` (joint and bodies as indices)."""
        d = dataclasses.asdict(self)
        d.update(joint=JOINTS.index(self.joint), base=BODIES.index(self.base),
                 tip=BODIES.index(self.tip), base_point=list(self.base_point),
                 tip_point=list(self.tip_point))  # fmt: skip
        return d

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON (records, fingerprints): points as lists, an infinite
        limit as None."""
        d = dataclasses.asdict(self)
        d.update(base_point=list(self.base_point), tip_point=list(self.tip_point))
        return {k: (None if isinstance(v, float) and math.isinf(v) else v) for k, v in d.items()}

    def flag(self) -> str:
        """The drive in `--drive`'s syntax (`parse_drive_flag` reads it back)."""
        parts = [
            self.joint.replace(" ", "_"),
            f"{self.base.replace(' ', '_')}={self.base_point[0]!r},{self.base_point[1]!r}",
            f"{self.tip.replace(' ', '_')}={self.tip_point[0]!r},{self.tip_point[1]!r}",
        ]
        parts += [f"{k}={getattr(self, k)!r}" for k in ("joule", *OPTIONAL)
                  if k == "joule" or getattr(self, k) != OPTIONAL[k]]  # fmt: skip
        return ":".join(parts)


def _fail(key, value, why):
    raise ConfigError(f"{key} = {value!r}: {why}")


def _joint(key, value) -> str:
    name = value.replace("_", " ") if isinstance(value, str) else value
    if name not in JOINTS:
        _fail(key, value, f"must be a joint, one of {list(JOINTS)} ('_' for the space), or "
              f"one of {list(LEGS)} for the same drive in both legs")  # fmt: skip
    return name


def _body(key, value, joint: str) -> str:
    """A body's full name: a full name or a short one (the body of that kind next to the
    joint; "trunk" is the trunk)."""
    j = JOINTS.index(joint)
    near = [BODIES[CHAIN[j]], BODIES[CHAIN[j + 1]]]
    name = value.replace("_", " ") if isinstance(value, str) else value
    if name in SHORT:
        match = [b for b in near + ["trunk"] if b.split()[-1] == name]
        if not match:
            _fail(key, value, f"is no body next to the {joint} ({near}): give its full name, "
                  f"one of {list(BODIES)}")  # fmt: skip
        name = match[0]
    if name not in BODIES:
        _fail(key, value, f"must be a body, one of {list(BODIES)} or a short name "
              f"{list(SHORT)}")  # fmt: skip
    return name


def _spans(key, value, joint: str, base: str, tip: str) -> None:
    """The joint must lie between the two bodies on the chain (a drive may span more
    joints, e.g. a trunk-tibia knee drive spans the hip too)."""
    a, b = sorted((CHAIN.index(BODIES.index(base)), CHAIN.index(BODIES.index(tip))))
    if not a <= JOINTS.index(joint) < b:
        _fail(key, value, f"the {joint} is not between {base} and {tip} (they span "
              f"{[JOINTS[k] for k in range(a, b)]})")  # fmt: skip


def _number(key, value, finite=True, positive=False) -> float:
    if value is None and not finite:
        return math.inf  # (a record's JSON: an infinite limit)
    if isinstance(value, bool) or not isinstance(value, int | float):
        _fail(key, value, "must be a number")
    if math.isnan(value) or (finite and math.isinf(value)):
        _fail(key, value, "must be finite" if finite else "must be a number (inf: no limit)")
    if value < 0 or (positive and value == 0):
        _fail(key, value, f"must be {'>' if positive else '>='} 0")
    return float(value)


def _point(key, value) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        _fail(key, value, "must be two numbers [x, z] [m] in the body's frame")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            _fail(key, value, "must be two finite numbers [x, z] [m] in the body's frame")
    if any(abs(v) > 2.0 for v in value):
        _fail(key, value, "lies more than 2 m from its body's origin")
    return float(value[0]), float(value[1])


def parse_drive(table: Any, where: str = "drives[0]") -> DriveSpec:
    """A `DriveSpec` from one `[[drives]]` table (`where` names it in the errors)."""
    if not isinstance(table, dict):
        _fail(where, table, "must be a table of " + ", ".join(KEYS))
    for k in table:
        if k not in KEYS:
            _fail(f"{where}.{k}", table[k], f"unknown key; expected one of {list(KEYS)}")
    for k in REQUIRED:
        if k not in table:
            raise ConfigError(f"{where}: {k} is missing (a drive needs {', '.join(REQUIRED)})")
    joint = _joint(f"{where}.joint", table["joint"])
    base = _body(f"{where}.base", table["base"], joint)
    tip = _body(f"{where}.tip", table["tip"], joint)
    if base == tip:
        _fail(f"{where}.tip", table["tip"], f"must be the other body than base ({base})")
    _spans(f"{where}.tip", table["tip"], joint, base, tip)
    out: dict[str, Any] = {"joint": joint, "base": base, "tip": tip}
    for k in ("base_point", "tip_point"):
        out[k] = _point(f"{where}.{k}", table[k])
    for k in ("joule", *OPTIONAL):
        v = table.get(k, OPTIONAL.get(k))
        out[k] = _number(f"{where}.{k}", v, finite=k not in ("stroke_max", "force_max"),
                         positive=k == "force_max")  # fmt: skip
    if not out["stroke_max"] > out["stroke_min"]:
        _fail(f"{where}.stroke_max", table.get("stroke_max"),
              f"must exceed stroke_min = {out['stroke_min']:g}")  # fmt: skip
    return DriveSpec(**out)


def _other_leg(body: str) -> str:
    """The same body on the other leg (the trunk is its own)."""
    role, _, kind = body.partition(" ")
    return body if not kind else f"{'swing' if role == 'support' else 'support'} {kind}"


def _tables_drives(table: Any, where: str) -> tuple[DriveSpec, ...]:
    """The drives of one table: one, or for a leg's joint (`LEGS`: "knee", "hip",
    "ankle") two, the support joint's and the same drive on the swing joint, the bodies
    swapped to the other leg (each knee supports in one step and swings in the next:
    docs/drives.md, "Both legs")."""
    name = table.get("joint") if isinstance(table, dict) else None
    if isinstance(name, str) and name in LEGS:
        support = parse_drive({**table, "joint": f"support {name}"}, where)
        base, tip = _other_leg(support.base), _other_leg(support.tip)
        return support, dataclasses.replace(support, joint=f"swing {name}", base=base, tip=tip)
    return (parse_drive(table, where),)


def parse_drives(value: Any) -> tuple[DriveSpec, ...]:
    """The `[[drives]]` array of tables: at most one drive per joint (a table for a leg's
    joint, `LEGS`, gives both legs' drives)."""
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        _fail("drives", value, "must be an array of tables, [[drives]]")
    specs, seen = [], {}
    for k, t in enumerate(value):
        for s in _tables_drives(t, f"drives[{k}]"):
            if s.joint in seen:
                _fail(f"drives[{k}].joint", t.get("joint"), f"drives[{seen[s.joint]}] drives "
                      f"the {s.joint} already (one drive per joint)")  # fmt: skip
            seen[s.joint] = k
            specs.append(s)
    return tuple(specs)


def parse_drive_flag(text: str) -> dict[str, Any]:
    """One `--drive` value as a `[[drives]]` table (validated by `parse_drive`):
    JOINT:BASE=X,Z:TIP=X,Z[:KEY=VALUE...], e.g.
    support_knee:tibia=-0.08,0.19:thigh=-0.08,0.15:joule=2.5e-4:force_max=800
    (KEY: joule, coulomb, viscous, stroke_min, stroke_max, force_max; inf for no limit)."""
    parts = text.split(":")
    if len(parts) < 3:
        raise ConfigError("expected JOINT:BASE=X,Z:TIP=X,Z[:KEY=VALUE...], e.g. "
                          f"{EXAMPLE}")  # fmt: skip
    table: dict[str, Any] = {"joint": parts[0]}
    for role, part in zip(("base", "tip"), parts[1:3], strict=True):
        body, sep, xz = part.partition("=")
        if not sep:
            raise ConfigError(f"{part!r}: the {role} must read BODY=X,Z (e.g. tibia=-0.08,0.19)")
        table[role] = body
        table[f"{role}_point"] = [_flag_number(f"{role}_point", v, part) for v in xz.split(",")]
    for part in parts[3:]:
        key, sep, value = part.partition("=")
        if not sep or key not in ("joule", *OPTIONAL):
            raise ConfigError(f"{part!r}: expected KEY=VALUE with KEY one of "
                              f"{['joule', *OPTIONAL]}")  # fmt: skip
        if key in table:
            raise ConfigError(f"{part!r}: {key} is given twice")
        table[key] = _flag_number(key, value, part)
    return table


def _flag_number(key, text, part) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"{part!r}: {key} = {text!r} is not a number") from None
