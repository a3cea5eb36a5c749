"""jaxgait._solvers.simplex: faithfulness to scipy, batching, NaN handling, jit, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

from jaxgait._solvers.simplex import nelder_mead

# scipy's status -> our result code
_SCIPY_CODE = {0: 0, 1: 2, 2: 1}


def rosen(x):
    return jnp.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2)


def beale(x):
    a, b = x[0], x[1]
    return (1.5 - a + a * b) ** 2 + (2.25 - a + a * b**2) ** 2 + (2.625 - a + a * b**3) ** 2


def powell(x):
    return (
        (x[0] + 10 * x[1]) ** 2
        + 5 * (x[2] - x[3]) ** 2
        + (x[1] - 2 * x[2]) ** 4
        + 10 * (x[0] - x[3]) ** 4
    )


_A = np.array(
    [[4.0, 1.0, 0.5, 0.0], [1.0, 3.0, -0.7, 0.2], [0.5, -0.7, 2.0, 0.3], [0, 0.2, 0.3, 1]]
)


def quad(x):
    d = x - jnp.arange(1.0, 5.0)
    return d @ jnp.asarray(_A) @ d


def rosen_nan(x):
    return jnp.where(x[0] > 1.05, jnp.nan, rosen(x))


def sphere_c(x, c):
    return jnp.sum((x - c) ** 2)


def _scipy(f, x0, nan_to_inf=False, **options):
    """scipy's Nelder-Mead on the same jitted f; returns (result, best f per callback, shrinks)."""
    fj = jax.jit(f)
    calls = [0]

    def fun(x):
        calls[0] += 1
        v = float(fj(x))
        return np.inf if nan_to_inf and not np.isfinite(v) else v

    hist, shrinks, last = [], [0], [0]

    def callback(intermediate_result):
        hist.append(intermediate_result.fun)
        shrinks[0] += calls[0] - last[0] > 2
        last[0] = calls[0]

    res = minimize(fun, np.asarray(x0), method="Nelder-Mead", callback=callback, options=options)
    return res, np.array(hist), shrinks[0]


def _assert_same_as_scipy(f, x0, adaptive, max_iters=None, nan_to_inf=False):
    res, hist, shrinks = _scipy(f, x0, nan_to_inf, adaptive=adaptive, maxiter=max_iters)
    r = nelder_mead(
        f, np.asarray(x0)[None], adaptive=adaptive, max_iters=max_iters, history=len(hist) + 3
    )
    h = np.asarray(r.history_f[0])
    np.testing.assert_allclose(h[: len(hist)], hist, rtol=1e-10, atol=0)
    assert np.all(np.isnan(h[len(hist) :]))  # nothing recorded after termination
    assert int(r.n_evals[0]) == res.nfev
    assert int(r.n_iters[0]) == res.nit
    assert int(r.result[0]) == _SCIPY_CODE[res.status]
    assert bool(r.converged[0]) == (res.status == 0)
    np.testing.assert_allclose(np.asarray(r.x[0]), res.x, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.asarray(r.simplex[0]), res.final_simplex[0], rtol=1e-10)
    np.testing.assert_allclose(np.asarray(r.simplex_f[0]), res.final_simplex[1], rtol=1e-10)
    return shrinks


@pytest.mark.parametrize("adaptive", [False, True])
@pytest.mark.parametrize(
    "f, x0, max_iters",
    [
        (rosen, [-1.2, 1.0], None),
        (rosen, [-1.2, 1.0, -0.5, 0.8, 1.1], None),
        (rosen, np.linspace(-1.0, 1.2, 16), 1200),
        (beale, [1.0, 1.0], None),
        (powell, [3.0, -1.0, 0.0, 1.0], None),  # a zero coordinate: 0.00025 rule
        (quad, [0.0, 0.0, 0.0, 0.0], None),
    ],
    ids=["rosen2", "rosen5", "rosen16", "beale", "powell", "quad4"],
)
def test_matches_scipy(f, x0, max_iters, adaptive):
    _assert_same_as_scipy(f, x0, adaptive, max_iters)


