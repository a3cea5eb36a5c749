# ruff: noqa: F722  (jaxtyping shape strings such as "B n" are not forward references)
"""Batched Nelder-Mead: B independent simplex searches in one jitted ``lax.while_loop``.

Each of L lanes runs one search as a state machine (its phase says which point it needs
next), so a loop pass evaluates exactly one point per lane in one vmapped call of ``f``; the
B starts form a queue that a lane draws from when its search ends.

The decision logic (reflection / expansion / outside and inside contraction / shrink), the
initial simplex, the stopping tests and their order, and the iteration / evaluation counters
follow ``scipy.optimize.minimize(method="Nelder-Mead")`` (scipy 1.17 ``_minimize_neldermead``).
See ``docs/nelder_mead.md`` for the user guide.
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int, UInt

from .._runtime.checks import args_axes
from .._runtime.checks import check_tol as _check_tol
from .._runtime.trace_cache import trace_cached

__all__ = ["nelder_mead", "NelderMeadResult", "RESULT_MESSAGES", "initial_simplex"]

#: Meaning of ``NelderMeadResult.result``.
RESULT_MESSAGES = (
    "converged (xatol and fatol tests passed)",  # 0
    "maximum number of iterations reached",  # 1
    "maximum number of function evaluations reached",  # 2
    "best function value is not finite",  # 3
)

_UNLIMITED = np.iinfo(np.int32).max
_RANK_SORT_MAX = 64  # simplices with at most this many vertices use the rank sort
_UINT = {2: jnp.uint16, 4: jnp.uint32, 8: jnp.uint64}
_NONZDELT = 0.05  # relative step of the default initial simplex (scipy's value)
_ZDELT = 0.00025  # absolute step used for coordinates that are exactly zero


class NelderMeadResult(eqx.Module):
    """Outcome of :func:`nelder_mead`, one entry per search (leading axis B).

    - ``x``: best vertex, same units as ``x0``. ``f``: its value.
    - ``n_iters``: iteration counter with scipy's convention (``res.nit``): it starts at 1,
      so it is 1 + the number of completed iterations.
    - ``n_evals``: number of evaluations of ``f`` for this search (``res.nfev``).
    - ``converged``: ``result == 0``.
    - ``result``: 0 converged, 1 ``max_iters`` reached, 2 ``max_evals`` reached,
      3 best value not finite (see ``RESULT_MESSAGES``).
    - ``simplex``, ``simplex_f``: final simplex sorted by value (best first); pass
      ``simplex`` back as ``x0`` to resume.
    - ``history_f``: best value after each iteration (what scipy's ``callback`` sees), NaN
      after the search's last iteration; ``None`` unless ``history > 0``.
    """

    x: Float[Array, "B n"]
    f: Float[Array, " B"]
    n_iters: Int[Array, " B"]
    n_evals: Int[Array, " B"]
    converged: Bool[Array, " B"]
    result: Int[Array, " B"]
    simplex: Float[Array, "B n+1 n"]
    simplex_f: Float[Array, "B n+1"]
    history_f: Float[Array, "B K"] | None


class _Coefficients(NamedTuple):
    """The moves' coefficients (scipy's rho, chi, psi, sigma)."""

    reflection: float
    expansion: float
    contraction: float
    shrink: float


# Phase of a lane's search: which point the next loop pass evaluates for it.
_INIT = 0  # vertex `vertex` of the initial simplex
_REFLECT = 1  # the reflection of the worst vertex (first point of an iteration)
_EXPAND = 2  # the expansion (the reflection beat the best vertex)
_CONTRACT_OUT = 3  # the outside contraction (reflection between second-worst and worst)
_CONTRACT_IN = 4  # the inside contraction (reflection no better than the worst)
_SHRINK = 5  # vertex `vertex` (1..n) of a shrink towards the best vertex
_IDLE = 6  # no search left for this lane (the queue of starts is empty)


class _Limits(eqx.Module):
    xatol: Float[Array, ""]
    fatol: Float[Array, ""]
    max_iters: Int[Array, ""]
    max_evals: Int[Array, ""]
    zero_bits: UInt[Array, "L n"]  # runtime zeros for _opaque


class _Out(eqx.Module):
    """Per-start results (leading axis B), written when a start's search terminates."""

    simplex: Float[Array, "B n+1 n"]
    simplex_f: Float[Array, "B n+1"]
    n_iters: Int[Array, " B"]
    n_evals: Int[Array, " B"]
    history: Float[Array, "B K"] | None


