"""The radius study's figure: the criterion over the knee radii (r1, r2), one colour-map
panel per speed, infeasible cells crossed and the best feasible one starred."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .records import check_records
from .style import pyplot


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres v (midpoints; half a step beyond the ends)."""
    if len(v) == 1:
        return np.array([v[0] - 0.005, v[0] + 0.005])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def radius_map(records, ax=None):
    """Criterion C [J/m] over the knee radii (r1, r2) [m], one panel per speed.

    records: dicts with keys r1, r2 [m], speed [m/s], criterion [J/m], feasible. Each
    panel is a colour map over the (r1, r2) grid (cells without a record left blank), its
    own colour bar; infeasible cells are crossed (gid "infeasible") and the best
    feasible cell is starred (gid "best"). `ax`: None (a new figure), or one Axes per
    speed (a single Axes when there is one speed). Returns the Figure.
    """
    records = check_records(records, ("r1", "r2", "speed", "criterion", "feasible"))
    speeds = sorted({float(r["speed"]) for r in records})
    fig, axs = _panels(len(speeds)) if ax is None else _given_panels(ax, len(speeds))
    for a, v in zip(axs, speeds, strict=True):
        _radius_panel(fig, a, [r for r in records if float(r["speed"]) == v], v)
    return fig


def _panels(n: int):
    """A new figure with n panels, at most 3 a row (the unused ones hidden): (fig, axes)."""
    ncol = min(n, 3)
    nrow = -(-n // ncol)
    fig, axs = pyplot().subplots(
        nrow, ncol, figsize=(4.6 * ncol, 3.9 * nrow), layout="constrained", squeeze=False
    )
    axs = list(axs.ravel())
    for extra in axs[n:]:
        extra.set_visible(False)
    return fig, axs[:n]


def _given_panels(ax, n: int):
    """The caller's Axes (one, or a sequence / array of them), n of them: (fig, axes)."""
    axs = [ax] if not isinstance(ax, Sequence | np.ndarray) else list(np.ravel(ax))
    if len(axs) != n:
        raise ValueError(f"radius_map needs {n} Axes (one per speed), got {len(axs)}")
    return axs[0].figure, axs


def _radius_grid(rows):
    """The (r1, r2) grid of one speed's records: r1s, r2s and C, feasible (len(r2s),
    len(r1s)), NaN / False where no record is."""
    r1s = np.unique([float(r["r1"]) for r in rows])
    r2s = np.unique([float(r["r2"]) for r in rows])
    C = np.full((len(r2s), len(r1s)), np.nan)
    F = np.zeros_like(C, dtype=bool)
    for r in rows:
        i, j = np.searchsorted(r2s, float(r["r2"])), np.searchsorted(r1s, float(r["r1"]))
        C[i, j], F[i, j] = float(r["criterion"]), bool(r["feasible"])
    return r1s, r2s, C, F


def _radius_panel(fig, a, rows, v):
    """One speed's panel of `radius_map`: the colour map, its colour bar, crosses at the
    infeasible cells, a star at the best feasible one."""
    r1s, r2s, C, F = _radius_grid(rows)
    mesh = a.pcolormesh(_edges(r1s), _edges(r2s), np.ma.masked_invalid(C), cmap="viridis",
                        shading="flat")  # fmt: skip
    fig.colorbar(mesh, ax=a, label="C [J/m]")
    has = np.isfinite(C)
    bi, bj = np.nonzero(has & ~F)
    if len(bi):
        a.plot(r1s[bj], r2s[bi], ls="none", marker="x", color="red", ms=8, mew=1.8,
               gid="infeasible", label="infeasible")  # fmt: skip
    good = np.where(has & F, C, np.inf)
    if np.isfinite(good).any():
        i, j = np.unravel_index(np.argmin(good), good.shape)
        a.plot(r1s[j], r2s[i], ls="none", marker="*", color="white", mec="k", ms=14,
               gid="best", label=f"best feasible: {C[i, j]:.1f} J/m")  # fmt: skip
    if np.isfinite(C[0, 0]) and r1s[0] == 0 and r2s[0] == 0:
        a.annotate("CK", (0.0, 0.0), ha="center", va="center", fontsize="small", color="w")
    a.set_xlabel("r1 (tibia) [m]")
    a.set_ylabel("r2 (thigh) [m]")
    a.set_title(f"v = {v:g} m/s", fontsize="medium")
    if len(bi) or np.isfinite(good).any():
        a.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2,
                 frameon=False)  # fmt: skip
