"""Tests for jaxgait._cma_es: convergence, batch invariance, bounds, NaN handling,
evaluation counts, determinism, errors, and a smoke run on the study's objective."""

import functools
import operator

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgait as jg
from jaxgait._cma_es import cma_es, default_popsize
from jaxgait.study.search import BOX_HALF


def _sum(terms):
    # sequential sums: f's own value is then the same whatever the batch it is vmapped in
    return functools.reduce(operator.add, terms)


def quad(x, c, A, f0):
    """(x - c)' A (x - c) + f0, written with elementwise ops and sequential sums."""
    n = x.shape[0]
    d = x - c
    Ad = [_sum(A[i, j] * d[j] for j in range(n)) for i in range(n)]
    return _sum(d[i] * Ad[i] for i in range(n)) + f0


def rosen(x):
    return jnp.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2)


def ellipsoid_problems(rng, B, n, cond=1e4):
    """B rotated quadratics: eigenvalues log-spaced over `cond`, times a scale per problem,
    shifted minima c and minimum values f0."""
    Q = np.linalg.qr(rng.normal(size=(B, n, n)))[0]
    scale = 10.0 ** rng.uniform(-2, 2, size=B)
    A = np.einsum("bij,j,bkj->bik", Q, np.logspace(0, np.log10(cond), n), Q) * scale[:, None, None]
    return rng.normal(size=(B, n)), A, rng.normal(size=B)


@pytest.mark.parametrize("n", [5, 16])
def test_converges_on_ill_conditioned_quadratics(n):
    rng = np.random.default_rng(n)
    c, A, f0 = ellipsoid_problems(rng, 3, n)
    x0 = c + rng.normal(size=c.shape)
    r = cma_es(quad, x0, 1.0, c, A, f0, max_evals=40_000)
    assert np.all(np.asarray(r.converged))
    np.testing.assert_array_less(np.asarray(r.f) - f0, 1e-8)
    assert np.all(np.asarray(r.f) >= f0 - 1e-12)
    np.testing.assert_allclose(np.asarray(r.x), c, atol=1e-3)
    np.testing.assert_allclose(np.asarray(r.mean), c, atol=1e-3)


def test_rosenbrock():
    x0 = np.array([[0.0, 0.0, 0.0, 0.0], [-1.0, 1.0, -1.0, 1.0]])
    r = cma_es(rosen, x0, 0.5, max_evals=20_000, ftol=1e-16)
    assert np.all(np.asarray(r.converged))
    np.testing.assert_allclose(np.asarray(r.x), 1.0, atol=1e-6)


def _batch_problems():
    """5 problems in n = 4 that stop at different generations (problem 3, whose minimum
    is beyond the box, by the budget), with a NaN region and bounds, so that masking, the
    penalty and NaN ranking are exercised."""
    rng = np.random.default_rng(7)
    c, A, f0 = ellipsoid_problems(rng, 5, 4, cond=1e3)
    c[3] = [3.0, 0.2, -0.1, 0.0]  # first coordinate beyond the upper bound
    A[4] *= 1e-9  # so flat that ftol stops it early
    x0 = rng.normal(size=(5, 4))
    return x0, c, A, f0


def nan_quad(x, c, A, f0):
    return jnp.where(x[1] < c[1] - 0.5, jnp.nan, quad(x, c, A, f0))


_BOUNDS = dict(lower=np.full(4, -2.0), upper=np.full(4, 2.0), max_evals=2500)