def test_shrink_path_matches_scipy():
    # Powell's function shrinks a lot; make sure the shrink branch is compared above.
    assert _assert_same_as_scipy(powell, [3.0, -1.0, 0.0, 1.0], adaptive=True) > 0


@pytest.mark.parametrize(
    "max_iters, max_evals",
    [(1, None), (2, None), (7, None), (None, 1), (None, 3), (None, 4), (None, 23), (30, 40)],
)
def test_limits_match_scipy(max_iters, max_evals):
    """Budget exhausted mid-iteration (incl. truncated shrinks): counters and x as scipy."""
    x0 = np.array([3.0, -1.0, 0.0, 1.0])
    for adaptive in (False, True):
        res, _, _ = _scipy(powell, x0, adaptive=adaptive, maxiter=max_iters, maxfev=max_evals)
        r = nelder_mead(
            powell, x0[None], adaptive=adaptive, max_iters=max_iters, max_evals=max_evals
        )
        assert (int(r.n_evals[0]), int(r.n_iters[0])) == (res.nfev, res.nit)
        assert int(r.result[0]) == _SCIPY_CODE[res.status]
        assert float(r.f[0]) == res.fun
        np.testing.assert_array_equal(np.asarray(r.x[0]), res.x)


def test_initial_simplex_input_matches_scipy():
    sim = np.array([[0.0, 0.0], [1.0, 0.1], [0.2, 1.5]])
    res, hist, _ = _scipy(rosen, sim[0], initial_simplex=sim)
    r = nelder_mead(rosen, sim[None], history=len(hist))
    np.testing.assert_allclose(np.asarray(r.history_f[0]), hist, rtol=1e-10)
    assert (int(r.n_evals[0]), int(r.n_iters[0])) == (res.nfev, res.nit)


def test_batched_equals_single():
    starts = np.array(
        [[-1.2, 1.0, 0.3], [2.0, -1.0, 0.0], [0.5, 0.5, 0.5], [-2.0, 3.0, 1.0], [1.0, 1.0, 1.0]]
    )
    rb = nelder_mead(rosen, starts)
    for i, x0 in enumerate(starts):
        r1 = nelder_mead(rosen, x0[None])
        np.testing.assert_array_equal(np.asarray(rb.x[i]), np.asarray(r1.x[0]))
        assert float(rb.f[i]) == float(r1.f[0])
        assert int(rb.n_evals[i]) == int(r1.n_evals[0])
        assert int(rb.n_iters[i]) == int(r1.n_iters[0])
        np.testing.assert_array_equal(np.asarray(rb.simplex[i]), np.asarray(r1.simplex[0]))


def test_converged_search_stops_counting():
    # w = 0: easy sphere; w = 1: Rosenbrock from far away (many more iterations).
    def f(x, w):
        return w * rosen(x) + (1.0 - w) * jnp.sum((x - 0.3) ** 2)

    x0 = np.array([[0.0, 0.0, 0.0], [-2.0, 2.0, -1.0]])
    w = jnp.array([0.0, 1.0])
    rb = nelder_mead(f, x0, w)
    easy = nelder_mead(f, x0[:1], w[:1])
    hard = nelder_mead(f, x0[1:], w[1:])
    assert int(rb.n_evals[0]) == int(easy.n_evals[0]) < int(hard.n_evals[0])
    assert int(rb.n_iters[0]) == int(easy.n_iters[0]) < int(hard.n_iters[0])
    assert int(rb.n_evals[1]) == int(hard.n_evals[0])
    np.testing.assert_array_equal(np.asarray(rb.simplex[0]), np.asarray(easy.simplex[0]))
    assert bool(rb.converged.all())


