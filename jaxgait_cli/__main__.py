"""`python -m jaxgait_cli ...` runs the `jaxgait` command line."""

import sys

from jaxgait_cli import main

sys.exit(main())
