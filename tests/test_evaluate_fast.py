"""`jg.evaluate`'s loop kernels (jaxgait/_gait/sample_sums.py, jaxgait/_gait/feasibility.py) against
the readable, vectorised form (tests/oracles/evaluate_reference.py): every field, to
rounding; traces on request; derivatives; what a jitted caller computes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracles import evaluate_reference as er

import jaxgait as jg
from jaxgait._gait.constraints import violation
from jaxgait._gait.evaluation import TRACE_FIELDS
from jaxgait._gait.feasibility import END_POINTS, grid_traces, judge
from jaxgait._gait.terms import gait_penalties, prepare
from jaxgait._runtime.jit import one_gait_jit

CK, RK = jg.hydroid("ck"), jg.hydroid("rk")
ON, OFF = jg.hydroid_actuators(True), jg.hydroid_actuators(False)
KNEES = {"ck": CK, "rk": RK}
BOOL = ("feasible", "active")


def gaits(robot, n=12, seed=0):
    """Starting gaits perturbed by 1 % to 30 % (feasible and infeasible ones), plus a
    period below T_MIN, a hip out of reach and angles beyond the exact sin/cos range."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.2, 1.4, n)
    p0 = np.stack([np.asarray(jg.initial_params(robot, s)) for s in v])
    scale = np.geomspace(0.01, 0.3, n)[:, None]
    p = p0 * (1 + scale * rng.normal(size=p0.shape))
    p[0, 15] = 1e-3
    p[1, 1] += 0.5
    p[2, 9:15] = 1e6
    return jnp.asarray(p), jnp.asarray(v)


def reference(robot, act, cons, p, v, n=33, dense=True, jom=False, el=False):
    f = lambda p, v: er.evaluate_jit(robot, act, cons, p, v, n_samples=n, dense=dense,
                                     joule_on_motor=jom, electrical=el)  # fmt: skip
    return jax.vmap(f)(p, v)


def assert_same(ev, ref, rtol=1e-11):
    for name in ev._fields:
        a, b = getattr(ev, name), getattr(ref, name)
        if a is None:
            assert name in TRACE_FIELDS
            continue
        if name in BOOL:
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:
            np.testing.assert_allclose(a, b, rtol=rtol, atol=1e-10, err_msg=name)


@pytest.mark.parametrize("margin", [0.0, 0.05])
@pytest.mark.parametrize("cons", ["paper", "physical"])
@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_evaluate_equals_the_reference(knee, cons, margin):
    robot, c = KNEES[knee], jg.constraint_set(cons, margin=margin)
    p, v = gaits(robot, seed=len(knee + cons))
    ev = jax.vmap(lambda p, v: jg.evaluate(robot, ON, p, v, constraints=c))(p, v)
    ref = reference(robot, ON, c, p, v)
    assert_same(ev, ref)
    assert not np.any(np.asarray(ev.feasible[:3]))  # the three broken gaits
    assert np.all(np.isfinite(np.asarray(ev.penalized)))


@pytest.mark.parametrize("dense, criterion", [(False, "supply"), (True, "C_motor")])
@pytest.mark.slow
def test_options_equal_the_reference(dense, criterion):
    joule_on_motor, electrical = jg.CRITERIA[criterion]
    c = jg.constraint_set("physical", margin=0.05)
    p, v = gaits(RK, n=6, seed=1)
    ev = jax.vmap(lambda p, v: jg.evaluate(RK, ON, p, v, 17, c, dense=dense,
                                           criterion=criterion))(p, v)  # fmt: skip
    assert_same(ev, reference(RK, ON, c, p, v, 17, dense, joule_on_motor, electrical))


@pytest.mark.slow
def test_scalars_without_traces_are_the_same():
    p, v = gaits(CK, n=52, seed=2)  # the README's batch size: its program, with traces
    full = jg.evaluate_many(CK, OFF, p, v)
    bare = jg.evaluate_many(CK, OFF, p, v, traces=False)
    for name in full._fields:
        if name in TRACE_FIELDS:
            assert getattr(bare, name) is None and getattr(full, name) is not None
        else:
            np.testing.assert_array_equal(getattr(bare, name), getattr(full, name), name)
    one = jg.evaluate(CK, OFF, p[3], v[3], traces=False)
    assert one.q is None and one.criterion.shape == ()
    np.testing.assert_allclose(one.criterion, full.criterion[3], rtol=1e-14)
    # the contract's traces (docs/model.md 9) are there by default (their shapes: traced,
    # not compiled)
    n = jg.DEFAULT_SAMPLES
    ev = jax.eval_shape(lambda p, v: jg.evaluate(CK, OFF, p, v), p[3], v[3])
    assert ev.t.shape == (n,) and ev.q.shape == (n, 7) and ev.torque.shape == (n, 6)
    assert ev.force.shape == (n, 3) and ev.zmp.shape == (n,)


def test_flags_must_be_booleans():
    p = jg.initial_params(CK, 0.8)
    for flag in ("traces", "dense"):
        with pytest.raises(ValueError, match=f"{flag} must be True or False, got 'yes'"):
            jg.evaluate(CK, ON, p, 0.8, **{flag: "yes"})
    with pytest.raises(ValueError, match="criterion must be one of .* got 'yes'"):
        jg.evaluate_many(CK, ON, p[None], jnp.ones(1), criterion="yes")
    with pytest.raises(ValueError, match="traces must be True or False, got 1"):
        jg.evaluate_many(CK, ON, p[None], jnp.ones(1), traces=1)


