"""Linear drives (jaxgait/_model/drives.py, docs/drives.md): lengths against a closed
form, moment arms against central differences of l(q), the power identity, the rolling
knee's limit, batching, and the errors a bad drive gets."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracles.directional import check_directional

import jaxgait as jg
from jaxgait._model.drives import (
    MIN_MOMENT_ARM,
    LinearDrive,
    check_drive,
    drive_length,
    drive_power_terms,
    joint_posture,
    moment_arms,
    screw_drive_joule,
)

CK, RK = jg.hydroid("ck"), jg.hydroid("rk", r1=0.03, r2=0.07)
S7 = np.asarray(jg.joint_matrix())[:, :7]


def drives(robot):
    """One drive of each kind the study names: knee thigh-tibia and trunk-tibia, hip
    trunk-thigh, ankle tibia-foot, and the swing leg's knee."""
    l1 = float(robot.tibia_length - robot.r1)
    return {
        "knee thigh-tibia": LinearDrive(1, 1, 2, [-0.08, l1 - 0.2], [-0.08, 0.15], joule=0.4),
        "knee trunk-tibia": LinearDrive(1, 1, 6, [0.07, l1 - 0.15], [0.08, 0.10], joule=0.4),
        "hip trunk-thigh": LinearDrive(2, 2, 6, [0.07, 0.25], [0.08, 0.10], joule=0.4),
        "ankle tibia-foot": LinearDrive(0, 0, 1, [-0.05, 0.02], [-0.06, 0.15], joule=0.4),
        "swing knee": LinearDrive(4, 4, 3, [-0.08, l1 - 0.2], [-0.08, 0.15], joule=0.4),
    }


def random_q(seed, n=5):
    return np.random.default_rng(seed).uniform(-0.5, 0.5, (n, 7)) + np.array(
        [0.0, 0.1, 0.6, -0.3, 0.2, 0.0, 0.05]
    )


@pytest.mark.parametrize("robot", [CK, RK], ids=["ck", "rk"])
def test_moment_arms_are_central_differences_of_the_length(robot):
    h = 1e-6
    for name, d in drives(robot).items():
        for q in random_q(1):
            r = np.asarray(moment_arms(robot, d, jnp.asarray(q)))
            for j in range(6):
                # move theta_j alone: q + dq with S7 dq = e_j (q0 fixed)
                dq = np.concatenate([[0.0], np.linalg.solve(S7[:, 1:], np.eye(6)[j])])
                lp = float(drive_length(robot, d, jnp.asarray(q + h * dq)))
                lm = float(drive_length(robot, d, jnp.asarray(q - h * dq)))
                fd = (lp - lm) / (2 * h)
                assert abs(r[j] - fd) < 1e-8, (name, j, r[j], fd)
            off = [j for j in range(6) if j not in d.joints]
            assert np.all(np.abs(r[off]) < 1e-12), (name, r)  # joints it does not span
            assert abs(r[d.joint]) > 1e-4, (name, r)


def test_a_revolute_knee_drive_on_the_link_axes_is_the_law_of_cosines():
    """Points a above the knee on the thigh's axis and b below it on the tibia's:
    l^2 = a^2 + b^2 + 2 a b cos(theta), r = -a b sin(theta) / l."""
    a, b = 0.11, 0.13
    l1 = float(CK.tibia_length)
    d = LinearDrive(1, 1, 2, [0.0, l1 - b], [0.0, a], joule=1.0)
    for theta in (0.05, 0.4, 1.1, 1.9):
        q = jnp.asarray(joint_posture(theta, 1))
        ell = np.sqrt(a * a + b * b + 2 * a * b * np.cos(theta))
        assert abs(float(drive_length(CK, d, q)) - ell) < 1e-13
        r = -a * b * np.sin(theta) / ell
        assert abs(float(moment_arms(CK, d, q)[1]) - r) < 1e-13


@pytest.mark.parametrize("robot", [CK, RK], ids=["ck", "rk"])
def test_the_length_depends_on_the_spanned_joints_only(robot):
    d = drives(robot)["knee thigh-tibia"]
    q = random_q(2, 1)[0]
    base = float(drive_length(robot, d, jnp.asarray(q)))
    turned = float(drive_length(robot, d, jnp.asarray(q + 0.37)))  # the whole robot turned
    assert abs(turned - base) < 1e-13
    theta = S7 @ q
    for j in (0, 2, 3, 4, 5):  # the other joints moved, the knee kept
        th = theta.copy()
        th[j] += 0.3
        q2 = np.concatenate([[q[0]], np.linalg.solve(S7[:, 1:], th - S7[:, 0] * q[0])])
        assert abs(float(drive_length(robot, d, jnp.asarray(q2))) - base) < 1e-13


