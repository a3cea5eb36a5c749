"""A study's checkpoint: numpy arrays and JSON metadata in one .npz file, replaced
atomically after every solver call, so that a run killed at any moment resumes."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import StudyError
from .io import atomic_write


class Checkpoint:
    """The state of a run: a dict of numpy arrays and a JSON-able dict, in one file."""

    def __init__(self, path: Path, fingerprint: str):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.arrays: dict[str, np.ndarray] = {}
        self.meta: dict[str, Any] = {"fingerprint": fingerprint}

    def load(self) -> bool:
        """Read the file if it exists; False when there is none. A file that cannot be
        read, or that belongs to another configuration, raises StudyError."""
        if not self.path.exists():
            return False
        try:  # the file is opened here so that it is closed whatever np.load raises
            with open(self.path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                meta = json.loads(str(z["__meta__"]))
                arrays = {k: z[k] for k in z.files if k != "__meta__"}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise StudyError(
                f"checkpoint {self.path} cannot be read ({type(e).__name__}: {e}); "
                "rerun with --fresh to start over"
            ) from None
        if meta.get("fingerprint") != self.fingerprint:
            raise StudyError(
                f"checkpoint {self.path} belongs to a different configuration; "
                "rerun with --fresh to start over"
            )
        self.arrays, self.meta = arrays, meta
        return True

    def save(self) -> None:
        buf = io.BytesIO()
        np.savez(buf, __meta__=np.array(json.dumps(self.meta)), **self.arrays)
        atomic_write(self.path, buf.getvalue())
