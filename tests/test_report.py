"""jaxgait.study.report: results files, Table I / savings / ratios against independent
computations on synthetic records, infeasible problems listed, partial configs, errors."""

import csv
import json
import math
import os

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxgait as jg  # noqa: E402
from jaxgait.study import report  # noqa: E402

M_G = 45.052 * 9.81
SPEEDS = [round(0.2 + 0.1 * i, 10) for i in range(13)]
PNGS = [
    "fig3_criterion_vs_speed_paper.png",
    "fig3_criterion_vs_speed_physical.png",
    "fig4_stick_ck_1.0.png",
    "fig4_stick_rk_1.0.png",
    "fig5_torques_1.0.png",
    "coulomb_ratio.png",
    "rk_saving.png",
]
RUN_INFO = {
    "settings": {
        "name": "synthetic", "knees": ["ck", "rk"], "coulomb": [False, True],
        "constraints": ["paper", "physical"], "speeds": SPEEDS, "starts": 4,
        "n_samples": jg.DEFAULT_SAMPLES, "continuation": True, "refine": True,
    },
    "seed": 7,
    "jaxgait_version": jg.__version__,
    "wall_time_s": 1234.5,
    "started": "2025-01-01T10:00:00",
    "finished": "2025-01-01T10:20:34",
    "machine": "test-box",
    "total_mass": 45.052,
}  # fmt: skip

_P_CACHE = {}


def _p(speed):
    """A valid gait at `speed` (the stored starting table serves both knees)."""
    if speed not in _P_CACHE:
        _P_CACHE[speed] = [float(x) for x in jg.initial_params(jg.hydroid("ck"), speed)]
    return _P_CACHE[speed]


def make_record(knee, coulomb, cset, v, r1=None, r2=None, criterion=None, feasible=True):
    """One study-like record; the criterion follows a smooth model of speed unless given."""
    if criterion is None:
        base = 130.0 * (0.7 + 0.3 * (v - 1.0) ** 2 + 0.1 * v)
        ratio = 6.0 - 4.0 * (v - 0.2) / 1.2 if coulomb else 1.0
        saving = (0.03 + 0.02 * v) if knee == "rk" else 0.0
        scale = 1.0 if cset == "physical" else 0.15
        criterion = scale * base * ratio * (1.0 - saving)
    p = _p(v)
    T = p[-1]
    if r1 is None:
        r1 = r2 = 0.05 if knee == "rk" else 0.0
    return {
        "knee": knee, "r1": r1, "r2": r2, "coulomb": coulomb, "constraints": cset,
        "speed": v, "p": p, "criterion": criterion, "penalized": criterion,
        "cost_of_transport": criterion / M_G, "feasible": feasible,
        "impact_loss_per_m": 20.0 + 10 * v, "step_length": v * T, "period": T,
        "source": "nelder-mead" if v < 0.8 else "refine", "n_evals": 1500 + int(100 * v),
        "spread": {"min": criterion, "median": criterion * 1.02, "max": criterion * 1.2,
                   "n_feasible": 4},
    }  # fmt: skip


def make_records(knees=("ck", "rk"), coulombs=(False, True), sets=("paper", "physical"),
                 speeds=SPEEDS, infeasible=(("rk", True, "physical", 1.4),)):  # fmt: skip
    """knees x Coulomb x sets x speeds records; those named in `infeasible` marked so."""
    bad = set(infeasible)
    return [
        make_record(k, c, s, v, feasible=(k, c, s, v) not in bad)
        for s in sets for k in knees for c in coulombs for v in speeds
    ]  # fmt: skip


def crit(records, knee, coulomb, cset, v):
    (r,) = [
        r for r in records
        if r["knee"] == knee and r["coulomb"] == coulomb and r["constraints"] == cset
        and r["speed"] == v
    ]  # fmt: skip
    return r


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    records = make_records()
    res = report.write_results(out, records, RUN_INFO)
    return out, records, res, (out / "report.md").read_text()


