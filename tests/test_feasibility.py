"""Feasibility on any grid (docs/model.md §7): the end conditions of the swing heel and toe, the
check grid refined towards both ends, `max_violation`, and `jg.check_feasible`, against
independent computations (foot heights from `jg.points`, finite differences)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    CK,
    KNEES,
    ON,
    RK,
    central_fd,
    generic_params,
    penalized_derivatives,
    penalized_value,
    reference_gradients,
    reference_values,
)

import jaxgait as jg
from jaxgait._gait.constraints import END_SCALE, ROWS

TOL = -1e-9

# jg.initial_params(CK, 1.0) moved (along the gradient of the toe's lift-off velocity) so
# that the swing toe leaves the ground at -6 mm/s: it is below the ground from t/T = 0 to
# t/T = 9.7e-4 (7e-7 m deep), between the samples of the 8x grid (spacing 1/256).
DIP = np.array([-0.1643263215249782, 0.7177643438864119, 0.14900009396188088,
                1.0138738760476222, 0.33374436800857316, 3.1032615775660366,
                -1.32993715783512, 0.1406662774, 1.350485403, 3.849431909, -4.163180146,
                0.283937024, -5.020734873, 0.821031513, 0.3595372698,
                0.481936734373514])  # fmt: skip


def foot_heights(robot, p, v, s):
    """(heel, toe) heights [m] of the swing foot at s = t/T, from jg.points (public API)."""
    step = jg.build_step(robot, jnp.asarray(p), v)
    q, _, _ = jg._gait.step.sample(step, jnp.asarray(s))

    def one(qq):
        pts = jg.points(robot, jg.ssp_coordinates(robot, qq)[0])
        return pts["heel5"][1], pts["toe5"][1]

    h, t = jax.vmap(one)(q)
    return np.asarray(h), np.asarray(t)


def old_verdict(ev):
    """The 8x check before the end conditions: SSP traces on the samples and the uniform
    8x grid, the impact conditions of the physical set, the reach."""
    act = np.asarray(ev.active)
    return bool(
        np.all(np.asarray(ev.psi_min_dense)[act] >= TOL)
        and np.all(np.asarray(ev.impact_psi) >= TOL)
        and float(ev.out_of_reach) == 0.0
    )


def test_the_table_defines_the_public_lists():
    """Names, counts, scales and masks come from one table."""
    assert jg.SSP_CONSTRAINTS == tuple(r.name for r in ROWS if r.where == "ssp")
    assert jg.IMPACT_CONSTRAINTS == tuple(r.name for r in ROWS if r.where == "impact")
    assert jg.END_CONSTRAINTS == tuple(r.name for r in ROWS if r.where == "end")
    assert (len(jg.SSP_CONSTRAINTS), len(jg.IMPACT_CONSTRAINTS), len(jg.END_CONSTRAINTS)) == (
        13, 5, 6)  # fmt: skip
    paper, phys = jg.constraint_set("paper"), jg.constraint_set("physical")
    for where, n_paper, n_phys in (("ssp", 7, 11), ("impact", 0, 5), ("end", 4, 4)):
        assert int(paper.mask(where).sum()) == n_paper
        assert int(phys.mask(where).sum()) == n_phys
    # the step-length and hip-height rows: on where prescribed, in either set, each alone
    for name in ("paper", "physical"):
        assert int(jg.constraint_set(name, step_length=0.4).mask("end").sum()) == 6
        n = 7 if name == "paper" else 11
        for kw, k in ((dict(hip_min=0.7), 1), (dict(hip_max=0.9), 1),
                      (dict(hip_min=0.7, hip_max=0.9), 2)):  # fmt: skip
            assert int(jg.constraint_set(name, **kw).mask("ssp").sum()) == n + k
    both = jg.stack([paper, phys])
    np.testing.assert_array_equal(both.mask("ssp"), np.stack([paper.active, phys.active]))
    np.testing.assert_allclose(jg.constraint_set("paper", margin=0.5).shift("end"),
                               0.5 * END_SCALE)  # fmt: skip


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_end_conditions_are_the_foot_velocities(knee):
    """end_psi = [dz/dt heel, toe at 0+, -dz/dt heel, toe at T-] against one-sided
    second-order differences of the heights from jg.points, on starting gaits and the
    dip gait."""
    robot = KNEES[knee]
    cases = [(np.asarray(jg.initial_params(robot, v)), v) for v in (0.3, 0.8, 1.3)]
    cases.append((DIP, 1.0))
    for p, v in cases:
        ev = jg.evaluate(robot, ON, p, v, dense=False)
        T = float(ev.period)
        h = 1e-5
        s0, s1 = np.array([0.0, h, 2 * h]), np.array([1.0, 1 - h, 1 - 2 * h])
        d = lambda z: (-3 * z[0] + 4 * z[1] - z[2]) / (2 * h * T)  # noqa: E731
        (h0, t0), (h1, t1) = foot_heights(robot, p, v, s0), foot_heights(robot, p, v, s1)
        fd = np.array([d(h0), d(t0), d(h1), d(t1)])  # d/dt at 0+, and -d/dt at T-
        np.testing.assert_allclose(ev.end_psi[:4], fd, atol=1e-6 * max(1, np.abs(fd).max()))


def test_dip_between_samples_is_rejected():
    """The swing toe is below the ground for t/T in (0, 9.7e-4): the old 8x check called
    the gait feasible; the end condition, the refined check grid and check_feasible do
    not, and max_violation is the end condition's, in its unit (1 cm/s)."""
    ev = jg.evaluate(CK, ON, DIP, 1.0)
    s = np.array([1e-4, 3e-4, 5e-4, 9e-4, 2e-3, 1 / 256])
    _, toe = foot_heights(CK, DIP, 1.0, s)
    assert np.all(toe[:4] < -1e-8) and np.all(toe[4:] > 0)  # the dip, independently
    assert old_verdict(ev)
    assert not bool(ev.feasible)
    toe_lift = jg.END_CONSTRAINTS.index("liftoff_toe_vz")
    assert float(ev.end_psi[toe_lift]) < -5e-3
    assert float(ev.psi_min_ends[jg.SSP_CONSTRAINTS.index("swing_toe_z")]) < -1e-8
    np.testing.assert_allclose(ev.max_violation, -ev.end_psi[toe_lift] / 0.01, rtol=1e-12)
    ok, worst = jg.check_feasible(CK, ON, DIP, 1.0)
    assert not bool(ok) and float(worst) == float(ev.max_violation)
    # both sets carry the end conditions; C_E charges them (K (exp(2|c|) - 1) T / L)
    paper = jg.evaluate(CK, ON, DIP, 1.0, constraints="paper")
    assert not bool(paper.feasible) and float(paper.penalized) > 1e4 + float(paper.criterion)


