"""The two forms of the per-sample model (docs/dynamics.md): the scalar kernel of the
batched loops (jaxgait/_model/ssp_kernel.py) against the array form (jaxgait/_model/kinematics.py,
jaxgait/_model/dynamics.py), to rounding, for CK and RK knees and random states; and the
programs that pick a form (`_runtime/form`): a one-gait `jg.evaluate` (array form) equals the
same gaits batched by `jax.vmap` (scalar form)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgait as jg
from jaxgait._gait.step import _coulomb_tv_array, _coulomb_tv_scalar, build_step
from jaxgait._gait.terms import end_velocities
from jaxgait._model import dynamics as _dynamics
from jaxgait._model import ssp_kernel as _ssp_kernel
from jaxgait._runtime.form import array_form, array_form_tracing

ROBOTS = {"ck": jg.hydroid("ck"), "rk": jg.hydroid("rk", 0.03, 0.08)}


def states(n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.2, 1.2, (n, 7))
    q[:, 0] = 0.0
    return q, rng.normal(0, 2, (n, 7)), rng.normal(0, 20, (n, 7))


def _scalar(robot, q, dq, ddq):
    table, G = _ssp_kernel.point_table(robot), _ssp_kernel.knee_weights(robot)
    names = ("heel5", "toe5", "hip")
    torque, force, pos = _ssp_kernel.ssp_point(robot, table, G, list(q), list(dq), list(ddq), names)
    return jnp.stack(torque), jnp.stack(force), jnp.stack([x[1] for x in pos])


def _array(robot, q, dq, ddq):
    return _dynamics.ssp_point(_dynamics.ssp_model(robot), q, dq, ddq)


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_scalar_kernel_equals_the_array_form(knee):
    q, dq, ddq = states(40, seed=1 if knee == "ck" else 2)
    # the robot's own table, and one with a moved thigh CoM (both forms read the table)
    for robot in (ROBOTS[knee], ROBOTS[knee].replace(thigh_com=0.2)):
        a = jax.vmap(lambda *x, r=robot: _scalar(r, *x))(q, dq, ddq)
        b = jax.vmap(lambda *x, r=robot: _array(r, *x))(q, dq, ddq)
        for x, y in zip(a, b, strict=True):
            scale = np.max(np.abs(np.asarray(y)))
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * scale)
    moved = jax.vmap(lambda *x: _array(ROBOTS[knee].replace(thigh_com=0.2), *x))(q, dq, ddq)
    assert float(jnp.max(jnp.abs(moved[0] - b[0]))) == 0.0  # the second robot was the moved one
    first = jax.vmap(lambda *x: _array(ROBOTS[knee], *x))(q, dq, ddq)
    assert float(jnp.max(jnp.abs(first[0] - b[0]))) > 1e-3  # and the move changes the torques


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_scalar_impact_and_end_velocities_equal_the_array_form(knee):
    robot = ROBOTS[knee]
    p = jnp.asarray(jg.initial_params(robot, 0.9))
    q, dq, _ = states(20, seed=3)
    with array_form_tracing(False):
        scalar = jax.vmap(lambda q, dq: _ssp_kernel.impact_scalar(robot, q, dq))(q, dq)
    array = jax.vmap(lambda q, dq: _dynamics._impact(robot, q, dq))(q, dq)
    kkt = jax.vmap(lambda q, dq: _dynamics._impact_kkt(robot, q, dq))(q, dq)
    for name in ("dX", "impulse", "kinetic_energy_loss"):
        a, b, c = (np.asarray(getattr(x, name)) for x in (scalar, array, kkt))
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10, err_msg=name)
        np.testing.assert_allclose(b, c, rtol=1e-9, atol=1e-9, err_msg=name)
    assert np.all(np.asarray(array.kinetic_energy_loss) >= 0)
    step = build_step(robot, p, 0.9)
    with array_form_tracing(False):
        v_scalar = end_velocities(robot, step)
    with array_form_tracing(True):
        assert array_form()
        v_array = end_velocities(robot, step)
    np.testing.assert_allclose(v_scalar, v_array, rtol=1e-12, atol=1e-13)


def test_coulomb_total_variation_forms_agree_with_their_gradients():
    rng = np.random.default_rng(4)
    a, b = jnp.asarray(rng.normal(size=(7, 4))), jnp.asarray(rng.normal(size=(7, 4)))
    cs = jnp.asarray(rng.uniform(0.5, 2.0, 6))
    (v1, g1), (v2, g2) = (f(a, b, cs, True) for f in (_coulomb_tv_scalar, _coulomb_tv_array))
    np.testing.assert_allclose(v1, v2, rtol=1e-13)
    for x, y in zip(g1, g2, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-13)
    # the closed-form gradient against central differences of the array form
    h, k = 1e-6, (3, 2)
    d = jnp.zeros((7, 4)).at[k].set(h)
    fd = (_coulomb_tv_array(a + d, b, cs, False) - _coulomb_tv_array(a - d, b, cs, False)) / 2 / h
    np.testing.assert_allclose(g2[0][k], fd, rtol=1e-6)


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_one_gait_evaluate_equals_the_batched_one(knee):
    """`jg.evaluate` on one concrete gait compiles the array form; under `jax.vmap` it is
    the scalar form: the same numbers to rounding (the start posture's straight-leg
    derivative amplifies rounding, hence 1e-8 on the criterion)."""
    robot, act = ROBOTS[knee], jg.hydroid_actuators(True)
    speeds = np.array([0.5, 0.9, 1.3])
    P = jnp.stack([jnp.asarray(jg.initial_params(robot, v)) for v in speeds])
    batched = jax.vmap(lambda p, v: jg.evaluate(robot, act, p, v, traces=False))(P, speeds)
    for i, v in enumerate(speeds):
        one = jg.evaluate(robot, act, P[i], float(v), traces=False)
        for name in ("criterion", "penalized", "joule", "coulomb", "viscous"):
            np.testing.assert_allclose(getattr(one, name), getattr(batched, name)[i],
                                       rtol=1e-8, err_msg=name)  # fmt: skip
        assert bool(one.feasible) == bool(batched.feasible[i])


def test_batch_entry_points_pick_the_form_by_size(monkeypatch):
    """`evaluate_many` and `objective(...).batched` run a batch of at most SMALL_BATCH gaits
    in array form and a larger one in scalar form (jaxgait/_runtime/jit.py): forced either way
    (SMALL_BATCH patched), the same numbers to rounding (1e-8: the start postures'
    straight legs, as above) and the same verdicts."""
    from jaxgait._gait import evaluation as _criterion
    from jaxgait._gait import search_objective as _objective

    robot, act = ROBOTS["rk"], jg.hydroid_actuators(True)
    speeds = np.array([0.5, 0.9, 1.3])
    P = jnp.stack([jnp.asarray(jg.initial_params(robot, v)) for v in speeds])
    f = jg.objective(9)
    cons = jax.tree.map(lambda x: jnp.broadcast_to(x, (3,)), jg.constraint_set("physical"))
    rb = jax.tree.map(lambda x: jnp.broadcast_to(x, (3,)), robot)
    ab = jax.tree.map(lambda x: jnp.broadcast_to(x, (3,) + x.shape), act)
    out = {}
    for name, limit in (("array", 3), ("scalar", 2)):
        monkeypatch.setattr(_criterion, "SMALL_BATCH", limit)
        monkeypatch.setattr(_objective, "SMALL_BATCH", limit)
        ev = jg.evaluate_many(robot, act, P, speeds, 9, traces=False)
        out[name] = (ev.criterion, ev.feasible, f.batched(P, rb, ab, cons, jnp.asarray(speeds)))
    np.testing.assert_allclose(out["array"][0], out["scalar"][0], rtol=1e-8)
    np.testing.assert_array_equal(out["array"][1], out["scalar"][1])
    # C_E on 9 samples: the stored starts are optima on their constraints, where the
    # penalty's exponential (K = 1e6) amplifies the two forms' rounding: 4.6e-8 measured
    np.testing.assert_allclose(out["array"][2], out["scalar"][2], rtol=2e-7)
