"""Inverse dynamics with any set of ground contacts (jaxgait/_model/contacts.py,
docs/contacts.md) against the readable Lagrangian oracle (tests/oracles/lagrangian.py):
the single support reproduces `jg.ssp_inverse_dynamics`; for a toe pivot, a heel-and-toe
stance and a double support, motions made by the oracle's forward dynamics from random
torques are inverted to the torques (under-actuated) or to the least-Joule torques
(over-actuated), to 1e-9."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracles import lagrangian as oracle

import jaxgait as jg
from jaxgait._model.contacts import (
    contact_conditions,
    contact_impact,
    contact_inverse_dynamics,
    contact_jacobian,
    contact_rows,
)

ROBOTS = {"ck": jg.hydroid("ck"), "rk": jg.hydroid("rk", r1=0.03, r2=0.07)}
JOULE = np.asarray(jg.hydroid_actuators(True).joule)


def oracle_points(r, X):
    """The contact points of the oracle (docs/model.md §2, written out there), and the
    support foot's toe and heel from its ankle."""
    _, q, pts = oracle.body_frames(r, X)
    hp, heel, toe = r.ankle_height, r.heel_to_ankle, r.foot_length - r.heel_to_ankle
    foot = lambda A, a, x: A + x * oracle.v(a) - hp * oracle.u(a)
    return {"flat0": jnp.concatenate([pts["sole0"], q[:1]]), "toe0": foot(pts["A1"], q[0], toe),
            "heel0": foot(pts["A1"], q[0], -heel), "flat5": jnp.concatenate([pts["sole5"], q[5:6]]),
            "toe5": pts["toe5"], "heel5": pts["heel5"]}  # fmt: skip


def oracle_forward(r, X, dX, gamma, contacts):
    """ddX and the contact forces of the free robot driven by gamma with `contacts` held:
    [[D, -A^T], [A, 0]] [ddX, F] = [S^T gamma - H - Q, -A' dX] (a dense solve)."""
    held = lambda x: jnp.concatenate([oracle_points(r, x)[c] for c in contacts])
    A = jax.jacfwd(held)(X)
    drift = jax.jvp(lambda x: jax.jvp(held, (x,), (dX,))[1], (X,), (dX,))[1]
    m = A.shape[0]
    kkt = jnp.block([[oracle.D(r, X), -A.T], [A, jnp.zeros((m, m))]])
    rhs = jnp.concatenate([oracle.S().T @ gamma - oracle.H(r, X, dX) - oracle.Q(r, X), -drift])
    sol = jnp.linalg.solve(kkt, rhs)
    return sol[:9], sol[9:], A


def state(seed):
    rng = np.random.default_rng(seed)
    X = np.concatenate([rng.uniform(-0.3, 0.3, 7) + [0, 0.1, 0.5, -0.2, 0.3, 0, 0.05], [0.1, 0.8]])
    return jnp.asarray(X), jnp.asarray(rng.normal(0, 1.0, 9)), jnp.asarray(rng.normal(0, 30, 6))


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_one_flat_foot_is_the_single_support(knee):
    r = ROBOTS[knee]
    rng = np.random.default_rng(7)
    q = np.r_[0.0, rng.uniform(-0.4, 0.4, 6)] + [0, 0.1, 0.5, -0.2, 0.3, 0, 0.05]
    dq, ddq = np.r_[0.0, rng.normal(0, 1, 6)], np.r_[0.0, rng.normal(0, 3, 6)]
    X, dX, ddX = oracle.ssp_state(r, jnp.asarray(q), jnp.asarray(dq), jnp.asarray(ddq))
    got = contact_inverse_dynamics(r, JOULE, X, dX, ddX, ("flat0",))
    want = jg.ssp_inverse_dynamics(r, q, dq, ddq)
    assert float(jnp.max(jnp.abs(got.torque - want.torque))) < 1e-9
    assert float(jnp.max(jnp.abs(got.force - want.force))) < 1e-9
    assert float(jnp.max(jnp.abs(got.residual))) < 1e-9


