"""Feasibility of one step (docs/model.md §7, 7b): the check grid, the running minimum of
the SSP constraints over it (a loop over the grid's points, one fused kernel per point),
the judging rule shared by `evaluate` and `check_feasible`, and `check_feasible`.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._model.ssp_kernel import sample_table
from .._runtime.fusion import materialize
from .._runtime.jit import array_jit, one_gait_or_batch, one_gait_program
from .constraints import (
    FEAS_TOL,
    N_SSP,
    SSP_ROWS,
    SSP_SCALE,
    constraint_set,
    drive_rows,
    enforced,
    sample_zero,
    violation,
    with_drives,
)
from .sample_sums import reference_derivative
from .search_objective import _coefficient_rows, _sample_state
from .step import lobatto_nodes, sample, sample_coefficients
from .terms import DEFAULT_SAMPLES, T_MIN, check_inputs, gait_penalties, point_terms, prepare
from .terms import traces as sample_traces

# The check grid's points refined towards both ends of the step: t/T = 10^-k, 1 - 10^-k.
END_POINTS = np.array([10.0**-k for k in range(2, 7)] + [1.0 - 10.0**-k for k in range(2, 7)])
REACH_SCALE = 0.002  # m: the unit of an out-of-reach hip in `max_violation`
ANGLE_SCALE = 0.1  # rad: the unit of an angle beyond the exact sin/cos range


def dense_size(n_samples: int) -> int:
    """Points of `evaluate`'s uniform check grid: 8x denser than the samples."""
    return 8 * (n_samples - 1) + 1


def grid_points(segment) -> np.ndarray:
    """The normalised times s = t/T of one segment of a check grid: ("uniform", n) (n
    points, 0 and 1 included), ("nodes", n) (the n quadrature nodes) or ("ends",)
    (`END_POINTS`)."""
    if segment[0] == "uniform":
        return np.linspace(0.0, 1.0, segment[1])
    if segment[0] == "nodes":
        return lobatto_nodes(segment[1])[0]
    return END_POINTS


@functools.partial(jax.custom_jvp, nondiff_argnums=(5,))
def grid_min(a, b, inv_T, robot, cons, grid):
    """Each SSP constraint's minimum [SI] over each segment of `grid` (a tuple of
    `grid_points` segments): (len(grid), N_SSP + the drives' rows), from the spline
    coefficients a, b (7, 4) and 1/T. One loop over all the segments' points, nothing
    stored per point."""
    first, second = _coefficient_rows(a), _coefficient_rows(b)
    table, G = sample_table(robot)
    parts = [grid_points(g) for g in grid]
    pts = jnp.asarray(np.concatenate(parts))
    ends = np.cumsum([len(x) for x in parts])

    def body(i, lows):
        s = pts[i]
        q, dq, ddq, _, _ = _sample_state(first, second, inv_T, s)
        psi, _, _ = point_terms(robot, cons, table, G, q, dq, ddq, s, materialize)
        psi = [materialize(x) for x in psi]
        out, lo = [], 0
        for low, hi in zip(lows, ends, strict=True):
            inside = (i >= lo) & (i < hi)
            out.append([jnp.where(inside, jnp.minimum(m, x), m)
                        for m, x in zip(low, psi, strict=True)])  # fmt: skip
            lo = int(hi)
        return out

    n_rows = N_SSP + len(drive_rows(cons.drives))
    start = [[jnp.full_like(inv_T, jnp.inf)] * n_rows for _ in grid]
    lows = jax.lax.fori_loop(0, len(pts), body, start)
    return jnp.stack([jnp.stack(low) for low in lows])


def reference_grid_min(a, b, inv_T, robot, cons, grid):
    """`grid_min` with the points vectorised: its derivative. All the segments' points in
    one vectorised call (one trace of the point's dynamics, not one per segment)."""
    parts = [grid_points(g) for g in grid]
    s = jnp.asarray(np.concatenate(parts))
    q, dq, ddq = sample_coefficients(a, b, inv_T, s)
    psi, _ = sample_traces(robot, cons, *sample_table(robot), q, dq, ddq, s)
    ends = np.cumsum([0] + [len(x) for x in parts])
    pairs = zip(ends[:-1], ends[1:], strict=True)
    return jnp.stack([jnp.min(psi[lo:hi], axis=0) for lo, hi in pairs])


