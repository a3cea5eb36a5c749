"""The energy the supply delivers (jaxgait/_gait/supply.py, docs/friction.md): the joints'
work over a cyclic step is the landing's kinetic energy loss; the regenerative supply
energy (the criterion with the Joule loss on the motor torque plus the impact loss) is
the integral of the motors' electrical power; without regeneration it can only be more."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import generic_params
from oracles.directional import check_directional

import jaxgait as jg
from jaxgait._gait.supply import _motor_powers


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_the_joints_work_over_a_step_is_the_impact_loss(knee):
    """Energy balance of a cyclic gait, on the Lobatto nodes of `evaluate` (spectral:
    1e-12) and on the supply's uniform samples (trapezoid: 1e-6)."""
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(True)
    p = jg.initial_params(robot, 1.0, True, "physical")
    ev = jg.evaluate(robot, act, p, 1.0, 65)
    rates = np.asarray(ev.dq) @ np.asarray(jg.joint_matrix())[:, :7].T
    w = np.asarray(jg.lobatto_nodes(65)[1]) * float(ev.period)
    work = float(w @ np.sum(np.asarray(ev.torque) * rates, axis=1)) / float(ev.step_length)
    loss = float(ev.impact_loss_per_m)
    assert abs(work - loss) < 1e-12 * loss
    sup = jg.supply_energy(robot, act, p, 1.0)
    assert abs(float(sup.work) - loss) < 1e-6 * loss


@pytest.mark.parametrize("coulomb", [False, True])
def test_the_regenerative_supply_energy_is_the_motors_power_integrated(coulomb):
    """C (Joule on the motor torque, exact Coulomb term) + impact loss / L against the
    trapezoid rule of sum_j P_j on 4,001 samples (the Coulomb torque's jumps where a rate
    crosses zero limit the rule's accuracy)."""
    robot, act = jg.hydroid("ck"), jg.hydroid_actuators(coulomb)
    p = jnp.asarray(jg.initial_params(robot, 1.0, coulomb, "physical"))
    sup = jg.supply_energy(robot, act, p, 1.0)
    step, s, P, _ = _motor_powers(robot, act, p, 1.0, 4001)
    t = np.asarray(s) * float(step.period)
    dense = np.trapezoid(np.sum(np.asarray(P), axis=1), t) / float(step.step_length)
    assert abs(float(sup.regenerative) - dense) < 2e-3 * dense
    ev = jg.evaluate(robot, act, p, 1.0, criterion="C_motor")
    assert abs(float(sup.regenerative) - float(ev.criterion + ev.impact_loss_per_m)) < 1e-12 * dense


def test_without_regeneration_the_supply_delivers_more():
    robot, act = jg.hydroid("rk"), jg.hydroid_actuators(True)
    p = jg.initial_params(robot, 1.0, True, "physical")
    sup = jg.supply_energy(robot, act, p, 1.0)
    ev = jg.evaluate(robot, act, p, 1.0, criterion="C_motor")
    assert float(sup.no_regeneration) >= float(sup.regenerative) > float(ev.criterion)
    gear = act.replace(friction=jg.Friction(load=0.15, load_back=0.3))
    with_gear = jg.supply_energy(robot, gear, p, 1.0)
    assert float(with_gear.regenerative) > float(sup.regenerative)
    assert float(with_gear.no_regeneration) > float(sup.no_regeneration)


def test_a_bad_sample_count_is_refused():
    robot, act = jg.hydroid("ck"), jg.hydroid_actuators(True)
    with pytest.raises(ValueError, match="n_uniform must be an integer >= 3, got 2"):
        jg.supply_energy(robot, act, jg.initial_params(robot, 1.0), 1.0, n_uniform=2)


@pytest.mark.slow  # (a program per criterion: the fast tier's budget)
def test_each_criterion_has_one_name_and_is_made_of_its_parts():
    """`criterion=` of evaluate: "C_imp" is C plus the impact loss per metre, "supply" is
    "C_motor" plus it and equals `supply_energy`'s regenerative energy; the search
    objective takes the same names; a name that is not one is refused, naming it."""
    robot, act = jg.hydroid("rk"), jg.hydroid_actuators(True)
    p = jnp.asarray(jg.initial_params(robot, 1.0, True, "physical"))
    ev = {c: jg.evaluate(robot, act, p, 1.0, criterion=c, traces=False) for c in jg.CRITERIA}
    imp = float(ev["C"].impact_loss_per_m)
    assert imp > 1.0
    np.testing.assert_allclose(float(ev["C_imp"].criterion), float(ev["C"].criterion) + imp,
                               rtol=1e-13)  # fmt: skip
    np.testing.assert_allclose(float(ev["supply"].criterion),
                               float(ev["C_motor"].criterion) + imp, rtol=1e-13)  # fmt: skip
    assert float(ev["C_motor"].criterion) != float(ev["C"].criterion)
    sup = jg.supply_energy(robot, act, p, 1.0)
    assert float(sup.regenerative) == float(ev["supply"].criterion)
    cons = jg.constraint_set("physical")
    for c in jg.CRITERIA:  # the search objective's C_E: the same criterion, penalised
        f = jg.objective(33, c)  # (eager: the scalar form, which rounds otherwise)
        np.testing.assert_allclose(float(f(p, robot, act, cons, 1.0)),
                                   float(ev[c].penalized), rtol=1e-8)  # fmt: skip
    for bad in ("electrical", True, None):
        with pytest.raises(ValueError, match=f"criterion must be one of 'C', .*got {bad!r}"):
            jg.evaluate(robot, act, p, 1.0, criterion=bad)