@pytest.mark.parametrize("robot", [CK, RK], ids=["ck", "rk"])
def test_the_drive_force_does_the_joints_work(robot):
    """F dl/dt = Gamma . dtheta/dt with Gamma = F r (F = 1 N), dl/dt by forward mode."""
    for d in drives(robot).values():
        for q, dq in zip(random_q(3), random_q(4), strict=True):
            q, dq = jnp.asarray(q), jnp.asarray(dq)
            _, ldot = jax.jvp(lambda x: drive_length(robot, d, x), (q,), (dq,))
            power = moment_arms(robot, d, q) @ (S7 @ dq)
            assert abs(float(ldot) - float(power)) < 1e-13


def test_a_rolling_knee_of_vanishing_radii_is_the_revolute_knee():
    tiny = jg.hydroid("rk", r1=1e-9, r2=1e-9)
    for name in ("knee thigh-tibia", "knee trunk-tibia"):
        d_ck, d_rk = drives(CK)[name], drives(tiny)[name]
        for q in random_q(5):
            q = jnp.asarray(q)
            assert abs(float(drive_length(tiny, d_rk, q) - drive_length(CK, d_ck, q))) < 1e-8
            dr = moment_arms(tiny, d_rk, q) - moment_arms(CK, d_ck, q)
            assert float(jnp.max(jnp.abs(dr))) < 1e-8


def test_the_rolling_contact_changes_the_knee_drive_moment_arm():
    """The same attachment points above and below the knee's rolling surfaces give a
    different moment arm on RK than on CK (the contact point moves as the knee bends)."""
    q = jnp.asarray(joint_posture(0.8, 1))
    ck = float(moment_arms(CK, drives(CK)["knee thigh-tibia"], q)[1])
    rk = float(moment_arms(RK, drives(RK)["knee thigh-tibia"], q)[1])
    assert abs(ck - rk) > 1e-3


def test_the_drives_losses_at_a_sample_are_its_own_units_losses():
    """`drive_power_terms` (what the criterion samples): kJ_lin F^2 with F = Gamma / r
    and Fv_lin (dl/dt)^2, with r from `moment_arms` (itself checked against differences)
    and dl/dt by central differences of l along the joint's motion alone."""
    d = LinearDrive(1, 1, 2, [-0.08, L1 - 0.2], [-0.08, 0.15], joule=0.4, viscous=30.0)
    theta, gamma, rate = 0.7, 5.0, 1.3  # rad, N m, rad/s
    q = joint_posture(theta, 1)
    dq = np.concatenate([[0.0], np.linalg.solve(S7[:, 1:], np.eye(6)[1])])  # dtheta_1 = 1
    h = 1e-6
    ldot = rate * (float(drive_length(CK, d, jnp.asarray(q + h * dq)))
                   - float(drive_length(CK, d, jnp.asarray(q - h * dq)))) / (2 * h)  # fmt: skip
    force = gamma / float(moment_arms(CK, d, jnp.asarray(q))[1])
    joule, viscous = (float(x) for x in drive_power_terms(CK, d, theta, gamma, rate))
    assert abs(joule - 0.4 * force**2) < 1e-9 * 0.4 * force**2
    assert abs(viscous - 30.0 * ldot**2) < 1e-7 * max(1.0, 30.0 * ldot**2)
    assert np.allclose(joint_posture(theta, 1) @ S7.T, theta * np.eye(6)[1], atol=1e-15)


def test_drives_batch_under_vmap_and_jit():
    ds = [LinearDrive(1, 1, 2, [0.06, 0.25 + 0.01 * k], [0.06, 0.10], joule=0.4) for k in range(4)]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *ds)
    q = jnp.asarray(joint_posture(0.5, 1))
    batch = jax.jit(jax.vmap(lambda d: moment_arms(CK, d, q)))(stacked)
    one = jnp.stack([moment_arms(CK, d, q) for d in ds])
    assert float(jnp.max(jnp.abs(batch - one))) < 1e-15


