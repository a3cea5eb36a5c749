"""Properties that any set of optima must have, checked on the committed results of
`make friction-study` (docs/results/friction_study/gaits.json, the numbers the README
quotes): dominance, feasibility on a grid the search never saw, reproducible criteria,
and convergence evidence that is consistent with itself."""

import json
from pathlib import Path

import numpy as np
import pytest

import jaxgait as jg
from jaxgait.study.run import dominance_violations

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "friction_study" / "gaits.json"


@pytest.fixture(scope="module")
def study():
    data = json.loads(RESULTS.read_text())
    return data["records"], data["run"]


def _robot(r):
    return jg.hydroid(r["knee"], r1=r["r1"], r2=r["r2"]) if r["knee"] == "rk" else jg.hydroid("ck")


def test_every_committed_record_reads_back_as_written(study):
    """The study's records are GaitRecords from the final check to the report:
    `GaitRecord.from_dict(r).to_dict()` gives back every committed record, its keys in
    their order (so gaits.json is written as it was when the records were dicts)."""
    from jaxgait.study.records import GaitRecord

    for r in study[0]:
        back = GaitRecord.from_dict(r).to_dict()
        assert back == r and list(back) == list(r), r["knee"]


def test_the_104_problems_are_there_with_their_evidence(study):
    records, run = study
    keys = {(r["knee"], r["coulomb"], r["constraints"], round(r["speed"], 6)) for r in records}
    assert len(records) == len(keys) == 104
    for r in records:
        assert r["n_starts"] >= 3 and 1 <= r["n_lineages"] <= r["n_starts"]
        exact = r.get("n_exact") is not None  # the exact stage's evidence (docs/study.md)
        assert 0 <= r["n_agree"] <= (r["n_exact"] if exact else r["n_lineages"])
        if r["converged"] and exact:
            assert r["n_agree"] >= 3 and r["certified"] and r["kkt_residual"] <= 1e-6
        elif r["converged"]:
            assert r["n_agree"] >= 3 and r["last_improvement"] < 1e-3
            assert not r["cross_pending"] and r["source"] not in ("start", "final-check")
        if r["n_agree"]:
            lo, hi = r["agree_range"]
            # the exact stage's quick solves meet the constraints on their own grid only,
            # and may end a hair (< 1e-4) below the certified optimum
            assert r["criterion"] <= lo * (1 + (1e-4 if exact else 1e-12))
            assert hi <= r["criterion"] * 1.01 + 1e-12
    assert run["n_converged"] == sum(r["converged"] for r in records)


def test_dominance_holds(study):
    records, run = study
    assert dominance_violations(records, rel=1e-9) == []
    assert run["dominance_violations"] == 0
    # and by an independent loop over the pairs
    C = {(r["knee"], r["coulomb"], r["constraints"], round(r["speed"], 6)): r["criterion"]
         for r in records}  # fmt: skip
    for (k, c, s, v), x in C.items():
        if c:
            assert x >= C[(k, False, s, v)] * (1 - 1e-9)
        if s == "physical":
            assert x >= C[(k, c, "paper", v)] * (1 - 1e-9)


def test_every_gait_is_feasible_on_a_grid_the_search_never_saw(study):
    records, _ = study
    bad = []
    for r in records:
        ok, viol = jg.check_feasible(_robot(r), jg.hydroid_actuators(r["coulomb"]),
                                     np.asarray(r["p"]), r["speed"], r["constraints"],
                                     n_uniform=2001)  # fmt: skip
        if not (bool(ok) and r["feasible"] and float(viol) == 0 and r["max_violation"] == 0):
            bad.append((r["knee"], r["coulomb"], r["constraints"], r["speed"], float(viol)))
    assert bad == []


def test_criteria_are_reproduced_by_evaluate(study):
    records, run = study
    n = run["settings"]["n_samples"]
    rows = records[::13]  # one per (knee, friction, set), speeds spread out
    for r in rows:
        ev = jg.evaluate(_robot(r), jg.hydroid_actuators(r["coulomb"]), np.asarray(r["p"]),
                         r["speed"], n, r["constraints"])  # fmt: skip
        assert float(ev.criterion) == pytest.approx(r["criterion"], rel=1e-9)
        assert bool(ev.feasible)


def test_electrical_optima_are_consistent(study):
    """search.electrical: C_imp* = min (C + impact loss / L) of each problem, >= C* (the
    impact loss is >= 0 under the same constraints), <= the C optimum's own C + impact
    loss (a feasible gait of the same problem), split into C and impact loss as
    `jg.evaluate` splits it, and feasible on the 2,001-sample grid."""
    records, run = study
    assert run["settings"]["electrical"] is True
    # one electrical gait (CK, physical, Coulomb off, 1.1 m/s) dips below its heel
    # clearance between the check's samples (by 3.4e-6 units, 7e-9 m) where the continued
    # solve did not remove it: the record says so (infeasible, not converged), and the
    # report marks it
    marked = [r for r in records if not r["electrical"]["feasible"]]
    assert len(marked) <= 1 and not any(r["electrical"]["converged"] for r in marked)
    for r in records:
        e = r["electrical"]
        robot, act = _robot(r), jg.hydroid_actuators(r["coulomb"])
        ok, _ = jg.check_feasible(robot, act, np.asarray(e["p"]), r["speed"], r["constraints"])
        assert bool(ok) == e["feasible"]  # the record's verdict is the current judge's
        if not e["feasible"]:
            continue
        assert e["criterion"] >= r["criterion"] * (1 - 1e-9)
        assert e["criterion"] <= (r["criterion"] + r["impact_loss_per_m"]) * (1 + 1e-8)
        assert e["criterion"] == pytest.approx(e["criterion_C"] + e["impact_loss_per_m"],
                                               rel=1e-9)  # fmt: skip
    n = run["settings"]["n_samples"]
    for r in records[5::13]:
        e = r["electrical"]
        robot, act = _robot(r), jg.hydroid_actuators(r["coulomb"])
        ev = jg.evaluate(robot, act, np.asarray(e["p"]), r["speed"], n, r["constraints"],
                         criterion="C_imp")  # fmt: skip
        assert float(ev.criterion) == pytest.approx(e["criterion"], rel=1e-9)
        ok, viol = jg.check_feasible(robot, act, np.asarray(e["p"]), r["speed"],
                                     r["constraints"], n_uniform=2001)  # fmt: skip
        assert bool(ok) and float(viol) == 0


def test_the_stored_starts_are_these_optima(study):
    """`jg.initial_params` at a stored speed returns the committed study's optimum of that
    problem, exactly (sweeps/make_initial_table.py), and its SOURCE table says which of
    them converged as the records do."""
    from jaxgait._gait.initial_table import SOURCE

    records, _ = study
    for r in records:
        config, v = (r["knee"], bool(r["coulomb"]), r["constraints"]), round(r["speed"], 6)
        p = np.asarray(jg.initial_params(_robot(r), v, config[1], config[2]))
        np.testing.assert_array_equal(p, np.asarray(r["p"]), err_msg=str((config, v)))
        assert SOURCE[config][v] == ("converged" if r["converged"] else "feasible")