def test_every_file_written(full):
    out, records, res, _ = full
    for name in ["gaits.json", "summary.csv", "report.md", *PNGS]:
        assert (out / name).is_file(), name
    for name in PNGS:
        assert os.path.getsize(out / name) > 1000
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(res["files"]) == {"gaits.json", "summary.csv", "report.md", *PNGS}
    assert res["skipped"] == {}
    assert not (out / "radius_map.png").exists()  # one RK radius pair: no radius study
    assert not [f for f in os.listdir(out) if f.startswith(".tmp-")]  # atomic writes


def test_gaits_json_round_trip(full):
    out, records, _, _ = full
    got, run = report.load_results(out)
    assert run == RUN_INFO
    assert len(got) == len(records)
    for a, b in zip(got, records, strict=True):
        assert a["seed"] == 7 and a["jaxgait_version"] == jg.__version__
        assert {k: v for k, v in a.items() if k not in ("seed", "jaxgait_version")} == b
    raw = json.loads((out / "gaits.json").read_text())
    assert set(raw) == {"run", "records"}


def test_summary_csv(full):
    out, records, _, _ = full
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(report.CSV_COLUMNS)
    assert list(report.CSV_COLUMNS) == [
        "knee", "r1", "r2", "coulomb", "constraints", "speed", "criterion",
        "cost_of_transport", "feasible", "source", "n_evals", "spread_min", "spread_median",
        "spread_max", "n_feasible_starts", "step_length", "period", "impact_loss_per_m",
    ]  # fmt: skip
    assert len(rows) == len(records) == 13 * 4 * 2
    for row, r in zip(rows, records, strict=True):
        assert row["knee"] == r["knee"] and row["constraints"] == r["constraints"]
        assert float(row["speed"]) == r["speed"]
        assert float(row["criterion"]) == r["criterion"]
        assert row["feasible"] == str(r["feasible"])
        assert float(row["spread_max"]) == r["spread"]["max"]
        assert int(row["n_feasible_starts"]) == 4


def test_table1_numbers(full):
    _, records, res, md = full
    assert "Table I" in md
    for knee, coulomb in report.SERIES:
        pub = {("ck", False): 0.295, ("ck", True): 0.60, ("rk", False): 0.292,
               ("rk", True): 0.58}[(knee, coulomb)]  # fmt: skip
        assert f"{pub:.3f}" in md
        assert f"{pub * M_G:.1f}" in md  # published criterion [J/m]
        for cset in ("paper", "physical"):
            r = crit(records, knee, coulomb, cset, 1.0)
            cot = r["criterion"] / M_G
            assert f"{cot:.3f}" in md
            assert f"{r['criterion']:.1f}" in md
    r = crit(records, "ck", False, "physical", 1.0)
    row = next(x for x in res["summary"]["table1"] if x["knee"] == "ck" and not x["coulomb"])
    assert row["physical"]["cost_of_transport"] == pytest.approx(r["criterion"] / M_G)
    assert row["physical"]["speed"] == 1.0
    line = next(ln for ln in md.splitlines() if ln.startswith("| CK, Coulomb off |"))
    assert f"{r['criterion'] / M_G:.3f}" in line
    assert "45.052" in md and "45.36" in md


def test_rk_saving_and_coulomb_ratio(full):
    _, records, res, md = full
    summary = res["summary"]
    for cset in ("paper", "physical"):
        for coulomb in (False, True):
            s = [crit(records, "ck", coulomb, cset, v)["criterion"] for v in SPEEDS]
            r = [crit(records, "rk", coulomb, cset, v)["criterion"] for v in SPEEDS]
            want = float(np.mean([100 * (a - b) / a for a, b in zip(s, r, strict=True)]))
            (got,) = [
                x for x in summary["rk_saving"]
                if x["constraints"] == cset and x["coulomb"] == coulomb
            ]  # fmt: skip
            assert got["mean"] == pytest.approx(want, rel=1e-12)
            assert got["n"] == 13
            assert got["published"] == (4.4 if coulomb else 4.6)
            assert f"{want:.2f} %" in md
        for knee in ("ck", "rk"):
            lo = (
                crit(records, knee, True, cset, 0.2)["criterion"]
                / crit(records, knee, False, cset, 0.2)["criterion"]
            )
            hi = (
                crit(records, knee, True, cset, 1.4)["criterion"]
                / crit(records, knee, False, cset, 1.4)["criterion"]
            )
            (got,) = [
                x for x in summary["coulomb_ratio"]
                if x["constraints"] == cset and x["knee"] == knee
            ]  # fmt: skip
            assert got["low"] == pytest.approx(lo) and got["high"] == pytest.approx(hi)
            assert got["low_speed"] == 0.2 and got["high_speed"] == 1.4
            assert f"{lo:.2f} at 0.2 m/s" in md and f"{hi:.2f} at 1.4 m/s" in md
    # the one infeasible pair is left out of the feasible-only mean
    (s,) = [x for x in summary["rk_saving"] if x["constraints"] == "physical" and x["coulomb"]]
    assert s["n_feasible"] == 12


