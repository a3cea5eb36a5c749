"""The search objective's fast path (`jg.penalized`, `_penalized`) against the vectorised
reference (`jg.evaluate`), and the polynomial sin/cos against NumPy. Their derivatives:
tests/test_fast_gradients.py."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CK, KNEES, ON, RK, generic_params
from oracles.evaluate_reference import _evaluate  # the readable form

import jaxgait as jg
from jaxgait._gait.search_objective import _penalized
from jaxgait._gait.terms import K_PENALTY, prepare
from jaxgait._model.trig import ANGLE_MAX, sincos


def test_sincos_matches_numpy_to_an_ulp():
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            np.linspace(-20.0, 20.0, 200_001),
            rng.uniform(-ANGLE_MAX, ANGLE_MAX, 100_000),
            [0.0, -0.0, 1e-300, np.pi / 4, np.pi / 2, np.pi, -np.pi, 2 * np.pi],
        ]
    )
    s, c = (np.asarray(a) for a in jax.jit(sincos)(x))
    # one unit in the last place of the result (or of 1e-16 near zero)
    assert np.all(np.abs(s - np.sin(x)) <= np.spacing(np.maximum(np.abs(np.sin(x)), 0.5)))
    assert np.all(np.abs(c - np.cos(x)) <= np.spacing(np.maximum(np.abs(np.cos(x)), 0.5)))
    assert np.all(s**2 + c**2 - 1 < 5e-16)


def test_sincos_derivative_and_far_arguments():
    x = jnp.linspace(-7.0, 7.0, 1001)
    ds = jax.vmap(jax.grad(lambda t: sincos(t)[0]))(x)
    dc = jax.vmap(jax.grad(lambda t: sincos(t)[1]))(x)
    s, c = sincos(x)
    np.testing.assert_array_equal(ds, c)
    np.testing.assert_array_equal(dc, -s)
    far = jnp.asarray([ANGLE_MAX * 10, -1e300, 1e300, 3e8])
    for out in sincos(far):  # beyond the exact range: finite, in [-1, 1]
        assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0)


def gaits(robot, n=24, seed=0):
    """Starting gaits perturbed by 1 % to 30 %: feasible and infeasible ones, plus a
    period below T_MIN, a hip out of reach and a gait whose angles leave ANGLE_MAX."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.2, 1.4, n)
    p0 = np.stack([np.asarray(jg.initial_params(robot, s)) for s in v])
    scale = np.geomspace(0.01, 0.3, n)[:, None]
    p = p0 * (1 + scale * rng.normal(size=p0.shape))
    p[0, 15] = 1e-3
    p[1, 1] += 0.5
    p[2, 9:15] = 1e6
    return jnp.asarray(p), jnp.asarray(v)


def batched(joule_on_motor=False, electrical=False):
    """(fast, reference): C_E of a batch of gaits (p (N, 16), v (N,)) on the fast path
    and on the reference path (with its feasibility verdict), one compiled program each
    per option pair, with the robot and the constraint set as arguments (every knee, set
    and margin share it)."""
    return _batched((joule_on_motor, electrical))


@functools.cache
def _batched(opts):
    if opts == (False, False):  # the public entry points
        fast = lambda p, v, r, c: jg.penalized(r, ON, p, v, constraints=c)
        ref = lambda p, v, r, c: jg.evaluate(r, ON, p, v, constraints=c, dense=False)
    else:
        fast = lambda p, v, r, c: _penalized(r, ON, c, p, v, 33, *opts)
        ref = lambda p, v, r, c: _evaluate(r, ON, c, p, v, 33, False, *opts)
    axes = (0, 0, None, None)

    def pair(*a):
        ev = ref(*a)
        return ev.penalized, ev.feasible

    return jax.jit(jax.vmap(fast, axes)), jax.jit(jax.vmap(pair, axes))


@pytest.mark.parametrize("margin", [0.0, 0.05])
@pytest.mark.parametrize("cons", ["paper", "physical"])
@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_penalized_equals_evaluate(knee, cons, margin):
    robot = KNEES[knee]
    c = jg.constraint_set(cons, margin=margin)
    p, v = gaits(robot)
    fast_fn, ref_fn = batched()
    fast, (ref, feasible) = fast_fn(p, v, robot, c), ref_fn(p, v, robot, c)
    np.testing.assert_allclose(fast, ref, rtol=1e-11)
    assert float(ref[0]) > K_PENALTY and float(ref[1]) > K_PENALTY
    # the gait whose angles leave the polynomial's exact range is penalised, not wrong
    assert float(fast[2]) > K_PENALTY and not bool(feasible[2])