class _NMState(eqx.Module):
    """L lanes, each running one search (one start) through its own phases, plus the queue.

    Between iterations a lane's simplex is sorted best-first; during ``_INIT`` it holds the
    initial simplex with ``+inf`` for the vertices not yet evaluated, during ``_SHRINK`` the
    vertices ``1 .. vertex-1`` have been moved and evaluated, the others not yet.
    """

    simplex: Float[Array, "L n+1 n"]
    simplex_f: Float[Array, "L n+1"]
    phase: Int[Array, " L"]
    vertex: Int[Array, " L"]  # vertex index in _INIT and _SHRINK
    f_reflect: Float[Array, " L"]  # value of this iteration's reflection point
    n_iters: Int[Array, " L"]
    n_evals: Int[Array, " L"]
    start: Int[Array, " L"]  # index of the start this lane works on; B when idle
    next_start: Int[Array, ""]  # head of the queue of starts
    out: _Out


def _coefficients(n: int, adaptive: bool) -> _Coefficients:
    if adaptive:  # Gao & Han (2012), as scipy
        dim = float(n)
        return _Coefficients(1.0, 1 + 2 / dim, 0.75 - 1 / (2 * dim), 1 - 1 / dim)
    return _Coefficients(1.0, 2.0, 0.5, 0.5)


def _finite(v: Array) -> Array:
    # NOTE: NaN and -inf/+inf all become +inf, i.e. worse than any finite value.
    return jnp.where(jnp.isfinite(v), v, jnp.inf)


def _opaque(x: Array, zero_bits: Array) -> Array:
    """Return ``x`` unchanged, but hidden from the compiler's floating-point rewrites.

    NOTE: XLA:CPU contracts ``a * x + b`` into a fused multiply-add (one rounding instead of
    two) and rewrites ``x / n`` as ``x * (1 / n)``; both change the last bit compared to
    numpy/scipy. OR-ing the bits with a runtime zero forces the product (or divisor) to be
    rounded and materialised, making every simplex operation bit-identical to scipy's.
    """
    bits = jax.lax.bitcast_convert_type(x, zero_bits.dtype)
    return jax.lax.bitcast_convert_type(bits | zero_bits, x.dtype)


def _sort(simplex: Array, fsim: Array) -> tuple[Array, Array]:
    """Stable sort of every simplex by value (ties keep their vertex order)."""
    m = fsim.shape[1]
    if m <= _RANK_SORT_MAX:
        # NOTE: for small simplices a rank computation (O(m^2) compares) is faster on CPU
        # than XLA's sort (benchmarks/NOTES.md). rank_i = #{j: f_j < f_i} + #{j < i:
        # f_j == f_i} is exactly the position a stable sort gives vertex i.
        i = jnp.arange(m)
        before = (fsim[:, None, :] < fsim[:, :, None]) | (
            (fsim[:, None, :] == fsim[:, :, None]) & (i[None, :] < i[:, None])[None]
        )
        rank = jnp.sum(before, axis=2)
        order = jnp.argmax(rank[:, None, :] == i[None, :, None], axis=2)
    else:
        order = jnp.argsort(fsim, axis=1, stable=True)
    sorted_simplex = jnp.take_along_axis(simplex, order[:, :, None], axis=1)
    return sorted_simplex, jnp.take_along_axis(fsim, order, axis=1)