def test_batched_and_shared_args():
    c = jnp.array([[1.0, -2.0], [0.5, 3.0], [-4.0, 0.25]])
    x0 = jnp.zeros((3, 2))
    r = nelder_mead(sphere_c, x0, c, xatol=1e-8, fatol=1e-12)
    np.testing.assert_allclose(np.asarray(r.x), np.asarray(c), atol=1e-6)
    assert bool(r.converged.all())
    # shared c, and a mix of shared / batched args (pytree arg)
    r = nelder_mead(sphere_c, x0, c[0], args_in_axes=None, xatol=1e-8, fatol=1e-12)
    np.testing.assert_allclose(np.asarray(r.x), np.broadcast_to(c[0], (3, 2)), atol=1e-6)
    g = lambda x, p, s: s * sphere_c(x, p["c"])
    r = nelder_mead(g, x0, {"c": c}, 2.0, args_in_axes=(0, None), xatol=1e-8, fatol=1e-12)
    np.testing.assert_allclose(np.asarray(r.x), np.asarray(c), atol=1e-6)


@pytest.mark.parametrize("x0", [[-1.2, 1.0], [1.04, 1.0], [1.049, 1.2]])
def test_nan_treated_as_inf(x0):
    # [1.04, 1.0]: one vertex of the initial simplex is in the NaN region.
    res, hist, _ = _scipy(rosen_nan, x0, nan_to_inf=True)
    r = nelder_mead(rosen_nan, np.asarray(x0)[None], history=len(hist))
    assert np.all(np.isfinite(np.asarray(r.simplex))) and np.isfinite(float(r.f[0]))
    assert not np.any(np.isnan(np.asarray(r.simplex_f)))
    np.testing.assert_allclose(np.asarray(r.history_f[0]), hist, rtol=1e-10)
    assert (int(r.n_evals[0]), int(r.n_iters[0])) == (res.nfev, res.nit)
    assert bool(r.converged[0])


def test_all_nan_reports_non_finite():
    r = nelder_mead(lambda x: jnp.nan * jnp.sum(x), jnp.ones((2, 3)), max_evals=50)
    assert np.all(np.asarray(r.result) == 3) and not bool(r.converged.any())
    assert np.all(np.isinf(np.asarray(r.f))) and np.all(np.isfinite(np.asarray(r.x)))
    assert np.all(np.asarray(r.n_evals) == 50)


def test_resume_from_simplex():
    x0 = np.array([[-1.2, 1.0, 0.0, 0.5]])
    first = nelder_mead(rosen, x0, max_iters=60)
    assert int(first.result[0]) == 1
    resumed = nelder_mead(rosen, first.simplex)
    assert bool(resumed.converged[0]) and float(resumed.f[0]) < float(first.f[0])
    # identical to scipy started from that simplex
    sim = np.asarray(first.simplex[0])
    res, _, _ = _scipy(rosen, sim[0], initial_simplex=sim)
    assert (int(resumed.n_evals[0]), float(resumed.f[0])) == (res.nfev, res.fun)


def test_no_recompile_on_second_call():
    traces = [0]

    def f(x, c):
        traces[0] += 1  # runs only while tracing
        return jnp.sum((x - c) ** 2)

    rng = np.random.default_rng(0)
    nelder_mead(f, rng.normal(size=(4, 3)), rng.normal(size=(4, 3)))
    n_traces = traces[0]
    assert n_traces > 0
    r = nelder_mead(f, rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), xatol=1e-6, fatol=1e-7)
    r = nelder_mead(f, rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), max_iters=300)
    assert traces[0] == n_traces
    assert r.x.shape == (4, 3)


def test_result_shapes_and_dtypes():
    r = nelder_mead(rosen, jnp.zeros((3, 2)), history=5)
    assert r.x.shape == (3, 2) and r.f.shape == (3,) and r.simplex.shape == (3, 3, 2)
    assert r.simplex_f.shape == (3, 3) and r.history_f.shape == (3, 5)
    assert r.n_evals.dtype == jnp.int32 and r.converged.dtype == jnp.bool_
    assert nelder_mead(rosen, jnp.zeros((1, 2))).history_f is None


