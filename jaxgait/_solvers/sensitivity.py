"""The sensitivities of a certified optimum, and the exact stage's precompilation.

`sensitivities` differentiates the Lagrangian C(u*) - lambda^T g(u*) of a solve of
`jaxgait._solvers.exact.solve_exact` with respect to the robot's, the actuators' and the
constraint set's parameters at the solve's point u*, its binding set and multipliers held
fixed: by the envelope theorem (docs/model.md 7) that is the derivative of the optimum
C* itself. The problem is passed as `solve_exact` took it (the result keeps none of it),
and checked against the result at u*. `precompile_exact` compiles what a solve and its
sensitivities run.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._gait.constraints import CLEARANCE_POWER, sample_names
from .._gait.terms import DEFAULT_SAMPLES, NO_REGEN, criterion_flags
from .._runtime.jit import one_gait_program
from .certificate import KKT_TOL, free_residual, row_label
from .dips import MAX_DIPS, _traces_at, dips
from .exact import (
    N_EXTRA,
    N_GRID,
    NEAR,
    OFF,
    ExactResult,
    _rows,
    _Solve,
    _values,
    exact_constraints,
)
from .knee import _bounds, _from_u, _to_u


class Sensitivities(NamedTuple):
    """dC*/dtheta of an optimum [J/m per unit of theta], by the envelope theorem.

    Cs, Fv, kJ (6,): each joint's Coulomb [per N m], viscous [per N m s] and Joule
    [per W/(N m)^2] coefficient (docs/model.md §1 joint order); mass (7,): each body's
    mass [per kg], in the body order of docs/model.md §1 (support foot, tibia, thigh,
    swing thigh, tibia, foot, trunk). Each leg is the support leg one step and the swing
    leg the next, and the gait is the same step mirrored, so over the two-step cycle a
    leg body's derivative is half that of its pair (`mass_pairs`): mass[0] = mass[5],
    mass[1] = mass[4], mass[2] = mass[3]. mass_pairs (4,): feet, tibias, thighs (both of
    each changed together) and trunk [per kg]. r1, r2 [per m]: the knee radii, each alone (NaN at
    the revolute knee r1 = r2 = 0, where C* does not change with one radius alone: a
    rolling knee with one radius 0 is a revolute knee); R [per m]: both radii grown
    together, r1 = r2 = R / 2 (defined at the revolute knee too); mu: the friction
    coefficient; h_clear [per m]: the swing foot's clearance height (mu and h_clear enter
    the "physical" set only; 0 for "paper"); step_length [per m]: the prescribed step
    length, dC*/dL0 (NaN when the solve left the step length free); hip_min, hip_max
    [per m]: the bounds on the hip's height (NaN where the solve had no such bound).
    drives: per linear drive (`Actuators.drives`), {base_point, tip_point (2,) [per m of
    each coordinate], joule [per W/N^2], coulomb [per N], viscous [per N s/m],
    stroke_min, stroke_max [per m], force_max [per N]}; a limit's is NaN where the drive
    has none (docs/drives.md).
    """

    Cs: np.ndarray
    Fv: np.ndarray
    kJ: np.ndarray
    mass: np.ndarray
    mass_pairs: np.ndarray
    r1: float
    r2: float
    R: float
    mu: float
    h_clear: float
    step_length: float = float("nan")
    hip_min: float = float("nan")
    hip_max: float = float("nan")
    drives: tuple = ()

    def as_dict(self) -> dict:
        """Plain floats and lists (gaits.json's `sensitivities`; NaN as None); `drives`
        only when the actuators have some."""
        plain = lambda v: None if np.isnan(v) else float(v)  # noqa: E731
        out = {k: (v.tolist() if isinstance(v, np.ndarray) else plain(v))
               for k, v in self._asdict().items() if k != "drives"}  # fmt: skip
        if self.drives:
            out["drives"] = [{k: plain(v) if np.ndim(v) == 0 else np.asarray(v).tolist()
                              for k, v in d.items()} for d in self.drives]  # fmt: skip
        return out


MASS_FIELDS = ("foot_mass", "tibia_mass", "thigh_mass", "trunk_mass")
CONS_FIELDS = ("mu", "clearance", "step_length", "hip_min", "hip_max")  # of `Constraints`


def body_masses(pairs):
    """dC*/dm per body (7,), docs/model.md §1 order, from the derivatives (4,) for the
    feet, tibias, thighs (each pair together) and the trunk: half a pair's for each of
    its bodies (`Sensitivities`)."""
    f, t, h, k = (float(x) for x in pairs)
    return np.array([f / 2, t / 2, h / 2, h / 2, t / 2, f / 2, k])


_LAGRANGE: dict = {}


DRIVE_FIELDS = ("base_point", "tip_point", "joule", "coulomb", "viscous", "stroke_min",
                "stroke_max", "force_max")  # 10 numbers each  # fmt: skip
DRIVE_LIMITS = ("stroke_min", "stroke_max", "force_max")


def _theta(robot, act, cons):
    """The parameters of `Sensitivities`, as one vector (29 + 10 per linear drive)."""
    drives = [jnp.concatenate([jnp.ravel(jnp.asarray(getattr(d, f), float)) for f in DRIVE_FIELDS])
              for d in act.drives]  # fmt: skip
    return jnp.concatenate([act.coulomb, act.viscous, act.joule,
                            jnp.stack([getattr(robot, f) for f in MASS_FIELDS]),
                            jnp.stack([robot.r1, robot.r2] + [getattr(cons, f)
                                                              for f in CONS_FIELDS]),
                            *drives])  # fmt: skip


def _with_theta(robot, act, cons, th):
    """robot, act, cons with the parameters of `_theta` replaced by th (traced)."""
    act = eqx.tree_at(lambda a: (a.coulomb, a.viscous, a.joule), act,
                      (th[0:6], th[6:12], th[12:18]))  # fmt: skip
    names = MASS_FIELDS + ("r1", "r2")
    robot = eqx.tree_at(lambda r: tuple(getattr(r, f) for f in names), robot,
                        tuple(th[18 + k] for k in range(6)))  # fmt: skip
    cons = eqx.tree_at(lambda c: tuple(getattr(c, f) for f in CONS_FIELDS), cons,
                       tuple(th[24 + k] for k in range(len(CONS_FIELDS))))  # fmt: skip
    if act.drives:
        drives = tuple(
            _with_drive(d, th[29 + 10 * k : 39 + 10 * k]) for k, d in enumerate(act.drives)
        )
        act = eqx.tree_at(lambda a: a.drives, act, drives)
    return robot, act, cons


def _with_drive(drive, t):
    """`drive` with its 10 parameters of `_theta` replaced by t (traced)."""
    return eqx.tree_at(lambda d: tuple(getattr(d, f) for f in DRIVE_FIELDS), drive,
                       (t[0:2], t[2:4], *(t[k] for k in range(4, 10))))  # fmt: skip


def sensitivities(
    robot,
    actuators,
    result: ExactResult,
    speed,
    constraints: str = "physical",
    n_samples: int = DEFAULT_SAMPLES,
    *,
    criterion: str = "C",
    clearance: float = 0.02,
    mu: float = 0.8,
    step_length: float = 0.0,
    hip_min: float = 0.0,
    hip_max: float = 0.0,
    clearance_power: float = CLEARANCE_POWER,
) -> Sensitivities:
    """dC*/dtheta = d/dtheta [C(u*) - lambda^T g(u*)] at the solve's point u*, with its
    binding constraints and multipliers (`solve_exact`'s result): the derivative of the
    optimum itself when u* is a KKT point (small `kkt_residual`) and the binding set does
    not change under the perturbation. Forward mode: one tangent per parameter.

    The problem is the one `result` solved, passed as `solve_exact` took it (the same
    arguments, the same defaults). A result that is not certified
    (`ExactResult.certified`: away from a KKT point the envelope theorem does not give
    dC*/dtheta) is refused, and so is a problem other than the result's where that shows
    at u*: a binding row off or away from 0, a constraint violated, or the multipliers
    no longer stationary (another speed, robot, `criterion` or `n_samples`)."""
    if isinstance(constraints, (int, float)) and not isinstance(constraints, bool):
        raise ValueError(f"constraints must be 'paper' or 'physical', got {constraints!r} "
                         "(sensitivities take the problem as solve_exact does: the set "
                         "before n_samples)")  # fmt: skip
    cons = exact_constraints(constraints, clearance=clearance, mu=mu, step_length=step_length,
                             hip_min=hip_min, hip_max=hip_max,
                             clearance_power=clearance_power)  # fmt: skip
    cert, stats = result.certificate, result.stats
    if not result.certified:
        raise ValueError(
            f"sensitivities need a certified solve (feasible, kkt_residual <= {KKT_TOL:g}); "
            f"this one has feasible = {cert.feasible}, kkt_residual = "
            f"{cert.kkt_residual:.3g}: solve again from its gait or another start"
        )
    criterion_flags(criterion)  # a ValueError naming a criterion that is not one
    problem = dict(constraints=constraints, n_samples=n_samples, criterion=criterion,
                   clearance=clearance, mu=mu, step_length=step_length, hip_min=hip_min,
                   hip_max=hip_max, clearance_power=clearance_power)  # fmt: skip
    _check_problem(robot, actuators, cons, result, float(speed), problem)
    d = _lagrangian_derivative(robot, actuators, cons, result.u, speed, stats.grid_added,
                               stats.grid_added_on, cert.binding_index, cert.multipliers,
                               n_samples, criterion)  # fmt: skip
    out = _sensitivities(robot, d, constraints == "physical", step_length, hip_min, hip_max)
    return out._replace(drives=_drive_sensitivities(d[29:], actuators.drives))


def _drive_sensitivities(d, drives) -> tuple:
    """`Sensitivities.drives` from the derivative's tail (10 numbers per drive): NaN for a
    limit the drive does not have (`LinearDrive.limits`)."""
    out = []
    for k, drive in enumerate(drives):
        t = d[10 * k : 10 * k + 10]
        one = {"base_point": t[0:2], "tip_point": t[2:4]}
        for i, f in enumerate(DRIVE_FIELDS[2:], start=4):
            on = f not in DRIVE_LIMITS or f in drive.limits
            one[f] = float(t[i]) if on else float("nan")
        out.append(one)
    return tuple(out)


def _sensitivities(robot, d, phys, step_length, hip_min, hip_max) -> Sensitivities:
    """`Sensitivities` of the Lagrangian's derivative d (`_theta`'s order)."""
    ck = not isinstance(robot.r1, jax.core.Tracer) and float(robot.r1) == float(robot.r2) == 0
    return Sensitivities(
        Cs=d[0:6],
        Fv=d[6:12],
        kJ=d[12:18],
        mass=body_masses(d[18:22]),
        mass_pairs=d[18:22],
        r1=float("nan") if ck else float(d[22]),
        r2=float("nan") if ck else float(d[23]),
        R=0.5 * float(d[22] + d[23]),
        mu=float(d[24]) if phys else 0.0,
        h_clear=float(d[25]) if phys else 0.0,
        step_length=float(d[26]) if step_length > 0 else float("nan"),
        hip_min=float(d[27]) if hip_min > 0 else float("nan"),
        hip_max=float(d[28]) if hip_max > 0 else float("nan"),
    )


# scaled: a grid row this low is violated by another problem, not by the check's rounding
# (FEAS_TOL = -1e-9 SI is at most 0.125 scaled: a height at t/T = 1e-6 over 4 s (1 - s))
VIOLATED = -0.5


def _check_problem(robot, actuators, cons, result, speed, problem) -> None:
    """Refuse a problem that is not `result`'s, where that shows at its point u*: a
    binding row above NEAR (a row the set leaves off is `OFF`), a constraint of the
    solve's grid below `VIOLATED`, or multipliers no longer stationary (the residual
    over the entries at no bound above 10 KKT_TOL). One compiled call, the solve's own."""
    cert, stats = result.certificate, result.stats
    u = np.asarray(result.u, dtype=float)
    if u.shape != (16,) or np.shape(stats.grid_added) != (N_EXTRA,):
        raise ValueError(f"result.u must be (16,) and result.stats.grid_added ({N_EXTRA},), "
                         f"got {u.shape} and {np.shape(stats.grid_added)}")  # fmt: skip
    sv = _Solve(robot, actuators, cons, speed, problem["n_samples"], problem["criterion"])
    sv.s_extra[:] = stats.grid_added
    sv.extra_on[:] = stats.grid_added_on
    _, g, dC, dg = sv.get(u)
    idx = np.asarray(cert.binding_index, int)
    lo, hi = _bounds()
    rel = free_residual(dC, dg, idx, np.asarray(cert.multipliers), u, lo, hi)

    def label(i):
        name, t = row_label(sv.layout, len(sv.rows[0]), sv.s_all(), i)
        return name if t is None else f"{name} at t/T = {t:.6g}"

    why = []
    k = int(idx[np.argmax(g[idx])]) if idx.size else None
    if k is not None and g[k] > NEAR:
        off = " (a row this problem does not enforce)" if g[k] >= OFF - 1.0 else ""
        why.append(f"the binding row {label(k)} is {g[k]:.3g}, not 0{off}")
    if g.min() < VIOLATED:
        why.append(f"the row {label(int(np.argmin(g)))} is violated ({g.min():.3g} scaled)")
    if rel > 10 * KKT_TOL:
        why.append(f"the multipliers are not stationary (residual {rel:.3g})")
    if why:
        args = ", ".join(f"{k}={v!r}" for k, v in problem.items())
        raise ValueError(f"sensitivities: the problem passed ({args}, speed={speed!r}) is "
                         f"not the one this result solved: at its point {'; '.join(why)}. "
                         "Pass robot, actuators, speed and the problem's arguments as "
                         "solve_exact was given them")  # fmt: skip