@pytest.mark.slow
@pytest.mark.parametrize("joule_on_motor", [False, True])
@pytest.mark.parametrize("electrical", [False, True])
def test_penalized_options_equal_evaluate(joule_on_motor, electrical):
    c = jg.constraint_set("physical", margin=0.05)
    p, v = gaits(RK, seed=1)  # the shape of test_penalized_equals_evaluate's (its programs)
    fast_fn, ref_fn = batched(joule_on_motor, electrical)
    np.testing.assert_allclose(fast_fn(p, v, RK, c), ref_fn(p, v, RK, c)[0], rtol=1e-11)


@pytest.mark.parametrize(
    "robot", [CK, RK, jg.hydroid("rk", r1=0.02, r2=0.09)], ids=["ck", "rk", "rk-asym"]
)
def test_reduced_impact_equals_kkt_solve(robot):
    """The 6 x 6 impact (the value used everywhere) against the 12 x 12 KKT solve, on
    random landing states: velocities, impulse and energy loss."""
    from jaxgait._model.dynamics import _impact, _impact_kkt

    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(0.0, 0.4, 7)
        q[0] = 0.0
        dq = rng.normal(0.0, 2.0, 7)
        fast, kkt = _impact(robot, q, dq), _impact_kkt(robot, q, dq)
        scale = 1.0 + np.max(np.abs(kkt.dX))
        np.testing.assert_allclose(fast.dX, kkt.dX, atol=1e-12 * scale)
        np.testing.assert_allclose(fast.impulse, kkt.impulse, atol=1e-11 * scale)
        np.testing.assert_allclose(fast.kinetic_energy_loss, kkt.kinetic_energy_loss,
                                   rtol=1e-10, atol=1e-12)  # fmt: skip
        assert float(fast.dX[5]) == 0.0


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_coulomb_sum_equals_vectorised_total_variation(knee):
    """The objective's scalar Coulomb term against `joint_total_variation` (the one
    `evaluate` reports), on perturbed gaits whose joints change direction."""
    from jaxgait._gait.step import coulomb_total_variation, joint_total_variation

    robot = KNEES[knee]
    S7 = jg.joint_matrix()[:, :7]
    rng = np.random.default_rng(4)
    for v in (0.3, 0.6, 1.0):
        p = np.asarray(jg.initial_params(robot, v)) * (1 + rng.normal(0, 0.2, 16))
        p[15] = abs(p[15]) + 0.1
        step = jg.build_step(robot, jnp.asarray(p), v)
        tv = joint_total_variation(step, S7)
        assert float(jnp.max(tv)) > 0
        np.testing.assert_allclose(
            coulomb_total_variation(step.a, step.b, ON.coulomb), ON.coulomb @ tv, rtol=1e-13
        )


def test_materialize_is_the_identity():
    """`materialize` changes no bit of its argument (signed zeros, huge, tiny, infinite
    and NaN values included; subnormals are flushed to zero, as by any XLA CPU
    arithmetic) and its derivative is 1."""
    from jaxgait._runtime.fusion import materialize

    x = jnp.array([0.0, -0.0, 1.0, -3.5, 1e-300, 1e300, -1e300, np.inf, -np.inf, np.nan])
    y = np.asarray(jax.jit(materialize)(x))
    np.testing.assert_array_equal(y.view(np.int64)[:9], np.asarray(x).view(np.int64)[:9])
    assert np.isnan(y[9])
    assert float(jax.grad(lambda t: materialize(t) ** 2)(3.0)) == 6.0


@pytest.mark.slow
def test_import_sets_the_vector_width_unless_told_not_to():
    """`import jaxgait` appends the 512-bit flag to XLA_FLAGS, keeps a width the user
    set, and leaves XLA_FLAGS alone with JAXGAIT_XLA_FLAGS=0 (jaxgait/_runtime/env.py)."""
    import os
    import subprocess
    import sys

    code = "import os, jaxgait; print(repr(os.environ.get('XLA_FLAGS')))"
    cases = [
        ({}, "'--xla_cpu_prefer_vector_width=512'"),
        ({"XLA_FLAGS": "--xla_cpu_prefer_vector_width=256"},
         "'--xla_cpu_prefer_vector_width=256'"),
        ({"XLA_FLAGS": "--xla_force_host_platform_device_count=2"},
         "'--xla_force_host_platform_device_count=2 --xla_cpu_prefer_vector_width=512'"),
        ({"JAXGAIT_XLA_FLAGS": "0"}, "None"),
    ]  # fmt: skip
    for extra, expected in cases:
        env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXGAIT_XLA_FLAGS")}
        out = subprocess.run([sys.executable, "-c", code], env=env | extra, capture_output=True,
                             text=True, check=True)  # fmt: skip
        assert out.stdout.strip() == expected, (extra, out.stdout)


