"""The study's global search, piece by piece, on stand-ins for the solver (no compile):
the design of starts, lineage bookkeeping, restarts, cross-seeding, dominance."""

import dataclasses
import types

import numpy as np
import pytest

from jaxgait.study.records import GaitRecord, as_records
from jaxgait.study.run import Problem, dominance_violations
from jaxgait.study.search import (
    BOX_HALF,
    Lineages,
    cross_seed,
    design_starts,
    latin_hypercube,
    relative_gain,
    restart_rounds,
)


def test_latin_hypercube_has_one_point_per_stratum():
    rng = np.random.default_rng(0)
    u = latin_hypercube(rng, 20, 16)
    assert u.shape == (20, 16) and np.all(np.abs(u) <= 1)
    strata = np.floor((u + 1) / 2 * 20).astype(int)
    for d in range(16):
        assert sorted(strata[:, d]) == list(range(20))


def test_design_starts_begin_at_the_stored_start_and_stay_in_the_box():
    p0 = np.linspace(-1.0, 1.0, 16)
    p0[15] = 0.8
    x = design_starts(p0, 9, 0.5, np.random.default_rng(1))
    np.testing.assert_array_equal(x[0], p0)
    d = np.abs(x[1:, :15] - p0[:15])
    assert np.all(d <= 0.5 * BOX_HALF[:15] + 1e-12)
    assert np.all(np.abs(x[1:, 15] / p0[15] - 1) <= 0.5 * BOX_HALF[15] + 1e-12)
    # a different seed gives a different design, the same seed the same one
    y = design_starts(p0, 9, 0.5, np.random.default_rng(1))
    z = design_starts(p0, 9, 0.5, np.random.default_rng(2))
    np.testing.assert_array_equal(x, y)
    assert not np.allclose(x, z)


def test_relative_gain_cases():
    old = np.array([100.0, 100.0, np.inf, np.inf, 50.0])
    new = np.array([99.0, 100.0, 10.0, np.inf, 50.05])
    np.testing.assert_allclose(relative_gain(old, new), [0.01, 0.0, 1.0, 0.0, -0.001])


class FakeSolver:
    """minimize(): every search lowers its start's value by `step` x its distance to the
    bowl's floor; values(): the quadratic bowl f(x) = floor_i + |x|^2 per problem."""

    def __init__(self, problems, floors, step=0.5):
        self.problems = problems
        self.floors = np.asarray(floors, float)
        self.step = step
        self.cfg = types.SimpleNamespace(restart_rounds=20, restart_tol=1e-3, restart_evals=10,
                                         restart_scale=0.2,
                                         agree_tol=0.01)  # fmt: skip
        self.calls = []

    def values(self, idx, x):
        return self.floors[idx] + np.sum(x**2, axis=1)

    def minimize(self, tag, idx, x0, max_evals, scale=0.05):
        self.calls.append((tag, len(idx)))
        x = x0 * self.step
        return x, self.values(idx, x), np.full(len(idx), max_evals)


def _lineages(P, K, scale=1.0):
    x = np.arange(P * K * 16, dtype=float).reshape(P, K, 16) / (P * K * 16) * scale + 0.1
    return Lineages(x, np.sum(x**2, axis=2), np.ones((P, K), int), -np.ones((P, K), int))


def test_restart_rounds_run_each_lineage_until_it_stops_improving():
    problems = [Problem("ck", 0, 0, False, "paper", 1.0)] * 2
    solver = FakeSolver(problems, [0.0, 0.0], step=0.5)
    lin = _lineages(2, 3)
    f0 = lin.f.copy()
    last = restart_rounds(solver, lin, np.array([True, False]), "t")
    # problem 1 was not active: untouched; problem 0's lineages shrank x by 0.5 a round
    np.testing.assert_array_equal(lin.f[1], f0[1])
    assert np.all(lin.f[0] < f0[0] * 1e-3)
    assert last[1] == 0 and 0 <= last[0] < 1
    # f = |x|^2 falls by 4x a round: relative gain 0.75 >= tol until f hits 0 exactly
    assert len(solver.calls) == 20 and all(n == 3 for _, n in solver.calls)


