"""Every ```python block of README.md runs on its own, in a fresh interpreter.

tests/test_doc_examples.py runs the blocks of a file in order in one namespace, as a
reader who copies a page from the top would. A reader of the README copies one block,
the one that does what they want, into a new file or notebook; so each README block must
also run alone: its own imports, its own robot, gait and speed, nothing left by an
earlier block. Each block runs here as a script of its own (`python block.py`) in a new
Python process, in an empty temporary folder, with warnings as errors (as the suite
runs) and matplotlib's Agg backend. The process inherits the session's compilation
cache (tests/conftest.py), so a block compiles only what no earlier test compiled.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_doc_examples import python_blocks  # the same fence rules

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
BLOCKS = python_blocks(README.read_text())
TIMEOUT_S = 600  # one block, compilation included, on a busy 2-core machine


def test_readme_has_blocks():
    assert len(BLOCKS) >= 4, "README.md lost its examples"


@pytest.mark.parametrize(("line", "code"), BLOCKS, ids=[f"README.md:{line}" for line, _ in BLOCKS])
def test_block_runs_alone(line, code, tmp_path):
    script = tmp_path / "block.py"
    script.write_text(code)
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, "-W", "error", str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert proc.returncode == 0, (
        f"the python block at README.md:{line} fails when run on its own "
        f"(exit {proc.returncode}):\n{proc.stderr[-4000:]}"
    )
