"""The study's record model: one optimised problem as a typed `GaitRecord`, the one type
the study's stages pass on (run.py: the final check makes them, the exact stage returns
them updated, the report reads them), read from and written to the plain dicts of
gaits.json, and the selections the summary, the figures and the report make from a list
of them.

A record written before the search carried convergence evidence lacks n_starts,
n_agree, converged, last_improvement, agree_range and max_violation: `from_dict` leaves
them None ("unknown"), and an unknown convergence counts as not converged everywhere.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import FRICTION_DEFAULTS, LIMIT_DEFAULTS, friction_on
from .drive_spec import parse_drives

__all__ = [
    "GaitRecord",
    "Spread",
    "as_records",
    "to_plain",
    "dedup",
    "main_records",
    "find_record",
    "select",
    "paired",
    "reference_rk_radii",
    "rk_pairs",
    "evaluate_record",
    "study_actuators",
    "record_actuators",
    "record_drives",
    "record_friction",
    "swing_foot_heights",
    "GaitCache",
    "TABLE_SPEED",
    "REFERENCE_RADII",
    "SERIES",
    "SETS",
    "AGREE_MIN",
    "STALL_TOL",
]

TABLE_SPEED = 1.0  # m/s: the speed of the study's Table I, Fig. 4 and Fig. 5
REFERENCE_RADII = (0.05, 0.05)  # m: the study's rolling-knee radii
SERIES = (("ck", False), ("ck", True), ("rk", False), ("rk", True))
SETS = ("paper", "physical")
AGREE_MIN = 3  # lineages within 1 % of the best that a converged problem needs
STALL_TOL = 1e-3  # the last restart round improved the best by less than this (relative)

REQUIRED = ("knee", "r1", "r2", "coulomb", "constraints", "speed", "criterion", "feasible")


def to_plain(x):
    """x with numpy / JAX scalars and arrays turned into Python numbers and lists."""
    if isinstance(x, Mapping):
        return {str(k): to_plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_plain(v) for v in x]
    if isinstance(x, bool | int | float | str) or x is None:
        return x
    if isinstance(x, np.generic):
        return x.item()
    if hasattr(x, "__array__"):
        a = np.asarray(x)
        return a.item() if a.ndim == 0 else a.tolist()
    return x


def _num(x) -> float:
    """A float, NaN for anything that is not a number (None, "", text)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _opt_num(x) -> float | None:
    return None if x is None else _num(x)


def _opt_int(x) -> int | None:
    if x is None:
        return None
    v = _num(x)
    return int(v) if math.isfinite(v) else None


@dataclass(frozen=True)
class Spread:
    """The lineages' (or, in older records, the starts') final criteria [J/m]: min,
    median, max, and how many of them are feasible. None where not recorded."""

    min: float | None = None
    median: float | None = None
    max: float | None = None
    n_feasible: int | None = None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> Spread | None:
        if not isinstance(d, Mapping):
            return None
        return cls(_opt_num(d.get("min")), _opt_num(d.get("median")),
                   _opt_num(d.get("max")), _opt_int(d.get("n_feasible")))  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        return {"min": self.min, "median": self.median, "max": self.max,
                "n_feasible": self.n_feasible}  # fmt: skip

    @property
    def relative_width(self) -> float:
        """(max - min) / min, NaN when unknown."""
        a, b = _num(self.min), _num(self.max)
        return (b - a) / a if math.isfinite(a) and math.isfinite(b) and a > 0 else math.nan


