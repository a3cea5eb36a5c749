"""The exact-constraint local solve of one gait, and its KKT certificate (docs/model.md 7).

The study's simplex search sees the constraints only through exponential penalties, and
stops on their kinks. Here the criterion C itself is minimised subject to every
constraint of the set, imposed exactly (no margin) on a check grid — uniform samples,
`END_POINTS` near both ends, and points added where a trace dips between samples — with
the impact and end conditions, by SLSQP (scipy) fed with exact JAX derivatives, in the
knee coordinates u of `jaxgait._solvers.knee` (a straight knee is a bound there, not a
singularity). The point returned is certified by `jaxgait._solvers.certificate`.

`solve_exact` runs in named steps, as optimistix's init / step / terminate /
postprocess: `_start` (the start checked, its knee coordinates), `_rounds` (SLSQP
solves, each on the grid grown by the points where the last one's traces dip),
`_polished` (Newton steps on the binding set's KKT equations), `_certify` (the
certificate of the point kept) and `_stats`, which make the `ExactResult`.
"""

from __future__ import annotations

import hashlib
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._gait.constraints import (
    CLEARANCE_POWER,
    END_ROWS,
    IMPACT_ROWS,
    SCALE,
    check_step_length,
    constraint_set,
    sample_names,
    sample_zero,
    with_drives,
    zero_at_ends,
)
from .._gait.feasibility import END_POINTS
from .._gait.feasibility import grid_traces as _grid_traces
from .._gait.step import joint_total_variation, lobatto_nodes, step_from_posture
from .._gait.terms import (
    DEFAULT_SAMPLES,
    NO_REGEN,
    criterion_flags,
    drive_coulomb,
    no_regen_criterion,
    rotary_coulomb,
    sample_terms,
    step_constraints,
)
from .._model.dynamics import joint_matrix
from .._runtime.jit import one_gait_program
from .certificate import KKT_TOL as KKT_TOL
from .certificate import Certificate, binding_list, kkt_certificate
from .dips import dips, low_points
from .knee import _bounds, _from_u, _to_u, posture_from_knees
from .knee import to_knee_coordinates as to_knee_coordinates  # (benchmarks' old path)

_S7 = np.asarray(joint_matrix())[:, :7]  # theta = S7 q
N_GRID = 257  # uniform samples of the SSP traces (plus END_POINTS and the added points)
N_EXTRA = 48  # slots for points added where a trace dips between samples
# solves at most, each with the points added where the last one's traces dip between its
# samples: a foot that follows the clearance envelope along an arc dips again beside each
# point added, and a wide envelope (h = 4 cm, p = 1.5, CK, 1 m/s) needed 8 to be feasible
# on any grid
OUTER = 12
SOLVE_MARGIN = 1e-6  # scaled: the solve asks g >= this, so dips between its points stay >= 0
KEEP = 3.0  # scaled: the constraints below this at a solve's start are passed to SLSQP
FTOL = 1e-12  # SLSQP's tolerance on the (scaled) criterion
NEAR = 1e-3  # scaled: a trace this close to 0 on the check grid may touch it between samples
QUICK_TOL = 1e-6  # scaled: a solve meets its grid's constraints to this (solve_feasible)
POLISH_STEPS = 4  # Newton steps on the binding set's KKT equations after SLSQP (polish)
POLISH_H = 1e-5  # relative step of the Hessian's central differences in the polish


def _rows(n_ssp=None):
    """The rows of the constraint vector: every SSP row (with n_ssp: that many, the SSP
    rows and then the linear drives' limits, `sample_names`), every impact and end row
    (those a set does not enforce are a constant `OFF`, so both sets share one compiled
    program)."""
    n_ssp = len(sample_names()) if n_ssp is None else n_ssp
    return tuple(range(n_ssp)), tuple(range(len(IMPACT_ROWS))), tuple(range(len(END_ROWS)))


SSP_NAMES = sample_names()  # the per-sample rows of a problem without drives
OFF = 10.0  # the value of a row the set does not enforce (above KEEP: never in SLSQP's set)


class _Layout(NamedTuple):
    """Where each entry of the constraint vector comes from: kind ("ssp", "impact",
    "end", "reach"), the row's index in its table, and the normalised time (NaN for
    once-per-step rows); ssp_names: the names of the per-sample rows (the SSP rows, then
    the drives' limits)."""

    kind: np.ndarray
    row: np.ndarray
    s: np.ndarray
    ssp_names: tuple = SSP_NAMES


