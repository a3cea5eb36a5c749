"""The exact-constraint local solve of one gait, and its KKT certificate (docs/model.md 7).

The study's simplex search sees the constraints only through exponential penalties, and
stops on their kinks. Here the criterion C itself is minimised subject to every
constraint of the set, imposed exactly (no margin) on a check grid — uniform samples,
`END_POINTS` near both ends, and points added where a trace dips between samples — with
the impact and end conditions, by SLSQP (scipy) fed with exact JAX derivatives.

Coordinates. In p, the start posture comes from the hip position by the legs' inverse
geometry, whose knee angle has an infinite derivative at full extension (d phi / d|leg|
~ 1 / sqrt(d_max - |leg|)), and optima press the support leg straight there. The solve
therefore works in *knee coordinates* u: p with (xH0, zH0) replaced by the two knee
angles (phi_sup, phi_sw) >= 0 at t = 0. Each leg's hip-to-ankle length is a smooth
function of its knee angle (`_leg_terms`), the hip is where the two circles around the
ankles meet, and a straight knee becomes the plain bound phi = 0. The two are the same
gait: `to_knee_coordinates` and `from_knee_coordinates` map one to the other.

Certificate. At the solution u*, the active set A holds the constraints within
`ACTIVE_TOL` (in their scaled units) and the bounds met; the multipliers lambda >= 0
solve min || grad C - J_A^T lambda || (non-negative least squares), and the KKT residual
is that norm over || grad C ||. Sensitivities of the optimum to a parameter theta follow
from the envelope theorem, dC*/dtheta = d/dtheta [C - lambda^T g] at fixed u*
(`jaxgait._solvers.sensitivity`).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._gait.constraints import (
    CLEARANCE_POWER,
    END_ROWS,
    END_ZERO,
    IMPACT_ROWS,
    SCALE,
    SSP_ROWS,
    check_step_length,
    constraint_set,
)
from .._gait.evaluation import END_POINTS, _grid_traces
from .._gait.step import (
    PARAM_LOWER,
    PARAM_UPPER,
    joint_total_variation,
    lobatto_nodes,
    start_posture,
    step_from_posture,
)
from .._gait.terms import DEFAULT_SAMPLES, T_MIN, sample_terms, step_constraints
from .._model.dynamics import joint_matrix
from .._model.kinematics import _leg_terms, knee_weights
from .._runtime.jit import one_gait_jit, one_gait_program

N_GRID = 257  # uniform samples of the SSP traces (plus END_POINTS and the added points)
N_EXTRA = 48  # slots for points added where a trace dips between samples
# solves at most, each with the points added where the last one's traces dip between its
# samples: a foot that follows the clearance envelope along an arc dips again beside each
# point added, and a wide envelope (h = 4 cm, p = 1.5, CK, 1 m/s) needed 8 to be feasible
# on any grid
OUTER = 12
SOLVE_MARGIN = 1e-6  # scaled: the solve asks g >= this, so dips between its points stay >= 0
KEEP = 3.0  # scaled: the constraints below this at a solve's start are passed to SLSQP
ACTIVE_TOL = 1e-6  # a scaled constraint within this of the margin is active
FTOL = 1e-12  # SLSQP's tolerance on the (scaled) criterion
NEAR = 1e-3  # scaled: a trace this close to 0 on the check grid may touch it between samples
QUICK_TOL = 1e-6  # scaled: a solve meets its grid's constraints to this (solve_feasible)
KKT_TOL = 1e-6  # a gait is certified when its relative KKT residual is at most this
POLISH_STEPS = 4  # Newton steps on the active set's KKT equations after SLSQP (polish)
POLISH_H = 1e-5  # relative step of the Hessian's central differences in the polish
PHI_MAX = 2.5  # rad: the knee angles' upper bound in the solve
T_MAX = 3.0  # s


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


def _rows():
    """The rows of the constraint vector: every SSP, impact and end row (those a set does
    not enforce are a constant `OFF`, so both sets share one compiled program)."""
    return tuple(range(len(SSP_ROWS))), tuple(range(len(IMPACT_ROWS))), tuple(range(len(END_ROWS)))


OFF = 10.0  # the value of a row the set does not enforce (above KEEP: never in SLSQP's set)


class _Layout(NamedTuple):
    """Where each entry of the constraint vector comes from: kind ("ssp", "impact",
    "end", "reach"), the row's index in its table, and the normalised time (NaN for
    once-per-step rows)."""

    kind: np.ndarray
    row: np.ndarray
    s: np.ndarray


def _grid(n_grid):
    return np.concatenate([np.linspace(0.0, 1.0, n_grid), END_POINTS])


def _values(robot, act, cons, u, speed, s_extra, extra_on, n_samples, n_grid, rows, electrical):
    """(C [J/m], g (m,) scaled constraint values, >= 0 when satisfied)."""
    ssp, imp, end = rows
    T = u[15]
    L = speed * T
    q0, _, h2 = posture_from_knees(robot, u[0], u[1], L)
    p = jnp.concatenate([jnp.zeros(2, u.dtype), u[2:]])
    step = step_from_posture(robot, q0, p, speed)
    _, w_nodes = lobatto_nodes(n_samples)
    w = jnp.asarray(w_nodes)
    _, (joule_i, viscous_i, _) = sample_terms(step.a, step.b, 1.0 / T, robot, act, cons,
                                              n_samples, False)  # fmt: skip
    S7 = joint_matrix()[:, :7]
    C = (T * jnp.sum(w * (joule_i + viscous_i))
         + jnp.sum(act.coulomb * joint_total_variation(step, S7))) / L  # fmt: skip
    if electrical:
        C = C + step.impact_loss / L
    s = jnp.concatenate([jnp.asarray(_grid(n_grid)), s_extra])
    psi = _grid_traces(robot, cons, step, s)[:, np.asarray(ssp)]
    psi = psi / jnp.asarray(SCALE["ssp"][list(ssp)])
    # rows identically 0 at the ends (heights) are divided by 4 s (1 - s): the same sign,
    # but O(1) values and gradients next to the ends (a height there ~ its speed x t)
    zero_rows = END_ZERO[list(ssp)]
    near = 4.0 * s * (1.0 - s)
    psi = jnp.where(jnp.asarray(zero_rows)[None, :], psi / jnp.maximum(near, 1e-300)[:, None],
                    psi)  # fmt: skip
    keep = np.ones((_grid(n_grid).size + s_extra.shape[0], len(ssp)), bool)
    keep[0, zero_rows] = keep[n_grid - 1, zero_rows] = False  # identically 0 at s = 0, 1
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


def _layout(n_grid, n_extra, rows) -> _Layout:
    ssp, imp, end = rows
    s = np.concatenate([_grid(n_grid), np.full(n_extra, np.nan)])
    kind = ["ssp"] * (s.size * len(ssp)) + ["impact"] * len(imp) + ["end"] * len(end)
    kind += ["geometry"]
    row = list(np.tile(np.asarray(ssp), s.size)) + list(imp) + list(end) + [0]
    ss = list(np.repeat(s, len(ssp))) + [np.nan] * (len(imp) + len(end) + 1)
    return _Layout(np.asarray(kind), np.asarray(row), np.asarray(ss))


_FNS: dict = {}


def _compiled(n_samples, n_grid, n_extra, electrical):
    key = (n_samples, n_grid, n_extra, electrical)
    if key not in _FNS:
        rows = _rows()

        def both(robot, act, cons, u, speed, s_extra, extra_on):
            f = lambda x: _values(robot, act, cons, x, speed, s_extra, extra_on, n_samples,
                                  n_grid, rows, electrical)  # fmt: skip
            primal, tangents = jax.vmap(lambda t: jax.jvp(f, (u,), (t,)), out_axes=(None, 0))(
                jnp.eye(u.shape[0], dtype=u.dtype)
            )
            return primal[0], primal[1], tangents[0], tangents[1].T

        def value(robot, act, cons, u, speed, s_extra, extra_on):
            return _values(robot, act, cons, u, speed, s_extra, extra_on, n_samples, n_grid,
                           rows, electrical)  # fmt: skip

        tag = "-".join(map(str, key))  # the closures' only inputs besides the code: the key
        _FNS[key] = (one_gait_program(both, name=f"exact_both-{tag}"),
                     one_gait_program(value, name=f"exact_value-{tag}"),
                     _layout(n_grid, n_extra, rows), rows)  # fmt: skip
    return _FNS[key]


class ExactResult(NamedTuple):
    """The exact-constraint solve of one gait.

    p (16,): the gait (the same parametrisation as everywhere); u (16,): its knee
    coordinates; criterion C [J/m]; feasible: `check_feasible` (2,001 samples and
    END_POINTS) passes; max_violation: its largest violation (scaled units, 0 when
    feasible); kkt_residual: || grad C - J_A^T lambda || / || grad C || (relative);
    active: the active constraints, each (name, t/T or None, multiplier [J/m per scaled
    unit]), the bounds as ("bound:<name>", None, multiplier); success and message: SLSQP's;
    improved: C below the start's (the start feasible); start_criterion [J/m];
    n_fun, n_grad (value and Jacobian calls), n_outer (solves), wall_time [s];
    active_index: the active entries of the solve's constraint vector (with
    `multipliers`), grid_added / grid_added_on: the points added to its grid; constraints,
    electrical: the problem solved (what `sensitivities` needs to rebuild it);
    solve_criterion, solve_feasible: C at the last solve's point and whether it meets
    every constraint of the solve's grid (what a quick solve, `outer=1`, is judged by).
    the certificate (kkt_residual, active, multipliers) is of the point returned, the
    start included when no solve improved on it; mu, clearance, clearance_power: the
    friction coefficient and clearance envelope the physical set used; step_length,
    hip_min, hip_max: the gait's prescribed step length and hip-height bounds (0: free).
    """

    p: np.ndarray
    u: np.ndarray
    criterion: float
    feasible: bool
    max_violation: float
    kkt_residual: float
    active: list
    multipliers: np.ndarray
    success: bool
    message: str
    start_criterion: float
    start_feasible: bool
    n_fun: int
    n_grad: int
    n_outer: int
    wall_time: float
    active_index: np.ndarray
    grid_added: np.ndarray
    grid_added_on: np.ndarray
    constraints: str
    electrical: bool
    solve_criterion: float
    solve_feasible: bool
    mu: float
    clearance: float
    step_length: float = 0.0
    hip_min: float = 0.0
    hip_max: float = 0.0
    clearance_power: float = CLEARANCE_POWER

    @property
    def certified(self) -> bool:
        """Feasible on the 2,001-sample check and kkt_residual <= `KKT_TOL`: a KKT point
        of the problem, whose criterion is a local optimum's."""
        return bool(self.feasible and self.kkt_residual <= KKT_TOL)


