"""The key numbers of a study, beside the published ones (docs/model.md §8), as one JSON-friendly
dict: Table I, the RK saving and the Coulomb ratio per speed with bands from the agreeing
lineages, convergence, and the dominance check.

Dominance: Coulomb friction only adds a non-negative cost, so for every knee, constraint
set and speed the optimum with Coulomb on cannot lie below the optimum with it off; the
"physical" set only adds constraints to the "paper" set, so its optimum cannot lie below
the paper one. A pair that breaks either (beyond `DOMINANCE_TOL`) shows that the search
missed a better gait of the cheaper problem. An infeasible problem's optimum counts as
+inf (`GaitRecord.optimum`).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..plots import (
    PUBLISHED_COST_OF_TRANSPORT,
    PUBLISHED_COULOMB_RATIO,
    PUBLISHED_RK_SAVING,
    published_criterion,
)
from .problems import ORDERED, dominance_pairs
from .records import (
    SERIES,
    SETS,
    TABLE_SPEED,
    GaitRecord,
    dedup,
    find_record,
    main_records,
    paired,
    reference_rk_radii,
    rk_pairs,
    to_plain,
)
from .text import fmt as _fmt
from .text import num as _num
from .text import onoff as _onoff

__all__ = ["summarize", "format_summary", "dominance", "DOMINANCE_TOL"]

DOMINANCE_TOL = 1e-3  # relative: a violation is C*(off) > (1 + tol) C*(on), or paper over physical


def _mean(xs) -> float:
    xs = [x for x in xs if math.isfinite(x)]
    return float(np.mean(xs)) if xs else math.nan


def _band(fn: Callable[[float, float], float], ra, rb) -> list[float] | None:
    """[min, max] of fn over the corners of the ranges ra x rb (None when a range is
    unknown or a value is not finite)."""
    if ra is None or rb is None:
        return None
    vals = [fn(a, b) for a in ra for b in rb]
    if not all(math.isfinite(v) for v in vals):
        return None
    return [min(vals), max(vals)]


def _saving(ck: float, rk: float) -> float:
    return 100.0 * (ck - rk) / ck if ck != 0 else math.nan


def _ratio(off: float, on: float) -> float:
    return on / off if off != 0 else math.nan


def _table_point(r: GaitRecord) -> dict[str, Any]:
    return {
        "speed": r.speed, "criterion": r.criterion,
        "cost_of_transport": _num(r.cost_of_transport), "feasible": r.feasible,
        "step_length": _num(r.step_length), "period": _num(r.period),
        "impact_loss_per_m": _num(r.impact_loss_per_m), "source": r.source or "",
        "n_evals": r.n_evals, "n_agree": r.n_agree, "converged": r.converged,
        "last_improvement": _num(r.last_improvement),
        "agree_range": None if r.agree_range is None else list(r.agree_range),
        "electrical": _electrical_point(r),
    }  # fmt: skip


def _electrical_point(r: GaitRecord) -> dict[str, Any] | None:
    """C_imp* of the record's problem (its `electrical` entry) beside C* and the C
    optimum's own C_imp = C* + its impact loss per metre; None without the entry."""
    e = r.electrical
    if not e:
        return None
    at_c = _num(e.get("at_c_optimum", r.criterion + _num(r.impact_loss_per_m)))
    return {
        "criterion": _num(e.get("criterion")), "criterion_C": _num(e.get("criterion_C")),
        "impact_loss_per_m": _num(e.get("impact_loss_per_m")),
        "feasible": bool(e.get("feasible")), "converged": e.get("converged") is True,
        "kkt_residual": _num(e.get("kkt_residual")), "at_c_optimum": at_c,
        "impact_share": 100.0 * _num(e.get("impact_loss_per_m")) / _num(e.get("criterion")),
    }  # fmt: skip


def _problem(r: GaitRecord) -> dict[str, Any]:
    return {"knee": r.knee, "r1": r.r1, "r2": r.r2, "coulomb": r.coulomb,
            "constraints": r.constraints, "speed": r.speed}  # fmt: skip


