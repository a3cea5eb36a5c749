"""jaxgait.study's results layer (records, summary, io, figures, report.md): Table I,
savings and ratios with bands, convergence and dominance against independent
computations on synthetic records, old records without the convergence keys, partial
configs, errors. Figures are drawn in the module's one full results folder (and a few
single figures); every other test writes its folder with figures=False."""

import csv
import json
import math
import os

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from helpers import (  # noqa: E402
    AGREE_WIDTH,
    M_G,
    NEW_KEYS,
    RUN_INFO,
    SPEEDS,
    find,
    make_record,
    make_records,
)

import jaxgait as jg  # noqa: E402
from jaxgait.study import discussion, report  # noqa: E402
from jaxgait.study import io as study_io  # noqa: E402
from jaxgait.study import records as records_module  # noqa: E402
from jaxgait.study.records import GaitRecord  # noqa: E402

PNGS = [
    "fig3_criterion_vs_speed_paper.png",
    "fig3_criterion_vs_speed_physical.png",
    "fig4_stick_ck_1.0.png",
    "fig4_stick_rk_1.0.png",
    "fig5_torques_1.0.png",
    "coulomb_ratio.png",
    "rk_saving.png",
    "sensitivities_vs_speed.png",
    "fig3_electrical_vs_speed.png",
]
UNCONVERGED = (("ck", True, "physical", 0.3), ("rk", False, "paper", 1.0))
VIOLATION = ("ck", True, "paper", 0.6)  # made 5 % cheaper than the same problem without Coulomb
FULL_RUN_INFO = {**RUN_INFO, "dominance_violations": 1, "n_converged": 102,
                 "stages": {"multistart": 48, "restart": 32, "cross": 24}}  # fmt: skip