def test_check_drive_passes_a_good_drive_and_returns_its_stroke():
    d = drives(CK)["knee thigh-tibia"]
    lo, hi = check_drive(CK, d, 0.0, 1.5)
    ells = [float(drive_length(CK, d, jnp.asarray(joint_posture(t, 1)))) for t in (0.0, 1.5)]
    assert lo <= min(ells) + 1e-12 and hi >= max(ells) - 1e-12 and lo < hi


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(joint=1, base=2, tip=6), "joint 1 is not between support thigh and trunk"),
        (dict(base=1, tip=1), "base and tip must be two bodies"),
        (dict(joint=7), r"joint must be an integer in 0..5, got 7"),
        (dict(tip=9), r"tip must be an integer in 0..6, got 9"),
        (dict(joule=-0.1), r"joule must be >= 0, got -0.1"),
        (dict(coulomb=float("nan")), r"coulomb must be a finite number, got nan"),
        (dict(base_point=[0.0, float("inf")]), "base_point must be 2 finite numbers"),
        (dict(tip_point=[0.0, 0.1, 0.2]), "tip_point must be 2 finite numbers"),
        (dict(stroke_min=0.3, stroke_max=0.2), "stroke_max must exceed stroke_min"),
    ],
)
def test_a_bad_drive_is_refused_naming_the_field(kwargs, match):
    args = dict(joint=1, base=1, tip=2, base_point=[0.06, 0.27], tip_point=[0.06, 0.1], joule=0.4)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        LinearDrive(**args)


def test_check_drive_refuses_a_drive_without_a_moment_arm_or_out_of_stroke():
    l1 = float(CK.tibia_length)
    on_axes = LinearDrive(1, 1, 2, [0.0, l1 - 0.1], [0.0, 0.1], joule=0.4)  # r = 0 straight
    with pytest.raises(ValueError, match=f"moment arm .* must stay >= {MIN_MOMENT_ARM}"):
        check_drive(CK, on_axes, 0.0, 1.5)
    short = LinearDrive(1, 1, 2, [-0.08, l1 - 0.2], [-0.08, 0.15], joule=0.4, stroke_max=0.05)
    with pytest.raises(ValueError, match=r"beyond its stroke \[0, 0.05\] m"):
        check_drive(CK, short, 0.0, 1.5)
    with pytest.raises(ValueError, match="theta_max must exceed theta_min"):
        check_drive(CK, short, 1.0, 1.0)


def test_screw_drive_joule_from_motor_and_screw_constants():
    # R = 1 ohm, k_t = 1 N m/A, lead 2 pi m, efficiency 1: F = T, i = T, loss = F^2
    assert abs(screw_drive_joule(1.0, 1.0, 2 * np.pi) - 1.0) < 1e-15
    # halving the efficiency doubles the torque needed: four times the loss
    assert abs(screw_drive_joule(1.0, 1.0, 2 * np.pi, 0.5) - 4.0) < 1e-14
    for bad in (dict(resistance=-1.0), dict(lead=0.0), dict(efficiency=1.5)):
        args = dict(resistance=0.4, torque_constant=0.03, lead=0.002, efficiency=0.9)
        args.update(bad)
        with pytest.raises(ValueError, match=next(iter(bad))):
            screw_drive_joule(**args)


# --------------------------------------------------------------------------------------
# Linear drives in the criterion: Actuators.drives


from oracles.generic_gaits import GAITS  # noqa: E402

ACT = jg.hydroid_actuators(True)
PG = jnp.asarray(GAITS[("ck", True, "physical")][1.0])  # a gait with slack
L1 = float(CK.tibia_length)
# a knee drive with HYDROID's knee coefficients in its own units at r0 = 8 cm
KNEE = LinearDrive(1, 1, 2, [-0.08, L1 - 0.2], [-0.08, 0.15], joule=0.039 * 0.08**2,
                   coulomb=1.26 / 0.08, viscous=0.207 / 0.08**2)  # fmt: skip


def test_no_drives_leave_the_criterion_bit_for_bit():
    a = ACT.replace(drives=())
    ev, ev0 = jg.evaluate(CK, a, PG, 1.0), jg.evaluate(CK, ACT, PG, 1.0)
    assert float(ev.criterion) == float(ev0.criterion)
    assert float(ev.penalized) == float(ev0.penalized)


