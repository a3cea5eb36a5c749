"""Spline gait, criterion and constraints: jg.evaluate against independent checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    CK,
    GENERIC_P,
    KNEES,
    OFF,
    ON,
    RK,
    central_fd,
    generic_params,
    penalized_value,
    reference_gradients,
    reference_values,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import jaxgait as jg
from jaxgait._gait.step import _poly, build_step
from jaxgait._runtime.jit import one_gait_jit  # one gait's programs, compiled as jaxgait's own


def p_at(robot, speed=1.0):
    return jg.initial_params(robot, speed)


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_step_is_cyclic_and_continuous(knee):
    robot = KNEES[knee]
    v = 0.8
    p = p_at(robot, v)
    step = build_step(robot, p, v)
    T, L = float(step.period), float(step.step_length)
    ev = jg.evaluate(robot, ON, p, v)
    # q(T) = relabel(q(0)), and ev.t runs from 0 to T
    np.testing.assert_allclose(ev.q[-1], jg.relabel(ev.q[0]), atol=1e-12)
    assert float(ev.t[0]) == 0.0 and abs(float(ev.t[-1]) - T) < 1e-15
    # dq(0+) = relabel(impact(q(T), dq(T-)))
    imp = jg.impact(robot, ev.q[-1], ev.dq[-1])
    np.testing.assert_allclose(ev.dq[0], jg.relabel(imp.dX[:7]), atol=1e-10)
    # C0, C1, C2 at s = 1/2: both pieces agree there
    fa = _poly(step.a, jnp.array(0.5))
    fb = _poly(step.b, jnp.array(0.5))
    np.testing.assert_allclose(fa[0], fb[0], atol=1e-12)
    np.testing.assert_allclose(fa[1], -fb[1], atol=1e-11)
    np.testing.assert_allclose(fa[2], fb[2], atol=1e-10)
    # swing foot flat on the ground at both ends, at -L then +L; support foot at rest
    for i, x_sole in ((0, -L), (-1, L)):
        X, _ = jg.ssp_coordinates(robot, ev.q[i])
        pts = jg.points(robot, X)
        for name in ("heel5", "toe5", "sole5"):
            assert abs(float(pts[name][1])) < 1e-12, (i, name)
        np.testing.assert_allclose(pts["sole5"][0], x_sole, atol=1e-12)
    assert np.all(ev.q[:, 0] == 0) and np.all(ev.dq[:, 0] == 0) and np.all(ev.ddq[:, 0] == 0)
    # the start posture puts the hip at (xH0, zH0)
    X0, _ = jg.ssp_coordinates(robot, ev.q[0])
    np.testing.assert_allclose(X0[7:9], p[:2], atol=1e-12)


def test_zero_actuator_coefficients_give_zero_criterion():
    zero = jg.Actuators(joule=np.zeros(6), coulomb=np.zeros(6), viscous=np.zeros(6))
    for robot in KNEES.values():
        ev = jg.evaluate(robot, zero, p_at(robot), 1.0)
        assert float(ev.criterion) == 0.0


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_coulomb_term_equals_total_variation(knee):
    """With only Cs, C = sum_j Cs_j TV(theta_j) / L, TV from a dense sampled trajectory."""
    robot = KNEES[knee]
    cs = np.array([1.608, 1.26, 2.204, 2.204, 1.26, 1.608])
    only_cs = jg.Actuators(joule=np.zeros(6), coulomb=cs, viscous=np.zeros(6))
    for v in (0.5, 1.0, 1.3):
        p = p_at(robot, v)
        ev = jg.evaluate(robot, only_cs, p, v)
        step = build_step(robot, p, v)
        s = jnp.linspace(0.0, 1.0, 200_001)
        q, _, _ = jg._gait.step.sample(step, s)
        theta = np.asarray(jg.joint_angles(q))
        tv = np.sum(np.abs(np.diff(theta, axis=0)), axis=0)
        expected = np.sum(cs * tv) / float(ev.step_length)
        np.testing.assert_allclose(ev.criterion, expected, rtol=1e-8)


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_quadrature_converges(knee):
    """At the default n, doubling the intervals changes C by < 1e-4 relative."""
    robot = KNEES[knee]
    for act in (ON, OFF):
        for v in (0.4, 1.0, 1.4):
            p = p_at(robot, v)
            n = jg.DEFAULT_SAMPLES
            ev = jg.evaluate(robot, act, p, v, n)
            assert bool(ev.feasible)
            # (C alone: no traces, no check grid, so the finer grids compile small programs)
            c2, c4 = (jg.evaluate(robot, act, p, v, k * n - k + 1, dense=False,
                                  traces=False).criterion for k in (2, 4))  # fmt: skip
            assert abs(ev.criterion - c2) < 1e-4 * abs(c2)
            assert abs(c2 - c4) < 1e-6 * abs(c4)


def rel_err(a, b):
    return float(jnp.linalg.norm(a - b) / jnp.maximum(jnp.linalg.norm(b), 1e-300))


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_gradients_match_finite_differences(knee):
    """Reverse-mode gradients of C and C_E (the reference path) against central
    differences; one compiled program per quantity for both knees (tests/helpers.py)."""
    args = (KNEES[knee], ON, jg.constraint_set("physical"), 1.0)
    p0 = jnp.asarray(GENERIC_P)  # a generic gait: the stored optima sit on kinks
    key = jax.random.PRNGKey(0)
    h = 1e-5 * jnp.maximum(jnp.abs(p0), 0.1)
    for i in range(20):
        key, k = jax.random.split(key)
        p = p0 * (1 + 2e-3 * jax.random.normal(k, (16,)))
        g = reference_gradients(p, *args)  # rows: C, C_E
        fd = central_fd(lambda q: np.asarray(reference_values(q, *args)[0]), p, h).T
        assert rel_err(g[0], fd[0]) < 1e-6, i
        assert rel_err(g[1], fd[1]) < 1e-6, i
    # the program is jg.evaluate's criterion and penalised value
    ev = jg.evaluate(KNEES[knee], ON, p, 1.0, dense=False)
    np.testing.assert_allclose(reference_values(p, *args)[0], [ev.criterion, ev.penalized],
                               rtol=1e-12)  # fmt: skip


def test_gradients_wrt_robot_and_actuators():
    v = 1.0
    p = generic_params(RK, v)  # central differences away from the optimum's kinks

    def c_of(r1, r2, cs_scale, mass):
        robot = RK.replace(r1=r1, r2=r2, trunk_mass=mass)
        act = jg.Actuators(joule=ON.joule, coulomb=ON.coulomb * cs_scale, viscous=ON.viscous)
        return jg.evaluate(robot, act, p, v, dense=False).criterion

    args = (jnp.array(0.05), jnp.array(0.05), jnp.array(1.0), jnp.array(29.27))
    grads = one_gait_jit(jax.grad(c_of, argnums=(0, 1, 2, 3)))(*args)
    for i, g in enumerate(grads):
        h = 1e-6 * max(float(args[i]), 1.0)
        up = list(args)
        dn = list(args)
        up[i] = args[i] + h
        dn[i] = args[i] - h
        fd = (c_of(*up) - c_of(*dn)) / (2 * h)
        assert abs(g - fd) < 1e-6 * abs(fd), (i, g, fd)


@pytest.mark.slow
def test_batch_of_52_equals_single_calls():
    robots = jg.stack([CK, RK])
    acts = jg.stack([OFF, ON])
    speeds = jnp.round(jnp.arange(0.2, 1.41, 0.1), 2)
    ps = jax.vmap(lambda v: generic_params(CK, v))(speeds)  # batched == single to 1e-12
    # knees x friction x speeds, written as docs/gait.md writes it: the same program (one
    # compile in the session's cache for both)
    f = jax.vmap(jax.vmap(jax.vmap(jg.evaluate, (None, None, 0, 0)), (None, 0, None, None)),
                 (0, None, None, None))  # fmt: skip
    batch = jax.jit(f)(robots, acts, ps, speeds)
    assert batch.criterion.shape == (2, 2, 13)
    for i, r in enumerate((CK, RK)):
        for j, a in enumerate((OFF, ON)):
            for k in range(13):
                ev = jg.evaluate(r, a, ps[k], speeds[k])
                np.testing.assert_allclose(batch.criterion[i, j, k], ev.criterion, rtol=1e-12)
                # penalised values of 1e3-1e6 J/m are sums of 1e6 x exp terms, which the
                # batched and the single program fuse differently (XLA): ~1e-11 relative
                np.testing.assert_allclose(batch.penalized[i, j, k], ev.penalized, rtol=1e-10)
                assert bool(batch.feasible[i, j, k]) == bool(ev.feasible)


def test_constraint_sets_mix_in_one_batch():
    cons = jg.stack([jg.constraint_set("paper"), jg.constraint_set("physical")])
    p = p_at(CK, 1.0)
    out = jax.vmap(lambda c: jg.evaluate(CK, ON, p, 1.0, constraints=c))(cons)
    for i, name in enumerate(("paper", "physical")):
        ev = jg.evaluate(CK, ON, p, 1.0, constraints=name)
        # one gait runs the array form, the batch the scalar one; this optimum's straight
        # support leg turns their rounding into ~3e-9 (tests/test_ssp_kernel.py)
        np.testing.assert_allclose(out.penalized[i], ev.penalized, rtol=1e-8)
        np.testing.assert_array_equal(out.active[i], ev.active)
    assert int(out.active[0].sum()) == 7 and int(out.active[1].sum()) == 11


def test_paper_set_ignores_clearance():
    """The paper set drops the physical terms: same criterion, a penalty never larger."""
    p = p_at(CK, 1.0)
    ev = jg.evaluate(CK, ON, p, 1.0, constraints="physical")
    ev_paper = jg.evaluate(CK, ON, p, 1.0, constraints="paper")
    assert float(ev_paper.penalized) <= float(ev.penalized)
    np.testing.assert_allclose(ev_paper.criterion, ev.criterion, rtol=0)


@pytest.mark.parametrize("config", jg.INITIAL_CONFIGS, ids=lambda c: "-".join(map(str, c)))
def test_stored_starts_are_feasible_for_their_configuration(config):
    """Every stored entry (the friction study's optimum of its configuration) is feasible
    for that configuration on the 2,001-sample check, a "physical" one for "paper" too;
    between the stored speeds initial_params moves the nearest entry to the speed at
    constant step length (tested exactly), which is a start, not a feasible promise."""
    knee, coulomb, cons = config
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(coulomb)
    sets = ("paper", "physical") if cons == "physical" else ("paper",)
    for v in np.round(np.arange(0.2, 1.4001, 0.1), 3):
        p = jg.initial_params(robot, v, coulomb, cons)
        for cset in sets:
            ok, viol = jg.check_feasible(robot, act, p, float(v), cset)
            assert bool(ok), (config, v, cset, float(viol))
    p1, p2 = (
        jg.initial_params(robot, 1.0, coulomb, cons),
        jg.initial_params(robot, 1.04, coulomb, cons),
    )
    np.testing.assert_allclose(p2[:15], p1[:15], rtol=0)
    np.testing.assert_allclose(p2[15] * 1.04, p1[15] * 1.0, rtol=1e-14)


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
wild = st.one_of(finite, st.floats(-1e300, 1e300), st.sampled_from([0.0, -1.0, 1e-300, 5.0]))

# C_E with the robot as an argument: one compiled program for both knees, the one the
# derivative tests' central differences call (tests/helpers.py `penalized_value`: the
# code `jg.penalized` runs, with the physical set)
PHYSICAL = jg.constraint_set("physical")
_PEN = lambda p, v, r: penalized_value(p, r, ON, PHYSICAL, v)  # noqa: E731
# a batch of 2,000 gaits of one knee at 1 m/s, the robot as an argument
_PEN_BATCH = jax.jit(jax.vmap(lambda p, r: jg.penalized(r, ON, p, 1.0), (0, None)))


@pytest.mark.parametrize("knee", ["ck", "rk"])
@settings(max_examples=1500, deadline=None)
@given(p=arrays(np.float64, 16, elements=wild), v=st.floats(0.01, 10.0))
def test_penalized_criterion_is_never_nan(knee, p, v):
    value = _PEN(jnp.asarray(p), v, KNEES[knee])
    assert np.isfinite(float(value))


def test_penalized_finite_on_random_batches():
    rng = np.random.default_rng(0)
    base = np.asarray(p_at(CK, 1.0))
    for scale in (1e-2, 1.0, 1e2, 1e8):
        ps = base + scale * rng.normal(size=(2000, 16))
        for robot in KNEES.values():
            out = _PEN_BATCH(ps, robot)
            assert np.all(np.isfinite(out)), scale
    ps = np.tile(base, (2000, 1))  # (the same program: rows 4.. are the stored gait)
    ps[0, 15] = 0.0
    ps[1, 15] = -1.0
    ps[2, 0] = 5.0  # hip far out of reach
    ps[3, 3:9] = 1e6  # huge end velocities
    out = np.asarray(_PEN_BATCH(ps, CK))
    assert np.all(np.isfinite(out)) and np.all(out[:4] > 1e6) and np.all(out[4:] < 1e6)


def test_non_finite_input():
    p = np.asarray(p_at(CK, 1.0)).copy()
    p[4] = np.nan
    with pytest.raises(ValueError, match="p must be finite"):
        jg.evaluate(CK, ON, p, 1.0)
    with pytest.raises(ValueError, match="speed"):
        jg.evaluate(CK, ON, p_at(CK), float("inf"))
    with pytest.raises(ValueError, match="speed"):
        jg.evaluate(CK, ON, p_at(CK), -1.0)
    with pytest.raises(ValueError, match="n_samples"):
        jg.evaluate(CK, ON, p_at(CK), 1.0, n_samples=32)
    with pytest.raises(ValueError, match="p must have shape"):
        jg.evaluate(CK, ON, np.zeros(15), 1.0)
    with pytest.raises(ValueError, match="constraints"):
        jg.evaluate(CK, ON, p_at(CK), 1.0, constraints="strict")
    # under jit the values cannot be checked: C_E is +inf, which searches treat as worst
    assert float(_PEN(jnp.asarray(p), 1.0, CK)) == np.inf


def test_no_recompilation():
    ps = jnp.tile(p_at(CK), (2000, 1))
    _PEN_BATCH(ps, CK)
    size = _PEN_BATCH._cache_size()
    _PEN_BATCH(ps * 1.001, RK)  # new values, another knee
    assert _PEN_BATCH._cache_size() == size
    jg.evaluate(
        CK, ON, ps[0], 1.0
    )  # a concrete gait: the one-gait program (jaxgait/_runtime/jit.py)
    n = jg._gait.evaluation._evaluate_one._cache_size()
    jg.evaluate(CK, OFF, ps[1], 0.7)
    assert jg._gait.evaluation._evaluate_one._cache_size() == n


def test_evaluate_many_broadcasts_like_nested_vmap():
    robots = jax.tree.map(lambda x: x[:, None, None], jg.stack([CK, RK]))
    acts = jax.tree.map(lambda x: x[None, :, None], jg.stack([OFF, ON]))
    # the README's batch (2 x 2 x 13 gaits, the same program: one compile in the session's
    # cache), with CK's stored gaits for both knees
    speeds = jnp.round(jnp.arange(0.2, 1.41, 0.1), 2)
    ps = jax.vmap(lambda v: jg.initial_params(CK, v))(speeds)
    out = jg.evaluate_many(robots, acts, ps, speeds)
    assert out.criterion.shape == (2, 2, 13) and out.q.shape[:3] == (2, 2, 13)
    for i, r in enumerate((CK, RK)):
        for j, a in enumerate((OFF, ON)):
            for k in range(0, 13, 4):
                ev = jg.evaluate(r, a, ps[k], speeds[k])
                np.testing.assert_allclose(out.criterion[i, j, k], ev.criterion, rtol=1e-12)
                assert bool(out.feasible[i, j, k]) == bool(ev.feasible)
    with pytest.raises(ValueError, match="broadcast"):
        jg.evaluate_many(jg.stack([CK, RK]), ON, ps, speeds)