def _grid(n_grid):
    return np.concatenate([np.linspace(0.0, 1.0, n_grid), END_POINTS])


def _values(robot, act, cons, u, speed, s_extra, extra_on, n_samples, n_grid, rows, electrical,
            joule_on_motor=False, no_regen=False):  # fmt: skip
    """(C [J/m], g (m,) scaled constraint values, >= 0 when satisfied)."""
    cons = with_drives(cons, act.drives)  # the drives' limits: per-sample rows after the SSP's
    ssp, imp, end = rows
    T = u[15]
    L = speed * T
    q0, _, h2 = posture_from_knees(robot, u[0], u[1], L)
    p = jnp.concatenate([jnp.zeros(2, u.dtype), u[2:]])
    step = step_from_posture(robot, q0, p, speed)
    _, w_nodes = lobatto_nodes(n_samples)
    w = jnp.asarray(w_nodes)
    smp, (joule_i, viscous_i, _) = sample_terms(step.a, step.b, 1.0 / T, robot, act, cons,
                                                n_samples, joule_on_motor)  # fmt: skip
    # NOTE: C as `terms.per_metre` assembles it, but in the order of the sums that certified
    # the committed optima, with autodiff through the total variation: SLSQP's path here
    # turns on rounding at 1e-14 (per_metre's order left `jaxgait optimize`'s RK optimum
    # at KKT 3.3e-6 instead of 1.3e-10, 1.5e-6 J/m higher)
    tv = jnp.sum(rotary_coulomb(act) * joint_total_variation(step, _S7))
    if act.drives:  # linear drives: their Coulomb term on their length
        tv = tv + drive_coulomb(robot, step.a, step.b, act)
    C = (T * jnp.sum(w * (joule_i + viscous_i)) + tv) / L
    if electrical:
        C = C + step.impact_loss / L
    if no_regen:  # the supply's energy without regeneration: its own integrand
        C = no_regen_criterion(robot, act, step, n_samples, (smp[0], smp[1], smp[4].torque))
    s = jnp.concatenate([jnp.asarray(_grid(n_grid)), s_extra])
    psi = _grid_traces(robot, cons, step, s)[:, np.asarray(ssp)]
    psi = psi / jnp.asarray(cons.scale("ssp")[list(ssp)])
    # rows identically 0 at the ends (heights) are divided by 4 s (1 - s): the same sign,
    # but O(1) values and gradients next to the ends (a height there ~ its speed x t)
    zero_rows = sample_zero(cons.drives)[list(ssp)]
    near = 4.0 * s * (1.0 - s)
    psi = jnp.where(jnp.asarray(zero_rows)[None, :], psi / jnp.maximum(near, 1e-300)[:, None],
                    psi)  # fmt: skip
    keep = np.ones((_grid(n_grid).size + s_extra.shape[0], len(ssp)), bool)
    keep[: _grid(n_grid).size] = ~zero_at_ends(_grid(n_grid), cons.drives)[:, list(ssp)]
    on = jnp.concatenate([jnp.ones(_grid(n_grid).size, bool), extra_on])[:, None]
    g_ssp = jnp.where(jnp.asarray(keep) & on, psi, 1.0)
    g_ssp = jnp.where(cons.mask("ssp")[None, :], g_ssp, OFF)
    imp_psi, end_psi = step_constraints(robot, cons, step)
    g_imp = imp_psi[np.asarray(imp, int)] / jnp.asarray(SCALE["impact"][list(imp)])
    g_imp = jnp.where(cons.mask("impact"), g_imp, OFF)
    g_end = end_psi[np.asarray(end, int)] / jnp.asarray(SCALE["end"][list(end)])
    g_end = jnp.where(cons.mask("end"), g_end, OFF)
    g_geo = jnp.stack([h2 / 0.01 - 1.0])  # the hip at least 10 cm above the ankles
    g = jnp.concatenate([g_ssp.ravel(), g_imp, g_end, g_geo])
    return C, g - SOLVE_MARGIN