def test_batch_invariance_exact():
    """Problem b of a batch gives bit for bit what it gives alone with the key
    jax.random.fold_in(key, b) (one key for the batch: problem b uses that key)."""
    x0, c, A, f0 = _batch_problems()
    key = jax.random.PRNGKey(42)
    r = cma_es(nan_quad, x0, 0.5, c, A, f0, key=key, **_BOUNDS)
    n_gen = np.asarray(r.n_gen)
    assert len(set(n_gen.tolist())) >= 3, n_gen  # they stop at different generations
    np.testing.assert_array_equal(np.asarray(r.converged), [True, True, True, False, True])
    for b in range(len(x0)):
        sl = slice(b, b + 1)
        kb = jax.random.fold_in(key, b)[None]
        alone = cma_es(nan_quad, x0[sl], 0.5, c[sl], A[sl], f0[sl], key=kb, **_BOUNDS)
        for name in r._fields:
            np.testing.assert_array_equal(
                np.asarray(getattr(alone, name))[0], np.asarray(getattr(r, name))[b], name
            )
    # B keys given explicitly: the same as one key folded with the problem index
    keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(key, jnp.arange(len(x0)))
    again = cma_es(nan_quad, x0, 0.5, c, A, f0, key=keys, **_BOUNDS)
    for name in r._fields:
        np.testing.assert_array_equal(
            np.asarray(getattr(again, name)), np.asarray(getattr(r, name))
        )


def test_per_problem_sigma0():
    """sigma0 (B, n): problem b gives bit for bit what it gives alone with its row."""
    x0, c, A, f0 = _batch_problems()
    key = jax.random.PRNGKey(3)
    sig = np.linspace(0.2, 0.8, 5)[:, None] * np.array([1.0, 0.5, 2.0, 1.0])
    r = cma_es(nan_quad, x0, sig, c, A, f0, key=key, **_BOUNDS)
    for b in (0, 2, 4):
        sl = slice(b, b + 1)
        kb = jax.random.fold_in(key, b)[None]
        alone = cma_es(nan_quad, x0[sl], sig[b], c[sl], A[sl], f0[sl], key=kb, **_BOUNDS)
        for name in r._fields:
            np.testing.assert_array_equal(
                np.asarray(getattr(alone, name))[0], np.asarray(getattr(r, name))[b], name
            )
    with pytest.raises(ValueError, match="sigma0"):
        cma_es(nan_quad, x0, sig[:3], c, A, f0, **_BOUNDS)


def test_deterministic_for_a_key():
    x0, c, A, f0 = _batch_problems()
    a = cma_es(nan_quad, x0, 0.5, c, A, f0, key=jax.random.key(3), **_BOUNDS)
    b = cma_es(nan_quad, x0, 0.5, c, A, f0, key=jax.random.PRNGKey(3), **_BOUNDS)  # raw = typed
    other = cma_es(nan_quad, x0, 0.5, c, A, f0, key=jax.random.PRNGKey(4), **_BOUNDS)
    np.testing.assert_array_equal(np.asarray(a.x), np.asarray(b.x))
    np.testing.assert_array_equal(np.asarray(a.n_gen), np.asarray(b.n_gen))
    assert not np.array_equal(np.asarray(a.mean), np.asarray(other.mean))


def separable(x, c):
    return jnp.sum(jnp.logspace(0.0, 2.0, x.shape[0]) * (x - c) ** 2)


def test_bounds_give_the_projected_minimum():
    lower, upper = np.array([-1.0, -1.0, 0.0, -1.0]), np.array([1.0, 1.0, 2.0, 0.5])
    c = np.array([[2.0, -3.0, 0.5, 0.0], [0.1, 0.2, -4.0, 5.0]])
    x0 = np.array([[3.0, 3.0, 3.0, 3.0], [0.0, 0.0, 1.0, 0.0]])  # the first outside: clipped
    r = cma_es(separable, x0, 0.5, c, lower=lower, upper=upper, max_evals=20_000)
    x = np.asarray(r.x)
    assert np.all(x >= lower) and np.all(x <= upper)
    assert np.all(np.asarray(r.converged))
    np.testing.assert_allclose(x, np.clip(c, lower, upper), atol=1e-4)
    np.testing.assert_allclose(
        np.asarray(r.f), [float(separable(jnp.asarray(p), q)) for p, q in zip(x, c)]
    )


