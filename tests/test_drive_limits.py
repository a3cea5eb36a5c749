"""A linear drive's limits as rows of the constraint table (docs/drives.md, "Limits as
constraints"): the rows against an independent computation (the length from the
attachment points placed by hand on `jg.points`, the force from `jg.ssp_inverse_dynamics`
over a central difference of that length), infinite limits adding no rows and changing
nothing, the verdicts of `evaluate` and `check_feasible`, the search objective, and the
exact solve meeting a binding limit and naming it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracles.directional import check_directional
from oracles.generic_gaits import GAITS

import jaxgait as jg
from jaxgait._gait.constraints import drive_rows, with_drives
from jaxgait._model.drives import MIN_MOMENT_ARM, ORIGINS, LinearDrive

CK = jg.hydroid("ck")
ACT = jg.hydroid_actuators(True)
PG = jnp.asarray(GAITS[("ck", True, "physical")][1.0])  # a gait with slack
L1 = float(CK.tibia_length)
S7 = np.asarray(jg.joint_matrix())[:, :7]
COEF = dict(joule=0.039 * 0.08**2, coulomb=1.26 / 0.08, viscous=0.207 / 0.08**2)
N_SSP = len(jg.SSP_CONSTRAINTS)


def knee(**limits):
    """The knee drive of docs/drives.md (tibia point 8 cm behind, 20 cm below the knee;
    thigh point 8 cm behind, 15 cm above it) with the given limits."""
    return LinearDrive(1, 1, 2, [-0.08, L1 - 0.2], [-0.08, 0.15], **COEF, **limits)


def hand_length(drive, q):
    """l(q): the two attachment points placed on their bodies' origins (`jg.points`) along
    v(q_i) = (cos, sin) and u(q_i) = (-sin, cos), and their distance."""

    def at(body, xz):
        origin = np.asarray(jg.points(CK, np.concatenate([q, [0.0, 0.0]]))[ORIGINS[body]])
        c, s = np.cos(q[body]), np.sin(q[body])
        return origin + xz[0] * np.array([c, s]) + xz[1] * np.array([-s, c])

    return float(np.linalg.norm(at(drive.tip, np.asarray(drive.tip_point))
                                - at(drive.base, np.asarray(drive.base_point))))  # fmt: skip


def hand_arm(drive, q, h=1e-6):
    """dl/dtheta_j by central differences of `hand_length`, moving joint j alone (q moved
    by S^T (S S^T)^-1 e_j: theta = S q changes in its j-th entry only)."""
    dq = S7.T @ np.linalg.solve(S7 @ S7.T, np.eye(6)[drive.joint])
    return (hand_length(drive, q + h * dq) - hand_length(drive, q - h * dq)) / (2 * h)


def test_the_rows_against_lengths_and_forces_computed_by_hand():
    d = knee(stroke_min=0.30, stroke_max=0.40, force_max=500.0)
    assert d.limits == ("stroke_min", "stroke_max", "force_max")
    act = ACT.replace(drives=(d,))
    names = jg.sample_constraints(act)
    assert names[:N_SSP] == jg.SSP_CONSTRAINTS
    assert names[N_SSP:] == tuple(f"{n}[support knee]" for n in jg.DRIVE_CONSTRAINTS)
    ev = jg.evaluate(CK, act, PG, 1.0)
    assert ev.psi.shape == (jg.DEFAULT_SAMPLES, N_SSP + 5) and ev.active.shape == (N_SSP + 5,)
    assert bool(np.all(ev.active[N_SSP:]))
    q, dq, ddq = (np.asarray(x) for x in (ev.q, ev.dq, ev.ddq))
    sign = np.sign(hand_arm(d, np.zeros(7)))  # the moment arm's sign at the straight knee
    for k in range(0, len(q), 4):
        ell, r = hand_length(d, q[k]), hand_arm(d, q[k])
        gamma = float(jg.ssp_inverse_dynamics(CK, q[k], dq[k], ddq[k]).torque[1])
        want = [ell - 0.30, 0.40 - ell, 500.0 - gamma / r, 500.0 + gamma / r,
                sign * r - MIN_MOMENT_ARM]  # fmt: skip
        np.testing.assert_allclose(np.asarray(ev.psi[k, N_SSP:]), want, rtol=1e-7, atol=1e-9)
    # the minima the verdict reads: the nodes' and the dense grid's
    np.testing.assert_array_equal(ev.psi_min[N_SSP:], np.min(ev.psi[:, N_SSP:], axis=0))
    assert bool(ev.feasible)


def count(jaxpr):
    """Equations of a jaxpr, the nested ones (loops, conditionals, calls) included."""
    n = 0
    for e in jaxpr.eqns:
        n += 1
        for v in e.params.values():
            for sub in v if isinstance(v, list | tuple) else [v]:
                if isinstance(sub, jax.extend.core.ClosedJaxpr):
                    n += count(sub.jaxpr)
                elif isinstance(sub, jax.extend.core.Jaxpr):
                    n += count(sub)
    return n


def test_infinite_limits_add_no_rows_and_change_nothing():
    inf = knee(stroke_min=0.0, stroke_max=np.inf, force_max=np.inf)
    assert inf.limits == () and knee().limits == ()
    cons = jg.constraint_set("physical")
    assert with_drives(cons, ()) is cons and drive_rows((inf,)) == ()
    a_inf, a_def = ACT.replace(drives=(inf,)), ACT.replace(drives=(knee(),))
    ev, ev0 = jg.evaluate(CK, a_inf, PG, 1.0), jg.evaluate(CK, a_def, PG, 1.0)
    assert ev.psi.shape == (jg.DEFAULT_SAMPLES, N_SSP)
    for f in ("criterion", "penalized", "feasible", "max_violation", "psi_min_dense"):
        np.testing.assert_array_equal(getattr(ev, f), getattr(ev0, f))
    # the same program as a drive without limits (and the rows of a limited drive do not
    # enter the criterion: it is bit for bit the same)
    n = [count(jax.make_jaxpr(lambda p, a=a: jg.evaluate(CK, a, p, 1.0).criterion)(PG).jaxpr)
         for a in (a_inf, a_def)]  # fmt: skip
    assert n[0] == n[1]
    lim = jg.evaluate(CK, ACT.replace(drives=(knee(force_max=1e4),)), PG, 1.0)
    assert float(lim.criterion) == float(ev.criterion)
    assert float(lim.penalized) == float(ev.penalized)


def test_a_violated_limit_is_infeasible_everywhere_and_penalised():
    ranges = jg.drive_traces(CK, ACT.replace(drives=(knee(),)), PG, 1.0, n=2001)[0]
    f_max = float(np.max(np.abs(ranges.force)))
    d = knee(force_max=0.8 * f_max)
    act = ACT.replace(drives=(d,))
    ev = jg.evaluate(CK, act, PG, 1.0)
    ok, worst = jg.check_feasible(CK, act, PG, 1.0)
    assert not bool(ev.feasible) and not bool(ok)
    # the largest violation is the force's, in units of 100 N: (|F|max - force_max) / 100
    np.testing.assert_allclose(float(worst), 0.2 * f_max / 100.0, rtol=2e-3)
    assert float(ev.penalized) > float(ev.criterion) + 1.0
    f = jg.objective()
    val = float(f(PG, CK, act, jg.constraint_set("physical"), 1.0))
    np.testing.assert_allclose(val, float(ev.penalized), rtol=1e-9)


@pytest.mark.slow
def test_the_search_objectives_gradient_with_a_violated_limit():
    """Against central differences (h = 1e-8, as tests/test_drives.py), a force limit 5 %
    below the largest force on the nodes (the penalty's exponential stays moderate)."""
    ev = jg.evaluate(CK, ACT.replace(drives=(knee(),)), PG, 1.0)
    gamma = np.asarray(ev.torque[:, 1])
    r = np.array([hand_arm(knee(), np.asarray(x)) for x in ev.q])
    act = ACT.replace(drives=(knee(force_max=0.95 * float(np.max(np.abs(gamma / r)))),))
    cons = jg.constraint_set("physical")
    f = jg.objective()
    assert float(f(PG, CK, act, cons, 1.0)) > float(ev.penalized) + 1e-3  # violated
    check_directional(lambda p: f(p, CK, act, cons, 1.0), PG, seed=3, n=2)


def test_drive_traces_match_the_rows_and_refuse_bad_input():
    d = knee(stroke_max=0.4)
    act = ACT.replace(drives=(d,))
    (t,) = jg.drive_traces(CK, act, PG, 1.0, n=5)
    assert t.joint == 1 and t.name == "support knee" and t.length.shape == (5,)
    step = jg.build_step(CK, PG, 1.0)
    q, _, _ = jg.sample_step(step, jnp.linspace(0.0, 1.0, 5))
    np.testing.assert_allclose(t.length, [hand_length(d, np.asarray(x)) for x in q], rtol=1e-12)
    assert jg.drive_traces(CK, ACT, PG, 1.0) == ()
    with pytest.raises(ValueError, match="n must be an integer >= 2, got 1"):
        jg.drive_traces(CK, act, PG, 1.0, n=1)


def _committed_optimum():
    """The friction study's certified optimum, CK, Coulomb on, physical, 1 m/s."""
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs/results/friction_study/gaits.json"
    recs = json.loads(path.read_text())["records"]
    (rec,) = [r for r in recs if r["knee"] == "ck" and r["coulomb"]
              and r["constraints"] == "physical" and r["speed"] == 1.0]  # fmt: skip
    return np.asarray(rec["p"], float)


@pytest.mark.slow
@pytest.mark.parametrize("limit", ["force", "stroke"])
def test_the_exact_solve_meets_a_binding_limit_and_names_it(limit):
    """A knee drive whose force (0.9 of the largest the unlimited drive needs at the
    rotary optimum) or stroke (2 mm short of the straight knee's length) binds: the
    solve certifies, its drive rows hold to 1e-6 on the dense grid and the 2,001-sample
    check, the certificate names the row, and dC*/d(the limit) is its multipliers'."""
    p0 = _committed_optimum()
    (t,) = jg.drive_traces(CK, ACT.replace(drives=(knee(),)), p0, 1.0, n=2001)
    if limit == "force":
        d, row, unit = knee(force_max=0.9 * float(np.max(np.abs(t.force)))), "drive_force", 100.0
    else:
        d, row, unit = knee(stroke_max=float(np.max(t.length)) - 0.002), "drive_stroke_max", 1e-3
    act = ACT.replace(drives=(d,))
    res = jg.solve_exact(CK, act, p0, 1.0, "physical")
    assert res.certified, (res.result, res.certificate.kkt_residual)
    names = [b[0] for b in res.certificate.binding]
    assert any(n.startswith(row) and n.endswith("[support knee]") for n in names), names
    ev = jg.evaluate(CK, act, res.p, 1.0)
    assert float(np.min(ev.psi_min_dense[N_SSP:])) >= -1e-6 * unit
    assert bool(jg.check_feasible(CK, act, res.p, 1.0)[0])
    (t1,) = jg.drive_traces(CK, act, res.p, 1.0, n=2001)
    if limit == "force":
        assert float(np.max(np.abs(t1.force))) <= float(d.force_max) * (1 + 1e-6)
    else:
        assert float(np.max(t1.length)) <= float(d.stroke_max) + 1e-6
    # what the limit costs (the envelope theorem): minus the binding rows' multipliers
    # over their scale; NaN for the limits the drive does not have
    sens = jg.sensitivities(CK, act, res, 1.0, "physical").drives[0]
    key = "force_max" if limit == "force" else "stroke_max"
    lam = sum(m for n, _, m in res.certificate.binding if n.startswith(row))
    np.testing.assert_allclose(sens[key], -lam / unit, rtol=1e-6)
    assert sens[key] < 0 and np.isnan(sens["stroke_min"])
    assert np.isnan(sens["stroke_max" if limit == "force" else "force_max"])


def test_a_constraint_set_takes_the_drives_of_the_actuators():
    """`Constraints.drives` holds LinearDrives only; evaluate and check_feasible take the
    actuators' (a set's own drives are replaced by them)."""
    with pytest.raises(ValueError, match="Constraints.drives must be LinearDrives, got 0.3"):
        jg.Constraints(1.0, drives=(0.3,))
    cons = jg.Constraints(1.0, drives=(knee(force_max=1.0),))  # refused by these limits
    assert bool(jg.evaluate(CK, ACT, PG, 1.0, constraints=cons, traces=False).feasible)
    assert with_drives(cons, ()).drives == () and with_drives(cons, ()).mask("ssp").shape == (
        N_SSP,
    )


def test_evaluate_many_broadcasts_a_drives_leaves():
    """A drive's points (2,) and limits () broadcast by their own shapes, as the study's
    stacked problems need: the batch equals one evaluate per gait."""
    act = ACT.replace(drives=(knee(force_max=500.0),))
    ps = jnp.stack([PG, PG.at[15].mul(1.01)])
    many = jg.evaluate_many(CK, act, ps, jnp.asarray([1.0, 1.0]), traces=False)
    assert many.psi_min.shape == (2, N_SSP + 3)
    for k in range(2):
        one = jg.evaluate(CK, act, ps[k], 1.0, traces=False)
        np.testing.assert_allclose(many.psi_min[k], one.psi_min, rtol=1e-12, atol=1e-12)
        assert float(many.criterion[k]) == pytest.approx(float(one.criterion), rel=1e-13)


def test_the_gait_figure_draws_and_names_the_drive_rows():
    from jaxgait import plots

    act = ACT.replace(drives=(knee(stroke_max=0.4, force_max=500.0),))
    ev = jg.evaluate(CK, act, PG, 1.0)
    ax = plots.constraint_traces(ev, names=jg.sample_constraints(act))
    labels = [line.get_label() for line in ax.get_lines()]
    assert "drive_force_max[support knee]" in labels and "drive_stroke_max[support knee]" in labels
    ax = plots.constraint_traces(ev)  # without names: the columns beyond the SSP rows
    assert "drive limit 0" in [line.get_label() for line in ax.get_lines()]
