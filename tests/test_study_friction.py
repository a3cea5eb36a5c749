"""The transmission's friction models (docs/friction.md) as an option of a study
(`[friction]`: load, load_back, static_excess, stribeck_speed) and of `jaxgait optimize`
(--friction-load, --friction-load-back, --stribeck-excess, --stribeck-speed): validated
before any work, named in the errors; a study without them keeps its fingerprint (so an
earlier checkpoint resumes) and its records' fields; one with them builds every
problem's Actuators with the `jg.Friction`, and its records carry the settings and the
optimum's transmission loss [J/m]. The slow tier runs a tiny study with and without."""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxgait.study.config import FRICTION_DEFAULTS, ConfigError, StudyConfig, parse_config

ROOT = Path(__file__).resolve().parents[1]
BASE = {"knees": ["ck"], "coulomb": [True], "constraints": ["physical"], "speeds": [1.0]}
# the models of docs/friction.md's measurements: gears of 87 % / 70 % efficiency, a
# static friction 0.8 N m above the Coulomb level fading over 0.3 rad/s
FRICTION = {"load": 0.15, "load_back": 0.3, "static_excess": 0.8, "stribeck_speed": 0.3}


def _cfg(friction=None, **study):
    doc = {"study": {**BASE, **study}}
    if friction is not None:
        doc["friction"] = friction
    return parse_config(doc)


@pytest.mark.parametrize(
    "friction, key, why",
    [({"load": -0.1}, "friction.load = -0.1", "must be >= 0"),
     ({"load_back": float("nan")}, "friction.load_back = nan", "must be finite"),
     ({"load": float("inf")}, "friction.load = inf", "must be finite"),
     ({"static_excess": -1}, "friction.static_excess = -1", "must be >= 0"),
     ({"static_excess": 0.8, "stribeck_speed": 0.0}, "friction.stribeck_speed = 0.0",
      "must be > 0"),
     ({"static_excess": 0.8, "stribeck_speed": -0.3}, "friction.stribeck_speed = -0.3",
      "must be > 0"),
     ({"stribeck_speed": 0.3}, "friction.stribeck_speed = 0.3", "says nothing without"),
     ({"load": "0.1"}, "friction.load = '0.1'", "must be a number"),
     ({"load": True}, "friction.load = True", "must be a number"),
     ({"mu": 0.1}, "friction.mu = 0.1", "unknown key; expected one of ['load', "),
     ("high", "friction = 'high'", "must be a table")],
)  # fmt: skip
def test_bad_friction_values_name_the_key_and_the_value(friction, key, why):
    with pytest.raises(ConfigError) as e:
        _cfg(friction)
    msg = str(e.value)
    assert msg.startswith(key) and why in msg and "\n" not in msg


def test_the_friction_keys_and_their_defaults():
    cfg = _cfg(FRICTION)
    assert cfg.friction == {f"friction_{k}": v for k, v in FRICTION.items()}
    for name, default in FRICTION_DEFAULTS.items():
        assert getattr(StudyConfig(), name) == default
    assert StudyConfig().friction is None
    # load alone: back-driving and Stribeck off (jg.Friction's defaults)
    assert _cfg({"load": 0.2}).friction == {**FRICTION_DEFAULTS, "friction_load": 0.2}
    from jaxgait.study.config import load_config

    example = load_config(ROOT / "sweeps" / "transmission_friction.toml")  # docs/study.md's
    assert example.friction == cfg.friction and example.n_samples == 65


def test_a_study_without_friction_keeps_its_fingerprint_and_records():
    """Absent or all zero: the study's model (friction None), the fingerprint of the
    study before the keys existed (its checkpoint resumes) and records without them."""
    from jaxgait.study.config import load_config
    from jaxgait.study.run import build_problems, fingerprint

    plain, zero = _cfg(), _cfg({"load": 0, "load_back": 0.0, "static_excess": 0.0})
    assert plain.friction is None and zero.friction is None
    fr = _cfg(FRICTION)
    assert fingerprint(plain) == fingerprint(zero) != fingerprint(fr)
    assert fingerprint(fr) != fingerprint(_cfg({**FRICTION, "load": 0.16}))
    # sweeps/tiny.toml's fingerprint as the code before the friction keys computed it
    assert fingerprint(load_config(ROOT / "sweeps" / "tiny.toml")) == "7e4198fa589c9739"
    (p,), (z,), (q,) = build_problems(plain), build_problems(zero), build_problems(fr)
    assert p == z and p.friction is None and p.actuators().friction is None
    assert not any(k.startswith("friction") for k in p.record_fields())
    assert set(q.record_fields()) - set(p.record_fields()) == set(FRICTION_DEFAULTS)