def _layout(n_grid, n_extra, rows, names) -> _Layout:
    ssp, imp, end = rows
    s = np.concatenate([_grid(n_grid), np.full(n_extra, np.nan)])
    kind = ["ssp"] * (s.size * len(ssp)) + ["impact"] * len(imp) + ["end"] * len(end)
    kind += ["geometry"]
    row = list(np.tile(np.asarray(ssp), s.size)) + list(imp) + list(end) + [0]
    ss = list(np.repeat(s, len(ssp))) + [np.nan] * (len(imp) + len(end) + 1)
    return _Layout(np.asarray(kind), np.asarray(row), np.asarray(ss), names)


_FNS: dict = {}


def _compiled(n_samples, n_grid, n_extra, criterion, names=SSP_NAMES):
    """(values with Jacobians, values, layout, rows) for `criterion` (`jg.CRITERIA`) and
    the per-sample rows `names` (`sample_names`: the SSP rows, then its drives' limits)."""
    joule_on_motor, electrical = criterion_flags(criterion)
    no_regen = criterion == NO_REGEN  # (keys and names as before "supply", these appended:)
    key = (n_samples, n_grid, n_extra, electrical) + ("motor",) * joule_on_motor
    key = key + ("nr",) * no_regen
    if names != SSP_NAMES:  # (a problem with drives: its own programs)
        key = key + (names,)
    if key not in _FNS:
        rows = _rows(len(names))

        def both(robot, act, cons, u, speed, s_extra, extra_on):
            f = lambda x: _values(robot, act, cons, x, speed, s_extra, extra_on, n_samples,
                                  n_grid, rows, electrical, joule_on_motor, no_regen)  # fmt: skip
            primal, tangents = jax.vmap(lambda t: jax.jvp(f, (u,), (t,)), out_axes=(None, 0))(
                jnp.eye(u.shape[0], dtype=u.dtype)
            )
            return primal[0], primal[1], tangents[0], tangents[1].T

        def value(robot, act, cons, u, speed, s_extra, extra_on):
            return _values(robot, act, cons, u, speed, s_extra, extra_on, n_samples, n_grid,
                           rows, electrical, joule_on_motor, no_regen)  # fmt: skip

        tag = "-".join(map(str, key[:4]))  # the closures' inputs besides the code: the key
        tag += "-motor" * joule_on_motor + "-noregen" * no_regen
        if names != SSP_NAMES:  # (the drives' rows, hashed: names hold spaces and brackets)
            tag += "-drives" + hashlib.sha256(repr(names).encode()).hexdigest()[:12]
        _FNS[key] = (one_gait_program(both, name=f"exact_both-{tag}"),
                     one_gait_program(value, name=f"exact_value-{tag}"),
                     _layout(n_grid, n_extra, rows, names), rows)  # fmt: skip
    return _FNS[key]


# `ExactResult.result`: its codes, and their meanings (EXACT_RESULT_MESSAGES[code])
CERTIFIED, NOT_CERTIFIED, NOT_CHECKED, INFEASIBLE = 0, 1, 2, 3
EXACT_RESULT_MESSAGES = (
    "certified: feasible on the 2,001-sample check and a KKT residual <= KKT_TOL",
    "feasible, not certified: the KKT residual is above KKT_TOL",
    "feasible, not certified: the certificate was skipped (certify=False)",
    "infeasible: no point met passes the 2,001-sample check (the start is returned)",
)


class ExactStats(NamedTuple):
    """How an exact solve went.

    n_fun, n_grad: calls of the compiled values and of values with Jacobians; n_outer:
    SLSQP solves (rounds); wall_time [s]; start_criterion [J/m], start_feasible: the
    start's C and 2,001-sample check; solve_criterion [J/m], solve_feasible: C at the
    last solve's point and whether it meets every constraint of the solve's grid (what a
    quick solve, `outer=1`, is judged by); slsqp_success, slsqp_message: the last
    SLSQP solve's (False, "" when none ran); grid_added (N_EXTRA,) normalised times and
    grid_added_on (N_EXTRA,) bool: the points added to the solve's grid (the slots
    used), which the certificate's constraint vector includes.
    """

    n_fun: int
    n_grad: int
    n_outer: int
    wall_time: float
    start_criterion: float
    start_feasible: bool
    solve_criterion: float
    solve_feasible: bool
    slsqp_success: bool
    slsqp_message: str
    grid_added: np.ndarray
    grid_added_on: np.ndarray


