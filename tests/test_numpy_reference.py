"""jaxgait.evaluate against an independent plain-NumPy criterion (tests/oracles/numpy_criterion.py).

The NumPy version is written from docs/model.md, not from jaxgait's source: its own forward
kinematics, leg inverse geometry (closed form for CK, brentq for RK), free mass matrix,
12 x 12 KKT impact, splines, Lobatto nodes and exact total variation. Both must agree
to ~1e-9 (relative, normwise per quantity) on gaits near the starting gaits, feasible
or not, for CK and two RK robots, Coulomb on/off, both constraint sets.
"""

import functools

import numpy as np
import pytest
from helpers import ROBOTS, generic_params
from oracles import numpy_criterion as nc

import jaxgait as jg

RTOL = 1e-9
N = 33
SCALARS = (
    "criterion",
    "penalized",
    "cost_of_transport",
    "joule",
    "coulomb",
    "viscous",
    "impact_loss_per_m",
    "step_length",
    "period",
)
VECTORS = ("impact_psi", "end_psi", "impulse", "t", "zmp")
# (N, k) arrays compared column by column: each column has its own unit
TABLES = ("psi", "q", "dq", "ddq", "torque", "force")


def _start(robot, speed):
    # generic gaits: at the stored exact optima, active constraints and joint rates that
    # vanish make two codes' rounding differ by more than the tolerance (helpers)
    return np.asarray(generic_params(robot, speed), dtype=float)


@functools.cache
def gaits(knee):
    """10 (p, speed): starting gaits at 3 speeds and perturbations of them (hip kept in
    reach: zH only lowered), plus the brief's hand-made 1 m/s gait."""
    robot = ROBOTS[knee]
    rng = np.random.default_rng(7)
    out = []
    for v in (0.3, 0.6, 0.9):
        p = _start(robot, v)
        out.append((p, v))
        for _ in range(2):
            q = p * (1 + rng.normal(0.0, 0.02, 16))
            q[0] = p[0] + rng.normal(0.0, 0.01)
            q[1] = p[1] - abs(rng.normal(0.0, 0.01))
            out.append((q, v))
    out.append((np.array([-0.25, 0.76, 0.0] + [0.0] * 12 + [0.55]), 1.0))
    return out


