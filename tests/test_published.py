"""`make published`'s parts: the prescribed step length through the study's configuration
and the command line, the human-like start, the replay of the study's procedure (scipy's
own Nelder-Mead, decision for decision), and a prescribed-step study against the free
one."""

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
