"""Derivatives of the search objective's fast path (the sample loop's gradient, the
Coulomb term's rule, the impact's rule, `materialize`) against finite
differences, the reference path and second implementations, and float32 mode."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    GENERIC_P,
    KNEES,
    ON,
    RK,
    central_fd,
    generic_params,
    penalized_derivatives,
    penalized_value,
    reference_gradients,
)

import jaxgait as jg
from jaxgait._gait.terms import K_PENALTY
from jaxgait._runtime.jit import one_gait_jit  # one gait's programs, compiled as jaxgait's own


@pytest.mark.parametrize("knee", ["ck", "rk"])  # one compile for both (tests/helpers.py)
def test_penalized_gradient(knee):
    """grad (reverse), jacfwd (forward) and central differences of the fast path's C_E
    (`jg.objective`, what `jg.penalized` runs) agree, and equal the gradient of the
    reference path (whose CK and RK gradients tests/test_gait.py checks against central
    differences)."""
    args = (KNEES[knee], ON, jg.constraint_set("physical"), 1.0)
    p0 = np.asarray(GENERIC_P)  # a generic gait: the stored optima sit on kinks
    rng = np.random.default_rng(2)
    h = 1e-5 * np.maximum(np.abs(p0), 0.1)
    for i in range(3):
        p = p0 * (1 + 1e-3 * rng.normal(size=16))
        gp, jf = (np.asarray(a) for a in penalized_derivatives(p, *args)[:2])
        scale = np.max(np.abs(gp))
        # central differences carry O(h^2) error where the penalty curves sharply
        fd = central_fd(lambda q: float(penalized_value(q, *args)), p, h)
        assert np.max(np.abs(gp - fd)) < 1e-5 * scale, i
        assert np.max(np.abs(gp - jf)) < 1e-12 * scale, i
        assert np.max(np.abs(gp - np.asarray(reference_gradients(p, *args)[1]))) < 1e-10 * scale, i
    # jg.penalized is that function with the physical set
    p = jnp.asarray(p0)
    assert float(jg.penalized(KNEES[knee], ON, p, 1.0)) == pytest.approx(
        float(penalized_value(p, *args)), rel=1e-13
    )


def test_penalized_gradient_wrt_robot_and_actuators():
    """C_E's gradient in the knee radius r1, a scale of the Coulomb coefficients and the
    trunk mass (the same program as `test_penalized_gradient`'s) against central
    differences of `jg.penalized`."""
    v, p = 0.9, generic_params(RK, 0.9)  # away from the optimum's kinks (helpers)

    def ce(r1, cs_scale, mass):
        robot = RK.replace(r1=r1, trunk_mass=mass)
        act = jg.Actuators(joule=ON.joule, coulomb=ON.coulomb * cs_scale, viscous=ON.viscous)
        return jg.penalized(robot, act, p, v)

    args = (float(RK.r1), 1.0, float(RK.trunk_mass))
    grads = penalized_derivatives(p, RK, ON, jg.constraint_set("physical"), v)[2]
    for i, gr in enumerate(grads):
        h = 1e-6 * max(abs(args[i]), 1.0)
        up, dn = list(args), list(args)
        up[i] += h
        dn[i] -= h
        fd = (ce(*up) - ce(*dn)) / (2 * h)
        assert abs(gr - fd) < 1e-6 * abs(fd), (i, gr, fd)


@pytest.mark.parametrize("knee", ["rk"])  # CK is the same code with r1 = r2 = 0
def test_impact_derivatives(knee):
    """The impact's derivative rule (the KKT form) is the derivative of its value (the
    reduced 6 x 6 form): forward and reverse mode against central differences."""
    robot = KNEES[knee]
    step = jg.build_step(robot, jg.initial_params(robot, 0.8), 0.8)
    q0, dq0 = np.asarray(step.b[:, 0]), np.asarray(step.dq_end)

    def out(x):
        imp = jg.impact(robot, x[:7], x[7:])
        return jnp.concatenate([imp.dX, imp.impulse, imp.kinetic_energy_loss[None]])

    x = np.concatenate([q0, dq0])
    fd = central_fd(lambda z: np.asarray(out(z)), x, np.full(14, 1e-6)).T
    for jac in (one_gait_jit(jax.jacfwd(out)), one_gait_jit(jax.jacrev(out))):
        J = np.asarray(jac(jnp.asarray(x)))
        assert np.max(np.abs(J - fd)) < 1e-6 * np.max(np.abs(fd))


@pytest.mark.parametrize(
    "knee,cons,joule_on_motor", [("ck", "physical", True), ("rk", "paper", False)]
)
def test_sample_loop_gradient_equals_vectorised_reverse_mode(knee, cons, joule_on_motor):
    """The sample loop's own gradient (`_sample_sum_grad`, what jax.grad of C_E w.r.t. p
    uses) against reverse mode through the vectorised samples, on gaits perturbed until
    penalties are active, with a margin (shifted constraints)."""
    from jaxgait._gait.search_objective import _sample_sum_grad
    from jaxgait._gait.step import lobatto_nodes
    from jaxgait._gait.terms import prepare as _prepare
    from jaxgait._gait.terms import sample_terms as _sample_terms

    robot, c = KNEES[knee], jg.constraint_set(cons, margin=0.05)
    w = jnp.asarray(lobatto_nodes(33)[1])

    def vectorised(a, b, inv_T):
        _, (joule, viscous, pen) = _sample_terms(a, b, inv_T, robot, ON, c, 33, joule_on_motor)
        return jnp.sum(w * (joule + viscous + K_PENALTY * pen))

    loop = one_gait_jit(lambda a, b, t: _sample_sum_grad(a, b, t, robot, ON, c, 33, joule_on_motor))
    ref = one_gait_jit(jax.value_and_grad(vectorised, argnums=(0, 1, 2)))
    rng = np.random.default_rng(7)
    penalised = 0
    for v in (0.4, 0.9):
        p = np.asarray(jg.initial_params(robot, v)) * (1 + rng.normal(0, 0.05, 16))
        step, _, _ = _prepare(robot, jnp.asarray(p), v)
        args = (step.a, step.b, 1.0 / step.period)
        (val, grads), (val_ref, grads_ref) = loop(*args), ref(*args)
        np.testing.assert_allclose(val, val_ref, rtol=1e-12)
        penalised += float(val_ref) > 1e3
        # row 0 (q0, zero in single support) does not enter the loop's value, so its
        # gradient there is 0; the vectorised form reads it (no p moves it: build_step)
        for g, gr in zip(grads, grads_ref, strict=True):
            scale = float(jnp.max(jnp.abs(gr)))
            assert scale > 0
            if g.ndim == 2:
                assert not np.any(np.asarray(g[0]))
                g, gr = g[1:], gr[1:]
            np.testing.assert_allclose(g, gr, atol=1e-11 * scale)
    assert penalised >= 1  # the penalties' derivatives were exercised


def test_coulomb_gradient_rule_equals_autodiff_of_the_roots():
    """The closed-form derivative of the Coulomb term (`_tv_cubic`: the sign of each
    piece times the change of x^n over it) against reverse mode through the root
    formulas of the vectorised form, and against central differences, on random
    splines whose joints change direction up to twice per half-step."""
    from jaxgait._gait.step import _tv_cubic_half, coulomb_total_variation

    S7 = jnp.asarray(jg.joint_matrix()[:, :7])

    def vectorised(a, b, cs):
        return cs @ (_tv_cubic_half(S7 @ a) + _tv_cubic_half(S7 @ b))

    rule = jax.jit(jax.grad(coulomb_total_variation, argnums=(0, 1, 2)))
    auto = jax.jit(jax.grad(vectorised, argnums=(0, 1, 2)))
    value = jax.jit(coulomb_total_variation)
    rng = np.random.default_rng(11)
    for k in range(10):
        a, b = (jnp.asarray(rng.normal(0, 1.0, (7, 4))) for _ in range(2))
        cs = jnp.asarray(rng.uniform(0.5, 2.0, 6))
        grads = rule(a, b, cs)
        for g, ga in zip(grads, auto(a, b, cs), strict=True):
            np.testing.assert_allclose(g, ga, rtol=1e-10, atol=1e-12)
        if k < 3:
            f = lambda z: float(value(jnp.asarray(z.reshape(7, 4)), b, cs))
            fd = central_fd(f, np.asarray(a).ravel(), np.full(28, 1e-6))
            np.testing.assert_allclose(np.asarray(grads[0]).ravel(), fd, atol=1e-6)


def test_materialize_derivatives_are_the_identity():
    """`materialize`'s tangent (a division by an exact 1, so that cotangents are stored
    too) is exactly the identity in forward, reverse and second-order mode."""
    from jaxgait._runtime.fusion import materialize

    x = jnp.array([0.5, -2.0, 3e5])
    f = lambda t: jnp.sum(jnp.sin(materialize(t * t)))
    ref = lambda t: jnp.sum(jnp.sin(t * t))
    np.testing.assert_array_equal(jax.grad(f)(x), jax.grad(ref)(x))
    np.testing.assert_array_equal(jax.jacfwd(f)(x), jax.jacfwd(ref)(x))
    np.testing.assert_array_equal(jax.hessian(f)(x), jax.hessian(ref)(x))


@pytest.mark.slow
def test_float32_mode():
    """JAXGAIT_X64=0: float32 throughout, close to float64 on a feasible gait, and finite
    (capped below float32's range) on a badly infeasible one."""
    # a generic gait, with slack in every constraint: at an exact optimum (the stored
    # starts) constraints touch, and float32's rounding may put one on the wrong side
    p0 = [float(x) for x in generic_params(RK, 0.6)]
    code = textwrap.dedent(
        f"""
        import numpy as np, jaxgait as jg
        r, a = jg.hydroid("rk"), jg.hydroid_actuators(True)
        p = np.asarray({p0!r})
        ok = jg.penalized(r, a, p, 0.6)
        bad = p.copy(); bad[1] += 0.05; bad[3:9] *= 3
        worst = jg.penalized(r, a, bad, 0.6)
        print(ok.dtype, float(ok), float(worst))
        """
    )
    env = dict(os.environ, JAXGAIT_X64="0")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    dtype, ok, worst = res.stdout.split()
    assert dtype == "float32"
    r = jg.hydroid("rk")
    ref = float(jg.penalized(r, ON, jnp.asarray(p0), 0.6))
    assert abs(float(ok) - ref) < 1e-4 * ref
    assert np.isfinite(float(worst)) and float(worst) > K_PENALTY
