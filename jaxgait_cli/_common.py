"""What every part of the command line shares: its exit codes, the error a bad argument
raises after parsing, and the status line on stderr."""

from __future__ import annotations

import sys

EXIT_OK, EXIT_USAGE, EXIT_NOT_CONVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130


class UsageError(Exception):
    """Bad arguments found after parsing: printed as one line, exit code 2."""


def say(args, text: str) -> None:
    """A status line on stderr, unless --quiet."""
    if not getattr(args, "quiet", False):
        print(f"jaxgait {args.cmd}: {text}", file=sys.stderr, flush=True)
