"""The traced programs kept on disk (jaxgait/_runtime/trace_cache.py): the numbers of jax's own
jit, read back by a later process without tracing, a new file for every change of
signature, and a bypass wherever a signature cannot name the program."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgait as jg
from jaxgait._runtime import trace_cache as tc

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parents[1]
TRACED = []  # one entry per trace of `_scaled`


def _scaled(x, n, *, power):
    TRACED.append(1)
    return {"y": x * n, "total": jnp.sum(x**power)}


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setattr(tc, "_folder", lambda: tmp_path / "traces")
    return tmp_path / "traces"


def _fresh(**kw):  # the same function as a new process would see it: nothing in memory
    return tc.trace_cached(_scaled, name="scaled", static_argnames=("power",), **kw)


def test_read_back_without_tracing_and_the_same_numbers(folder):
    x = jnp.linspace(0.1, 2.0, 5)
    want = jax.jit(_scaled, static_argnames=("power",))(x, 3.0, power=3)
    TRACED.clear()
    got = _fresh()(x, 3.0, power=3)
    assert len(TRACED) == 1 and len(list(folder.iterdir())) == 1
    again = _fresh()(x, 3.0, power=3)  # reads the file
    assert len(TRACED) == 1
    for out in (got, again):
        assert jax.tree.structure(out) == jax.tree.structure(want)
        for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(want), strict=True):
            assert a.dtype == b.dtype and a.weak_type == b.weak_type
            np.testing.assert_array_equal(a, b)
    # the scalar is an argument (jax.jit's rule), not part of the signature
    f = _fresh()
    f(x, 3.0, power=3)
    size = f._cache_size()
    np.testing.assert_array_equal(f(x, 5.0, power=3)["y"], 5.0 * x)
    assert len(TRACED) == 1 and f._cache_size() == size


def test_every_change_of_signature_is_a_new_file(folder):
    f = _fresh()
    x = jnp.ones(4)
    f(x, 2.0, power=2)
    for args, kw in [((x, 2.0), {"power": 3}),                       # a static value
                     ((jnp.ones(5), 2.0), {"power": 2}),             # a shape
                     ((x.astype(jnp.float32), 2.0), {"power": 2}),   # a dtype
                     ((x, jnp.float64(2.0)), {"power": 2}),          # a strong type
                     ((np.ones(4), 2.0), {"power": 2})]:  # fmt: skip  # NumPy: the same as x
        f(*args, **kw)
    assert len(list(folder.iterdir())) == 5


def test_one_object_gives_each_signature_its_own_program(folder):
    """Calls after the first look their program up by a quick key (`_quick_key`): in one
    object, alternating signatures and values, every result is jax.jit's and each
    signature is traced once; a static scalar (filter mode) is part of the key by value."""
    f, plain = _fresh(), jax.jit(_scaled, static_argnames=("power",))
    x = jnp.linspace(0.5, 1.5, 4)
    calls = [((x, 2.0), 2), ((x, 3.0), 2), ((x, 2.0), 3), ((jnp.ones(3), 2.0), 2),
             ((x.astype(jnp.float32), 2.0), 2), ((np.asarray(x), 4.0), 2), ((x, 5), 2)]  # fmt: skip
    wants = [plain(*args, power=power) for args, power in calls]
    TRACED.clear()
    for _ in range(2):
        for (args, power), want in zip(calls, wants, strict=True):
            got = f(*args, power=power)
            for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
                assert a.dtype == b.dtype and a.shape == b.shape
                np.testing.assert_array_equal(a, b)
    assert len(TRACED) == len(list(folder.iterdir())) == 5  # 2.0/3.0/4.0: one signature
    g = tc.trace_cached(lambda x, n: x * n, name="times", filter=True)
    for n in (2, 3, 2, 3.0):
        np.testing.assert_array_equal(g(x, n), x * n)


def test_bypass_where_no_signature_names_the_program(folder, monkeypatch):
    x = jnp.arange(3.0)
    f = _fresh()
    # traced arguments: inlined into the caller's program as jax.jit would be
    assert float(jax.jit(lambda x: f(x, 2.0, power=1)["total"])(x)) == 3.0
    assert float(jax.grad(lambda x: f(x, 2.0, power=2)["total"])(x)[2]) == 4.0
    assert not folder.exists()
    # a static value whose repr does not identify it (a function of the user's)
    g = tc.trace_cached(lambda x, h: h(x), name="apply", filter=True)
    assert float(g(x, lambda y: jnp.sum(y) + 1)) == 4.0 and not folder.exists()
    # turned off, or under jax.disable_jit
    monkeypatch.undo()
    monkeypatch.setenv("JAXGAIT_TRACE_CACHE", "0")
    assert tc._folder() is None
    monkeypatch.delenv("JAXGAIT_TRACE_CACHE")
    assert tc._folder() is not None  # the test session's compilation cache is on
    with jax.disable_jit():
        assert tc._folder() is None


def test_a_torn_file_is_written_again(folder):
    x = jnp.arange(4.0)
    _fresh()(x, 1.0, power=2)
    (path,) = folder.iterdir()
    path.write_bytes(b"not a trace")
    assert float(_fresh()(x, 1.0, power=2)["total"]) == 14.0
    assert path.read_bytes() != b"not a trace"
    TRACED.clear()
    assert float(_fresh()(x, 1.0, power=2)["total"]) == 14.0 and not TRACED


def test_an_edit_of_jaxgait_is_a_new_signature(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    before = tc.source_digest(tmp_path)
    (tmp_path / "a.py").write_text("x = 2\n")
    assert tc.source_digest(tmp_path) != before
    (tmp_path / "b.py").write_text("")  # a new file too
    assert tc.source_digest(tmp_path) not in (before, tc.source_digest(tmp_path / "none"))


def test_the_signature_covers_every_module_of_the_package():
    """The digest is over the package root, so an edit of the model or the gait (outside
    jaxgait/_runtime, where the cache lives) makes every traced program new."""
    root = tc.PACKAGE_ROOT
    assert (root / "__init__.py").is_file() and (root / "_model" / "robot.py").is_file()
    files = {p.relative_to(root).as_posix() for p in root.rglob("*.py")}
    assert {"_model/friction.py", "_gait/terms.py", "_solvers/exact.py", "study/run.py"} <= files


def test_penalized_equals_the_plain_jit():
    """jaxgait's own program, exported and called, against jax's jit of the same function:
    bit for bit."""
    from jaxgait._gait import search_objective as _objective

    robot, act = jg.hydroid("rk"), jg.hydroid_actuators(coulomb=True)
    p = jg.initial_params(robot, 0.7)
    cons = jg.constraint_set("physical")
    got = jg.penalized(robot, act, p, 0.7)
    options = {"n_samples": jg.DEFAULT_SAMPLES, "joule_on_motor": False, "electrical": False}
    plain = _objective._penalized_one._jitted(robot, act, cons, p, 0.7, **options)
    assert np.asarray(got).tobytes() == np.asarray(plain).tobytes()


SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax, jax.numpy as jnp
    import jaxgait as jg
    jg.enable_compilation_cache(sys.argv[1])
    traced = []
    def on(event, seconds, **kw):
        if event.endswith("jaxpr_trace_duration"):
            traced.append(kw.get("fun_name"))
    jax.monitoring.register_event_duration_secs_listener(on)
    robot, act = jg.hydroid("ck"), jg.hydroid_actuators(coulomb=False)
    p = jg.initial_params(robot, 0.9)
    c = float(jg.penalized(robot, act, p, 0.9, n_samples=5))
    args = (jg.stack([robot] * 2), jg.stack([act] * 2),
            jg.stack([jg.constraint_set("paper")] * 2), jnp.full(2, 0.9))
    res = jg.nelder_mead(jg.objective(5), jnp.stack([p, p * 1.02]), *args, max_evals=40, lanes=2)
    print(json.dumps({"c": c.hex(), "f": [float(v).hex() for v in res.f],
                      "n": [int(v) for v in res.n_evals], "traced": traced}))
    """
)


