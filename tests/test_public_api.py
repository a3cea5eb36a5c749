"""The edges (the study, the CLI, the plots, the sweeps' scripts) use the public API only:
no `from jaxgait._x import`, `from .._x import`, `import jaxgait._x` or `jg._x` there."""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
EDGES = [
    *sorted((ROOT / "jaxgait" / "study").glob("*.py")),
    ROOT / "jaxgait" / "cli.py",
    *sorted((ROOT / "jaxgait" / "plots").glob("*.py")),
    *sorted((ROOT / "sweeps").glob("*.py")),
]


def private_uses(path: pathlib.Path) -> list[str]:
    """Every use of a private core name in one file, as 'line: what'."""
    tree = ast.parse(path.read_text(), filename=str(path))
    # a module of a subpackage (study/, plots/) reaches jaxgait with two dots, one of
    # jaxgait itself (cli.py) with one
    in_sub = path.parent.name in ("study", "plots")
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            parts = mod.split(".")
            if node.level == 0 and parts[0] == "jaxgait":
                core = parts[1:]
            elif node.level == 2 and in_sub or node.level == 1 and not in_sub:
                core = parts  # relative to the jaxgait package
            else:
                continue  # the subpackage's own modules (from .run import ...)
            if any(x.startswith("_") for x in core if x) or (
                not core and any(a.name.startswith("_") for a in node.names)
            ):
                out.append(f"{node.lineno}: from {'.' * node.level}{mod} import ...")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("jaxgait.") and any(
                    x.startswith("_") for x in a.name.split(".")[1:]
                ):
                    out.append(f"{node.lineno}: import {a.name}")
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if node.value.id in ("jg", "jaxgait") and node.attr.startswith("_"):
                if not node.attr.startswith("__"):
                    out.append(f"{node.lineno}: {node.value.id}.{node.attr}")
    return out


def test_edges_import_no_private_core_name():
    assert len(EDGES) > 5
    bad = {str(p.relative_to(ROOT)): u for p in EDGES if (u := private_uses(p))}
    assert not bad, bad


def test_the_checker_sees_private_imports(tmp_path):
    study = tmp_path / "study"
    study.mkdir()
    f = study / "x.py"
    f.write_text(
        "from jaxgait._gait.evaluation import _evaluate\nfrom .._kkt import solve_exact\n"
        "from .run import go\nimport jaxgait._gait.step\nimport jaxgait as jg\njg._gait.sample\n"
        "jg.__version__\nfrom jaxgait import evaluate\n"
    )
    assert [u.split(":")[0] for u in private_uses(f)] == ["1", "2", "4", "6"]


def test_the_checker_sees_private_imports_from_the_plots_package(tmp_path):
    plots = tmp_path / "plots"
    plots.mkdir()
    f = plots / "x.py"
    f.write_text("from .._gait import step\nfrom .style import save\nfrom .. import files\n")
    assert [u.split(":")[0] for u in private_uses(f)] == ["1"]