def _stopped(sim, fsim, n_iters, n_evals, lim: _Limits) -> Bool[Array, " L"]:
    """Scipy's tests at the top of its loop: budget exhausted, or simplex small in x and f."""
    x_small = jnp.max(jnp.abs(sim[:, 1:] - sim[:, :1]), axis=(1, 2)) <= lim.xatol
    # NOTE: inf - inf = NaN and NaN <= fatol is False, so an all-inf simplex never converges.
    f_small = jnp.max(jnp.abs(fsim[:, :1] - fsim[:, 1:]), axis=1) <= lim.fatol
    out_of_budget = (n_evals >= lim.max_evals) | (n_iters >= lim.max_iters)
    return out_of_budget | (x_small & f_small)


def _init(starts: Array, lanes: int, history: int) -> _NMState:
    """Lane l takes start l (phase _INIT, vertex 0); the queue holds starts lanes .. B-1."""
    B, n1, _ = starts.shape
    i32 = lambda v, size: jnp.full(size, v, jnp.int32)
    out = _Out(
        simplex=starts,
        simplex_f=jnp.full((B, n1), jnp.inf, starts.dtype),
        n_iters=i32(1, B),
        n_evals=i32(0, B),
        history=None if history == 0 else jnp.full((B, history), jnp.nan, starts.dtype),
    )
    return _NMState(
        simplex=starts[:lanes],
        simplex_f=jnp.full((lanes, n1), jnp.inf, starts.dtype),
        phase=i32(_INIT, lanes),
        vertex=i32(0, lanes),
        f_reflect=jnp.full(lanes, jnp.inf, starts.dtype),
        n_iters=i32(1, lanes),
        n_evals=i32(0, lanes),
        start=jnp.arange(lanes, dtype=jnp.int32),
        next_start=jnp.array(lanes, jnp.int32),
        out=out,
    )


def _step(eval_lanes, c: _Coefficients, state: _NMState, starts: Array, lim: _Limits) -> _NMState:
    """One loop pass: ONE evaluation per lane, at the point its phase asks for, then every
    lane's state machine advances (scipy's decisions); finished lanes take the next start."""
    sim, fsim, phase, k = state.simplex, state.simplex_f, state.phase, state.vertex
    n = sim.shape[2]
    B = starts.shape[0]
    z = lim.zero_bits
    candidates, x_reflect = _move_points(c, sim, k, z)
    point = jnp.take_along_axis(candidates, phase[None, :, None], axis=0)[0]
    # NOTE: the only evaluation of the pass: one vmapped call of f on L points.
    fx = _finite(eval_lanes(_opaque(point, z), jnp.minimum(state.start, B - 1)))
    d = _decide(state, fx, n, lim)
    sim_w, fsim_w = _write_point(sim, fsim, k, n, fx, point, x_reflect, d)
    n_iters = state.n_iters + d.completed.astype(jnp.int32)
    out = state.out
    if out.history is not None:
        out = _record_best(out, state, d.end_iter, fsim_w[:, 0], B)
    check = d.init_end | d.end_iter  # scipy's loop tests run here
    finished = check & _stopped(sim_w, fsim_w, n_iters, d.n_evals, lim)
    new_phase = jnp.where(d.needs_more & d.can_eval,
                          jnp.where(d.refl, d.after_reflect, _SHRINK), phase)  # fmt: skip
    new_phase = jnp.where(check, _REFLECT, new_phase)
    stay = (d.init & ~d.init_end) | (d.shr & (k < n) & d.can_eval)
    new_k = jnp.where(stay, k + 1, jnp.where(d.to_shrink, 1, 0))
    moved = _NMState(
        simplex=sim_w,
        simplex_f=fsim_w,
        phase=new_phase,
        vertex=new_k,
        f_reflect=d.f_reflect,
        n_iters=n_iters,
        n_evals=d.n_evals,
        start=state.start,
        next_start=state.next_start,
        out=out,
    )
    return _store_and_refill(moved, finished, starts)