def test_cross_seeding_replaces_the_worst_lineages_with_better_gaits():
    # problem 0's bowl floor is far above problem 1's: problem 1's gait (moved to
    # problem 0's speed, same speed here) is better for 0 only when its |x| is smaller
    problems = [Problem("ck", 0, 0, False, "paper", 1.0), Problem("ck", 0, 0, True, "paper", 1.0)]
    solver = FakeSolver(problems, [0.0, 0.0])
    lin = _lineages(2, 4)
    lin.x[1] *= 0.01  # problem 1 found much smaller |x|
    lin.f[1] = np.sum(lin.x[1] ** 2, axis=1)
    before = dataclasses.replace(lin, x=lin.x.copy(), f=lin.f.copy())
    improved, seeded = cross_seed(solver, lin, tol=1e-3)
    assert improved.tolist() == seeded.tolist() == [True, False]
    worst = np.argsort(before.f[0])[::-1][:1]
    assert lin.origin[0, worst[0]] == 2 and lin.source[0, worst[0]] == 1
    np.testing.assert_allclose(lin.best_f[0], before.best_f[1])
    np.testing.assert_array_equal(lin.f[1], before.f[1])  # nothing better for problem 1
    # a candidate equal to a lineage already there is not seeded twice
    again = dataclasses.replace(lin, x=lin.x.copy(), f=lin.f.copy())
    improved, seeded = cross_seed(solver, again, tol=1e-3, near=0.05)
    assert not improved.any() and not seeded.any()


def test_cross_seeding_near_the_best_adds_independent_starts():
    # problem 1's best is 2 % worse than problem 0's: with near = 5 % it still becomes a
    # lineage of problem 0 (replacing a worse one), without near it does not
    problems = [Problem("ck", 0, 0, False, "paper", 1.0), Problem("ck", 0, 0, True, "paper", 1.0)]
    solver = FakeSolver(problems, [0.0, 0.0])
    lin = _lineages(2, 4)
    lin.x[1] = lin.x[0, 0] * np.sqrt(1.02) + np.arange(16)[None] * 0  # |x|^2 2 % above
    lin.f[1] = np.sum(lin.x[1] ** 2, axis=1)
    base = dataclasses.replace(lin, x=lin.x.copy(), f=lin.f.copy())
    improved, seeded = cross_seed(solver, lin, tol=1e-3)
    assert not improved[0] and not seeded[0]
    improved, seeded = cross_seed(solver, base, tol=1e-3, near=0.05)
    assert not improved[0] and seeded[0]
    assert (base.origin[0] == 2).sum() == 1 and base.best_f[0] == lin.best_f[0]


def _rec(knee, coulomb, cs, v, c, feasible=True):
    return dict(knee=knee, r1=0.0, r2=0.0, coulomb=coulomb, constraints=cs, speed=v,
                criterion=c, feasible=feasible)  # fmt: skip


@pytest.mark.parametrize(
    "records, n",
    [
        ([_rec("ck", False, "paper", 1.0, 10), _rec("ck", True, "paper", 1.0, 12)], 0),
        ([_rec("ck", False, "paper", 1.0, 13), _rec("ck", True, "paper", 1.0, 12)], 1),
        ([_rec("ck", True, "paper", 1.0, 12), _rec("ck", True, "physical", 1.0, 11)], 1),
        ([_rec("ck", True, "paper", 1.0, 12, False), _rec("ck", True, "physical", 1.0, 11)], 1),
        ([_rec("ck", True, "paper", 1.0, 12), _rec("ck", True, "physical", 1.0, 1, False)], 0),
        ([_rec("ck", False, "paper", 1.0, 13), _rec("ck", True, "paper", 0.9, 12)], 0),
    ],
)
def test_dominance_violations_are_counted(records, n):
    assert len(dominance_violations(records)) == n
    typed = as_records(records)  # the pipeline's records: the same pairs, as GaitRecords
    assert [(typed.index(a), typed.index(b)) for a, b in dominance_violations(typed)] == [
        (records.index(a), records.index(b)) for a, b in dominance_violations(records)
    ]


