# ruff: noqa: F722  (jaxtyping shape strings such as "B n" are not forward references)
"""Batched CMA-ES: B independent (mu/mu_w, lambda)-CMA-ES searches in one jitted
``lax.while_loop`` over generations.

The textbook algorithm of Hansen's tutorial ("The CMA Evolution Strategy: A Tutorial",
arXiv:1604.00772, Table 1 and Fig. 6) with positive recombination weights only: weighted
recombination of the best mu of lambda samples, cumulative step-size adaptation (CSA),
rank-one and rank-mu covariance updates, and a full eigendecomposition of C every
generation to sample. Every generation evaluates all B x lambda candidates in one vmapped
call of ``f``; a problem that has stopped is frozen (its updates are masked) while the
others go on. Bounds are handled by clipping plus a quadratic penalty; NaN/inf values
rank last. See ``docs/cma_es.md`` for the user guide.
"""

from __future__ import annotations

import functools
import math
import numbers
import operator
from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._checks import args_axes
from ._checks import check_tol as _check_tol
from ._trace_cache import trace_cached

__all__ = ["cma_es", "CMAESResult", "default_popsize"]

_MAX_COND = 1e14  # stop a problem when cond(C) exceeds this (Hansen's ConditionCov)
_EIG_FLOOR = 1e-20  # eigenvalues of C are floored at this times the largest one
_PENALTY_FLOOR = 1e-9  # relative floor of the bound penalty's scale (x |median f|)
_UNLIMITED = np.iinfo(np.int32).max
_MIN_BATCH = 2  # a single problem's state is run as two copies (see _solve)


class CMAESResult(NamedTuple):
    """Outcome of :func:`cma_es`, one entry per problem (leading axis B).

    - ``x``: best point evaluated, units of ``x0``; always inside ``[lower, upper]``.
    - ``f``: its value ``f(x)`` (without the bound penalty); ``+inf`` if no finite value
      was ever seen.
    - ``n_evals``: evaluations of ``f`` for this problem, exactly ``popsize * n_gen``.
    - ``n_gen``: generations run.
    - ``sigma``: final step size, in the normalised coordinates z (it starts at 1).
    - ``converged``: stopped by its own criterion (``ftol``, ``xtol`` or cond(C) > 1e14),
      not by ``max_evals``.
    - ``mean``: final mean of the search distribution, units of ``x0`` (may lie outside
      the bounds).
    """

    x: Float[Array, "B n"]
    f: Float[Array, " B"]
    n_evals: Int[Array, " B"]
    n_gen: Int[Array, " B"]
    sigma: Float[Array, " B"]
    converged: Bool[Array, " B"]
    mean: Float[Array, "B n"]


class _Params(NamedTuple):
    """Strategy constants (Hansen's tutorial, Table 1), fixed by n and lambda."""

    mu: int
    weights: np.ndarray  # (mu,), positive, sum 1
    mueff: float
    cs: float  # learning rate of the step-size path
    ds: float  # damping of the step size
    cc: float  # learning rate of the rank-one path
    c1: float  # rank-one learning rate
    cmu: float  # rank-mu learning rate
    chi_n: float  # E||N(0, I)||
    hist: int  # length of the best-value history of the ftol test


class _Limits(eqx.Module):
    ftol: Float[Array, ""]
    xtol: Float[Array, ""]
    max_evals: Int[Array, ""]


class _State(eqx.Module):
    """B problems, all in the normalised coordinates z = (x - x0) / sigma0."""

    mean: Float[Array, "B n"]
    sigma: Float[Array, " B"]
    cov: Float[Array, "B n n"]
    basis: Float[Array, "B n n"]  # eigenvectors of cov (columns)
    scale: Float[Array, "B n"]  # square roots of its eigenvalues
    path_s: Float[Array, "B n"]
    path_c: Float[Array, "B n"]
    hist: Float[Array, "B H"]  # best ranking value of the last H generations (ring)
    best_x: Float[Array, "B n"]  # in x, inside the bounds
    best_f: Float[Array, " B"]
    n_gen: Int[Array, " B"]
    converged: Bool[Array, " B"]
    done: Bool[Array, " B"]


