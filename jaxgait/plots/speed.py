"""The study's figures over speed, with its published values as references: the optimal
criterion of CK and RK with Coulomb friction off and on (the study's Fig. 3), the ratio
Coulomb on / off, and the rolling knees' saving."""

from __future__ import annotations

import numpy as np

from .records import (
    check_records,
    constraint_sets,
    paired_arrays,
    plot_series,
    series,
    status_proxies,
)
from .style import COULOMB_COLOR, COULOMB_STYLE, KNEE_COLOR, SET_STYLE, axes_or_new

# The study's cost of transport at 1 m/s (docs/model.md §8), keyed by (knee, coulomb).
PUBLISHED_COST_OF_TRANSPORT = {
    ("ck", False): 0.295,
    ("ck", True): 0.60,
    ("rk", False): 0.292,
    ("rk", True): 0.58,
}
PUBLISHED_MASS = 45.052  # kg: the sum of HYDROID's bodies (docs/model.md §3)
PUBLISHED_GRAVITY = 9.81  # m/s^2
PUBLISHED_SPEED = 1.0  # m/s
PUBLISHED_COULOMB_RATIO = {"low speed": 6.0, "high speed": 2.0}
PUBLISHED_RK_SAVING = {False: 4.6, True: 4.4}  # % (Coulomb off, on)

_RECORD_KEYS = ("knee", "coulomb", "constraints", "speed", "criterion", "feasible")
_PUBLISHED_MARKER = {"ck": ("*", 300), "rk": ("D", 55)}  # CK and RK nearly coincide


def published_criterion(knee: str, coulomb: bool) -> float:
    """The study's optimal criterion at 1 m/s [J/m]: cost of transport x M g."""
    cot = PUBLISHED_COST_OF_TRANSPORT[(knee.lower(), bool(coulomb))]
    return cot * PUBLISHED_MASS * PUBLISHED_GRAVITY


def _published_markers(ax):
    """The study's four optima at 1 m/s (cost of transport x M g): CK a large star, RK a
    small diamond (knee: shape and colour), filled with Coulomb on and hollow with it
    off; each its own legend entry (gid "published")."""
    for (knee, coulomb), cot in PUBLISHED_COST_OF_TRANSPORT.items():
        marker, size = _PUBLISHED_MARKER[knee]
        color = KNEE_COLOR[knee]
        ax.scatter(
            [PUBLISHED_SPEED], [published_criterion(knee, coulomb)], marker=marker, s=size,
            facecolors=color if coulomb else "white", edgecolors="k" if coulomb else color,
            linewidths=0.9 if coulomb else 1.6, zorder=6 if knee == "rk" else 5,
            gid="published",
            label=f"study: {knee.upper()}, Coulomb {'on' if coulomb else 'off'} ({cot:g})",
        )  # fmt: skip


def criterion_vs_speed(records, constraints: str = "physical", ax=None, published=True):
    """Optimal criterion C [J/m] against speed [m/s] for CK/RK x Coulomb off/on (the
    study's Fig. 3), from records of constraint set `constraints`: dicts (or the study's
    GaitRecords) with keys knee "ck"/"rk", coulomb (bool), constraints
    "paper"/"physical", speed, criterion, feasible, and optionally converged and source.

    Colour: knee; line style and marker shape: Coulomb (solid circles off, dashed
    squares on). A line joins each series' feasible points; converged optima get filled
    markers, feasible ones that did not converge (converged not True — a record without
    the key counts as not converged — or source "start", the unoptimised starting
    gait) hollow ones (gid "not_converged", legend entry "not converged"), infeasible
    ones crosses (gid "infeasible"). With `published`, the study's four optima at 1 m/s
    (cost of transport x M g, M = 45.052 kg, g = 9.81): a star for CK, a diamond for
    RK, filled with Coulomb on, hollow with it off, each its own legend entry (gid
    "published"). Returns the Axes.
    """
    records = check_records(records, _RECORD_KEYS)
    constraints = str(constraints).lower()
    ax = axes_or_new(ax)
    any_bad = any_weak = False
    for knee in ("ck", "rk"):
        for coulomb in (False, True):
            v, c, f, ok = series(records, knee=knee, coulomb=coulomb, constraints=constraints)
            if len(v) == 0:
                continue
            ls, marker = COULOMB_STYLE[coulomb]
            label = f"{knee.upper()}, Coulomb {'on' if coulomb else 'off'}"
            plot_series(ax, v, c, f, ok, KNEE_COLOR[knee], ls, marker, label)
            any_bad |= bool(np.any(~f))
            any_weak |= bool(np.any(f & ~ok))
    if published:
        _published_markers(ax)
    status_proxies(ax, any_bad, any_weak)
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("optimal criterion C [J/m]")
    ax.set_title(f'optimal criterion ("{constraints}" constraints)', fontsize="medium")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize="x-small", ncol=2)
    ax.grid(alpha=0.3)
    return ax