@pytest.mark.parametrize("knee", ["ck", "rk"])
@pytest.mark.parametrize("contacts", [("flat0", "flat5"), ("toe0", "flat5"), ("toe0", "heel5")])
def test_jacobian_and_drift_match_the_oracle(knee, contacts):
    r = ROBOTS[knee]
    X, dX, _ = state(1)
    A, drift = contact_jacobian(r, X, dX, contacts)
    held = lambda x: jnp.concatenate([oracle_points(r, x)[c] for c in contacts])
    assert A.shape == (contact_rows(contacts), 9)
    assert float(jnp.max(jnp.abs(A - jax.jacfwd(held)(X)))) < 1e-12
    want = jax.jvp(lambda x: jax.jvp(held, (x,), (dX,))[1], (X,), (dX,))[1]
    assert float(jnp.max(jnp.abs(drift - want))) < 1e-12


@pytest.mark.parametrize("knee", ["ck", "rk"])
@pytest.mark.parametrize("contacts", [("toe0",), ("heel5",)])
def test_a_point_contact_inverts_the_oracles_motion_to_its_torques(knee, contacts):
    """Under-actuated: the motion the oracle makes from torques gamma holds the
    unactuated equation, so the inverse gives gamma back with a zero residual; a motion
    that breaks it (ddX changed) leaves a residual."""
    r = ROBOTS[knee]
    for seed in range(3):
        X, dX, gamma = state(seed)
        ddX, F, _ = oracle_forward(r, X, dX, gamma, contacts)
        got = contact_inverse_dynamics(r, JOULE, X, dX, ddX, contacts)
        assert float(jnp.max(jnp.abs(got.torque - gamma))) < 1e-9
        assert float(jnp.max(jnp.abs(got.force - F))) < 1e-9
        assert float(jnp.max(jnp.abs(got.residual))) < 1e-9
        bad = contact_inverse_dynamics(r, JOULE, X, dX, ddX.at[6].add(1.0), contacts)
        assert float(jnp.max(jnp.abs(bad.residual))) > 1e-3


@pytest.mark.parametrize("knee", ["ck", "rk"])
@pytest.mark.parametrize("contacts", [("flat0", "flat5"), ("toe0", "heel5"), ("toe0", "flat5")])
def test_a_double_support_takes_the_least_joule_torques(knee, contacts):
    """Over-actuated: the oracle's motion from torques gamma is produced by the returned
    torques and forces exactly (residual 1e-9), with a Joule loss no larger than gamma's,
    and equal to the least Joule loss over the family, found independently by projecting
    gamma onto it with NumPy (the family: gamma + the null space of [S^T, A^T])."""
    r = ROBOTS[knee]
    for seed in range(3):
        X, dX, gamma = state(seed)
        ddX, F, A = oracle_forward(r, X, dX, gamma, contacts)
        got = contact_inverse_dynamics(r, JOULE, X, dX, ddX, contacts)
        assert float(jnp.max(jnp.abs(got.residual))) < 1e-9
        E = np.concatenate([np.asarray(oracle.S()).T, np.asarray(A).T], axis=1)
        null = np.linalg.svd(E)[2][9:].T  # (6 + m, m - 3)
        z0 = np.concatenate([np.asarray(gamma), np.asarray(F)])
        K = np.diag(np.r_[JOULE, np.zeros(len(F))])
        y = -np.linalg.solve(null.T @ K @ null, null.T @ K @ z0)
        best = z0 + null @ y
        joule = lambda g: float(np.sum(JOULE * np.asarray(g) ** 2))
        assert joule(got.torque) <= joule(gamma) * (1 + 1e-12)
        assert float(np.max(np.abs(np.asarray(got.torque) - best[:6]))) < 1e-9
        assert float(np.max(np.abs(np.asarray(got.force) - best[6:]))) < 1e-9