def default_popsize(n: int) -> int:
    """Hansen's default population size, 4 + floor(3 ln n)."""
    return 4 + int(math.floor(3.0 * math.log(n)))


def _params(n: int, lam: int) -> _Params:
    mu = lam // 2
    w = math.log((lam + 1) / 2) - np.log(np.arange(1, mu + 1))
    w = w / w.sum()
    mueff = 1.0 / float(np.sum(w**2))
    cs = (mueff + 2) / (n + mueff + 5)
    ds = 1 + 2 * max(0.0, math.sqrt((mueff - 1) / (n + 1)) - 1) + cs
    cc = (4 + mueff / n) / (n + 4 + 2 * mueff / n)
    alpha_cov = 2.0
    c1 = alpha_cov / ((n + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, alpha_cov * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + alpha_cov * mueff / 2))
    chi_n = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n**2))
    hist = 10 + math.ceil(30 * n / lam)
    return _Params(mu, w, mueff, cs, ds, cc, c1, cmu, chi_n, hist)


def _finite(v: Array) -> Array:
    # NOTE: NaN and -inf/+inf all become +inf, i.e. worse than any finite value.
    return jnp.where(jnp.isfinite(v), v, jnp.inf)


def _sum(terms) -> Array:
    """Sum of the terms, added one after the other.

    NOTE: XLA picks a reduction's order (and vectorisation) from the array's shape, so
    ``jnp.sum`` / ``einsum`` over one problem's axis can differ in the last bit between
    batches of different sizes. Every sum in a generation is written as this sequence of
    elementwise adds instead, so that a problem's trajectory is bit-identical whatever the
    batch around it (tests/test_cma_es.py). n and mu are small, so the unrolled adds cost
    little.
    """
    return functools.reduce(operator.add, terms)