def _move_points(c: _Coefficients, sim: Array, k: Array, z: Array) -> tuple[Array, Array]:
    """The points a pass may evaluate, per lane, stacked in phase order (7, L, n): vertex
    k (_INIT), the reflection of the worst vertex, the expansion, the outside and the
    inside contraction, vertex k moved towards the best (_SHRINK), vertex k (_IDLE);
    and the reflection (L, n) on its own."""
    n = sim.shape[2]
    # a x + b y with both products rounded, as numpy evaluates it
    lin = lambda a, x, b, y: _opaque(a * x, z) + _opaque(b * y, z)
    # NOTE: sequential sum over vertices, the order numpy's add.reduce(axis=0) uses, so the
    # centroid is bit-identical to scipy's.
    xbar = functools.reduce(jnp.add, [sim[:, j] for j in range(n)])
    xbar = xbar / _opaque(jnp.full_like(xbar, n), z)
    worst = sim[:, -1]
    r, e, h = c.reflection, c.expansion, c.contraction
    xr = lin(1 + r, xbar, -r, worst)
    xe = lin(1 + r * e, xbar, -(r * e), worst)
    xc = lin(1 + h * r, xbar, -(h * r), worst)
    xcc = lin(1 - h, xbar, h, worst)
    vk = jnp.take_along_axis(sim, k[:, None, None], axis=1)[:, 0]  # vertex `vertex`
    # NOTE: shrink towards the best vertex, as scipy: v_k <- v_0 + shrink (v_k - v_0).
    xs = sim[:, 0] + _opaque(c.shrink * (vk - sim[:, 0]), z)
    return jnp.stack([vk, xr, xe, xc, xcc, xs, vk]), xr


class _Decision(NamedTuple):
    """What one pass decides for every lane (L,), from the value fx of its point."""

    init: Array  # the lane was evaluating its initial simplex (phase _INIT)
    refl: Array  # ... the reflection (phase _REFLECT)
    shr: Array  # ... a shrink's vertex (phase _SHRINK)
    n_evals: Array  # evaluations so far, this one included
    can_eval: Array  # another evaluation is within max_evals
    f_reflect: Array  # this iteration's reflection value
    after_reflect: Array  # the phase after a reflection that was not accepted
    keep_reflect: Array  # the expansion did not beat the reflection: keep the reflection
    to_shrink: Array  # both contractions failed: shrink
    replace: Array  # the worst vertex is replaced
    completed: Array  # the iteration is complete
    needs_more: Array  # the iteration needs another evaluation
    init_end: Array  # the initial simplex is complete (or cut by max_evals)
    end_iter: Array  # the iteration ends: completed, or abandoned at max_evals


def _decide(state: _NMState, fx: Array, n: int, lim: _Limits) -> _Decision:
    """Scipy's tests on fx, the value of each lane's point, in its lane's phase."""
    phase, k, fsim = state.phase, state.vertex, state.simplex_f
    init, refl, expd, c_out, c_in, shr = (phase == p for p in range(_IDLE))
    n_evals = state.n_evals + (phase != _IDLE).astype(jnp.int32)
    # NOTE: scipy raises _MaxFuncCallError when a call would exceed max_evals; the iteration
    # is then abandoned (not counted) with whatever was already done kept.
    can_eval = n_evals < lim.max_evals
    f_best, f_second, f_worst = fsim[:, 0], fsim[:, -2], fsim[:, -1]
    f_reflect = jnp.where(refl, fx, state.f_reflect)

    to_expand = fx < f_best
    accept_r = refl & ~to_expand & (fx < f_second)
    to_out = ~to_expand & (fx < f_worst)
    after_r = jnp.where(to_expand, _EXPAND, jnp.where(to_out, _CONTRACT_OUT, _CONTRACT_IN))
    keep_r = expd & ~(fx < f_reflect)  # the expansion did not beat the reflection
    accept_c = (c_out & (fx <= f_reflect)) | (c_in & (fx < f_worst))
    to_shrink = (c_out | c_in) & ~accept_c
    replace = accept_r | expd | accept_c  # the worst vertex is replaced
    completed = replace | (shr & (k == n))
    needs_more = (refl & ~accept_r) | to_shrink | (shr & (k < n))
    abandoned = needs_more & ~can_eval
    init_end = init & ((k == n) | ~can_eval)
    end_iter = completed | abandoned
    return _Decision(
        init=init,
        refl=refl,
        shr=shr,
        n_evals=n_evals,
        can_eval=can_eval,
        f_reflect=f_reflect,
        after_reflect=after_r,
        keep_reflect=keep_r,
        to_shrink=to_shrink,
        replace=replace,
        completed=completed,
        needs_more=needs_more,
        init_end=init_end,
        end_iter=end_iter,
    )