def test_contact_conditions_hold_inside_the_sole_and_the_cone():
    r = ROBOTS["ck"]
    toe, heel = float(r.foot_length - r.heel_to_ankle), float(r.heel_to_ankle)
    fz, mu = 300.0, 0.6
    inside = jnp.array([0.2 * fz, fz, 0.5 * toe * fz, 10.0, fz * 0.5])  # flat0, then toe5
    rows = contact_conditions(r, inside, ("flat0", "toe5"), mu)
    assert rows.shape == (8,) and float(jnp.min(rows)) > 0
    # a centre of pressure beyond the toe, behind the heel, slipping, lifting
    assert (
        float(contact_conditions(r, jnp.array([0.0, fz, 1.01 * toe * fz]), ("flat0",), mu)[3]) < 0
    )
    assert (
        float(contact_conditions(r, jnp.array([0.0, fz, -1.01 * heel * fz]), ("flat0",), mu)[4]) < 0
    )
    assert float(contact_conditions(r, jnp.array([0.7 * fz, fz]), ("toe0",), mu)[1]) < 0
    assert float(contact_conditions(r, jnp.array([0.0, -1.0]), ("heel5",), mu)[0]) < 0


@pytest.mark.parametrize("bad", [(), ("flat0", "flat0"), ("flat1",), ("toe",)])
def test_bad_contact_sets_name_the_valid_ones(bad):
    with pytest.raises(ValueError, match="contacts must be distinct names of"):
        contact_rows(bad)


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_a_flat_landing_is_the_studys_impact(knee):
    r = ROBOTS[knee]
    rng = np.random.default_rng(3)
    q = np.r_[0.0, rng.uniform(-0.3, 0.3, 6)] + [0, 0.1, 0.5, -0.2, 0.3, 0, 0.05]
    dq = np.r_[0.0, rng.normal(0, 1, 6)]
    X, dX, _ = oracle.ssp_state(r, jnp.asarray(q), jnp.asarray(dq), jnp.zeros(7))
    got = contact_impact(r, X, dX, ("flat5",))
    want = jg.impact(r, q, dq)
    assert float(jnp.max(jnp.abs(got.dX - want.dX))) < 1e-9
    assert float(jnp.max(jnp.abs(got.impulse - want.impulse))) < 1e-9
    assert abs(float(got.kinetic_energy_loss - want.kinetic_energy_loss)) < 1e-9


@pytest.mark.parametrize("knee", ["ck", "rk"])
@pytest.mark.parametrize("contacts", [("heel5",), ("toe0", "heel5"), ("flat0", "flat5")])
def test_an_impact_brings_its_contacts_to_rest_and_loses_energy(knee, contacts):
    """Against the oracle's KKT system of the impact (its own D and A), and the two laws
    any such impact obeys: the contacts at rest after it, and a loss >= 0 equal to the
    kinetic energy of the velocity jump, 1/2 (dX- - dX+)^T D (dX- - dX+)."""
    r = ROBOTS[knee]
    for seed in range(3):
        X, dXm, _ = state(seed)
        got = contact_impact(r, X, dXm, contacts)
        held = lambda x: jnp.concatenate([oracle_points(r, x)[c] for c in contacts])
        A, Dm = jax.jacfwd(held)(X), oracle.D(r, X)
        m = A.shape[0]
        kkt = jnp.block([[Dm, -A.T], [A, jnp.zeros((m, m))]])
        sol = jnp.linalg.solve(kkt, jnp.concatenate([Dm @ dXm, jnp.zeros(m)]))
        assert float(jnp.max(jnp.abs(got.dX - sol[:9]))) < 1e-9
        assert float(jnp.max(jnp.abs(got.impulse - sol[9:]))) < 1e-9
        assert float(jnp.max(jnp.abs(A @ got.dX))) < 1e-12
        jump = dXm - got.dX
        assert abs(float(got.kinetic_energy_loss) - 0.5 * float(jump @ Dm @ jump)) < 1e-9
        assert float(got.kinetic_energy_loss) >= 0
