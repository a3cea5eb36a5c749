"""The study layer: config validation, the CLI, and a run killed mid-way that resumes."""

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from jaxgait.cli import main
from jaxgait.study.config import load_config, parse_config
from jaxgait.study.errors import ConfigError
from jaxgait.study.run import build_problems

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parents[1]

# refine = false: the exact stage (on by default) is left to tests/test_exact.py and to
# tests/test_install.py's study; this run checks the search's checkpoint and resume
TINY = (ROOT / "sweeps" / "tiny.toml").read_text()  # 4 problems x 3 starts


def test_default_config_has_the_104_problems():
    cfg = load_config(ROOT / "sweeps" / "friction_study.toml")
    problems = build_problems(cfg)
    assert len(problems) == 104
    assert {p.knee for p in problems} == {"ck", "rk"}
    assert {p.constraints for p in problems} == {"paper", "physical"}
    assert sorted({p.speed for p in problems}) == pytest.approx([0.2 + 0.1 * i for i in range(13)])
    rk = [p for p in problems if p.knee == "rk"]
    assert all(p.r1 == 0.05 and p.r2 == 0.05 for p in rk)
    load_config(ROOT / "sweeps" / "quick.toml")
    load_config(ROOT / "sweeps" / "radius_study.toml")


@pytest.mark.parametrize(
    "doc, key",
    [
        ({"study": {"speedz": [1.0]}}, "study.speedz"),
        ({"studdy": {}}, "studdy"),
        ({"study": {"speeds": [-1.0]}}, "study.speeds"),
        ({"study": {"speeds": {"start": 0.2, "stop": 1.4}}}, "study.speeds"),
        ({"study": {"knees": ["xk"]}}, "study.knees"),
        ({"study": {"coulomb": ["on"]}}, "study.coulomb"),
        ({"study": {"constraints": ["strict"]}}, "study.constraints"),
        ({"study": {"starts": 0}}, "study.starts"),
        ({"study": {"seed": -1}}, "study.seed"),
        ({"study": {"r1": 0.5}}, "study.r1"),
        ({"study": {"r1": float("nan")}}, "study.r1"),
        ({"search": {"n_samples": 32}}, "search.n_samples"),
        ({"search": {"max_evals": 1.5}}, "search.max_evals"),
        ({"search": {"xatol": -1.0}}, "search.xatol"),
        ({"search": {"refine": "yes"}}, "search.refine"),
        ({"search": {"electrical": 1}}, "search.electrical"),
        ({"search": {"exact_workers": -1}}, "search.exact_workers"),
        ({"search": {"exact_workers": 1.5}}, "search.exact_workers"),
        # the electrical criterion is solved by the exact stage, which refine = false drops
        (
            {"study": {"speeds": [1.0]}, "search": {"refine": False, "electrical": True}},
            "search.electrical",
        ),
    ],
)
def test_bad_config_names_key_and_value(doc, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        parse_config(doc)


def test_every_key_is_validated():
    """Each key of each section refuses a value of no valid type (a table) with its name,
    and keeps the value a valid file gives it (the default configuration's)."""
    from jaxgait.study.config import _SECTIONS

    default = tomllib.loads((ROOT / "sweeps" / "friction_study.toml").read_text())
    for section, keys in _SECTIONS.items():
        for key in keys:
            with pytest.raises(ConfigError, match=rf"^{section}\.{key} = "):
                parse_config({section: {key: {"a": 1}}})
    cfg = parse_config(default)
    for section, table in default.items():
        for key, value in table.items():
            want = tuple(value) if isinstance(value, list) else value
            if key != "speeds":  # (a range table, expanded)
                assert getattr(cfg, key) == want, key


def test_cli_bad_config_exits_2_before_any_work(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[study]\nspeeds = [0.5, "fast"]\n')
    assert main(["study", str(bad), "--output", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "study.speeds" in err and "fast" in err
    assert not (tmp_path / "out").exists()
    assert main(["study", str(tmp_path / "missing.toml")]) == 2
    assert main(["show", str(tmp_path / "nothing")]) == 2


def _run(config, out, env, kill_after=None):
    cmd = [sys.executable, "-m", "jaxgait.cli", "study", str(config), "--output", str(out)]
    log = out.parent / f"{out.name}.log"
    with open(log, "ab") as fh:
        proc = subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)
    if kill_after is None:
        proc.wait(timeout=600)
        assert proc.returncode == 0, log.read_text()[-3000:]
        return None
    # wait for the first chunks' checkpoint, then kill the process without warning
    ckpt = out / "checkpoint.npz"
    t0 = time.time()
    while time.time() - t0 < 600:
        if ckpt.exists() and ckpt.stat().st_mtime > t0 and kill_after(ckpt):
            break
        if proc.poll() is not None:
            pytest.fail("the run finished before it could be killed")
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return proc.returncode


def _records(out):
    data = json.loads((out / "gaits.json").read_text())
    return data["records"]


def test_killed_run_resumes_to_the_same_results(tmp_path):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    # the session's compilation cache (tests/conftest.py): the CLI test's `optimize` and
    # tests/test_install.py's study run the same compiled programs (same n_samples, batch
    # and lanes), after this test in the same worker (the "study-pipeline" group)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    full = tmp_path / "full"
    _run(config, full, env)
    killed = tmp_path / "killed"

    def mid_way(ckpt):
        import numpy as np

        with np.load(ckpt) as z:
            meta = json.loads(str(z["__meta__"]))
        return meta.get("calls", 0) >= 2

    rc = _run(config, killed, env, kill_after=mid_way)
    assert rc == -signal.SIGKILL
    assert not (killed / "gaits.json").exists()
    _run(config, killed, env)  # resumes from the checkpoint
    a, b = _records(full), _records(killed)
    assert len(a) == len(b) == 4
    for ra, rb in zip(a, b, strict=True):
        for k in (
            "knee",
            "speed",
            "p",
            "criterion",
            "feasible",
            "source",
            "n_evals",
            "n_agree",
            "converged",
            "lineages",
        ):
            assert ra[k] == rb[k], k
    assert all(r["feasible"] for r in a)
    # properties of any optima: dominance by construction, feasible on a grid the
    # search never saw, evidence consistent with itself
    import numpy as np

    import jaxgait as jg
    from jaxgait.study.run import dominance_violations

    assert dominance_violations(a, rel=1e-9) == []
    for r in a:
        ok, viol = jg.check_feasible(jg.hydroid("ck"), jg.hydroid_actuators(r["coulomb"]),
                                     np.asarray(r["p"]), r["speed"], r["constraints"])  # fmt: skip
        assert bool(ok) and float(viol) == 0.0 and r["max_violation"] == 0.0
        assert r["n_agree"] <= r["n_lineages"] <= r["n_starts"] == 3
        assert not r["converged"] or r["n_agree"] >= 3
    # no temporary files are left behind (the resumed run removes the killed one's)
    assert not [p for p in killed.iterdir() if ".tmp" in p.name]


def test_speed_transfer_keeps_the_step_length():
    import numpy as np

    from jaxgait.study.search import move_to_speed

    xs = np.tile(np.arange(16.0) + 1.0, (3, 1))
    v_from, v_to = np.array([0.5, 1.0, 1.4]), np.array([1.0, 1.0, 0.2])
    moved = move_to_speed(xs, v_from, v_to)
    np.testing.assert_allclose(moved[:, 15] * v_to, xs[:, 15] * v_from)
    np.testing.assert_array_equal(moved[:, :15], xs[:, :15])


def _gait_record(**fields):
    """A GaitRecord of one problem (CK, Coulomb off, "paper", 1 m/s) with `fields`."""
    from jaxgait.study.records import GaitRecord

    base = dict(knee="ck", r1=0.0, r2=0.0, coulomb=False, constraints="paper", speed=1.0,
                criterion=30.0, feasible=True)  # fmt: skip
    if "p" in fields:
        fields["p"] = tuple(fields["p"])
    return GaitRecord(**{**base, **fields})


def test_an_exact_solve_that_ties_the_search_certifies_its_gait():
    """When the search already stands on the exact optimum (its start is a stored
    optimum), the exact solve ends at the same value: the record takes the solve's
    certified point, and converges when three solves agree; a worse solve is not taken."""
    from types import SimpleNamespace

    from jaxgait.study.exact import TIE, _apply

    cfg = SimpleNamespace(agree_tol=0.01)
    full = {"p": [1.0] * 16, "criterion": 34.47, "feasible": True, "kkt_residual": 1e-12,
            "active": [], "sensitivities": None}  # fmt: skip
    # (1e-7 below: two certified points of one optimum measured up to that far apart,
    # from the stored optima; a search's value 1 % below is another basin)
    cases = ((34.47, True), (34.47 * (1 - 1e-7), True), (34.47 * (1 - TIE / 2), True),
             (34.47 * (1 - 2 * TIE), False), (34.0, False))  # fmt: skip
    for c_search, taken in cases:
        before = _gait_record(criterion=c_search, p=[0.0] * 16, source="start")
        rec = _apply(before, full, np.array([34.47, 34.48, 34.5]), cfg)
        assert rec.certified is taken and rec.converged is taken, c_search
        assert (rec.source == "exact") is taken and (rec.p == tuple(full["p"])) is taken
        assert rec.extra["exact"]["improved"] is False
        # a new record: the one given is left as it was
        assert before.source == "start" and before.certified is None and not before.extra


def test_the_search_gait_is_solved_too_when_the_best_quick_basin_ends_above_it():
    """The best quick solve ends (once every dip is checked) above the search's value:
    the search's own gait is solved to the end and taken (memo key i/own)."""
    from types import SimpleNamespace

    from jaxgait.study.exact import _best_of_starts

    def solve(key, i, p0, quick, sens=False, electrical=False):
        calls.append(key)
        if quick:
            return {"p": [0.5] * 16, "solve_criterion": 34.46, "solve_feasible": True}
        c = {"0/full": 34.50, "0/own": 34.47}[key]
        return {"p": list(p0), "criterion": c, "feasible": True, "kkt_residual": 1e-12}

    calls = []
    stage = SimpleNamespace(solve=solve)
    rec = _gait_record(p=[1.0] * 16, criterion=34.47)
    lineages = SimpleNamespace(x=np.ones((1, 2, 16)) * [[[2.0], [3.0]]], f=np.array([[35, 36]]))
    cfg = SimpleNamespace(refine_starts=3, agree_tol=0.01)
    full, vals = _best_of_starts(stage, 0, rec, lineages, cfg, "")
    assert calls[-2:] == ["0/full", "0/own"] and full["criterion"] == 34.47
    assert full["p"] == list(rec.p) and vals.tolist() == [34.46] * 3


def test_more_lineages_are_solved_while_fewer_than_three_agree():
    """Quick solves go on past `refine_starts` through the further lineages' ends while
    fewer than 3 agree within agree_tol, and stop as soon as 3 do (or the ends run out);
    a problem whose first 3 agree gets no more."""
    from types import SimpleNamespace

    from jaxgait.study.exact import _best_of_starts

    def run(quick_c):
        calls = []

        def solve(key, i, p0, quick, sens=False, electrical=False):
            calls.append(key)
            if quick:
                c = quick_c[int(key.split("/q")[1])]
                return {"p": list(p0), "solve_criterion": c, "solve_feasible": c < np.inf}
            return {"p": list(p0), "criterion": 30.0, "feasible": True, "kkt_residual": 1e-12}

        rec = _gait_record(p=[1.0] * 16, criterion=30.0)
        x = np.arange(2.0, 8.0)[None, :, None] * np.ones((1, 6, 16))  # 6 distinct ends
        lineages = SimpleNamespace(x=x, f=np.arange(31.0, 37.0)[None])
        cfg = SimpleNamespace(refine_starts=3, agree_tol=0.01)
        full, vals = _best_of_starts(SimpleNamespace(solve=solve), 0, rec, lineages, cfg, "")
        return [k for k in calls if "/q" in k], vals

    keys, vals = run([30.0, 30.1, 40.0, np.inf, 30.2, 30.0, 30.0])
    assert keys == ["0/q0", "0/q1", "0/q2", "0/q3", "0/q4"]
    assert vals.tolist() == [30.0, 30.1, 40.0, np.inf, 30.2]
    keys, _ = run([30.0, 30.1, 30.2, 30.0, 30.0, 30.0, 30.0])
    assert keys == ["0/q0", "0/q1", "0/q2"]
    keys, vals = run([30.0, 40.0, 41.0, 42.0, 43.0, 44.0, 45.0])  # all 7 starts tried
    assert len(keys) == 7 and vals.size == 7


def test_the_exact_stage_on_workers_keeps_what_the_serial_stage_keeps(monkeypatch):
    """The problems solved on workers, finishing in any order (here: last first), leave
    the memo, the full solves and the quick criteria the serial stage leaves, with a
    stale memo entry continued from its end point in both, and the checkpoint saved
    after each problem."""
    from types import SimpleNamespace

    import jaxgait.study.exact as ex

    def solve_one(pr, p0, quick, sens, electrical, n_samples, maxiter):
        c = pr.speed * 10 + 1e-3 * float(np.sum(p0)) + (0.0 if quick else -0.01)
        out = {"p": list(p0 + 0.1), "criterion": c, "feasible": True, "kkt_residual": 1e-12,
               "solve_criterion": c, "solve_feasible": True, "active": [],
               "sensitivities": None, "solver_version": ex.SOLVER_VERSION}  # fmt: skip
        return out

    class Ckpt:
        def __init__(self, memo):
            self.meta, self.saves = {"exact": memo}, 0

        def save(self):
            self.saves += 1

    class LastFirst:  # a pool that runs here, the last job first
        n = 2

        def run(self, fn, *args):
            return fn(*args)

        def map_unordered(self, fn, jobs, first=()):
            warm.extend(args[-1] for _, args in first)  # (the precompile parts)
            for k in reversed(range(len(jobs))):
                yield k, fn(*jobs[k])

    monkeypatch.setattr(ex, "solve_one", solve_one)
    problems = [SimpleNamespace(speed=v) for v in (0.5, 1.0, 1.4)]
    cfg = SimpleNamespace(refine_starts=3, agree_tol=0.01, n_samples=5, refine_maxiter=3)
    x = np.arange(1.0, 5.0)[None, :, None] * np.ones((3, 4, 16))
    lineages = SimpleNamespace(x=x, f=np.arange(1.0, 13.0).reshape(3, 4))
    records = [_gait_record(p=[0.0] * 16, criterion=100.0, speed=pr.speed) for pr in problems]
    stale = {"1/full": {"p": [7.0] * 16, "criterion": 1.0, "feasible": False,
                        "kkt_residual": 1.0, "solver_version": 1}}  # fmt: skip
    outs, warm = [], []
    for pool in (None, LastFirst()):
        ckpt = Ckpt(json.loads(json.dumps(stale)))
        stage = ex.ExactStage(problems, cfg, ckpt, pool=pool, memo=ckpt.meta["exact"])
        got = {i: (full, vals.tolist()) for i, full, vals in
               ex._each_problem(stage, records, lineages, cfg, "", True, False, print)}  # fmt: skip
        outs.append((stage.memo, got, ckpt.saves))
    (memo1, got1, saves1), (memo2, got2, saves2) = outs
    assert memo2 == memo1 and got2 == got1
    assert memo1["1/full"]["p"][0] == 7.1  # the stale entry continued from its end point
    assert len(memo1) == 3 * 4 and saves1 == 12 and saves2 == 3  # each solve / each problem
    assert warm == ["solve", "check"]  # each worker compiles its half first
    stage = ex.ExactStage(problems, cfg, Ckpt(memo2), pool=LastFirst(), memo=memo2)
    assert len(list(ex._each_problem(stage, records, lineages, cfg, "", True, False, print))) == 3
    assert warm == ["solve", "check"] and stage.memo == memo1  # all memoised: no compile


def test_worker_processes_are_pinned_single_threaded_and_their_death_is_a_study_error(
    tmp_path,
):
    """Each exact-stage worker runs on a core of its own with XLA on one thread; the
    parent's XLA_FLAGS are restored after; a worker that dies ends the stage with a
    StudyError that says what to do, not a hang or a traceback from the pool."""
    from helpers import worker_probe

    from jaxgait.study._workers import ONE_THREAD, Workers, usable_cores
    from jaxgait.study.errors import StudyError

    before = os.environ.get("XLA_FLAGS")
    n = 2 if len(usable_cores()) >= 2 else 1
    with Workers(n) as pool:
        # each probe waits for the others: n probes on n workers (a worker that starts
        # slowly on a busy machine would otherwise leave both probes to the first one)
        got = dict(pool.map_unordered(worker_probe, [(0.0, False, str(tmp_path), n)] * n))
        assert pool.run(worker_probe)["flags"].endswith(ONE_THREAD)
    assert sorted(got) == list(range(n))
    assert len({g["pid"] for g in got.values()}) == n
    assert sorted(c for g in got.values() for c in g["cores"]) == usable_cores()[:n]
    assert os.environ.get("XLA_FLAGS") == before
    with pytest.raises(StudyError, match="exact_workers = 1"), Workers(1) as pool:
        pool.run(worker_probe, 0.0, True)


def test_an_uncertified_full_solve_is_solved_again_from_its_end_point():
    """A full solve that ends feasible with a KKT residual above the certificate's is
    solved once more from its own end point (memo key i/again), and that solve is kept
    when it ends at the same value with a smaller residual or lower; never otherwise."""
    from types import SimpleNamespace

    from jaxgait.study.exact import CERTIFIED_KKT, TIE, _best_of_starts

    def run(full_kkt, again):
        calls = []

        def solve(key, i, p0, quick, sens=False, electrical=False):
            calls.append((key, list(p0)))
            if quick:
                return {"p": [2.0] * 16, "solve_criterion": 30.0, "solve_feasible": True}
            if key.endswith("/full"):
                return {"p": [3.0] * 16, "criterion": 30.0, "feasible": True,
                        "kkt_residual": full_kkt}  # fmt: skip
            return {"p": [4.0] * 16, **again}

        rec = _gait_record(p=[1.0] * 16, criterion=31.0)
        lineages = SimpleNamespace(x=np.arange(5.0, 7.0)[None, :, None] * np.ones((1, 2, 16)),
                                   f=np.array([[32.0, 33.0]]))  # fmt: skip
        cfg = SimpleNamespace(refine_starts=3, agree_tol=0.01)
        full, _ = _best_of_starts(SimpleNamespace(solve=solve), 0, rec, lineages, cfg, "")
        return [k for k, _ in calls], dict(calls), full["p"][0]

    cert = {"criterion": 30.0 * (1 + TIE / 2), "feasible": True, "kkt_residual": 1e-9}
    keys, starts, p = run(1e-4, cert)
    assert keys[-1] == "0/again" and starts["0/again"] == [3.0] * 16 and p == 4.0
    keys, _, p = run(1e-4, {**cert, "kkt_residual": 2e-4})  # a larger residual: kept out
    assert keys[-1] == "0/again" and p == 3.0
    _, _, p = run(1e-4, {**cert, "criterion": 30.0 * (1 + 2 * TIE)})  # higher: kept out
    assert p == 3.0
    _, _, p = run(1e-4, {**cert, "feasible": False, "criterion": 29.0})
    assert p == 3.0
    _, _, p = run(1e-4, {**cert, "criterion": 29.0, "kkt_residual": 1e-3})  # lower: taken
    assert p == 4.0
    keys, _, p = run(CERTIFIED_KKT / 2, cert)  # certified: no second solve
    assert "0/again" not in keys and p == 3.0


def test_the_exact_stage_repairs_and_refreshes_once(monkeypatch):
    """exact_stage: every problem solved, then the records refreshed and the dominance
    repaired once each (a repair that changes nothing: no second refresh)."""
    from types import SimpleNamespace

    import jaxgait.study.exact as ex

    calls = []
    monkeypatch.setattr(ex, "_best_of_starts", lambda stage, i, *a: (
        calls.append(f"solve {i}") or ({"p": [1.0] * 16, "criterion": 1.0, "feasible": True,
                                        "kkt_residual": 1e-12, "active": [],
                                        "sensitivities": None}, np.ones(3))))  # fmt: skip
    monkeypatch.setattr(ex, "_refresh", lambda pr, recs, cfg: calls.append("refresh") or recs)
    monkeypatch.setattr(ex, "_repair_dominance",
                        lambda pr, recs, *a: calls.append("repair") or (recs, False))  # fmt: skip
    problems = [SimpleNamespace(knee="ck", coulomb=False, constraints="paper", speed=v)
                for v in (0.5, 1.0)]  # fmt: skip
    cfg = SimpleNamespace(refine_starts=3, refine_maxiter=3, n_samples=5, agree_tol=0.01,
                          electrical=False, exact_workers=1)  # fmt: skip
    records = [_gait_record(p=[0.0] * 16, criterion=2.0, speed=pr.speed) for pr in problems]
    ckpt = SimpleNamespace(meta={}, save=lambda: None)
    out = ex.exact_stage(problems, records, None, cfg, ckpt, say=lambda *a: None)
    assert calls == ["solve 0", "solve 1", "refresh", "repair"]
    assert all(r.converged and r.source == "exact" for r in out)
    assert all(r.source is None and r.converged is None for r in records)  # left as they were


def test_full_solves_judged_before_the_refined_check_are_continued():
    """A memoised full solve from before the refined feasibility check (solver version
    < REFINED_CHECK) is continued from its end point even when it ended certified; one of
    this version is kept, certified or not."""
    import jaxgait.study.exact as ex

    entry = {"feasible": True, "kkt_residual": 1e-12}
    assert ex._stale({**entry, "solver_version": ex.REFINED_CHECK - 1})
    assert not ex._stale({**entry, "solver_version": ex.SOLVER_VERSION})
    assert not ex._stale({**entry, "kkt_residual": 1.0, "solver_version": ex.SOLVER_VERSION})
    assert ex._stale({"feasible": False, "kkt_residual": 1.0, "polished": True})
