"""Bounds on the hip's height (`Constraints.hip_min`, `hip_max`) and the clearance
envelope's height and power (`clearance`, `clearance_power`): rows of the constraint
table, off by default; the exact solve meets them on the 2,001-sample check and
certifies the optimum; an optimum under a bound is never below the free one and equals it
where the bound does not bite; a wider envelope never helps; the envelope sensitivity
dC*/dhip_min against re-solved central differences. (The rows' values against the
NumPy oracle: tests/test_numpy_reference.py.)"""

import functools

import numpy as np
import pytest

import jaxgait as jg

CK, OFF = jg.hydroid("ck"), jg.hydroid_actuators(False)
V = 1.0
HIP = list(jg.SSP_CONSTRAINTS).index("hip_height_min")  # its value is the hip's height


def _start():
    return np.asarray(jg.initial_params(CK, V, False, "paper"))


@functools.cache
def _free():
    res = jg.solve_exact(CK, OFF, _start(), V, "paper")
    assert res.certified
    return res


def _hip(p, cons="paper"):
    """The hip's height on the evaluation's check grid [m] (hip_min off: the row's value)."""
    ev = jg.evaluate(CK, OFF, p, V, 33, cons)
    return np.asarray(ev.psi_dense)[:, HIP]


def test_rows_are_off_by_default_and_bounds_that_hold_change_nothing():
    p = _start()
    h = _hip(p)
    free = jg.evaluate(CK, OFF, p, V, 33, "paper", traces=False)
    held = jg.evaluate(CK, OFF, p, V, 33,
                       jg.constraint_set("paper", hip_min=h.min() - 0.01, hip_max=h.max() + 0.01),
                       traces=False)  # fmt: skip
    off = np.asarray(free.active)[[HIP, HIP + 1]]
    assert not off.any() and np.asarray(held.active)[[HIP, HIP + 1]].all()
    assert bool(held.feasible) and bool(free.feasible)
    assert float(held.criterion) == float(free.criterion)
    # rows that hold add exactly 0 to C_E (exp(|c| - c) - 1 = 0 for c >= 0)
    assert float(held.penalized) == float(free.penalized)
    assert 0.6 < h.min() < h.max() < 1.0  # a hip height, in m


def test_a_bound_that_cuts_the_hip_range_is_infeasible_by_its_excess():
    p = _start()
    h = _hip(p)
    cut = h.min() + 0.004
    ev = jg.evaluate(CK, OFF, p, V, 33, jg.constraint_set("paper", hip_min=cut))
    assert not bool(ev.feasible)
    np.testing.assert_allclose(float(ev.max_violation), (cut - h.min()) / 0.01, rtol=1e-9)
    ev = jg.evaluate(CK, OFF, p, V, 33, jg.constraint_set("paper", hip_max=h.max() - 0.002))
    assert not bool(ev.feasible)
    np.testing.assert_allclose(float(ev.max_violation), 0.2, rtol=1e-9)


@pytest.mark.parametrize(
    "kw, field",
    [(dict(hip_min=-0.1), "hip_min"), (dict(hip_max=float("nan")), "hip_max"),
     (dict(hip_min=0.8, hip_max=0.7), "hip_max"), (dict(clearance_power=0.5), "clearance_power"),
     (dict(clearance=-0.01), "clearance"), (dict(clearance_power=float("inf")), "clearance_power")],
)  # fmt: skip
def test_bad_limits_are_named(kw, field):
    with pytest.raises(ValueError, match=field):
        jg.constraint_set("physical", **kw)
    with pytest.raises(ValueError, match=field):
        jg.solve_exact(CK, OFF, _start(), V, "physical", **kw)


