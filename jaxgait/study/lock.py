"""One run per results folder: `hold(folder)` takes `<folder>/.lock` with `fcntl.flock`.

The lock file holds the pid of the process that holds it, for the message another run
gets. The lock is the kernel's, not the file's: it ends with the process however that
ends (SIGKILL included), so a stale `.lock` left behind never blocks a later run. The
file itself stays in the folder (deleting it would let two runs lock two different files).

Re-entrant within one process: the command line and `run_study` may both hold the same
folder (a second `flock` on a new descriptor would conflict with the first one).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from .errors import StudyError

LOCK_NAME = ".lock"

_held: dict[Path, list] = {}  # resolved folder -> [descriptor, depth]


def _holder(fd: int) -> str:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 64).decode("ascii", "replace").strip()
    return f"pid {text}" if text.isdigit() else "pid unknown"


@contextlib.contextmanager
def hold(folder: str | Path) -> Iterator[None]:
    """Hold `folder` (created if needed) for this process, or raise `StudyError` naming
    the pid of the run that holds it. Released when the block ends."""

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = folder.resolve()
    if key in _held:
        _held[key][1] += 1
        try:
            yield
        finally:
            _held[key][1] -= 1
        return
    fd = os.open(key / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StudyError(
                f"{folder} is in use by another jaxgait run ({_holder(fd)}); wait for it or "
                "choose another --output"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        _held[key] = [fd, 1]
        try:
            yield
        finally:
            del _held[key]
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