U_NAMES = (
    ("phi_sup", "phi_sw", "a60")
    + tuple(f"b{i}1" for i in range(1, 7))
    + tuple(f"a{i}2" for i in range(1, 7))
    + ("T",)
)


def _bounds():
    lo = np.full(16, -np.inf)
    hi = np.full(16, np.inf)
    lo[0:2], hi[0:2] = 0.0, PHI_MAX
    lo[2], hi[2] = PARAM_LOWER[2], PARAM_UPPER[2]  # an upright trunk (docs/model.md 7)
    lo[15], hi[15] = T_MIN, T_MAX
    return lo, hi


def kkt_certificate(grad, g, jac, lo, hi, u, tol=None):
    """(residual, active index, lambda, bound index, bound multipliers) at u: lambda >= 0
    by non-negative least squares on the active constraints and bounds."""
    from scipy.optimize import nnls

    act = np.flatnonzero(g <= (ACTIVE_TOL if tol is None else tol))
    at_lo = np.flatnonzero(u - lo <= 1e-9)
    at_hi = np.flatnonzero(hi - u <= 1e-9)
    cols = [jac[act].T]
    eye = np.eye(u.size)
    cols += [eye[:, at_lo], -eye[:, at_hi]]
    A = np.concatenate(cols, axis=1)
    if A.shape[1] == 0:
        lam, res = np.zeros(0), float(np.linalg.norm(grad))
    else:
        # scale the columns (the rows' units differ): lambda_i = mu_i / |A_i|
        norm = np.maximum(np.linalg.norm(A, axis=0), 1e-300)
        mu, res = nnls(A / norm, grad, maxiter=50 * A.shape[1])
        lam = mu / norm
    rel = res / max(float(np.linalg.norm(grad)), 1e-300)
    nb = act.size
    return rel, act, lam[:nb], np.concatenate([at_lo, at_hi]), lam[nb:]


