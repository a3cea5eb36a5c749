"""`jg.enable_compilation_cache`: the folder it picks, the JAX settings it makes, and that
a second process reads back what the first one wrote.

The test session has its own cache (tests/conftest.py), so the settings are checked in
this process and then put back, and the reuse is checked in subprocesses that start
without any cache setting in their environment. Nothing here times anything: reuse is
read from JAX's own cache-hit events and from the files in the folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

import jaxgait as jg
from jaxgait._runtime import cache as _cache

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parent.parent
CACHE_ENV = ("JAXGAIT_CACHE", "JAX_COMPILATION_CACHE_DIR",
             "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS")  # fmt: skip


@pytest.fixture
def restore_cache_settings():
    """Put the session's cache folder and threshold back after a test changes them."""
    folder = jax.config.jax_compilation_cache_dir
    threshold = jax.config.jax_persistent_cache_min_compile_time_secs
    yield
    if folder is None:
        jax.config.update("jax_compilation_cache_dir", None)
    else:
        jg.enable_compilation_cache(folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", threshold)


def test_sets_jax_config(tmp_path, restore_cache_settings):
    target = tmp_path / "a" / "xla"  # missing parents are created
    got = jg.enable_compilation_cache(target)
    assert got == target.resolve() and got.is_dir()
    assert jax.config.jax_compilation_cache_dir == str(got)
    assert jax.config.jax_persistent_cache_min_compile_time_secs == _cache.MIN_COMPILE_TIME_S
    assert _cache.MIN_COMPILE_TIME_S < 1.0  # below JAX's default of 1 s
    jg.enable_compilation_cache(tmp_path / "b", min_compile_time_s=2.5)
    assert jax.config.jax_compilation_cache_dir == str((tmp_path / "b").resolve())
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 2.5


def test_default_folder(tmp_path, monkeypatch, restore_cache_settings):
    monkeypatch.setenv("JAXGAIT_CACHE", str(tmp_path / "from-env"))
    assert jg.enable_compilation_cache() == (tmp_path / "from-env").resolve()
    assert jax.config.jax_compilation_cache_dir == str((tmp_path / "from-env").resolve())
    monkeypatch.delenv("JAXGAIT_CACHE")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert _cache.default_cache_dir() == tmp_path / "home" / ".cache" / "jaxgait" / "xla"
    monkeypatch.setenv("JAXGAIT_CACHE", "")  # empty: as if unset
    assert _cache.default_cache_dir() == tmp_path / "home" / ".cache" / "jaxgait" / "xla"


@pytest.mark.parametrize("bad", [-1.0, float("nan"), "1", True, None])
def test_bad_threshold(tmp_path, bad):
    with pytest.raises(ValueError, match="min_compile_time_s"):
        jg.enable_compilation_cache(tmp_path, min_compile_time_s=bad)


# One process: the cache from $JAXGAIT_CACHE, jaxgait's starting-gait program compiled
# through it; then a switch to a second folder and one more program. It prints JAX's
# cache events and the files of each folder.
_SCRIPT = r"""
import collections, json, sys
from pathlib import Path
import jax, jax.numpy as jnp
import jaxgait as jg

events = collections.Counter()
jax.monitoring.register_event_listener(lambda name, **kw: events.update([name]))
first = jg.enable_compilation_cache()  # $JAXGAIT_CACHE, the default threshold
p = jg.initial_params(jg.hydroid("rk"), 0.7)
p.block_until_ready()
hits_first = events["/jax/compilation_cache/cache_hits"]
second = jg.enable_compilation_cache(sys.argv[1])
jax.jit(lambda x: jnp.cos(x) * 3.0)(jnp.arange(5.0)).block_until_ready()
print(json.dumps({
    "first": str(first), "second": str(second), "hits_first": hits_first,
    "hits": events["/jax/compilation_cache/cache_hits"],
    "misses": events["/jax/compilation_cache/cache_misses"],
    "files_first": sorted(f.name for f in first.iterdir()),
    "files_second": sorted(f.name for f in second.iterdir()),
    "p": [float(x) for x in p],
}))
"""


def _run(env_cache: Path, second: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in CACHE_ENV}
    env.update(JAXGAIT_CACHE=str(env_cache), PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", _SCRIPT, str(second)], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_second_process_reuses_the_cache(tmp_path):
    one = _run(tmp_path / "env", tmp_path / "other1")
    assert one["first"] == str((tmp_path / "env").resolve())
    assert one["hits"] == 0 and one["misses"] > 0  # an empty cache: everything compiled
    assert one["files_first"], "the first process wrote nothing to the cache folder"
    assert one["files_second"], "programs compiled after switching folders were not written"
    assert not set(one["files_second"]) & set(one["files_first"])

    two = _run(tmp_path / "env", tmp_path / "other2")
    # Every program the first process stored under $JAXGAIT_CACHE is read back...
    assert two["hits_first"] >= len(one["files_first"]) > 0
    assert two["files_first"] == one["files_first"]  # ...and nothing new written there
    assert two["p"] == one["p"]  # the cached programs compute the same gait