def full_records():
    records = make_records(unconverged=UNCONVERGED)
    for rec in records:  # the exact stage's sensitivities (made up; the figure reads them)
        x = float(rec["speed"])
        rec["sensitivities"] = {"Cs": [1.0 + x] * 6, "Fv": [2.0] * 6, "kJ": [100 * x] * 6,
                                "mass": [50 * x, -5 * x, -2.5 * x, -2.5 * x, -5 * x,
                                         50 * x, -0.1],
                                "mass_pairs": [100 * x, -10 * x, -5 * x, -0.1], "r1": 5.0,
                                "r2": 5.0, "R": 5.0, "mu": 0.0, "h_clear": 250.0}  # fmt: skip
        c = float(rec["criterion"])  # the electrical criterion's entry: C_imp = C + impact
        rec["electrical"] = {"criterion": 1.1 * c, "criterion_C": 1.03 * c,
                             "impact_loss_per_m": 0.07 * c, "feasible": bool(rec["feasible"]),
                             "kkt_residual": 1e-9, "certified": True, "n_exact": 3,
                             "n_agree": 3, "converged": True, "p": rec["p"]}  # fmt: skip
    k, c, s, v = VIOLATION  # (its C_imp entry stays the one made above: no violation)
    r = find(records, k, c, s, v)
    r["criterion"] = c = 0.95 * find(records, k, False, s, v)["criterion"]
    r.update(penalized=c, cost_of_transport=c / M_G, agree_range=[c, c * (1 + AGREE_WIDTH)])
    return records


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The one results folder of this module with every figure drawn."""
    out = tmp_path_factory.mktemp("full")
    records = full_records()
    calls = []  # (n_samples, constraints, dense, samples of the evaluation)
    evaluate = records_module.evaluate_record

    def spy(rec, n_samples=None, constraints=None, dense=True):
        robot, ev = evaluate(rec, n_samples, constraints, dense)
        calls.append((n_samples, constraints, dense, len(ev.t)))
        return robot, ev

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(records_module, "evaluate_record", spy)
        res = report.write_results(out, records, FULL_RUN_INFO)
    res["calls"] = calls
    return out, records, res, (out / "report.md").read_text()


def write(tmp_path, records, run_info=RUN_INFO, **kw):
    res = report.write_results(tmp_path, records, run_info, figures=kw.pop("figures", False))
    return res, (tmp_path / "report.md").read_text()


# --------------------------------------------------------------------------------------
# the full folder


def test_every_file_written(full):
    out, records, res, md = full
    for name in ["gaits.json", "summary.csv", "report.md", *PNGS]:
        assert (out / name).is_file(), name
    for name in PNGS:
        assert os.path.getsize(out / name) > 1000
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in md
    assert set(res["files"]) == {"gaits.json", "summary.csv", "report.md", *PNGS}
    assert res["skipped"] == {}
    # Figs. 4 and 5 and the discussion's cheapest paper-set gait re-evaluated on the fine
    # grid (dense feasibility), each gait once
    fine = report.FIGURE_SAMPLES
    assert sorted(res["calls"], key=str) == sorted(
        [(fine, None, True, fine)] * 2 + [(fine, "paper", True, fine)], key=str
    )
    assert not (out / "radius_map.png").exists()  # one RK radius pair: no radius study
    assert not [f for f in os.listdir(out) if f.startswith(".tmp-")]  # atomic writes
    assert "Figures not drawn" not in md and f"{report.FIGURE_SAMPLES} samples" in md


def test_gaits_json_round_trip(full):
    out, records, _, _ = full
    got, run = report.load_results(out)
    assert run == FULL_RUN_INFO
    assert all(isinstance(r, GaitRecord) for r in got) and len(got) == len(records)
    for a, b in zip(got, records, strict=True):
        assert a.extra == {"seed": 7, "jaxgait_version": jg.__version__}
        d = a.to_dict()
        assert {k: v for k, v in d.items() if k not in ("seed", "jaxgait_version")} == b
    raw = json.loads((out / "gaits.json").read_text())
    assert set(raw) == {"run", "records"} and raw["records"][0]["seed"] == 7


def test_summary_csv(full):
    out, records, _, _ = full
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == report.CSV_COLUMNS
    assert len(rows) == len(records) == 13 * 4 * 2
    for row, r in zip(rows, records, strict=True):
        assert row["knee"] == r["knee"] and row["constraints"] == r["constraints"]
        assert float(row["speed"]) == r["speed"]
        assert float(row["criterion"]) == r["criterion"]
        assert row["feasible"] == str(r["feasible"])
        assert row["converged"] == str(r["converged"])
        assert int(row["n_agree"]) == r["n_agree"]
        assert float(row["agree_hi"]) == r["agree_range"][1]
        assert float(row["spread_max"]) == r["spread"]["max"]
        assert int(row["n_feasible_starts"]) == 4


def test_table1_numbers_with_impact_loss(full):
    _, records, res, md = full
    assert "Table I" in md
    for knee, coulomb in report.SERIES:
        pub = {("ck", False): 0.295, ("ck", True): 0.60, ("rk", False): 0.292,
               ("rk", True): 0.58}[(knee, coulomb)]  # fmt: skip
        head = f"| {knee.upper()}, Coulomb {'on' if coulomb else 'off'} |"
        line = next(ln for ln in md.splitlines() if ln.startswith(head))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[1] == f"{pub:.3f}" and cells[4] == f"{pub * M_G:.1f}"
        for cset, (i_cot, i_c, i_imp) in (("paper", (2, 5, 6)), ("physical", (3, 7, 8))):
            r = find(records, knee, coulomb, cset, 1.0)
            assert cells[i_cot].startswith(f"{r['criterion'] / M_G:.3f}")
            assert cells[i_c].startswith(f"{r['criterion']:.1f}")
            assert cells[i_imp] == f"{r['impact_loss_per_m']:.1f}"  # beside C
    # the unconverged RK, Coulomb off, paper problem at 1 m/s is marked in Table I
    line = next(ln for ln in md.splitlines() if ln.startswith("| RK, Coulomb off |"))
    assert line.split("|")[3].strip().endswith("(not converged)")
    row = next(x for x in res["summary"]["table1"] if x["knee"] == "ck" and not x["coulomb"])
    r = find(records, "ck", False, "physical", 1.0)
    assert row["physical"]["cost_of_transport"] == pytest.approx(r["criterion"] / M_G)
    assert row["physical"]["impact_loss_per_m"] == r["impact_loss_per_m"]
    assert "45.052" in md and "45.36" in md


def test_electrical_table_and_figure(full):
    out, records, res, md = full
    assert (out / report.FIGURES["fig3_electrical"]).stat().st_size > 10_000
    sec = md.split("## Table I, electrical criterion")[1].split("\n## ")[0]
    assert "104 of 104 C_imp* optima converged" in sec and "104 certified." in sec
    for knee, coulomb in report.SERIES:
        for cset in ("paper", "physical"):
            r = find(records, knee, coulomb, cset, 1.0)
            e = r["electrical"]
            head = f"| {knee.upper()}, Coulomb {'on' if coulomb else 'off'} | {cset} |"
            cells = [
                c.strip()
                for c in next(ln for ln in sec.splitlines() if ln.startswith(head))
                .strip("|")
                .split("|")
            ]
            assert cells[4] == f"{r['criterion'] + r['impact_loss_per_m']:.2f}"
            assert cells[5] == f"{e['criterion']:.2f}"
            assert cells[7] == f"{e['impact_loss_per_m']:.2f}"
            assert cells[8] == f"{100 * e['impact_loss_per_m'] / e['criterion']:.1f} %"


def _saving(ck, rk):
    return 100 * (ck - rk) / ck


def test_rk_saving_with_bands(full):
    _, records, res, md = full
    for cset in ("paper", "physical"):
        for coulomb in (False, True):
            pairs = [(find(records, "ck", coulomb, cset, v), find(records, "rk", coulomb, cset, v))
                     for v in SPEEDS]  # fmt: skip
            want = [_saving(a["criterion"], b["criterion"]) for a, b in pairs]
            (got,) = [x for x in res["summary"]["rk_saving"]
                      if x["constraints"] == cset and x["coulomb"] == coulomb]  # fmt: skip
            assert got["mean"] == pytest.approx(float(np.mean(want)), rel=1e-12)
            assert got["n"] == 13 and got["published"] == (4.4 if coulomb else 4.6)
            assert f"{np.mean(want):.2f} %" in md
            for (ck, rk), x, w in zip(pairs, got["per_speed"], want, strict=True):
                assert x["saving"] == pytest.approx(w)
                # band: every combination of the two agree ranges
                corners = [_saving(a, b) for a in ck["agree_range"] for b in rk["agree_range"]]
                assert x["band"] == pytest.approx([min(corners), max(corners)])
                assert x["band"][0] <= w <= x["band"][1]
    # a hand-computed band: CK's range [c, c (1 + w)] against RK's
    (s,) = [x for x in res["summary"]["rk_saving"] if x["constraints"] == "physical"
            and not x["coulomb"]]  # fmt: skip
    x = s["per_speed"][SPEEDS.index(0.5)]
    ck = find(records, "ck", False, "physical", 0.5)["criterion"]
    rk = find(records, "rk", False, "physical", 0.5)["criterion"]
    lo, hi = 100 * (1 - rk * (1 + AGREE_WIDTH) / ck), 100 * (1 - rk / (ck * (1 + AGREE_WIDTH)))
    assert x["band"] == pytest.approx([lo, hi])
    assert f"{_saving(ck, rk):.2f} [{lo:.2f}, {hi:.2f}]" in md
    # the one infeasible pair is left out of the feasible-only mean, the unconverged too
    (s,) = [x for x in res["summary"]["rk_saving"] if x["constraints"] == "physical"
            and x["coulomb"]]  # fmt: skip
    assert s["n_feasible"] == 12 and s["n_converged"] == 11


def test_coulomb_ratio_with_bands(full):
    _, records, res, md = full
    for cset in ("paper", "physical"):
        for knee in ("ck", "rk"):
            (got,) = [x for x in res["summary"]["coulomb_ratio"]
                      if x["constraints"] == cset and x["knee"] == knee]  # fmt: skip
            for x, v in zip(got["per_speed"], SPEEDS, strict=True):
                off, on = find(records, knee, False, cset, v), find(records, knee, True, cset, v)
                assert x["ratio"] == pytest.approx(on["criterion"] / off["criterion"])
                corners = [b / a for a in off["agree_range"] for b in on["agree_range"]]
                assert x["band"] == pytest.approx([min(corners), max(corners)])
            lo, hi = got["per_speed"][0]["ratio"], got["per_speed"][-1]["ratio"]
            assert got["low"] == lo and got["high"] == hi
            assert got["low_speed"] == 0.2 and got["high_speed"] == 1.4
            assert f"{lo:.2f} at 0.2 m/s" in md and f"{hi:.2f} at 1.4 m/s" in md
    assert "Per speed, C(on) / C(off):" in md


def test_not_converged_list_and_title(full):
    _, records, res, md = full
    assert md.splitlines()[0] == "# Friction study — not converged: 2 of 104 problems"
    s = res["summary"]
    assert s["n_converged"] == 102 and s["n_unknown"] == 0
    got = [(b["knee"], b["coulomb"], b["constraints"], b["speed"]) for b in s["not_converged"]]
    assert sorted(got) == sorted(UNCONVERGED)
    sec = md.split("## Convergence", 1)[1].split("## Dominance", 1)[0]
    assert "102 of 104 problems converged" in sec
    assert "**2 problems did not converge**" in sec
    assert "| CK | 0, 0 | physical | on | 0.3 |" in sec
    line = next(
        ln for ln in sec.splitlines() if ln.startswith("| RK | 0.05, 0.05 | paper | off | 1 |")
    )
    assert "| 1 of 6 |" in line and "| 3.000 % |" in line
    # the stages that found the best gaits, counted from the records
    assert s["stages"] == {"cross": 24, "multistart": 48, "restart": 32}
    assert "cross 24, multistart 48, restart 32" in sec
    assert "(The run itself counted 102 converged.)" not in sec  # it agrees


def test_dominance_count(full):
    _, records, res, md = full
    dom = res["summary"]["dominance"]

    # independent count over the dicts: on >= off and physical >= paper, within 0.1 %, for
    # C* and C_imp*, and C_imp* >= C*; an infeasible optimum counts as +inf
    def opt(r):
        return r["criterion"] if r["feasible"] else math.inf

    def opt_e(r):
        return opt(r["electrical"])

    n, pairs = 0, 0
    for r in records:
        for kind, other in (("coulomb", dict(coulomb=False)), ("set", dict(constraints="paper"))):
            if (kind == "coulomb" and not r["coulomb"]) or (
                    kind == "set" and r["constraints"] != "physical"):  # fmt: skip
                continue
            o = find(records, r["knee"], other.get("coulomb", r["coulomb"]),
                     other.get("constraints", r["constraints"]), r["speed"])  # fmt: skip
            pairs += 2
            n += (opt(r) < 0.999 * opt(o)) + (opt_e(r) < 0.999 * opt_e(o))
        pairs += 1
        n += opt_e(r) < 0.999 * opt(r)
    assert (dom["n"], dom["n_pairs"]) == (n, pairs) == (1, 312)
    (v,) = dom["violations"]
    assert (v["kind"], v["knee"], v["coulomb"], v["constraints"], v["speed"]) == (
        "coulomb", *VIOLATION)  # fmt: skip
    assert v["deficit"] == pytest.approx(5.0)
    assert dom["run"] == 1
    assert f"**Dominance violations: 1** (of {pairs} pairs checked)" in md
    assert "The run reported 1." in md
    assert "| CK | 0, 0 | paper | on | 0.6 | Coulomb on < off |" in md
    assert f"dominance violations: 1 of {pairs} pairs (the run reported 1)" in (
        report.format_summary(res["summary"]))  # fmt: skip


def test_infeasible_listed_and_differences(full):
    _, records, res, md = full
    bad = res["summary"]["infeasible"]
    assert [(b["knee"], b["coulomb"], b["constraints"], b["speed"]) for b in bad] == [
        ("rk", True, "physical", 1.4)]  # fmt: skip
    assert bad[0]["max_violation"] == 0.02
    assert "1 of 104 optima are **infeasible**" in md
    assert "| RK | 0.05, 0.05 | physical | on | 1.4 |" in md
    sec = md.split("## Where and why jaxgait differs from the study", 1)[1]
    cheapest = min((r for r in records if r["constraints"] == "paper"),
                   key=lambda r: r["criterion"])  # fmt: skip
    assert "cheapest paper-set gait" in sec
    assert f"walks at {cheapest['speed']:g} m/s" in sec
    assert f"L = {cheapest['step_length']:.3f} m" in sec
    assert "clearance" in sec and "no slip" in sec and "impact" in sec
    assert "102 of 104 problems converged" in sec and "dominance violations: 1" in sec
    assert "4.6 %" in sec and "~6" in sec  # the published numbers, compared


# --------------------------------------------------------------------------------------
# other folders, without figures


def test_all_converged_and_feasible(tmp_path):
    records = make_records(speeds=[0.6, 1.0], infeasible=())
    res, md = write(tmp_path, records)
    assert md.splitlines()[0] == "# Friction study"
    assert "All 16 gaits feasible on the dense resampling." in md
    assert "16 of 16 problems converged" in md and "problems did not converge" not in md
    assert "**Dominance violations: 0** (of 16 pairs checked)" in md
    table1 = md.split("## Table I", 1)[1].split("## RK", 1)[0]
    assert not [ln for ln in table1.splitlines() if ln.startswith("|") and "not converged" in ln]
    assert set(res["skipped"]) == set(report.FIGURES) - {"radius_map"}  # figures=False
    assert not list(tmp_path.glob("*.png"))


def test_old_records_without_new_keys(tmp_path):
    records = make_records(speeds=[0.6, 1.0], old=True)
    assert not any(k in r for r in records for k in NEW_KEYS)
    assert GaitRecord.from_dict(records[0]).to_dict() == records[0]
    res, md = write(tmp_path, records, {k: v for k, v in RUN_INFO.items()})
    s = res["summary"]
    assert (s["n_converged"], s["n_unknown"], len(s["not_converged"])) == (0, 16, 16)
    assert md.splitlines()[0] == "# Friction study — not converged: 16 of 16 problems"
    assert "16 of them carry no convergence evidence" in md
    assert all(x["band"] is None for sv in s["rk_saving"] for x in sv["per_speed"])
    assert all(x["band"] is None for c in s["coulomb_ratio"] for x in c["per_speed"])
    assert s["dominance"]["run"] is None and "The run reported" not in md
    assert "| unknown |" in md  # converged column of the detail table
    got, _ = report.load_results(tmp_path)
    assert all(r.converged is None and not r.is_converged for r in got)
    assert "NOT CONVERGED: 16 of 16" in report.format_summary(report.summarize(got))


def test_gait_record_model():
    d = make_record("rk", True, "physical", 1.0)
    r = GaitRecord.from_dict({**d, "seed": 3})
    assert r.extra == {"seed": 3} and r.to_dict() == {**d, "seed": 3}
    assert r.p == tuple(d["p"]) and r.agree_range == tuple(d["agree_range"])
    assert r.is_converged and r.optimised and r.optimum == d["criterion"]
    assert r.spread.relative_width == pytest.approx(0.2)
    start = GaitRecord.from_dict({**d, "source": "start", "feasible": False})
    assert not start.optimised and start.optimum == math.inf
    assert start.better_than(r) is False and r.better_than(start)
    with pytest.raises(ValueError, match="lacks key"):
        GaitRecord.from_dict({"knee": "ck"})
    # what the runner adds beyond the model is kept; unknown spreads and ranges are None
    runner = {**d, "n_lineages": 8, "lineages": [1.0, 2.0], "stage_best": {"restart": 1.0},
              "cross_pending": False, "agree_range": None, "source": "final-check",
              "converged": False,
              "spread": {"min": None, "median": None, "max": None, "n_feasible": 0}}  # fmt: skip
    r = GaitRecord.from_dict(runner)
    assert r.to_dict() == {k: v for k, v in runner.items() if k != "agree_range"}
    assert r.n_lineages == 8 and r.extra["stage_best"] == {"restart": 1.0}
    assert not r.optimised and math.isnan(r.spread.relative_width)
    s = report.summarize([r])
    assert s["not_converged"][0]["n_lineages"] == 8 and s["n_converged"] == 0
    # summarize takes GaitRecords and dicts alike, and is JSON-friendly
    recs = make_records(speeds=[0.5, 1.0])
    s = report.summarize([GaitRecord.from_dict(x) for x in recs])
    assert s == report.summarize(recs)
    back = json.loads(json.dumps(s))
    assert back["n_records"] == 16 and back["rk_radii"] == [0.05, 0.05]
    assert "RK saving" in report.format_summary(s)


def test_partial_config_one_knee(tmp_path):
    records = make_records(knees=("ck",), coulombs=(True,), sets=("physical",),
                           speeds=[0.8, 1.2], infeasible=())  # fmt: skip
    res = report.write_results(tmp_path, records, {**RUN_INFO, "settings": {"knees": ["ck"]}},
                               figures={"fig4_ck", "fig4_rk", "rk_saving", "coulomb_ratio",
                                        "fig3_paper"})  # fmt: skip
    md = (tmp_path / "report.md").read_text()
    assert (tmp_path / "fig4_stick_ck_1.0.png").is_file()
    for missing in ("fig4_rk", "rk_saving", "coulomb_ratio", "fig3_paper"):
        assert "not drawn in this call" not in res["skipped"][missing]
        assert f"`{report.FIGURES[missing]}`" in md
        assert not (tmp_path / report.FIGURES[missing]).exists()
    # 1 m/s absent: the nearest speed (tie: the lower one) stands in for Table I
    assert "nearest speed, 0.8 m/s" in md
    assert "(no speed with both knees)" in md
    assert md.splitlines()[0] == "# Study"  # no name in the settings
    got, _ = report.load_results(tmp_path)
    assert len(got) == 2


def test_radius_study_section(tmp_path):
    records = [make_record("ck", True, "physical", v) for v in (0.6, 1.0)]
    for r1, r2 in ((0.02, 0.05), (0.05, 0.05), (0.08, 0.02)):
        for v in (0.6, 1.0):
            c = 100.0 * (1 + r1 - r2) * (1 + v)
            records.append(make_record("rk", True, "physical", v, r1=r1, r2=r2, criterion=c))
    res, md = write(tmp_path, records, figures={"radius_map"})
    assert (tmp_path / "radius_map.png").is_file()
    assert "## Radius study" in md and "(radius_map.png)" in md
    # the reference RK radii (0.05, 0.05) stand for "RK" in Table I
    assert res["summary"]["rk_radii"] == [0.05, 0.05]
    # best feasible radii at 0.6 m/s: r1 = 0.02, r2 = 0.05, C = 100 * 0.97 * 1.6
    assert f"| 0.6 | 0.02 | 0.05 | {100 * 0.97 * 1.6:.1f} |" in md
    # the dominance check pairs problems of the same radii only: none here
    assert res["summary"]["dominance"]["n_pairs"] == 0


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
    with pytest.raises(ValueError, match="record 0 lacks key"):
        report.load_results(tmp_path)


def test_find_results(tmp_path, monkeypatch):
    monkeypatch.delenv("JAXGAIT_RESULTS", raising=False)
    with pytest.raises(FileNotFoundError, match="make friction-study"):
        report.find_results(bases=[tmp_path])
    for name in ("quick", "friction_study"):
        (tmp_path / "results" / name).mkdir(parents=True)
    (tmp_path / "results" / "quick" / "gaits.json").write_text("{}")
    assert report.find_results(bases=[tmp_path]) == tmp_path / "results" / "quick"
    (tmp_path / "results" / "friction_study" / "gaits.json").write_text("{}")
    assert report.find_results(bases=[tmp_path]) == tmp_path / "results" / "friction_study"
    monkeypatch.setenv("JAXGAIT_RESULTS", str(tmp_path / "results" / "quick"))
    assert report.find_results(bases=[tmp_path]) == tmp_path / "results" / "quick"
    monkeypatch.setenv("JAXGAIT_RESULTS", str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match="JAXGAIT_RESULTS"):
        report.find_results(bases=[tmp_path])


def test_atomic_write(tmp_path, monkeypatch):
    path = tmp_path / "sub" / "a.txt"
    assert study_io.atomic_write(path, "héllo") == path and path.read_text() == "héllo"
    study_io.atomic_write(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01" and oct(path.stat().st_mode & 0o777) == "0o644"

    def boom(*a):
        raise OSError("disk full")

    monkeypatch.setattr(study_io.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        study_io.atomic_write(path, b"new")
    assert path.read_bytes() == b"\x00\x01"  # the old file intact
    assert os.listdir(path.parent) == ["a.txt"]  # the temporary file removed


def test_non_finite_values_round_trip(tmp_path):
    records = make_records(knees=("ck",), coulombs=(False,), sets=("paper",), speeds=[1.0],
                           infeasible=())  # fmt: skip
    records[0].update(criterion=math.inf, penalized=math.inf, feasible=False,
                      cost_of_transport=math.inf)  # fmt: skip
    records[0]["p"] = np.asarray(records[0]["p"])  # numpy arrays are stored as lists
    write(tmp_path, records)
    got, _ = report.load_results(tmp_path)
    assert got[0].criterion == math.inf and isinstance(got[0].to_dict()["p"], list)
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
    monkeypatch.setattr(discussion, "swing_foot_heights", lambda ev: fake)
    _, md = write(tmp_path, records)
    assert "This is a shuffling gait" in md and "rises at most 0.04 mm" in md


def test_failed_figure_is_reported_not_fatal(tmp_path):
    records = make_records(knees=("ck",), coulombs=(True,), sets=("physical",), speeds=[1.0],
                           infeasible=())  # fmt: skip
    records[0]["p"] = records[0]["p"][:5]  # not a gait: re-evaluation fails
    with pytest.warns(RuntimeWarning, match="fig4_stick_ck_1.0.png"):
        res = report.write_results(tmp_path, records, RUN_INFO, figures={"fig4_ck", "fig5"})
    assert res["skipped"]["fig4_ck"].startswith("failed:")
    md = (tmp_path / "report.md").read_text()
    assert "`fig4_stick_ck_1.0.png`: failed:" in md
    assert "`fig5_torques_1.0.png`: the gaits could not be re-evaluated" in md
    assert (tmp_path / "gaits.json").is_file() and (tmp_path / "summary.csv").is_file()