@pytest.mark.parametrize(
    "x0, kwargs, name",
    [
        (np.zeros(3), {}, "x0"),  # rank 1
        (np.zeros((1, 2, 3, 4)), {}, "x0"),  # rank 4
        (np.zeros((2, 0)), {}, "x0"),  # n = 0
        (np.zeros((0, 3)), {}, "x0"),  # B = 0
        (np.zeros((2, 3, 3)), {}, "x0"),  # simplex needs n+1 = 4 vertices
        (np.array([[0.0, np.nan]]), {}, "x0"),
        (np.array([[0.0, np.inf]]), {}, "x0"),
        (np.zeros((1, 2)), {"xatol": -1e-4}, "xatol"),
        (np.zeros((1, 2)), {"fatol": -1.0}, "fatol"),
        (np.zeros((1, 2)), {"fatol": np.nan}, "fatol"),
        (np.zeros((1, 2)), {"max_iters": 0}, "max_iters"),
        (np.zeros((1, 2)), {"max_iters": 2.5}, "max_iters"),
        (np.zeros((1, 2)), {"max_evals": -3}, "max_evals"),
        (np.zeros((1, 2)), {"history": -1}, "history"),
    ],
)
def test_bad_input(x0, kwargs, name):
    with pytest.raises(ValueError, match=name):
        nelder_mead(rosen, x0, **kwargs)


def test_bad_args():
    with pytest.raises(ValueError, match="args"):
        nelder_mead(sphere_c, np.zeros((3, 2)), np.zeros((2, 2)))  # batch 2 != 3
    with pytest.raises(ValueError, match="args_in_axes"):
        nelder_mead(sphere_c, np.zeros((3, 2)), np.zeros((3, 2)), args_in_axes=(0, 0))
    with pytest.raises(ValueError, match="f must return a scalar"):
        nelder_mead(lambda x: x, np.zeros((1, 2)))


@pytest.mark.parametrize("m", [3, 17, 65, 80])  # <= 64: rank sort; above: jnp.argsort
def test_sort_is_stable_with_ties_and_inf(m):
    from jaxgait._solvers.simplex import _sort

    rng = np.random.default_rng(m)
    f = rng.integers(0, 4, size=(6, m)).astype(float)  # many ties
    f[f == 3] = np.inf
    sim = rng.normal(size=(6, m, 2))
    s, fs = _sort(jnp.asarray(sim), jnp.asarray(f))
    order = np.argsort(f, axis=1, kind="stable")
    np.testing.assert_array_equal(np.asarray(fs), np.take_along_axis(f, order, 1))
    np.testing.assert_array_equal(np.asarray(s), np.take_along_axis(sim, order[..., None], 1))


def test_composes_with_jit_and_vmap():
    x0, c = jnp.zeros((3, 2)), jnp.arange(6.0).reshape(3, 2)
    ref = nelder_mead(sphere_c, x0, c)
    r = jax.jit(lambda x0, c: nelder_mead(sphere_c, x0, c))(x0, c)
    np.testing.assert_array_equal(np.asarray(r.x), np.asarray(ref.x))
    # an outer vmap (e.g. over groups of problems): lax.cond becomes a select, same results
    r = jax.vmap(lambda c: nelder_mead(sphere_c, x0, c))(jnp.stack([c, c + 1.0]))
    np.testing.assert_array_equal(np.asarray(r.x[0]), np.asarray(ref.x))
    np.testing.assert_array_equal(np.asarray(r.n_evals[0]), np.asarray(ref.n_evals))


# --- lanes and the queue of starts: one evaluation per lane per pass -----------------------


def noisy(x):
    # a bowl with a fine ripple: contractions often fail, so searches shrink (adaptive, from
    # _STARTS: 0 to 15 shrinks per search)
    k = jnp.arange(x.shape[0])  # no symmetry between coordinates: no tied values
    return jnp.sum((1.0 + 0.1 * k) * x**2) + 0.3 * jnp.sum(jnp.sin(997.0 * x + k))


def quad_ew(x):
    # quad without a matrix product: a vmapped dot's last bit can depend on the batch size
    # (XLA picks its kernel by shape), which would make lanes = L and lanes = B differ
    d = x - jnp.arange(1.0, 5.0)
    return jnp.sum(jnp.asarray(_A) * d[:, None] * d[None, :])