def half_nan(x, c):
    v = jnp.sum(jnp.logspace(0.0, 2.0, x.shape[0]) * (x - c) ** 2) + 1.0
    return jnp.where(x[0] < 0.0, jnp.nan, v)


def test_nan_on_half_the_space():
    c = np.array([[0.3, 1.0, 2.0, 3.0], [0.05, -1.0, 0.0, 1.0]])
    x0 = np.array([[0.0, 0.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0]])  # on the edge / inside NaN
    r = cma_es(half_nan, x0, 1.0, c, max_evals=20_000)
    assert np.all(np.asarray(r.converged))
    assert np.all(np.isfinite(np.asarray(r.mean))) and np.all(np.isfinite(np.asarray(r.sigma)))
    np.testing.assert_allclose(np.asarray(r.x), c, atol=1e-4)
    np.testing.assert_array_less(np.asarray(r.f) - 1.0, 1e-8)


def test_all_nan_runs_to_the_budget():
    r = cma_es(lambda x: jnp.nan * x[0], np.zeros((2, 3)), 1.0, max_evals=60, popsize=6)
    assert np.all(np.isinf(np.asarray(r.f))) and not np.any(np.asarray(r.converged))
    assert np.all(np.asarray(r.n_evals) == 60) and np.all(np.isfinite(np.asarray(r.mean)))


def sphere(x, c):
    return jnp.sum((x - c) ** 2)