def test_a_knee_drive_costs_what_its_losses_integrate_to():
    """C with the knee drive minus C with the knee's rotary coefficients at zero (no
    drive) against the drive's own losses on 20,001 samples: kJ_lin (Gamma / r)^2 and
    Fv_lin (r dtheta)^2 by the trapezoid rule, Cs_lin times the length's variation summed
    over the samples (the criterion's is exact)."""
    zero = ACT.replace(joule=ACT.joule.at[1].set(0.0), coulomb=ACT.coulomb.at[1].set(0.0),
                       viscous=ACT.viscous.at[1].set(0.0))  # fmt: skip
    with_drive = zero.replace(drives=(KNEE,))
    added = float(jg.evaluate(CK, with_drive, PG, 1.0).criterion
                  - jg.evaluate(CK, zero, PG, 1.0).criterion)  # fmt: skip
    step = jg.build_step(CK, PG, 1.0)
    s = np.linspace(0.0, 1.0, 20001)
    q, dq, ddq = jg.sample_step(step, jnp.asarray(s))
    gamma = jax.vmap(lambda a, b, c: jg.ssp_inverse_dynamics(CK, a, b, c).torque[1])(q, dq, ddq)
    r = jax.vmap(lambda x: moment_arms(CK, KNEE, x)[1])(q)
    ell = jax.vmap(lambda x: drive_length(CK, KNEE, x))(q)
    rate = (dq @ S7.T)[:, 1]
    t = s * float(step.period)
    power = KNEE.joule * (gamma / r) ** 2 + KNEE.viscous * (r * rate) ** 2
    variation = np.sum(np.abs(np.diff(np.asarray(ell))))
    dense = (np.trapezoid(np.asarray(power), t) + float(KNEE.coulomb) * variation) / float(
        step.step_length
    )
    assert abs(added - dense) < 1e-5 * dense, (added, dense)


def test_the_search_objective_with_a_drive_and_its_gradient():
    a = ACT.replace(drives=(KNEE,))
    cons = jg.constraint_set("physical")
    f = jg.objective(jg.DEFAULT_SAMPLES)
    assert (
        abs(float(f(PG, CK, a, cons, 1.0)) - float(jg.evaluate(CK, a, PG, 1.0).penalized))
        < 1e-9 * 50
    )
    added = lambda p: f(p, CK, a, cons, 1.0) - f(p, CK, ACT, cons, 1.0)  # noqa: E731
    check_directional(added, PG, seed=4)


# a trunk-tibia knee drive (bi-articular: it spans the hip and the knee), the same
# coefficients, its tibia point behind the shank and its trunk point behind the hip
ACROSS = LinearDrive(1, 1, 6, [-0.07, L1 - 0.15], [-0.08, -0.05], joule=0.039 * 0.08**2,
                     coulomb=1.26 / 0.08, viscous=0.207 / 0.08**2)  # fmt: skip


def _dense_added(act_drive, drive, n=20001):
    """C with `drive` on the knee minus C without the knee's rotary terms, from first
    principles on n uniform samples: the drive's own losses at F = Gamma_knee / r_knee
    (`moment_arms` on all of q) and its rate sum_k r_k dtheta_k, and for the other joints
    it spans, their rotary Joule losses on Gamma_k - F r_k instead of Gamma_k."""
    step = jg.build_step(CK, PG, 1.0)
    s = np.linspace(0.0, 1.0, n)
    q, dq, ddq = jg.sample_step(step, jnp.asarray(s))
    gamma = np.asarray(jax.vmap(lambda a, b, c: jg.ssp_inverse_dynamics(CK, a, b, c).torque)(
        q, dq, ddq))  # fmt: skip
    r = np.asarray(jax.vmap(lambda x: moment_arms(CK, drive, x))(q))
    ell = np.asarray(jax.vmap(lambda x: drive_length(CK, drive, x))(q))
    rates = np.asarray(dq @ S7.T)
    force = gamma[:, 1] / r[:, 1]
    power = drive.joule * force**2 + drive.viscous * np.sum(r * rates, axis=1) ** 2
    for k in (k for k in drive.joints if k != 1):
        power = power + act_drive.joule[k] * ((gamma[:, k] - force * r[:, k]) ** 2
                                              - gamma[:, k] ** 2)  # fmt: skip
    t = s * float(step.period)
    work = np.trapezoid(power, t) + float(drive.coulomb) * np.sum(np.abs(np.diff(ell)))
    return work / float(step.step_length)


