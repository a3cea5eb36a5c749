"""What the figures share: pyplot and colour maps imported on first use, a new Axes when
none is given, the colours and line styles of knees, Coulomb settings, constraint sets and
joints, and `save` (an atomic PNG write)."""

from __future__ import annotations

import io
import os

import numpy as np

from .. import files

KNEE_COLOR = {"ck": "tab:blue", "rk": "tab:orange"}
COULOMB_STYLE = {False: ("-", "o"), True: ("--", "s")}  # (line style, marker)
COULOMB_COLOR = {False: "tab:green", True: "tab:red"}
SET_STYLE = {"physical": "-", "paper": ":"}
JOINT_COLOR = {"ankle": "tab:green", "knee": "tab:orange", "hip": "tab:blue"}


def pyplot():
    """matplotlib.pyplot, imported here on first use: importing the plots selects no
    backend."""
    import matplotlib.pyplot as plt

    return plt


def colormap(name):
    import matplotlib

    return matplotlib.colormaps[name]


def axes_or_new(ax, figsize=(6.4, 4.2)):
    """`ax` itself, or the Axes of a new figure when it is None."""
    if ax is not None:
        return ax
    _, ax = pyplot().subplots(figsize=figsize, layout="constrained")
    return ax


def floats(x) -> np.ndarray:
    """x as a NumPy array of floats (from JAX or lists)."""
    return np.asarray(x, dtype=float)


def save(fig, path, dpi: int = 120):
    """Write `fig` as a PNG at `path` atomically (`jaxgait.files.atomic_write`: a
    temporary file in the same folder, then `os.replace`), creating parent folders; then
    close the figure (pyplot). Accepts a Figure or an Axes (its figure). Returns the
    path."""
    if not hasattr(fig, "savefig"):
        fig = fig.figure
    try:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        files.atomic_write(path, buf.getvalue())
    finally:
        pyplot().close(fig)
    return os.fspath(path)