def test_infeasible_listed_and_differences(full):
    _, records, res, md = full
    bad = res["summary"]["infeasible"]
    assert len(bad) == 1
    assert (bad[0]["knee"], bad[0]["coulomb"], bad[0]["constraints"], bad[0]["speed"]) == (
        "rk", True, "physical", 1.4,
    )  # fmt: skip
    assert "1 of 104 optima are **infeasible**" in md
    assert "| RK | 0.05, 0.05 | on | physical | 1.4 |" in md
    # "where and why": generated from the numbers, with the cheapest paper gait
    sec = md.split("## Where and why jaxgait differs from the study", 1)[1]
    cheapest = min((r for r in records if r["constraints"] == "paper"),
                   key=lambda r: r["criterion"])  # fmt: skip
    assert "cheapest paper-set gait" in sec
    assert f"walks at {cheapest['speed']:g} m/s" in sec
    assert f"L = {cheapest['step_length']:.3f} m" in sec
    assert "clearance" in sec and "no slip" in sec and "impact" in sec
    assert "local searches" in sec
    assert "![Fig. 3" in md and "(fig4_stick_rk_1.0.png)" in md
    assert "Figures not drawn" not in md


def test_all_feasible_sentence(tmp_path):
    records = make_records(speeds=[0.6, 1.0], infeasible=())
    report.write_results(tmp_path, records, RUN_INFO)
    md = (tmp_path / "report.md").read_text()
    assert "All 16 gaits feasible on the dense resampling." in md


def test_summarize_is_json_friendly():
    records = make_records(speeds=[0.5, 1.0])
    s = report.summarize(records)
    back = json.loads(json.dumps(s))
    assert back["n_records"] == 16 and back["rk_radii"] == [0.05, 0.05]
    assert "RK saving" in report.format_summary(s)


def test_partial_config_one_knee(tmp_path):
    records = make_records(knees=("ck",), coulombs=(True,), sets=("physical",),
                           speeds=[0.8, 1.2], infeasible=())  # fmt: skip
    res = report.write_results(tmp_path, records, {**RUN_INFO, "settings": {"knees": ["ck"]}})
    md = (tmp_path / "report.md").read_text()
    assert (tmp_path / "fig4_stick_ck_1.0.png").is_file()
    assert (tmp_path / "fig5_torques_1.0.png").is_file()
    for missing in ("fig4_rk", "rk_saving", "coulomb_ratio", "fig3_paper"):
        assert missing in res["skipped"]
        assert f"`{report.FIGURES[missing]}`" in md
        assert not (tmp_path / report.FIGURES[missing]).exists()
    # 1 m/s absent: the nearest speed (tie: the lower one) stands in for Table I
    assert "nearest speed, 0.8 m/s" in md
    assert "(no speed with both knees)" in md
    got, _ = report.load_results(tmp_path)
    assert len(got) == 2


def test_radius_study_section(tmp_path):
    records = [make_record("ck", True, "physical", v) for v in (0.6, 1.0)]
    for r1, r2 in ((0.02, 0.05), (0.05, 0.05), (0.08, 0.02)):
        for v in (0.6, 1.0):
            c = 100.0 * (1 + r1 - r2) * (1 + v)
            records.append(make_record("rk", True, "physical", v, r1=r1, r2=r2, criterion=c))
    res = report.write_results(tmp_path, records, RUN_INFO)
    assert (tmp_path / "radius_map.png").is_file()
    md = (tmp_path / "report.md").read_text()
    assert "## Radius study" in md and "(radius_map.png)" in md
    # the reference RK radii (0.05, 0.05) stand for "RK" in Table I
    assert res["summary"]["rk_radii"] == [0.05, 0.05]
    # best feasible radii at 0.6 m/s: r1 = 0.02, r2 = 0.05, C = 100 * 0.97 * 1.6
    assert f"| 0.6 | 0.02 | 0.05 | {100 * 0.97 * 1.6:.1f} |" in md


