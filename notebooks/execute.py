"""Run the notebooks in this folder top to bottom and save them with their outputs.

    .venv/bin/python notebooks/execute.py [RESULTS_FOLDER]

RESULTS_FOLDER (optional) is passed to the notebooks as $JAXGAIT_RESULTS; without it they
read results/friction_study, else results/quick. A failing cell stops the run and the
notebook is left as it was.
"""

import os
import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    if len(argv) > 1:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    if argv:
        os.environ["JAXGAIT_RESULTS"] = str(Path(argv[0]).resolve())
    for path in sorted(HERE.glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        NotebookClient(nb, kernel_name="python3", timeout=1200,
                       resources={"metadata": {"path": str(HERE)}}).execute()  # fmt: skip
        nbformat.write(nb, path)
        print(f"executed {path.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
