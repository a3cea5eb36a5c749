"""jaxgait installs with its runtime dependencies alone (no extras) and runs from there.

The shared .venv has every extra installed (dev, bench), so a library that jaxgait
imports at run time but that pyproject.toml lists only in an extra goes unnoticed
there. These tests build a fresh virtual environment in a temporary folder, install a
copy of the package into it without extras (`pip install <copy>`; pip takes the wheels
from its configured indexes and cache), and then

* import every module of the installed packages, and every library any of their
  modules names in an import statement, at module level or inside a function (the
  edges import scipy and matplotlib only when they are used);
* run the installed `jaxgait study` command on a one-problem configuration written
  here (the search, the final check, the report with its figure), with the test
  session's compilation cache (tests/conftest.py): its search settings are those of
  tests/test_study.py's killed run, which runs before it in the same worker, so the
  programs it compiled are read back where the installed jax is the same version (the
  cache's keys hold the jax version and the program, never a source path).

Neither would have failed before scipy was listed as a dependency: jax depends on scipy,
so it is installed either way. What the scan catches, and a study run may never reach,
is a lazy import of a library that is only in an extra: it fails with the file and line
that names it (checked in a scratch copy by adding `import optimistix` inside
`jg.solve_exact`).

The working tree is only read: the copy holds pyproject.toml, README.md and the package
folders that pyproject's `packages.find` selects.
"""

from __future__ import annotations

import fnmatch
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parent.parent

# Run in the fresh environment: import each module of the named packages and each
# library named by an import statement in their sources; print what fails, exit 1.
SCAN = r"""
import ast, importlib, importlib.util, pkgutil, sys
from pathlib import Path

failed, scanned = [], 0
for root in sys.argv[1:]:
    pkg = importlib.import_module(root)
    names = [root] + [m.name for m in pkgutil.walk_packages(pkg.__path__, root + ".")]
    for name in names:
        spec = importlib.util.find_spec(name)
        if not name.endswith("__main__"):  # importing __main__ would run the program
            try:
                importlib.import_module(name)
            except ImportError as e:
                failed.append(f"import {name}: {e!r}")
                continue
        tree = ast.parse(Path(spec.origin).read_text())
        scanned += 1
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                wanted = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                wanted = [node.module]
            else:
                continue
            for lib in wanted:
                try:
                    importlib.import_module(lib)
                except ImportError as e:
                    failed.append(f"{spec.origin}:{node.lineno}: import {lib}: {e!r}")
print(f"{scanned} modules scanned")
print("\n".join(failed))
sys.exit(1 if failed else 0)
"""

# The smallest study that still runs every stage: one problem, one start, short searches
# on the fewest samples, one refinement iteration where the configuration has one. It is
# sweeps/quick.toml with these values put in; keys the installed configuration does not
# know are left out, so that the test follows changes to the search's settings.
# n_samples, lanes and batch are sweeps/tiny.toml's (shared compiled programs).
TINY_STUDY = {
    "name": "install-check",
    "knees": ["ck"],
    "coulomb": [False],
    "constraints": ["paper"],
    "speeds": [1.0],
    "starts": 1,
}
TINY_SEARCH = {
    "n_samples": 5,
    "max_evals": 100,
    "restart_evals": 50,
    "lineages": 1,
    "restart_rounds": 0,
    "cross_rounds": 0,
    "refine": True,
    "refine_starts": 1,
    "refine_maxiter": 1,
    "lanes": 2,
    "batch": 2,
}
# Prints the field names of the installed package's StudyConfig (the configuration keys).
CONFIG_KEYS = (
    "import dataclasses, jaxgait.study as s; "
    "print(*(f.name for f in dataclasses.fields(s.StudyConfig)))"
)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {v!r}")


def tiny_study(known: set[str]) -> str:
    """sweeps/quick.toml with TINY_STUDY and TINY_SEARCH put in (those of their keys that
    are in `known`, the installed StudyConfig's fields), as TOML text."""
    cfg = tomllib.loads((ROOT / "sweeps" / "quick.toml").read_text())
    cfg["study"].pop("radii", None)
    cfg["study"].update({k: v for k, v in TINY_STUDY.items() if k in known})
    cfg.setdefault("search", {}).update({k: v for k, v in TINY_SEARCH.items() if k in known})
    lines = []
    for section, table in cfg.items():
        lines += [f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()] + [""]
    return "\n".join(lines)


def _packages() -> list[str]:
    """The top-level package folders that pyproject.toml's `packages.find` selects."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    include = cfg["tool"]["setuptools"]["packages"]["find"]["include"]
    return sorted(
        d.name
        for d in ROOT.iterdir()
        if (d / "__init__.py").is_file() and any(fnmatch.fnmatch(d.name, p) for p in include)
    )


def _env() -> dict[str, str]:
    # JAXGAIT_CACHE and JAX_COMPILATION_CACHE_DIR: the session's cache (tests/conftest.py)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MPLBACKEND="Agg")
    return env


def _run(cmd, cwd: Path, env, timeout: float) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                         timeout=timeout)  # fmt: skip
    if res.returncode != 0:
        shown = " ".join("<script>" if "\n" in str(c) else str(c) for c in cmd)
        tail = "\n".join((res.stdout + res.stderr).splitlines()[-40:])
        pytest.fail(f"{shown} exited {res.returncode}:\n{tail}", pytrace=False)
    return res


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory):
    """(python, bin folder, work folder) of a fresh venv with jaxgait installed, no extras."""
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for pkg in _packages():
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    env_dir = tmp / "venv"
    _run([sys.executable, "-m", "venv", str(env_dir)], tmp, _env(), 300)
    python = env_dir / "bin" / "python"
    # --no-compile: byte-compiling jax and scipy at install time is most of pip's work
    _run([str(python), "-m", "pip", "install", "-q", "--no-compile",
          "--disable-pip-version-check", str(src)], tmp, _env(), 900)  # fmt: skip
    work = tmp / "work"
    work.mkdir()
    return python, env_dir / "bin", work


def test_every_import_resolves(fresh_env):
    python, _, work = fresh_env
    res = _run([str(python), "-c", SCAN, *_packages()], work, _env(), 600)
    assert "modules scanned" in res.stdout


@pytest.mark.slow
def test_study_runs_from_the_installed_command(fresh_env):
    """`jaxgait study` on a one-problem sweep, in the fresh environment (its compiled
    programs are those of tests/test_study.py's killed run: read from the session's
    cache where the installed jax is the one of .venv)."""
    python, bin_dir, work = fresh_env
    keys = _run([str(python), "-c", CONFIG_KEYS], work, _env(), 300).stdout.split()
    (work / "tiny.toml").write_text(tiny_study(set(keys)))
    out = work / "out"
    cmd = [str(bin_dir / "jaxgait"), "study", "tiny.toml", "--output", str(out), "--quiet"]
    _run(cmd, work, _env(), 1200)
    for name in ("report.md", "summary.csv", "gaits.json"):
        assert (out / name).is_file(), f"{name} missing from {sorted(os.listdir(out))}"
    records = json.loads((out / "gaits.json").read_text())["records"]
    assert len(records) == 1
    assert records[0]["criterion"] > 0