def _grid_min_jvp(grid, primals, tangents):
    return reference_derivative(grid_min, reference_grid_min, primals, tangents, (grid,))


grid_min.defjvp(_grid_min_jvp, symbolic_zeros=True)


def grid_traces(robot, cons, step, s):
    """The SSP traces (len(s), N_SSP + the drives' rows) [SI] at normalised times s
    (vectorised)."""
    q, dq, ddq = sample(step, s)
    psi, _ = sample_traces(robot, cons, *sample_table(robot), q, dq, ddq, s)
    return psi


# Each row's minimum is refined around its lowest local minima on the grid (`grid_lows`):
# the REFINE_LOCAL lowest local minima of each row (in s order, the ends included) are the
# candidates, the REFINE_CANDIDATES lowest of those that still hold (scaled, enforced rows;
# a minimum already violated has decided the verdict: those rank after, deepest first,
# and where none are refined their violation is the grid's) are searched
# again on REFINE_POINTS points over +-the grid's widest gap, then REFINE_LEVELS - 1 times
# more over +-the last spacing: a minimum between the grid's points is found to (widest
# gap) x (2 / (REFINE_POINTS - 1))^REFINE_LEVELS in s (2e-6 on check_feasible's 2,001
# points), so that a verdict holds on any grid, not only on the one sampled.
REFINE_LOCAL = 3
REFINE_CANDIDATES = 16
REFINE_POINTS = 17
REFINE_LEVELS = 4


class _Lows(NamedTuple):
    """The carry of `grid_lows`'s loop. The coarse phase walks the grid's points in s
    order and keeps, per row, the last two points' values and the REFINE_LOCAL lowest
    local minima; the refinement keeps, per candidate, the lowest value found so far."""

    psi1: Array  # (N_SSP,) psi at point i-1 [SI]
    nrm1: Array  # (N_SSP,) the same, normalised (END_ZERO rows over 4 s (1 - s))
    nrm2: Array  # (N_SSP,) normalised psi at point i-2
    s1: Array  # s of point i-1
    min_nrm: Array  # (N_SSP, REFINE_LOCAL) each row's kept local minima, normalised
    min_raw: Array  # (N_SSP, REFINE_LOCAL) the same [SI]
    min_s: Array  # (N_SSP, REFINE_LOCAL) where they lie
    cand_row: Array  # (K,) int: each candidate's row
    cand_mid: Array  # (K,) the centre of its points on the current level
    cand_low: Array  # (K,) the lowest value found [SI]
    cand_at: Array  # (K,) where it lies


class _LowsGrid(NamedTuple):
    """What every pass of `grid_lows`'s loop reads: the gait (spline coefficient rows,
    1/T, robot, constraint set, its sample table), the coarse points and the
    refinement's offsets (levels, REFINE_POINTS) around each candidate."""

    first: Any
    second: Any
    inv_T: Array
    robot: Any
    cons: Any
    table: Any
    G: Any
    pts: Array
    offsets: Array
    n_coarse: int
    first_fine: int  # the refinement's first pass: after the closing point
    per_level: int
    scale: Array
    on: Array
    rows: Array
    ends: Array


