"""A drive on the other leg (`jg.mirrored_drive`): a robot's knee (hip, ankle) drive
serves the support joint in one step and the swing joint in the next, so a leg's drive
is a pair. Checked against the step's own relabelling of the legs (`jg.relabel`) and
through the criterion, whose two knee drives cost what each costs alone."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgait as jg
from jaxgait.study import drive_codesign as dc

CK, RK = jg.hydroid("ck"), jg.hydroid("rk")


def _drives(robot):
    """A knee drive (thigh-tibia), a hip drive (trunk-thigh) and an ankle drive (tibia-
    foot) on the support leg."""
    lp = float(robot.tibia_length - robot.r1)
    return [
        jg.LinearDrive(1, 1, 2, [-0.06, lp - 0.12], [-0.07, 0.10], joule=2e-4),
        jg.LinearDrive(2, 6, 2, [-0.08, 0.12], [-0.06, 0.15], joule=2e-4),
        jg.LinearDrive(0, 0, 1, [-0.05, 0.02], [-0.04, 0.20], joule=2e-4),
    ]


@pytest.mark.parametrize("robot", [CK, RK], ids=["ck", "rk"])
def test_the_mirrored_drive_is_the_drive_on_the_relabelled_robot(robot):
    """For any posture q, the mirrored drive at the relabelled posture (legs swapped)
    has the original's length, and its moment arms are the original's in reversed joint
    order (relabelling reverses theta); joint j -> 5 - j, bodies to their counterparts."""
    rng = np.random.default_rng(3)
    for drive in _drives(robot):
        m = jg.mirrored_drive(drive)
        assert m.joint == 5 - drive.joint and m.joints == tuple(5 - j for j in drive.joints)
        for _ in range(4):
            q = jnp.asarray(rng.uniform(-0.4, 0.4, 7)).at[0].set(0.0)
            q = q.at[2].set(q[1] + 0.3)  # a bent support knee, as a gait has it
            qm = jg.relabel(q)
            length, arms = jg.drive_length(robot, drive, q), jg.moment_arms(robot, drive, q)
            np.testing.assert_allclose(jg.drive_length(robot, m, qm), length, rtol=1e-13)
            np.testing.assert_allclose(jg.moment_arms(robot, m, qm), arms[::-1], atol=1e-13)
        np.testing.assert_array_equal(m.tip_point, drive.tip_point)
        assert jg.mirrored_drive(m).base == drive.base and jg.mirrored_drive(m).tip == drive.tip


def test_two_knee_drives_cost_the_sum_of_each_alone():
    """The criterion with both knees' drives (`knee_drives`) against the rotary robot
    and each drive alone: the drives' terms replace their joints' terms, so
    C(both) - C(rotary) = (C(support) - C(rotary)) + (C(swing) - C(rotary))."""
    act = jg.hydroid_actuators(True)
    p = jg.initial_params(CK, 1.0, True, "physical")
    support, swing = dc.knee_drives(CK, dc.START)
    C = {k: float(jg.evaluate(CK, act.replace(drives=d), p, 1.0).criterion)
         for k, d in (("rotary", ()), ("support", (support,)), ("swing", (swing,)),
                      ("both", (support, swing)))}  # fmt: skip
    want = C["support"] + C["swing"] - C["rotary"]
    assert abs(C["both"] - want) <= 1e-9 * C["rotary"]
    assert abs(C["swing"] - C["rotary"]) > 1e-3  # the swing knee's drive counts


@pytest.mark.parametrize("robot", [CK, RK], ids=["ck", "rk"])
def test_a_placement_measures_its_points_from_the_joint(robot):
    """The co-design's designs are measured from the joint (`PLACEMENTS`): with every
    joint angle 0 the bodies stand in one vertical line, so points on it 0.1 m either
    side of the joint are 0.2 m apart (plus the rolling knee's r1 + r2 between the
    surfaces' centres), and the design's x offsets behind the line keep that."""
    gap = {"knee": float(robot.r1 + robot.r2), "hip": 0.0, "ankle": 0.0}
    q = jnp.zeros(7)
    for name in dc.PLACEMENTS:
        for x in (0.0, -0.05):
            drive = dc.joint_drive(robot, name, [x, -0.1 if name != "hip" else 0.1,
                                                 x, 0.1 if name != "hip" else -0.1])  # fmt: skip
            want = 0.2 + gap[name]
            np.testing.assert_allclose(jg.drive_length(robot, drive, q), want, rtol=1e-12)
            assert drive.joint == dc.PLACEMENTS[name].joint


def test_a_designer_names_an_unknown_joint():
    with pytest.raises(ValueError, match="joints must be distinct names of"):
        dc.DriveDesigner(CK, [1.0], joints=("elbow",))
