"""The constraints of a gait as one table of rows (docs/model.md §7, 7b), and the sets of them.

Each row says what a constraint is — its name, where it is evaluated (at every SSP
sample, once at the impact, or once at an end of the step), the unit in which its margin
and its violation are counted, whether it is identically zero at both ends of the step,
and whether only the "physical" set enforces it — and holds its value function (>= 0
when satisfied). Everything else is derived from the table: the public name lists, the
masks of a set (`Constraints.mask`), the scales, the penalty's margin shift, the counts.
Adding a constraint is one row here (plus a variable in `SSPVars`, `ImpactVars` or
`EndVars` if it needs one the others do not provide).

A linear drive's limits (docs/drives.md, "Limits as constraints") are rows too:
`DRIVE_ROWS` holds them once, and each drive of `Constraints.drives` whose limit is finite
adds its rows after the SSP rows, evaluated at every sample like them (`sample_rows`):
a set without drives has exactly the SSP rows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._model.drives import MIN_MOMENT_ARM
from .._model.robot import JOINTS

EXP_CLIP = 600.0  # float64; float32 (JAXGAIT_X64=0) clips at EXP_CLIP_32
EXP_CLIP_32 = 50.0
FEAS_TOL = -1e-9  # a constraint holds when its value is >= FEAS_TOL (in its SI unit)
# A prescribed step length L0 is met within +-STEP_TOL [m]: two rows, L >= L0 - STEP_TOL
# and L <= L0 + STEP_TOL, in units of STEP_SCALE, so that the search's margin (0.05 units,
# 5e-8 m) leaves the band open (an equality as two rows with a margin would be empty).
STEP_TOL = 1e-7
STEP_SCALE = 1e-6
CLEARANCE_POWER = 2.0  # the envelope's exponent p in e(s) = h (4 s (1 - s))^p
# p >= 1 keeps e(s) below the foot's height near the ends, whose slope there is finite
# (the foot lifts and lands with a finite vertical speed): with p < 1 e would rise faster
# than any foot at s = 0 and 1 and make every gait infeasible.
MIN_CLEARANCE_POWER = 1.0
FIELDS = ("physical", "clearance", "mu", "margin", "step_length", "hip_min", "hip_max",
          "clearance_power")  # the fields of `Constraints`  # fmt: skip


class SSPVars(NamedTuple):
    """What the SSP constraints read at one sample: the ground wrench [Fx, Fz, My] at O0
    (fz_safe: Fz kept away from 0 for the ZMP quotients), the 7 angles, the swing heel's
    and toe's heights [m], the clearance envelope e(s) [m], the foot's lp, Lp [m], mu; the
    hip's height above the support sole [m] and its bounds (`Constraints.hip_min`,
    `hip_max`; 0: no bound)."""

    fx: Array
    fz: Array
    my: Array
    fz_safe: Array
    q: list
    heel: Array
    toe: Array
    env: Array
    lp: Array
    Lp: Array
    mu: Array
    hip: Array = 0.0
    hip_min: Array = 0.0
    hip_max: Array = 0.0


class ImpactVars(NamedTuple):
    """The landing impulse [Ix, Iz N s, My N m s about the landing sole point], lp, Lp, mu."""

    ix: Array
    iz: Array
    my: Array
    lp: Array
    Lp: Array
    mu: Array


class EndVars(NamedTuple):
    """The swing heel's and toe's vertical velocities [m/s] at lift-off (t = 0+) and at
    touch-down (t = T-); the step length L = v T [m] and the prescribed one [m] (0: free)."""

    heel_0: Array
    toe_0: Array
    heel_T: Array
    toe_T: Array
    step_length: Array = 0.0
    target: Array = 0.0


class DriveVars(NamedTuple):
    """What a linear drive's rows read at one sample: its length l [m], its moment arm
    r = dl/dtheta [m] on its joint, its force F = Gamma / r [N] (positive pushing its
    points apart), the sign its moment arm has at the joint's zero angle (+1 or -1) and
    its limits (stroke_min, stroke_max [m], force_max [N])."""

    length: Array
    arm: Array
    force: Array
    sign: Array
    stroke_min: Array
    stroke_max: Array
    force_max: Array


class Row(NamedTuple):
    """One constraint: value(vars) >= 0 when satisfied.

    where: "ssp" (every sample of the single support), "impact" or "end" (once per step);
    scale: the unit [SI] of its margin and of `Evaluation.max_violation`; zero_at_ends:
    identically 0 at s = 0 and s = 1 (no margin there, the samples at the ends excluded
    from the refinement's dense rows); physical: enforced by the "physical" set only;
    option: the `Constraints` field that switches the row on when it is > 0 ("": the row
    belongs to the set itself)."""

    name: str
    where: str
    scale: float
    zero_at_ends: bool
    physical: bool
    value: Callable
    option: str = ""


# NOTE: the two ZMP rows divide by Fz each, not one x_zmp used twice: XLA does not
# duplicate a division into two consumers, and a shared one splits the search's sample
# loop into several kernels that each recompute the dynamics.
# Units (scale): 1 = 100 N, 1 cm of ZMP, 0.1 rad of knee, 2 mm of foot height, 20 N of
# friction margin; 1 N s, 5 cm N s of impulse; 1 cm/s of foot velocity.
ROWS = (
    Row("Fz", "ssp", 100.0, False, False, lambda v: v.fz),  # Psi1
    Row("zmp_heel", "ssp", 0.01, False, False,
        lambda v: (v.my + v.lp * v.fz_safe) / v.fz_safe),  # Psi2 = x_zmp + lp
    Row("zmp_toe", "ssp", 0.01, False, False,
        lambda v: ((v.Lp - v.lp) * v.fz_safe - v.my) / v.fz_safe),  # Psi3 = Lp - lp - x_zmp
    Row("support_knee", "ssp", 0.1, False, False, lambda v: v.q[2] - v.q[1]),  # Psi4
    Row("swing_knee", "ssp", 0.1, False, False, lambda v: v.q[3] - v.q[4]),  # Psi5
    Row("swing_heel_z", "ssp", 0.002, True, False, lambda v: v.heel),  # Psi6
    Row("swing_toe_z", "ssp", 0.002, True, False, lambda v: v.toe),  # Psi7
    Row("heel_clearance", "ssp", 0.002, True, True, lambda v: v.heel - v.env),  # Psi8
    Row("toe_clearance", "ssp", 0.002, True, True, lambda v: v.toe - v.env),  # Psi8'
    Row("no_slip_forward", "ssp", 20.0, False, True, lambda v: v.mu * v.fz - v.fx),  # Psi9
    Row("no_slip_backward", "ssp", 20.0, False, True, lambda v: v.mu * v.fz + v.fx),  # Psi9'
    # bounds on the hip's height (Constraints.hip_min, hip_max > 0), in units of 1 cm
    Row("hip_height_min", "ssp", 0.01, False, False, lambda v: v.hip - v.hip_min, "hip_min"),
    Row("hip_height_max", "ssp", 0.01, False, False, lambda v: v.hip_max - v.hip, "hip_max"),
    Row("impact_Iz", "impact", 1.0, False, True, lambda v: v.iz),
    Row("impact_no_slip_forward", "impact", 1.0, False, True, lambda v: v.mu * v.iz - v.ix),
    Row("impact_no_slip_backward", "impact", 1.0, False, True, lambda v: v.mu * v.iz + v.ix),
    Row("impact_cop_heel", "impact", 0.05, False, True, lambda v: v.my + v.lp * v.iz),
    Row("impact_cop_toe", "impact", 0.05, False, True, lambda v: (v.Lp - v.lp) * v.iz - v.my),
    # end conditions of Psi6/Psi7 (docs/model.md §7): the foot leaves and lands without
    # passing through the ground in an interval that shrinks to the end point
    Row("liftoff_heel_vz", "end", 0.01, False, False, lambda v: v.heel_0),  # dz/dt(0+) >= 0
    Row("liftoff_toe_vz", "end", 0.01, False, False, lambda v: v.toe_0),
    Row("touchdown_heel_vz", "end", 0.01, False, False, lambda v: -v.heel_T),  # dz/dt(T-) <= 0
    Row("touchdown_toe_vz", "end", 0.01, False, False, lambda v: -v.toe_T),
    # a prescribed step length (Constraints.step_length > 0), in a band of +-STEP_TOL
    Row("step_length_min", "end", STEP_SCALE, False, False,
        lambda v: v.step_length - (v.target - STEP_TOL), "step_length"),
    Row("step_length_max", "end", STEP_SCALE, False, False,
        lambda v: (v.target + STEP_TOL) - v.step_length, "step_length"),
)  # fmt: skip
# A linear drive's limits, each row with the LinearDrive field whose finite value (> 0 for
# stroke_min: a length is never negative) creates it (`LinearDrive.limits`); evaluated at
# every sample, in both sets. Units: 1 mm of stroke and of moment arm, 100 N of force.
# The moment arm's row comes with the force limit: F = Gamma / r is bounded only where r
# stays away from 0, and it keeps r on the sign it has at the joint's zero angle (the
# start of a knee's range), so that l is monotone in the angle (the Coulomb term's exact
# integral) and the force is smooth.
DRIVE_ROWS = (
    ("stroke_min", Row("drive_stroke_min", "ssp", 1e-3, False, False,
                       lambda v: v.length - v.stroke_min)),
    ("stroke_max", Row("drive_stroke_max", "ssp", 1e-3, False, False,
                       lambda v: v.stroke_max - v.length)),
    ("force_max", Row("drive_force_max", "ssp", 100.0, False, False,
                      lambda v: v.force_max - v.force)),  # F <= force_max (pushing)
    ("force_max", Row("drive_force_min", "ssp", 100.0, False, False,
                      lambda v: v.force + v.force_max)),  # F >= -force_max (pulling)
    ("force_max", Row("drive_moment_arm", "ssp", 1e-3, False, False,
                      lambda v: v.sign * v.arm - MIN_MOMENT_ARM)),
)  # fmt: skip
DRIVE_CONSTRAINTS = tuple(r.name for _, r in DRIVE_ROWS)
WHERE = ("ssp", "impact", "end")
_by_where = {w: tuple(r for r in ROWS if r.where == w) for w in WHERE}
SSP_ROWS, IMPACT_ROWS, END_ROWS = (_by_where[w] for w in WHERE)
SSP_CONSTRAINTS, IMPACT_CONSTRAINTS, END_CONSTRAINTS = (
    tuple(r.name for r in _by_where[w]) for w in WHERE
)
N_SSP = len(SSP_ROWS)
SCALE = {w: np.array([r.scale for r in _by_where[w]]) for w in WHERE}
PHYSICAL_ONLY = {w: np.array([r.physical for r in _by_where[w]]) for w in WHERE}
OPTIONS = ("step_length", "hip_min", "hip_max")  # the Constraints fields that switch rows on
OPTION_ROWS = {o: {w: np.array([r.option == o for r in _by_where[w]]) for w in WHERE}
               for o in OPTIONS}  # fmt: skip
if any(r.option not in ("", *OPTIONS) for r in ROWS):
    raise AssertionError("a row's option must be a Constraints field named in OPTIONS")
SSP_SCALE, IMPACT_SCALE, END_SCALE = (SCALE[w] for w in WHERE)
END_ZERO = np.array([r.zero_at_ends for r in SSP_ROWS])  # identically 0 at s = 0, 1
SSP_ZERO_AT_ENDS = END_ZERO  # (its public name)


def zero_at_ends(s, drives=()) -> np.ndarray:
    """(len(s), rows) bool: True for the rows identically zero at the step's ends
    (`END_ZERO`: the swing foot's heights) at the times s = t/T that are 0 or 1. They
    hold with equality there by construction, so the margin and the checks exempt them;
    the one place that exemption is written (s: concrete times). The rows: the SSP rows,
    then those of the `drives`' limits (never zero at the ends)."""
    s = np.asarray(s, dtype=float)
    return sample_zero(drives)[None, :] & ((s == 0.0) | (s == 1.0))[:, None]


def sample_zero(drives=()) -> np.ndarray:
    """`END_ZERO` over `sample_rows(drives)` (the drives' rows are never zero at the ends)."""
    if not drives:
        return END_ZERO
    return np.array([r.zero_at_ends for r in sample_rows(drives)])


def drive_rows(drives) -> tuple:
    """The rows of the drives' limits, in order (drive by drive, `DRIVE_ROWS` order), each
    (k, Row) with k the drive's index and the row named for its joint, e.g.
    "drive_force_max[support knee]"; only the limits each drive has (`LinearDrive.limits`)."""
    return tuple((k, r._replace(name=f"{r.name}[{JOINTS[d.joint]}]"))
                 for k, d in enumerate(drives) for field, r in DRIVE_ROWS
                 if field in d.limits)  # fmt: skip


def sample_rows(drives=()) -> tuple:
    """The rows evaluated at every sample: the SSP rows, then the drives' (`drive_rows`)."""
    return SSP_ROWS + tuple(r for _, r in drive_rows(drives))


def sample_names(drives=()) -> tuple:
    """The names of `sample_rows`: `SSP_CONSTRAINTS`, then the drives' rows'."""
    return tuple(r.name for r in sample_rows(drives))


if any(r.zero_at_ends for r in ROWS if r.where != "ssp"):
    raise AssertionError("only SSP traces can be identically zero at the step's ends")


class Constraints(eqx.Module):
    """A constraint set as data, so one batch can mix sets (docs/model.md §7 and 7b).

    `physical` = 1 adds swing-foot clearance (the envelope e(s) = `clearance` (4 s (1-s))
    ^ `clearance_power`, m), no slip with friction coefficient `mu`, and a possible
    impact; 0 is the study's "paper" set (the rows of `ROWS` marked physical are then
    off). The traces are always computed; `physical` switches their penalties and their
    part in `feasible`. `margin` (default 0) tightens the constraints *inside the penalty
    only* by margin x each row's scale: an exterior penalty's minimiser sits slightly
    outside its constraints, and a search on C_E with a small margin ends inside them,
    where the feasibility check (always at margin 0) passes. In both sets, each of these
    switches on rows when > 0 (0, the default, leaves the gait free): `step_length` [m]
    prescribes L = v T to within +-STEP_TOL (two once-per-step rows); `hip_min`,
    `hip_max` [m] bound the hip's height above the support sole at every sample.

    `drives`: the linear drives whose finite limits are rows of the set (`drive_rows`,
    after the SSP rows: `mask("ssp")`, `scale("ssp")` and the traces include them). Left
    empty, they are filled from `Actuators.drives` by `evaluate`, `check_feasible`,
    `solve_exact` and the search objective (`with_drives`): set drives on the Actuators.
    """

    physical: Float[Array, "*batch"]
    clearance: Float[Array, "*batch"]
    mu: Float[Array, "*batch"]
    margin: Float[Array, "*batch"]
    step_length: Float[Array, "*batch"]
    hip_min: Float[Array, "*batch"]
    hip_max: Float[Array, "*batch"]
    clearance_power: Float[Array, "*batch"]
    drives: tuple

    def __init__(self, physical, clearance=0.02, mu=0.8, margin=0.0, step_length=0.0,
                 hip_min=0.0, hip_max=0.0, clearance_power=CLEARANCE_POWER, drives=()):  # fmt: skip
        self.physical = jnp.asarray(physical, dtype=float)
        self.clearance = jnp.asarray(clearance, dtype=float)
        self.mu = jnp.asarray(mu, dtype=float)
        self.margin = jnp.asarray(margin, dtype=float)
        self.step_length = jnp.asarray(step_length, dtype=float)
        self.hip_min = jnp.asarray(hip_min, dtype=float)
        self.hip_max = jnp.asarray(hip_max, dtype=float)
        self.clearance_power = jnp.asarray(clearance_power, dtype=float)
        self.drives = tuple(drives)

    def __check_init__(self):
        for n in FIELDS:
            v = getattr(self, n)
            if isinstance(v, jax.core.Tracer):
                continue
            v = np.asarray(v)
            if not np.all(np.isfinite(v)) or not np.all(v >= 0):
                raise ValueError(f"Constraints.{n} must be finite and >= 0, got {v}")
        bad = [d for d in self.drives if type(d).__name__ != "LinearDrive"]
        if bad:
            raise ValueError(f"Constraints.drives must be LinearDrives, got {bad[0]!r}")
        if not isinstance(self.physical, jax.core.Tracer):
            if not np.all(np.isin(np.asarray(self.physical), (0.0, 1.0))):
                raise ValueError(f"Constraints.physical must be 0 or 1, got {self.physical}")
        if not any(isinstance(getattr(self, n), jax.core.Tracer)
                   for n in ("hip_min", "hip_max", "clearance_power")):  # fmt: skip
            lo, hi = np.asarray(self.hip_min), np.asarray(self.hip_max)
            if np.any((lo > 0) & (hi > 0) & (hi <= lo)):
                raise ValueError(f"Constraints.hip_max ({hi}) must exceed hip_min ({lo}) "
                                 "where both bound the hip's height")  # fmt: skip
            if np.any(np.asarray(self.clearance_power) < MIN_CLEARANCE_POWER):
                raise ValueError(f"Constraints.clearance_power must be >= "
                                 f"{MIN_CLEARANCE_POWER}, got {self.clearance_power}")  # fmt: skip

    def mask(self, where: str) -> Bool[Array, "*batch k"]:
        """Which rows of `where` ("ssp", "impact" or "end", in table order; "ssp": then
        the drives' rows, always enforced) this set enforces."""
        on = (self.physical > 0.5)[..., None]
        mask = jnp.where(jnp.asarray(PHYSICAL_ONLY[where]), on, True)
        for o in OPTIONS:
            mask = jnp.where(jnp.asarray(OPTION_ROWS[o][where]), (getattr(self, o) > 0)[..., None],
                             mask)  # fmt: skip
        n_drive = len(drive_rows(self.drives)) if where == "ssp" else 0
        if n_drive:
            mask = jnp.concatenate([mask, jnp.ones(mask.shape[:-1] + (n_drive,), bool)], -1)
        return mask

    def scale(self, where: str) -> np.ndarray:
        """The scales [SI] of the rows of `where` (`SCALE`; "ssp": then the drives')."""
        if where != "ssp" or not self.drives:
            return SCALE[where]
        return np.array([r.scale for r in sample_rows(self.drives)])

    @property
    def active(self) -> Bool[Array, "*batch 11"]:
        """Mask of the SSP constraints (SSP_CONSTRAINTS order) that this set enforces."""
        return self.mask("ssp")

    def shift(self, where: str):
        """The penalty's margin shift of the rows of `where` [SI]: margin x scale."""
        return self.margin[..., None] * jnp.asarray(self.scale(where))


def constraint_set(
    name="physical",
    clearance: float = 0.02,
    mu: float = 0.8,
    margin: float = 0.0,
    step_length: float = 0.0,
    hip_min: float = 0.0,
    hip_max: float = 0.0,
    clearance_power: float = CLEARANCE_POWER,
) -> Constraints:
    """ "paper" (the study's Psi1..Psi7 and the end conditions) or "physical" (the
    default: + 7b's conditions, with the clearance envelope `clearance` (4 s (1 - s)) ^
    `clearance_power` [m]), with a prescribed step length [m] when `step_length` > 0 and
    bounds on the hip's height [m] when `hip_min`, `hip_max` > 0; a `Constraints` is
    returned as it is."""
    if isinstance(name, Constraints):
        return name
    if name not in ("paper", "physical"):
        raise ValueError(f"constraints must be 'paper' or 'physical', got {name!r}")
    return Constraints(physical=float(name == "physical"), clearance=clearance, mu=mu,
                       margin=margin, step_length=step_length, hip_min=hip_min,
                       hip_max=hip_max, clearance_power=clearance_power)  # fmt: skip


def with_drives(cons: Constraints, drives) -> Constraints:
    """`cons` with the linear drives `drives` (`Actuators.drives`: their limits become rows
    of the set); `cons` itself when there are none."""
    if not drives and not cons.drives:
        return cons
    fields = {n: getattr(cons, n) for n in FIELDS}
    return Constraints(**fields, drives=tuple(drives))


def check_step_length(step_length) -> float:
    """A prescribed step length as a float [m] (0: free); a ValueError naming the value
    when it is not a finite number >= 0."""
    ok = isinstance(step_length, int | float | np.integer | np.floating)
    if isinstance(step_length, bool) or not ok or not np.isfinite(step_length) or step_length < 0:
        raise ValueError(f"step_length must be a finite number >= 0 [m] (0: free), "
                         f"got {step_length!r}")  # fmt: skip
    return float(step_length)


def values(rows, v) -> list:
    """The values of `rows` (a list of scalars) from their variables `v`."""
    return [r.value(v) for r in rows]


def penalty(psi):
    """exp(|psi| - psi) - 1 with the exponent clipped (never overflows)."""
    clip = EXP_CLIP if jnp.result_type(psi) == jnp.float64 else EXP_CLIP_32
    return jnp.exp(jnp.minimum(jnp.abs(psi) - psi, clip)) - 1.0


def sample_penalty(cons: Constraints, psi: list, at_end) -> Array:
    """sum_k of the SSP rows' penalties exp(|c| - c) - 1 at one sample, c = psi_k minus the
    margin shift (none at the step's ends, `at_end`, for rows identically zero there);
    rows the set does not enforce add 0. Unrolled over the rows (fuses with the sample's
    arithmetic)."""
    shift = cons.margin * jnp.asarray(SSP_SCALE)
    pen = 0.0
    for k, row in enumerate(SSP_ROWS):
        sh = jnp.where(at_end, 0.0, shift[k]) if row.zero_at_ends else shift[k]
        pen = pen + enforced(cons, row, penalty(psi[k] - sh))
    for k, (_, row) in enumerate(drive_rows(cons.drives), start=N_SSP):  # always enforced
        pen = pen + penalty(psi[k] - cons.margin * row.scale)
    return pen


def enforced(cons: Constraints, row: Row, x):
    """x where `cons` enforces `row` (its set and its option), else 0: one row of
    `Constraints.mask` applied to a scalar, unrolled code's form of it."""
    on = None
    if row.physical:
        on = cons.physical > 0.5
    if row.option:
        opt = getattr(cons, row.option) > 0
        on = opt if on is None else on & opt
    return x if on is None else jnp.where(on, x, 0.0)


def once_penalty(cons: Constraints, where: str, c) -> Array:
    """sum of the penalties of the once-per-step rows of `where` (values c (k,))."""
    term = penalty(c - cons.shift(where))
    return jnp.sum(jnp.where(cons.mask(where), term, 0.0), axis=-1)


def violation(where: str, c, active, scale=None) -> Array:
    """How far each value c (..., k) [SI] falls below FEAS_TOL, in its row's scale (0 where
    it holds or the set does not enforce the row); scale: the rows' (default `SCALE[where]`;
    `Constraints.scale` for a set with drives)."""
    scale = SCALE[where] if scale is None else scale
    v = jnp.where(c >= FEAS_TOL, 0.0, -c / jnp.asarray(scale))
    return jnp.where(active, v, 0.0)