def grid_lows(a, b, inv_T, robot, cons, grid):
    """Each SSP row's minimum [SI] over [0, 1] and where it lies (s), from the points of
    `grid` (a tuple of `grid_points` segments) refined around the lowest local minima
    (the REFINE_* constants above): (low (n,), at (n,); n = N_SSP + the drives' rows,
    `Constraints.drives`). From the spline
    coefficients a, b (7, 4) and 1/T; one loop over the grid's points in s order (and one
    past the last, to close the last run) and the refinement's, nothing stored per point."""
    first, second = _coefficient_rows(a), _coefficient_rows(b)
    table, G = sample_table(robot)
    coarse = np.unique(np.clip(np.concatenate([grid_points(g) for g in grid]), 0.0, 1.0))
    n_c, kept, K, m = len(coarse), REFINE_LOCAL, REFINE_CANDIDATES, REFINE_POINTS
    pts = jnp.asarray(coarse)
    gap = float(np.max(np.diff(coarse))) if n_c > 1 else 1.0
    half = gap * (2.0 / (m - 1)) ** np.arange(REFINE_LEVELS)
    offsets = jnp.asarray(half[:, None] * np.linspace(-1.0, 1.0, m)[None, :])  # (levels, m)
    per_level, f0 = K * m, n_c + 1  # the refinement starts after the closing point
    n_rows = N_SSP + len(drive_rows(cons.drives))  # the drives' rows after the SSP rows
    scale, on, rows = jnp.asarray(cons.scale("ssp")), cons.mask("ssp"), jnp.arange(n_rows)
    dt = inv_T.dtype
    big = jnp.full(n_rows, jnp.inf, dt)
    ends = jnp.asarray(sample_zero(cons.drives))
    start = _Lows(
        psi1=big,
        nrm1=big,
        nrm2=big,
        s1=jnp.zeros(n_rows, dt),
        min_nrm=jnp.full((n_rows, kept), jnp.inf, dt),
        min_raw=jnp.full((n_rows, kept), jnp.inf, dt),
        min_s=jnp.zeros((n_rows, kept), dt),
        cand_row=jnp.zeros(K, int),
        cand_mid=jnp.zeros(K, dt),
        cand_low=jnp.full(K, jnp.inf, dt),
        cand_at=jnp.zeros(K, dt),
    )
    x = _LowsGrid(first, second, inv_T, robot, cons, table, G, pts, offsets, n_c, f0,
                  per_level, scale, on, rows, ends)  # fmt: skip
    n = f0 + REFINE_LEVELS * per_level
    out = jax.lax.fori_loop(0, n, functools.partial(_lows_pass, x=x), start)
    w = jnp.argmin(out.min_raw, axis=1)
    low_r, at_r = out.min_raw[rows, w], out.min_s[rows, w]
    for c in range(K):  # (each candidate refines its own row: keep the lower)
        here = (rows == out.cand_row[c]) & (out.cand_low[c] < low_r)
        low_r = jnp.where(here, out.cand_low[c], low_r)
        at_r = jnp.where(here, out.cand_at[c], at_r)
    return low_r, at_r


def _lows_pass(i, c: _Lows, x: _LowsGrid) -> _Lows:
    """Pass i of `grid_lows`'s loop: coarse point i (i < n_coarse), the closing point
    (i = n_coarse), or a refinement point (level, candidate, offset) after it."""
    m = REFINE_POINTS
    j = jnp.maximum(i - x.first_fine, 0)
    level, k = j // x.per_level, j % x.per_level
    cand, o = k // m, k % m
    fine = i >= x.first_fine
    # the candidates, at the first refinement point; each later level starts from the
    # last one's best
    choose = lambda _: _choose_candidates(c, x.scale, x.on)
    c_row, c_low, c_at = jax.lax.cond(
        i == x.first_fine, choose, lambda _: (c.cand_row, c.cand_low, c.cand_at), None
    )
    c_mid = jnp.where(fine & (k == 0), c_at, c.cand_mid)
    s = jnp.where(fine, jnp.clip(c_mid[cand] + x.offsets[level, o], 0.0, 1.0),
                  x.pts[jnp.minimum(i, x.n_coarse - 1)])  # fmt: skip
    psi, nrm = _pass_values(x, s, i)
    coarse = _keep_local_minimum(c, x, i, psi, nrm, s, fine)
    # the refinement: candidate `cand`'s own row
    v = psi[c_row[cand]]
    better = fine & (jnp.arange(REFINE_CANDIDATES) == cand) & (v < c_low)
    c_low, c_at = jnp.where(better, v, c_low), jnp.where(better, s, c_at)
    return coarse._replace(cand_row=c_row, cand_mid=c_mid, cand_low=c_low, cand_at=c_at)


def _choose_candidates(c: _Lows, scale, on):
    """The K lowest kept local minima that still hold (scaled, enforced rows; one already
    below FEAS_TOL has decided the verdict, and ranks after them): (row, value, s)."""
    v = c.min_nrm / scale[:, None]
    held = jnp.where(c.min_raw >= FEAS_TOL, v, 1e30 + 1.0 / (1.0 + jnp.abs(v)))
    idx = jnp.argsort(jnp.where(on[:, None], held, jnp.inf).ravel())[:REFINE_CANDIDATES]
    return idx // REFINE_LOCAL, c.min_raw.ravel()[idx], c.min_s.ravel()[idx]


