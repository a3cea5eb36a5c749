"""Citations of the model's reference point at sections that exist.

Code comments, docstrings and docs cite the model as `docs/model.md §7b` (also
`docs/model.md §6–7b`, `§7, 7b`, `section 3`). Every cited section must be a numbered
heading of docs/model.md ("## 7. ..." or "### 7b. ..."), and nothing in the package may
point at `../shared`, a folder outside the repository that an installed or cloned
jaxgait does not have.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "docs" / "model.md"
SEARCHED = ("jaxgait", "jaxgait_cli", "tests", "benchmarks", "dev", "docs", "sweeps", "README.md")
SUFFIXES = {".py", ".md", ".toml", ".txt", ".ipynb"}

_ID = r"\d+[a-z]?"
# "docs/model.md §7b", "`docs/model.md` §6–7b", "[docs/model.md](model.md) §1-5",
# "docs/model.md §7, 7b", "docs/model.md section 3", "docs/model.md sections 6 and 7"
CITATION = re.compile(
    r"docs/model\.md`?(?:\]\([^)]*\))?,?\s+(?:§§?\s*|sections?\s+)"
    rf"({_ID}(?:\s*(?:,|and|or|to|–|-)\s*{_ID}(?!\w|\.\d))*)"
)
HEADING = re.compile(rf"^#{{2,3}}\s+({_ID})\.\s", re.MULTILINE)


def _files(names):
    """The text files under the folders `names` (and the files among them), if they exist."""
    for name in names:
        top = ROOT / name
        for path in [top] if top.is_file() else sorted(top.rglob("*")):
            if path.suffix in SUFFIXES and path.is_file() and "__pycache__" not in path.parts:
                yield path


def sections() -> set[str]:
    return set(HEADING.findall(MODEL.read_text()))


def citations() -> list[tuple[str, str]]:
    """(file:line, cited section) for every citation of docs/model.md in SEARCHED."""
    out = []
    for path in _files(SEARCHED):
        text = path.read_text(errors="replace")
        for m in CITATION.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            for sec in re.findall(_ID, m.group(1)):
                out.append((f"{path.relative_to(ROOT)}:{line}", sec))
    return out


def test_model_reference_has_numbered_sections():
    found = sections()
    assert {"1", "2", "3", "4", "5", "6", "7", "7b", "8", "9"} <= found, sorted(found)


def test_citation_pattern():
    text = ("see docs/model.md §7b; `docs/model.md` §6–7b; [docs/model.md](model.md) §1-5; "
            "docs/model.md §7, 7b and docs/model.md section 3, docs/model.md §2. "
            "docs/model.md sections 3 and 4. docs/model.md §5, 2.5 m")  # fmt: skip
    got = [re.findall(_ID, m.group(1)) for m in CITATION.finditer(text)]
    assert got == [["7b"], ["6", "7b"], ["1", "5"], ["7", "7b"], ["3"], ["2"], ["3", "4"], ["5"]]


def test_every_cited_section_exists():
    known = sections()
    bad = [f"{where}: §{sec}" for where, sec in citations() if sec not in known]
    assert not bad, "docs/model.md has no such section:\n" + "\n".join(bad)


def test_package_does_not_cite_shared_folder():
    bad = []
    for path in _files(("jaxgait", "jaxgait_cli")):
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if "../shared" in line:
                bad.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "cite docs/model.md instead of ../shared:\n" + "\n".join(bad)
