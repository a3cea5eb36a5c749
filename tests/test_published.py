"""`make published`'s parts: the prescribed step length through the study's configuration
and the command line, the human-like start, the replay of the study's procedure (scipy's
own Nelder-Mead, decision for decision; the committed start and replays reproduced bit
for bit), the replay's spread, and a prescribed-step study against the free one."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy.optimize import minimize

import jaxgait as jg
from jaxgait.study import published as pb
from jaxgait.study.config import parse_config
from jaxgait.study.errors import ConfigError
from jaxgait.study.records import as_records
from jaxgait.study.run import build_problems, dominance_violations

CK = jg.hydroid("ck")
RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results" / "published"


def test_human_step_length_is_that_of_human_walking():
    """Alexander's relation on a human leg (0.9 m) at 1.3 m/s gives the step length
    measured in adults (0.6-0.75 m), and grows with speed."""
    human = CK.replace(ankle_height=0.08, tibia_length=0.41, thigh_length=0.41)
    assert 0.6 <= pb.human_step_length(human, 1.3) <= 0.75
    L = [pb.human_step_length(CK, v) for v in pb.SPEEDS]
    assert np.all(np.diff(L) > 0)


def test_matched_length_interpolates_the_first_crossing():
    L = np.array([0.3, 0.4, 0.5, 0.6])
    C = np.array([10.0, 20.0, 40.0, 30.0])
    assert pb.matched_length(L, C, 30.0) == pytest.approx(0.45)
    assert pb.matched_length(L, C, 50.0) is None
    assert pb.matched_length(L, np.array([10.0, np.nan, 40.0, 50.0]), 45.0) == pytest.approx(0.55)


@pytest.mark.parametrize("value, why", [([-0.1], ">= 0"), ([2.0], "<= 1.5"),
                                        ([0.4, 0.4], "distinct"), (0.4, "list")])  # fmt: skip
def test_bad_step_lengths_name_the_key(value, why):
    with pytest.raises(ConfigError, match=f"study.step_lengths.*{why}"):
        parse_config({"study": {"step_lengths": value}})


def test_step_lengths_make_problems_with_the_free_one_first():
    cfg = parse_config({"study": {"knees": ["ck"], "coulomb": [False], "constraints": ["paper"],
                                  "speeds": [1.0], "step_lengths": [0.5, 0]}})  # fmt: skip
    probs = build_problems(cfg)
    assert [p.prescribed_step for p in probs] == [0.0, 0.5]
    assert float(probs[1].cons().step_length) == 0.5
    assert probs[1].fit(np.zeros(16))[15] == 0.5 and probs[0].fit(np.ones(16))[15] == 1.0


def test_a_prescribed_step_cheaper_than_the_free_one_is_a_dominance_violation():
    base = {"knee": "ck", "r1": 0.0, "r2": 0.0, "coulomb": False, "constraints": "paper",
            "speed": 1.0, "feasible": True}  # fmt: skip
    free = {**base, "criterion": 20.0, "prescribed_step": 0.0}
    fixed = {**base, "criterion": 18.0, "prescribed_step": 0.5}
    assert dominance_violations([free, fixed]) == [(fixed, free)]
    assert dominance_violations([{**free, "criterion": 17.0}, fixed]) == []
    # the pipeline's records (GaitRecords: the prescribed step in `extra`) alike
    typed = as_records([free, fixed])
    assert typed[1].prescribed_step == 0.5 and typed[1].problem_key[-1] == 0.5
    assert dominance_violations(typed) == [(typed[1], typed[0])]


def test_the_cli_refuses_an_impossible_step_length(capsys):
    from jaxgait_cli import main

    assert main(["optimize", "--step-length", "2", "--output", "/nonexistent/x"]) == 2
    assert "--step-length 2.0: must be <= 1.5" in capsys.readouterr().err


@pytest.mark.slow
def test_the_start_is_human_like_and_feasible_and_the_replay_is_scipys():
    v = 1.0
    start = pb.human_like_start(CK, v)
    post = pb.human_posture(CK, v)
    assert start.feasible and start.max_violation == 0.0
    np.testing.assert_allclose(start.p[15], post[3])  # the human step, exactly
    assert abs(start.p[2]) <= 0.1 and post[1] - 0.02 <= start.p[1] <= post[1] + 0.005
    act = jg.hydroid_actuators(False)
    rep = pb.replay(CK, act, v, start.p, "paper")
    cons = jg.constraint_set("paper")
    f = jax.jit(lambda p: jg.penalized(CK, act, p, v, 33, cons))
    ref = minimize(lambda x: float(f(x)), start.p, method="Nelder-Mead")  # scipy's defaults
    assert (rep.n_evals, rep.n_iter) == (ref.nfev, ref.nit) and rep.n_evals <= 200 * 16
    np.testing.assert_array_equal(rep.p, ref.x)  # the same decisions, bit for bit
    assert rep.criterion < rep.start_criterion


_AGAIN = """
import json, sys
import numpy as np
import jaxgait as jg
from jaxgait.study import published as pb
robot, act = jg.hydroid("ck"), jg.hydroid_actuators(False)
start = pb.human_like_start(robot, 1.0)
runs = [pb.replay(robot, act, 1.0, p, "paper").criterion
        for p in (start.p, pb.perturbed_start(start.p, 1))]
