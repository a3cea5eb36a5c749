"""Every notebook in notebooks/ runs top to bottom without a cell error (nbclient, kernel
"python3"), on a results folder written by `write_results` from the shared synthetic
records (tests/helpers.py: a few speeds, one optimum infeasible, one not converged)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import nbformat  # noqa: E402
import pytest  # noqa: E402
from helpers import RUN_INFO, make_records  # noqa: E402
from nbclient import NotebookClient  # noqa: E402

from jaxgait.study import report  # noqa: E402

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
SPEEDS = (0.6, 1.0, 1.4)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("friction_study")
    records = make_records(speeds=SPEEDS, unconverged=(("ck", True, "physical", 0.6),))
    run_info = {**RUN_INFO, "settings": {**RUN_INFO["settings"], "speeds": list(SPEEDS)}}
    report.write_results(out, records, run_info, figures=False)  # the notebook draws them
    return out


def test_notebooks_exist():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOK_DIR}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, results, monkeypatch):
    monkeypatch.setenv("JAXGAIT_RESULTS", str(results))  # the kernel inherits the env
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb, kernel_name="python3", timeout=600, allow_errors=False,
        resources={"metadata": {"path": str(path.parent)}},
    )  # fmt: skip
    client.execute()  # raises CellExecutionError on the first failing cell
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    if "find_results" in "".join(c.source for c in nb.cells):  # it read our folder
        assert str(results.resolve()) in text
    if path.name == "friction_study.ipynb":
        assert "NOT CONVERGED: 1 of 24" in text
        assert "not converged: CK physical, Coulomb on, 0.6 m/s" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert images, "the notebook drew no figure"
