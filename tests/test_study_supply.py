"""The study's electrical stage minimising the supply's energy (`search.electrical =
"supply"` or `"supply_no_regen"`, docs/friction.md): the configuration's values, and a
tiny study whose records, checks and report carry the criterion by its name."""

import numpy as np
import pytest

import jaxgait as jg
from jaxgait.study.config import parse_config
from jaxgait.study.errors import ConfigError

SEARCH = {"max_evals": 600, "restart_evals": 400, "lineages": 3, "restart_rounds": 1,
          "cross_rounds": 1, "lanes": 32, "batch": 64}  # fmt: skip
STUDY = {"name": "t", "knees": ["ck"], "coulomb": [True], "constraints": ["paper", "physical"],
         "speeds": [1.0], "starts": 8}  # fmt: skip


def test_the_electrical_stage_takes_a_criterions_name():
    for value in (True, False, "C_imp", "supply", "supply_no_regen"):
        cfg = parse_config({"study": STUDY, "search": {**SEARCH, "electrical": value}})
        assert cfg.electrical == value
    for bad in ("C", "supply_regen", 1):
        with pytest.raises(ConfigError, match=f"electrical = {bad!r}: must be true or false, "
                           "or a criterion's name"):  # fmt: skip
            parse_config({"study": STUDY, "search": {**SEARCH, "electrical": bad}})
    with pytest.raises(ConfigError, match="needs search.refine = true"):
        parse_config({"study": STUDY, "search": {**SEARCH, "electrical": "supply",
                                                 "refine": False}})  # fmt: skip


@pytest.mark.slow
def test_a_study_minimises_the_supply_energy_and_reports_it(tmp_path):
    """Each record's electrical entry is the supply energy's optimum: certified, named,
    never above the supply energy of the C optimum's gait, equal to `jg.evaluate`'s
    criterion at its gait; physical >= paper holds for it; report.md names it."""
    from jaxgait.study.run import run_study

    cfg = parse_config({"study": STUDY, "search": {**SEARCH, "electrical": "supply"}})
    res = run_study(cfg, output=tmp_path, progress=False, report=True)
    recs = sorted(res["records"], key=lambda r: r.constraints)  # paper, physical
    for r in recs:
        e = r.electrical
        assert e["criterion_name"] == "supply" and e["certified"], e
        assert e["criterion"] <= e["at_c_optimum"] * (1 + 1e-9)
        ev = jg.evaluate(jg.hydroid("ck"), jg.hydroid_actuators(True), np.asarray(e["p"]), 1.0,
                         33, r.constraints, criterion="supply", traces=False)  # fmt: skip
        np.testing.assert_allclose(float(ev.criterion), e["criterion"], rtol=1e-9)
    assert recs[1].electrical["criterion"] >= recs[0].electrical["criterion"] * (1 - 1e-3)
    text = (tmp_path / "report.md").read_text()
    assert "## Table I, electrical criterion: supply" in text
    assert "supply of the C optimum [J/m]" in text