def _lagrangian_derivative(robot, actuators, cons, u, speed, s_extra, extra_on, binding,
                           multipliers, n_samples, criterion) -> np.ndarray:  # fmt: skip
    """d/dtheta [C(u) - lambda^T g_binding(u)] (`sensitivities`), one compiled program per
    (n_samples, criterion)."""
    joule_on_motor, electrical = criterion_flags(criterion)
    no_regen = criterion == NO_REGEN  # (keys and names as before "supply", these appended:)
    key = (int(n_samples), electrical) + ("motor",) * joule_on_motor + ("nr",) * no_regen
    names = sample_names(actuators.drives)  # the per-sample rows: SSP, then the drives'
    if names != sample_names():
        key = key + (names,)
    if key not in _LAGRANGE:
        rows = _rows(len(names))

        def lagrangian(th, robot, act, cons, u, speed, s_extra, extra_on, idx, lam):
            r, a, c = _with_theta(robot, act, cons, th)
            C, g = _values(r, a, c, u, speed, s_extra, extra_on, key[0], N_GRID, rows, key[1],
                           joule_on_motor, no_regen)  # fmt: skip
            return C - jnp.sum(lam * g[idx])

        def derivative(*args):
            th = _theta(*args[:3])
            f = lambda t: lagrangian(t, *args)
            return jax.vmap(lambda e: jax.jvp(f, (th,), (e,))[1])(jnp.eye(th.size, dtype=th.dtype))

        tag = "-".join(map(str, key[:2]))  # the closure's inputs besides the code: the key
        tag += "-motor" * joule_on_motor + "-noregen" * no_regen
        if names != sample_names():  # (the drives' rows, hashed: names hold spaces, brackets)
            tag += "-drives" + hashlib.sha256(repr(names).encode()).hexdigest()[:12]
        _LAGRANGE[key] = one_gait_program(derivative, name=f"sensitivities-{tag}")
    # pad the binding set to a fixed size (one compile): padded entries carry lambda = 0
    binding = np.asarray(binding, int)
    n = max(64, 1 << int(np.ceil(np.log2(max(binding.size, 1)))))
    idx = np.zeros(n, int)
    lam = np.zeros(n)
    idx[: binding.size] = binding
    lam[: binding.size] = multipliers
    return np.asarray(_LAGRANGE[key](
        robot, actuators, cons, jnp.asarray(u), float(speed), jnp.asarray(s_extra),
        jnp.asarray(extra_on), jnp.asarray(idx), jnp.asarray(lam),
    ))  # fmt: skip