def _write_point(sim, fsim, k, n: int, fx, point, x_reflect, d: _Decision):
    """The simplices (L, n+1, n) and values (L, n+1) with this pass's point written: over
    the worst vertex (a replacement) or at vertex k (shrink; initial simplex: its value
    only), then sorted where an iteration or the initial simplex ended."""
    n1 = n + 1
    new_x = jnp.where((d.refl | d.keep_reflect)[:, None], x_reflect, point)
    new_f = jnp.where(d.keep_reflect, d.f_reflect, fx)
    slot = jnp.where(d.replace, n, k)
    at_slot = (jnp.arange(n1)[None, :] == slot[:, None]) & (d.replace | d.shr | d.init)[:, None]
    sim_w = jnp.where((at_slot & ~d.init[:, None])[:, :, None], new_x[:, None, :], sim)
    fsim_w = jnp.where(at_slot, new_f[:, None], fsim)
    # NOTE: after a replacement only the worst vertex changed, and a stable sort puts it
    # after every kept vertex with f <= its f: the insertion scipy's argsort makes (up to
    # ties). After the initial simplex and after a (possibly truncated) shrink the sort is
    # a full one, as scipy's. Mid-init and mid-shrink the vertex order must be kept.
    s_sim, s_f = _sort(sim_w, fsim_w)
    resort = d.init_end | d.end_iter
    sim_w = jnp.where(resort[:, None, None], s_sim, sim_w)
    fsim_w = jnp.where(resort[:, None], s_f, fsim_w)
    return sim_w, fsim_w


def _record_best(out: _Out, state: _NMState, end_iter, f_best, B: int) -> _Out:
    """Scipy's callback after every iteration, completed or abandoned: the best value
    f_best (L,) into the history row of each lane's start."""
    row = jnp.where(end_iter, state.start, B)
    hist = out.history.at[row, state.n_iters - 1].set(f_best, mode="drop")
    return eqx.tree_at(lambda o: o.history, out, hist)


def _store_and_refill(state: _NMState, finished, starts: Array) -> _NMState:
    """The lanes whose search `finished` store its result (in `state.out`, at their
    start's row) and take the next start of the queue, or go idle when it is empty."""
    B = starts.shape[0]
    row = jnp.where(finished, state.start, B)  # B: dropped
    out = state.out
    out = eqx.tree_at(
        lambda o: (o.simplex, o.simplex_f, o.n_iters, o.n_evals),
        out,
        (
            out.simplex.at[row].set(state.simplex, mode="drop"),
            out.simplex_f.at[row].set(state.simplex_f, mode="drop"),
            out.n_iters.at[row].set(state.n_iters, mode="drop"),
            out.n_evals.at[row].set(state.n_evals, mode="drop"),
        ),
    )
    nxt = state.next_start + jnp.cumsum(finished.astype(jnp.int32)) - 1
    take = finished & (nxt < B)
    fresh = starts[jnp.minimum(nxt, B - 1)]
    return _NMState(
        simplex=jnp.where(take[:, None, None], fresh, state.simplex),
        simplex_f=jnp.where(take[:, None], jnp.inf, state.simplex_f),
        phase=jnp.where(take, _INIT, jnp.where(finished, _IDLE, state.phase)),
        vertex=jnp.where(take, 0, state.vertex),
        f_reflect=state.f_reflect,
        n_iters=jnp.where(take, 1, state.n_iters),
        n_evals=jnp.where(take, 0, state.n_evals),
        start=jnp.where(take, nxt, jnp.where(finished, B, state.start)),
        next_start=jnp.minimum(state.next_start + jnp.sum(finished), B).astype(jnp.int32),
        out=out,
    )


