"""Every ```python block of README.md and docs/*.md runs as written.

The rules, which the documentation follows:

* A fenced block whose info string is `python` (or `py`) is code that must run. Anything
  meant to be read but not run (a signature, a sketch, shell commands, output) is fenced
  otherwise: ```text, ```bash, ```toml.
* The blocks of one file run in order in one namespace, fresh for that file, so a block
  may use names that an earlier block of the same file defined (docs/gait.md builds its
  examples on each other). The first block of a file is self-contained; a reader who
  copies blocks from the top of a file gets working code.
* Each file runs in its own empty temporary working directory (blocks write figures),
  with matplotlib's Agg backend and with warnings as errors, as the rest of the suite.

The blocks share this process's jit caches and the session's compilation cache
(tests/conftest.py), so examples that evaluate the same shapes compile once.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import pytest

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parent.parent
FILES = ["README.md"] + sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))
FENCE = re.compile(r"^(?P<indent> {0,3})```(?P<info>[^`\n]*)\n(?P<body>.*?)^(?P=indent)```[ \t]*$",
                   re.MULTILINE | re.DOTALL)  # fmt: skip
RUNNABLE = {"python", "py"}


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(first line number of the code, code) of every ```python block in `text`."""
    out = []
    for m in FENCE.finditer(text):
        if m.group("info").strip().split(" ")[0].lower() in RUNNABLE:
            out.append((text.count("\n", 0, m.start("body")) + 1, m.group("body")))
    return out


def test_fence_parser():
    text = "a\n```python\nx = 1\n```\n```text\nf(x, *args) -> y\n```\n```py\ny = x\n```\n"
    assert python_blocks(text) == [(3, "x = 1\n"), (9, "y = x\n")]


def test_every_doc_file_is_collected():
    assert "README.md" in FILES and "docs/model.md" in FILES and len(FILES) >= 8
    assert python_blocks((ROOT / "README.md").read_text()), "README.md lost its examples"


@pytest.mark.parametrize("name", [f for f in FILES if python_blocks((ROOT / f).read_text())])
def test_examples_run(name, tmp_path, monkeypatch):
    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"doc_example:{name}"}
    for line, code in python_blocks((ROOT / name).read_text()):
        where = f"{name}:{line}"
        try:
            exec(compile(code, where, "exec"), namespace)
        except Exception as e:
            raise AssertionError(f"the python block at {where} failed: {e!r}") from e
        finally:
            import matplotlib.pyplot as plt

            plt.close("all")
