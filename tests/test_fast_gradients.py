"""Derivatives of the search objective's fast path (custom JVP rules of the sample loop
and of the impact) against finite differences and the reference path, and float32 mode."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgait as jg
from jaxgait._criterion import K_PENALTY

CK, RK = jg.hydroid("ck"), jg.hydroid("rk")
ON, OFF = jg.hydroid_actuators(True), jg.hydroid_actuators(False)
KNEES = {"ck": CK, "rk": RK}


def central_fd(f, x, h):
    e = np.eye(x.size)
    return np.stack([(f(x + h[i] * e[i]) - f(x - h[i] * e[i])) / (2 * h[i]) for i in range(x.size)])


@pytest.mark.parametrize("knee", ["rk"])  # CK: the same code with r1 = r2 = 0 (compile time)
def test_penalized_gradient(knee):
    """grad (reverse), jacfwd (forward) and central differences agree, and equal the
    gradient of the reference path (whose CK and RK gradients tests/test_gait.py checks
    against central differences)."""
    robot = KNEES[knee]
    v = 1.0
    p0 = np.asarray(jg.initial_params(robot, v))
    f = jax.jit(lambda p: jg.penalized(robot, ON, p, v))
    g = jax.jit(jax.grad(f))
    jf = jax.jit(jax.jacfwd(f))
    ref = jax.jit(jax.grad(lambda p: jg.evaluate(robot, ON, p, v, dense=False).penalized))
    rng = np.random.default_rng(2)
    h = 1e-5 * np.maximum(np.abs(p0), 0.1)
    for i in range(3):
        p = p0 * (1 + 1e-3 * rng.normal(size=16))
        gp = np.asarray(g(p))
        scale = np.max(np.abs(gp))
        # central differences carry O(h^2) error where the penalty curves sharply
        assert np.max(np.abs(gp - central_fd(f, p, h))) < 1e-5 * scale, i
        assert np.max(np.abs(gp - np.asarray(jf(p)))) < 1e-12 * scale, i
        assert np.max(np.abs(gp - np.asarray(ref(p)))) < 1e-10 * scale, i


def test_penalized_gradient_wrt_robot_and_actuators():
    v, p = 0.9, jg.initial_params(RK, 0.9)

    def ce(r1, cs_scale, mass):
        robot = RK.replace(r1=r1, trunk_mass=mass)
        act = jg.Actuators(joule=ON.joule, coulomb=ON.coulomb * cs_scale, viscous=ON.viscous)
        return jg.penalized(robot, act, p, v)

    args = (0.05, 1.0, 29.27)
    grads = jax.grad(ce, argnums=(0, 1, 2))(*args)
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
    for jac in (jax.jacfwd(out), jax.jacrev(out)):
        J = np.asarray(jac(jnp.asarray(x)))
        assert np.max(np.abs(J - fd)) < 1e-6 * np.max(np.abs(fd))


def test_float32_mode():
    """JAXGAIT_X64=0: float32 throughout, close to float64 on a feasible gait, and finite
    (capped below float32's range) on a badly infeasible one."""
    code = textwrap.dedent(
        """
        import numpy as np, jaxgait as jg
        r, a = jg.hydroid("rk"), jg.hydroid_actuators(True)
        p = np.asarray(jg.initial_params(r, 0.6))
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
    ref = float(jg.penalized(r, ON, jg.initial_params(r, 0.6), 0.6))
    assert abs(float(ok) - ref) < 1e-4 * ref
    assert np.isfinite(float(worst)) and float(worst) > K_PENALTY
