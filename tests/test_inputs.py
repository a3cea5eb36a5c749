"""Public functions reject bad concrete inputs with a ValueError naming the argument
(and let traced ones through, as `evaluate` does); starting gaits outside the stored
table's speeds warn; Actuators.replace validates like the constructor."""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgait as jg
from jaxgait._gait.initial import ExtrapolationWarning

CK = jg.hydroid("ck")
Z7, Z9 = np.zeros(7), np.zeros(9)


def _bad(n, value, at=3):
    x = np.zeros(n)
    x[at] = value
    return x


# --------------------------------------------------------------------------------------
# initial_params


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf"), [1.0, -0.5]])
def test_initial_params_rejects_bad_speeds(speed):
    with pytest.raises(ValueError, match=r"speed must be a finite number > 0 m/s"):
        jg.initial_params(CK, speed)


def test_initial_params_rejects_text():
    with pytest.raises(ValueError, match="speed must be a real number"):
        jg.initial_params(CK, "fast")


@pytest.mark.parametrize("speed, nearest", [(3.0, "1.4"), (0.1, "0.2"), (1.45, "1.4")])
def test_initial_params_warns_outside_the_table(speed, nearest):
    assert issubclass(ExtrapolationWarning, UserWarning)
    with pytest.warns(ExtrapolationWarning, match=rf"nearest entry \({nearest} m/s\)"):
        p = jg.initial_params(CK, speed)
    np.testing.assert_array_equal(p, jg.initial_params(CK, float(nearest)))


def test_initial_params_warns_once_for_an_array_naming_the_outliers():
    with pytest.warns(ExtrapolationWarning, match=r"speed \[0\.1 2\. *\] m/s") as rec:
        p = jg.initial_params(None, np.array([0.1, 1.0, 2.0]))
    assert len(rec) == 1 and p.shape == (3, 16)


def test_initial_params_is_silent_inside_the_table_and_when_traced():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for v in (0.2, 0.7, 1.4):  # the ends included
            jg.initial_params(CK, v)
        ps = jax.vmap(lambda v: jg.initial_params(CK, v))(jnp.array([0.1, 1.0, 3.0]))
        jax.jit(jg.initial_params)(CK, -1.0)  # traced: no check, no warning
    np.testing.assert_array_equal(ps[2], jg.initial_params(CK, 1.4))


# --------------------------------------------------------------------------------------
# dynamics

CASES = {
    "ssp_inverse_dynamics": (jg.ssp_inverse_dynamics, ("q", "dq", "ddq"), 7),
    "impact": (jg.impact, ("q", "dq"), 7),
    "generalized_forces": (jg.generalized_forces, ("X", "dX", "ddX"), 9),
    "mass_matrix": (jg.mass_matrix, ("X",), 9),
    "gravity_forces": (jg.gravity_forces, ("X",), 9),
    "coriolis_forces": (jg.coriolis_forces, ("X", "dX"), 9),
    "energy": (jg.energy, ("X", "dX"), 9),
}


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_dynamics_reject_non_finite_states(name, value):
    fn, args, n = CASES[name]
    for k, arg in enumerate(args):
        xs = [np.zeros(n) for _ in args]
        xs[k] = _bad(n, value)
        with pytest.raises(ValueError, match=rf"^{arg} must be finite, got \[.*{value}"):
            fn(CK, *xs)
        with pytest.raises(ValueError, match=rf"^{arg} must be finite"):  # by keyword too
            fn(CK, **dict(zip(args, xs, strict=True)))


@pytest.mark.parametrize("name", list(CASES))
def test_dynamics_let_traced_inputs_through(name):
    """Under jit and vmap the check is skipped (no numbers yet): NaN in, NaN out."""
    fn, args, n = CASES[name]
    xs = [np.zeros(n) for _ in args]
    xs[0] = _bad(n, np.nan)
    out = jax.jit(fn)(CK, *xs)
    assert not np.all(np.isfinite(np.concatenate([np.ravel(v) for v in jax.tree.leaves(out)])))
    batch = [np.zeros((2, n)) for _ in args]
    jax.vmap(fn, in_axes=(None,) + (0,) * len(args))(CK, *batch)


def test_dynamics_still_name_bad_shapes_and_robots():
    with pytest.raises(ValueError, match=r"q must have shape \(7,\)"):
        jg.ssp_inverse_dynamics(CK, np.zeros(6), Z7, Z7)
    with pytest.raises(ValueError, match="robot must be a jaxgait.Robot"):
        jg.impact(None, Z7, Z7)
    with pytest.raises(ValueError, match="batch shape"):
        jg.energy(jg.stack([CK, CK]), Z9, Z9)
    with pytest.raises(ValueError, match="dq must be a real number or array"):
        jg.impact(CK, Z7, "still")


def test_joint_angles_and_relabel_reject_non_finite_angles():
    with pytest.raises(ValueError, match="q must be finite"):
        jg.joint_angles(_bad(7, np.nan))
    with pytest.raises(ValueError, match="x must be finite"):
        jg.relabel(_bad(9, -np.inf))
    with pytest.raises(ValueError, match="relabel expects 7 angles or 9 coordinates"):
        jg.relabel(np.float64(1.0))


# --------------------------------------------------------------------------------------
# Actuators.replace


def test_actuators_replace_validates_like_the_constructor():
    act = jg.hydroid_actuators(coulomb=True)
    off = act.replace(coulomb=np.zeros(6))
    np.testing.assert_array_equal(off.coulomb, np.zeros(6))
    np.testing.assert_array_equal(off.joule, act.joule)
    assert float(act.coulomb[0]) > 0  # the original is untouched
    with pytest.raises(ValueError, match=r"Actuators\.joule must be >= 0, got \[-0\.016"):
        act.replace(joule=-act.joule)
    with pytest.raises(ValueError, match=r"Actuators\.viscous must be finite"):
        act.replace(viscous=_bad(6, np.nan))
    with pytest.raises(ValueError, match=r"Actuators\.coulomb must have shape \(\.\.\., 6\)"):
        act.replace(coulomb=np.zeros(5))
    with pytest.raises(ValueError, match=r"unknown Actuators field\(s\) \['jule'\]"):
        act.replace(jule=act.joule)


def test_tree_at_bypasses_validation_as_documented():
    """eqx.tree_at builds no new Actuators: the negative factor gets through. The
    docstring says so and points to `replace`, which does not let it."""
    act = jg.hydroid_actuators(coulomb=True)
    bad = eqx.tree_at(lambda a: a.joule, act, -act.joule)
    assert float(bad.joule[0]) < 0
    assert "tree_at" in jg.Actuators.__doc__ and "replace" in jg.Actuators.__doc__
    assert "tree_at" in jg.Robot.__doc__