class ExactResult(NamedTuple):
    """The exact-constraint solve of one gait, grouped as optimistix's `Solution`.

    =========== ==========================================================
    p           (16,) the gait (the same parametrisation as everywhere)
    u           (16,) its knee coordinates (`jg.to_knee_coordinates`)
    criterion   C [J/m] of the gait
    result      int code, `EXACT_RESULT_MESSAGES[result]` in words: 0 certified,
                1 feasible, not certified, 2 feasible, certificate skipped,
                3 infeasible (the start is returned)
    certificate `Certificate`: feasible, max_violation, kkt_residual, binding
                (name, t/T, multiplier), binding_index, multipliers; of the
                point returned, the start included when no solve improved on it
    stats       `ExactStats`: calls, rounds, wall time, the start's and the last
                solve's C, SLSQP's verdict, the points added to the grid
    =========== ==========================================================

    The problem solved is not kept: `jg.sensitivities` takes it as `solve_exact` did.
    """

    p: np.ndarray
    u: np.ndarray
    criterion: float
    result: int
    certificate: Certificate
    stats: ExactStats

    @property
    def certified(self) -> bool:
        """Feasible on the 2,001-sample check and kkt_residual <= `KKT_TOL`: a KKT point
        of the problem, whose criterion is a local optimum's."""
        return self.certificate.certified


class _Point(NamedTuple):
    """A gait met by the solve: p, u, C [J/m], its check and largest violation."""

    p: np.ndarray
    u: np.ndarray
    criterion: float
    feasible: bool
    violation: float