def test_zero_end_velocity_counts_as_satisfied():
    """A gait ending at rest (b_i1 = 0) lands with dz/dt = 0 exactly: the touch-down
    conditions are 0 and hold (the tolerance -1e-9)."""
    p = np.array(jg.initial_params(CK, 0.6))
    p[3:9] = 0.0
    ev = jg.evaluate(CK, ON, p, 0.6, dense=False)
    td = [jg.END_CONSTRAINTS.index(n) for n in ("touchdown_heel_vz", "touchdown_toe_vz")]
    assert np.all(np.abs(np.asarray(ev.end_psi)[td]) < 1e-12)


def gaits():
    """Starting gaits of both knees and perturbations of them, feasible and not (some
    violate only near the ends), and the dip gait."""
    rng = np.random.default_rng(5)
    out = [(CK, DIP, 1.0)]
    for robot in (CK, RK):
        for v in np.round(np.arange(0.2, 1.41, 0.1), 2):
            p = np.asarray(jg.initial_params(robot, v))
            out.append((robot, p, v))
            for scale in (0.002, 0.01):
                out.append((robot, p * (1 + scale * rng.normal(size=16)), v))
    return out


# the constraint set is an argument (traced): one program of each for both sets
_evaluate_all = jax.jit(jax.vmap(lambda r, c, p, v: jg.evaluate(r, ON, p, v, constraints=c),
                                 (0, None, 0, 0)))  # fmt: skip
_check_all = jax.jit(jax.vmap(lambda r, c, p, v: jg.check_feasible(r, ON, p, v, c, 2001),
                              (0, None, 0, 0)))  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("cons", ["paper", "physical"])
