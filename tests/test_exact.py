"""The exact-constraint solve (`jg.solve_exact`), its KKT certificate and the envelope-
theorem sensitivities (`jg.sensitivities`), each checked against something independent:
the knee coordinates against the inverse geometry, the solution against `jg.evaluate`,
`jg.check_feasible` and a KKT check from finite differences,
the multipliers on a problem with a known answer, dC*/dCs against the total variation
of the joint angles, and dC*/dtheta against re-optimised central differences."""

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import generic_params

import jaxgait as jg
from jaxgait._gait.step import joint_total_variation
from jaxgait._model.dynamics import joint_matrix
from jaxgait._solvers.certificate import kkt_certificate
from jaxgait.study.codesign import SAME_J

N = 33  # samples: the default (programs shared with the doc examples and the study)
V = 1.0


@pytest.mark.parametrize("knee", ["ck", "rk"])
@pytest.mark.parametrize("speed", [0.3, 1.0, 1.4])
def test_knee_coordinates_round_trip(knee, speed):
    robot = jg.hydroid(knee)
    p = np.asarray(jg.initial_params(robot, speed))
    u = np.asarray(jg.to_knee_coordinates(robot, p, speed))
    # the knee angles are those of the inverse geometry at the start posture
    hp = float(robot.ankle_height)
    L = speed * p[15]
    sup = jg.leg_inverse_geometry(robot, p[0:2] - np.array([0.0, hp]))
    sw = jg.leg_inverse_geometry(robot, p[0:2] - np.array([-L, hp]))
    np.testing.assert_allclose(u[:2], [float(sup.knee), float(sw.knee)], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(u[2:], p[2:])
    back = np.asarray(jg.from_knee_coordinates(robot, u, speed))
    np.testing.assert_allclose(back, p, rtol=0, atol=1e-10)


def test_kkt_certificate_on_a_known_problem():
    # min (x0 - 2)^2 + (x1 + 1)^2  s.t.  g = 1 - x0 >= 0, x1 >= 0 (a bound): the solution
    # x = (1, 0) has lambda_g = 2 (grad C = (-2, 2) = -2 grad g + 2 e1)
    x = np.array([1.0, 0.0])
    grad = np.array([2 * (x[0] - 2), 2 * (x[1] + 1)])
    g = np.array([1 - x[0], 5.0])
    jac = np.array([[-1.0, 0.0], [0.0, 1.0]])
    lo, hi = np.array([-np.inf, 0.0]), np.array([np.inf, np.inf])
    res, act, lam, bidx, blam = kkt_certificate(grad, g, jac, lo, hi, x)
    assert res < 1e-12
    assert list(act) == [0] and list(bidx) == [1]
    np.testing.assert_allclose(lam, [2.0], rtol=1e-12)
    np.testing.assert_allclose(blam, [2.0], rtol=1e-12)
    # a point that is not optimal has a residual of order 1
    res2, *_ = kkt_certificate(np.array([-2.0, 1.0]), np.array([1.0, 5.0]), jac, lo, hi,
                               np.array([0.0, 1.0]))  # fmt: skip
    assert res2 > 0.5


@pytest.fixture(scope="module")
def solved():
    robot = jg.hydroid("ck")
    act = jg.hydroid_actuators(True)
    # a search's gait, not the stored optimum (where the solve would have nothing to do)
    p0 = np.asarray(generic_params(robot, V))
    res = jg.solve_exact(robot, act, p0, V, "physical", N)
    return robot, act, p0, res


def test_solution_is_feasible_certified_and_no_worse(solved):
    robot, act, p0, res = solved
    c0 = float(jg.evaluate(robot, act, p0, V, N).criterion)
    ev = jg.evaluate(robot, act, res.p, V, N)
    cert = res.certificate
    assert cert.feasible and bool(ev.feasible)
    ok, viol = jg.check_feasible(robot, act, res.p, V, "physical")
    assert bool(ok) and float(viol) == 0.0
    assert res.criterion == pytest.approx(float(ev.criterion), rel=1e-12)
    assert res.criterion <= c0
    assert cert.kkt_residual <= 1e-10  # polished (SLSQP alone ends at 1.1e-9 here)
    assert cert.binding and all(m >= 0 for _, _, m in cert.binding)
    assert res.result == 0 and jg.EXACT_RESULT_MESSAGES[res.result].startswith("certified")
    # the gait and its knee coordinates describe one gait
    np.testing.assert_allclose(jg.from_knee_coordinates(robot, res.u, V), res.p, atol=1e-12)


def test_the_result_groups_solution_certificate_and_stats(solved):
    """ExactResult(p, u, criterion, result, certificate, stats): the result code is the
    certificate's verdict, the binding list carries the multipliers of binding_index
    (then the bounds'), and the stats say how the solve went."""
    from jaxgait._solvers.exact import N_EXTRA

    robot, act, p0, res = solved
    assert res._fields == ("p", "u", "criterion", "result", "certificate", "stats")
    cert, st = res.certificate, res.stats
    assert res.certified == cert.certified == (res.result == 0)
    rows = cert.binding[: cert.binding_index.size]
    bounds = cert.binding[cert.binding_index.size :]
    np.testing.assert_array_equal([m for _, _, m in rows], cert.multipliers)
    assert all(n.startswith("bound:") and t is None for n, t, _ in bounds)
    assert not any(n.startswith("bound:") for n, _, _ in rows)
    assert all(t is None or 0.0 <= t <= 1.0 for _, t, _ in rows)
    assert cert.max_violation == 0.0 and np.all(cert.multipliers >= 0)
    c0 = float(jg.evaluate(robot, act, p0, V, N).criterion)
    assert st.start_criterion == pytest.approx(c0, rel=1e-12) and st.start_feasible in (True, False)
    assert 1 <= st.n_outer and 0 < st.n_fun and 0 < st.n_grad and st.wall_time > 0
    assert st.solve_feasible and st.solve_criterion == pytest.approx(res.criterion, rel=1e-6)
    assert isinstance(st.slsqp_success, bool) and isinstance(st.slsqp_message, str)
    assert st.grid_added.shape == st.grid_added_on.shape == (N_EXTRA,)
    assert len(jg.EXACT_RESULT_MESSAGES) == 4


def test_sensitivities_refuse_a_problem_other_than_the_results(solved):
    """The problem is passed as solve_exact took it; a call that is not the result's
    problem is refused where that shows at the optimum, naming the arguments."""
    robot, act, _, res = solved
    with pytest.raises(ValueError, match="got 33 .*before n_samples"):
        jg.sensitivities(robot, act, res, V, N)  # (the old order: n_samples fifth)
    with pytest.raises(ValueError, match="constraints must be 'paper' or 'physical'"):
        jg.sensitivities(robot, act, res, V, "bogus", N)
    for kw in ({"constraints": "paper"}, {"criterion": "C_imp"}, {"clearance": 0.03}):
        args = {"constraints": "physical", **kw}
        ((k, v),) = kw.items()
        with pytest.raises(ValueError, match=rf"{k}={v!r}.* not the one this result solved"):
            jg.sensitivities(robot, act, res, V, args.pop("constraints"), N, **args)
    with pytest.raises(ValueError, match="speed=1.1"):
        jg.sensitivities(robot, act, res, 1.1, "physical", N)


def test_kkt_holds_with_finite_difference_gradients(solved):
    """The certificate again, from central differences of C and of the constraints (not
    autodiff): the gradient of C is a non-negative combination of the active ones."""
    import jax.numpy as jnp

    from jaxgait._solvers.exact import N_EXTRA, N_GRID, _bounds, _compiled

    robot, act, _, res = solved
    _, value, _, _ = _compiled(N, N_GRID, N_EXTRA, "C")
    cons = jg.constraint_set("physical")
    args = (jnp.asarray(res.stats.grid_added), jnp.asarray(res.stats.grid_added_on))

    def f(u):
        C, g = value(robot, act, cons, jnp.asarray(u), V, *args)
        return float(C), np.asarray(g)

    C0, g0 = f(res.u)
    dC, dg = np.zeros(16), np.zeros((g0.size, 16))
    for k in range(16):
        h = 1e-6 * max(abs(res.u[k]), 1e-2)
        e = np.zeros(16)
        e[k] = h
        (cp, gp), (cm, gm) = f(res.u + e), f(res.u - e)
        dC[k], dg[:, k] = (cp - cm) / (2 * h), (gp - gm) / (2 * h)
    lo, hi = _bounds()
    rel, binding, lam, *_ = kkt_certificate(dC, g0, dg, lo, hi, res.u, tol=1e-5)
    assert rel < 1e-4
    assert binding.size and np.all(lam >= 0)


def test_coulomb_sensitivity_is_total_variation(solved):
    robot, act, _, res = solved
    s = jg.sensitivities(robot, act, res, V, "physical", N)
    step = jg.build_step(robot, res.p, V)
    tv = np.asarray(joint_total_variation(step, joint_matrix()[:, :7])) / float(step.step_length)
    np.testing.assert_allclose(s.Cs, tv, rtol=1e-6)  # (build_step places the posture by Newton)
    assert np.all(s.Fv > 0) and np.all(s.kJ >= 0)  # C grows with every loss coefficient
    # at the revolute knee one radius alone is no derivative (r1 = 0 or r2 = 0 is CK again)
    assert np.isnan(s.r1) and np.isnan(s.r2) and np.isfinite(s.R)
    assert set(s.as_dict()) == {"Cs", "Fv", "kJ", "mass", "mass_pairs", "r1", "r2", "R", "mu",
                                "h_clear", "step_length", "hip_min", "hip_max"}  # fmt: skip
    assert s.as_dict()["step_length"] is None  # a free step length: no dC*/dL0
    assert s.as_dict()["hip_min"] is None and s.as_dict()["hip_max"] is None  # no bounds
    # each leg body: half its pair's derivative (support one step, swing the next)
    np.testing.assert_allclose(s.mass, np.array(s.mass_pairs)[[0, 1, 2, 2, 1, 0, 3]]
                               / np.array([2, 2, 2, 2, 2, 2, 1]))  # fmt: skip


# A gait with the trunk hanging below the hip (a60 = -3.12 rad) that a CMA-ES search found
# on the "paper" set at CK, Coulomb on, 0.5 m/s (docs/global_search.md): without a bound on
# a60 the exact solve from it ends at C = 15.14 J/m with a60 = -3.116, 11 % below the
# upright optimum (docs/results/friction_study: 17.031 J/m)
TRUNK_DOWN = [-0.106585341402, 0.840528859508, -3.123956489224, 0.433597680911,
              0.435760971529, 0.754079015117, -0.878948190043, -0.300557485246,
              0.305857514344, 0.646150944725, -0.000391921833, 1.165512093682,
              1.94272963236, 2.304557866539, 0.595804318046, 0.429088151332]  # fmt: skip


def test_trunk_stays_upright():
    """The trunk's start angle a60 is a bound of the solve (|a60| <= 0.5 rad, docs/model.md
    7b): from the trunk-down gait the solve ends upright, at the study's optimum."""
    robot = jg.hydroid("ck")
    out = jg.solve_exact(robot, jg.hydroid_actuators(True), np.asarray(TRUNK_DOWN), 0.5,
                         "paper", N)  # fmt: skip
    assert jg.PARAM_LOWER[2] - 1e-12 <= out.p[2] <= jg.PARAM_UPPER[2] + 1e-12
    assert out.certified
    study = [r for r in _records() if (r["knee"], r["coulomb"], r["constraints"], r["speed"])
             == ("ck", True, "paper", 0.5)]  # fmt: skip
    assert out.criterion == pytest.approx(study[0]["criterion"], rel=1e-4)


def test_a_start_at_an_optimum_is_certified_with_its_touching_dips():
    """From a committed optimum (RK, Coulomb off, "paper", 0.8 m/s) the solve returns that
    point; its traces touch 0 between the fresh grid's samples, where no row carries a
    multiplier (KKT residual 2.8e-2 on that grid alone): the certificate adds the points
    where they come within NEAR of 0 and falls to ~3e-6. A quick solve (one round,
    certify=False) returns the same point, with no certificate."""
    (rec,) = [r for r in _records() if (r["knee"], r["coulomb"], r["constraints"], r["speed"])
              == ("rk", False, "paper", 0.8)]  # fmt: skip
    out = jg.solve_exact(jg.hydroid("rk"), jg.hydroid_actuators(False), np.asarray(rec["p"]),
                         0.8, "paper", N)  # fmt: skip
    # (the committed figure comes from the scalar-form program: the array form rounds
    # differently, and the solve ends 7e-9 away)
    assert out.certificate.feasible
    assert out.criterion == pytest.approx(rec["criterion"], rel=1e-8)
    assert out.certificate.kkt_residual < 1e-4
    # the study's quick solve: one round, no certificate, the same point
    quick = jg.solve_exact(jg.hydroid("rk"), jg.hydroid_actuators(False), np.asarray(rec["p"]),
                           0.8, "paper", N, outer=1, certify=False)  # fmt: skip
    assert np.isnan(quick.certificate.kkt_residual) and not quick.certified
    assert quick.certificate.binding == [] and quick.result == 2  # the certificate skipped
    assert quick.criterion == pytest.approx(out.criterion, rel=1e-9)


def test_sensitivity_matches_reoptimised_differences(solved):
    """dC*/dm_tibia against central differences of re-solved optima (more parameters and
    problems: dev/check_sensitivities.py, docs/exact.md)."""
    robot, act, _, res = solved
    s = jg.sensitivities(robot, act, res, V, "physical", N)
    h = 0.05  # kg
    c = [jg.solve_exact(robot.replace(tibia_mass=robot.tibia_mass + k * h), act, res.p, V,
                        "physical", N).criterion for k in (1, -1)]  # fmt: skip
    assert s.mass_pairs[1] == pytest.approx((c[0] - c[1]) / (2 * h), rel=0.02)


def test_bad_constraint_set_is_named():
    robot = jg.hydroid("ck")
    with pytest.raises(ValueError, match="constraints"):
        jg.solve_exact(robot, jg.hydroid_actuators(True), jg.initial_params(robot, V), V,
                       "bogus", N)  # fmt: skip


# ---- the committed friction study's exact stage (docs/results/friction_study) --------

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results" / "friction_study"


def _records():
    return json.loads((RESULTS / "gaits.json").read_text())["records"]


def test_committed_certificates_are_consistent():
    recs = [r for r in _records() if r.get("n_exact") is not None]
    assert len(recs) == 104, "the committed study ran without its exact stage"
    for r in recs:
        if r["certified"]:
            assert r["feasible"] and r["kkt_residual"] <= 1e-6
            assert all(a["multiplier"] >= 0 for a in r["active"])
        if r["converged"]:
            assert r["certified"] and r["n_agree"] >= 3
        # the exact stage never made a problem worse than its search
        assert r["criterion"] <= r["exact"]["search_criterion"] * (1 + 1e-9)


def test_committed_coulomb_sensitivities_are_total_variations():
    """dC*/dCs_j stored with each record equals that gait's total variation of theta_j
    over L, computed here from its parameters (an independent formula)."""
    import jax

    tv = jax.jit(lambda robot, p, v: joint_total_variation(jg.build_step(robot, p, v),
                                                           joint_matrix()[:, :7])
                 / (v * p[15]))  # fmt: skip
    checked = 0
    for r in _records():
        if not r.get("sensitivities"):
            continue
        robot = jg.hydroid(r["knee"], r1=r["r1"], r2=r["r2"])
        want = np.asarray(tv(robot, np.asarray(r["p"]), r["speed"]))
        np.testing.assert_allclose(r["sensitivities"]["Cs"], want, rtol=1e-5)
        checked += 1
    assert checked >= 90


def test_committed_codesign_is_no_worse_than_its_grid():
    """make codesign's committed result: the gradient optimum is at least as good as every
    grid point, and each per-speed optimum it reports is feasible."""
    out = json.loads((RESULTS.parent / "codesign" / "codesign.json").read_text())
    best = out["optimum"]["best"]
    assert best["J"] <= min(o["J"] for o in out["grid"]) * (1 + SAME_J)
    assert all(r["feasible"] for r in best["per_speed"])
    assert 0 <= best["r1"] <= out["r_max"] and 0 <= best["r2"] <= out["r_max"]
    # J is the weighted mean of the per-speed optima
    assert best["J"] == pytest.approx(np.mean([r["criterion"] for r in best["per_speed"]]))


def test_sensitivities_refuse_a_result_that_is_not_certified(solved):
    """Away from a KKT point the envelope theorem gives no dC*/dtheta: refused, naming
    the residual (and an infeasible gait likewise)."""
    robot, act, _, res = solved
    assert res.certified
    cert = res.certificate
    with pytest.raises(ValueError, match="kkt_residual = 0.001"):
        jg.sensitivities(robot, act, res._replace(certificate=cert._replace(kkt_residual=1e-3)),
                         V, "physical", N)  # fmt: skip
    with pytest.raises(ValueError, match="feasible = False"):
        jg.sensitivities(robot, act, res._replace(certificate=cert._replace(feasible=False)),
                         V, "physical", N)  # fmt: skip


@pytest.mark.slow
def test_precompile_compiles_what_a_solve_and_its_sensitivities_run(solved):
    """`jg.precompile_exact` (both parts, as the study's two workers take them) runs the
    very programs a solve and its sensitivities run: after those, it adds no compiled
    program to any of the exact stage's functions (a different shape, dtype or weak type
    would add one), and a solve after it adds none either."""
    from jaxgait._gait import evaluation as _criterion
    from jaxgait._gait import feasibility as _feasibility
    from jaxgait._solvers import dips as _dips
    from jaxgait._solvers import exact as _kkt
    from jaxgait._solvers import sensitivity as _sensitivity

    robot, act, _, res = solved
    jg.sensitivities(robot, act, res, V, "physical", N)
    both, value = _kkt._compiled(N, _kkt.N_GRID, _kkt.N_EXTRA, "C")[:2]
    jitted = [both, value, _dips._traces_at, _kkt._to_u, _kkt._from_u,
              _sensitivity._LAGRANGE[(N, False)], _criterion._evaluate_one,
              _feasibility._check_feasible_one]  # fmt: skip
    sizes = lambda: [f._cache_size() for f in jitted]  # noqa: E731
    before = sizes()
    assert min(before) >= 1
    for part in ("solve", "check"):
        jg.precompile_exact(robot, act, res.p, V, "physical", N, part=part)
    assert sizes() == before
    jg.solve_exact(robot, act, res.p, V, "paper", N)  # (one program serves both sets)
    assert sizes() == before
    with pytest.raises(ValueError, match="part must be one of"):
        jg.precompile_exact(robot, act, res.p, V, "physical", N, part="both")