@pytest.mark.slow  # (its own programs: the fast tier's budget)
def test_a_drive_across_the_hip_and_the_knee_costs_what_its_losses_integrate_to():
    """A trunk-tibia knee drive: C's change against `_dense_added` (1e-5; the length's
    variation is sampled in both) and its force on its knee is the joint torque it takes
    (F r_knee = Gamma_knee)."""
    zero = ACT.replace(joule=ACT.joule.at[1].set(0.0), coulomb=ACT.coulomb.at[1].set(0.0),
                       viscous=ACT.viscous.at[1].set(0.0))  # fmt: skip
    a = zero.replace(drives=(ACROSS,))
    added = float(jg.evaluate(CK, a, PG, 1.0, 129).criterion
                  - jg.evaluate(CK, zero, PG, 1.0, 129).criterion)  # fmt: skip
    dense = _dense_added(a, ACROSS)
    assert abs(added - dense) < 1e-5 * abs(dense), (added, dense)
    (tr,) = jg.drive_traces(CK, a, PG, 1.0, n=5)
    step = jg.build_step(CK, PG, 1.0)
    q, dq, ddq = jg.sample_step(step, tr.s)
    gamma = jax.vmap(lambda x, y, z: jg.ssp_inverse_dynamics(CK, x, y, z).torque[1])(q, dq, ddq)
    np.testing.assert_allclose(tr.force * tr.moment_arm, gamma, rtol=1e-12)


@pytest.mark.slow  # (several drive sets: a program each)
def test_a_drive_across_the_hip_and_the_knee_shares_the_hip_and_has_its_limits():
    """With a trunk-thigh hip drive too, the two drives' torques at the hip sum to the
    hip's torque; the limit rows read the drive's own force and length; the search
    objective is evaluate's C_E with a gradient that matches central differences."""
    zero = ACT.replace(joule=ACT.joule.at[1].set(0.0), coulomb=ACT.coulomb.at[1].set(0.0),
                       viscous=ACT.viscous.at[1].set(0.0))  # fmt: skip
    a = zero.replace(drives=(ACROSS,))
    step = jg.build_step(CK, PG, 1.0)
    q, dq, ddq = jg.sample_step(step, jnp.linspace(0.0, 1.0, 5))
    hip = LinearDrive(2, 2, 6, [-0.07, 0.25], [-0.08, -0.05], joule=0.4)
    knee, hip_tr = jg.drive_traces(CK, a.replace(drives=(ACROSS, hip)), PG, 1.0, n=5)
    g_hip = jax.vmap(lambda x, y, z: jg.ssp_inverse_dynamics(CK, x, y, z).torque[2])(q, dq, ddq)
    r_hip = jax.vmap(lambda x: moment_arms(CK, ACROSS, x)[2])(q)
    np.testing.assert_allclose(hip_tr.force * hip_tr.moment_arm + knee.force * r_hip, g_hip,
                               rtol=1e-10, atol=1e-9)  # fmt: skip
    # its limit rows read its own force, length and moment arm on the knee
    lim = ACROSS.__class__(1, 1, 6, ACROSS.base_point, ACROSS.tip_point, ACROSS.joule,
                           stroke_max=1.0, force_max=5e3)  # fmt: skip
    b = zero.replace(drives=(lim,))
    names = jg.sample_constraints(b)
    ev = jg.evaluate(CK, b, PG, 1.0, 33, dense=False)
    (tl,) = jg.drive_traces(CK, b, PG, 1.0, n=3)  # s = 0, 1/2, 1: Lobatto nodes of 33
    mid = ev.psi[16]
    np.testing.assert_allclose(mid[names.index("drive_force_max[support knee]")],
                               5e3 - tl.force[1], rtol=1e-9)  # fmt: skip
    np.testing.assert_allclose(mid[names.index("drive_stroke_max[support knee]")],
                               1.0 - tl.length[1], rtol=1e-9)  # fmt: skip
    cons = jg.constraint_set("physical")
    f = jg.objective(jg.DEFAULT_SAMPLES)
    ev = jg.evaluate(CK, a, PG, 1.0)
    np.testing.assert_allclose(float(f(PG, CK, a, cons, 1.0)), float(ev.penalized), rtol=1e-9)
    check_directional(lambda p: f(p, CK, a, cons, 1.0) - f(p, CK, zero, cons, 1.0), PG,
                      seed=4)  # fmt: skip


def test_actuators_refuse_drives_they_cannot_take():
    hip = LinearDrive(2, 1, 6, [-0.07, L1 - 0.15], [0.08, -0.05], joule=0.4)  # hip and knee
    with pytest.raises(ValueError, match=r"drives\[1\] and drives\[0\] both span joint 1"):
        ACT.replace(drives=(ACROSS, hip))
    with pytest.raises(ValueError, match="two drives for joint 1"):
        ACT.replace(drives=(KNEE, KNEE))
    with pytest.raises(ValueError, match=r"drives\[0\] must be a LinearDrive"):
        ACT.replace(drives=(0.1,))


