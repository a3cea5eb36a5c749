# ruff: noqa: F722  (jaxtyping shape strings such as "B n" are not forward references)
"""The lockstep batched Nelder-Mead that jaxgait.nelder_mead replaced (commit 48a1993), kept
for benchmarks/bench_nm_efficiency.py only: every loop pass evaluates the reflection of every
search, then a second point for every search when any needs one, and n shrink points for every
search when any shrinks. Not part of the package; do not import it from jaxgait."""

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
    - ``history_f``: best value after each loop pass (scipy's ``callback``), NaN once the
      search has ended; ``None`` unless ``history > 0``.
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


class _Coeffs(NamedTuple):
    rho: float  # reflection
    chi: float  # expansion
    psi: float  # contraction
    sigma: float  # shrink


class _Limits(eqx.Module):
    xatol: Float[Array, ""]
    fatol: Float[Array, ""]
    max_iters: Int[Array, ""]
    max_evals: Int[Array, ""]
    zero_bits: UInt[Array, "B n"]  # runtime zeros for _opaque


class _NMState(eqx.Module):
    """Every simplex of the batch, sorted best-first, plus per-search counters."""

    simplex: Float[Array, "B n+1 n"]
    simplex_f: Float[Array, "B n+1"]
    n_iters: Int[Array, " B"]
    n_evals: Int[Array, " B"]
    done: Bool[Array, " B"]
    step: Int[Array, ""]  # number of loop passes so far (global)
    history: Float[Array, "B K"] | None


def _coeffs(n: int, adaptive: bool) -> _Coeffs:
    if adaptive:  # Gao & Han (2012), as scipy
        dim = float(n)
        return _Coeffs(1.0, 1 + 2 / dim, 0.75 - 1 / (2 * dim), 1 - 1 / dim)
    return _Coeffs(1.0, 2.0, 0.5, 0.5)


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
        # NOTE: for small simplices a rank computation (O(m^2) compares) is ~4x faster on
        # CPU than XLA's sort. rank_i = #{j: f_j < f_i} + #{j < i: f_j == f_i} is exactly
        # the position a stable sort gives vertex i.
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


def _terminate(state: _NMState, lim: _Limits) -> Bool[Array, " B"]:
    """Scipy's tests at the top of its loop: budget exhausted, or simplex small in x and f."""
    sim, fsim = state.simplex, state.simplex_f
    x_small = jnp.max(jnp.abs(sim[:, 1:] - sim[:, :1]), axis=(1, 2)) <= lim.xatol
    # NOTE: inf - inf = NaN and NaN <= fatol is False, so an all-inf simplex never converges.
    f_small = jnp.max(jnp.abs(fsim[:, :1] - fsim[:, 1:]), axis=1) <= lim.fatol
    out_of_budget = (state.n_evals >= lim.max_evals) | (state.n_iters >= lim.max_iters)
    return state.done | out_of_budget | (x_small & f_small)


def _init(eval_b, simplex, lim: _Limits, history: int) -> _NMState:
    B, n1, _ = simplex.shape
    fsim = _finite(eval_b(simplex))
    # NOTE: scipy stops evaluating the initial simplex at max_evals; the rest stay +inf.
    fsim = jnp.where(jnp.arange(n1)[None, :] < lim.max_evals, fsim, jnp.inf)
    simplex, fsim = _sort(simplex, fsim)
    hist = None if history == 0 else jnp.full((B, history), jnp.nan, simplex.dtype)
    state = _NMState(
        simplex=simplex,
        simplex_f=fsim,
        n_iters=jnp.ones(B, jnp.int32),
        n_evals=jnp.full(B, jnp.minimum(n1, lim.max_evals), jnp.int32),
        done=jnp.zeros(B, bool),
        step=jnp.array(0, jnp.int32),
        history=hist,
    )
    return eqx.tree_at(lambda s: s.done, state, _terminate(state, lim))


def _step(eval_1, eval_b, c: _Coeffs, state: _NMState, lim: _Limits) -> _NMState:
    """One scipy iteration for every search that has not terminated."""
    sim, fsim = state.simplex, state.simplex_f
    n = sim.shape[2]
    active = ~state.done
    worst = sim[:, -1]
    f_best, f_second, f_worst = fsim[:, 0], fsim[:, -2], fsim[:, -1]
    z = lim.zero_bits
    # a x + b y with both products rounded, as numpy evaluates it
    lin = lambda a, x, b, y: _opaque(a * x, z) + _opaque(b * y, z)
    # NOTE: sequential sum over vertices, the order numpy's add.reduce(axis=0) uses, so the
    # centroid is bit-identical to scipy's.
    xbar = functools.reduce(jnp.add, [sim[:, j] for j in range(n)])
    xbar = xbar / _opaque(jnp.full_like(xbar, n), z)

    xr = lin(1 + c.rho, xbar, -c.rho, worst)
    fxr = _finite(eval_1(xr))
    expand = fxr < f_best
    accept_r = ~expand & (fxr < f_second)
    outside = ~expand & ~accept_r & (fxr < f_worst)
    inside = ~expand & ~accept_r & ~outside

    xe = lin(1 + c.rho * c.chi, xbar, -(c.rho * c.chi), worst)
    xc = lin(1 + c.psi * c.rho, xbar, -(c.psi * c.rho), worst)
    xcc = lin(1 - c.psi, xbar, c.psi, worst)
    x2 = jnp.where(expand[:, None], xe, jnp.where(outside[:, None], xc, xcc))
    need2 = active & ~accept_r
    # NOTE: one vmapped call for the second point of every search (expansion OR outside OR
    # inside contraction); skipped entirely when every active search accepted xr.
    fx2 = jax.lax.cond(
        jnp.any(need2), lambda: _finite(eval_1(x2)), lambda: jnp.full_like(fxr, jnp.inf)
    )

    remaining = lim.max_evals - state.n_evals  # >= 1 for active searches
    # NOTE: scipy raises _MaxFuncCallError when a call would exceed max_evals; the iteration
    # is then abandoned (not counted) with whatever was already done kept.
    has2 = remaining >= 2
    accept_c = (outside & (fx2 <= fxr)) | (inside & (fx2 < f_worst))
    shrink = (outside | inside) & ~accept_c & has2
    new_last = jnp.where((expand & (fx2 < fxr))[:, None], xe, xr)
    new_last = jnp.where(accept_c[:, None], x2, new_last)
    new_last_f = jnp.where(expand, jnp.minimum(fx2, fxr), jnp.where(accept_c, fx2, fxr))
    replace = accept_r | ((expand | accept_c) & has2)
    n_shrink = jnp.where(shrink, jnp.minimum(n, remaining - 2), 0)
    completed = accept_r | (has2 & ~shrink) | (shrink & (remaining - 2 >= n))

    replace = replace & active
    new_last = jnp.where(replace[:, None], new_last, worst)
    new_last_f = jnp.where(replace, new_last_f, f_worst)

    def insert_last():
        # NOTE: without a shrink only the worst vertex changes, so instead of a full sort the
        # new one is inserted after every kept vertex with f <= its f (what a stable sort
        # does). Unchanged searches get p = n, i.e. the identity.
        keep, keep_f = sim[:, :n], fsim[:, :n]
        p = jnp.sum(keep_f <= new_last_f[:, None], axis=1)[:, None]
        i = jnp.arange(n + 1)[None, :]

        def place(v, new):
            head = jnp.concatenate([v, v[:, -1:]], axis=1)  # head[i] = v[i]
            tail = jnp.concatenate([v[:, :1], v], axis=1)  # tail[i] = v[i - 1]
            shape = (*i.shape, *([1] * (v.ndim - 2)))
            ii, pp = i.reshape(shape), p.reshape(p.shape + (1,) * (v.ndim - 2))
            return jnp.where(ii < pp, head, jnp.where(ii == pp, new[:, None], tail))

        return place(keep, new_last), place(keep_f, new_last_f)

    def shrink_and_sort():
        # NOTE: shrink towards the best vertex, as scipy: v_j <- v_0 + sigma (v_j - v_0).
        # Only the first n_shrink vertices of a truncated shrink (max_evals) are moved.
        sim_new, f_new = sim.at[:, -1].set(new_last), fsim.at[:, -1].set(new_last_f)
        moved = sim[:, :1] + _opaque(c.sigma * (sim[:, 1:] - sim[:, :1]), z[:, None])
        f_moved = _finite(eval_b(moved))
        take = (jnp.arange(n)[None, :] < n_shrink[:, None]) & active[:, None]
        sim_new = sim_new.at[:, 1:].set(jnp.where(take[:, :, None], moved, sim_new[:, 1:]))
        f_new = f_new.at[:, 1:].set(jnp.where(take, f_moved, f_new[:, 1:]))
        return _sort(sim_new, f_new)  # identity for searches that did not change

    sim_new, f_new = jax.lax.cond(jnp.any(shrink & active), shrink_and_sort, insert_last)
    used = 1 + (need2 & has2).astype(jnp.int32) + n_shrink
    hist = state.history
    if hist is not None:
        row = jnp.where(active, f_new[:, 0], jnp.nan)
        hist = hist.at[:, state.step].set(row, mode="drop")
    new = _NMState(
        simplex=sim_new,
        simplex_f=f_new,
        n_iters=state.n_iters + (active & completed).astype(jnp.int32),
        n_evals=state.n_evals + jnp.where(active, used, 0).astype(jnp.int32),
        done=state.done,
        step=state.step + 1,
        history=hist,
    )
    return eqx.tree_at(lambda s: s.done, new, _terminate(new, lim))


def initial_simplex(x0: Float[Array, "B n"]) -> Float[Array, "B n+1 n"]:
    """scipy's initial simplex: x0 plus, per coordinate k, x0 with x_k scaled by 1.05 (or
    set to 0.00025 where x_k == 0). Passing it as x0 gives the same search as passing the
    points, and keeps one input shape across resumed chunks (no recompilation)."""
    x0 = jnp.asarray(x0)
    n = x0.shape[-1]
    eye = jnp.eye(n, dtype=bool)[None]
    bumped = jnp.where(x0 != 0, (1 + _NONZDELT) * x0, _ZDELT)[:, None, :]
    return jnp.concatenate([x0[:, None], jnp.where(eye, bumped, x0[:, None])], axis=1)


@eqx.filter_jit
def _solve(f, x0, args, lim: _Limits, in_axes: tuple, adaptive: bool, history: int):
    n = x0.shape[-1]
    simplex = initial_simplex(x0) if x0.ndim == 2 else x0
    dtype = simplex.dtype

    def f_scalar(x, *a):
        out = jnp.asarray(f(x, *a))
        if out.shape != ():
            raise ValueError(f"f must return a scalar per point, got shape {out.shape}")
        return out.astype(dtype)

    none = (None,) * len(args)
    eval_1 = lambda x: jax.vmap(f_scalar, in_axes=(0, *in_axes))(x, *args)  # (B, n) -> (B,)
    inner = jax.vmap(f_scalar, in_axes=(0, *none))  # (m, n) -> (m,)
    eval_b = lambda xs: jax.vmap(inner, in_axes=(0, *in_axes))(xs, *args)  # (B,m,n)->(B,m)

    c = _coeffs(n, adaptive)
    state = _init(eval_b, simplex, lim, history)
    # Safety cap: every pass uses >= 1 evaluation and completes <= 1 iteration.
    cap = jnp.minimum(lim.max_iters, lim.max_evals)
    state = jax.lax.while_loop(
        lambda s: jnp.any(~s.done) & (s.step < cap),
        lambda s: _step(eval_1, eval_b, c, s, lim),
        state,
    )
    f_best = state.simplex_f[:, 0]
    result = jnp.where(
        state.n_evals >= lim.max_evals, 2, jnp.where(state.n_iters >= lim.max_iters, 1, 0)
    )
    result = jnp.where(jnp.isfinite(f_best), result, 3).astype(jnp.int32)
    return NelderMeadResult(
        x=state.simplex[:, 0],
        f=f_best,
        n_iters=state.n_iters,
        n_evals=state.n_evals,
        converged=result == 0,
        result=result,
        simplex=state.simplex,
        simplex_f=state.simplex_f,
        history_f=state.history,
    )


def _check_tol(name: str, value: Any) -> Array:
    if not isinstance(value, jax.core.Tracer):
        v = np.asarray(value, dtype=float)
        if v.shape != () or not (v >= 0):  # also rejects NaN
            raise ValueError(f"{name} must be a non-negative scalar, got {value!r}")
    return jnp.asarray(value, dtype=jnp.result_type(float))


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
        history: if K > 0, record the best value after each of the first K loop passes
            in ``result.history_f`` of shape ``(B, K)``.

    Returns:
        A :class:`NelderMeadResult` with per-search arrays of leading size B.
    """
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
    B, n = x0.shape[0], x0.shape[-1]
    if not isinstance(history, numbers.Integral) or isinstance(history, bool) or history < 0:
        raise ValueError(f"history must be a non-negative int, got {history!r}")

    if max_iters is None and max_evals is None:
        max_iters = max_evals = 200 * n
    lim = _Limits(
        xatol=_check_tol("xatol", xatol),
        fatol=_check_tol("fatol", fatol),
        max_iters=jnp.asarray(_check_limit("max_iters", max_iters), jnp.int32),
        max_evals=jnp.asarray(_check_limit("max_evals", max_evals), jnp.int32),
        zero_bits=jnp.zeros((B, n), _UINT[jnp.dtype(x0.dtype).itemsize]),
    )

    in_axes = (args_in_axes,) * len(args) if not isinstance(args_in_axes, tuple) else args_in_axes
    if len(in_axes) != len(args) or any(a not in (0, None) for a in in_axes):
        raise ValueError(
            f"args_in_axes must be 0, None or a tuple of {len(args)} entries each 0 or None, "
            f"got {args_in_axes!r}"
        )
    for i, (a, ax) in enumerate(zip(args, in_axes, strict=True)):
        if ax == 0:
            for leaf in jax.tree_util.tree_leaves(a):
                shape = jnp.shape(leaf)
                if len(shape) == 0 or shape[0] != B:
                    raise ValueError(
                        f"args[{i}] is batched (args_in_axes=0) but has a leaf of shape "
                        f"{shape}; expected leading axis B = {B}"
                    )
    return _solve(f, x0, tuple(args), lim, in_axes, bool(adaptive), int(history))
