"""The committed results of `make published` (docs/results/published/) hold what any
optimum must: every prescribed step met to STEP_TOL, no prescribed step cheaper than the
free optimum of its series and speed, the replays within scipy's default budget, and a
report that names every series."""

import json
from pathlib import Path

import numpy as np
import pytest

import jaxgait as jg
from jaxgait.study.published import SERIES
from jaxgait.study.published_text import stick_figure

ROOT = Path(__file__).resolve().parent.parent / "docs" / "results" / "published"
SWEEPS = ("step_length_1ms", "step_length_speeds")


def _records(name):
    path = ROOT / name / "records.json"
    if not path.exists():
        pytest.fail(f"{path} is missing: run make published")
    return json.loads(path.read_text())


@pytest.mark.parametrize("name", SWEEPS)
def test_every_committed_record_reads_back_as_written(name):
    """`GaitRecord.from_dict(r).to_dict()` gives back every committed record, but for the
    keys whose value is None: records.json was written from the run's dicts, which kept
    them (a run now writes `GaitRecord.to_dict()`, as gaits.json, which leaves them out)."""
    from jaxgait.study.records import GaitRecord

    for r in _records(name):
        assert GaitRecord.from_dict(r).to_dict() == {k: v for k, v in r.items() if v is not None}


@pytest.mark.parametrize("name", SWEEPS)
def test_every_prescribed_step_is_met_and_never_beats_the_free_optimum(name):
    recs = _records(name)
    series = {}
    for r in recs:
        if r["prescribed_step"] > 0 and r["feasible"]:
            assert abs(r["step_length"] - r["prescribed_step"]) <= jg.STEP_TOL * (1 + 1e-6)
        key = (r["knee"], r["coulomb"], r["constraints"], r["speed"])
        series.setdefault(key, []).append(r)
    for key, rs in series.items():
        free = [r for r in rs if r["prescribed_step"] == 0]
        assert len(free) == 1, key
        fixed = [r["criterion"] for r in rs if r["prescribed_step"] > 0 and r["feasible"]]
        assert min(fixed) >= free[0]["criterion"] * (1 - 1e-6), key
    assert np.mean([bool(r.get("certified")) for r in recs]) >= 0.9


def test_the_replays_stay_within_scipys_budget_and_the_report_names_every_series():
    replays = json.loads((ROOT / "replays.json").read_text())
    runs = {k: v for k, v in replays.items() if not k.startswith("start/")}
    assert len(runs) >= 8 + 2 * 2 * 13 - 4
    assert all(v["n_evals"] <= 200 * 16 for v in runs.values())
    text = (ROOT / "report.md").read_text()
    for knee, c, cset in SERIES:
        assert f"{knee.upper()}, Coulomb {'on' if c else 'off'}, {cset}" in text
    figs = ["c_star_vs_step_length_1.0.png"] + [stick_figure(*s) for s in SERIES]
    for fig in figs:
        assert (ROOT / fig).exists() and f"({fig})" in text


def test_every_replay_job_is_complete_no_replay_beats_the_optimum_and_the_spread_is_shown():
    """Every job's entries are in replays.json; no replay, from any start, stops below
    the certified optimum of its series (a replay feasible on its samples cannot); the
    report gives each series' median [min, max] over its starts."""
    from jaxgait.study.published import PERTURBED, curve, spread
    from jaxgait.study.published_run import job_keys, replay_jobs

    replays = json.loads((ROOT / "replays.json").read_text())
    for knee, v, series in replay_jobs():
        assert job_keys(knee, v, series) <= replays.keys(), (knee, v)
    text = (ROOT / "report.md").read_text()
    recs = _records("step_length_1ms")
    for knee, c, cset in SERIES:
        C = spread(replays, knee, c, cset)
        assert len(C) == PERTURBED + 1
        free = curve(recs, knee, c, cset, 1.0)[3]
        assert free["certified"] and C.min() > free["criterion"], (knee, c, cset)
        assert f"{np.median(C):.1f} [{C.min():.1f}, {C.max():.1f}]" in text