def test_evaluation_count():
    """n_evals = popsize n_gen; a generation starts while n_evals < max_evals, so a
    problem stopped by the budget ends at max_evals rounded up to a multiple of popsize."""
    lam = default_popsize(6)
    assert lam == 9
    c = np.stack([np.zeros(6), np.full(6, 1e9)])  # the second cannot converge by then
    r = cma_es(sphere, np.zeros((2, 6)), 1.0, c, max_evals=1000, ftol=1e-6)
    n_evals, n_gen = np.asarray(r.n_evals), np.asarray(r.n_gen)
    np.testing.assert_array_equal(n_evals, lam * n_gen)
    assert bool(r.converged[0]) and n_evals[0] < 1000
    assert not bool(r.converged[1]) and n_evals[1] == -(-1000 // lam) * lam == 1008
    r = cma_es(sphere, np.zeros((2, 6)), 1.0, c, max_evals=18)  # the same program
    np.testing.assert_array_equal(np.asarray(r.n_evals), [18, 18])


def test_shared_and_mixed_args():
    c = np.array([0.5, -0.5, 1.0])
    shift = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    f = lambda x, c, s: jnp.sum((x - c - s) ** 2)
    r = cma_es(f, np.zeros((2, 3)), 1.0, c, shift, args_in_axes=(None, 0), max_evals=5000)
    np.testing.assert_allclose(np.asarray(r.x), c + shift, atol=1e-4)


def test_under_jit():
    run = jax.jit(lambda x0, c: cma_es(sphere, x0, 1.0, c, max_evals=3000).x)
    c = np.array([[1.0, 2.0], [-1.0, 0.5]])
    np.testing.assert_allclose(np.asarray(run(jnp.zeros((2, 2)), c)), c, atol=1e-4)


@pytest.mark.parametrize(
    "x0, kwargs, name",
    [
        (np.zeros(3), {}, "x0"),
        (np.zeros((0, 3)), {}, "x0"),
        (np.zeros((1, 0)), {}, "x0"),
        (np.full((1, 3), np.nan), {}, "x0"),
        (np.zeros((1, 3)), {"sigma0": 0.0}, "sigma0"),
        (np.zeros((1, 3)), {"sigma0": np.array([1.0, -1.0, 1.0])}, "sigma0"),
        (np.zeros((1, 3)), {"sigma0": np.ones(2)}, "sigma0"),
        (np.zeros((1, 3)), {"popsize": 1}, "popsize"),
        (np.zeros((1, 3)), {"popsize": 4.0}, "popsize"),
        (np.zeros((1, 3)), {"max_evals": 5}, "max_evals"),
        (np.zeros((1, 3)), {"lower": np.zeros(3), "upper": np.array([1.0, 0.0, 1.0])}, "lower"),
        (np.zeros((1, 3)), {"lower": np.zeros(2)}, "lower"),
        (np.zeros((1, 3)), {"upper": np.array([1.0, np.nan, 1.0])}, "upper"),
        (np.zeros((1, 3)), {"ftol": -1.0}, "ftol"),
        (np.zeros((1, 3)), {"xtol": np.nan}, "xtol"),
        (np.zeros((1, 3)), {"key": jnp.zeros((2, 2), jnp.uint32)}, "key"),
        (np.zeros((1, 3)), {"key": 3}, "key"),
    ],
)
def test_bad_input(x0, kwargs, name):
    kwargs = {"sigma0": 1.0, "popsize": 6, **kwargs}
    sigma0 = kwargs.pop("sigma0")
    with pytest.raises(ValueError, match=name):
        cma_es(rosen, x0, sigma0, **kwargs)


def test_bad_args_and_f():
    with pytest.raises(ValueError, match=r"args\[0\]"):
        cma_es(sphere, np.zeros((2, 3)), 1.0, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="args_in_axes"):
        cma_es(sphere, np.zeros((2, 3)), 1.0, np.zeros(3), args_in_axes=(1,))
    with pytest.raises(ValueError, match="scalar"):
        cma_es(lambda x: x, np.zeros((1, 3)), 1.0, max_evals=10)


@pytest.mark.slow
def test_smoke_on_the_study_objective():
    """One problem of the study (RK, Coulomb on, "physical" with the search margin, 1 m/s)
    from the CK "paper" gait: 6000 evaluations end inside the bounds, below f(x0)."""
    f = jg.objective(33)
    args = (
        jg.hydroid("rk"),
        jg.hydroid_actuators(True),
        jg.constraint_set("physical", margin=0.05),
        jnp.asarray(1.0),
    )
    x0 = np.asarray(jg.initial_params(jg.hydroid("ck"), 1.0, False, "paper"))
    lower, upper = jg.PARAM_LOWER, jg.PARAM_UPPER
    run = lambda sigma0, max_evals: cma_es(
        f, x0[None], sigma0, *args, lower=lower, upper=upper, max_evals=max_evals,
        args_in_axes=None,
    )  # fmt: skip
    r = run(BOX_HALF * 0.5, 6000)
    x, fx = np.asarray(r.x[0]), float(r.f[0])
    assert np.isfinite(fx) and np.all(np.isfinite(x))
    assert np.all(x >= lower) and np.all(x <= upper)
    # f(x0) from the same compiled program (calling f outside it would compile f again):
    # one generation with a step so small that every candidate rounds to x0
    at_x0 = run(BOX_HALF * 1e-300, default_popsize(16))
    np.testing.assert_array_equal(np.asarray(at_x0.x[0]), x0)
    assert fx < float(at_x0.f[0])
    assert int(r.n_evals[0]) <= 6000 + default_popsize(16) - 1


def test_no_recompile_for_new_values():
    """x0, sigma0, bounds, key, args, ftol, xtol and max_evals are traced: a second call
    with other values and the same shapes does not trace f again."""
    traces = []

    def counted(x, c):
        traces.append(1)
        return jnp.sum((x - c) ** 2)

    kw = dict(lower=-np.ones(2), upper=np.ones(2), popsize=5)
    cma_es(counted, np.zeros((2, 2)), 1.0, np.ones((2, 2)), max_evals=50, **kw)
    n = len(traces)
    r = cma_es(
        counted, np.ones((2, 2)) * 0.1, np.array([0.5, 2.0]), np.zeros((2, 2)), max_evals=80,
        key=jax.random.PRNGKey(5), ftol=1e-3, xtol=1e-5, **kw,
    )  # fmt: skip
    assert len(traces) == n and int(r.n_evals[0]) <= 80