class _Solve:
    """One problem's compiled functions, the solve's grid (with the points added so far)
    and a one-entry cache, so that SLSQP's value and Jacobian calls at a point share one
    evaluation."""

    def __init__(self, robot, act, cons, speed, n_samples, criterion):
        cons = with_drives(cons, act.drives)  # the drives' limits: rows after the SSP rows
        self.robot, self.act, self.cons = robot, act, cons
        self.args = (robot, act, cons)
        self.speed = speed
        self.n_samples, self.criterion = int(n_samples), criterion
        self.fn, self.fn_value, self.layout, self.rows = _compiled(
            int(n_samples), N_GRID, N_EXTRA, criterion, sample_names(cons.drives)
        )
        self.s_extra = np.full(N_EXTRA, 0.5)
        self.extra_on = np.zeros(N_EXTRA, bool)
        self.n_added = 0
        self.counts = {"f": 0, "grad": 0}
        self.cache: dict = {}
        self.lows = None  # the last check's refined minima (`check`)

    def get(self, x, jac=True):
        """(C, g) at x, with their Jacobians when asked for (one compiled call each;
        SLSQP's line search asks for values only)."""
        k = x.tobytes()
        if k not in self.cache or (jac and len(self.cache[k]) == 2):
            # (numpy arrays in, converted by jit itself: benchmarks/NOTES.md §27)
            args = (*self.args, x, self.speed, self.s_extra, self.extra_on)
            out = self.fn(*args) if jac else self.fn_value(*args)
            self.cache.clear()
            self.cache[k] = tuple(np.asarray(t) for t in out)
            self.counts["grad" if jac else "f"] += 1
        return self.cache[k]

    def check(self, p):
        """(C [J/m], feasible, largest violation) of gait p by `evaluate` and the
        2,001-sample check; the check's refined minima, where each trace comes closest
        (`low_points`), are kept in `lows`."""
        from .._gait.evaluation import evaluate
        from .._gait.feasibility import check_lows

        ev = evaluate(self.robot, self.act, jnp.asarray(p), self.speed, self.n_samples,
                      self.cons, dense=False, criterion=self.criterion)  # fmt: skip
        ok, viol, low, at = check_lows(self.robot, self.cons, jnp.asarray(p), self.speed)
        self.lows = (np.asarray(low), np.asarray(at))
        return float(ev.criterion), bool(ok), float(viol)

    def round(self, u, scale, maxiter):
        """One SLSQP solve from u on the current grid. The working set: the constraints
        within KEEP of their bound at the start (SLSQP's cost grows with their number),
        grown and the solve repeated if one left out ends violated."""
        from scipy.optimize import minimize

        self.cache.clear()
        lo, hi = _bounds()
        ws = self.get(u)[1] < KEEP
        for _ in range(4):
            res = minimize(
                lambda x: self.get(x, False)[0] / scale, u,
                jac=lambda x: self.get(x)[2] / scale, method="SLSQP",
                bounds=list(zip(lo, hi, strict=True)),
                constraints=[{"type": "ineq", "fun": lambda x, w=ws: self.get(x, False)[1][w],
                              "jac": lambda x, w=ws: self.get(x)[3][w]}],
                options={"maxiter": maxiter, "ftol": FTOL},
            )  # fmt: skip
            g_new = self.get(np.asarray(res.x), False)[1]
            if not ((g_new < 0) & ~ws).any():
                break
            ws = ws | (g_new < KEEP)
            u = np.asarray(res.x)
        return res

    def polish(self, u, steps=POLISH_STEPS):
        """Newton steps on the KKT equations of the strongly binding set (the rows and
        bounds whose multiplier is > 0), from SLSQP's point u: SLSQP's quasi-Newton ends
        with a residual that often stalls just above `KKT_TOL`; with the Lagrangian's
        Hessian (central differences of its exact gradient, h = `POLISH_H`) a step or two
        brings it to rounding level. A step is kept only while the residual falls and
        every constraint of the grid stays met to `QUICK_TOL`; the last kept u is returned.
        """
        lo, hi = _bounds()
        self.cache.clear()  # (the grid stays as it is below: the cache may serve)
        for _ in range(steps):
            _, g, dC, dg = self.get(u)
            rel, binding, lam, bidx, _ = kkt_certificate(dC, g, dg, lo, hi, u)
            if rel <= KKT_TOL * 1e-3:
                break
            B = binding[lam > 0]
            free = np.setdiff1d(np.arange(u.size), bidx)
            lam_b = lam[lam > 0]

            def grad_l(x, B=B, lam_b=lam_b):
                _, _, dC_x, dg_x = self.get(x)
                return dC_x - dg_x[B].T @ lam_b

            H = np.zeros((free.size, free.size))
            for k, j in enumerate(free):
                h = POLISH_H * max(1.0, abs(u[j]))
                e = np.zeros_like(u)
                e[j] = h
                H[:, k] = (grad_l(u + e) - grad_l(u - e))[free] / (2 * h)
            H = 0.5 * (H + H.T)
            J = dg[B][:, free]
            r = (dC - dg[B].T @ lam_b)[free]
            K = np.block([[H, -J.T], [J, np.zeros((B.size, B.size))]])
            step = np.linalg.lstsq(K, -np.concatenate([r, g[B]]), rcond=1e-12)[0]
            u_new = u.copy()
            u_new[free] += step[: free.size]
            u_new = np.clip(u_new, lo, hi)
            _, g_n, dC_n, dg_n = self.get(u_new)
            rel_n = kkt_certificate(dC_n, g_n, dg_n, lo, hi, u_new)[0]
            if not (rel_n < rel and g_n.min() >= -QUICK_TOL):
                break
            u = u_new
        return u

    def add_points(self, added) -> bool:
        """Add normalised times to the grid; False when there is nothing (room) to add."""
        if not added.size or self.n_added >= N_EXTRA:
            return False
        added = added[: N_EXTRA - self.n_added]
        self.s_extra[self.n_added : self.n_added + added.size] = added
        self.extra_on[self.n_added : self.n_added + added.size] = True
        self.n_added += added.size
        return True

    def dips(self, p, below=0.0):
        """`dips.dips` of gait p: where its enforced traces dip below `below`."""
        return dips(self.robot, self.cons, p, self.speed, self.rows, below=below)

    def low_points(self, low, at, below=0.5 * SOLVE_MARGIN):
        """`dips.low_points` of a check's refined minima, against this grid's points."""
        known = np.concatenate([_grid(N_GRID), self.s_extra[self.extra_on]])
        return low_points(self.cons, low, at, known, below)

    def s_all(self):
        """The normalised times of the grid's points, the added slots included."""
        return np.concatenate([_grid(N_GRID), self.s_extra])

    def certificate(self, u):
        """(relative KKT residual, binding index, multipliers, `Certificate.binding`) at
        u."""
        self.cache.clear()
        _, g, dC, dg = self.get(u)
        lo, hi = _bounds()
        rel, binding, lam, bidx, blam = kkt_certificate(dC, g, dg, lo, hi, u)
        named = binding_list(self.layout, len(self.rows[0]), self.s_all(), binding, lam,
                             bidx, blam)  # fmt: skip
        return rel, binding, lam, named


