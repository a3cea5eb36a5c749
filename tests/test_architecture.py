"""The package's layout is what docs/architecture.md draws: the imports between its stages
(read from the source, at the top of a module or inside a function) are exactly the
arrows of the picture's table, and no module imports, through any chain, itself."""

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("jaxgait", "jaxgait_cli")


def module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, pathlib.Path]:
    return {module_name(p): p for top in PACKAGES for p in sorted((ROOT / top).rglob("*.py"))}


def imports(path: pathlib.Path, known: set[str]) -> set[str]:
    """The package's modules that `path` imports (a name imported from a package counts
    as the package unless it is a module itself)."""
    name = module_name(path)
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = {f"{mod}.{a.name}" for a in node.names} & known
            out |= subs or ({mod} & known)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names} & known
    out.discard(name)
    return out


def stage(mod: str) -> str:
    """The stage a module belongs to: the CLI, the public face (jaxgait/__init__.py), or
    jaxgait's subpackage or edge module (study, plots, files, _solvers, ...)."""
    parts = mod.split(".")
    if parts[0] == "jaxgait_cli":
        return "cli"
    return parts[1] if len(parts) > 1 else "jaxgait"


def drawn_arrows() -> dict[str, set[str]]:
    """The table under the picture in docs/architecture.md: `stage -> stage, stage`."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    block = re.search(r"```text imports\n(.*?)```", text, re.S)
    assert block, "docs/architecture.md has no ```text imports block"
    arrows = {}
    for line in block.group(1).strip().splitlines():
        src, _, dst = line.partition("->")
        arrows[src.strip()] = {d.strip() for d in dst.split(",") if d.strip()}
    return arrows


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {m: imports(p, set(mods)) for m, p in mods.items()}


def test_the_stages_import_what_the_picture_draws():
    actual = arrows(graph())
    assert actual["_solvers"] >= {"_gait"}  # the reader sees imports at all
    assert actual == drawn_arrows()


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of the graph g (module -> the modules it imports), or None."""
    done, path = set(), []

    def visit(m):
        if m in path:
            return path[path.index(m) :] + [m]
        if m in done:
            return None
        path.append(m)
        for d in sorted(g.get(m, ())):
            if cycle := visit(d):
                return cycle
        path.pop()
        done.add(m)
        return None

    for m in sorted(g):
        if cycle := visit(m):
            return cycle
    return None


def arrows(g: dict[str, set[str]]) -> dict[str, set[str]]:
    """The stage-to-stage arrows of a module graph."""
    out: dict[str, set[str]] = {}
    for m, deps in g.items():
        for d in deps:
            if stage(d) != stage(m):
                out.setdefault(stage(m), set()).add(stage(d))
    return out


def test_no_module_imports_itself_through_a_chain():
    g = graph()
    assert len(g) > 40 and g["jaxgait._solvers.exact"]
    cycle = find_cycle(g)
    assert cycle is None, f"import cycle: {' -> '.join(cycle)}"


def test_the_checker_sees_a_cycle_and_an_undrawn_arrow(tmp_path):
    pkg = tmp_path / "jaxgait" / "_model"
    pkg.mkdir(parents=True)
    (pkg / "a.py").write_text("from .b import x\n")
    (pkg / "b.py").write_text("def f():\n    from .a import y\n    from ..study import run\n")
    known = {"jaxgait._model.a", "jaxgait._model.b", "jaxgait.study", "jaxgait.study.run"}
    global ROOT
    old, ROOT = ROOT, tmp_path
    try:
        assert imports(pkg / "a.py", known) == {"jaxgait._model.b"}
        assert imports(pkg / "b.py", known) == {"jaxgait._model.a", "jaxgait.study.run"}
    finally:
        ROOT = old
    assert stage("jaxgait.study.run") == "study" and stage("jaxgait_cli._commands") == "cli"
    # the function-level import closes a cycle a -> b -> a; b's import of the study is an
    # arrow _model -> study that the picture does not draw
    g = {"jaxgait._model.a": {"jaxgait._model.b"},
         "jaxgait._model.b": {"jaxgait._model.a", "jaxgait.study.run"}}  # fmt: skip
    assert find_cycle(g) == ["jaxgait._model.a", "jaxgait._model.b", "jaxgait._model.a"]
    assert find_cycle({"x": {"y"}, "y": set()}) is None
    assert arrows(g) == {"_model": {"study"}} and arrows(g) != drawn_arrows()


MAX_MODULE_LINES, MAX_FUNCTION_LINES = 600, 60


def test_modules_and_functions_stay_readable_in_one_sitting():
    """No module of the package over 600 lines and no function over 60 (docstring
    included), so that each can be read whole."""
    long_modules, long_functions = [], []
    for mod, path in modules().items():
        text = path.read_text()
        if text.count("\n") > MAX_MODULE_LINES:
            long_modules.append((mod, text.count("\n")))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long_functions.append((f"{mod}.{node.name}", n))
    assert not long_modules and not long_functions, (long_modules, long_functions)