class _Solve:
    """One problem's compiled functions, the solve's grid (with the points added so far)
    and a one-entry cache, so that SLSQP's value and Jacobian calls at a point share one
    evaluation."""

    def __init__(self, robot, act, cons, speed, n_samples, electrical):
        self.args = (robot, act, cons)
        self.speed = speed
        self.fn, self.fn_value, self.layout, self.rows = _compiled(
            int(n_samples), N_GRID, N_EXTRA, bool(electrical)
        )
        self.s_extra = np.full(N_EXTRA, 0.5)
        self.extra_on = np.zeros(N_EXTRA, bool)
        self.n_added = 0
        self.counts = {"f": 0, "grad": 0}
        self.cache: dict = {}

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
        """Newton steps on the KKT equations of the strongly active set (the rows and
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
            rel, act, lam, bidx, _ = kkt_certificate(dC, g, dg, lo, hi, u)
            if rel <= KKT_TOL * 1e-3:
                break
            A = act[lam > 0]
            free = np.setdiff1d(np.arange(u.size), bidx)
            lam_a = lam[lam > 0]

            def grad_l(x, A=A, lam_a=lam_a):
                _, _, dC_x, dg_x = self.get(x)
                return dC_x - dg_x[A].T @ lam_a

            H = np.zeros((free.size, free.size))
            for k, j in enumerate(free):
                h = POLISH_H * max(1.0, abs(u[j]))
                e = np.zeros_like(u)
                e[j] = h
                H[:, k] = (grad_l(u + e) - grad_l(u - e))[free] / (2 * h)
            H = 0.5 * (H + H.T)
            J = dg[A][:, free]
            r = (dC - dg[A].T @ lam_a)[free]
            K = np.block([[H, -J.T], [J, np.zeros((A.size, A.size))]])
            step = np.linalg.lstsq(K, -np.concatenate([r, g[A]]), rcond=1e-12)[0]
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

    def certificate(self, u):
        """(relative KKT residual, active index, multipliers, active list, C, g) at u."""
        self.cache.clear()
        C, g, dC, dg = self.get(u)
        lo, hi = _bounds()
        rel, act, lam, bidx, blam = kkt_certificate(dC, g, dg, lo, hi, u)
        s_all = np.concatenate([_grid(N_GRID), self.s_extra])
        names = {"ssp": [r.name for r in SSP_ROWS], "impact": [r.name for r in IMPACT_ROWS],
                 "end": [r.name for r in END_ROWS], "geometry": ["hip_height"]}  # fmt: skip
        k = len(self.rows[0])
        active = []
        for i, m in zip(act, lam, strict=True):
            name = names[str(self.layout.kind[i])][int(self.layout.row[i])]
            active.append((name, float(s_all[i // k]) if i < s_all.size * k else None, float(m)))
        active += [(f"bound:{U_NAMES[j]}", None, float(m)) for j, m in zip(bidx, blam, strict=True)]
        return rel, act, lam, active, float(C), g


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
    electrical: bool = False,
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
    """Minimise C subject to the exact constraints of the set, from p0, and certify it.

    The constraints hold at every point of the solve's grid (`N_GRID` uniform samples,
    `END_POINTS`, and the points added where the 2,001-sample check found a trace dipping
    below 0 between them: up to `outer` solves). Returns the best feasible point met — p0
    itself when the solve finds nothing better and p0 is feasible — with the KKT residual,
    the active constraints and their multipliers at the point returned. `polish`: Newton
    steps on the active set's KKT equations after the last solve (`_Solve.polish`), kept
    when they lower the residual and the gait stays feasible and no worse. `certify=False`
    skips the certificate (kkt_residual NaN, no active constraints): for a solve whose
    point alone is wanted, such as the study's quick solves. `step_length` > 0 [m]
    prescribes the step length L = v T (within `STEP_TOL`); p0 need not meet it.
    `hip_min`, `hip_max` > 0 [m] bound the hip's height (0: no bound), `clearance` [m] and
    `clearance_power` shape the "physical" set's envelope (`jg.constraint_set`).
    """
    from .._gait.evaluation import evaluate
    from .._gait.feasibility import check_lows

    if constraints not in ("paper", "physical"):
        raise ValueError(f"constraints must be 'paper' or 'physical', got {constraints!r}")
    step_length = check_step_length(step_length)
    cons = constraint_set(constraints, clearance=clearance, mu=mu, step_length=step_length,
                          hip_min=hip_min, hip_max=hip_max,
                          clearance_power=clearance_power)  # fmt: skip
    speed = float(speed)
    t0 = time.perf_counter()
    sv = _Solve(robot, actuators, cons, speed, n_samples, electrical)

    lows = {}  # the last check's refined minima: where a trace comes closest (`_low_points`)

    def crit(p):
        ev = evaluate(robot, actuators, jnp.asarray(p), speed, n_samples, cons, dense=False,
                      electrical=electrical)  # fmt: skip
        ok, viol, low, at = check_lows(robot, cons, jnp.asarray(p), speed)
        lows["last"] = (np.asarray(low), np.asarray(at))
        return float(ev.criterion), bool(ok), float(viol)

    p0 = np.asarray(p0, dtype=float)
    c0, ok0, v0 = crit(p0)
    lo, hi = _bounds()
    u = np.clip(np.asarray(_to_u(robot, jnp.asarray(p0), speed)), lo, hi)
    best = (p0, u, c0, ok0, v0)
    res, n_outer = None, 0
    for n_outer in range(1, outer + 1):
        res = sv.round(u, max(abs(c0), 1.0), maxiter if n_outer == 1 else maxiter // 3)
        u = np.asarray(res.x)
        p = np.asarray(_from_u(robot, jnp.asarray(u), speed))
        c, ok, v = crit(p)
        if verbose:
            print(f"  solve {n_outer}: C {c:.6g} feasible {ok} violation {v:.3g} success "
                  f"{res.success} ({res.message}, {res.nit} it) added {sv.n_added}")  # fmt: skip
        # the solve's point is kept when no worse than the start beyond rounding: it
        # carries the certificate
        if ok and (not best[3] or c <= best[2] * (1 + 1e-8)):
            best = (p, u, c, ok, v)
        if ok or n_outer == outer:  # (points added now would not be solved for)
            break
        added = np.union1d(
            _dips(robot, cons, p, speed, sv.rows), _low_points(cons, *lows["last"], sv)
        )
        if not sv.add_points(added):
            break
    solve_c, solve_g = sv.get(u, False)[:2]
    # polished from the point kept and from the last solve's (which may have been left
    # for a hair of violation or of C that the polish removes)
    starts = [best[1]] + ([u] if u is not best[1] else []) if polish and res is not None else []
    for u_c in starts:
        u_pol = sv.polish(u_c)
        if u_pol is u_c:
            continue
        p_pol = np.asarray(_from_u(robot, jnp.asarray(u_pol), speed))
        c, ok, v = crit(p_pol)
        if verbose:
            print(f"  polish: C {c:.6g} feasible {ok} violation {v:.3g}")
        if ok and (not best[3] or c <= best[2] * (1 + 1e-8)):
            best = (p_pol, u_pol, c, ok, v)
    p, u_b, c, ok, v = best
    rel, act, lam, active = np.nan, np.zeros(0, int), np.zeros(0), []
    if certify:
        rel, act, lam, active, _, _ = sv.certificate(u_b)  # of the point returned
    if certify and rel > KKT_TOL and ok:
        # a trace touching 0 between the grid's points has no row to carry its multiplier
        # (a start that is already an optimum adds no points): certified again with the
        # lowest points of the traces that come within NEAR of 0 on the grid too
        _, _, low, at = check_lows(robot, cons, jnp.asarray(p), speed)  # (of the point kept)
        near = np.union1d(
            _dips(robot, cons, p, speed, sv.rows, below=NEAR),
            _low_points(cons, np.asarray(low), np.asarray(at), sv, below=NEAR),
        )
        near = near[~np.isin(near, sv.s_extra[sv.extra_on])]
        if sv.add_points(near):
            again = sv.certificate(u_b)
            if again[0] < rel:
                rel, act, lam, active = again[:4]
    return ExactResult(
        p=p, u=u_b, criterion=c, feasible=ok, max_violation=v, kkt_residual=float(rel),
        active=active, multipliers=lam,
        success=bool(res.success) if res is not None else False,
        message=str(res.message) if res is not None else "",
        start_criterion=c0, start_feasible=ok0, n_fun=sv.counts["f"],
        n_grad=sv.counts["grad"], n_outer=n_outer, wall_time=time.perf_counter() - t0,
        active_index=act, grid_added=sv.s_extra.copy(), grid_added_on=sv.extra_on.copy(),
        constraints=constraints, electrical=bool(electrical), solve_criterion=float(solve_c),
        solve_feasible=bool(np.min(solve_g) >= -SOLVE_MARGIN - QUICK_TOL), mu=float(mu),
        clearance=float(clearance), step_length=step_length, hip_min=float(hip_min),
        hip_max=float(hip_max), clearance_power=float(clearance_power),
    )  # fmt: skip


def _low_points(cons, low, at, sv, below=0.5 * SOLVE_MARGIN):
    """Normalised times of the enforced SSP rows' refined minima (`check_lows`: low [SI]
    at s) that come within `below` of 0 (scaled, the rows identically 0 at the ends
    divided by 4 s (1 - s) as in the solve) and are not points of the solve's grid yet: a
    trace that dips between the grid's points below the solve's margin gets a point at
    its lowest, so that the next solve holds it there."""
    near = 4.0 * at * (1.0 - at)
    g = low / SCALE["ssp"]
    g = np.where(END_ZERO, g / np.maximum(near, 1e-300), g)
    pick = np.asarray(cons.mask("ssp")) & (g < below) & (near > 0)
    s = np.unique(at[pick])
    known = np.concatenate([_grid(N_GRID), sv.s_extra[sv.extra_on]])
    return s[[np.min(np.abs(known - x)) > 1e-12 for x in s]] if s.size else s


def _dips(robot, cons, p, speed, rows, n_check=2001, below=0.0):
    """Normalised times where an enforced SSP trace dips below `below` (scaled units; 0:
    a violation) between the solve's samples: each run of such values on the check grid
    gives its lowest point, located again on a fine local grid."""
    s = np.linspace(0.0, 1.0, n_check)
    psi = np.asarray(_traces_at(robot, cons, jnp.asarray(p), speed, jnp.asarray(s)))
    psi = psi[:, list(rows[0])] / SCALE["ssp"][list(rows[0])]  # scaled units
    psi[:, ~np.asarray(cons.mask("ssp"))[list(rows[0])]] = 1.0  # rows the set leaves off
    zero_rows = END_ZERO[list(rows[0])]
    psi[0, zero_rows] = psi[-1, zero_rows] = 1.0
    h = s[1] - s[0]
    found = []  # (row, s of the run's lowest check point)
    for k in range(psi.shape[1]):
        idx = np.flatnonzero(psi[:, k] < below)
        for r in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []:
            found.append((k, s[int(r[np.argmin(psi[r, k])])]))
    if not found:
        return np.zeros(0)
    found = found[:_MAX_DIPS]
    # each lowest point located again on a fine grid over its two neighbouring intervals
    fine = np.linspace(-h, h, 201)
    centre = np.full(_MAX_DIPS, 0.5)
    centre[: len(found)] = [c for _, c in found]
    local = np.clip(centre[:, None] + fine, 1e-9, 1 - 1e-9)
    vals = np.asarray(_traces_at(robot, cons, jnp.asarray(p), speed, jnp.asarray(local.ravel())))
    vals = vals[:, list(rows[0])].reshape(_MAX_DIPS, fine.size, -1)
    out = [local[j, np.argmin(vals[j, :, k])] for j, (k, _) in enumerate(found)]
    return np.unique(np.asarray(out, float))


_MAX_DIPS = 16


def _traces_at(robot, cons, p, speed, s):
    """The SSP traces (len(s), 11) of gait p at normalised times s."""
    from .._gait.terms import prepare

    step, _, _ = prepare(robot, p, speed)
    return _grid_traces(robot, cons, step, s)


_traces_at = one_gait_program(_traces_at, name="traces_at")
