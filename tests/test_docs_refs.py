"""Every pointer in the code and the documentation leads to something in the repository.

Code comments, docstrings and docs cite the model as `docs/model.md §7b` (also
`docs/model.md §6–7b`, `§7, 7b`, `section 3`). Every cited section must be a numbered
heading of docs/model.md ("## 7. ..." or "### 7b. ..."), and nothing in the package may
point at `../shared`, a folder outside the repository that an installed or cloned
jaxgait does not have, nor anything at the model's old name (a MODEL file outside the
repository). Besides: every repository path a text names exists (history excepted),
every relative markdown link resolves, every cited section of benchmarks/NOTES.md
("benchmarks/NOTES.md §28", "NOTES 32") is one of its numbered headings, and every
section cited by its title ('docs/study.md, "A population method"') is a heading or a
bold label of that file.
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


# --- every other pointer leads to something in the repository ---------------------------

# The model's reference was once a MODEL.md outside the repository; it is docs/model.md.
OLD_MODEL = "MODEL" + ".md"  # spelt apart so that this file does not cite it
# Paths a text names: a repository folder, then a file with one of these suffixes.
REPO_PATH = re.compile(
    r"(?<![\w./-])((?:docs|benchmarks|dev|sweeps|tests|jaxgait|jaxgait_cli|notebooks)/"
    r"[\w./-]*\w\.(?:md|py|toml|json|csv|ipynb|png))"
)
MD_LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")  # [text](target) in markdown
_NOTE = r"\d{1,2}(?![\d-]*\d{2}-)"  # a section number, not the start of a date
# "benchmarks/NOTES.md §29", "benchmarks/NOTES.md, change 11", "NOTES 32",
# "benchmarks/NOTES.md sections 10 and 18", "benchmarks/NOTES.md 5–8", "§26-§28"
NOTES_CITATION = re.compile(
    r"(?:benchmarks/)?NOTES(?:\.md)?`?(?:\]\([^)]*\))?,?\s+(?:§§?\s*|changes?\s+|sections?\s+)?"
    rf"(§?{_NOTE}(?:\s*(?:,|and|or|to|–|-)\s*§?{_NOTE}(?!\w|\.\d))*)(?!\w|\.\d)"
)
# 'docs/study.md, "A population method"': a section (heading or bold label) by its title
QUOTED_SECTION = re.compile(
    r"((?:docs|benchmarks)/[\w-]+\.md)`?(?:\]\([^)]*\))?,?\s+(?:section\s+)?"
    r"[\"“]([^\"”\n]+)[\"”]"
)
# History (dated measurements, earlier sessions) may name files that have since gone.
HISTORY = {"benchmarks/NOTES.md", "docs/benchmarks.md"}
EVERYWHERE = SEARCHED + ("notebooks", "pyproject.toml", "Makefile")


def _lines(names=EVERYWHERE):
    """(relative path, text) of every text file under `names`, and of `names` that are
    files without a suffix (the Makefile)."""
    for name in names:
        top = ROOT / name
        if top.is_file() and not top.suffix:
            yield name, top.read_text(errors="replace")
    for path in _files(names):
        if path.resolve() != Path(__file__).resolve():
            yield str(path.relative_to(ROOT)), path.read_text(errors="replace")


def _where(text, m):
    return text.count("\n", 0, m.start()) + 1


def _labels(path: Path) -> list[str]:
    """The headings and bold labels ("**Seeds.** ...") of a markdown file, normalised."""
    text = path.read_text()
    found = re.findall(r"^#+\s+(.*)$", text, re.MULTILINE)
    found += re.findall(r"\*\*([^*\n]+)\*\*", text)
    return [_normal(s) for s in found]


def _normal(title: str) -> str:
    title = re.sub(r"[`*]", "", title).strip().lower()
    title = re.sub(rf"^{_ID}\.\s+", "", title)  # "8b. Why ..." is cited as "Why ..."
    return title.removeprefix("the ").strip(" .:")


def test_no_file_cites_the_old_model_name():
    bad = [f"{name}:{i}: {line.strip()}"
           for name, text in _lines()
           for i, line in enumerate(text.splitlines(), 1) if OLD_MODEL in line]  # fmt: skip
    assert not bad, f"cite docs/model.md, not {OLD_MODEL}:\n" + "\n".join(bad)


def test_every_named_repository_file_exists():
    bad = []
    for name, text in _lines():
        if name in HISTORY:
            continue
        for m in REPO_PATH.finditer(text):
            if not (ROOT / m.group(1)).exists():
                bad.append(f"{name}:{_where(text, m)}: {m.group(1)}")
    assert not bad, "no such file in the repository:\n" + "\n".join(bad)


def test_markdown_links_resolve():
    bad = []
    for name, text in _lines():
        if not name.endswith(".md"):
            continue
        for m in MD_LINK.finditer(text):
            target = m.group(1)
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            if not ((ROOT / name).parent / target).exists():
                bad.append(f"{name}:{_where(text, m)}: {target}")
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_notes_citation_pattern():
    text = ("benchmarks/NOTES.md §29; benchmarks/NOTES.md, change 11; NOTES 32; "
            "benchmarks/NOTES.md sections 10 and 18; benchmarks/NOTES.md 5–8; "
            "benchmarks/NOTES.md §26-§28; benchmarks/NOTES.md 2026-12-24")  # fmt: skip
    got = [re.findall(r"\d+", m.group(1)) for m in NOTES_CITATION.finditer(text)]
    assert got == [["29"], ["11"], ["32"], ["10", "18"], ["5", "8"], ["26", "28"]]


def test_every_cited_notes_section_exists():
    known = set(re.findall(r"^## (\d+)\.\s", (ROOT / "benchmarks" / "NOTES.md").read_text(),
                           re.MULTILINE))  # fmt: skip
    bad = []
    for name, text in _lines():
        for m in NOTES_CITATION.finditer(text):
            missing = [s for s in re.findall(r"\d+", m.group(1)) if s not in known]
            if missing:
                bad.append(f"{name}:{_where(text, m)}: {m.group(0)!r}")
    assert not bad, "benchmarks/NOTES.md has no such section:\n" + "\n".join(bad)


def test_every_quoted_section_exists():
    bad = []
    for name, text in _lines():
        for m in QUOTED_SECTION.finditer(text):
            target, title = ROOT / m.group(1), _normal(m.group(2))
            if not target.exists() or not any(s.startswith(title) for s in _labels(target)):
                bad.append(f"{name}:{_where(text, m)}: {m.group(1)}, {m.group(2)!r}")
    assert not bad, "no such section:\n" + "\n".join(bad)