def test_every_problem_builds_its_actuators_with_the_friction():
    import jaxgait as jg
    from jaxgait.study.problems import friction_extra, problem_batch
    from jaxgait.study.run import build_problems

    problems = build_problems(_cfg(FRICTION, coulomb=[False, True], speeds=[0.5, 1.0]))
    assert len(problems) == 4
    for pr in problems:
        act = pr.actuators()
        ref = jg.hydroid_actuators(pr.coulomb)
        np.testing.assert_array_equal(act.coulomb, ref.coulomb)
        for k, v in FRICTION.items():
            np.testing.assert_array_equal(getattr(act.friction, k), np.full(6, v))
    _, acts, _, _ = problem_batch(problems)
    assert np.shape(acts.friction.load) == (4, 6)
    assert friction_extra(problems[0], {"transmission": np.float64(2.5)}) == {"transmission": 2.5}
    (plain,) = build_problems(_cfg())
    assert friction_extra(plain, {"transmission": 0.0}) == {}


def test_records_read_their_friction_back_and_old_records_have_none():
    from jaxgait.study.records import as_records, record_friction, study_actuators

    committed = json.loads((ROOT / "docs/results/friction_study/gaits.json").read_text())
    assert all(record_friction(r) is None for r in as_records(committed["records"][:8]))
    rec = {"knee": "ck", "r1": 0, "r2": 0, "coulomb": True, "constraints": "physical",
           "speed": 1.0, "criterion": 40.0, "feasible": True,
           **{f"friction_{k}": v for k, v in FRICTION.items()}, "transmission": 9.0}  # fmt: skip
    (r,) = as_records([rec])
    assert r.to_dict() == rec  # the keys stay in extra, in their order
    fr = record_friction(r)
    assert fr == {f"friction_{k}": v for k, v in FRICTION.items()}
    assert float(study_actuators(True, fr).friction.load_back[0]) == 0.3


def test_the_report_names_the_friction_models():
    from jaxgait.study.markdown import friction_line
    from jaxgait.study.records import as_records

    assert friction_line(StudyConfig().to_dict()) is None
    line = friction_line(_cfg(FRICTION).to_dict())
    assert "mu = 0.15 driving and mu_back = 0.3 driven" in line
    assert "Cst - Cs = 0.8 N m and v_s = 0.3 rad/s" in line
    only_load = friction_line(_cfg({"load": 0.2}).to_dict())
    assert "mu = 0.2" in only_load and "Stribeck" not in only_load
    recs = as_records([{"knee": "ck", "r1": 0, "r2": 0, "coulomb": True,
                        "constraints": "physical", "speed": v, "criterion": 40.0,
                        "feasible": True, "transmission": t}
                       for v, t in ((0.5, 4.0), (1.0, 9.5))])  # fmt: skip
    assert "its loss at the optima 4 to 9.5 J/m" in friction_line(_cfg(FRICTION).to_dict(), recs)


# the command line: parsing and errors (no search)


@pytest.mark.parametrize(
    "args, message",
    [(["--friction-load", "-0.1"], "--friction-load -0.1: must be >= 0"),
     (["--friction-load-back", "-1"], "--friction-load-back -1.0: must be >= 0"),
     (["--stribeck-excess", "-0.5"], "--stribeck-excess -0.5: must be >= 0"),
     (["--stribeck-excess", "0.8", "--stribeck-speed", "0"], "--stribeck-speed 0.0: must be > 0"),
     (["--stribeck-speed", "0.3"], "--stribeck-speed 0.3: a Stribeck speed says nothing"),
     (["--friction-load", "nan"], "argument --friction-load: expected a finite number"),
     (["--stribeck-speed", "fast"], "argument --stribeck-speed: expected a number")],
)  # fmt: skip
def test_the_cli_refuses_bad_friction_options(capsys, args, message):
    from jaxgait_cli import main

    try:
        code = main(["optimize", *args, "--output", "/nonexistent/x"])
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_the_cli_options_reach_the_study_document():
    import jaxgait_cli
    from jaxgait_cli._format import gait_lines, problem_name

    args = jaxgait_cli.parser().parse_args(
        ["optimize", "--friction-load", "0.15", "--friction-load-back", "0.3",
         "--stribeck-excess", "0.8", "--stribeck-speed", "0.3"])  # fmt: skip
    doc = jaxgait_cli.optimize_document(args)
    assert doc["friction"] == FRICTION
    assert parse_config(doc).friction == {f"friction_{k}": v for k, v in FRICTION.items()}
    assert jaxgait_cli.default_output(args).endswith("_mu0.15_mub0.3_cst0.8_vs0.3")
    plain = jaxgait_cli.parser().parse_args(["optimize"])
    assert "friction" not in jaxgait_cli.optimize_document(plain)
    assert jaxgait_cli.default_output(plain) == "results/optimize_ck_1_on_physical"
    rec = {"knee": "ck", "speed": 1.0, "coulomb": True, "constraints": "physical",
           "criterion": 43.4, "feasible": True, "transmission": 9.4,
           **{f"friction_{k}": v for k, v in FRICTION.items()}}  # fmt: skip
    lines = gait_lines(rec, "x")
    assert lines[0] == ("CK at 1 m/s, Coulomb on, transmission mu 0.15 / 0.3 (driving / "
                        "driven), Stribeck 0.8 N m at 0.3 rad/s, physical constraints")  # fmt: skip
    assert lines[2] == "  transmission loss  9.40 J/m (part of the criterion)"
    bare = {k: v for k, v in rec.items() if not k.startswith(("friction", "transmission"))}
    assert problem_name(bare) == "CK at 1 m/s, Coulomb on, physical constraints"
    assert not any("transmission" in s for s in gait_lines(bare, "x"))


