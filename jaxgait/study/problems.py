"""The problems of a study and what every stage judges them by: `Problem` (one knee,
friction setting, constraint set, speed and the gait limits), the problems of a config,
their stacked pytrees, the evaluation of gaits as problems (`dense_eval`, the final
check's and the exact stage's) and the dominance pairs that no set of optima may
contain. The search (`search.py`), the run (`run.py`) and the exact stage (`exact.py`)
all import it; it imports none of them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg

from .config import (
    DEFAULT_CLEARANCE,
    DEFAULT_CLEARANCE_POWER,
    FRICTION_DEFAULTS,
    LIMIT_DEFAULTS,
    StudyConfig,
    friction_on,
)
from .records import GaitRecord, study_actuators

__all__ = ["Problem", "build_problems", "problem_batch", "robot_of", "FIELDS",
           "FRICTION_FIELDS", "friction_extra", "dense_eval", "dominance_pairs",
           "dominance_violations", "problem_key"]  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Problem:
    knee: str
    r1: float
    r2: float
    coulomb: bool
    constraints: str
    speed: float
    prescribed_step: float = 0.0  # [m]; 0: the step length is free
    # the study's gait limits (StudyConfig): the hip's height bounds [m] (0: none) and the
    # physical set's clearance envelope clearance (4 s (1 - s))^clearance_power [m]
    hip_min: float = 0.0
    hip_max: float = 0.0
    clearance: float = DEFAULT_CLEARANCE
    clearance_power: float = DEFAULT_CLEARANCE_POWER
    # the transmission's friction models (StudyConfig's friction_*, docs/friction.md); the
    # study's model while load, load_back and static_excess are 0
    friction_load: float = FRICTION_DEFAULTS["friction_load"]
    friction_load_back: float = FRICTION_DEFAULTS["friction_load_back"]
    friction_static_excess: float = FRICTION_DEFAULTS["friction_static_excess"]
    friction_stribeck_speed: float = FRICTION_DEFAULTS["friction_stribeck_speed"]
    # linear drives (StudyConfig.drives, `DriveSpec`s; docs/drives.md): () rotary joints
    drives: tuple = ()

    def key(self) -> tuple:
        return (self.knee, self.r1, self.r2, self.coulomb, self.constraints, self.prescribed_step)

    def limits(self) -> dict:
        """The keyword arguments of `jg.constraint_set` and `jg.solve_exact` that state its
        gait limits (the prescribed step length, the hip bounds, the clearance envelope)."""
        return {"step_length": self.prescribed_step, "hip_min": self.hip_min,
                "hip_max": self.hip_max, "clearance": self.clearance,
                "clearance_power": self.clearance_power}  # fmt: skip

    def cons(self, margin: float = 0.0):
        """Its `jg.Constraints` (the set and its gait limits), with `margin`."""
        return jg.constraint_set(self.constraints, margin=margin, **self.limits())

    @property
    def friction(self) -> dict[str, float] | None:
        """Its friction models' settings (FRICTION_DEFAULTS' keys), None for the study's
        model."""
        d = {k: getattr(self, k) for k in FRICTION_DEFAULTS}
        return d if friction_on(d) else None

    def actuators(self) -> jg.Actuators:
        """Its `jg.Actuators`: HYDROID's, its Coulomb setting, its friction models, its
        linear drives."""
        return study_actuators(self.coulomb, self.friction, self.drives)

    def record_fields(self) -> dict:
        """Its fields as a record keeps them: the gait limits only where they differ from
        the defaults, the friction models' settings (all four) only where one is set, the
        drives only where there are some (so that records of studies without them are
        unchanged)."""
        d = dataclasses.asdict(self)
        d["drives"] = [x.to_dict() for x in self.drives]
        if not self.drives:
            del d["drives"]
        for name, default in LIMIT_DEFAULTS.items():
            if d[name] == default:
                del d[name]
        if self.friction is None:
            for name in FRICTION_DEFAULTS:
                del d[name]
        return d

    def fit(self, x: np.ndarray) -> np.ndarray:
        """Gaits x (..., 16) with the period of the prescribed step (T = L0 / v), if any."""
        x = np.array(x, dtype=float, copy=True)
        if self.prescribed_step > 0:
            x[..., 15] = self.prescribed_step / self.speed
        return x


def build_problems(cfg: StudyConfig) -> list[Problem]:
    """All problems of a config, in a fixed order (radii/knees, Coulomb, set, speed,
    prescribed step length)."""
    if cfg.radii:
        legs = [("ck" if r1 == 0 and r2 == 0 else "rk", r1, r2) for r1, r2 in cfg.radii]
    else:
        legs = [(k, 0.0, 0.0) if k == "ck" else (k, cfg.r1, cfg.r2) for k in cfg.knees]
    lim = {k: getattr(cfg, k) for k in LIMIT_DEFAULTS}
    lim.update(cfg.friction or {})
    return [
        Problem(knee, r1, r2, c, s, v, L, **lim, drives=cfg.drives)
        for knee, r1, r2 in legs
        for c in cfg.coulomb
        for s in cfg.constraints
        for v in cfg.speeds
        for L in (cfg.step_lengths or (0.0,))
    ]


def robot_of(pr: Problem) -> jg.Robot:
    """The problem's robot (its knee and radii)."""
    return jg.hydroid(pr.knee, r1=pr.r1, r2=pr.r2)