def _table1(main) -> list[dict[str, Any]]:
    table = []
    for knee, coulomb in SERIES:
        row: dict[str, Any] = {
            "knee": knee, "coulomb": coulomb,
            "published_cost_of_transport": PUBLISHED_COST_OF_TRANSPORT[(knee, coulomb)],
            "published_criterion": published_criterion(knee, coulomb),
        }  # fmt: skip
        for cset in SETS:
            r = find_record(main, knee, cset, coulomb)
            row[cset] = _table_point(r) if r is not None else None
        table.append(row)
    return table


def _rk_saving(main) -> list[dict[str, Any]]:
    out = []
    for cset in SETS:
        for coulomb in (False, True):
            pairs = paired(main, "knee", "ck", "rk", coulomb=coulomb, constraints=cset)
            if not pairs:
                continue
            per = [{
                "speed": v, "saving": _saving(ck.criterion, rk.criterion),
                "band": _band(_saving, ck.agree_range, rk.agree_range),
                "feasible": ck.feasible and rk.feasible,
                "converged": ck.is_converged and rk.is_converged,
            } for v, ck, rk in pairs]  # fmt: skip
            good = [x["saving"] for x in per if x["feasible"]]
            conv = [x["saving"] for x in per if x["feasible"] and x["converged"]]
            out.append({
                "coulomb": coulomb, "constraints": cset,
                "mean": _mean(x["saving"] for x in per), "n": len(per),
                "mean_feasible": _mean(good), "n_feasible": len(good),
                "mean_converged": _mean(conv), "n_converged": len(conv),
                "min": min(x["saving"] for x in per), "max": max(x["saving"] for x in per),
                "published": PUBLISHED_RK_SAVING[coulomb], "per_speed": per,
            })  # fmt: skip
    return out


def _coulomb_ratio(main) -> list[dict[str, Any]]:
    out = []
    for cset in SETS:
        for knee in ("ck", "rk"):
            pairs = paired(main, "coulomb", False, True, knee=knee, constraints=cset)
            if not pairs:
                continue
            per = [{
                "speed": v, "ratio": _ratio(off.criterion, on.criterion),
                "band": _band(_ratio, off.agree_range, on.agree_range),
                "feasible": off.feasible and on.feasible,
                "converged": off.is_converged and on.is_converged,
            } for v, off, on in pairs]  # fmt: skip
            lo, hi = per[0], per[-1]
            out.append({
                "knee": knee, "constraints": cset,
                "low_speed": lo["speed"], "low": lo["ratio"], "low_feasible": lo["feasible"],
                "high_speed": hi["speed"], "high": hi["ratio"],
                "high_feasible": hi["feasible"],
                "published_low": PUBLISHED_COULOMB_RATIO["low speed"],
                "published_high": PUBLISHED_COULOMB_RATIO["high speed"],
                "per_speed": per,
            })  # fmt: skip
    return out


def _c_value(r: GaitRecord) -> tuple[float, bool]:
    return r.criterion, r.feasible


def _e_value(r: GaitRecord) -> tuple[float, bool] | None:
    e = r.electrical
    return (_num(e.get("criterion")), bool(e.get("feasible"))) if e else None


def dominance(records, tol: float = DOMINANCE_TOL) -> dict[str, Any]:
    """The dominance check over every pair of problems that `problems.dominance_pairs`
    orders (Coulomb on vs off, physical vs paper, a prescribed step vs the free one), for
    C* and, where records carry it, for C_imp* (kinds prefixed "electrical "), and C_imp* >= C*
    of each problem ("electrical >= C"): {"n" (violations), "n_pairs" (pairs checked),
    "tolerance", "violations": [{"kind", the higher problem's fields, "expected_higher"
    and "lower" (criterion, feasible), "deficit" [%]}]}. An infeasible optimum counts as
    +inf."""
    recs = sorted(dedup(records), key=lambda r: r.key)
    pairs = []  # (kind, the record expected higher, its (value, feasible), the lower's)
    name = electrical_name(recs)
    for prefix, value in (("", _c_value), ("electrical ", _e_value)):
        valued = [r for r in recs if value(r) is not None]
        kinds = ORDERED[name] if prefix else None  # (what this criterion's optima obey)
        pairs += [(prefix + kind, hi, value(hi), value(lo))
                  for kind, hi, lo in dominance_pairs(valued)
                  if kinds is None or kind in kinds]  # fmt: skip
    if name == "C_imp":  # (C + an impact loss >= 0 under the same constraints)
        pairs += [("electrical >= C", r, _e_value(r), _c_value(r)) for r in recs if r.electrical]
    violations = []
    for kind, hi, (c_hi, f_hi), (c_lo, f_lo) in pairs:
        o_hi, o_lo = (c_hi if f_hi else math.inf), (c_lo if f_lo else math.inf)
        if o_lo > o_hi * (1.0 + tol):  # as the runner counts them
            violations.append({
                "kind": kind, **_problem(hi),
                "expected_higher": {"criterion": c_hi, "feasible": f_hi},
                "lower": {"criterion": c_lo, "feasible": f_lo},
                "deficit": 100.0 * (o_lo - o_hi) / o_lo if math.isfinite(o_lo) else math.inf,
            })  # fmt: skip
    return {"n": len(violations), "n_pairs": len(pairs), "tolerance": tol,
            "violations": violations}  # fmt: skip