def noisy_or_quad(x, w):
    """w = 1: the rippled bowl (shrinks); w = 0: the quadratic (no shrink from _STARTS)."""
    return jnp.where(w > 0.5, noisy(x), quad_ew(x))


_STARTS = np.array(
    [[3.0, -1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0], [1.0, 2.0, -1.0, 0.5], [-2.0, 0.3, 0.7, 1.5],
     [0.5, 0.5, 0.5, 0.5], [2.0, -1.0, 1.0, -2.0], [-1.0, 1.0, 3.0, 0.2]]
)  # fmt: skip
_W = jnp.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0])


def _scipy_calls(f, x0, **options):
    """The points scipy evaluates, in order, and the number of shrinks it makes."""
    fj = jax.jit(f)
    xs, shrinks, last = [], [0], [len(x0) + 1]  # the initial simplex is not a shrink

    def fun(x):
        xs.append(np.array(x))
        return float(fj(x))

    def callback(intermediate_result):
        shrinks[0] += len(xs) - last[0] > 2
        last[0] = len(xs)

    res = minimize(fun, x0, method="Nelder-Mead", callback=callback, options=options)
    return res, np.array(xs), shrinks[0]


def _recording(f):
    """f that appends every point it is evaluated at (one host call per vmapped row)."""
    seen = []

    def g(x, *args):
        jax.debug.callback(lambda v: seen.append(np.asarray(v).copy()), x)
        return f(x, *args)

    return g, seen


def test_one_lane_evaluates_exactly_scipys_points():
    """lanes = 1: every evaluation is one that scipy makes, start after start (none idle).
    max_evals = 67 cuts start 0 after 2 of the 4 evaluations of its third shrink."""
    g, seen = _recording(noisy_or_quad)
    starts = _STARTS[[0, 1, 4]]
    w = jnp.array([1.0, 0.0, 1.0])
    r = nelder_mead(g, starts, w, adaptive=True, max_evals=67, lanes=1)
    expected = []
    for i in range(3):
        res, xs, shrinks = _scipy_calls(
            lambda x, i=i: noisy_or_quad(x, w[i]), starts[i], adaptive=True, maxfev=67
        )
        assert (int(r.n_evals[i]), int(r.n_iters[i])) == (res.nfev, res.nit)
        assert int(r.result[i]) == _SCIPY_CODE[res.status]
        np.testing.assert_array_equal(np.asarray(r.x[i]), res.x)
        expected.append(xs)
        if i == 0:
            assert shrinks == 3 and int(r.result[0]) == 2  # 2 shrinks, then the cut one
    assert len(seen) == int(np.sum(np.asarray(r.n_evals)))  # = lanes x passes, all useful
    np.testing.assert_array_equal(np.stack(seen), np.concatenate(expected))


def _schedule(n_evals, lanes):
    """Passes of a queue served by `lanes` lanes (lowest lane first), each start taking
    n_evals passes: (passes, idle lane-passes). A lane is idle only once the queue is empty."""
    free = np.zeros(lanes, int)  # pass at which each lane is next free
    for e in n_evals:
        lane = int(np.argmin(free))  # earliest free, lowest index on ties
        free[lane] += e
    passes = int(free.max())
    return passes, int(np.sum(passes - free))


@pytest.mark.parametrize("lanes", [1, 2, 3, 7])
def test_evaluations_per_pass_are_exact(lanes):
    g, seen = _recording(noisy_or_quad)
    r = nelder_mead(g, _STARTS, _W, adaptive=True, max_evals=400, lanes=lanes)
    n_evals = np.asarray(r.n_evals)
    passes, idle = _schedule(n_evals, lanes)
    assert len(seen) == lanes * passes  # one evaluation per lane per pass
    assert len(seen) == int(n_evals.sum()) + idle  # idle only at the end, queue empty
    if lanes == 1:
        assert idle == 0


