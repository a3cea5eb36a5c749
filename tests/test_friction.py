"""Friction models beyond the constant Coulomb term (jaxgait/_model/friction.py,
docs/friction.md): values against their definitions, the study's model as the zero
limit, the gear-train efficiencies, derivatives against central differences on either
side of a velocity zero crossing, and the errors a bad coefficient gets."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgait._model.friction import (
    POWER_SMOOTHING,
    RATE_SMOOTHING,
    Friction,
    extra_power,
    gear_loads,
)

RNG = np.random.default_rng(0)
TORQUE, RATE = RNG.normal(0, 20, 6), RNG.normal(0, 2, 6)


def test_zero_coefficients_are_the_studys_model():
    assert np.all(np.asarray(extra_power(Friction(), TORQUE, RATE)) == 0.0)


def test_the_load_term_charges_driving_and_driven_power_differently():
    """mu |P| driving, mu_back |P| driven (P = Gamma dtheta), to within the smoothing of
    the kink (mu x POWER_SMOOTHING) where |P| is well above it."""
    f = Friction(load=0.2, load_back=0.05)
    got = np.asarray(extra_power(f, TORQUE, RATE))
    power = TORQUE * RATE
    want = np.where(power >= 0, 0.2, 0.05) * np.abs(power)
    assert np.all(np.abs(power) > 0.1)  # W: away from the smoothed kink (tanh saturated)
    assert np.max(np.abs(got - want)) <= 0.2 * POWER_SMOOTHING and np.all(got >= 0)


def test_the_stribeck_term_falls_from_the_static_level():
    """(Cst - Cs) exp(-(w / v)^2) |w|: 0 at rest, largest at |w| = v / sqrt 2, below
    1e-6 of the excess times |w| beyond 4 v."""
    f = Friction(static_excess=3.0, stribeck_speed=0.2)
    w = np.linspace(-2, 2, 4001)
    p = np.asarray(jax.vmap(lambda x: extra_power(f, jnp.zeros(6), jnp.full(6, x))[0])(w))
    assert abs(p[2000]) < 1e-15 and np.all(p >= -1e-15)
    exact = 3.0 * np.exp(-((w / 0.2) ** 2)) * np.abs(w)
    assert np.max(np.abs(p - exact)) <= 3.0 * RATE_SMOOTHING  # the smoothed kink at rest
    assert abs(abs(w[np.argmax(p)]) - 0.2 / np.sqrt(2)) < 1e-3
    far = np.abs(w) > 0.8
    assert np.all(p[far] <= 1e-6 * 3.0 * np.abs(w[far]))


def test_gear_efficiencies_give_the_loads():
    mu, mu_back = gear_loads(0.8, 0.7)
    out = 100.0  # W delivered at the joint while driving: the input is out / 0.8
    assert abs(mu * out - (out / 0.8 - out)) < 1e-12
    assert abs(mu_back - 0.3) < 1e-15
    with pytest.raises(ValueError, match=r"efficiency_driving must be in \(0, 1\], got 1.2"):
        gear_loads(1.2, 0.7)


def test_derivatives_match_differences_on_both_sides_of_a_velocity_crossing():
    """The extra power as a function of the rate of one joint that crosses zero: forward
    mode agrees with central differences at every point off the kink, on both sides."""
    f = Friction(load=0.15, load_back=0.4, static_excess=2.0, stribeck_speed=0.3)
    torque = jnp.asarray(TORQUE)
    g = lambda w: extra_power(f, torque, jnp.asarray(RATE).at[1].set(w))[1]
    h = 1e-6
    for w in (-0.5, -0.05, -1e-3, 1e-3, 0.05, 0.5):
        fd = (float(g(w + h)) - float(g(w - h))) / (2 * h)
        assert abs(float(jax.grad(g)(w)) - fd) < 1e-6 * max(1.0, abs(fd)), w


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(load=-0.1), r"Friction.load must be >= 0, got -0.1"),
        (dict(load_back=np.full(6, np.nan)), "Friction.load_back must be finite"),
        (dict(stribeck_speed=0.0), r"Friction.stribeck_speed must be > 0"),
        (dict(static_excess=np.ones(5)), r"static_excess must have shape \(..., 6\)"),
    ],
)
def test_bad_coefficients_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Friction(**kwargs)


# --------------------------------------------------------------------------------------
# The models in the criterion: Actuators.friction


from oracles import evaluate_reference as er  # noqa: E402
from oracles.directional import check_directional  # noqa: E402
from oracles.generic_gaits import GAITS  # noqa: E402

import jaxgait as jg  # noqa: E402

ROBOT = jg.hydroid("ck")
P = jnp.asarray(jg.initial_params(ROBOT, 1.0, True, "physical"))  # the stored optimum
# a gait with slack (no constraint active, no rate zero over an interval): two codes' rounding
# and central differences see smooth functions there (tests/oracles/generic_gaits.py)
PG = jnp.asarray(GAITS[("ck", True, "physical")][1.0])
GEAR = Friction(load=0.15, load_back=0.3, static_excess=0.8, stribeck_speed=0.3)
BASE = jg.hydroid_actuators(True)


def test_zero_coefficients_leave_the_criterion_bit_for_bit():
    a0 = BASE.replace(friction=Friction())
    ev, ev0 = jg.evaluate(ROBOT, BASE, P, 1.0), jg.evaluate(ROBOT, a0, P, 1.0)
    for k in ("criterion", "penalized", "joule", "coulomb", "viscous"):
        assert float(getattr(ev0, k)) == float(getattr(ev, k)), k
    assert float(ev0.transmission) == 0.0 == float(ev.transmission)


def test_the_transmission_term_is_the_readable_references():
    """`jg.evaluate` (the sample loops) against tests/oracles/evaluate_reference.py (the
    vectorised samples and `extra_power` on the wrench), every energy field."""
    act = BASE.replace(friction=GEAR)
    cons = jg.constraint_set("physical")
    ev = jg.evaluate(ROBOT, act, PG, 1.0)
    ref = er.evaluate(ROBOT, act, cons, PG, 1.0, jg.DEFAULT_SAMPLES, True, False, False)
    for k in ("criterion", "penalized", "joule", "coulomb", "viscous", "transmission"):
        a, b = float(getattr(ev, k)), float(getattr(ref, k))
        assert abs(a - b) <= 1e-10 * max(1.0, abs(b)), (k, a, b)
    base = jg.evaluate(ROBOT, BASE, PG, 1.0)
    assert float(ev.transmission) > 0.5  # J/m: the models cost something here
    assert abs(float(ev.criterion - base.criterion - ev.transmission)) < 1e-10
    assert abs(float(ev.viscous - base.viscous)) < 1e-10


def test_the_transmission_term_against_a_dense_quadrature():
    """The 33 Lobatto nodes against the trapezoid rule on 20,001 points of the same
    gait (torques from `jg.ssp_inverse_dynamics`): the kinks where a rate or a power
    crosses zero cost the nodes' rule its spectral accuracy; measured -0.14 %."""
    ev = jg.evaluate(ROBOT, BASE.replace(friction=GEAR), P, 1.0)
    step = jg.build_step(ROBOT, P, 1.0)
    s = np.linspace(0.0, 1.0, 20001)  # normalised time t / T
    t = s * float(step.period)
    q, dq, ddq = jg.sample_step(step, jnp.asarray(s))
    torque = jax.vmap(lambda a, b, c: jg.ssp_inverse_dynamics(ROBOT, a, b, c).torque)(q, dq, ddq)
    rates = dq @ np.asarray(jg.joint_matrix())[:, :7].T
    power = np.sum(np.asarray(jax.vmap(lambda g, d: extra_power(GEAR, g, d))(torque, rates)), 1)
    dense = np.trapezoid(power, t) / float(step.step_length)
    assert abs(float(ev.transmission) - dense) < 3e-3 * dense, (float(ev.transmission), dense)