def _convergence(records: list[GaitRecord], run_info: Mapping[str, Any]) -> dict[str, Any]:
    not_conv = [{
        **_problem(r), "criterion": r.criterion, "feasible": r.feasible,
        "n_agree": r.n_agree, "n_lineages": r.n_lineages or r.n_starts,
        "converged": r.converged,
        "last_improvement": _num(r.last_improvement), "source": r.source or "",
        "n_exact": r.n_exact, "kkt_residual": r.kkt_residual,
    } for r in sorted(records, key=lambda r: r.key) if not r.is_converged]  # fmt: skip
    return {
        "n_converged": sum(r.is_converged for r in records),
        "n_unknown": sum(r.converged is None for r in records),
        "n_exact_records": sum(r.n_exact is not None for r in records),
        "n_certified": sum(bool(r.certified) for r in records),
        "not_converged": not_conv,
        "stages": dict(sorted(Counter(r.source or "?" for r in records).items())),
        "run_n_converged": run_info.get("n_converged"),
        "run_stages": to_plain(run_info.get("stages")),
    }


def _cheapest_paper(records) -> dict[str, Any] | None:
    paper = [r for r in records if r.constraints == "paper"]
    if not paper:
        return None
    best = paper[0]
    for r in paper[1:]:
        if r.better_than(best):
            best = r
    return {"knee": best.knee, "r1": best.r1, "r2": best.r2, "coulomb": best.coulomb,
            **_table_point(best)}  # fmt: skip