@pytest.mark.slow
@pytest.mark.parametrize("drive", [KNEE, ACROSS], ids=["thigh-tibia", "trunk-tibia"])
def test_the_exact_solve_with_a_knee_drive_certifies(drive):
    a = ACT.replace(drives=(drive,))
    p = jg.initial_params(CK, 1.0, True, "physical")
    res = jg.solve_exact(CK, a, p, 1.0, "physical")
    assert res.certified, (res.result, float(res.certificate.kkt_residual))
    assert bool(jg.check_feasible(CK, a, res.p, 1.0, "physical")[0])


def test_sensitivities_without_drives_have_none():
    p = jg.initial_params(CK, 1.0, True, "physical")
    res = jg.solve_exact(CK, ACT, p, 1.0, "physical")
    s = jg.sensitivities(CK, ACT, res, 1.0, "physical")
    assert s.drives == () and "drives" not in s.as_dict()


@pytest.mark.slow
def test_what_moving_a_mounting_point_costs_is_the_resolved_difference():
    """dC*/d(the thigh point's height) by the envelope theorem against central
    differences of C* re-solved from the optimum (h = 1 mm), and the drive's other
    derivatives finite; as_dict carries them."""

    def drive(dz):
        return LinearDrive(1, 1, 2, [-0.08, L1 - 0.2], [-0.08, 0.15 + dz], joule=KNEE.joule,
                           coulomb=KNEE.coulomb, viscous=KNEE.viscous)  # fmt: skip

    p = jg.initial_params(CK, 1.0, True, "physical")
    a = ACT.replace(drives=(drive(0.0),))
    res = jg.solve_exact(CK, a, p, 1.0, "physical")
    s = jg.sensitivities(CK, a, res, 1.0, "physical")
    h = 1e-3
    solve = lambda x: jg.solve_exact(CK, ACT.replace(drives=(drive(x),)), res.p, 1.0, "physical")  # noqa: E731
    c = [float(solve(x).criterion) for x in (h, -h)]
    fd = (c[0] - c[1]) / (2 * h)
    assert abs(float(s.drives[0]["tip_point"][1]) - fd) < 1e-3 * max(1.0, abs(fd)), fd
    # dC*/dCs_lin is the length's variation per metre (the constraints do not depend on
    # the drive): against the variation summed over 20,001 samples of the optimum
    step = jg.build_step(CK, jnp.asarray(res.p), 1.0)
    q, _, _ = jg.sample_step(step, jnp.linspace(0.0, 1.0, 20001))
    ell = np.asarray(jax.vmap(lambda x: drive_length(CK, drive(0.0), x))(q))
    variation = np.sum(np.abs(np.diff(ell))) / float(step.step_length)
    assert abs(s.drives[0]["coulomb"] - variation) < 1e-6 * variation
    assert s.as_dict()["drives"][0]["tip_point"][1] == float(s.drives[0]["tip_point"][1])
    assert float(s.Cs[1]) == 0.0  # the knee's rotary Coulomb coefficient is not used


def test_check_drive_says_when_the_moment_arm_changes_sign():
    across = LinearDrive(1, 1, 2, [-0.12, L1 - 0.1], [-0.12, 0.08], joule=0.4)
    with pytest.raises(ValueError, match="its moment arm changes sign near theta"):
        check_drive(CK, across, 0.0, 1.5)


@pytest.mark.slow
def test_the_gradient_design_of_the_mounting_points_beats_a_grid():
    """jaxgait.study.drive_codesign at 1 m/s (CK, Coulomb on, physical): L-BFGS-B on the
    envelope gradient ends at least as low as the best of a grid of thigh points (the
    tibia point at its start), and below the start itself."""
    from jaxgait.study import drive_codesign as dc

    designer = dc.DriveDesigner(CK, [1.0], say=lambda s: None)
    start = designer.solve(np.asarray(dc.START), keep=False)["J"]
    opt = dc.optimise(designer, maxiter=4)["best"]["J"]
    lo, hi = dc.BOX[2], dc.BOX[3]
    grid = [designer.solve(np.array([*dc.START[:2], x, z]), keep=False)["J"]
            for x in lo for z in hi]  # fmt: skip
    assert opt <= min(grid) * (1 + 1e-6) and opt < start