def test_results_identical_whatever_lanes():
    """Each start's result, counters and history are the same bit for bit with any lanes
    (batched args gathered per lane from the start index), and the same as scipy's.

    NOTE: lanes = 1 is left out: with a batch of one XLA drops the batch axis and may
    compile f's reductions differently (last bit); test_one_lane_* checks it against scipy,
    which calls the unbatched jitted f."""
    ref = nelder_mead(noisy_or_quad, _STARTS, _W, adaptive=True, history=400, max_evals=600)
    for lanes in (2, 3, 5, 100):
        r = nelder_mead(
            noisy_or_quad, _STARTS, _W, adaptive=True, history=400, max_evals=600, lanes=lanes
        )
        for name in ("x", "f", "n_iters", "n_evals", "result", "simplex", "simplex_f"):
            np.testing.assert_array_equal(
                np.asarray(getattr(r, name)), np.asarray(getattr(ref, name))
            )
        np.testing.assert_array_equal(np.asarray(r.history_f), np.asarray(ref.history_f))
    shrinks = []
    for i, x0 in enumerate(_STARTS):
        fi = lambda x, i=i: noisy_or_quad(x, _W[i])
        res, hist, _ = _scipy(fi, x0, adaptive=True, maxfev=600)
        assert (int(ref.n_evals[i]), int(ref.n_iters[i])) == (res.nfev, res.nit)
        np.testing.assert_allclose(np.asarray(ref.history_f[i, : len(hist)]), hist, rtol=1e-10)
        shrinks.append(_scipy_calls(fi, x0, adaptive=True, maxfev=600)[2])
    assert min(shrinks) == 0 < max(shrinks)  # a mix of searches that shrink and that do not


def test_queue_longer_than_lanes_with_batched_args():
    """9 problems (a batched pytree arg and a shared one) through 2 lanes: every start gives
    what it gives alone, in x0's order."""
    rng = np.random.default_rng(3)
    c = jnp.asarray(rng.normal(size=(9, 3)))
    scale = jnp.asarray(rng.uniform(0.5, 2.0, size=9))
    x0 = rng.normal(size=(9, 3))
    g = lambda x, p, s: p["scale"] * s * rosen(x - p["c"])
    args = ({"c": c, "scale": scale}, 2.0)
    r = nelder_mead(g, x0, *args, args_in_axes=(0, None), lanes=2, max_evals=500)
    for i in range(9):
        one = nelder_mead(g, x0[i : i + 1], {"c": c[i : i + 1], "scale": scale[i : i + 1]},
                          2.0, args_in_axes=(0, None), max_evals=500)  # fmt: skip
        np.testing.assert_array_equal(np.asarray(r.simplex[i]), np.asarray(one.simplex[0]))
        assert int(r.n_evals[i]) == int(one.n_evals[0])
        assert int(r.n_iters[i]) == int(one.n_iters[0])
    assert len(set(np.asarray(r.n_evals).tolist())) > 1  # searches of different lengths


def test_lanes_under_jit_and_vmap():
    x0, c = jnp.zeros((5, 2)), jnp.arange(10.0).reshape(5, 2)
    ref = nelder_mead(sphere_c, x0, c)
    r = jax.jit(lambda x0, c: nelder_mead(sphere_c, x0, c, lanes=2))(x0, c)
    np.testing.assert_array_equal(np.asarray(r.simplex), np.asarray(ref.simplex))
    r = jax.vmap(lambda c: nelder_mead(sphere_c, x0, c, lanes=3))(jnp.stack([c, c + 1.0]))
    np.testing.assert_array_equal(np.asarray(r.simplex[0]), np.asarray(ref.simplex))
    np.testing.assert_array_equal(np.asarray(r.n_evals[0]), np.asarray(ref.n_evals))


@pytest.mark.parametrize("lanes", [0, -2, 2.5, True, "4"])
def test_bad_lanes(lanes):
    with pytest.raises(ValueError, match="lanes"):
        nelder_mead(rosen, np.zeros((3, 2)), lanes=lanes)