def initial_simplex(x0: Float[Array, "B n"]) -> Float[Array, "B n+1 n"]:
    """scipy's initial simplex: x0 plus, per coordinate k, x0 with x_k scaled by 1.05 (or
    set to 0.00025 where x_k == 0). Passing it as x0 gives the same search as passing the
    points, and keeps one input shape across resumed chunks (no recompilation)."""
    x0 = jnp.asarray(x0)
    n = x0.shape[-1]
    eye = jnp.eye(n, dtype=bool)[None]
    bumped = jnp.where(x0 != 0, (1 + _NONZDELT) * x0, _ZDELT)[:, None, :]
    return jnp.concatenate([x0[:, None], jnp.where(eye, bumped, x0[:, None])], axis=1)


@trace_cached(name="nelder_mead", filter=True)  # kept on disk for jg.objective's f
def _solve(f, x0, args, lim: _Limits, in_axes: tuple, adaptive: bool, history: int):
    n = x0.shape[-1]
    lanes = lim.zero_bits.shape[0]
    starts = initial_simplex(x0) if x0.ndim == 2 else x0
    dtype = starts.dtype

    def f_scalar(x, *a):
        out = jnp.asarray(f(x, *a))
        if out.shape != ():
            raise ValueError(f"f must return a scalar per point, got shape {out.shape}")
        return out.astype(dtype)

    def eval_lanes(points, rows):  # (L, n) points of the starts `rows` -> (L,)
        lane_args = [
            a if ax is None else jax.tree.map(lambda leaf: leaf[rows], a)
            for a, ax in zip(args, in_axes, strict=True)
        ]
        return jax.vmap(f_scalar, in_axes=(0, *in_axes))(points, *lane_args)

    c = _coefficients(n, adaptive)
    # NOTE: every search terminates (max_evals or max_iters is finite, and each pass spends
    # one evaluation of every busy lane), so the loop needs no cap of its own.
    state = jax.lax.while_loop(
        lambda s: jnp.any(s.phase != _IDLE),
        lambda s: _step(eval_lanes, c, s, starts, lim),
        _init(starts, lanes, history),
    )
    out = state.out
    f_best = out.simplex_f[:, 0]
    result = jnp.where(
        out.n_evals >= lim.max_evals, 2, jnp.where(out.n_iters >= lim.max_iters, 1, 0)
    )
    result = jnp.where(jnp.isfinite(f_best), result, 3).astype(jnp.int32)
    return NelderMeadResult(
        x=out.simplex[:, 0],
        f=f_best,
        n_iters=out.n_iters,
        n_evals=out.n_evals,
        converged=result == 0,
        result=result,
        simplex=out.simplex,
        simplex_f=out.simplex_f,
        history_f=out.history,
    )


def _check_limit(name: str, value: Any) -> int:
    if value is None:
        return _UNLIMITED
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
        raise ValueError(f"{name} must be a positive int or None, got {value!r}")
    return min(int(value), _UNLIMITED)


