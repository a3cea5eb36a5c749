"""Robot construction and validation; forward and inverse kinematics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgait as jg


def test_hydroid_tables():
    r = jg.hydroid("rk")
    assert float(r.r1) == 0.05 and float(r.r2) == 0.05
    np.testing.assert_allclose(r.total_mass, 45.052, rtol=1e-12)
    assert float(jg.hydroid("ck").r1) == 0.0
    on, off = jg.hydroid_actuators(True), jg.hydroid_actuators(False)
    np.testing.assert_allclose(on.coulomb, [1.608, 1.26, 2.204, 2.204, 1.26, 1.608])
    np.testing.assert_array_equal(off.coulomb, np.zeros(6))
    np.testing.assert_array_equal(off.joule, on.joule)


def test_standing_hip_height_same_for_ck_and_rk():
    for robot in (jg.hydroid("ck"), jg.hydroid("rk"), jg.hydroid("rk", r1=0.02, r2=0.09)):
        X, _ = jg.ssp_coordinates(robot, jnp.zeros(7))
        np.testing.assert_allclose(X[8], 0.064 + 0.392 + 0.392, rtol=1e-14)


@pytest.mark.parametrize(
    "change, field",
    [
        (dict(tibia_mass=-2.188), "tibia_mass"),
        (dict(trunk_mass=0.0), "trunk_mass"),
        (dict(thigh_length=0.0), "thigh_length"),
        (dict(foot_inertia=-0.001), "foot_inertia"),
        (dict(r1=0.392), "r1"),
        (dict(r2=0.5), "r2"),
        (dict(r1=-0.01), "r1"),
        (dict(trunk_com=float("nan")), "trunk_com"),
        (dict(gravity=float("inf")), "gravity"),
        (dict(tibia_length=np.ones(3)), "shape"),
        (dict(heel_to_ankle=0.3), "heel_to_ankle"),
        (dict(foot_mass="heavy"), "foot_mass"),
    ],
)
def test_bad_robot_raises_naming_the_field(change, field):
    with pytest.raises(ValueError, match=field):
        jg.hydroid("rk").replace(**change)


def test_bad_arguments():
    with pytest.raises(ValueError, match="knee"):
        jg.hydroid("xk")
    with pytest.raises(ValueError, match="r1"):
        jg.hydroid("rk", r1=float("nan"))
    with pytest.raises(ValueError, match="r2"):
        jg.hydroid("rk", r2=0.392)
    with pytest.raises(ValueError, match="coulomb"):
        jg.hydroid_actuators(coulomb="on")
    with pytest.raises(ValueError, match="joule"):
        jg.Actuators(joule=np.ones(5), coulomb=np.ones(6), viscous=np.ones(6))
    with pytest.raises(ValueError, match="viscous"):
        jg.Actuators(joule=np.ones(6), coulomb=np.ones(6), viscous=-np.ones(6))
    with pytest.raises(ValueError, match="coulomb"):
        jg.Actuators(joule=np.ones(6), coulomb=np.full(6, np.nan), viscous=np.ones(6))
    robot = jg.hydroid("ck")
    with pytest.raises(ValueError, match="q must have shape"):
        jg.ssp_inverse_dynamics(robot, jnp.zeros(6), jnp.zeros(7), jnp.zeros(7))
    with pytest.raises(ValueError, match="ddq must have shape"):
        jg.ssp_inverse_dynamics(robot, jnp.zeros(7), jnp.zeros(7), jnp.zeros((2, 7)))
    with pytest.raises(ValueError, match="dq must have shape"):
        jg.impact(robot, jnp.zeros(7), jnp.zeros(9))
    with pytest.raises(ValueError, match="robot"):
        jg.ssp_inverse_dynamics(jg.stack([robot, robot]), jnp.zeros(7), jnp.zeros(7), jnp.zeros(7))
    with pytest.raises(ValueError, match="relabel"):
        jg.relabel(jnp.zeros(8))


def test_batched_robot_validation():
    batch = jg.stack([jg.hydroid("ck"), jg.hydroid("rk")])
    assert batch.r1.shape == (2,)
    with pytest.raises(ValueError, match="r1"):
        batch.replace(r1=jnp.array([0.0, 0.5]))


def test_relabel_is_an_involution_and_reverses_theta():
    q = jnp.arange(7.0) / 10
    np.testing.assert_array_equal(jg.relabel(jg.relabel(q)), q)
    np.testing.assert_array_equal(jg.relabel(q), q[np.array([5, 4, 3, 2, 1, 0, 6])])
    np.testing.assert_allclose(jg.joint_angles(jg.relabel(q)), jg.joint_angles(q)[::-1])
    X = jnp.arange(9.0)
    np.testing.assert_array_equal(jg.relabel(X)[7:], X[7:])


LEGS = [
    jg.hydroid("ck"),
    jg.hydroid("rk"),
    jg.hydroid("rk", r1=0.02, r2=0.09),
    jg.hydroid("rk", r1=0.1, r2=0.0),
    jg.hydroid("rk", r1=0.04, r2=0.06).replace(tibia_length=0.45, thigh_length=0.33),
]


@jax.jit
def _roundtrip(robot, tibia, knee):
    """For each (tibia, knee): the hip target of that support leg's forward kinematics,
    the IK answer, the hip of the IK's leg, and the swing leg's ankle under that answer."""

    def one(tibia, knee):
        q = jnp.zeros(7).at[1].set(tibia).at[2].set(tibia + knee)
        X, _ = jg.ssp_coordinates(robot, q)
        target = X[7:9] - jnp.array([0.0, robot.ankle_height])
        sol = jg.leg_inverse_geometry(robot, target)
        q2 = q.at[1].set(sol.tibia).at[2].set(sol.thigh)
        X2, _ = jg.ssp_coordinates(robot, q2)
        # the swing leg uses the same routine (thigh q3, tibia q4)
        q3 = jnp.zeros(7).at[3].set(sol.thigh).at[4].set(sol.tibia)
        pts = jg.points(robot, jnp.concatenate([q3, jnp.zeros(2)]))
        return sol, X[7:9], X2[7:9], target, -pts["ankle5"]

    return jax.vmap(one)(tibia, knee)


@pytest.mark.parametrize("robot", LEGS, ids=["ck", "rk", "rk-asym", "rk-r2=0", "rk-lengths"])
def test_leg_inverse_geometry_roundtrip(robot):
    """Forward kinematics of the IK answer puts the hip where asked, knee bent forward
    (50 random postures, one compiled batch for every leg)."""
    rng = np.random.default_rng(0)
    tibia, knee = rng.uniform(-0.8, 0.8, 50), rng.uniform(0.0, 2.5, 50)
    sol, hip, hip2, target, ankle5 = _roundtrip(robot, tibia, knee)
    np.testing.assert_array_equal(sol.out_of_reach, 0.0)
    np.testing.assert_allclose(sol.knee, knee, atol=1e-7)
    np.testing.assert_allclose(hip2, hip, atol=1e-12)
    np.testing.assert_allclose(ankle5, target, atol=1e-12)


def test_leg_inverse_geometry_out_of_reach():
    for robot in LEGS[:3]:
        reach = float(robot.leg_length)
        far = jg.leg_inverse_geometry(robot, jnp.array([0.3, 0.9]))
        np.testing.assert_allclose(far.out_of_reach, np.hypot(0.3, 0.9) - reach, rtol=1e-12)
        np.testing.assert_allclose(far.knee, 0.0, atol=1e-6)  # straight: the closest posture
        np.testing.assert_allclose(far.tibia, np.arctan2(-0.3, 0.9), atol=1e-6)
        for target in ([0.0, 0.0], [1e-3, 0.0], [0.0, 1e6], [-1e5, -1e5]):
            sol = jg.leg_inverse_geometry(robot, jnp.array(target))
            vals = np.array([sol.tibia, sol.thigh, sol.knee, sol.out_of_reach])
            assert np.all(np.isfinite(vals)), (target, vals)
        g = jax.grad(lambda p: sum(jg.leg_inverse_geometry(robot, p)))(jnp.array([0.0, 0.0]))
        assert np.all(np.isfinite(g))
        g = jax.grad(lambda p: sum(jg.leg_inverse_geometry(robot, p)))(jnp.array([0.0, reach]))
        assert np.all(np.isfinite(g))


def test_leg_inverse_geometry_gradient_matches_finite_differences():
    robot = jg.hydroid("rk", r1=0.03, r2=0.07)
    f = lambda p: jg.leg_inverse_geometry(robot, p).tibia
    p = jnp.array([0.12, 0.66])
    g = jax.grad(f)(p)
    h = 1e-6
    fd = [(f(p + h * e) - f(p - h * e)) / (2 * h) for e in jnp.eye(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-7)


# the robot is an argument: one compilation per number of Newton steps serves every leg
IK_MANY = jax.jit(jax.vmap(jg.leg_inverse_geometry, in_axes=(None, 0, None)), static_argnums=2)


@pytest.mark.parametrize("robot", LEGS, ids=["ck", "rk", "rk-asym", "rk-r2=0", "rk-lengths"])
def test_leg_inverse_geometry_converges_on_the_whole_knee_range(robot):
    """Newton's method in u = knee^2 reaches rounding in 4 steps up to 2.5 rad, and in 5
    (the default) up to nearly folded (3.1 rad). The knees come from the forward
    kinematics of the legs, an independent code path."""
    hp = float(robot.ankle_height)
    knee = jnp.linspace(0.01, 3.1, 400)

    def target(k):
        q = jnp.zeros(7).at[1].set(0.2).at[2].set(0.2 + k)
        return jg.ssp_coordinates(robot, q)[0][7:9] - jnp.array([0.0, hp])

    tg = jax.vmap(target)(knee)
    for steps, upto in ((4, 2.5), (5, 3.1)):
        sol = IK_MANY(robot, tg, steps)
        m = knee <= upto
        np.testing.assert_allclose(sol.knee[m], knee[m], atol=1e-11, rtol=0)
        np.testing.assert_allclose(sol.tibia[m], 0.2, atol=1e-11)
    few = IK_MANY(robot, tg, 1)
    assert float(jnp.max(jnp.abs(few.knee - knee))) > 1e-9  # the test can tell
