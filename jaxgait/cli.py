"""The `jaxgait` command line (study, optimize, show) lives in the top-level package
`jaxgait_cli`, which imports no JAX, so that `jaxgait --help` and argument errors answer
at once (anything inside `jaxgait/` first runs `jaxgait/__init__.py`, which imports JAX).

This module keeps `jaxgait.cli.main` and `python -m jaxgait.cli ...` working.
"""

import sys

from jaxgait_cli import main as main

if __name__ == "__main__":
    sys.exit(main())