def exact_constraints(constraints, *, clearance, mu, step_length, hip_min, hip_max,
                      clearance_power):  # fmt: skip
    """The `Constraints` of an exact solve's problem (`solve_exact`'s arguments); a set
    other than "paper" or "physical", or a bad step length, is refused by name."""
    if constraints not in ("paper", "physical"):
        raise ValueError(f"constraints must be 'paper' or 'physical', got {constraints!r}")
    return constraint_set(constraints, clearance=clearance, mu=mu,
                          step_length=check_step_length(step_length), hip_min=hip_min,
                          hip_max=hip_max, clearance_power=clearance_power)  # fmt: skip


def _better(pt: _Point, best: _Point) -> bool:
    """pt is kept over best: feasible, and no worse beyond rounding (a solve that only
    re-confirms the start's optimum carries the certificate)."""
    return pt.feasible and (not best.feasible or pt.criterion <= best.criterion * (1 + 1e-8))


def _start(sv: _Solve, p0) -> _Point:
    """The start: its check, and its knee coordinates within the solve's bounds."""
    p0 = np.asarray(p0, dtype=float)
    c0, ok0, v0 = sv.check(p0)
    lo, hi = _bounds()
    u = np.clip(np.asarray(_to_u(sv.robot, jnp.asarray(p0), sv.speed)), lo, hi)
    return _Point(p0, u, c0, ok0, v0)