def _pass_values(x: _LowsGrid, s, i):
    """The SSP rows at s (N_SSP,) [SI], and normalised as the local minima compare them;
    +inf at the closing pass (i = n_coarse)."""
    q, dq, ddq, _, _ = _sample_state(x.first, x.second, x.inv_T, s)
    psi, _, _ = point_terms(x.robot, x.cons, x.table, x.G, q, dq, ddq, s, materialize)
    psi = jnp.stack([materialize(v) for v in psi])
    # rows identically 0 at the ends (foot heights) are compared divided by 4 s (1 - s)
    # (as the exact solve does): their values next to the ends, ~ speed x t, would
    # otherwise outrank a mid-step touch; at s = 0 and 1 they are left out
    near = 4.0 * s * (1.0 - s)
    psi = jnp.where(x.ends & (near <= 0.0), jnp.inf, psi)
    psi = jnp.where(i == x.n_coarse, jnp.inf, psi)  # the closing point: past the last
    nrm = jnp.where(x.ends, psi / jnp.maximum(near, 1e-300), psi)
    return psi, nrm


def _keep_local_minimum(c: _Lows, x: _LowsGrid, i, psi, nrm, s, fine) -> _Lows:
    """The coarse phase: point i-1 is a local minimum of a row when no higher than its
    neighbours; it replaces the highest of the row's kept minima when lower. Then the
    last two points move on by one (in the coarse phase only)."""
    is_min = (i >= 1) & (i <= x.n_coarse) & (c.nrm1 <= c.nrm2) & (c.nrm1 <= nrm)
    worst = jnp.argmax(c.min_nrm, axis=1)
    put = (is_min & (c.nrm1 < c.min_nrm[x.rows, worst]))[:, None] & (
        jnp.arange(REFINE_LOCAL)[None, :] == worst[:, None]
    )
    min_nrm = jnp.where(put, c.nrm1[:, None], c.min_nrm)
    min_raw = jnp.where(put, c.psi1[:, None], c.min_raw)
    min_s = jnp.where(put, c.s1[:, None], c.min_s)
    keep = lambda new, old: jnp.where(fine, old, new)  # noqa: E731
    return c._replace(
        psi1=keep(psi, c.psi1),
        nrm1=keep(nrm, c.nrm1),
        nrm2=keep(c.nrm1, c.nrm2),
        s1=keep(s, c.s1),
        min_nrm=min_nrm,
        min_raw=min_raw,
        min_s=min_s,
    )


def ssp_violation(cons, psi):
    """The largest violation among the enforced SSP constraints at one point, in each
    row's scale (`violation`; 0 when all hold): psi, the N_SSP values (a list)."""
    worst = 0.0
    for k, row in enumerate(SSP_ROWS):
        v = jnp.where(psi[k] >= FEAS_TOL, 0.0, -psi[k] / SSP_SCALE[k])
        worst = jnp.maximum(worst, enforced(cons, row, v))
    for k, (_, row) in enumerate(drive_rows(cons.drives), start=N_SSP):  # always enforced
        worst = jnp.maximum(worst, jnp.where(psi[k] >= FEAS_TOL, 0.0, -psi[k] / row.scale))
    return worst


def grid_worst(a, b, inv_T, robot, cons, grid):
    """The largest SSP violation (`ssp_violation`) over the points of `grid` alone (a tuple
    of `grid_points` segments; `evaluate`'s verdict on its grid, where `grid_lows` refines
    between the points for `check_feasible`), from the spline coefficients a, b (7, 4)
    and 1/T: equal to `violation` of each row's minimum over the grid, maximised over the
    rows (a violation falls as the value grows). One output, so that XLA's CPU backend
    computes each point's dynamics once (`_runtime/fusion.py`, benchmarks/NOTES.md 22)."""
    first, second = _coefficient_rows(a), _coefficient_rows(b)
    table, G = sample_table(robot)
    pts = jnp.asarray(np.concatenate([grid_points(g) for g in grid]))

    def body(i, worst):
        s = pts[i]
        q, dq, ddq, _, _ = _sample_state(first, second, inv_T, s)
        psi, _, _ = point_terms(robot, cons, table, G, q, dq, ddq, s)
        return jnp.maximum(worst, ssp_violation(cons, psi))

    return jax.lax.fori_loop(0, len(pts), body, jnp.zeros_like(inv_T))