@dataclass(frozen=True)
class GaitRecord:
    """One optimised problem of a study (one record of gaits.json).

    Units: r1, r2, step_length [m]; speed [m/s]; criterion, penalized,
    impact_loss_per_m [J/m]; period [s]. `p` holds the 16 gait parameters (docs/model.md §6).
    Convergence evidence: n_agree of the n_lineages independent lineages (n_starts
    starting points) ended within 1 % of the best, their criteria span agree_range, the
    last restart round improved the best by last_improvement (relative); converged says
    whether the search judged that enough. The exact stage (docs/study.md): n_exact
    exact-constraint solves from distinct search results, of which n_agree ended within
    1 % of the best; kkt_residual of the best (relative; None when the search's gait was
    kept); certified (feasible and kkt_residual <= 1e-6); sensitivities {name: value or
    list} [J/m per unit of the parameter] (`jg.Sensitivities`). electrical (with
    `search.electrical = true`): the same problem solved for C_imp = C + impact loss / L —
    {criterion (C_imp*), criterion_C and impact_loss_per_m of that gait [J/m], feasible,
    kkt_residual, certified, n_exact, n_agree, converged, p}.
    Optional fields are None when the record does not carry them; `extra` keeps every
    key this model does not know, so `to_dict` gives back what `from_dict` read: the
    problem's prescribed_step [m] and its gait limits where not the defaults (hip_min,
    hip_max, clearance, clearance_power), its friction models where set (friction_load,
    friction_load_back, friction_static_excess, friction_stribeck_speed) and then the
    optimum's transmission loss [J/m], the search's cross_pending, lineages (every
    lineage's feasible final criterion) and stage_best, the exact stage's exact
    {search_criterion, solves, improved} and active [{name, t, multiplier}], and
    gaits.json's seed and jaxgait_version. (They stay in `extra`, not typed, so that
    gaits.json keeps its order of keys.) A stage makes a new record
    (`dataclasses.replace`, `with_extra`), never changes one.
    """

    knee: str
    r1: float
    r2: float
    coulomb: bool
    constraints: str
    speed: float
    criterion: float
    feasible: bool
    p: tuple[float, ...] | None = None
    penalized: float | None = None
    cost_of_transport: float | None = None
    max_violation: float | None = None
    impact_loss_per_m: float | None = None
    step_length: float | None = None
    period: float | None = None
    source: str | None = None
    n_evals: int | None = None
    n_starts: int | None = None
    n_lineages: int | None = None
    n_agree: int | None = None
    converged: bool | None = None
    last_improvement: float | None = None
    agree_range: tuple[float, float] | None = None
    spread: Spread | None = None
    n_exact: int | None = None
    kkt_residual: float | None = None
    certified: bool | None = None
    sensitivities: Mapping[str, Any] | None = field(default=None, compare=False)
    electrical: Mapping[str, Any] | None = field(default=None, compare=False)
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> GaitRecord:
        """A record from a gaits.json dict. ValueError when a required key is missing."""
        missing = [k for k in REQUIRED if k not in d]
        if missing:
            raise ValueError(f"lacks key(s) {missing}")
        known = {f.name for f in dataclasses.fields(cls)}
        p = d.get("p")
        ar = d.get("agree_range")
        conv = d.get("converged")
        return cls(
            knee=str(d["knee"]).lower(), r1=_num(d["r1"]), r2=_num(d["r2"]),
            coulomb=bool(d["coulomb"]), constraints=str(d["constraints"]).lower(),
            speed=_num(d["speed"]), criterion=_num(d["criterion"]),
            feasible=bool(d["feasible"]),
            p=None if p is None else tuple(_num(x) for x in np.ravel(to_plain(p))),
            penalized=_opt_num(d.get("penalized")),
            cost_of_transport=_opt_num(d.get("cost_of_transport")),
            max_violation=_opt_num(d.get("max_violation")),
            impact_loss_per_m=_opt_num(d.get("impact_loss_per_m")),
            step_length=_opt_num(d.get("step_length")), period=_opt_num(d.get("period")),
            source=None if d.get("source") is None else str(d["source"]),
            n_evals=_opt_int(d.get("n_evals")), n_starts=_opt_int(d.get("n_starts")),
            n_lineages=_opt_int(d.get("n_lineages")), n_agree=_opt_int(d.get("n_agree")),
            converged=None if conv is None else bool(conv),
            last_improvement=_opt_num(d.get("last_improvement")),
            agree_range=None if ar is None else (_num(ar[0]), _num(ar[1])),
            spread=Spread.from_dict(d.get("spread")),
            n_exact=_opt_int(d.get("n_exact")), kkt_residual=_opt_num(d.get("kkt_residual")),
            certified=None if d.get("certified") is None else bool(d["certified"]),
            sensitivities=to_plain(d.get("sensitivities")),
            electrical=to_plain(d.get("electrical")),
            extra={k: to_plain(v) for k, v in d.items() if k not in known},
        )  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """The JSON-plain dict of gaits.json: required keys, then the optional ones that
        are known (None ones left out), then `extra`."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "extra" or (v is None and f.name not in REQUIRED):
                continue
            if isinstance(v, Spread):
                v = v.to_dict()
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        out.update(self.extra)
        return out

    # ----------------------------------------------------------------------------------

    @property
    def key(self) -> tuple:
        """The problem: (knee, r1, r2, coulomb, constraints, speed), rounded to 1e-9."""
        return (self.knee, round(self.r1, 9), round(self.r2, 9), self.coulomb,
                self.constraints, round(self.speed, 9))  # fmt: skip

    @property
    def prescribed_step(self) -> float:
        """The problem's prescribed step length [m] (`extra`), 0 when it is free."""
        return float(self.extra.get("prescribed_step") or 0.0)

    @property
    def problem_key(self) -> tuple:
        """The problem as the dominance check keys it (`problems.problem_key`): `key` and
        the prescribed step length."""
        return (*self.key, self.prescribed_step)

    @property
    def radii(self) -> tuple[float, float]:
        return (self.r1, self.r2)

    def with_extra(self, **items) -> GaitRecord:
        """This record with `items` set in `extra` (keys it has keep their place)."""
        return dataclasses.replace(self, extra={**self.extra, **to_plain(items)})

    @property
    def is_converged(self) -> bool:
        """True only with evidence: converged is True (None, unknown, counts as not)."""
        return self.converged is True

    @property
    def optimised(self) -> bool:
        """False for the stored starting gait (source "start") or an unconverged search."""
        return self.source != "start" and self.converged is not False

    @property
    def optimum(self) -> float:
        """C* for comparisons [J/m]: the criterion of a feasible gait, +inf otherwise."""
        c = self.criterion
        return c if self.feasible and math.isfinite(c) else math.inf

    @property
    def series(self) -> str:
        return f"{self.knee.upper()}, Coulomb {'on' if self.coulomb else 'off'}"

    def better_than(self, other: GaitRecord) -> bool:
        """Whether this is a better optimum than `other` (feasible first, then lower C)."""

        def rank(r):
            c = r.criterion if math.isfinite(r.criterion) else math.inf
            return (not r.feasible, c)

        return rank(self) < rank(other)