def summarize(records, run_info: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The key numbers of a study beside the published ones (a JSON-friendly dict).

    `records`: GaitRecords or gaits.json dicts; `run_info` (optional): the run's
    information, whose dominance_violations / n_converged / stages are reported beside
    the ones computed here. Keys: n_records, n_feasible, n_converged, n_unknown
    (records without convergence evidence), not_converged (the problems that did not
    converge, or whose convergence is unknown), stages (the stage that found each best
    gait: counts), rk_radii, speeds, table_speed; table1: per series (knee, coulomb) the
    published cost of transport and criterion [J/m] and, per constraint set, the record
    nearest 1 m/s (speed, criterion, cost_of_transport, feasible, step_length, period,
    impact_loss_per_m, source, n_evals, n_agree, converged, agree_range) or None;
    rk_saving: per (coulomb, constraints) the saving 100 (C_CK - C_RK) / C_CK [%] per
    speed with its band (from the agreeing lineages' ranges, or None), means over all,
    feasible, and feasible-and-converged speeds, and the published 4.6 / 4.4 %;
    coulomb_ratio: per (knee, constraints) C(on) / C(off) per speed with bands, at the
    lowest and the highest speed beside the published ~6 and ~2; dominance (see
    `dominance`, plus "run": the run's own count or None); infeasible; cheapest_paper;
    radius_pairs; electrical: counts of the records with a C_imp* optimum (n), certified
    and converged, and the problems whose C_imp* did not converge.
    """
    run_info = run_info or {}
    records = dedup(records)
    main = main_records(records)
    ref = reference_rk_radii(records)
    dom = dominance(records)
    dom["run"] = run_info.get("dominance_violations")
    return {
        "n_records": len(records),
        "n_feasible": sum(r.feasible for r in records),
        **_convergence(records, run_info),
        "rk_radii": list(ref) if ref else None,
        "speeds": sorted({r.speed for r in records}),
        "table_speed": TABLE_SPEED,
        "table1": _table1(main),
        "rk_saving": _rk_saving(main),
        "coulomb_ratio": _coulomb_ratio(main),
        "dominance": dom,
        "infeasible": _infeasible(records),
        "cheapest_paper": _cheapest_paper(records),
        "electrical": _electrical(records),
        "radius_pairs": [list(pr) for pr in rk_pairs(records)],
    }


def _infeasible(records) -> list[dict[str, Any]]:
    """The infeasible records, by problem: what they minimised and how far they miss."""
    return [
        {
            **_problem(r),
            "criterion": r.criterion,
            "penalized": _num(r.penalized),
            "max_violation": _num(r.max_violation),
            "source": r.source or "",
        }
        for r in sorted(records, key=lambda r: r.key)
        if not r.feasible
    ]


def electrical_name(records) -> str:
    """The criterion the records' electrical entries hold ("C_imp" unless they say)."""
    names = {r.electrical.get("criterion_name", "C_imp") for r in records if r.electrical}
    return names.pop() if len(names) == 1 else "C_imp"


def _electrical(records) -> dict[str, Any]:
    """Counts of the records with an electrical optimum (C_imp* or the criterion named),
    certified and converged, the problems whose optimum did not converge, its name."""
    ordered = sorted(records, key=lambda r: r.key)
    name = electrical_name(records)
    return {
        **({"name": name} if name != "C_imp" else {}),  # (C_imp's summary as before)
        "n": sum(bool(r.electrical) for r in records),
        "n_certified": sum(bool(r.electrical and r.electrical.get("certified")) for r in records),
        "n_converged": sum(bool(r.electrical and r.electrical.get("converged")) for r in records),
        "not_converged": [
            _problem(r) for r in ordered if r.electrical and not r.electrical.get("converged")
        ],
    }


def format_summary(summary: Mapping[str, Any]) -> str:
    """A plain-text rendering of `summarize`'s dict (convergence, Table I, savings,
    ratios, dominance)."""
    n = summary["n_records"]
    n_bad = n - summary["n_converged"]
    lines = [f"{n} gaits, {summary['n_feasible']} feasible, {summary['n_converged']} converged"
             + (f" -- NOT CONVERGED: {n_bad} of {n}" if n_bad else "")]  # fmt: skip
    lines.append("cost of transport near 1 m/s (published / paper / physical; "
                 "* infeasible, ? not converged):")  # fmt: skip
    for row in summary["table1"]:
        vals = []
        for cset in SETS:
            pt = row[cset]
            if pt is None:
                vals.append("-")
                continue
            mark = ("" if pt["feasible"] else "*") + ("" if pt["converged"] else "?")
            vals.append(_fmt(pt["cost_of_transport"], 3) + mark)
        name = f"{row['knee'].upper()}, Coulomb {_onoff(row['coulomb'])}"
        lines.append(f"  {name:18s} {row['published_cost_of_transport']:.3f} / "
                     f"{vals[0]} / {vals[1]}")  # fmt: skip
    for s in summary["rk_saving"]:
        lines.append(
            f"RK saving, Coulomb {_onoff(s['coulomb'])}, {s['constraints']}: "
            f"{_fmt(s['mean'], 2, ' %')} over {s['n']} speeds (published {s['published']} %)"
        )
    for c in summary["coulomb_ratio"]:
        lines.append(
            f"Coulomb ratio {c['knee'].upper()}, {c['constraints']}: "
            f"{_fmt(c['low'], 2)} at {c['low_speed']:g} m/s, "
            f"{_fmt(c['high'], 2)} at {c['high_speed']:g} m/s (published ~6, ~2)"
        )
    dom = summary["dominance"]
    lines.append(f"dominance violations: {dom['n']} of {dom['n_pairs']} pairs"
                 + ("" if dom["run"] is None else f" (the run reported {dom['run']})"))  # fmt: skip
    lines.append(f"{len(summary['infeasible'])} infeasible (* in the table)")
    return "\n".join(lines)