def test_exact_solve_meets_a_hip_bound_and_never_beats_the_free_optimum():
    free = _free()
    h = _hip(free.p)
    lo = h.min() + 0.01  # 1 cm above the free optimum's lowest hip
    res = jg.solve_exact(CK, OFF, free.p, V, "paper", hip_min=lo)
    assert res.certified
    assert _hip(res.p).min() >= lo - 1e-9  # on the check grid (and the solve's 2,001 samples)
    assert res.criterion >= free.criterion * (1 - 1e-9)  # a constraint more never helps
    assert any(name == "hip_height_min" for name, _, _ in res.certificate.binding)
    sens = jg.sensitivities(CK, OFF, res, V, "paper", hip_min=lo)
    assert sens.hip_min > 0 and np.isnan(sens.hip_max)  # raising the floor costs
    # a bound that does not bite: the free optimum, its sensitivity 0
    loose = jg.solve_exact(CK, OFF, free.p, V, "paper", hip_min=h.min() - 0.01)
    np.testing.assert_allclose(loose.criterion, free.criterion, rtol=1e-6)  # (TIE: one optimum)
    assert jg.sensitivities(CK, OFF, loose, V, "paper", hip_min=h.min() - 0.01).hip_min == 0.0
    # the problem is passed, not kept in the result: without its bound, the binding row
    # is one the set does not enforce, and the call is refused, naming the arguments
    with pytest.raises(ValueError, match=r"hip_min=0\.0.*hip_height_min .* does not enforce"):
        jg.sensitivities(CK, OFF, res, V, "paper")


@pytest.mark.slow
def test_a_higher_and_wider_clearance_envelope_never_helps():
    """h (4 s (1 - s))^p with h >= 0.02 m and p <= 2 lies above the default envelope at
    every s: its optimum can be no cheaper."""
    start = np.asarray(jg.initial_params(CK, V, False, "physical"))
    base = jg.solve_exact(CK, OFF, start, V, "physical")
    wide = jg.solve_exact(CK, OFF, base.p, V, "physical", clearance=0.04, clearance_power=1.5)
    assert base.certified and wide.certified
    assert wide.criterion >= base.criterion * (1 - 1e-9)
    cons = jg.constraint_set("physical", clearance=0.04, clearance_power=1.5)
    ev = jg.evaluate(CK, OFF, wide.p, V, 33, cons)
    assert bool(ev.feasible)
    s = np.linspace(0.0, 1.0, np.asarray(ev.psi_dense).shape[0])
    heel = np.asarray(ev.psi_dense)[:, list(jg.SSP_CONSTRAINTS).index("swing_heel_z")]
    assert np.all(heel >= 0.04 * (4 * s * (1 - s)) ** 1.5 - 1e-9)  # the envelope, held


@pytest.mark.slow
def test_the_hip_bound_sensitivity_matches_re_solved_differences():
    free = _free()
    lo, h = _hip(free.p).min() + 0.01, 1e-4  # C*(hip_min) curves fast: 2,115 at h = 1 mm
    res = jg.solve_exact(CK, OFF, free.p, V, "paper", hip_min=lo)
    dC = jg.sensitivities(CK, OFF, res, V, "paper", hip_min=lo).hip_min
    c = [jg.solve_exact(CK, OFF, res.p, V, "paper", hip_min=lo + s * h).criterion
         for s in (-1, 1)]  # fmt: skip
    np.testing.assert_allclose(dC, (c[1] - c[0]) / (2 * h), rtol=1e-3)


# ------------------------------------------------------------- the study and the CLI


@pytest.mark.parametrize(
    "study, key, why",
    [({"hip_min": -0.1}, "study.hip_min", ">= 0"), ({"hip_max": 2.0}, "study.hip_max", "<= 1"),
     ({"hip_min": 0.8, "hip_max": 0.7}, "study.hip_max", "must exceed"),
     ({"clearance": 0.5}, "study.clearance", "<= 0.3"),
     ({"clearance_power": 0.5}, "study.clearance_power", ">= 1"),
     ({"clearance": 0.03, "constraints": ["paper"]}, "study.clearance", "physical"),
     ({"hip_min": "0.7"}, "study.hip_min", "number")],
)  # fmt: skip
def test_bad_limits_in_a_config_name_the_key(study, key, why):
    from jaxgait.study.config import ConfigError, parse_config

    with pytest.raises(ConfigError, match=f"{key} = .*{why}"):
        parse_config({"study": study})