def test_the_search_objective_and_its_gradient_see_the_transmission():
    """The objective with the models equals `evaluate`'s penalised criterion, and the
    derivative of what the models add (the objective with them minus without: the
    penalties' steep curvature cancels) agrees with central differences."""
    act = BASE.replace(friction=GEAR)
    cons = jg.constraint_set("physical")
    f = jg.objective(jg.DEFAULT_SAMPLES)
    val = float(f(PG, ROBOT, act, cons, 1.0))
    assert abs(val - float(jg.evaluate(ROBOT, act, PG, 1.0).penalized)) < 1e-9 * val
    added = lambda p: f(p, ROBOT, act, cons, 1.0) - f(p, ROBOT, BASE, cons, 1.0)  # noqa: E731
    # h = 1e-8: the hip's coordinates curve the losses fast here (1e-6 is 0.4 % off)
    check_directional(added, PG, seed=3)


def test_actuators_refuse_a_friction_that_is_not_one():
    with pytest.raises(ValueError, match="Actuators.friction must be a jaxgait Friction or None"):
        BASE.replace(friction=0.1)
    with pytest.raises(ValueError, match="Actuators fields must have the same shape"):
        jg.Actuators(BASE.joule, BASE.coulomb, BASE.viscous, Friction(load=np.zeros((2, 6))))


@pytest.mark.slow
def test_the_exact_optimum_with_more_friction_is_never_cheaper():
    """Extra friction only adds loss: C* with the transmission's friction >= C* without
    it, the same problem solved from the same start; both certified."""
    with_fr = BASE.replace(friction=GEAR)
    res0 = jg.solve_exact(ROBOT, BASE, P, 1.0, "physical")
    res1 = jg.solve_exact(ROBOT, with_fr, P, 1.0, "physical")
    assert res0.certified and res1.certified
    assert float(res1.criterion) >= float(res0.criterion) * (1 - 1e-9)
    # and the friction optimum's own gait costs at least C* without friction
    assert float(jg.evaluate(ROBOT, BASE, res1.p, 1.0).criterion) >= float(res0.criterion) * (
        1 - 1e-6
    )


def test_a_batch_of_actuators_with_and_without_the_models():
    """Actuators with Friction stack and batch (the zero model beside a gear model); a
    batch that mixes a Friction with None is refused, saying what to do."""
    batch = jg.stack([BASE.replace(friction=GEAR), BASE.replace(friction=Friction())])
    ev = jg.evaluate_many(ROBOT, batch, jnp.stack([PG, PG]), jnp.array([1.0, 1.0]))
    one = jg.evaluate(ROBOT, BASE.replace(friction=GEAR), PG, 1.0)
    assert abs(float(ev.criterion[0] - one.criterion)) < 1e-9 * float(one.criterion)
    assert float(ev.transmission[1]) == 0.0
    assert abs(float(ev.criterion[1] - jg.evaluate(ROBOT, BASE, PG, 1.0).criterion)) < 1e-9 * 50
    with pytest.raises(ValueError, match="give each one a Friction"):
        jg.stack([BASE.replace(friction=GEAR), BASE])