PRECOMPILE_PARTS = ("all", "solve", "check")


def precompile_exact(
    robot,
    actuators,
    p,
    speed,
    constraints: str = "physical",
    n_samples: int = DEFAULT_SAMPLES,
    *,
    criterion: str = "C",
    clearance: float = 0.02,
    mu: float = 0.8,
    part: str = "all",
) -> None:
    """Compile the programs that `solve_exact` and `sensitivities` run for this problem's
    shapes (n_samples, criterion), by calling each once at gait p, so that the first
    solve does not pay for them; with the persistent compilation cache on
    (`jg.enable_compilation_cache`) other processes then read them from the cache.
    part: "all"; "solve" (the criterion and constraint values with their Jacobian, the
    evaluation and the 2,001-sample check every solve starts with) or "check" (the
    traces that find the dips between samples, and the sensitivities' derivative): two
    processes that take one part each share the work through the cache (the study's
    exact-stage workers do)."""
    from .._gait.evaluation import evaluate
    from .._gait.feasibility import check_feasible

    if part not in PRECOMPILE_PARTS:
        raise ValueError(f"part must be one of {list(PRECOMPILE_PARTS)}, got {part!r}")
    cons = exact_constraints(
        constraints,
        clearance=clearance,
        mu=mu,
        step_length=0.0,
        hip_min=0.0,
        hip_max=0.0,
        clearance_power=CLEARANCE_POWER,
    )
    speed = float(speed)
    p = jnp.asarray(np.asarray(p, dtype=float))
    sv = _Solve(robot, actuators, cons, speed, n_samples, criterion)
    u = np.asarray(_to_u(robot, p, speed))
    if part in ("all", "solve"):  # in the order a solve needs them
        evaluate(robot, actuators, p, speed, n_samples, cons, dense=False, criterion=criterion)
        check_feasible(robot, actuators, p, speed, cons)
        sv.get(u, jac=False)
        sv.get(u)
        np.asarray(_from_u(robot, jnp.asarray(u), speed))
    if part in ("all", "check"):
        dips(robot, sv.cons, p, speed, sv.rows, below=-np.inf)  # (no dips: the coarse call)
        local = np.tile(0.5 + np.linspace(-5e-4, 5e-4, 201), MAX_DIPS)  # the fine calls
        np.asarray(_traces_at(robot, sv.cons, p, speed, jnp.asarray(local)))
        _lagrangian_derivative(robot, actuators, cons, u, speed, sv.s_extra, sv.extra_on,
                               np.zeros(0, int), np.zeros(0), n_samples, criterion)  # fmt: skip