def _penalty_scale(f: Float[Array, " lam"]) -> Float[Array, ""]:
    """Scale of the bound penalty for one generation: the interquartile range of its
    finite values, floored at 1e-9 |median| (and 1 where that is 0 too)."""
    s = jnp.sort(f)  # non-finite (+inf) last
    k = jnp.sum(jnp.isfinite(f))
    last = jnp.maximum(k - 1, 0)
    q1, med, q3 = (s[(last * j) // 4] for j in (1, 2, 3))
    scale = jnp.maximum(q3 - q1, _PENALTY_FLOOR * jnp.abs(med))
    return jnp.where(jnp.isfinite(scale) & (scale > 0), scale, 1.0)


def _generation(evaluate, prm: _Params, lam: int, lim: _Limits, x0, s0, lower, upper,
                keys, st: _State) -> _State:  # fmt: skip
    """One generation of every problem: sample, evaluate (one vmapped call of ``f`` on all
    B x lambda candidates), rank, update mean, paths, covariance and step size, test the
    stop rules. A problem that has stopped keeps its state."""
    B, n = st.mean.shape
    dtype = st.mean.dtype
    active = ~st.done

    # sample: z ~ N(0, I), y = B D z ~ N(0, C), u = m + sigma y (normalised), x = x0 + s0 u
    # NOTE: the key of generation g of problem b is fold_in(key_b, g): a problem's draws do
    # not depend on the other problems of the batch.
    gen_keys = jax.vmap(jax.random.fold_in)(keys, st.n_gen)
    z = jax.vmap(lambda k: jax.random.normal(k, (lam, n), dtype))(gen_keys)  # (B, lam, n)
    dz = z * st.scale[:, None, :]
    y = _sum(st.basis[:, None, :, j] * dz[:, :, None, j] for j in range(n))  # (B, lam, n)
    u = st.mean[:, None, :] + st.sigma[:, None, None] * y
    x = x0[:, None, :] + s0[:, None, :] * u
    xc = jnp.clip(x, lower, upper)
    fx = _finite(evaluate(xc))  # (B, lam), NaN/inf -> +inf

    # bound penalty on the ranking value: squared distance to the box in units of the
    # sampling standard deviation per coordinate, times the generation's spread of f
    var = st.sigma[:, None] ** 2 * jnp.diagonal(st.cov, axis1=1, axis2=2)  # (B, n)
    out = ((x - xc) / s0[:, None, :]) ** 2 / var[:, None, :]
    out2 = _sum(out[..., i] for i in range(n))  # (B, lam)
    gamma = jax.vmap(_penalty_scale)(fx)
    frank = jnp.where(out2 > 0, fx + gamma[:, None] * out2, fx)

    # best point seen (its value without the penalty; the point inside the box)
    i_best = jnp.argmin(fx, axis=1)
    f_gen = jnp.take_along_axis(fx, i_best[:, None], axis=1)[:, 0]
    x_gen = jnp.take_along_axis(xc, i_best[:, None, None], axis=1)[:, 0]
    better = active & (f_gen < st.best_f)
    best_f = jnp.where(better, f_gen, st.best_f)
    best_x = jnp.where(better[:, None], x_gen, st.best_x)

    # selection and recombination of the best mu (stable ranking: ties keep sample order)
    sel = jnp.argsort(frank, axis=1, stable=True)[:, : prm.mu]
    z_sel = jnp.take_along_axis(z, sel[:, :, None], axis=1)
    y_sel = jnp.take_along_axis(y, sel[:, :, None], axis=1)
    w = jnp.asarray(prm.weights, dtype)
    z_w = _sum(w[k] * z_sel[:, k] for k in range(prm.mu))
    y_w = _sum(w[k] * y_sel[:, k] for k in range(prm.mu))
    mean = st.mean + st.sigma[:, None] * y_w

    # cumulative step-size adaptation; C^(-1/2) y_w = B z_w exactly
    g1 = (st.n_gen + 1).astype(dtype)
    cs, cc, c1, cmu = prm.cs, prm.cc, prm.c1, prm.cmu
    bz_w = _sum(st.basis[:, :, j] * z_w[:, None, j] for j in range(n))
    path_s = (1 - cs) * st.path_s + math.sqrt(cs * (2 - cs) * prm.mueff) * bz_w
    norm_s = jnp.sqrt(_sum(path_s[:, i] ** 2 for i in range(n)))
    h_s = norm_s / jnp.sqrt(1 - (1 - cs) ** (2 * g1)) < (1.4 + 2 / (n + 1)) * prm.chi_n
    path_c = (1 - cc) * st.path_c + jnp.where(
        h_s[:, None], math.sqrt(cc * (2 - cc) * prm.mueff) * y_w, 0.0
    )
    delta_h = jnp.where(h_s, 0.0, cc * (2 - cc))  # makes up for the stalled path_c

    # rank-one + rank-mu covariance update (the weights sum to 1)
    rank_one = path_c[:, :, None] * path_c[:, None, :]
    rank_mu = _sum(w[k] * y_sel[:, k, :, None] * y_sel[:, k, None, :] for k in range(prm.mu))
    cov = (1 - c1 - cmu + c1 * delta_h)[:, None, None] * st.cov + c1 * rank_one + cmu * rank_mu
    cov = 0.5 * (cov + jnp.swapaxes(cov, 1, 2))
    # NOTE: the log step change is capped at 1 per generation (as pycma), a guard against
    # overflow; it binds only when |path_s| is several times its expected length.
    sigma = st.sigma * jnp.exp(jnp.minimum(1.0, cs / prm.ds * (norm_s / prm.chi_n - 1)))

    # eigendecomposition for the next generation's sampling
    eig, basis = jnp.linalg.eigh(cov)
    eig = jnp.maximum(eig, _EIG_FLOOR * jnp.max(eig, axis=1, keepdims=True))
    scale = jnp.sqrt(eig)

    # stop rules
    n_gen = st.n_gen + 1
    f_min = jnp.min(frank, axis=1)
    # NOTE: inf - inf = NaN and NaN < ftol is False: a generation or history with a
    # non-finite value never passes the ftol test.
    f_range = jnp.max(frank, axis=1) - f_min
    slot = jnp.arange(prm.hist)[None, :] == (st.n_gen % prm.hist)[:, None]
    hist = jnp.where(slot, f_min[:, None], st.hist)
    h_range = jnp.max(hist, axis=1) - jnp.min(hist, axis=1)
    flat = (n_gen >= prm.hist) & (f_range < lim.ftol) & (h_range < lim.ftol)
    small = sigma * jnp.max(scale, axis=1) < lim.xtol
    ill = jnp.max(eig, axis=1) > _MAX_COND * jnp.min(eig, axis=1)
    stop = flat | small | ill
    broken = ~(
        jnp.isfinite(sigma)
        & (sigma > 0)
        & jnp.all(jnp.isfinite(mean), axis=1)
        & jnp.all(jnp.isfinite(cov), axis=(1, 2))
        & jnp.all(jnp.isfinite(basis), axis=(1, 2))
    )
    update = active & ~broken
    out_of_budget = lam * n_gen >= lim.max_evals

    keep = lambda new, old: jnp.where(update.reshape((B,) + (1,) * (new.ndim - 1)), new, old)
    return _State(
        mean=keep(mean, st.mean),
        sigma=keep(sigma, st.sigma),
        cov=keep(cov, st.cov),
        basis=keep(basis, st.basis),
        scale=keep(scale, st.scale),
        path_s=keep(path_s, st.path_s),
        path_c=keep(path_c, st.path_c),
        hist=keep(hist, st.hist),
        best_x=best_x,
        best_f=best_f,
        n_gen=jnp.where(active, n_gen, st.n_gen),
        converged=st.converged | (update & stop),
        done=st.done | (active & (stop | broken | out_of_budget)),
    )


def _init(x0: Array, prm: _Params) -> _State:
    B, n = x0.shape
    dtype = x0.dtype
    eye = jnp.broadcast_to(jnp.eye(n, dtype=dtype), (B, n, n))
    zeros = jnp.zeros((B, n), dtype)
    return _State(
        mean=zeros,
        sigma=jnp.ones(B, dtype),
        cov=eye,
        basis=eye,
        scale=jnp.ones((B, n), dtype),
        path_s=zeros,
        path_c=zeros,
        hist=jnp.full((B, prm.hist), jnp.inf, dtype),
        best_x=x0,
        best_f=jnp.full(B, jnp.inf, dtype),
        n_gen=jnp.zeros(B, jnp.int32),
        converged=jnp.zeros(B, bool),
        done=jnp.zeros(B, bool),
    )


@trace_cached(name="cma_es", filter=True)  # kept on disk for jg.objective's f
def _solve(f, x0, s0, lower, upper, keys, args, lim: _Limits, in_axes: tuple, lam: int):
    B, n = x0.shape
    dtype = x0.dtype
    prm = _params(n, lam)
    x0 = jnp.clip(x0, lower, upper)

    def f_scalar(x, *a):
        out = jnp.asarray(f(x, *a))
        if out.shape != ():
            raise ValueError(f"f must return a scalar per point, got shape {out.shape}")
        return out.astype(dtype)

    def evaluate(points):  # (B, lam, n) -> (B, lam)
        per_problem = lambda pts, *a: jax.vmap(lambda p: f_scalar(p, *a))(pts)
        return jax.vmap(per_problem, in_axes=(0, *in_axes))(points[:B], *args)

    # NOTE: XLA drops a batch axis of size 1 and then compiles a generation's sums and
    # fusions differently, which changes last bits. A single problem's state is therefore
    # run as a batch of _MIN_BATCH identical copies (the copies draw the same samples, so
    # f is evaluated for the first only and its values are shared): its trajectory is
    # then bit-identical to the one it follows inside any larger batch.
    copies = max(1, -(-_MIN_BATCH // B))
    if copies > 1:
        x0, keys = jnp.tile(x0, (copies, 1)), jnp.tile(keys, copies)
        s0 = jnp.tile(s0, (copies, 1))
        evaluate_one = evaluate
        evaluate = lambda points: jnp.tile(evaluate_one(points), (copies, 1))

    # NOTE: every generation costs lam evaluations of each active problem and max_evals is
    # finite, so the loop ends.
    st = jax.lax.while_loop(
        lambda s: jnp.any(~s.done),
        lambda s: _generation(evaluate, prm, lam, lim, x0, s0, lower, upper, keys, s),
        _init(x0, prm),
    )
    return CMAESResult(
        x=st.best_x[:B],
        f=st.best_f[:B],
        n_evals=lam * st.n_gen[:B],
        n_gen=st.n_gen[:B],
        sigma=st.sigma[:B],
        converged=st.converged[:B],
        mean=(x0 + s0 * st.mean)[:B],
    )


def _check_int(name: str, value: Any, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
        raise ValueError(f"{name} must be an int >= {least}, got {value!r}")
    return int(value)


def _vector(name: str, value: Any, n: int, dtype, fill: float | None = None) -> Array:
    """``value`` (a scalar or ``(n,)``; None: ``fill``) as an ``(n,)`` array; checks the
    shape, and NaN unless traced (the value checks of the callers need concrete values)."""
    if value is None:
        return jnp.full(n, fill, dtype)
    v = jnp.asarray(value, dtype)
    if v.shape not in ((), (n,)):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got shape {v.shape}")
    if not isinstance(v, jax.core.Tracer) and bool(jnp.any(jnp.isnan(v))):
        raise ValueError(f"{name} contains NaN: {value!r}")
    return jnp.broadcast_to(v, (n,))


def _problem_keys(key: Any, B: int) -> Array:
    """(B,) typed keys: problem b gets fold_in(key, b) from one key, or key[b] from B keys."""
    key = jax.random.PRNGKey(0) if key is None else key
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if not jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        if key.dtype != jnp.uint32:
            raise ValueError(
                f"key must be a PRNG key (jax.random.key / PRNGKey) or B of them, got dtype "
                f"{key.dtype} and shape {key.shape}"
            )
        key = jax.random.wrap_key_data(key)
    if key.ndim == 0:
        return jax.vmap(jax.random.fold_in, in_axes=(None, 0))(key, jnp.arange(B))
    if key.shape != (B,):
        raise ValueError(f"key must be one PRNG key or B = {B} of them, got shape {key.shape}")
    return key


def cma_es(
    f: Callable[..., ArrayLike],
    x0: Float[ArrayLike, "B n"],
    sigma0: float | Float[ArrayLike, " n"] | Float[ArrayLike, "B n"],
    *args: Any,
    lower: Float[ArrayLike, " n"] | None = None,
    upper: Float[ArrayLike, " n"] | None = None,
    popsize: int | None = None,
    max_evals: int | None = None,
    key: Any = None,
    args_in_axes: int | None | tuple[int | None, ...] = 0,
    ftol: float = 1e-10,
    xtol: float = 1e-12,
) -> CMAESResult:
    """Minimise ``f`` with B independent CMA-ES searches run together, one per row of ``x0``.

    Each search is Hansen's (mu/mu_w, lambda)-CMA-ES (positive weights, CSA, rank-one and
    rank-mu updates) in the normalised coordinates ``z = (x - x0) / sigma0``: its mean
    starts at ``z = 0`` with step size 1 and covariance I, i.e. the first generation is
    drawn from ``N(x0, diag(sigma0)^2)``. No restarts: call again from ``result.x`` with a
    fresh ``sigma0`` (and another ``key``) to restart.

    Args:
        f: ``f(x, *args) -> scalar`` for ONE point ``x`` of shape ``(n,)``. It is vmapped
            over the population and the B problems, and is a static (hashed) argument of
            the jit: reuse the same function object, a fresh lambda per call recompiles.
            NaN/inf values rank as ``+inf`` (worse than any finite value).
        x0: ``(B, n)`` centres of the initial distributions (units of ``f``'s argument);
            clipped into ``[lower, upper]`` first. ``x0`` itself is not evaluated.
        sigma0: initial standard deviation, a positive scalar, ``(n,)`` per coordinate
            or ``(B, n)`` per problem and coordinate (units of x); it is the unit of the
            normalised coordinates.
        *args: extra arguments passed to ``f``, pytrees of arrays.
        lower, upper: optional ``(n,)`` bounds in x (entries may be infinite; None: none).
            Candidates are clipped into the box before ``f`` is called, and for ranking
            their value gets a penalty ``gamma * sum_i (dz_i / (sigma sqrt(C_ii)))^2``
            (``dz``: distance to the box, normalised; ``gamma``: the generation's
            interquartile range of f). ``result.x`` is always inside the box.
        popsize: lambda, candidates per generation and problem (>= 2); None:
            ``4 + floor(3 ln n)``. mu = lambda // 2 parents.
        max_evals: evaluation budget per problem (>= popsize). A generation starts while
            ``n_evals < max_evals``, so ``n_evals`` ends at most at ``max_evals`` rounded
            up to a multiple of ``popsize``. None: ``popsize * (100 + 150 (n + 3)^2 //
            sqrt(popsize))`` (pycma's default generation limit).
        key: a PRNG key (``jax.random.key`` or ``PRNGKey``; None: ``PRNGKey(0)``): problem
            b uses ``jax.random.fold_in(key, b)``. Or ``(B,)`` typed / ``(B, 2)`` raw keys,
            one per problem, used as given. A problem's search depends only on its own key,
            ``x0`` row and args, never on the rest of the batch.
        args_in_axes: 0 (every leaf of every arg has a leading batch axis of size B),
            None (all args shared by every problem), or one 0/None per arg.
        ftol: a problem stops when, for its last ``10 + ceil(30 n / lambda)`` generations,
            the range of the best ranking values, and the range of the last generation's
            values, are both below ``ftol`` (units of f).
        xtol: a problem stops when ``sigma * sqrt(max eig C) < xtol``, in normalised units
            (i.e. relative to ``sigma0``). It also stops when cond(C) > 1e14.

    Returns:
        A :class:`CMAESResult` with per-problem arrays of leading size B.
    """
    x0 = jnp.asarray(x0)
    if not jnp.issubdtype(x0.dtype, jnp.floating):
        x0 = x0.astype(jnp.result_type(float))
    if x0.ndim != 2:
        raise ValueError(f"x0 must have shape (B, n), got shape {x0.shape}")
    B, n = x0.shape
    if B == 0:
        raise ValueError("x0 has batch size B = 0")
    if n == 0:
        raise ValueError("x0 has dimension n = 0")
    if not isinstance(x0, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(x0))):
        raise ValueError("x0 contains NaN or inf")
    dtype = x0.dtype

    s0 = jnp.asarray(sigma0, dtype)
    if s0.ndim == 2:  # one (n,) per problem
        if s0.shape != (B, n):
            raise ValueError(f"sigma0 must be a scalar or have shape ({n},) or ({B}, {n}), "
                             f"got shape {s0.shape}")  # fmt: skip
    else:
        s0 = _vector("sigma0", sigma0, n, dtype)
    s0 = jnp.broadcast_to(s0, (B, n))
    if not isinstance(s0, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(s0) & (s0 > 0))):
        raise ValueError(f"sigma0 must be positive and finite, got {sigma0!r}")
    lo = _vector("lower", lower, n, dtype, -np.inf)
    hi = _vector("upper", upper, n, dtype, np.inf)
    if not isinstance(lo, jax.core.Tracer) and not isinstance(hi, jax.core.Tracer):
        if bool(jnp.any(lo >= hi)):
            i = int(jnp.argmax(lo >= hi))
            raise ValueError(
                f"lower must be < upper in every coordinate, got lower[{i}] = {float(lo[i])!r}"
                f" >= upper[{i}] = {float(hi[i])!r}"
            )

    lam = default_popsize(n) if popsize is None else _check_int("popsize", popsize, 2)
    if max_evals is None:
        max_evals = lam * (100 + int(150 * (n + 3) ** 2 // math.sqrt(lam)))
    # (capped so that n_evals, at most max_evals + lam - 1, fits in int32)
    max_evals = min(_check_int("max_evals", max_evals, lam), _UNLIMITED - lam)
    lim = _Limits(
        ftol=_check_tol("ftol", ftol),
        xtol=_check_tol("xtol", xtol),
        max_evals=jnp.asarray(max_evals, jnp.int32),
    )

    in_axes = args_axes(tuple(args), args_in_axes, B)
    keys = _problem_keys(key, B)
    return _solve(
        f,
        x0,
        s0,
        lo,
        hi,
        keys,
        tuple(args),
        lim,
        in_axes,
        lam,
    )