def test_check_grid_agrees_with_2001_uniform_samples(cons):
    """feasible (the 8x grid + END_POINTS, its points alone) never passes a gait that
    check_feasible (2,001 uniform samples + END_POINTS, each row's minimum refined between
    them) refuses; max_violation is 0 exactly when feasible, and positive in
    check_feasible wherever it is in evaluate."""
    cases = gaits()
    robots = jg.stack([r for r, _, _ in cases])
    ps = jnp.asarray(np.stack([p for _, p, _ in cases]))
    vs = jnp.asarray([v for _, _, v in cases])
    c = jg.constraint_set(cons)
    ev = _evaluate_all(robots, c, ps, vs)
    ok, worst = _check_all(robots, c, ps, vs)
    feas, ok = np.asarray(ev.feasible), np.asarray(ok)
    assert not np.any(ok & ~feas)  # refined between the samples: never more lenient
    assert 5 < ok.sum() < ok.size  # both verdicts occur
    assert np.all((np.asarray(ev.max_violation) == 0) == feas)
    assert np.all((np.asarray(worst) == 0) == ok)
    # how far an infeasible gait is off is each grid's own estimate: a violation decided
    # on the 2,001 points is not always refined, and a trace steep near Fz = 0 (the ZMP's
    # 1/Fz) puts the 8x grid's nodes up to 13 % deeper; both say infeasible
    w, e = np.asarray(worst), np.asarray(ev.max_violation)
    assert np.all((w > 0) >= (e > 0))
    # violations of under one unit: the check's within 1 % of the 8x grid's or deeper
    # (0.1 % shallower measured, where a violated minimum is left at the 2,001 points')
    small = e < 1.0
    bad = small & ~(w >= e * (1 - 1e-2) - 1e-12)
    assert small.sum() >= 3 and not bad.any(), (small.sum(), w[bad], e[bad])


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_gradient_with_the_end_conditions_active(knee):
    """jax.grad of C_E (the fast objective) where an end condition is violated: central
    differences, forward mode and the reference path agree, on the dip gait's p (with RK
    knees its toe lifts off at -1 mm/s). The programs (tests/helpers.py) take the robot
    as an argument: one compile serves both knees and tests/test_fast_gradients.py."""
    robot = KNEES[knee]
    p, v = jnp.asarray(DIP), 1.0
    cons = jg.constraint_set("physical", margin=0.05)
    args = (robot, ON, cons, v)
    assert float(jnp.min(reference_values(p, *args)[1])) < 0  # an end condition violated
    g, jf = (np.asarray(a) for a in penalized_derivatives(p, *args)[:2])
    fd = central_fd(lambda q: float(penalized_value(q, *args)), p,
                    1e-6 * np.maximum(np.abs(np.asarray(p)), 0.1))  # fmt: skip
    scale = np.max(np.abs(g))
    assert np.max(np.abs(g - fd)) < 1e-5 * scale
    np.testing.assert_allclose(jf, g, atol=1e-12 * scale)
    np.testing.assert_allclose(reference_gradients(p, *args)[1], g, atol=1e-10 * scale)


def test_objective_is_one_cached_function():
    """jg.objective returns the same object per configuration (jg.nelder_mead hashes f),
    equal to jg.penalized."""
    f = jg.objective(33)
    assert f is jg.objective(33) and f is jg.objective()
    assert f is not jg.objective(33, criterion="C_imp")
    assert repr(jg.objective(33, "supply")) == "jaxgait.objective(n_samples=33, criterion='supply')"
    assert hash(f) == hash(jg.objective(33))
    cons = jg.constraint_set("physical", margin=0.05)
    p = generic_params(RK, 0.7)  # the penalty's rounding is smooth here (helpers)
    ref = jg.penalized(RK, ON, p, 0.7, constraints=cons)
    # the same function: f called eagerly runs the scalar form, jg.penalized on one gait
    # the array form (docs/dynamics.md), which round differently
    np.testing.assert_allclose(f(p, RK, ON, cons, 0.7), ref, rtol=1e-11)
    with pytest.raises(ValueError, match="n_samples"):
        jg.objective(32)
    with pytest.raises(ValueError, match="criterion must be one of 'C', .* got 'C_E'"):
        jg.objective(33, criterion="C_E")
    with pytest.raises(ValueError, match="n_uniform"):
        jg.check_feasible(CK, ON, p, 0.7, n_uniform=1)


def test_check_feasible_finds_a_dip_between_its_points():
    """A bound placed between a trace's true extremum (a fine scan's) and its extremum on
    the check's own points: the points alone pass it, `check_feasible` (each row's
    minimum refined between the points) does not, by the excess, at the scan's place."""
    from jaxgait._gait.feasibility import check_lows, grid_worst
    from jaxgait._gait.terms import prepare
    from jaxgait._solvers.dips import _traces_at

    act, v = jg.hydroid_actuators(False), 1.0
    p = jnp.asarray(jg.initial_params(CK, v, False, "paper"))
    k = list(jg.SSP_CONSTRAINTS).index("hip_height_min")  # (its value: the hip's height)
    fine = np.linspace(0.0, 1.0, 200001)
    hip = np.asarray(_traces_at(CK, jg.constraint_set("paper"), p, v, jnp.asarray(fine)))[:, k]
    n = 101
    on_grid = np.asarray(_traces_at(CK, jg.constraint_set("paper"), p, v,
                                    jnp.asarray(np.linspace(0.0, 1.0, n))))[:, k]  # fmt: skip
    top, top_grid = hip.max(), on_grid.max()
    assert top - top_grid > 1e-7  # the points miss the hip's highest by this much
    bound = top - 0.5 * (top - top_grid)
    cons = jg.constraint_set("paper", hip_max=bound)
    ok, viol = jg.check_feasible(CK, act, p, v, cons, n_uniform=n)
    assert not bool(ok)
    np.testing.assert_allclose(float(viol), (top - bound) / 0.01, rtol=1e-4)
    step, _, _ = prepare(CK, p, v)
    plain = grid_worst(step.a, step.b, 1.0 / step.period, CK, cons, (("uniform", n), ("ends",)))
    assert float(plain) == 0.0  # the grid's points alone: feasible
    _, _, low, at = check_lows(CK, cons, p, v, n)
    assert abs(float(at[k + 1]) - fine[np.argmax(hip)]) < 1e-4
    np.testing.assert_allclose(float(low[k + 1]), bound - top, rtol=1e-4)
