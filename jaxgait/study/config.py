"""Study configuration files (TOML), validated before any work starts.

Unknown keys and bad values raise `ConfigError` (errors.py) naming the key and the value;
the command line turns it into exit code 2. So does a file that says nothing to run: an empty
file, or one without a `[study]` table (a full default sweep is never started by accident).

NOTE: this module imports only the standard library, `errors.py` and `drive_spec.py`
(which imports only those): the command line (`jaxgait_cli.config_module`) loads them
before JAX, to reject a bad file at once.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

from .drive_spec import DriveSpec, parse_drives
from .errors import ConfigError


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """One sweep: problems = knees x coulomb x constraints x speeds (x radii), each with
    `starts` searches. See sweeps/friction_study.toml for every key with its meaning."""

    name: str = "study"
    output: str = "results/study"
    seed: int = 0
    knees: tuple[str, ...] = ("ck", "rk")
    r1: float = 0.05
    r2: float = 0.05
    radii: tuple[tuple[float, float], ...] = ()  # explicit (r1, r2) pairs; overrides knees
    coulomb: tuple[bool, ...] = (False, True)
    constraints: tuple[str, ...] = ("paper", "physical")
    speeds: tuple[float, ...] = tuple(round(0.2 + 0.1 * i, 10) for i in range(13))
    step_lengths: tuple[float, ...] = ()  # prescribed step lengths [m], 0: free; empty: free
    hip_min: float = 0.0  # bounds on the hip's height [m], 0: none
    hip_max: float = 0.0
    clearance: float = 0.02  # the physical set's clearance envelope h (4 s (1 - s))^p [m]
    clearance_power: float = 2.0
    # [friction]: the transmission's extra friction models (docs/friction.md), per joint
    # alike; load, load_back and static_excess all 0 (the default): the study's model
    friction_load: float = 0.0  # mu while the drive drives the joint [-]
    friction_load_back: float = 0.0  # mu_back while the joint drives it [-]
    friction_static_excess: float = 0.0  # Stribeck excess Cst - Cs [N m]
    friction_stribeck_speed: float = 0.1  # Stribeck speed v_s [rad/s]
    starts: int = 48
    start_spread: float = 1.0
    n_samples: int = 33
    max_evals: int = 3000
    restart_evals: int = 3000
    lineages: int = 8
    restart_rounds: int = 10
    restart_tol: float = 1e-3
    restart_scale: float = 0.2
    agree_tol: float = 0.01
    cross_rounds: int = 4
    lanes: int = 256
    batch: int = 1024
    xatol: float = 1e-6
    fatol: float = 1e-6
    adaptive: bool = True
    margin: float = 0.05
    refine: bool = True
    refine_starts: int = 3
    refine_maxiter: int = 200
    electrical: bool | str = False  # true = "C_imp"; or "supply", "supply_no_regen"
    exact_workers: int = 0  # worker processes of the exact stage; 0: one per core (<= 8)
    # [[drives]]: linear drives (docs/drives.md), every problem's; empty: rotary joints
    drives: tuple[DriveSpec, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain values (lists, the drives as `DriveSpec.to_dict`); `drives` only where
        there are some (the settings and fingerprints of studies without them unchanged)."""
        d = dataclasses.asdict(self)
        d = {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
        d["drives"] = [x.to_dict() for x in self.drives]
        if not self.drives:
            del d["drives"]
        return d

    @property
    def friction(self) -> dict[str, float] | None:
        """The friction models' settings (FRICTION_DEFAULTS' keys), None when none is set
        (`friction_on`): the study's model."""
        d = {k: getattr(self, k) for k in FRICTION_DEFAULTS}
        return d if friction_on(d) else None


_SECTIONS = {
    "study": ("name", "output", "seed", "knees", "r1", "r2", "radii", "coulomb", "constraints",
              "speeds", "step_lengths", "hip_min", "hip_max", "clearance", "clearance_power",
              "starts", "start_spread"),
    "search": ("n_samples", "max_evals", "restart_evals", "lineages", "restart_rounds",
               "restart_tol", "restart_scale", "agree_tol", "cross_rounds", "lanes", "batch",
               "xatol", "fatol", "adaptive", "margin", "refine", "refine_starts", "refine_maxiter",
               "electrical", "exact_workers"),
    "friction": ("load", "load_back", "static_excess", "stribeck_speed"),
}  # fmt: skip
# [friction]'s keys are the config's friction_<key> (StudyConfig), so that they do not
# read as anything else beside the other sections' keys
_PREFIX = {"friction": "friction_"}


def _fail(key, value, why):
    raise ConfigError(f"{key} = {value!r}: {why}")


def _num(key, value, lo=None, hi=None, integer=False, strict_lo=False):
    ok_type = isinstance(value, int) if integer else isinstance(value, int | float)
    if isinstance(value, bool) or not ok_type:
        _fail(key, value, "must be an integer" if integer else "must be a number")
    if not math.isfinite(value):
        _fail(key, value, "must be finite")
    if lo is not None and (value <= lo if strict_lo else value < lo):
        _fail(key, value, f"must be {'>' if strict_lo else '>='} {lo}")
    if hi is not None and value > hi:
        _fail(key, value, f"must be <= {hi}")
    return value


_MAX_SPEEDS = 1000


def _speeds(value):
    key = "study.speeds"
    if isinstance(value, dict):
        extra = set(value) - {"start", "stop", "step"}
        if extra or len(value) != 3:
            _fail(key, value, "a table needs exactly start, stop, step")
        a = _num(f"{key}.start", value["start"], 0, strict_lo=True)
        b = _num(f"{key}.stop", value["stop"], a)
        h = _num(f"{key}.step", value["step"], 0, strict_lo=True)
        n = int(math.floor((b - a) / h + 1e-9)) + 1
        if n > _MAX_SPEEDS:
            _fail(key, value, f"gives {n} speeds; at most {_MAX_SPEEDS}")
        value = [round(a + i * h, 10) for i in range(n)]
    if not isinstance(value, list) or not value:
        _fail(key, value, "must be a non-empty list of speeds or {start, stop, step}")
    for v in value:
        _num(key, v, 0, 5.0, strict_lo=True)
    if len(set(value)) != len(value):
        _fail(key, value, "speeds must be distinct")
    return tuple(sorted(float(v) for v in value))


# The gait limits' defaults (jg.constraint_set's): none, and the physical set's 2 cm bump.
DEFAULT_CLEARANCE, DEFAULT_CLEARANCE_POWER = 0.02, 2.0
LIMIT_DEFAULTS = {"hip_min": 0.0, "hip_max": 0.0, "clearance": DEFAULT_CLEARANCE,
                  "clearance_power": DEFAULT_CLEARANCE_POWER}  # fmt: skip
# HYDROID's hip stands at most 0.848 m above the sole (straight legs: ankle 0.064 m, tibia
# and thigh 0.784 m; a rolling knee adds a few cm); a bound above 1 m leaves no gait.
MAX_HIP_HEIGHT = 1.0
MAX_CLEARANCE = 0.3  # [m]: a swing foot lifted 30 cm is no longer a clearance margin
MAX_CLEARANCE_POWER = 20.0  # [-]: the envelope (4 s (1 - s))^p is 0 but at mid-step beyond


# The transmission's friction models (docs/friction.md), StudyConfig's friction_* keys
# with their defaults: the study's model while load, load_back and static_excess are 0
# (the Stribeck speed alone then says nothing). The records and the search's checkpoint
# fingerprint carry them only then (`friction_on`), so a study without them is unchanged.
FRICTION_DEFAULTS = {"friction_load": 0.0, "friction_load_back": 0.0,
                     "friction_static_excess": 0.0, "friction_stribeck_speed": 0.1}  # fmt: skip
_FRICTION_SWITCHES = ("friction_load", "friction_load_back", "friction_static_excess")


def friction_on(settings) -> bool:
    """Whether a config's settings (a mapping: `StudyConfig.to_dict`, a record) set any
    friction model: a load, load_back or static_excess above 0."""
    return any(float(settings.get(k) or 0.0) > 0 for k in _FRICTION_SWITCHES)


# A step longer than this cannot be walked by HYDROID's legs (hip to ankle 0.784 m: two
# straight legs span at most 1.57 m between the ankles, with the hip on the ground).
MAX_STEP_LENGTH = 1.5


def _step_lengths(value):
    key = "study.step_lengths"
    if not isinstance(value, list):
        _fail(key, value, "must be a list of step lengths [m] (0 or an empty list: free)")
    for v in value:
        _num(key, v, 0, MAX_STEP_LENGTH)
    if len(set(value)) != len(value):
        _fail(key, value, "step lengths must be distinct")
    return tuple(sorted(float(v) for v in value))


def _choices(key, value, allowed, kind=str):
    if not isinstance(value, list) or not value:
        _fail(key, value, f"must be a non-empty list drawn from {list(allowed)}")
    for v in value:
        if type(v) is not kind or v not in allowed:
            _fail(key, v, f"must be one of {list(allowed)}")
    if len(set(value)) != len(value):
        _fail(key, value, "entries must be distinct")
    return tuple(value)


def parse_config(data: dict[str, Any], source: str = "config") -> StudyConfig:
    """Validate a parsed TOML document and build a StudyConfig."""
    drives = ()
    if isinstance(data, dict) and "drives" in data:  # [[drives]]: an array of tables
        data = dict(data)
        drives = parse_drives(data.pop("drives"))
    kw, given = _collect(data, source)
    out: dict[str, Any] = {}
    for key, value in kw.items():
        out[key] = _value(key, given[key], value)
    _check_consistent(data, out, given, source)
    return StudyConfig(**out, drives=drives)


def _collect(data, source) -> tuple[dict[str, Any], dict[str, str]]:
    """The keys of every section, merged under their StudyConfig names (`_PREFIX`):
    (name -> value, name -> "section.key", the latter for the errors); unknown sections
    and keys are errors."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a TOML table")
    for section in data:
        if section not in _SECTIONS:
            _fail(section, data[section], f"unknown section; expected {list(_SECTIONS)} "
                  "or [[drives]]")  # fmt: skip
    kw: dict[str, Any] = {}
    given: dict[str, str] = {}
    for section, keys in _SECTIONS.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            _fail(section, table, "must be a table")
        for key, value in table.items():
            if key not in keys:
                _fail(f"{section}.{key}", value, f"unknown key; expected one of {list(keys)}")
            name = _PREFIX.get(section, "") + key
            kw[name] = value
            given[name] = f"{section}.{key}"
    return kw, given


_COUNTS = ("starts", "max_evals", "restart_evals", "lineages", "lanes", "batch",
           "restart_rounds", "cross_rounds", "refine_starts", "refine_maxiter")  # fmt: skip


def _value(key: str, full: str, value: Any) -> Any:
    """One key's value, validated (`full`: its "section.key", named in the errors)."""
    if key in ("name", "output"):
        if not isinstance(value, str) or not value.strip():
            _fail(full, value, "must be a non-empty string")
        return value
    if key == "seed":
        return _num(full, value, 0, integer=True)
    if key == "knees":
        return _choices(full, value, ("ck", "rk"))
    if key == "constraints":
        return _choices(full, value, ("paper", "physical"))
    if key in ("r1", "r2"):
        return float(_num(full, value, 0.0, 0.3))
    if key == "radii":
        pairs = isinstance(value, list) and all(isinstance(x, list) and len(x) == 2
                                                for x in value)  # fmt: skip
        if not pairs or not value:
            _fail(full, value, "must be a non-empty list of [r1, r2] pairs")
        return tuple((float(_num(full, a, 0, 0.3)), float(_num(full, b, 0, 0.3)))
                     for a, b in value)  # fmt: skip
    if key == "coulomb":
        return _choices(full, value, (False, True), kind=bool)
    if key == "speeds":
        return _speeds(value)
    if key == "step_lengths":
        return _step_lengths(value)
    if key in ("hip_min", "hip_max"):  # 0: no bound
        return float(_num(full, value, 0.0, MAX_HIP_HEIGHT))
    if key == "clearance":
        return float(_num(full, value, 0.0, MAX_CLEARANCE))
    if key == "clearance_power":  # >= 1: see jaxgait/_gait/constraints.py, MIN_CLEARANCE_POWER
        return float(_num(full, value, 1.0, MAX_CLEARANCE_POWER))
    if key in _COUNTS:
        lo = 0 if key in ("restart_rounds", "cross_rounds") else 1
        return _num(full, value, lo, 10**7, integer=True)
    if key == "exact_workers":  # 0: one per usable core
        return _num(full, value, 0, 256, integer=True)
    if key == "n_samples":
        _num(full, value, 5, 10**4, integer=True)
        if value % 2 == 0:
            _fail(full, value, "must be odd (composite Gauss-Lobatto nodes)")
        return value
    if key in FRICTION_DEFAULTS:  # >= 0; the Stribeck speed > 0 (jg.Friction's ranges)
        return float(_num(full, value, 0.0, strict_lo=key == "friction_stribeck_speed"))
    if key == "electrical":  # the electrical stage's criterion (jg.CRITERIA's names)
        if value in ELECTRICAL or isinstance(value, bool):
            return value
        _fail(full, value, f"must be true or false, or a criterion's name, one of "
              f"{list(ELECTRICAL)}")  # fmt: skip
    if key in ("adaptive", "refine"):
        if not isinstance(value, bool):
            _fail(full, value, "must be true or false")
        return value
    return float(_num(full, value, 0.0, _REAL_MAX[key]))  # the other keys: reals >= 0


# what the electrical stage may minimise (`jg.CRITERIA`: true is "C_imp")
ELECTRICAL = ("C_imp", "supply", "supply_no_regen")
_REAL_MAX = {"restart_tol": 1.0, "restart_scale": 1.0, "agree_tol": 1.0, "margin": 10.0,
             "start_spread": 5.0, "xatol": None, "fatol": None}  # fmt: skip


def _check_consistent(data, out, given, source) -> None:
    """Keys that are valid alone but say nothing, or contradict each other."""
    if not data.get("study"):
        raise ConfigError(
            f"{source}: no [study] table (the file is empty or has only [search]); say what "
            "to sweep, e.g. knees, coulomb, constraints, speeds: sweeps/friction_study.toml "
            "lists every key"
        )
    if out.get("electrical") and out.get("refine") is False:
        _fail(given["electrical"], out["electrical"], "the electrical criterion is solved "
              "by the exact stage; it needs search.refine = true")  # fmt: skip
    lo, hi = out.get("hip_min", 0.0), out.get("hip_max", 0.0)
    if lo > 0 and hi > 0 and hi <= lo:
        _fail(given["hip_max"], hi, f"must exceed the lower bound hip_min = {lo} (0: no bound)")
    if "physical" not in out.get("constraints", ("physical",)):
        for key in ("clearance", "clearance_power"):
            if key in out:
                _fail(given[key], out[key], "the clearance envelope belongs to the physical "
                      "constraint set, which is not chosen; choose it or drop this")  # fmt: skip
    if out.get("friction_stribeck_speed") is not None and not out.get("friction_static_excess"):
        _fail(given["friction_stribeck_speed"], out["friction_stribeck_speed"], "a Stribeck "
              "speed says nothing without a Stribeck excess static_excess > 0; set both or "
              "drop it")  # fmt: skip
    if "radii" in out:
        why = "study.radii sets the knees and their radii; give one or the other"
        for key in ("knees", "r1", "r2"):
            if key in out:
                _fail(given[key], data["study"][key], why)
    elif out.get("knees") == ("ck",):
        why = "a rolling-knee radius, unused with knees = ['ck']; drop it or add 'rk'"
        for key in ("r1", "r2"):
            if key in out:
                _fail(given[key], out[key], why)


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> StudyConfig:
    """Read and validate a study TOML file; `overrides` ({section: {key: value}}) apply on top."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from e
    for section, table in (overrides or {}).items():
        data.setdefault(section, {}).update(table)
    return parse_config(data, str(path))