# --------------------------------------------------------------------------------------
# lists of records


def as_records(records: Iterable[GaitRecord | Mapping[str, Any]]) -> list[GaitRecord]:
    """GaitRecords from records or dicts; ValueError naming the record that is neither
    or lacks a required key."""
    out = []
    for i, r in enumerate(records):
        if isinstance(r, GaitRecord):
            out.append(r)
        elif isinstance(r, Mapping):
            try:
                out.append(GaitRecord.from_dict(r))
            except ValueError as e:
                raise ValueError(f"record {i} {e}") from e
        else:
            raise ValueError(f"record {i} is a {type(r).__name__}, not a dict")
    return out


def dedup(records) -> list[GaitRecord]:
    """One record per problem (the better one when a problem appears twice)."""
    best: dict[tuple, GaitRecord] = {}
    for r in as_records(records):
        if r.key not in best or r.better_than(best[r.key]):
            best[r.key] = r
    return list(best.values())


def rk_pairs(records) -> list[tuple[float, float]]:
    """The distinct RK (r1, r2) pairs, sorted."""
    return sorted({r.radii for r in as_records(records) if r.knee == "rk"})


def reference_rk_radii(records) -> tuple[float, float] | None:
    """The RK radii that stand for "RK" in Table I, savings and Fig. 3: the study's
    (0.05, 0.05) when present, else the pair with the most records (smallest on ties)."""
    rk = [r.radii for r in as_records(records) if r.knee == "rk"]
    if not rk:
        return None
    for pair in set(rk):
        if np.allclose(pair, REFERENCE_RADII, atol=1e-9):
            return pair
    counts = Counter(rk)
    return min(counts, key=lambda pr: (-counts[pr], pr))


def main_records(records) -> list[GaitRecord]:
    """The records of the CK / RK comparison: every CK record and the RK records at the
    reference radii (the study's 0.05 m / 0.05 m when present), one per problem."""
    records = dedup(records)
    ref = reference_rk_radii(records)
    return [r for r in records if r.knee == "ck" or r.radii == ref]


def select(records, **match) -> list[GaitRecord]:
    """The records whose fields equal `match` (strings compared in lower case), sorted
    by speed."""
    out = []
    for r in as_records(records):
        ok = True
        for k, v in match.items():
            a = getattr(r, k)
            ok &= (a == v.lower()) if isinstance(v, str) else (a == v)
        if ok:
            out.append(r)
    return sorted(out, key=lambda r: r.speed)


def paired(records, key: str, a, b, **match) -> list[tuple[float, GaitRecord, GaitRecord]]:
    """[(speed, record with key = a, record with key = b)] at the speeds where both
    exist under `match`."""
    ra = {r.speed: r for r in select(records, **{key: a}, **match)}
    rb = {r.speed: r for r in select(records, **{key: b}, **match)}
    return [(v, ra[v], rb[v]) for v in sorted(set(ra) & set(rb))]


def find_record(records, knee, constraints="physical", coulomb=True, speed=TABLE_SPEED):
    """The record of `knee` ("ck"/"rk"), `constraints`, `coulomb` nearest in speed to
    `speed` [m/s] among the CK / RK comparison records (`main_records`), or None. Ties
    go to the lower speed."""
    rows = select(main_records(records), knee=knee, constraints=constraints, coulomb=coulomb)
    if not rows:
        return None
    return min(rows, key=lambda r: (abs(r.speed - speed), r.speed))


# --------------------------------------------------------------------------------------
# re-evaluating a record's gait (the public jaxgait API)