print(json.dumps({"p": [float(x) for x in start.p], "runs": runs}))
"""


@pytest.mark.slow
def test_the_committed_start_and_replays_come_back_bit_for_bit():
    """The committed results (docs/results/published) again in a new process with
    XLA's default flags, as `make published` runs (this test session compiles with the
    classic emitters, which round otherwise): the CK start at 1 m/s, its replay and the
    replay from perturbed start 1, bit for bit. A machine that rounds otherwise shows
    here: the replays reproduce from the same start and rounding only (docs/model.md §8b)."""
    drop = ("XLA_FLAGS", "JAXGAIT_CACHE", "JAX_COMPILATION_CACHE_DIR")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    out = subprocess.run([sys.executable, "-c", _AGAIN], env=env, capture_output=True,
                         text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    done = json.loads((RESULTS / "replays.json").read_text())
    msg = (
        "not the committed result: this machine rounds otherwise; the replays are "
        "reproducible from the same start and rounding only (docs/model.md §8b)"
    )
    np.testing.assert_array_equal(got["p"], done["start/ck/1"]["p"], err_msg=msg)
    assert got["runs"] == [done["ck/off/paper/1"]["criterion"],
                           done["ck/off/paper/1/start1"]["criterion"]], msg  # fmt: skip


@pytest.mark.slow
def test_a_prescribed_step_study_is_never_below_the_free_optimum(tmp_path):
    """A tiny study with the free step and one prescribed: the prescribed gait meets its
    length to STEP_TOL, costs no less than the free one, and the CLI prints it."""
    from jaxgait.study.run import run_study

    cfg = parse_config({"study": {"name": "t", "knees": ["ck"], "coulomb": [False],
                                  "constraints": ["paper"], "speeds": [1.0],
                                  "step_lengths": [0, 0.45], "starts": 8},
                        "search": {"max_evals": 600, "restart_evals": 400, "lineages": 3,
                                   "restart_rounds": 1, "cross_rounds": 1, "lanes": 32,
                                   "batch": 64}})  # fmt: skip
    recs = run_study(cfg, output=tmp_path, progress=False, report=False)["records"]
    free, fixed = sorted(recs, key=lambda r: r.prescribed_step)  # GaitRecords
    assert fixed.feasible and abs(fixed.step_length - 0.45) <= jg.STEP_TOL * (1 + 1e-6)
    assert fixed.criterion >= free.criterion * (1 - 1e-9)
    assert fixed.certified


def test_the_quadrature_choice_reproduces_the_criterion_on_lobatto_nodes():
    """`quadrature_criterion` on the Gauss-Lobatto nodes and weights is jg.evaluate's
    criterion; on equally spaced samples with the trapezoid rule it converges to the same
    integral as the samples grow (and differs at the study's 33)."""
    act = jg.hydroid_actuators(True)
    p = np.asarray(jg.initial_params(CK, 1.0, True, "paper"))
    ev = jg.evaluate(CK, act, p, 1.0, 33, "paper", traces=False)
    s, w = jg.lobatto_nodes(33)
    c = pb.quadrature_criterion(CK, act, p, 1.0, np.asarray(s), np.asarray(w))
    np.testing.assert_allclose(c, float(ev.criterion), rtol=1e-8)
    fine = pb.quadrature_criterion(CK, act, p, 1.0, *pb.trapezoid(4001))
    coarse = pb.quadrature_criterion(CK, act, p, 1.0, *pb.trapezoid(33))
    np.testing.assert_allclose(fine, c, rtol=1e-6)
    assert abs(coarse - c) > 10 * abs(fine - c)


def test_the_spread_replays_from_seeded_starts_and_reads_every_one():
    """A perturbed start scales each parameter by 1 + PERTURBATION z with z of its seed
    (a zero stays zero, seeds differ); `spread` reads the start's replay first, then each
    perturbed one that exists; the report's words give the largest over the smallest C
    of a series and the RK saving start by start."""
    from jaxgait.study.published_run import job_keys, replay_jobs
    from jaxgait.study.published_text import _spread_cell, _spread_words

    p = np.linspace(-1.0, 1.0, 16)
    p[7] = 0.0
    a, b = pb.perturbed_start(p, 1), pb.perturbed_start(p, 2)
    np.testing.assert_array_equal(a, pb.perturbed_start(p, 1))
    assert a[7] == 0.0 and not np.array_equal(a, b)
    rel = (a - p)[p != 0] / p[p != 0]
    assert 0 < np.max(np.abs(rel)) < 5 * pb.PERTURBATION
    z = np.random.default_rng(1).standard_normal(16)[p != 0]
    np.testing.assert_allclose(rel, pb.PERTURBATION * z, rtol=1e-9)

    n = pb.PERTURBED + 1
    replays = {}
    for i, (knee, c, s) in enumerate(pb.SERIES):
        key = pb.replay_key(knee, c, s, 1.0)
        C = 100.0 + np.arange(n) * (1 + i)  # CK series i: 100 .. 100 + 8 (1 + i)
        for k, x in enumerate(C):
            replays[key if k == 0 else f"{key}/start{k}"] = {
                "criterion": float(x),
                "feasible_on_samples": k % 2 == 0,
            }
    C = pb.spread(replays, "ck", False, "paper")
    np.testing.assert_array_equal(C, 100.0 + np.arange(n))
    del replays[pb.replay_key("ck", False, "paper", 1.0) + "/start3"]
    assert len(pb.spread(replays, "ck", False, "paper")) == n - 1
    cell = _spread_cell(replays, "ck", True, "paper")  # 100 + 3 k, k = 0..8, even k feasible
    assert cell == "112.0 [100.0, 124.0], 5 of 9 feasible on their samples"
    words = _spread_words(replays)
    # RK off: 129.1 J/m within [100, 140] and [100, 148]; no other series reaches its own
    assert "published C lies between the smallest and the largest in 2 of the 8" in words
    assert "1.08 to 1.64 times" in words  # 108 / 100 (CK off paper) .. 164 / 100 (RK on phys.)
    # Coulomb on only (off has a start missing): 1 - (100 + 7 k) / (100 + 3 k), k = 8 .. 0
    assert "ranges from -26 % to 0 %" in words
    jobs = {(k, v): job_keys(k, v, s) for k, v, s in replay_jobs()}
    assert len(jobs[("ck", 1.0)]) == 1 + 4 * n + 2 and len(jobs[("rk", 0.2)]) == 1 + 2
