"""Study records as the study figures read them: checked dicts, series over speed (one
knee / Coulomb setting / constraint set), pairs of series at equal speed, and a series
drawn with its feasible, not-converged and infeasible points told apart."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def as_mapping(r) -> Mapping:
    """A record as a Mapping: dicts as they are, objects with `to_dict` (the study's
    GaitRecord) through it."""
    if isinstance(r, Mapping):
        return r
    if hasattr(r, "to_dict"):
        return r.to_dict()
    raise ValueError(f"a record must be a dict or have to_dict(), got {type(r).__name__}")


def check_records(records, keys) -> list[Mapping]:
    """The records as Mappings; a ValueError when there are none or one lacks a key."""
    out = []
    for i, r in enumerate(records):
        r = as_mapping(r)
        missing = [k for k in keys if k not in r]
        if missing:
            raise ValueError(f"record {i} lacks key(s) {missing}; needs {list(keys)}")
        out.append(r)
    if not out:
        raise ValueError("records is empty")
    return out


def converged(r) -> bool:
    """Whether a record is a converged optimum: converged is True (a record without the
    key counts as not converged) and its gait is not the stored start."""
    return r.get("converged") is True and r.get("source") != "start"


def _matches(a, b) -> bool:
    """Whether a record's value a is the wanted b (strings lower-cased, flags as bool)."""
    if isinstance(b, str):
        return str(a).lower() == b
    if isinstance(b, bool):
        return bool(a) == b
    return a == b


def series(records, **match):
    """Sorted (speed, criterion, feasible, converged) arrays of the records matching
    `match`."""
    rows = [r for r in records if all(_matches(r[k], v) for k, v in match.items())]
    rows.sort(key=lambda r: float(r["speed"]))
    v = np.array([float(r["speed"]) for r in rows])
    c = np.array([float(r["criterion"]) for r in rows])
    f = np.array([bool(r["feasible"]) for r in rows], dtype=bool)
    ok = np.array([converged(r) for r in rows], dtype=bool)
    return v, c, f, ok


def paired_arrays(records, key, a, b, **match):
    """Speeds where both records (key = a) and (key = b) exist under `match`, with their
    criteria, joint feasibility and joint convergence."""
    va, ca, fa, oka = series(records, **{key: a}, **match)
    vb, cb, fb, okb = series(records, **{key: b}, **match)
    common = np.intersect1d(va, vb)
    ia, ib = np.searchsorted(va, common), np.searchsorted(vb, common)
    return common, ca[ia], cb[ib], fa[ia] & fb[ib], oka[ia] & okb[ib]


def constraint_sets(records) -> list[str]:
    """The records' constraint sets, "physical" first."""
    names = sorted({str(r["constraints"]).lower() for r in records})
    return sorted(names, key=lambda s: s != "physical")


def plot_series(ax, x, y, feas, conv, color, ls, marker, label):
    """A series: a line through its feasible points, filled markers at the converged
    ones, hollow markers at the feasible ones that did not converge (gid
    "not_converged"), crosses at the infeasible ones (gid "infeasible"), never hidden."""
    ax.plot(x[feas], y[feas], ls=ls, marker=marker, color=color, label=label, ms=5,
            markevery=[bool(m) for m in conv[feas]])  # fmt: skip
    weak = feas & ~conv
    if np.any(weak):
        ax.plot(
            x[weak], y[weak], ls="none", marker=marker, ms=6, mfc="white", mec=color,
            mew=1.4, gid="not_converged", label="_nolegend_",
        )  # fmt: skip
    if np.any(~feas):
        ax.plot(
            x[~feas], y[~feas], ls="none", marker="x", color=color, ms=7, mew=1.6,
            gid="infeasible", label="_nolegend_",
        )  # fmt: skip


def status_proxies(ax, any_bad: bool, any_weak: bool):
    """Legend entries for the infeasible and the not-converged markers."""
    if any_weak:
        ax.plot([], [], ls="none", marker="o", mfc="white", mec="0.4", mew=1.4,
                label="not converged")  # fmt: skip
    if any_bad:
        ax.plot([], [], ls="none", marker="x", color="0.3", mew=1.6, label="infeasible")