def test_the_final_check_and_the_exact_stage_make_records_in_gaits_json_order():
    """The final check's record is a GaitRecord whose dict has the committed records'
    keys in their order (the search's evidence; `extra`: prescribed_step, cross_pending,
    lineages, stage_best), and so has the exact stage's record made from it (`_apply`:
    a new record with exact, active, the certificate and the agreement)."""
    import json
    from pathlib import Path

    from jaxgait.study.exact import _apply
    from jaxgait.study.problems import FIELDS
    from jaxgait.study.run import _record

    pr = Problem("ck", 0.0, 0.0, True, "physical", 1.0)
    outcome = types.SimpleNamespace(
        last_gain=np.array([1e-4]), n_evals=np.array([120]), pending=np.array([False]),
        stage_best={"multistart": np.array([31.0]), "restarts": np.array([30.0])},
    )  # fmt: skip
    pick = {k: np.float64(30.0) for k in FIELDS} | {"feasible": np.True_}
    cfg = types.SimpleNamespace(agree_tol=0.01, restart_tol=1e-3)
    crit = np.array([30.0, 30.1, 30.2, np.inf])
    rec = _record(pr, np.arange(16.0), pick, "multistart", crit, 0, outcome,
                  np.zeros((1, 5, 16)), cfg)  # fmt: skip
    assert isinstance(rec, GaitRecord) and rec.converged and rec.n_agree == 3
    assert rec.p == tuple(range(16)) and rec.spread.n_feasible == 3
    assert GaitRecord.from_dict(rec.to_dict()) == rec
    path = Path(__file__).resolve().parents[1] / "docs/results/friction_study/gaits.json"
    written = {"seed", "jaxgait_version", "electrical"}  # (by write_results; electrical stage)
    committed = [k for k in json.loads(path.read_text())["records"][0] if k not in written]
    committed.insert(committed.index("cross_pending"), "prescribed_step")  # (newer than it)
    exact_keys = {"exact", "active", "kkt_residual", "sensitivities", "certified", "n_exact"}
    d = rec.to_dict()
    assert list(d) == [k for k in committed if k not in exact_keys]
    full = {"p": [1.0] * 16, "criterion": 29.0, "feasible": True, "kkt_residual": 1e-12,
            "active": [{"name": "knee", "t": 0.5, "multiplier": 1.0}],
            "sensitivities": {"mass": [1.0] * 7}}  # fmt: skip
    ex = _apply(rec, full, np.array([29.0, 29.1, 29.2]), cfg)
    assert ex.source == "exact" and ex.certified and ex.converged and ex.p == (1.0,) * 16
    assert ex.extra["exact"] == {"search_criterion": 30.0, "solves": [29.0, 29.1, 29.2],
                                 "improved": True}  # fmt: skip
    assert list(ex.to_dict()) == committed
    assert rec.to_dict() == d  # the final check's record is left as it was


def test_the_global_search_runs_multistart_restarts_and_cross_seeding_only():
    """The stages are the multistart, the restarts and the cross-seeding (no CMA-ES stage:
    it was removed): the multistart searches exactly the given starts, start 0 is the
    stored one (origin "table"), and stage_best reports the three stages."""
    from jaxgait.study.search import ORIGINS, global_search

    problems = [Problem("ck", 0, 0, False, "paper", 1.0)] * 2
    solver = FakeSolver(problems, [0.0, 0.0], step=0.9)
    solver.cfg = types.SimpleNamespace(**vars(solver.cfg), lineages=2, max_evals=10,
                                       cross_rounds=0, seed=3)  # fmt: skip
    solver.n_evals = np.zeros(2, np.int64)
    starts = np.ones((2, 3, 16)) * np.array([1.0, 2.0, 3.0])[None, :, None]
    out = global_search(solver, starts)
    assert solver.calls[0] == ("multistart", 2 * 3)
    best = np.argmin(out.lineages.f, axis=1)
    assert [ORIGINS[o] for o in out.lineages.origin[[0, 1], best]] == ["table", "table"]
    assert list(out.stage_best) == ["multistart", "restarts", "cross"]
    assert "cmaes" not in ORIGINS
