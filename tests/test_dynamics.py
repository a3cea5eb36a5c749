"""Dynamics: power balance, the autodiff-Lagrangian oracle, statics, impact, batching."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import ROBOTS
from oracles import lagrangian as oracle

import jaxgait as jg


def random_state(key, scale=1.0):
    k1, k2, k3 = jax.random.split(key, 3)
    q = jax.random.uniform(k1, (7,), minval=-0.6, maxval=0.6) * scale
    dq = jax.random.normal(k2, (7,)) * 2.0 * scale
    ddq = jax.random.normal(k3, (7,)) * 10.0 * scale
    zero0 = jnp.ones(7).at[0].set(0.0)
    return q * zero0, dq * zero0, ddq * zero0


@jax.jit
def _power_balance(robot, amp, om, ph, t):
    """Along q(t) = amp sin(om t + ph): (joint power, dE/dt by a 4th-order central
    difference of the energy, the power's scale) at time t."""
    q_of_t = lambda t: amp * jnp.sin(om * t + ph)

    def total_energy(t):
        q = q_of_t(t)
        dq = jax.jacfwd(q_of_t)(t)
        X, dX = jg.ssp_coordinates(robot, q, dq)
        kin, pot = jg.energy(robot, X, dX)
        return kin + pot

    q = q_of_t(t)
    dq = jax.jacfwd(q_of_t)(t)
    ddq = jax.jacfwd(jax.jacfwd(q_of_t))(t)
    w = jg.ssp_inverse_dynamics(robot, q, dq, ddq)
    power = w.torque @ jg.joint_angles(dq)
    h = 1e-3  # 4th-order central difference: error ~ h^4 * E^(5) ~ 1e-11
    e = [total_energy(t + k * h) for k in (-2, -1, 1, 2)]
    dEdt = (e[0] - 8 * e[1] + 8 * e[2] - e[3]) / (12 * h)
    return power, dEdt, jnp.sum(jnp.abs(w.torque * jg.joint_angles(dq)))


@pytest.mark.parametrize("name", list(ROBOTS))
def test_power_balance(name):
    """Gamma . dtheta/dt = dE/dt along random smooth SSP motions (foot fixed, no ground work):
    5 motions x 3 instants, one compiled batch for every robot."""
    robot = ROBOTS[name]
    key = jax.random.PRNGKey(0)
    motions = []
    for _ in range(5):
        key, ka, kw, kp = jax.random.split(key, 4)
        amp = jax.random.uniform(ka, (7,), minval=0.1, maxval=0.5).at[0].set(0.0)
        om = jax.random.uniform(kw, (7,), minval=1.0, maxval=6.0)
        ph = jax.random.uniform(kp, (7,), minval=0, maxval=6.28)
        motions += [(amp, om, ph, t) for t in (0.1, 0.37, 0.8)]
    amp, om, ph, t = (jnp.stack(x) for x in zip(*motions, strict=True))
    power, dEdt, scale = jax.vmap(_power_balance, (None, 0, 0, 0, 0))(robot, amp, om, ph, t)
    err = np.abs(np.asarray(power - dEdt))
    assert np.all(err < 1e-6 * np.asarray(scale)), (err, scale)


@jax.jit
def _against_oracle(robot, q, dq, ddq):
    """jaxgait's D, Q, H, torques, wrench and impact, and the oracle's, for a batch of
    states (the free robot's hip moved away from the support foot)."""

    def one(q, dq, ddq):
        X, dX = jg.ssp_coordinates(robot, q, dq)
        X = X.at[7:].add(jnp.array([0.3, -0.2]))  # the free robot: any hip position
        w = jg.ssp_inverse_dynamics(robot, q, dq, ddq)
        imp = jg.impact(robot, q, dq)
        D, Q = jg.mass_matrix(robot, X), jg.gravity_forces(robot, X)
        H = jg.coriolis_forces(robot, X, dX)
        ours = (D, Q, H, w.torque, w.force, imp.dX, imp.impulse)
        refs = (oracle.D(robot, X), oracle.Q(robot, X), oracle.H(robot, X, dX))
        ref = (*refs, *oracle.inverse_dynamics(robot, q, dq, ddq), *oracle.impact(robot, q, dq))
        return ours, ref

    return jax.vmap(one)(q, dq, ddq)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_matches_autodiff_lagrangian(name):
    """D, H, Q, torques, wrench and impact equal a dense autodiff-of-the-Lagrangian oracle
    (8 random states, one compiled batch for every robot)."""
    robot = ROBOTS[name]
    key, keys = jax.random.PRNGKey(1), []
    for _ in range(8):
        key, k = jax.random.split(key)
        keys.append(k)
    q, dq, ddq = jax.vmap(random_state)(jnp.stack(keys))
    ours, ref = _against_oracle(robot, q, dq, ddq)
    names = ("D", "Q", "H", "torque", "force", "impact dX", "impulse")
    for what, a, b in zip(names, ours, ref, strict=True):
        rtol = 1e-7 if what in ("D", "Q", "H") else 1e-10  # as assert_allclose's default
        np.testing.assert_allclose(a, b, rtol=rtol, atol=1e-10, err_msg=what)


def test_mass_matrix_symmetric_positive():
    for robot in ROBOTS.values():
        q, _, _ = random_state(jax.random.PRNGKey(3))
        X, _ = jg.ssp_coordinates(robot, q)
        D = np.asarray(jg.mass_matrix(robot, X))
        np.testing.assert_allclose(D, D.T, atol=1e-14)
        assert np.linalg.eigvalsh(D).min() > 0


def ck_points_by_hand(r, X):
    """CK positions straight from docs/model.md §2: H = A1 + l1 u(q1) + l2 u(q2), etc."""
    u = lambda a: np.array([-np.sin(a), np.cos(a)])
    q, H = np.asarray(X[:7]), np.asarray(X[7:])
    l1, l2 = float(r.tibia_length), float(r.thigh_length)
    K1 = H - l2 * u(q[2])
    A1 = K1 - l1 * u(q[1])
    K2 = H - l2 * u(q[3])
    A2 = K2 - l1 * u(q[4])
    return dict(ankle0=A1, knee_c1=K1, knee_c2=K1, knee_c1_swing=K2, ankle5=A2, hip=H)


def test_rk_with_zero_radii_is_ck():
    ck = jg.hydroid("ck")
    rk0 = jg.hydroid("rk", r1=0.0, r2=0.0)
    tiny = jg.hydroid("rk", r1=1e-9, r2=1e-9)
    key = jax.random.PRNGKey(4)
    for _ in range(5):
        key, k = jax.random.split(key)
        q, dq, ddq = random_state(k)
        X, _ = jg.ssp_coordinates(ck, q)
        pts = jg.points(rk0, X)
        for name, ref in ck_points_by_hand(ck, X).items():
            np.testing.assert_allclose(pts[name], ref, atol=1e-15)
        a, b = jg.ssp_inverse_dynamics(ck, q, dq, ddq), jg.ssp_inverse_dynamics(rk0, q, dq, ddq)
        np.testing.assert_array_equal(a.torque, b.torque)
        np.testing.assert_array_equal(a.force, b.force)
        # and the RK formulas are continuous at r -> 0
        c = jg.ssp_inverse_dynamics(tiny, q, dq, ddq)
        np.testing.assert_allclose(c.torque, a.torque, atol=1e-6)
        ia, ic = jg.impact(ck, q, dq), jg.impact(tiny, q, dq)
        np.testing.assert_allclose(ic.dX, ia.dX, atol=1e-6)


def test_finite_gradients_at_zero_radii():
    q, dq, ddq = random_state(jax.random.PRNGKey(5))

    def work(r1, r2):
        robot = jg.hydroid("ck").replace(r1=r1, r2=r2)
        w = jg.ssp_inverse_dynamics(robot, q, dq, ddq)
        return jnp.sum(w.torque**2) + jnp.sum(jg.impact(robot, q, dq).dX ** 2)

    g = jax.grad(work, argnums=(0, 1))(0.0, 0.0)
    assert np.all(np.isfinite(g))
    # along r1 = r2 = s the function is smooth: compare with a one-sided difference
    s = 1e-7
    fd = (work(s, s) - work(0.0, 0.0)) / s
    np.testing.assert_allclose(g[0] + g[1], fd, rtol=1e-4)


def test_standing_still_and_straight():
    """Fz = M g, ZMP at the CoM's x, torques = static gravity torques by hand."""
    for robot in ROBOTS.values():
        z = jnp.zeros(7)
        w = jg.ssp_inverse_dynamics(robot, z, z, z)
        M = 2 * 0.678 + 2 * 2.188 + 2 * 5.025 + 29.270
        np.testing.assert_allclose(w.force[1], M * 9.81, rtol=1e-14)
        assert abs(float(w.force[0])) < 1e-12
        # both feet lie at the origin; all CoMs at x = 0 except the feet (x = 0.013)
        x_com = 2 * 0.678 * 0.013 / M
        np.testing.assert_allclose(w.zmp, x_com, rtol=1e-12)
        # only the swing foot's weight loads the joints: 0.678 * 9.81 * 0.013 N m
        t = 0.678 * 9.81 * 0.013
        np.testing.assert_allclose(w.torque, [t, t, t, -t, -t, -t], rtol=1e-12, atol=1e-14)


def test_static_torques_bent_posture():
    """Static torque of a pin joint = the moment of gravity of the bodies beyond it."""
    robot = ROBOTS["ck"]
    g = 9.81
    m, _ = oracle.masses(robot)
    key = jax.random.PRNGKey(6)
    for _ in range(5):
        key, k = jax.random.split(key)
        q, _, _ = random_state(k)
        X, _ = jg.ssp_coordinates(robot, q)
        coms, _, pts = oracle.body_frames(robot, X)
        x = np.asarray(coms[:, 0])
        mg = np.asarray(m) * g
        A1, H, A2 = (float(pts[n][0]) for n in ("A1", "H", "A2"))
        K1 = float(jg.points(robot, X)["knee_c1"][0])
        K2 = float(jg.points(robot, X)["knee_c1_swing"][0])
        above = lambda bodies, x0: sum(mg[b] * (x[b] - x0) for b in bodies)
        expected = [
            above([1, 2, 3, 4, 5, 6], A1),
            above([2, 3, 4, 5, 6], K1),
            above([3, 4, 5, 6], H),
            -above([3, 4, 5], H),
            -above([4, 5], K2),
            -above([5], A2),
        ]
        w = jg.ssp_inverse_dynamics(robot, q, jnp.zeros(7), jnp.zeros(7))
        np.testing.assert_allclose(w.torque, expected, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(w.force[1], float(np.sum(mg)), rtol=1e-12)
        np.testing.assert_allclose(w.zmp, float(np.sum(mg * x) / np.sum(mg)), atol=1e-12)


def landing_state(robot, step=0.4, hip_speed=0.8, foot_speed=-0.3):
    """A normal landing: the swing foot flat at x = step, coming down and forward."""
    hp = float(robot.ankle_height)

    def q_of_t(t):
        hip = jnp.array([step / 2 + hip_speed * t, 0.80 - 0.1 * t])
        sup = jg.leg_inverse_geometry(robot, hip - jnp.array([0.0, hp]))
        sw = jg.leg_inverse_geometry(robot, hip - jnp.array([step + 0.1 * t, hp + foot_speed * t]))
        return jnp.stack([0.0 * t, sup.tibia, sup.thigh, sw.thigh, sw.tibia, 0.0 * t, 0.05 + 0 * t])

    return q_of_t(0.0), jax.jacfwd(q_of_t)(0.0)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_impact_properties(name):
    robot = ROBOTS[name]
    q, dq = landing_state(robot)
    X, dXm = jg.ssp_coordinates(robot, q, dq)
    pts = jg.points(robot, X)
    assert abs(float(pts["sole5"][1])) < 1e-12 and abs(float(pts["heel5"][1])) < 1e-12
    imp = jg.impact(robot, q, dq)
    dXp = imp.dX
    # landing foot at rest: sole-point velocity and q5 rate are zero
    vel = lambda dx: jax.jvp(lambda x: jg.points(robot, x)["sole5"], (X,), (dx,))[1]
    np.testing.assert_allclose(vel(dXp), 0.0, atol=1e-12)
    assert abs(float(dXp[5])) < 1e-12
    # kinetic energy never increases
    km, _ = jg.energy(robot, X, dXm)
    kp, _ = jg.energy(robot, X, dXp)
    assert kp <= km + 1e-12
    np.testing.assert_allclose(km - kp, imp.kinetic_energy_loss, rtol=1e-10)
    # angular momentum about the landing sole point changes by exactly My
    o5 = pts["sole5"]

    def ang_mom(dx):
        coms, _, _ = oracle.body_frames(robot, X)
        vcom = jax.jvp(lambda x: oracle.body_frames(robot, x)[0], (X,), (dx,))[1]
        m, inertia = oracle.masses(robot)
        r = coms - o5
        return jnp.sum(m * (r[:, 0] * vcom[:, 1] - r[:, 1] * vcom[:, 0])) + jnp.sum(
            inertia * dx[:7]
        )

    np.testing.assert_allclose(ang_mom(dXp) - ang_mom(dXm), imp.impulse[2], atol=1e-10)
    # a normal landing pushes up on the foot, and the old support foot leaves the ground
    assert imp.impulse[1] > 0
    v0 = jax.jvp(lambda x: jg.points(robot, x)["sole0"], (X,), (dXp,))[1]
    assert v0[1] > 0


def test_vmap_mixed_batch_equals_loop():
    robots = [
        jg.hydroid("ck"),
        jg.hydroid("rk"),
        jg.hydroid("rk", r1=0.02, r2=0.07),
        jg.hydroid("rk", r1=0.09, r2=0.01),
    ]
    batch = jg.stack(robots)
    n = 1000
    keys = jax.random.split(jax.random.PRNGKey(7), n)
    q, dq, ddq = jax.vmap(random_state)(keys)
    inner = jax.vmap(jg.ssp_inverse_dynamics, in_axes=(None, 0, 0, 0))
    f = jax.jit(jax.vmap(inner, in_axes=(0, None, None, None)))
    out = f(batch, q, dq, ddq)
    imp = jax.jit(jax.vmap(jax.vmap(jg.impact, (None, 0, 0)), (0, None, None)))(batch, q, dq)
    for b, robot in enumerate(robots):
        for i in range(0, n, 7):
            w = jg.ssp_inverse_dynamics(robot, q[i], dq[i], ddq[i])
            np.testing.assert_allclose(out.torque[b, i], w.torque, rtol=1e-12, atol=1e-10)
            np.testing.assert_allclose(out.force[b, i], w.force, rtol=1e-12, atol=1e-10)
        for i in range(0, n, 97):
            np.testing.assert_allclose(
                imp.dX[b, i], jg.impact(robot, q[i], dq[i]).dX, rtol=1e-10, atol=1e-10
            )
    # a second call with the same shapes does not recompile
    size = f._cache_size()
    f(batch, q + 0.01, dq, ddq)
    assert f._cache_size() == size
    n_single = jg.ssp_inverse_dynamics._cache_size()
    jg.ssp_inverse_dynamics(robots[0], q[1], dq[1], ddq[1])
    assert jg.ssp_inverse_dynamics._cache_size() == n_single