def nelder_mead(
    f: Callable[..., ArrayLike],
    x0: Float[ArrayLike, "B n"] | Float[ArrayLike, "B n+1 n"],
    *args: Any,
    adaptive: bool = False,
    xatol: float = 1e-4,
    fatol: float = 1e-4,
    max_iters: int | None = None,
    max_evals: int | None = None,
    args_in_axes: int | None | tuple[int | None, ...] = 0,
    history: int = 0,
    lanes: int | None = None,
) -> NelderMeadResult:
    """Minimise ``f`` with B independent Nelder-Mead searches run together (scipy's rules).

    Args:
        f: ``f(x, *args) -> scalar`` for ONE point ``x`` of shape ``(n,)``. It is vmapped
            internally and is a static (hashed) argument of the jit: reuse the same function
            object, a fresh lambda per call recompiles. NaN/inf values count as ``+inf``.
        x0: ``(B, n)`` starting points (scipy's initial simplex: +5 % per coordinate,
            0.00025 where it is 0) or ``(B, n+1, n)`` initial simplices (e.g. a previous
            ``result.simplex`` to resume). Units: those of ``f``'s argument.
        *args: extra arguments passed to ``f``, pytrees of arrays.
        adaptive: use Gao & Han (2012) dimension-dependent coefficients (scipy's
            ``adaptive``).
        xatol: absolute tolerance on ``max |v_j - v_0|`` over the simplex (units of x).
        fatol: absolute tolerance on ``max |f(v_0) - f(v_j)|`` (units of f).
        max_iters, max_evals: per-search limits with scipy's defaults: both ``200 n`` if
            both are None; if only one is given the other is unlimited. The loop runs while
            ``n_iters < max_iters`` and ``n_evals < max_evals`` (``n_iters`` starts at 1).
        args_in_axes: 0 (every leaf of every arg has a leading batch axis of size B),
            None (all args shared by every search), or one 0/None per arg.
        history: if K > 0, record the best value after each of the first K iterations of
            every search (scipy's ``callback``) in ``result.history_f`` of shape ``(B, K)``.
        lanes: number of searches run at once (the batch size of every evaluation of
            ``f``); None: B. With ``lanes < B`` the B starts form a queue and a lane whose
            search has ended takes the next one. The result of every start is the same,
            bit for bit, whatever ``lanes`` is. At most B lanes are used.

    Returns:
        A :class:`NelderMeadResult` with per-search arrays of leading size B.
    """
    x0 = _check_starts(x0)
    B, n = x0.shape[0], x0.shape[-1]
    if not isinstance(history, numbers.Integral) or isinstance(history, bool) or history < 0:
        raise ValueError(f"history must be a non-negative int, got {history!r}")
    if lanes is None:
        lanes = B
    elif isinstance(lanes, bool) or not isinstance(lanes, numbers.Integral) or lanes <= 0:
        raise ValueError(f"lanes must be a positive int or None, got {lanes!r}")
    lanes = min(int(lanes), B)
    lim = _limits(xatol, fatol, max_iters, max_evals, lanes, n, x0.dtype)
    in_axes = args_axes(tuple(args), args_in_axes, B)
    return _solve(f, x0, tuple(args), lim, in_axes, bool(adaptive), int(history))


def _check_starts(x0) -> Array:
    """x0 as a float array of starting points (B, n) or simplices (B, n+1, n); a
    ValueError when its shape is neither or (concrete) it is not finite."""
    x0 = jnp.asarray(x0)
    if not jnp.issubdtype(x0.dtype, jnp.floating):
        x0 = x0.astype(jnp.result_type(float))
    if x0.ndim not in (2, 3):
        raise ValueError(f"x0 must have shape (B, n) or (B, n+1, n), got shape {x0.shape}")
    if x0.shape[0] == 0:
        raise ValueError("x0 has batch size B = 0")
    if x0.shape[-1] == 0:
        raise ValueError("x0 has dimension n = 0")
    if x0.ndim == 3 and x0.shape[1] != x0.shape[2] + 1:
        raise ValueError(f"x0 simplices must have shape (B, n+1, n), got shape {x0.shape}")
    if not isinstance(x0, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(x0))):
        raise ValueError("x0 contains NaN or inf")
    return x0


def _limits(xatol, fatol, max_iters, max_evals, lanes: int, n: int, dtype) -> _Limits:
    """The checked tolerances and budgets (scipy's defaults: both budgets 200 n when
    neither is given), and the runtime zeros of `_opaque` for `lanes` lanes."""
    if max_iters is None and max_evals is None:
        max_iters = max_evals = 200 * n
    return _Limits(
        xatol=_check_tol("xatol", xatol),
        fatol=_check_tol("fatol", fatol),
        max_iters=jnp.asarray(_check_limit("max_iters", max_iters), jnp.int32),
        max_evals=jnp.asarray(_check_limit("max_evals", max_evals), jnp.int32),
        zero_bits=jnp.zeros((lanes, n), _UINT[jnp.dtype(dtype).itemsize]),
    )