@pytest.mark.slow  # the slowest derivative check: forward mode through the vectorised samples
def test_derivatives_equal_the_reference():
    """Derivatives of the loop kernels' results (their rules: forward mode through the
    vectorised samples) against forward mode through the reference: w.r.t. p (C, C_E
    and a constraint's minimum over `END_POINTS`) and w.r.t. a robot parameter (C)."""
    c = jg.constraint_set("physical", margin=0.05)
    p, v = gaits(RK, n=5, seed=3)
    p, v = p[3], v[3]

    def pick(ev):
        return jnp.stack([ev.criterion, ev.penalized, ev.psi_min_ends[5]])

    fast = lambda p, m: pick(jg.evaluate(RK.replace(thigh_mass=m), ON, p, v, 9, c))  # noqa: E731
    ref = lambda p, m: pick(
        er.evaluate(RK.replace(thigh_mass=m), ON, c, p, v, 9, True, False, False)
    )  # noqa: E731

    # one program per path, a jvp with the tangents as arguments: w.r.t. p and the thigh's
    # mass (the robot's tangents go through the same rule), called once per Jacobian
    # column (a jvp compiles in about 0.6x the time of a jacfwd: benchmarks/NOTES.md 32)
    def jacobian(f):
        jvp = one_gait_jit(lambda p, m, dp, dm: jax.jvp(f, (p, m), (dp, dm))[1])
        m, zero = RK.thigh_mass, jnp.zeros_like(RK.thigh_mass)
        cols = [jvp(p, m, e, zero) for e in jnp.eye(16)]
        return np.stack([np.asarray(c) for c in cols], axis=1), np.asarray(
            jvp(p, m, jnp.zeros(16), jnp.ones_like(m))
        )

    (gp, gm), (wp, wm) = (jacobian(f) for f in (fast, ref))
    assert gp.shape == wp.shape == (3, 16) and np.all(np.isfinite(gp))
    np.testing.assert_allclose(gp, wp, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(gm[0], wm[0], rtol=1e-8)


def _while_loops(f, *args):
    return jax.jit(f).lower(*args).as_text().count("stablehlo.while")


def test_a_jitted_caller_computes_what_it_uses():
    """Under jit, `.criterion` alone runs the sample loop only and `.feasible` the check
    grid's loop (not the traces, nor the other loops): counted in the program jax hands
    to XLA (jax has already removed the loops whose results are not used)."""
    p, v = gaits(CK, n=4, seed=4)

    def field(name):
        return jax.vmap(lambda p, v: getattr(jg.evaluate(CK, ON, p, v), name))

    # the step's own loops (the legs' inverse geometry: Newton's iterations)
    step = _while_loops(jax.vmap(lambda p, v: prepare(CK, p, v)[0].a), p, v)
    assert _while_loops(field("criterion"), p, v) == step + 1
    assert _while_loops(field("penalized"), p, v) == step + 1
    assert _while_loops(field("feasible"), p, v) == step + 1
    every = jax.vmap(lambda p, v: jg.evaluate(CK, ON, p, v))
    assert _while_loops(every, p, v) == step + 3  # the sums, the grid's worst and minima


@pytest.mark.slow
def test_check_feasible_equals_the_vectorised_grid():
    c = jg.constraint_set("physical")
    p, v = gaits(RK, n=6, seed=5)

    def vectorised(p, v, n_uniform=2001):
        step, T_raw, p_finite = prepare(RK, p, v)
        s = jnp.concatenate([jnp.linspace(0.0, 1.0, n_uniform), jnp.asarray(END_POINTS)])
        psi_min = jnp.min(grid_traces(RK, c, step, s), axis=0)
        imp, end, _, ang = gait_penalties(RK, c, step, T_raw)
        worst = jnp.max(violation("ssp", psi_min, c.active))
        return judge(c, step, T_raw, p_finite, ang, worst, imp, end)

    fast = jax.vmap(lambda p, v: jg.check_feasible(RK, ON, p, v))(p, v)
    ref = jax.jit(jax.vmap(vectorised))(p, v)
    # the check refines each row's minimum between its 2,001 samples where it still holds:
    # never more lenient than those samples, the verdict of a 20x finer grid, and its
    # violation to the 2,001 points' resolution (a violated minimum is not refined)
    assert not np.any(np.asarray(fast[0]) & ~np.asarray(ref[0]))
    assert np.all(np.asarray(fast[1]) >= np.asarray(ref[1]) * (1 - 1e-11))
    fine = jax.jit(jax.vmap(lambda p, v: vectorised(p, v, 40001)))(p, v)
    np.testing.assert_array_equal(fast[0], fine[0])
    sane = np.asarray(fine[1]) < 100  # (beyond: the ZMP's 1/Fz where Fz crosses 0)
    np.testing.assert_allclose(np.asarray(fast[1])[sane], np.asarray(fine[1])[sane], rtol=2e-2,
                               atol=1e-6)  # fmt: skip
