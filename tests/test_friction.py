"""Friction models beyond the constant Coulomb term (jaxgait/_model/friction.py,
docs/friction.md): values against their definitions, the study's model as the zero
limit, the gear-train efficiencies, derivatives against central differences on either
side of a velocity zero crossing, and the errors a bad coefficient gets."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgait._model.friction import Friction, extra_power, gear_loads

RNG = np.random.default_rng(0)
TORQUE, RATE = RNG.normal(0, 20, 6), RNG.normal(0, 2, 6)


def test_zero_coefficients_are_the_studys_model():
    assert np.all(np.asarray(extra_power(Friction(), TORQUE, RATE)) == 0.0)


def test_the_load_term_charges_driving_and_driven_power_differently():
    f = Friction(load=0.2, load_back=0.05)
    got = np.asarray(extra_power(f, TORQUE, RATE))
    power = TORQUE * RATE
    want = np.where(power >= 0, 0.2, 0.05) * np.abs(power)
    assert np.max(np.abs(got - want)) < 1e-12 and np.all(got >= 0)


def test_the_stribeck_term_falls_from_the_static_level():
    """(Cst - Cs) exp(-(w / v)^2) |w|: 0 at rest, largest at |w| = v / sqrt 2, below
    1e-6 of the excess times |w| beyond 4 v."""
    f = Friction(static_excess=3.0, stribeck_speed=0.2)
    w = np.linspace(-2, 2, 4001)
    p = np.asarray(jax.vmap(lambda x: extra_power(f, jnp.zeros(6), jnp.full(6, x))[0])(w))
    assert p[2000] == 0.0 and np.all(p >= 0)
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