# a tiny study with and without the models (the slow tier)


SEARCH = {"max_evals": 600, "restart_evals": 400, "lineages": 3, "restart_rounds": 1,
          "cross_rounds": 1, "lanes": 32, "batch": 64, "refine_starts": 2}  # fmt: skip


@pytest.mark.slow
def test_a_tiny_study_with_friction_pays_its_transmission_loss(tmp_path):
    """CK, Coulomb on, "physical", 1 m/s, 6 starts, the exact stage on: the optimum with
    the models carries them and its transmission loss > 0, is certified, costs no less
    than the study's model's optimum, and evaluated without them costs its criterion less
    its transmission loss; report.md names the models."""
    import jaxgait as jg
    from jaxgait.study.records import as_records, evaluate_record
    from jaxgait.study.run import run_study

    recs = {}
    for name, friction in (("plain", None), ("friction", FRICTION)):
        doc = {"study": {**BASE, "name": name, "starts": 6}, "search": SEARCH}
        if friction:
            doc["friction"] = friction
        res = run_study(parse_config(doc), output=tmp_path / name, progress=False,
                        report=name == "friction")  # fmt: skip
        (recs[name],) = as_records(res["records"])
        settings = res["run_info"]["settings"]  # gaits.json's: the models only where set
        assert (set(FRICTION_DEFAULTS) <= set(settings)) == bool(friction)
    plain, r = recs["plain"], recs["friction"]
    assert "transmission" not in plain.extra and "friction_load" not in plain.extra
    assert {k: r.extra[k] for k in FRICTION_DEFAULTS} == {f"friction_{k}": v
                                                         for k, v in FRICTION.items()}  # fmt: skip
    assert r.feasible and r.certified, (r.criterion, r.kkt_residual)
    loss = float(r.extra["transmission"])
    assert 0 < loss < r.criterion
    assert r.criterion >= plain.criterion * (1 - 1e-9)
    # the record judged as it says (its models): the same criterion and loss
    _, ev = evaluate_record(r, dense=False)
    assert float(ev.criterion) == pytest.approx(r.criterion, rel=1e-9)
    assert float(ev.transmission) == pytest.approx(loss, rel=1e-9)
    # friction only adds loss: the same gait without the models costs exactly less
    bare = jg.evaluate(jg.hydroid("ck"), jg.hydroid_actuators(True), np.asarray(r.p), 1.0,
                       jg.DEFAULT_SAMPLES, "physical", dense=False)  # fmt: skip
    assert float(bare.criterion) == pytest.approx(r.criterion - loss, rel=1e-9)
    report = (tmp_path / "friction" / "report.md").read_text()
    assert "Transmission friction (docs/friction.md" in report
    saved = json.loads((tmp_path / "friction" / "gaits.json").read_text())["records"][0]
    assert saved["transmission"] == loss and saved["friction_stribeck_speed"] == 0.3


@pytest.mark.slow
def test_optimize_with_friction_prints_and_writes_the_transmission_loss(tmp_path):
    """`jaxgait optimize` with the models (the cheapest search: tests/test_cli.py's): the
    progress line names them, the result block prints the loss, gait.json keeps them."""
    import os
    import subprocess
    import sys

    search = tmp_path / "tiny.toml"
    search.write_text("[search]\nn_samples = 5\nmax_evals = 60\nrestart_evals = 30\n"
                      "lineages = 2\nrestart_rounds = 1\ncross_rounds = 0\nlanes = 2\n"
                      "batch = 2\nrefine = false\n")  # fmt: skip
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "jaxgait_cli", "optimize", "--starts", "1",
                        "--friction-load", "0.15", "--friction-load-back", "0.3",
                        "--stribeck-excess", "0.8", "--stribeck-speed", "0.3",
                        "--search", str(search), "--output", str(out)],
                       env=dict(os.environ, PYTHONPATH=str(ROOT)), cwd=ROOT,
                       capture_output=True, text=True, timeout=900)  # fmt: skip
    assert r.returncode in (0, 3), r.stderr[-3000:]  # 3: one lineage never converges
    assert "Traceback" not in r.stderr
    assert "transmission mu 0.15, mu_back 0.3, Stribeck excess 0.8 N m" in r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("CK at 1 m/s, Coulomb on, transmission mu 0.15 / 0.3")
    assert lines[2].startswith("  transmission loss ") and lines[2].endswith(
        " J/m (part of the criterion)"
    )
    rec = json.loads((out / "gait.json").read_text())
    assert rec["friction_load"] == 0.15 and rec["friction_stribeck_speed"] == 0.3
    assert 0 < rec["transmission"] < rec["criterion"]