def _rel_err(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.max(np.abs(a), axis=0) if a.ndim == 2 else np.max(np.abs(a))
    return np.max(np.abs(a - b) / np.maximum(scale, 1e-300))


def _compare(ev, mine, rtol, dense):
    errs = {f: _rel_err(getattr(ev, f), mine[f]) for f in SCALARS + VECTORS + TABLES}
    scale = np.maximum(np.abs(np.asarray(ev.psi)).max(0), 1e-300)  # per constraint unit
    errs["psi_min"] = np.max(np.abs(np.asarray(ev.psi_min) - mine["psi_min"]) / scale)
    assert np.array_equal(np.asarray(ev.active), mine["active"])
    assert abs(float(ev.out_of_reach) - mine["out_of_reach"]) <= 1e-12
    if dense:
        d = np.asarray(ev.psi_min_dense) - mine["psi_min_dense"]
        errs["psi_min_dense"] = np.max(np.abs(d) / scale)
        d = np.asarray(ev.psi_min_ends) - mine["psi_min_ends"]
        errs["psi_min_ends"] = np.max(np.abs(d) / scale)
        assert bool(ev.feasible) == mine["feasible"]
    bad = {k: f"{v:.1e}" for k, v in errs.items() if not v <= rtol}
    assert not bad, bad


@pytest.mark.parametrize("cons", ["paper", "physical"])
@pytest.mark.parametrize("coulomb", [True, False])
@pytest.mark.parametrize("knee", list(ROBOTS))
def test_evaluate_matches_numpy(knee, coulomb, cons):
    robot, act = ROBOTS[knee], jg.hydroid_actuators(coulomb)
    m = nc.Model(robot, act)
    n_feasible = 0
    for k, (p, v) in enumerate(gaits(knee)):
        ev = jg.evaluate(robot, act, p, v, N, cons)
        assert float(ev.out_of_reach) == 0.0
        dense = k % 3 == 0  # the 8x resampling is slow in NumPy: check it on some gaits
        mine = nc.evaluate(m, p, v, N, cons, dense=dense)
        _compare(ev, mine, RTOL, dense)
        n_feasible += bool(ev.feasible)
        # jg.penalized is evaluate(dense=False).penalized: a second program to compile
        # buys nothing here; nc.penalized is the search objective the benchmark times
        pe = float(ev.penalized)
        assert abs(pe - nc.penalized(m, p, v, N, cons)) <= RTOL * abs(pe)
    assert n_feasible >= 3  # the unperturbed starting gaits


@pytest.mark.parametrize("knee", list(ROBOTS))
def test_edge_cases(knee):
    """T below 0.01 s (clamped, penalised), a very low hip, the hip out of reach.

    Out of reach, jaxgait's straight knee is acos(1 - 1e-14) = 1.4e-7 rad (a clip that keeps
    gradients finite, jaxgait/_model/kinematics.py), NumPy's exactly 0: C then agrees to ~1e-6,
    and C_E, whose penalties amplify that difference exponentially, only loosely when the
    gait violates its constraints badly (1e-3 at zH = 0.95 m)."""
    robot, act = ROBOTS[knee], jg.hydroid_actuators(True)
    m = nc.Model(robot, act)
    p0, v = gaits(knee)[3]
    for change, rtol_c, rtol_ce in (
        ((15, 0.005), RTOL, RTOL),
        ((15, -1.0), RTOL, RTOL),
        ((1, 0.3), RTOL, RTOL),
        ((1, p0[1] + 0.003), 1e-5, 1e-5),
        ((1, 0.95), 1e-5, 1e-2),
    ):
        p = p0.copy()
        p[change[0]] = change[1]
        for cons in ("paper", "physical"):
            ev = jg.evaluate(robot, act, p, v, N, cons)
            mine = nc.evaluate(m, p, v, N, cons, dense=False)
            errs = {f: _rel_err(getattr(ev, f), mine[f]) for f in ("criterion", "penalized")}
            ok = errs["criterion"] <= rtol_c and errs["penalized"] <= rtol_ce
            assert ok, (change, cons, errs)
            assert abs(float(ev.out_of_reach) - mine["out_of_reach"]) <= 1e-12
            assert (float(ev.out_of_reach) > 0) == (change[0] == 1 and change[1] > p0[1])
            assert float(ev.period) == mine["period"]


def test_building_blocks():
    """Nodes, mass matrix and impact against jaxgait's public functions."""
    s, w = jg.lobatto_nodes(N)
    s2, w2 = nc.lobatto(N)
    assert np.allclose(s, s2, rtol=0, atol=1e-15) and np.allclose(w, w2, rtol=0, atol=1e-15)
    rng = np.random.default_rng(0)
    for knee in ROBOTS:
        robot = ROBOTS[knee]
        m = nc.Model(robot, jg.hydroid_actuators(True))
        q = np.r_[0.0, rng.uniform(-0.5, 0.5, 6)]
        dq = np.r_[0.0, rng.normal(0, 2, 6)]
        D = np.asarray(jg.mass_matrix(robot, np.r_[q, 0.1, 0.8]))
        assert np.allclose(D, nc.mass_matrix(m, q), rtol=0, atol=1e-12 * np.abs(D).max())
        imp = jg.impact(robot, q, dq)
        xp, impulse, _ = nc.impact(m, q, dq)
        assert _rel_err(imp.impulse, impulse) <= RTOL
        assert _rel_err(imp.dX, xp) <= RTOL


def test_total_variation_is_exact():
    """The exact TV equals a fine sampled TV (up to the sampling error)."""
    robot = jg.hydroid("rk")
    m = nc.Model(robot, jg.hydroid_actuators(True))
    p, v = gaits("rk")[1]
    step = nc.build_step(m, p, v)
    s = np.linspace(0, 1, 20001)
    th = np.array([nc.S_JOINT @ nc.sample(step, x)[0] for x in s])
    tv = np.abs(np.diff(th, axis=0)).sum(0)
    assert np.allclose(nc.total_variation(step), tv, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("knee", list(ROBOTS))
def test_prescribed_step_length_matches_numpy(knee):
    """The step-length rows (Constraints.step_length) against the oracle's own: met,
    too short and too long, in both sets."""
    robot, act = ROBOTS[knee], jg.hydroid_actuators(True)
    m = nc.Model(robot, act)
    p, v = gaits(knee)[0]
    L = v * p[15]
    for cons in ("paper", "physical"):
        for L0 in (L, L - 2e-3, L + 5e-4):
            ev = jg.evaluate(robot, act, p, v, N, jg.constraint_set(cons, step_length=L0),
                             dense=False)  # fmt: skip
            mine = nc.evaluate(m, p, v, N, cons, dense=False, step_length=L0)
            np.testing.assert_allclose(ev.end_psi, mine["end_psi"], rtol=RTOL, atol=1e-12)
            np.testing.assert_allclose(float(ev.penalized), mine["penalized"], rtol=RTOL)
            assert bool(ev.feasible) == mine["feasible"]


@pytest.mark.parametrize("knee", list(ROBOTS))
def test_hip_height_and_clearance_profile_match_numpy(knee):
    """The hip-height rows (Constraints.hip_min, hip_max) and the clearance envelope's
    height and power against the oracle's own: bounds that hold, that cut the hip's
    range from below and from above, a wider and a narrower envelope, in both sets."""
    robot, act = ROBOTS[knee], jg.hydroid_actuators(True)
    m = nc.Model(robot, act)
    p, v = gaits(knee)[0]
    hip = np.array([nc.ssp_hip(m, *nc.sample(nc.build_step(m, p, v), s)[:2])[0][1]
                    for s in nc.lobatto(N)[0]])  # fmt: skip
    lo, hi = float(hip.min()), float(hip.max())
    cases = [  # (hip_min, hip_max, clearance, power): bounds that hold, one that cuts below
        (lo - 0.01, hi + 0.01, 0.02, 2.0),  # and one above
        (lo + 0.3 * (hi - lo), 0.0, 0.03, 1.5),
        (0.0, hi - 0.3 * (hi - lo), 0.01, 4.0),
    ]
    seen = set()
    for hmin, hmax, h, power in cases:
        for cons in ("paper", "physical"):
            c = jg.constraint_set(cons, hip_min=hmin, hip_max=hmax, clearance=h,
                                  clearance_power=power)  # fmt: skip
            ev = jg.evaluate(robot, act, p, v, N, c)
            mine = nc.evaluate(m, p, v, N, cons, hip_min=hmin, hip_max=hmax, clearance=h,
                               clearance_power=power)  # fmt: skip
            _compare(ev, mine, RTOL, dense=True)
            pe = float(ev.penalized)
            assert abs(pe - mine["penalized"]) <= RTOL * abs(pe)
            seen.add((cons, bool(ev.feasible)))
    assert ("paper", True) in seen and ("paper", False) in seen  # the bounds bite
    i = list(jg.SSP_CONSTRAINTS).index("hip_height_min")
    np.testing.assert_allclose(np.asarray(ev.psi)[:, i], hip - 0.0, rtol=0, atol=1e-12)