def _rounds(sv: _Solve, start: _Point, outer, maxiter, verbose):
    """Up to `outer` SLSQP solves, each from the last one's point with the points added
    where its traces dip below 0 between the grid's samples, until one ends feasible:
    (the best point met, the last solve's u, its scipy result or None, solves run)."""
    best, u, res, n_outer = start, start.u, None, 0
    for n_outer in range(1, outer + 1):
        res = sv.round(u, max(abs(start.criterion), 1.0),
                       maxiter if n_outer == 1 else maxiter // 3)  # fmt: skip
        u = np.asarray(res.x)
        p = np.asarray(_from_u(sv.robot, jnp.asarray(u), sv.speed))
        pt = _Point(p, u, *sv.check(p))
        if verbose:
            print(f"  solve {n_outer}: C {pt.criterion:.6g} feasible {pt.feasible} violation "
                  f"{pt.violation:.3g} success {res.success} ({res.message}, {res.nit} it) "
                  f"added {sv.n_added}")  # fmt: skip
        if _better(pt, best):
            best = pt
        if pt.feasible or n_outer == outer:  # (points added now would not be solved for)
            break
        added = np.union1d(sv.dips(p), sv.low_points(*sv.lows))
        if not sv.add_points(added):
            break
    return best, u, res, n_outer


def _polished(sv: _Solve, best: _Point, u_last, verbose) -> _Point:
    """`_Solve.polish` from the point kept and from the last solve's (which may have been
    left for a hair of violation or of C that the polish removes): the better kept."""
    for u_c in [best.u] + ([u_last] if u_last is not best.u else []):
        u_pol = sv.polish(u_c)
        if u_pol is u_c:
            continue
        p_pol = np.asarray(_from_u(sv.robot, jnp.asarray(u_pol), sv.speed))
        pt = _Point(p_pol, u_pol, *sv.check(p_pol))
        if verbose:
            print(f"  polish: C {pt.criterion:.6g} feasible {pt.feasible} violation "
                  f"{pt.violation:.3g}")  # fmt: skip
        if _better(pt, best):
            best = pt
    return best


def _certify(sv: _Solve, best: _Point) -> Certificate:
    """The certificate of the point returned. A trace touching 0 between the grid's
    points has no row to carry its multiplier (a start that is already an optimum adds
    no points): where the residual is above KKT_TOL, certified again with the lowest
    points of the traces that come within NEAR of 0 on the check grid too (the lower
    residual kept)."""
    from .._gait.feasibility import check_lows

    rel, idx, lam, named = sv.certificate(best.u)
    if rel > KKT_TOL and best.feasible:
        _, _, low, at = check_lows(sv.robot, sv.cons, jnp.asarray(best.p), sv.speed)
        near = np.union1d(sv.dips(best.p, below=NEAR),
                          sv.low_points(np.asarray(low), np.asarray(at), below=NEAR))  # fmt: skip
        near = near[~np.isin(near, sv.s_extra[sv.extra_on])]
        if sv.add_points(near):
            again = sv.certificate(best.u)
            if again[0] < rel:
                rel, idx, lam, named = again
    return Certificate(best.feasible, best.violation, float(rel), named, idx, lam)


def _result_code(cert: Certificate, certify: bool) -> int:
    """`ExactResult.result` (`EXACT_RESULT_MESSAGES`)."""
    if not cert.feasible:
        return INFEASIBLE
    if not certify:
        return NOT_CHECKED
    return CERTIFIED if cert.kkt_residual <= KKT_TOL else NOT_CERTIFIED


def _stats(sv: _Solve, start: _Point, res, n_outer, last, t0) -> ExactStats:
    """`ExactResult.stats`; last: (C, g) at the last solve's point."""
    solve_c, solve_g = last[:2]
    return ExactStats(
        n_fun=sv.counts["f"], n_grad=sv.counts["grad"], n_outer=n_outer,
        wall_time=time.perf_counter() - t0, start_criterion=start.criterion,
        start_feasible=start.feasible, solve_criterion=float(solve_c),
        solve_feasible=bool(np.min(solve_g) >= -SOLVE_MARGIN - QUICK_TOL),
        slsqp_success=bool(res.success) if res is not None else False,
        slsqp_message=str(res.message) if res is not None else "",
        grid_added=sv.s_extra.copy(), grid_added_on=sv.extra_on.copy(),
    )  # fmt: skip


def solve_exact(
    robot,
    actuators,
    p0,
    speed,
    constraints: str = "physical",
    n_samples: int = DEFAULT_SAMPLES,
    *,
    maxiter: int = 300,
    outer: int = OUTER,
    criterion: str = "C",
    clearance: float = 0.02,
    mu: float = 0.8,
    polish: bool = True,
    certify: bool = True,
    verbose: bool = False,
    step_length: float = 0.0,
    hip_min: float = 0.0,
    hip_max: float = 0.0,
    clearance_power: float = CLEARANCE_POWER,
) -> ExactResult:
    """Minimise the criterion (`criterion`, named as in `jg.CRITERIA`: the study's C by
    default) subject to the exact constraints of the set, from p0, and certify it.

    The constraints hold at every point of the solve's grid (`N_GRID` uniform samples,
    `END_POINTS`, and the points added where the 2,001-sample check found a trace dipping
    below 0 between them: up to `outer` solves). Returns the best feasible point met — p0
    itself when the solve finds nothing better and p0 is feasible — with its
    `Certificate` (KKT residual, binding constraints and multipliers). `polish`: Newton
    steps on the binding set's KKT equations after the last solve. `certify=False` skips
    the certificate (kkt_residual NaN, nothing binding): for a solve whose point alone is
    wanted, such as the study's quick solves. `step_length` > 0 [m] prescribes L = v T
    (within `STEP_TOL`; p0 need not meet it), `hip_min`, `hip_max` > 0 [m] bound the
    hip's height (0: no bound), `clearance` [m] and `clearance_power` shape the
    "physical" set's envelope (`jg.constraint_set`)."""
    cons = exact_constraints(constraints, clearance=clearance, mu=mu, step_length=step_length,
                             hip_min=hip_min, hip_max=hip_max,
                             clearance_power=clearance_power)  # fmt: skip
    t0 = time.perf_counter()
    criterion_flags(criterion)  # a ValueError naming a criterion that is not one
    sv = _Solve(robot, actuators, cons, float(speed), n_samples, criterion)
    start = _start(sv, p0)
    best, u_last, res, n_outer = _rounds(sv, start, outer, maxiter, verbose)
    last = sv.get(u_last, False)  # (C, g) of the last solve's point, before the polish
    if polish and res is not None:
        best = _polished(sv, best, u_last, verbose)
    if certify:
        cert = _certify(sv, best)
    else:
        cert = Certificate(best.feasible, best.violation, float("nan"), [], np.zeros(0, int),
                           np.zeros(0))  # fmt: skip
    return ExactResult(best.p, best.u, best.criterion, _result_code(cert, certify), cert,
                       _stats(sv, start, res, n_outer, last, t0))  # fmt: skip