def problem_batch(problems: list[Problem], margin: float = 0.0):
    """Stacked Robot, Actuators, Constraints pytrees and speeds, one entry per problem
    (the Actuators with the problems' friction models, which one study's share).
    `margin` tightens the constraints inside the search's penalty (jg.Constraints)."""
    robots = jg.stack([robot_of(p) for p in problems])
    acts = jg.stack([p.actuators() for p in problems])
    cons = jg.stack([p.cons(margin) for p in problems])
    speeds = jnp.asarray([p.speed for p in problems])
    return robots, acts, cons, speeds


# the fields of a record that an evaluation of its gait gives
FIELDS = ("criterion", "penalized", "cost_of_transport", "feasible", "impact_loss_per_m",
          "step_length", "period", "max_violation")  # fmt: skip
# and what a record of a problem with friction models keeps in its `extra` besides: the
# transmission's extra friction per metre [J/m] (part of the criterion)
FRICTION_FIELDS = ("transmission",)


def dense_eval(problems, idx, xs, n_samples: int, size: int) -> dict[str, np.ndarray]:
    """Every field of FIELDS and FRICTION_FIELDS for gaits xs (N, 16) judged as
    problems[idx] (N,), with the margin-free constraints and `jg.evaluate`'s refined
    feasibility grid, in calls of `size` (one compiled shape)."""
    robots, acts, cons, speeds = problem_batch(problems)
    out: dict[str, list] = {k: [] for k in FIELDS + FRICTION_FIELDS}
    for k in range(0, len(idx), size):
        i, x = idx[k : k + size], xs[k : k + size]
        m = len(i)
        i = jnp.asarray(np.concatenate([i, np.full(size - m, i[0])]))
        x = np.concatenate([x, np.repeat(x[:1], size - m, axis=0)])
        take = lambda t: jax.tree.map(lambda a: a[i], t)  # noqa: B023
        ev = jg.evaluate_many(take(robots), take(acts), jnp.asarray(x), speeds[i], n_samples,
                              take(cons), traces=False)  # fmt: skip
        for name in out:
            out[name].append(np.asarray(getattr(ev, name))[:m])
    return {k: np.concatenate(v) for k, v in out.items()}


def friction_extra(problem: Problem, values) -> dict[str, float]:
    """What a record of `problem` keeps of FRICTION_FIELDS from one gait's `dense_eval`
    values ({name: value}): {"transmission": J/m} where the problem has friction models,
    {} otherwise."""
    if problem.friction is None:
        return {}
    return {k: float(values[k]) for k in FRICTION_FIELDS}


def problem_key(r) -> tuple:
    """A record's problem as a dominance key: (knee, r1, r2, coulomb, constraints, speed,
    prescribed step [m], 0 when free), radii and speed rounded to 1e-9. `r`: a GaitRecord
    (`GaitRecord.problem_key`) or a gaits.json dict."""
    if isinstance(r, GaitRecord):
        return r.problem_key
    return (r["knee"], round(float(r["r1"]), 9), round(float(r["r2"]), 9), bool(r["coulomb"]),
            r["constraints"], round(float(r["speed"]), 9),
            float(r.get("prescribed_step") or 0.0))  # fmt: skip


def _optimum(r) -> float:
    """A record's C* as the dominance check compares it: its criterion, +inf where it is
    infeasible (a GaitRecord or a gaits.json dict)."""
    if isinstance(r, GaitRecord):
        return float(r.criterion) if r.feasible else float("inf")
    return float(r["criterion"]) if r.get("feasible") else float("inf")


def dominance_pairs(records, key=problem_key) -> list[tuple[str, Any, Any]]:
    """Every pair (kind, higher, lower) among `records` whose optima any optimum orders,
    C*(higher) >= C*(lower): "step" (a prescribed step against the free one: same legs,
    friction, set and speed), "coulomb" (Coulomb on against off) and "constraints"
    ("physical" against "paper"), the rest of the problem the same. `key(r)` gives a
    record's `problem_key`; the one place these relations are written."""
    by = {key(r): r for r in records}
    out = []
    for (k, a, b, c, s, v, L), r in by.items():
        for kind, other, holds in (("step", (k, a, b, c, s, v, 0.0), L > 0),
                                   ("coulomb", (k, a, b, False, s, v, L), c),
                                   ("constraints", (k, a, b, c, "paper", v, L),
                                    s == "physical")):  # fmt: skip
            if holds and (lo := by.get(other)) is not None:
                out.append((kind, r, lo))
    return out


# the dominance relations each electrical criterion's optima must obey (`dominance_pairs`
# kinds): all for C_imp; "coulomb" not for the supply's energies, whose Joule term on the
# motor torque Gamma + Cs sign(dtheta) may fall when Coulomb friction is added
ORDERED = {"C_imp": None, "supply": ("step", "constraints"),
           "supply_no_regen": ("step", "constraints")}  # fmt: skip


def dominance_violations(records, rel: float = 1e-3, kinds=None) -> list[tuple[Any, Any]]:
    """Pairs (cheaper, dearer) of `records` (GaitRecords, or gaits.json dicts) that
    contradict optimality (`dominance_pairs`: the record expected higher is cheaper than
    the other by more than `rel`), of the `kinds` given (None: all). Infeasible records
    count as +inf."""
    return [(hi, lo) for kind, hi, lo in dominance_pairs(records)
            if (kinds is None or kind in kinds)
            and _optimum(lo) > _optimum(hi) * (1 + rel)]  # fmt: skip