def test_a_later_process_reads_the_programs_back(tmp_path):
    """Two processes on a fresh cache: the first traces and writes the programs of
    `jg.penalized` and of a Nelder-Mead search on `jg.objective`, the second reads them
    back, traces neither and gets the same bits."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    outs = []
    for _ in range(2):
        run = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "cache")], env=env,
                             capture_output=True, text=True, timeout=600)  # fmt: skip
        assert run.returncode == 0, run.stderr[-3000:]
        outs.append(json.loads(run.stdout.splitlines()[-1]))
    first, second = outs
    assert {"flat"} <= set(first["traced"])  # the exported functions were traced ...
    assert "flat" not in second["traced"] and "_solve" not in second["traced"]  # ... once
    assert "_penalized" not in second["traced"]
    for k in ("c", "f", "n"):
        assert first[k] == second[k], k
    names = sorted(p.name.split("-")[0] for p in (tmp_path / "cache" / "traces").iterdir())
    assert names == ["nelder_mead", "penalized"]


def test_objective_batched_equals_single_gaits():
    """`jg.objective(n).batched` (the study's values) is the objective gait by gait, with
    robots, friction settings, constraint sets and speeds varying in the batch."""
    f = jg.objective(5)
    knees, coulomb, sets, speeds = ("ck", "rk"), (False, True), ("paper", "physical"), (0.6, 1.1)
    robots = [jg.hydroid(k) for k in knees]
    acts = [jg.hydroid_actuators(coulomb=c) for c in coulomb]
    cons = [jg.constraint_set(s, margin=0.05) for s in sets]
    ps = [jg.initial_params(r, v) for r, v in zip(robots, speeds, strict=True)]
    batch = f.batched(jnp.stack(ps), jg.stack(robots), jg.stack(acts), jg.stack(cons),
                      jnp.asarray(speeds))  # fmt: skip
    for i in range(2):
        one = jg.penalized(robots[i], acts[i], ps[i], speeds[i], n_samples=5, constraints=cons[i])
        np.testing.assert_allclose(batch[i], one, rtol=1e-12)
    assert batch.shape == (2,) and bool(jnp.all(jnp.isfinite(batch)))