def study_actuators(coulomb: bool, friction: Mapping[str, float] | None = None, drives=()):
    """HYDROID's `jg.Actuators` with Coulomb friction on or off and, where `friction`
    ({friction_load, friction_load_back, friction_static_excess, friction_stribeck_speed},
    the study's keys) is given, the transmission's friction models (`jg.Friction`, the
    same coefficients at every joint); None: the study's model. `drives`: linear drives
    (`DriveSpec`s, docs/drives.md)."""
    import jaxgait as jg

    act = jg.hydroid_actuators(coulomb)
    if drives:
        act = act.replace(drives=tuple(jg.LinearDrive(**d.linear_drive_args()) for d in drives))
    if friction is None:
        return act
    fr = {k: float(friction.get(k, d)) for k, d in FRICTION_DEFAULTS.items()}
    return act.replace(friction=jg.Friction(
        load=fr["friction_load"], load_back=fr["friction_load_back"],
        static_excess=fr["friction_static_excess"],
        stribeck_speed=fr["friction_stribeck_speed"]))  # fmt: skip


def record_drives(record) -> tuple:
    """The linear drives a record carries (`DriveSpec`s; () for rotary joints)."""
    (r,) = as_records([record])
    return parse_drives(list(r.extra.get("drives") or []))


def record_actuators(record):
    """The `jg.Actuators` of a record's problem: its Coulomb setting, friction models and
    linear drives."""
    (r,) = as_records([record])
    return study_actuators(r.coulomb, record_friction(r), record_drives(r))


def record_friction(record) -> dict[str, float] | None:
    """The friction models' settings a record carries (FRICTION_DEFAULTS' keys, the
    defaults for any it lacks), None for the study's model (a record without them)."""
    (r,) = as_records([record])
    if not friction_on(r.extra):
        return None
    return {k: float(r.extra.get(k, d)) for k, d in FRICTION_DEFAULTS.items()}


def evaluate_record(
    record, n_samples: int | None = None, constraints: str | None = None, dense: bool = True
):
    """(robot, ev): the record's gait re-evaluated with `jg.evaluate` (its knee and radii,
    its Coulomb setting and friction models, its constraint set unless `constraints` is
    given), on
    `n_samples` nodes (default `jg.DEFAULT_SAMPLES`, odd; `dense=False` skips the dense
    feasibility resampling). `record`: a GaitRecord or a gaits.json dict."""
    import jax.numpy as jnp

    import jaxgait as jg

    (r,) = as_records([record])
    if r.p is None:
        raise ValueError("the record has no gait parameters p")
    robot = jg.hydroid(r.knee, r1=r.r1, r2=r.r2)
    act = record_actuators(r)
    step = r.prescribed_step  # [m]; 0: free
    limits = {k: float(r.extra[k]) for k in LIMIT_DEFAULTS if r.extra.get(k) is not None}
    ev = jg.evaluate(
        robot, act, jnp.asarray(np.asarray(r.p, dtype=float)), r.speed,
        n_samples=int(n_samples or jg.DEFAULT_SAMPLES),
        constraints=jg.constraint_set(constraints or r.constraints, step_length=step, **limits),
        dense=dense,
    )  # fmt: skip
    return robot, ev


class GaitCache:
    """Re-evaluated gaits (robot, ev) of records, each evaluated once per
    (problem, constraint set, n_samples, dense); `n_samples` the default node count."""

    def __init__(self, n_samples: int | None = None):
        self.n_samples = n_samples
        self._cache: dict[tuple, tuple] = {}

    def get(self, record, constraints=None, n_samples=None, dense=True):
        (r,) = as_records([record])
        n = n_samples or self.n_samples
        k = (r.key, constraints, n, dense)
        if k not in self._cache:
            self._cache[k] = evaluate_record(r, n, constraints, dense)
        return self._cache[k]


def swing_foot_heights(ev) -> dict[str, float]:
    """Swing-foot heights [m] of an evaluated gait, from `ev.psi[:, 5:7]` (swing heel and
    toe z): `min` the minimum over all samples of the lower of the two (about 0: the foot
    lifts off at t = 0 and lands at T), `min_mid` that minimum over 0.1 T <= t <= 0.9 T,
    `peak` the largest height of the lower point over the step (how high the whole foot
    is lifted), `mid` the lower point's height at the sample nearest T / 2."""
    t = np.asarray(ev.t, dtype=float)
    s = t / t[-1] if t[-1] > 0 else t
    low = np.asarray(ev.psi, dtype=float)[:, 5:7].min(axis=1)
    mid = (s >= 0.1) & (s <= 0.9)
    return {
        "min": float(low.min()),
        "min_mid": float(low[mid].min()) if mid.any() else float(low.min()),
        "peak": float(low.max()),
        "mid": float(low[np.argmin(np.abs(s - 0.5))]),
    }
