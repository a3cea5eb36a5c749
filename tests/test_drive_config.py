"""Linear drives in a study's configuration (`[[drives]]`) and on the command line
(`jaxgait optimize --drive`): the names the stdlib-only reader knows are jaxgait's, a
drive goes from a table or a flag to the problem's `jg.LinearDrive` and its records, a
changed drive is another study (fingerprint), and bad input gets one line naming the
field and the value (ConfigError; exit 2 from the CLI)."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

import jaxgait as jg
from jaxgait._model import drives as model_drives
from jaxgait.cli import main
from jaxgait.study import drive_spec
from jaxgait.study.config import parse_config
from jaxgait.study.errors import ConfigError
from jaxgait.study.problems import build_problems
from jaxgait.study.records import record_actuators, record_drives
from jaxgait.study.run import fingerprint

KNEE = {"joint": "support knee", "base": "tibia", "tip": "thigh",
        "base_point": [-0.08, 0.19], "tip_point": [-0.08, 0.15], "joule": 2.5e-4,
        "coulomb": 15.75, "force_max": 800.0}  # fmt: skip
STUDY = {"study": {"knees": ["ck"], "coulomb": [True], "constraints": ["physical"],
                   "speeds": [1.0]}}  # fmt: skip
ROOT = Path(__file__).resolve().parents[1]
FLAG = "support_knee:tibia=-0.08,0.19:thigh=-0.08,0.15:joule=2.5e-4:coulomb=15.75:force_max=800"


def test_the_reader_knows_jaxgaits_names():
    assert drive_spec.JOINTS == jg.JOINTS
    assert drive_spec.BODIES == jg.DRIVE_BODIES
    assert drive_spec.CHAIN == model_drives.CHAIN


def test_a_legs_joint_gives_the_drive_in_both_legs():
    """A joint named without its role ("knee") is the same drive on the support and the
    swing knee, the bodies on each leg (docs/drives.md, "Both legs"): the two problems'
    drives are a drive and its `jg.mirrored_drive`, from a table and from a flag."""
    cfg = parse_config({**STUDY, "drives": [{**KNEE, "joint": "knee"}]})
    support, swing = cfg.drives
    assert (swing.joint, swing.base, swing.tip) == ("swing knee", "swing tibia", "swing thigh")
    assert support == parse_config({**STUDY, "drives": [KNEE]}).drives[0]
    assert (swing.base_point, swing.force_max) == (support.base_point, support.force_max)
    (pr,) = build_problems(cfg)
    d0, d1 = pr.actuators().drives
    m = jg.mirrored_drive(d0)
    assert (d1.joint, d1.base, d1.tip, d1.limits) == (m.joint, m.base, m.tip, m.limits)
    flag = drive_spec.parse_drives([drive_spec.parse_drive_flag(FLAG.replace("support_", ""))])
    assert flag == cfg.drives
    with pytest.raises(ConfigError, match=r"drives\[1\].joint = 'swing knee'.*drives\[0\] "
                                          r"drives the swing knee already"):  # fmt: skip
        parse_config(
            {
                **STUDY,
                "drives": [
                    {**KNEE, "joint": "knee"},
                    {**KNEE, "joint": "swing knee", "tip": "thigh"},
                ],
            }
        )


def test_a_drive_from_a_table_and_from_a_flag():
    cfg = parse_config({**STUDY, "drives": [KNEE]})
    (spec,) = cfg.drives
    assert (spec.joint, spec.base, spec.tip) == ("support knee", "support tibia", "support thigh")
    assert spec.stroke_max == math.inf and spec.force_max == 800.0
    assert drive_spec.parse_drive(drive_spec.parse_drive_flag(FLAG)) == spec
    assert drive_spec.parse_drive(drive_spec.parse_drive_flag(spec.flag())) == spec
    (pr,) = build_problems(cfg)
    (d,) = pr.actuators().drives
    assert (d.joint, d.base, d.tip, d.limits) == (1, 1, 2, ("force_max",))
    assert float(d.force_max) == 800.0 and list(map(float, d.tip_point)) == [-0.08, 0.15]
    # a record keeps the drive (an infinite limit as null) and gives it back
    rec = {"knee": "ck", "r1": 0.0, "r2": 0.0, "coulomb": True, "constraints": "physical",
           "speed": 1.0, "criterion": 1.0, "feasible": True, **pr.record_fields()}  # fmt: skip
    rec = json.loads(json.dumps(rec))
    assert rec["drives"][0]["stroke_max"] is None
    assert record_drives(rec) == (spec,)
    assert record_actuators(rec).drives[0].limits == ("force_max",)


def test_a_changed_drive_is_another_study():
    plain = parse_config(STUDY)
    assert "drives" not in plain.to_dict()  # (the fingerprints of earlier studies)
    fps = {fingerprint(plain)}
    for change in ({}, {"force_max": 700.0}, {"tip_point": [-0.08, 0.16]}):
        fps.add(fingerprint(parse_config({**STUDY, "drives": [{**KNEE, **change}]})))
    assert len(fps) == 4
    assert build_problems(plain)[0].record_fields().get("drives") is None


@pytest.mark.parametrize(
    "change, words",
    [
        ({"joint": "elbow"}, "drives[0].joint = 'elbow': must be a joint"),
        ({"base": "trunk"}, "drives[0].tip = 'thigh': the support knee is not between trunk"),
        ({"tip": "tibia"}, "drives[0].tip = 'tibia': must be the other body"),
        ({"base_point": [0.1]}, "drives[0].base_point = [0.1]: must be two numbers"),
        ({"joule": -1.0}, "drives[0].joule = -1.0: must be >= 0"),
        ({"coulomb": math.inf}, "drives[0].coulomb = inf: must be finite"),
        ({"force_max": 0.0}, "drives[0].force_max = 0.0: must be > 0"),
        ({"force_max": math.nan}, "drives[0].force_max = nan: must be a number"),
        ({"stroke_min": 0.3, "stroke_max": 0.2}, "drives[0].stroke_max = 0.2: must exceed"),
        ({"viscous": "high"}, "drives[0].viscous = 'high': must be a number"),
        ({"length": 0.3}, "drives[0].length = 0.3: unknown key"),
    ],
)
def test_a_bad_drive_table_names_the_field(change, words):
    with pytest.raises(ConfigError) as e:
        parse_config({**STUDY, "drives": [{**KNEE, **change}]})
    assert words in str(e.value) and "\n" not in str(e.value)


def test_a_drive_table_needs_its_keys_and_one_drive_per_joint():
    with pytest.raises(ConfigError, match="drives\\[0\\]: joule is missing"):
        parse_config({**STUDY, "drives": [{k: v for k, v in KNEE.items() if k != "joule"}]})
    with pytest.raises(ConfigError, match="drives\\[1\\].joint = 'support knee': drives\\[0\\]"):
        parse_config({**STUDY, "drives": [KNEE, KNEE]})
    with pytest.raises(ConfigError, match="drives = 3: must be an array of tables"):
        parse_config({**STUDY, "drives": 3})


@pytest.mark.parametrize(
    "flag, words",
    [
        ("knee", ["--drive 'knee'", "expected JOINT:BASE=X,Z:TIP=X,Z"]),
        ("support_knee:tibia:thigh=0,0.1:joule=1", ["the base must read BODY=X,Z"]),
        ("support_knee:tibia=a,0:thigh=0,0.1:joule=1", ["base_point = 'a' is not a number"]),
        ("support_knee:tibia=0,0.1:thigh=0,0.1:jole=1", ["'jole=1': expected KEY=VALUE"]),
        ("support_knee:tibia=0,0.1:thigh=0,0.1:joule=-1", ["joule = -1.0: must be >= 0"]),
        (
            "support_knee:thigh=0,0.1:trunk=0,0.1:joule=1",
            ["tip = 'trunk'", "the support knee is not between support thigh and trunk"],
        ),
        ("support_hip:foot=0,0.1:thigh=0,0.1:joule=1", ["base = 'foot'", "is no body next"]),
        ("support_knee:tibia=0,0.1:thigh=0,0.1:joule=1:force_max=nan", ["force_max = nan"]),
        ("swing_elbow:tibia=0,0.1:thigh=0,0.1:joule=1", ["joint = 'swing_elbow'"]),
    ],
)
def test_a_bad_drive_flag_is_one_line_and_exit_2(tmp_path, capsys, flag, words):
    argv = ["optimize", "--drive", flag, "--output", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for w in words:
        assert w in err[0], (w, err[0])
    assert "Traceback" not in err[0] and not (tmp_path / "o").exists()


def test_two_drives_for_one_joint_name_the_second_flag(tmp_path, capsys):
    argv = ["optimize", "--drive", FLAG, "--drive", FLAG, "--output", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "drives[0] drives the support knee already" in err


@pytest.mark.slow
def test_optimize_with_a_drive_prints_its_ranges(tmp_path):
    """`jaxgait optimize --drive` end to end (tiny search, the exact stage on): the drive's
    stroke, force and moment-arm ranges are printed and kept in gait.json, the force
    within its limit."""
    search = tmp_path / "tiny.toml"
    search.write_text("[search]\nn_samples = 17\nmax_evals = 300\nrestart_evals = 100\n"
                      "lineages = 2\nrestart_rounds = 1\ncross_rounds = 0\nlanes = 8\n"
                      "batch = 8\nrefine_starts = 1\n")  # fmt: skip
    out = tmp_path / "o"
    flag = FLAG.replace("force_max=800", "viscous=32.3:force_max=60")
    r = subprocess.run([sys.executable, "-m", "jaxgait_cli", "optimize", "--speed", "1.0",
                        "--constraints", "paper", "--starts", "2", "--search", str(search),
                        "--drive", flag, "--output", str(out)], capture_output=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)), cwd=ROOT, text=True,
                       timeout=1200)  # fmt: skip
    assert r.returncode in (0, 3), r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    (line,) = [x for x in r.stdout.splitlines() if x.startswith("  drive support knee:")]
    assert "stroke" in line and "force" in line and "|F| <= 60 N" in line
    rec = json.loads((out / "gait.json").read_text())
    (rng,) = rec["drive_ranges"]
    assert rec["drives"][0]["force_max"] == 60.0
    if rec["feasible"]:
        assert max(abs(x) for x in rng["force"]) <= 60.0 * (1 + 1e-6)


def test_show_prints_an_optimize_gaits_drive_ranges(tmp_path, capsys):
    rec = {"knee": "ck", "r1": 0.0, "r2": 0.0, "coulomb": True, "constraints": "paper",
           "speed": 1.0, "p": [0.1] * 16, "criterion": 28.8, "penalized": 28.8,
           "cost_of_transport": 0.065, "feasible": True, "converged": True,
           "source": "exact",
           "drive_ranges": [{"joint": "support knee", "stroke": [0.3398, 0.352],
                             "force": [-60.0, 51.76], "moment_arm": [-0.092, -0.08],
                             "limits": {"stroke_min": 0.0, "stroke_max": None,
                                        "force_max": 60.0}}]}  # fmt: skip
    (tmp_path / "gait.json").write_text(json.dumps(rec))
    assert main(["show", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[5] == ("  drive support knee: stroke 0.3398 to 0.3520 m (limits 0 to inf m), "
                      "force -60.0 to 51.8 N (limit: |F| <= 60 N), moment arm -0.0920 to "
                      "-0.0800 m")  # fmt: skip
    assert out[6].startswith("  saved")


def test_the_report_names_the_drives():
    from jaxgait.study.markdown import drives_line

    d = parse_config({**STUDY, "drives": [{**KNEE, "stroke_max": 0.36}]}).to_dict()
    assert drives_line(d) == (
        "Linear drives (docs/drives.md; their limits are constraints): support knee: support "
        "tibia (-0.08, 0.19) m to support thigh (-0.08, 0.15) m, kJ_lin 0.00025 W/N^2, Cs_lin "
        "15.75 N, Fv_lin 0 N s/m, stroke 0 to 0.36 m, |F| <= 800 N."
    )
    assert drives_line(parse_config(STUDY).to_dict()) is None


def test_a_knee_drive_may_span_the_hip_too():
    """tibia-trunk for the knee (bi-articular) parses, in both legs the same drive."""
    from jaxgait.study.drive_spec import parse_drive_flag, parse_drives

    (spec,) = parse_drives([parse_drive_flag("support_knee:tibia=-0.07,0.2:trunk=-0.08,-0.05:"
                                             "joule=2.5e-4")])  # fmt: skip
    assert (spec.base, spec.tip) == ("support tibia", "trunk")
    both = parse_drives([{"joint": "knee", "base": "tibia", "tip": "trunk",
                          "base_point": [-0.07, 0.2], "tip_point": [-0.08, -0.05],
                          "joule": 2.5e-4}])  # fmt: skip
    assert [(b.joint, b.base, b.tip) for b in both] == [
        ("support knee", "support tibia", "trunk"),
        ("swing knee", "swing tibia", "trunk"),
    ]