def lows_worst(cons, low):
    """The largest `violation` among the enforced rows' minima `low` (the SSP rows and
    the drives') [SI]."""
    return jnp.max(violation("ssp", low, cons.mask("ssp"), cons.scale("ssp")))


def judge(cons, step, T_raw, p_finite, ang, ssp_worst, imp_psi, end_psi):
    """(feasible, max_violation) from the largest SSP violation over a check grid
    (`grid_worst`), the impact (5,) and end (6,) rows and the gait's own limits:
    reach, period, angle range (docs/model.md §7, 7b)."""
    viol = jnp.concatenate([
        jnp.reshape(ssp_worst, (1,)),
        violation("impact", imp_psi, cons.mask("impact")),
        violation("end", end_psi, cons.mask("end")),
        jnp.stack([step.out_of_reach / REACH_SCALE, jnp.maximum(T_MIN - T_raw, 0.0) / T_MIN,
                   ang / ANGLE_SCALE]),
    ])  # fmt: skip
    ok_gait = (step.out_of_reach == 0) & (T_raw >= T_MIN) & (ang == 0) & p_finite
    feasible = jnp.all(viol == 0) & ok_gait
    worst = jnp.max(viol)
    worst = jnp.where(jnp.isnan(worst) | ~p_finite, jnp.inf, worst)
    return feasible, jnp.where(feasible, 0.0, worst)


def _check_feasible(robot, cons, p, speed, n_uniform):
    """(feasible, max_violation, each SSP row's minimum [SI], where it lies): the check
    and the refined minima it judged (`check_lows`), from one program."""
    step, T_raw, p_finite = prepare(robot, p, speed)
    inv_T = 1.0 / step.period
    low, at = grid_lows(step.a, step.b, inv_T, robot, cons, (("uniform", n_uniform), ("ends",)))
    imp_psi, end_psi, _, ang = gait_penalties(robot, cons, step, T_raw)
    ok, worst = judge(cons, step, T_raw, p_finite, ang, lows_worst(cons, low), imp_psi, end_psi)
    return ok, worst, low, at


_check_feasible_jit = jax.jit(_check_feasible, static_argnames=("n_uniform",))
_check_feasible_one = one_gait_program(
    _check_feasible, name="check_feasible", static_argnames=("n_uniform",)
)
# inside a caller's jit or grad (not batched): one gait, inlined
_check_feasible_inline = array_jit(_check_feasible, static_argnames=("n_uniform",))


def check_feasible(robot, actuators, p, speed, constraints="physical", n_uniform: int = 2001):
    """(feasible, max_violation) of one gait: `n_uniform` uniform samples of the step (0
    and T included) plus `END_POINTS` (t/T = 10^-k, 1 - 10^-k, k = 2..6), each SSP row's
    minimum refined between them around its lowest local minima (`grid_lows`: found to
    ~1e-7 in t/T, so that the verdict holds on any grid), with the impact and end
    conditions and the reach — the same rules, and the same units of max_violation, as
    `evaluate`'s `feasible` on its 8x grid (which judges its grid's points alone: a gait
    feasible here is feasible there, not always the other way round). Of `actuators`
    only the linear drives' limits enter (`Actuators.drives`: rows after the SSP rows,
    docs/drives.md). One gait; jit- and vmap-able."""
    check_inputs(robot, actuators, p, speed, DEFAULT_SAMPLES)
    if isinstance(n_uniform, bool) or not isinstance(n_uniform, int | np.integer) or n_uniform < 2:
        raise ValueError(f"n_uniform must be an integer >= 2, got {n_uniform!r}")
    cons = with_drives(constraint_set(constraints), actuators.drives)
    fn = one_gait_or_batch(
        _check_feasible_one, _check_feasible_inline, _check_feasible_jit, robot, cons, p, speed
    )
    return fn(robot, cons, p, speed, n_uniform=int(n_uniform))[:2]


def check_lows(robot, cons, p, speed, n_uniform: int = 2001):
    """`check_feasible`'s verdict with what it judged, for one gait (its one-gait
    program): (feasible, max_violation, each SSP row's minimum over the step [SI] — the
    grid's points refined around the lowest local minima, `grid_lows` — and the normalised
    time where it lies)."""
    return _check_feasible_one(robot, constraint_set(cons), p, speed, n_uniform=int(n_uniform))