def test_empty_records(tmp_path):
    res = report.write_results(tmp_path, [], RUN_INFO)
    assert "No records" in (tmp_path / "report.md").read_text()
    assert report.load_results(tmp_path) == ([], RUN_INFO)
    assert res["summary"] is None


def test_load_results_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="gaits.json"):
        report.load_results(tmp_path)
    (tmp_path / "gaits.json").write_text("{not json")
    with pytest.raises(ValueError, match="gaits.json"):
        report.load_results(tmp_path)
    (tmp_path / "gaits.json").write_text(json.dumps({"records": []}))
    with pytest.raises(ValueError, match="gaits.json"):
        report.load_results(tmp_path)
    (tmp_path / "gaits.json").write_text(json.dumps({"run": {}, "records": [{"knee": "ck"}]}))
    with pytest.raises(ValueError, match="lacks key"):
        report.load_results(tmp_path)


def test_non_finite_values_round_trip(tmp_path):
    records = make_records(knees=("ck",), coulombs=(False,), sets=("paper",), speeds=[1.0],
                           infeasible=())  # fmt: skip
    records[0].update(criterion=math.inf, penalized=math.inf, feasible=False,
                      cost_of_transport=math.inf)  # fmt: skip
    records[0]["p"] = np.asarray(records[0]["p"])  # numpy arrays are stored as lists
    report.write_results(tmp_path, records, RUN_INFO)
    got, _ = report.load_results(tmp_path)
    assert got[0]["criterion"] == math.inf and isinstance(got[0]["p"], list)
    assert "n/a" in (tmp_path / "report.md").read_text()


def test_swing_foot_heights():
    from types import SimpleNamespace

    t = np.linspace(0.0, 0.4, 41)
    s = t / t[-1]
    psi = np.zeros((41, 11))
    psi[:, 5] = 0.03 * np.sin(np.pi * s)  # heel
    psi[:, 6] = 0.01 * np.sin(np.pi * s)  # toe: the lower point
    h = report.swing_foot_heights(SimpleNamespace(t=t, psi=psi))
    assert h["peak"] == pytest.approx(0.01) and h["mid"] == pytest.approx(0.01)
    assert h["min"] == pytest.approx(0.0, abs=1e-15)
    assert h["min_mid"] == pytest.approx(0.01 * np.sin(np.pi * 0.1))


def test_shuffling_gait_is_named(tmp_path, monkeypatch):
    records = make_records(speeds=[0.5, 1.0], infeasible=())
    fake = {"min": 0.0, "min_mid": 2e-6, "peak": 4e-5, "mid": 3e-5}
    monkeypatch.setattr(report, "swing_foot_heights", lambda ev: fake)
    report.write_results(tmp_path, records, RUN_INFO)
    md = (tmp_path / "report.md").read_text()
    assert "This is a shuffling gait" in md and "rises at most 0.04 mm" in md


def test_failed_figure_is_reported_not_fatal(tmp_path):
    records = make_records(knees=("ck",), coulombs=(True,), sets=("physical",), speeds=[1.0],
                           infeasible=())  # fmt: skip
    records[0]["p"] = records[0]["p"][:5]  # not a gait: re-evaluation fails
    with pytest.warns(RuntimeWarning, match="fig4_stick_ck_1.0.png"):
        res = report.write_results(tmp_path, records, RUN_INFO)
    assert res["skipped"]["fig4_ck"].startswith("failed:")
    md = (tmp_path / "report.md").read_text()
    assert "`fig4_stick_ck_1.0.png`: failed:" in md
    assert "`fig5_torques_1.0.png`: the gaits could not be re-evaluated" in md
    assert (tmp_path / "gaits.json").is_file() and (tmp_path / "summary.csv").is_file()