def test_problems_carry_the_limits_and_records_without_them_are_unchanged():
    from jaxgait.study.config import parse_config
    from jaxgait.study.run import build_problems, fingerprint

    base = {"knees": ["ck"], "coulomb": [False], "constraints": ["physical"], "speeds": [1.0]}
    plain = parse_config({"study": base})
    lim = parse_config({"study": {**base, "hip_min": 0.7, "hip_max": 0.9, "clearance": 0.03,
                                  "clearance_power": 1.5}})  # fmt: skip
    (p,), (q,) = build_problems(plain), build_problems(lim)
    c = q.cons(margin=0.05)
    assert (float(c.hip_min), float(c.hip_max), float(c.clearance), float(c.clearance_power),
            float(c.margin)) == (0.7, 0.9, 0.03, 1.5, 0.05)  # fmt: skip
    assert q.limits()["hip_max"] == 0.9 and p.limits()["hip_min"] == 0.0
    assert set(q.record_fields()) - set(p.record_fields()) == {
        "hip_min", "hip_max", "clearance", "clearance_power"}  # fmt: skip
    assert "hip_min" not in p.record_fields()  # a default study's records keep their fields
    # the search's checkpoint: a default study's fingerprint does not change, a bound's does
    explicit = parse_config({"study": {**base, "hip_min": 0.0, "clearance": 0.02}})
    assert fingerprint(explicit) == fingerprint(plain) != fingerprint(lim)


@pytest.mark.parametrize(
    "args, message",
    [(["--constraints", "paper", "--clearance", "0.05"], "--clearance 0.05: the clearance"),
     (["--hip-min", "0.8", "--hip-max", "0.7"], "--hip-max 0.7: must exceed"),
     (["--clearance-power", "0.5"], "--clearance-power 0.5: must be >= 1"),
     (["--hip-min", "-1"], "argument --hip-min: expected a number > 0, got '-1'")],
)  # fmt: skip
def test_the_cli_refuses_impossible_limits(capsys, args, message):
    from jaxgait_cli import main

    try:
        code = main(["optimize", *args, "--output", "/nonexistent/x"])
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    assert code == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_a_study_with_a_hip_floor_meets_it_and_costs_no_less(tmp_path):
    """A tiny study with the free gait and a floor 1 cm above its lowest hip: the floor's
    gait holds it on the check grid, is certified, and costs no less than the free one."""
    from jaxgait.study.config import parse_config
    from jaxgait.study.records import evaluate_record
    from jaxgait.study.run import run_study

    search = {"max_evals": 600, "restart_evals": 400, "lineages": 3, "restart_rounds": 1,
              "cross_rounds": 1, "lanes": 32, "batch": 64}  # fmt: skip
    base = {"name": "t", "knees": ["ck"], "coulomb": [False], "constraints": ["paper"],
            "speeds": [1.0], "starts": 8}  # fmt: skip
    free = _free()
    floor = round(float(_hip(free.p).min()) + 0.01, 4)
    recs = {}
    for name, extra in (("free", {}), ("floor", {"hip_min": floor})):
        cfg = parse_config({"study": {**base, **extra}, "search": search})
        (recs[name],) = run_study(cfg, output=tmp_path / name, progress=False,
                                  report=False)["records"]  # fmt: skip
    r = recs["floor"]  # a GaitRecord (its gait limits in `extra`)
    assert r.extra["hip_min"] == floor and r.feasible and r.certified
    assert r.criterion >= recs["free"].criterion * (1 - 1e-9)
    _, ev = evaluate_record(r)
    assert bool(ev.feasible)  # judged with the record's own floor
    assert float(np.min(np.asarray(ev.psi_dense)[:, HIP])) >= -1e-9  # hip - floor >= 0