@pytest.mark.slow
def test_one_gait_options_compute_the_same_batch():
    """jaxgait compiles its one-gait programs in array form with XLA's classic CPU
    emitters (`one_gait_jit`) and its batched ones in scalar form with XLA's defaults
    (the fusion emitters): the same batch of C_E compiled both ways agrees to rounding. The
    session's XLA_FLAGS ask for the classic emitters (tests/conftest.py), so the defaults
    are asked for per program here (a program's options take precedence)."""
    from jaxgait._runtime.jit import one_gait_jit

    fusion = functools.partial(jax.jit, compiler_options={"xla_cpu_use_fusion_emitters": True})

    v = np.linspace(0.2, 1.4, 32)
    p0 = np.stack([np.asarray(generic_params(RK, s)) for s in v])
    scale = np.where(np.arange(32) % 2 == 0, 1e-3, 2e-2)[:, None]
    p = jnp.asarray(p0 * (1 + scale * np.random.default_rng(5).normal(size=(32, 16))))
    f = jax.vmap(jg.objective(jg.DEFAULT_SAMPLES), (0, None, None, None, 0))
    c = jg.constraint_set("physical")
    args = (p, RK, ON, c, jnp.asarray(v))
    out = [np.asarray(jit(f)(*args)) for jit in (fusion, one_gait_jit)]
    # the gaits within reach agree to rounding (5e-12 measured); the penalised ones whose
    # hip is out of reach have a leg clamped straight, whose knee angle is sqrt(u) at u ~ 0
    # (known to ~2e-8 rad, docs/dynamics.md): the forms' rounding moves C_E by ~2e-7
    reach = np.asarray(jax.vmap(lambda q, s: prepare(RK, q, s)[0].out_of_reach)(p, args[4]))
    inside = reach == 0
    assert 4 <= inside.sum() <= 28  # both kinds are in the batch
    np.testing.assert_allclose(out[0][inside], out[1][inside], rtol=1e-10)
    np.testing.assert_allclose(out[0][~inside], out[1][~inside], rtol=1e-6)
    # two programs: the scalar form (fusion emitters) and the array form (classic ones)
    texts = [jit(f).lower(*args).as_text() for jit in (fusion, one_gait_jit)]
    assert texts[0] != texts[1]
    assert np.all(np.isfinite(out[0])) and np.ptp(np.log10(out[0])) > 2  # far-apart values


def test_one_gait_programs_are_told_apart_from_batches():
    """`one_gait_or_batch` picks the one-gait program for concrete inputs, the batch
    (scalar form) for inputs batched by vmap (also under grad or jit), and the inlined
    one-gait program (array form) under grad or the caller's jit alone; the options are
    XLA's fusion emitters off, and none with JAXGAIT_ONE_GAIT_OPTIONS=0."""
    import os
    import subprocess
    import sys

    from jaxgait._runtime.jit import OPTIONS, one_gait_or_batch

    p = jnp.asarray(jg.initial_params(CK, 0.8))
    assert one_gait_or_batch("one", "inline", "batch", CK, ON, p, 0.8) == "one"
    seen = []

    def pick(q):
        seen.append(one_gait_or_batch("one", "inline", "batch", CK, ON, q, 0.8))
        return jnp.sum(q)

    jax.vmap(pick)(p[None])
    jax.vmap(jax.grad(pick))(p[None])
    jax.jit(jax.vmap(pick))(p[None])
    jax.grad(lambda q: jnp.sum(jax.vmap(pick)(q[None])))(p)
    assert seen == ["batch"] * 4
    seen.clear()
    jax.grad(pick)(p)
    jax.jit(pick)(p)
    jax.jacfwd(pick)(p)
    assert seen == ["inline"] * 3
    assert OPTIONS == {"xla_cpu_use_fusion_emitters": False}
    code = "import jaxgait._runtime.jit as j; print(j.OPTIONS)"
    env = os.environ | {"JAXGAIT_ONE_GAIT_OPTIONS": "0"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert out.stdout.strip() == "None"