def _coulomb_ratio_references(ax):
    """The study's Coulomb ratios, ~6 at low speed and ~2 at high speed: grey dashed
    lines (gid "reference"), annotated, with a light band between them."""
    lo, hi = PUBLISHED_COULOMB_RATIO["high speed"], PUBLISHED_COULOMB_RATIO["low speed"]
    ax.axhspan(lo, hi, color="0.9", zorder=0)
    for name, y in PUBLISHED_COULOMB_RATIO.items():
        ax.axhline(y, color="0.4", ls="--", lw=1.0, gid="reference", label="_nolegend_")
        ax.annotate(
            f"study: ~{y:g} ({name})", (1.0, y), xycoords=("axes fraction", "data"),
            xytext=(-4, 3), textcoords="offset points", ha="right", fontsize="small",
            color="0.3",
        )  # fmt: skip


def coulomb_ratio_vs_speed(records, ax=None):
    """C(Coulomb on) / C(Coulomb off) against speed [m/s], one line per knee (colour)
    and constraint set (solid "physical", dotted "paper"), from the same records as
    `criterion_vs_speed`, paired at equal speed. Points where either optimum is
    infeasible are crosses (gid "infeasible"), where either did not converge hollow
    markers (gid "not_converged"). Grey dashed reference lines at the
    study's ratios, ~6 at low speed and ~2 at high speed (gid "reference"), with a light
    band between them. Returns the Axes.
    """
    records = check_records(records, _RECORD_KEYS)
    ax = axes_or_new(ax)
    _coulomb_ratio_references(ax)
    any_bad = any_weak = False
    for cset in constraint_sets(records):
        for knee in ("ck", "rk"):
            v, off, on, f, ok = paired_arrays(records, "coulomb", False, True, knee=knee,
                                              constraints=cset)  # fmt: skip
            if len(v) == 0:
                continue
            label = f'{knee.upper()}, "{cset}"'
            ls = SET_STYLE.get(cset, "-.")
            plot_series(ax, v, on / off, f, ok, KNEE_COLOR[knee], ls, "o", label)
            any_bad |= bool(np.any(~f))
            any_weak |= bool(np.any(f & ~ok))
    status_proxies(ax, any_bad, any_weak)
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("C(Coulomb on) / C(Coulomb off)")
    ax.set_title("effect of Coulomb friction", fontsize="medium")
    ax.set_ylim(bottom=min(1.0, ax.get_ylim()[0]))
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return ax


def rk_saving_vs_speed(records, ax=None):
    """RK saving 100 (C_CK - C_RK) / C_CK [%] against speed [m/s], one line per Coulomb
    setting (colour) and constraint set (solid "physical", dotted "paper"), paired at
    equal speed. Crosses where either optimum is infeasible (gid "infeasible"), hollow
    markers where either did not converge (gid "not_converged").
    Horizontal reference lines at the study's average savings, 4.6 % (Coulomb off) and
    4.4 % (on), in the setting's colour (gid "reference"). Returns the Axes.
    """
    records = check_records(records, _RECORD_KEYS)
    ax = axes_or_new(ax)
    ax.axhline(0.0, color="0.5", lw=0.8, label="_nolegend_")
    for coulomb, y in PUBLISHED_RK_SAVING.items():
        ax.axhline(
            y, color=COULOMB_COLOR[coulomb], ls="--", lw=1.0, alpha=0.8, gid="reference",
            label=f"study, Coulomb {'on' if coulomb else 'off'}: {y:g} %",
        )  # fmt: skip
    any_bad = any_weak = False
    for cset in constraint_sets(records):
        for coulomb in (False, True):
            v, ck, rk, f, ok = paired_arrays(records, "knee", "ck", "rk", coulomb=coulomb,
                                             constraints=cset)  # fmt: skip
            if len(v) == 0:
                continue
            label = f'Coulomb {"on" if coulomb else "off"}, "{cset}"'
            ls = SET_STYLE.get(cset, "-.")
            saving = 100.0 * (ck - rk) / ck
            plot_series(ax, v, saving, f, ok, COULOMB_COLOR[coulomb], ls, "o", label)
            any_bad |= bool(np.any(~f))
            any_weak |= bool(np.any(f & ~ok))
    status_proxies(ax, any_bad, any_weak)
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("RK saving 100 (C_CK - C_RK) / C_CK [%]")
    ax.set_title("rolling knees vs revolute knees", fontsize="medium")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return ax
