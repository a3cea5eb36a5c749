"""Writing a file whole: `atomic_write`.

Every file jaxgait writes (the study's results and checkpoints, the figures, the traced
programs it keeps beside the compilation cache) goes through it, so that a reader never
sees half a file, whatever kills the writer.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write `data` (bytes, or text written as UTF-8) to `path` atomically: a temporary
    file in the same folder (created if needed), flushed and fsync'ed, made readable
    (0o644), then `os.replace`d onto `path`. The temporary file, named ".tmp-*", is
    removed if anything fails. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