@pytest.mark.slow  # (a program per criterion: the fast tier's budget)
@pytest.mark.parametrize("knee, coulomb", [("ck", True), ("rk", False)])
def test_the_supply_energy_without_regeneration_is_a_criterion(knee, coulomb):
    """criterion="supply_no_regen" on 33 Gauss-Lobatto nodes (its kinks smoothed) against
    `supply_energy`'s exact max(P, 0) on 40,001 equally spaced samples (0.1 %); never
    below the regenerative energy by more than its smoothing; the search objective is
    `evaluate`'s C_E, and its gradient matches central differences."""
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(coulomb)
    p = jnp.asarray(jg.initial_params(robot, 1.0, coulomb, "physical"))
    ev = jg.evaluate(robot, act, p, 1.0, criterion="supply_no_regen", traces=False)
    sup = jg.supply_energy(robot, act, p, 1.0, n_uniform=40001)
    assert abs(float(ev.criterion) / float(sup.no_regeneration) - 1) < 1e-3
    assert float(ev.criterion) > float(sup.regenerative) * (1 - 1e-3)
    cons = jg.constraint_set("physical")  # (eager, f rounds as the scalar form does)
    f = jg.objective(33, "supply_no_regen")
    np.testing.assert_allclose(float(f(p, robot, act, cons, 1.0)), float(ev.penalized),
                               rtol=1e-8)  # fmt: skip
    if knee == "rk":  # (the gradient's check once: a program of its own)
        return
    pg = generic_params(robot, 1.0)  # (where the penalties are smooth)
    check_directional(lambda x: f(x, robot, act, cons, 1.0), pg, seed=5, n=2, h=1e-7,
                      rtol=1e-3)  # (curved: the smoothed kinks; 1e-4 at h = 1e-7)  # fmt: skip


@pytest.mark.slow
def test_the_exact_solve_minimises_the_supply_energy_and_certifies_it():
    """solve_exact(criterion="supply") from the C optimum: certified, never above the
    supply energy of its start, equal to `supply_energy` at its gait, at least the
    C_motor of that gait (the impact loss is >= 0), and its sensitivities exist; the same
    for "supply_no_regen"."""
    robot, act = jg.hydroid("ck"), jg.hydroid_actuators(True)
    p0 = jg.initial_params(robot, 1.0, True, "physical")
    c_opt = jg.solve_exact(robot, act, p0, 1.0, "physical")
    assert c_opt.certified
    res = jg.solve_exact(robot, act, c_opt.p, 1.0, "physical", criterion="supply")
    assert res.certified, res.certificate
    start = float(jg.supply_energy(robot, act, c_opt.p, 1.0).regenerative)
    assert res.criterion <= start * (1 + 1e-12)
    at = jg.evaluate(robot, act, res.p, 1.0, criterion="supply", traces=False)
    np.testing.assert_allclose(res.criterion, float(at.criterion), rtol=1e-9)
    motor = jg.evaluate(robot, act, res.p, 1.0, criterion="C_motor", traces=False)
    assert res.criterion >= float(motor.criterion)
    sens = jg.sensitivities(robot, act, res, 1.0, "physical", criterion="supply")
    assert np.all(np.isfinite(sens.kJ)) and np.all(sens.kJ > 0)  # more winding loss costs more
    # without regeneration: certified, within 0.1 % of the exact max(P, 0) on 40,001
    # samples at its gait, never above its start, and at least the regenerative energy
    nr = jg.solve_exact(robot, act, c_opt.p, 1.0, "physical", criterion="supply_no_regen")
    assert nr.certified, nr.certificate
    dense = jg.supply_energy(robot, act, nr.p, 1.0, n_uniform=40001)
    assert abs(nr.criterion / float(dense.no_regeneration) - 1) < 1e-3
    at_start = jg.evaluate(robot, act, c_opt.p, 1.0, criterion="supply_no_regen", traces=False)
    assert nr.criterion <= float(at_start.criterion) * (1 + 1e-12)
    assert nr.criterion >= res.criterion * (1 - 1e-3)  # min no-regen >= min regen
    sens = jg.sensitivities(robot, act, nr, 1.0, "physical", criterion="supply_no_regen")
    assert np.all(np.isfinite(sens.kJ)) and np.all(sens.kJ >= 0)
    with pytest.raises(ValueError, match="criterion must be one of .*got 'supply_regen'"):
        jg.solve_exact(robot, act, c_opt.p, 1.0, "physical", criterion="supply_regen")
