"""Every notebook in notebooks/ runs top to bottom without a cell error (nbclient, kernel
"python3"), on a results folder written by `write_results` from synthetic records."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import nbformat  # noqa: E402
import pytest  # noqa: E402
from nbclient import NotebookClient  # noqa: E402

import jaxgait as jg  # noqa: E402
from jaxgait.study import report  # noqa: E402

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
M_G = 45.052 * 9.81


def synthetic_records(speeds=(0.6, 1.0, 1.4)):
    """CK / RK x Coulomb off / on x paper / physical at a few speeds, study-like numbers,
    each with a valid gait p from the stored starting table; one optimum infeasible."""
    records = []
    for v in speeds:
        p = [float(x) for x in jg.initial_params(jg.hydroid("ck"), v)]
        for cset, scale in (("paper", 0.2), ("physical", 1.0)):
            for knee in ("ck", "rk"):
                for coulomb in (False, True):
                    c = scale * 130 * (1 + 0.3 * (v - 1) ** 2) * (4 - 2 * v if coulomb else 1)
                    c *= 0.955 if knee == "rk" else 1.0
                    r = 0.05 if knee == "rk" else 0.0
                    records.append({
                        "knee": knee, "r1": r, "r2": r, "coulomb": coulomb,
                        "constraints": cset, "speed": v, "p": p, "criterion": c,
                        "penalized": c, "cost_of_transport": c / M_G,
                        "feasible": not (knee == "rk" and coulomb and v == 1.4),
                        "impact_loss_per_m": 25.0, "step_length": v * p[-1],
                        "period": p[-1], "source": "refine", "n_evals": 900,
                        "spread": {"min": c, "median": c, "max": 1.1 * c, "n_feasible": 2},
                    })  # fmt: skip
    return records


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("friction_study")
    run_info = {
        "settings": {"name": "friction_study", "n_samples": jg.DEFAULT_SAMPLES, "starts": 2},
        "seed": 0, "jaxgait_version": jg.__version__, "wall_time_s": 1.0,
        "started": "2025-01-01T00:00:00", "finished": "2025-01-01T00:00:01",
        "machine": "test", "total_mass": 45.052,
    }  # fmt: skip
    report.write_results(out, synthetic_records(), run_info)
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
    if "JAXGAIT_RESULTS" in "".join(c.source for c in nb.cells):  # it read our folder
        text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
        assert str(results.resolve()) in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert images, "the notebook drew no figure"
