"""Results of a study: files on disk (gaits.json, summary.csv, figures, report.md), the key
numbers beside the published ones, and reading a results folder back.

`write_results(out_dir, records, run_info)` is called by the sweep when it ends;
`load_results(out_dir)` and `summarize(records)` serve ``jaxgait show`` and notebooks.

A *record* is one optimised problem, a dict with keys knee ("ck"/"rk"), r1, r2 [m],
coulomb (bool), constraints ("paper"/"physical"), speed [m/s], p (16 floats), criterion
and penalized [J/m], cost_of_transport, feasible (bool), impact_loss_per_m [J/m],
step_length [m], period [s], source, n_evals, spread (min, median, max, n_feasible of the
starts' final criteria). The published numbers are those of MODEL.md section 8.

Every file is written atomically (a temporary file in the same folder, then
`os.replace`), so a reader never sees half a file. Non-finite numbers are written to
gaits.json as Python's json writes them (NaN, Infinity), which `load_results` reads back.
Matplotlib is imported only when figures are drawn, on pyplot-free Figures (no backend
is selected, nothing is shown).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import warnings
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..plots import (
    PUBLISHED_COST_OF_TRANSPORT,
    PUBLISHED_COULOMB_RATIO,
    PUBLISHED_GRAVITY,
    PUBLISHED_RK_SAVING,
    published_criterion,
)

__all__ = [
    "TOTAL_MASS",
    "STUDY_QUOTED_MASS",
    "CSV_COLUMNS",
    "FIGURES",
    "write_results",
    "load_results",
    "summarize",
    "format_summary",
    "find_record",
    "evaluate_record",
    "swing_foot_heights",
    "main_records",
]

TOTAL_MASS = 45.052  # kg: the sum of HYDROID's bodies (MODEL.md 3), used for C / (M g)
STUDY_QUOTED_MASS = 45.36  # kg: the total mass the study quotes
TABLE_SPEED = 1.0  # m/s: the speed of the study's Table I, Fig. 4 and Fig. 5
REFERENCE_RADII = (0.05, 0.05)  # m: the study's rolling-knee radii
SERIES = (("ck", False), ("ck", True), ("rk", False), ("rk", True))
SETS = ("paper", "physical")
SHUFFLE_HEIGHT = 0.005  # m: a swing foot that never rises above this is shuffling

CSV_COLUMNS = (
    "knee", "r1", "r2", "coulomb", "constraints", "speed", "criterion", "cost_of_transport",
    "feasible", "source", "n_evals", "spread_min", "spread_median", "spread_max",
    "n_feasible_starts", "step_length", "period", "impact_loss_per_m",
)  # fmt: skip

FIGURES = {
    "fig3_paper": "fig3_criterion_vs_speed_paper.png",
    "fig3_physical": "fig3_criterion_vs_speed_physical.png",
    "fig4_ck": "fig4_stick_ck_1.0.png",
    "fig4_rk": "fig4_stick_rk_1.0.png",
    "fig5": "fig5_torques_1.0.png",
    "coulomb_ratio": "coulomb_ratio.png",
    "rk_saving": "rk_saving.png",
    "radius_map": "radius_map.png",
}

_REQUIRED = ("knee", "r1", "r2", "coulomb", "constraints", "speed", "criterion", "feasible")


# --------------------------------------------------------------------------------------
# small helpers


def _plain(x):
    """x with numpy / JAX scalars and arrays turned into Python numbers and lists."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, bool | int | float | str) or x is None:
        return x
    if isinstance(x, np.generic):
        return x.item()
    if hasattr(x, "__array__"):
        a = np.asarray(x)
        return a.item() if a.ndim == 0 else a.tolist()
    return x


def _atomic_write(path: Path, data: str | bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder + os.replace."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else data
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


def _f(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _fmt(x, digits: int, suffix: str = "") -> str:
    x = _f(x)
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}{suffix}"


def _onoff(coulomb) -> str:
    return "on" if bool(coulomb) else "off"


def _series_name(knee, coulomb) -> str:
    return f"{str(knee).upper()}, Coulomb {_onoff(coulomb)}"


def _check(records) -> list[dict]:
    out = []
    for i, r in enumerate(records):
        if not isinstance(r, Mapping):
            raise ValueError(f"record {i} is a {type(r).__name__}, not a dict")
        missing = [k for k in _REQUIRED if k not in r]
        if missing:
            raise ValueError(f"record {i} lacks key(s) {missing}")
        out.append(dict(r))
    return out


def _key(r) -> tuple:
    return (
        str(r["knee"]).lower(), round(_f(r["r1"]), 9), round(_f(r["r2"]), 9),
        bool(r["coulomb"]), str(r["constraints"]).lower(), round(_f(r["speed"]), 9),
    )  # fmt: skip


def _better(a, b) -> bool:
    """Whether record a is a better optimum than b (feasible first, then lower C)."""
    ca, cb = _f(a["criterion"]), _f(b["criterion"])
    ca = ca if math.isfinite(ca) else math.inf
    cb = cb if math.isfinite(cb) else math.inf
    return (not bool(a["feasible"]), ca) < (not bool(b["feasible"]), cb)


def _dedup(records) -> list[dict]:
    """One record per problem (the best when a problem appears twice)."""
    best: dict[tuple, dict] = {}
    for r in records:
        k = _key(r)
        if k not in best or _better(r, best[k]):
            best[k] = r
    return list(best.values())


def _rk_pairs(records) -> list[tuple[float, float]]:
    return sorted({(_f(r["r1"]), _f(r["r2"])) for r in records if str(r["knee"]) == "rk"})


def _reference_rk_radii(records) -> tuple[float, float] | None:
    """The RK radii that stand for "RK" in Table I, savings and Fig. 3: the study's
    (0.05, 0.05) when present, else the pair with the most records (smallest on ties)."""
    rk = [(_f(r["r1"]), _f(r["r2"])) for r in records if str(r["knee"]) == "rk"]
    if not rk:
        return None
    for pair in set(rk):
        if np.allclose(pair, REFERENCE_RADII, atol=1e-9):
            return pair
    counts = Counter(rk)
    return min(counts, key=lambda pr: (-counts[pr], pr))


def main_records(records) -> list[dict]:
    """The records of the CK / RK comparison: every CK record and the RK records at the
    reference radii (the study's 0.05 m / 0.05 m when present), one per problem."""
    records = _dedup(_check(records))
    ref = _reference_rk_radii(records)
    return [
        r for r in records
        if str(r["knee"]) == "ck" or (_f(r["r1"]), _f(r["r2"])) == ref
    ]  # fmt: skip


def _select(records, **match) -> list[dict]:
    out = []
    for r in records:
        ok = True
        for k, v in match.items():
            a = r[k]
            if isinstance(v, bool):
                ok &= bool(a) == v
            elif isinstance(v, str):
                ok &= str(a).lower() == v
            else:
                ok &= a == v
        if ok:
            out.append(r)
    return sorted(out, key=lambda r: _f(r["speed"]))


def find_record(records, knee, constraints="physical", coulomb=True, speed=TABLE_SPEED):
    """The record of `knee` ("ck"/"rk"), `constraints`, `coulomb` nearest in speed to
    `speed` [m/s] among the CK / RK comparison records (`main_records`), or None. Ties
    go to the lower speed."""
    rows = _select(main_records(records), knee=knee, constraints=constraints, coulomb=coulomb)
    if not rows:
        return None
    return min(rows, key=lambda r: (abs(_f(r["speed"]) - speed), _f(r["speed"])))


def evaluate_record(record, n_samples: int | None = None, constraints: str | None = None):
    """(robot, ev): the record's gait re-evaluated with `jg.evaluate` (its knee and radii,
    its Coulomb setting, its constraint set unless `constraints` is given), on
    `n_samples` nodes (default `jg.DEFAULT_SAMPLES`)."""
    import jax.numpy as jnp

    import jaxgait as jg

    knee = str(record["knee"])
    robot = jg.hydroid(knee, r1=_f(record["r1"]), r2=_f(record["r2"]))
    act = jg.hydroid_actuators(coulomb=bool(record["coulomb"]))
    p = jnp.asarray(np.asarray(record["p"], dtype=float))
    ev = jg.evaluate(
        robot, act, p, _f(record["speed"]),
        n_samples=int(n_samples or jg.DEFAULT_SAMPLES),
        constraints=constraints or str(record["constraints"]),
    )  # fmt: skip
    return robot, ev


def swing_foot_heights(ev) -> dict[str, float]:
    """Swing-foot heights [m] of an evaluated gait, from `ev.psi[:, 5:7]` (swing heel and
    toe z): `min` the minimum over all samples of the lower of the two (about 0: the foot
    lifts off at t = 0 and lands at T), `min_mid` that minimum over 0.1 T <= t <= 0.9 T,
    `peak` the largest height of the lower point over the step (how high the whole foot
    is lifted), `mid` the lower point's height at the sample nearest T / 2."""
    t = np.asarray(ev.t, dtype=float)
    s = t / t[-1] if t[-1] > 0 else t
    low = np.asarray(ev.psi, dtype=float)[:, 5:7].min(axis=1)
    mid = (s >= 0.1) & (s <= 0.9)
    return {
        "min": float(low.min()),
        "min_mid": float(low[mid].min()) if mid.any() else float(low.min()),
        "peak": float(low.max()),
        "mid": float(low[np.argmin(np.abs(s - 0.5))]),
    }


# --------------------------------------------------------------------------------------
# summary


def _point(r) -> dict[str, Any]:
    return {
        "speed": _f(r["speed"]),
        "criterion": _f(r["criterion"]),
        "cost_of_transport": _f(r.get("cost_of_transport", math.nan)),
        "feasible": bool(r["feasible"]),
        "step_length": _f(r.get("step_length", math.nan)),
        "period": _f(r.get("period", math.nan)),
        "impact_loss_per_m": _f(r.get("impact_loss_per_m", math.nan)),
        "source": str(r.get("source", "")),
        "n_evals": r.get("n_evals"),
    }


def _paired(records, key, a, b, **match):
    """[(speed, record with key=a, record with key=b)] at the speeds where both exist."""
    ra = {_f(r["speed"]): r for r in _select(records, **{key: a}, **match)}
    rb = {_f(r["speed"]): r for r in _select(records, **{key: b}, **match)}
    return [(v, ra[v], rb[v]) for v in sorted(set(ra) & set(rb))]


def _mean(xs) -> float:
    xs = [x for x in xs if math.isfinite(x)]
    return float(np.mean(xs)) if xs else math.nan


def summarize(records) -> dict[str, Any]:
    """The key numbers of a study beside the published ones (a JSON-friendly dict).

    Keys: n_records, n_feasible, rk_radii (the RK radii compared with CK), speeds;
    table1: one entry per series (knee, coulomb) with published_cost_of_transport,
    published_criterion (J/m, = published cost of transport x 45.052 x 9.81) and, per
    constraint set ("paper", "physical"), the record nearest 1 m/s (speed, criterion,
    cost_of_transport, feasible, step_length, period, impact_loss_per_m, source) or None;
    rk_saving: per (coulomb, constraints), the RK saving 100 (C_CK - C_RK) / C_CK [%] at
    each common speed, its mean over all of them (`mean`, `n`) and over those where both
    optima are feasible (`mean_feasible`, `n_feasible`), and `published` (4.6 / 4.4);
    coulomb_ratio: per (knee, constraints), C(on) / C(off) at the lowest and the highest
    common speed, beside the published ~6 and ~2; infeasible: the infeasible problems;
    cheapest_paper: the paper-set record of lowest criterion (feasible ones first);
    radius_pairs: the distinct RK (r1, r2) pairs.
    """
    records = _dedup(_check(records))
    main = main_records(records)
    ref = _reference_rk_radii(records)
    out: dict[str, Any] = {
        "n_records": len(records),
        "n_feasible": sum(bool(r["feasible"]) for r in records),
        "rk_radii": list(ref) if ref else None,
        "speeds": sorted({_f(r["speed"]) for r in records}),
        "table_speed": TABLE_SPEED,
    }
    table = []
    for knee, coulomb in SERIES:
        row: dict[str, Any] = {
            "knee": knee,
            "coulomb": coulomb,
            "published_cost_of_transport": PUBLISHED_COST_OF_TRANSPORT[(knee, coulomb)],
            "published_criterion": published_criterion(knee, coulomb),
        }
        for cset in SETS:
            r = find_record(main, knee, cset, coulomb)
            row[cset] = _point(r) if r is not None else None
        table.append(row)
    out["table1"] = table

    savings = []
    for cset in SETS:
        for coulomb in (False, True):
            pairs = _paired(main, "knee", "ck", "rk", coulomb=coulomb, constraints=cset)
            if not pairs:
                continue
            per = [
                {
                    "speed": v,
                    "saving": 100.0 * (_f(ck["criterion"]) - _f(rk["criterion"]))
                    / _f(ck["criterion"]),
                    "feasible": bool(ck["feasible"]) and bool(rk["feasible"]),
                }
                for v, ck, rk in pairs
            ]  # fmt: skip
            good = [x["saving"] for x in per if x["feasible"]]
            savings.append({
                "coulomb": coulomb,
                "constraints": cset,
                "mean": _mean(x["saving"] for x in per),
                "n": len(per),
                "mean_feasible": _mean(good),
                "n_feasible": len(good),
                "min": min(x["saving"] for x in per),
                "max": max(x["saving"] for x in per),
                "published": PUBLISHED_RK_SAVING[coulomb],
                "per_speed": per,
            })  # fmt: skip
    out["rk_saving"] = savings

    ratios = []
    for cset in SETS:
        for knee in ("ck", "rk"):
            pairs = _paired(main, "coulomb", False, True, knee=knee, constraints=cset)
            if not pairs:
                continue
            (v0, off0, on0), (v1, off1, on1) = pairs[0], pairs[-1]
            ratios.append({
                "knee": knee,
                "constraints": cset,
                "low_speed": v0,
                "low": _f(on0["criterion"]) / _f(off0["criterion"]),
                "low_feasible": bool(on0["feasible"]) and bool(off0["feasible"]),
                "high_speed": v1,
                "high": _f(on1["criterion"]) / _f(off1["criterion"]),
                "high_feasible": bool(on1["feasible"]) and bool(off1["feasible"]),
                "published_low": PUBLISHED_COULOMB_RATIO["low speed"],
                "published_high": PUBLISHED_COULOMB_RATIO["high speed"],
            })  # fmt: skip
    out["coulomb_ratio"] = ratios

    out["infeasible"] = [
        {k: _plain(r.get(k)) for k in
         ("knee", "r1", "r2", "coulomb", "constraints", "speed", "criterion", "penalized",
          "source")}
        for r in sorted(records, key=_key) if not bool(r["feasible"])
    ]  # fmt: skip

    paper = [r for r in records if str(r["constraints"]) == "paper"]
    if paper:
        best = paper[0]
        for r in paper[1:]:
            if _better(r, best):
                best = r
        out["cheapest_paper"] = {
            "knee": str(best["knee"]), "r1": _f(best["r1"]), "r2": _f(best["r2"]),
            "coulomb": bool(best["coulomb"]), **_point(best),
        }  # fmt: skip
    else:
        out["cheapest_paper"] = None
    out["radius_pairs"] = [list(pr) for pr in _rk_pairs(records)]
    return out


def format_summary(summary: Mapping[str, Any]) -> str:
    """A plain-text rendering of `summarize`'s dict (Table I, savings, ratios)."""
    lines = [f"{summary['n_records']} gaits, {summary['n_feasible']} feasible"]
    lines.append("cost of transport near 1 m/s (published / paper / physical):")
    for row in summary["table1"]:
        vals = []
        for cset in SETS:
            pt = row[cset]
            vals.append("-" if pt is None else _fmt(pt["cost_of_transport"], 3)
                        + ("" if pt["feasible"] else "*"))  # fmt: skip
        lines.append(
            f"  {_series_name(row['knee'], row['coulomb']):18s} "
            f"{row['published_cost_of_transport']:.3f} / {vals[0]} / {vals[1]}"
        )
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
    lines.append(f"{len(summary['infeasible'])} infeasible (* in the table)")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# reading


def load_results(out_dir) -> tuple[list[dict], dict]:
    """(records, run_info) from `out_dir`/gaits.json, the records as written (each with
    its seed and jaxgait_version). FileNotFoundError when the file is missing,
    ValueError when it is not valid JSON or lacks "run" / "records"."""
    path = Path(out_dir) / "gaits.json"
    if not path.is_file():
        raise FileNotFoundError(f"no results file {str(path)!r} (run the study first)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict) or "run" not in data or "records" not in data:
        raise ValueError(f'{path}: expected an object with keys "run" and "records"')
    records, run_info = data["records"], data["run"]
    if not isinstance(records, list) or not isinstance(run_info, dict):
        raise ValueError(f'{path}: "records" must be a list and "run" an object')
    try:
        _check(records)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e
    return records, run_info


# --------------------------------------------------------------------------------------
# writing


def _csv_text(records) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in records:
        spread = r.get("spread") or {}
        row = dict(r)
        row.update({
            "spread_min": spread.get("min"), "spread_median": spread.get("median"),
            "spread_max": spread.get("max"), "n_feasible_starts": spread.get("n_feasible"),
        })  # fmt: skip
        w.writerow(["" if row.get(c) is None else _plain(row.get(c)) for c in CSV_COLUMNS])
    return buf.getvalue()


def _figure(figsize, ncols=1):
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    axs = fig.subplots(1, ncols, squeeze=False)[0]
    return fig, list(axs)


class _Gaits:
    """Re-evaluated gaits (robot, ev) of records, evaluated once each."""

    def __init__(self, n_samples):
        self.n_samples = n_samples
        self._cache: dict[tuple, tuple] = {}

    def get(self, record, constraints=None):
        k = (_key(record), constraints)
        if k not in self._cache:
            self._cache[k] = evaluate_record(record, self.n_samples, constraints)
        return self._cache[k]


def _draw_figures(out_dir: Path, records, gaits: _Gaits):
    """Draw every figure whose data is present; return ({name: file}, {name: reason})."""
    from .. import plots

    main = main_records(records)
    written: dict[str, str] = {}
    skipped: dict[str, str] = {}

    def attempt(name, make):
        try:
            reason = make(out_dir / FIGURES[name])
        except Exception as e:  # a figure must not cost the run its report
            reason = f"failed: {type(e).__name__}: {e}"
            warnings.warn(f"{FIGURES[name]} not written: {reason}", RuntimeWarning, stacklevel=3)
        if reason:
            skipped[name] = reason
        else:
            written[name] = FIGURES[name]

    for cset in SETS:

        def fig3(path, cset=cset):
            rows = _select(main, constraints=cset)
            if not rows:
                return f'no records of the "{cset}" constraint set'
            fig, (ax,) = _figure((6.4, 4.2))
            plots.criterion_vs_speed(rows, constraints=cset, ax=ax)
            plots.save(fig, path)

        attempt(f"fig3_{cset}", fig3)

    recs = {k: find_record(main, k, "physical", True) for k in ("ck", "rk")}
    recs = {k: r for k, r in recs.items() if r is not None}
    evs = {}  # the gaits re-evaluated without error, for Fig. 5
    for knee in ("ck", "rk"):

        def fig4(path, knee=knee):
            if knee not in recs:
                return f'no {knee.upper()} record of the "physical" set with Coulomb on'
            robot, ev = gaits.get(recs[knee])
            evs[knee] = (recs[knee], ev)
            fig, (ax,) = _figure((8.0, 4.6))
            plots.stick_diagram(robot, ev, ax=ax)
            plots.save(fig, path)

        attempt(f"fig4_{knee}", fig4)

    def fig5(path):
        if not recs:
            return 'no record of the "physical" set with Coulomb on'
        if not evs:
            return "the gaits could not be re-evaluated (see Fig. 4)"
        fig, axs = _figure((6.0 * len(evs), 4.2), ncols=len(evs))
        for ax, (knee, (rec, ev)) in zip(axs, evs.items(), strict=True):
            plots.torque_profiles(ev, ax=ax)
            ax.set_title(f"{knee.upper()}, v = {_f(rec['speed']):g} m/s, Coulomb on, "
                         '"physical"', fontsize="medium")  # fmt: skip
        plots.save(fig, path)

    attempt("fig5", fig5)

    def coulomb_ratio(path):
        if not any(
            _paired(main, "coulomb", False, True, knee=k, constraints=c)
            for k in ("ck", "rk") for c in SETS
        ):  # fmt: skip
            return "no speed with both Coulomb off and on for one knee and constraint set"
        fig, (ax,) = _figure((6.4, 4.2))
        plots.coulomb_ratio_vs_speed(main, ax=ax)
        plots.save(fig, path)

    attempt("coulomb_ratio", coulomb_ratio)

    def rk_saving(path):
        if not any(
            _paired(main, "knee", "ck", "rk", coulomb=cl, constraints=c)
            for cl in (False, True) for c in SETS
        ):  # fmt: skip
            return "no speed with both CK and RK for one Coulomb setting and constraint set"
        fig, (ax,) = _figure((6.4, 4.2))
        plots.rk_saving_vs_speed(main, ax=ax)
        plots.save(fig, path)

    attempt("rk_saving", rk_saving)

    if len(_rk_pairs(records)) >= 2:

        def radius(path):
            rows, label = _radius_subset(records)
            speeds = sorted({_f(r["speed"]) for r in rows})
            ncol = min(len(speeds), 3)
            nrow = -(-len(speeds) // ncol)
            from matplotlib.figure import Figure

            fig = Figure(figsize=(4.6 * ncol, 3.9 * nrow), layout="constrained")
            axs = list(fig.subplots(nrow, ncol, squeeze=False).ravel())
            for extra in axs[len(speeds) :]:
                extra.set_visible(False)
            plots.radius_map(rows, ax=axs[: len(speeds)])
            fig.suptitle(f"criterion over the knee radii ({label})")
            plots.save(fig, path)

        attempt("radius_map", radius)
    return written, skipped


def _radius_subset(records):
    """The records of the radius map: one constraint set and Coulomb setting (preferring
    "physical" and Coulomb on), all knees and radii. Returns (records, label)."""
    combos = {(str(r["constraints"]), bool(r["coulomb"])) for r in records}
    for cset, coulomb in (("physical", True), ("physical", False), ("paper", True),
                          ("paper", False)):  # fmt: skip
        if (cset, coulomb) in combos:
            rows = _select(records, constraints=cset, coulomb=coulomb)
            rows = [{**r, "r1": 0.0, "r2": 0.0} if str(r["knee"]) == "ck" else r for r in rows]
            return rows, f'"{cset}" constraints, Coulomb {_onoff(coulomb)}'
    raise ValueError("no records")


def write_results(out_dir, records, run_info) -> dict[str, Any]:
    """Write a study's results into `out_dir` (created if needed), each file atomically:

    gaits.json ({"run": run_info, "records": [record + seed + jaxgait_version]}),
    summary.csv (one row per record, columns `CSV_COLUMNS`), the figures of `FIGURES`
    whose data is present (Fig. 4 / 5 re-evaluate the gaits nearest 1 m/s of the
    "physical" set with Coulomb on, with the run's n_samples), and report.md. A figure
    whose data is absent is skipped and the report says why. Returns {"files": [names
    written], "skipped": {figure: reason}, "summary": summarize(records)}.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run_info = _plain(dict(run_info))
    records = _check([_plain(dict(r)) for r in records])
    stored = [
        {**r, "seed": run_info.get("seed"), "jaxgait_version": run_info.get("jaxgait_version")}
        for r in records
    ]
    _atomic_write(
        out / "gaits.json", json.dumps({"run": run_info, "records": stored}, indent=1, default=str)
    )
    _atomic_write(out / "summary.csv", _csv_text(records))
    files = ["gaits.json", "summary.csv"]

    settings = run_info.get("settings") or {}
    gaits = _Gaits(settings.get("n_samples"))
    summary = summarize(records) if records else None
    if records:
        written, skipped = _draw_figures(out, records, gaits)
    else:
        written, skipped = {}, {name: "no records" for name in FIGURES}
    files += list(written.values())
    text = _report_text(records, run_info, summary, written, skipped, gaits)
    _atomic_write(out / "report.md", text)
    files.append("report.md")
    return {"files": files, "skipped": skipped, "summary": summary}


# --------------------------------------------------------------------------------------
# report.md


def _settings_line(settings: Mapping[str, Any]) -> str:
    parts = []
    if "knees" in settings:
        parts.append("knees " + "/".join(str(k).upper() for k in settings["knees"]))
    if settings.get("radii"):
        parts.append(f"{len(settings['radii'])} radius pairs")
    elif "r1" in settings:
        parts.append(f"RK radii r1 = {settings['r1']:g} m, r2 = {settings.get('r2', 0):g} m")
    if "coulomb" in settings:
        parts.append("Coulomb " + "/".join(_onoff(c) for c in settings["coulomb"]))
    if "constraints" in settings:
        parts.append("constraints " + "/".join(str(c) for c in settings["constraints"]))
    sp = settings.get("speeds")
    if sp:
        parts.append(f"{len(sp)} speeds {min(sp):g}-{max(sp):g} m/s")
    for k, label in (("starts", "starts"), ("start_spread", "start spread"),
                     ("n_samples", "samples"), ("max_evals", "max evals")):  # fmt: skip
        if k in settings:
            parts.append(f"{label} {settings[k]}")
    flags = [k for k in ("adaptive", "continuation", "refine") if settings.get(k)]
    if flags:
        parts.append("with " + ", ".join(flags))
    return "; ".join(parts) if parts else "(no settings recorded)"


def _md_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def _cell(pt, key, digits) -> str:
    if pt is None:
        return "-"
    s = _fmt(pt[key], digits)
    return s if pt["feasible"] else s + " (infeasible)"


def _table1(summary) -> list[str]:
    rows = []
    for row in summary["table1"]:
        rows.append([
            _series_name(row["knee"], row["coulomb"]),
            f"{row['published_cost_of_transport']:.3f}",
            _cell(row["paper"], "cost_of_transport", 3),
            _cell(row["physical"], "cost_of_transport", 3),
            f"{row['published_criterion']:.1f}",
            _cell(row["paper"], "criterion", 1),
            _cell(row["physical"], "criterion", 1),
        ])  # fmt: skip
    lines = _md_table(
        ["series", "published CoT", 'jaxgait "paper" CoT', 'jaxgait "physical" CoT',
         "published C [J/m]", '"paper" C [J/m]', '"physical" C [J/m]'],
        rows,
    )  # fmt: skip
    off = sorted({
        pt["speed"] for row in summary["table1"] for pt in (row["paper"], row["physical"])
        if pt is not None and abs(pt["speed"] - TABLE_SPEED) > 1e-9
    })  # fmt: skip
    if off:
        lines += ["", f"(1 m/s is not among the run's speeds: the nearest speed, "
                      f"{', '.join(f'{v:g}' for v in off)} m/s, is shown.)"]  # fmt: skip
    return lines


def _detail_table(summary) -> list[str]:
    rows = []
    for row in summary["table1"]:
        for cset in SETS:
            pt = row[cset]
            if pt is None:
                continue
            rows.append([
                _series_name(row["knee"], row["coulomb"]), cset, f"{pt['speed']:g}",
                _fmt(pt["step_length"], 3), _fmt(pt["period"], 3),
                _fmt(pt["impact_loss_per_m"], 1), "yes" if pt["feasible"] else "**no**",
                pt["source"] or "-", pt["n_evals"] if pt["n_evals"] is not None else "-",
            ])  # fmt: skip
    return _md_table(
        ["series", "set", "v [m/s]", "L [m]", "T [s]", "impact loss [J/m]", "feasible",
         "source", "evals"],
        rows,
    )  # fmt: skip


def _savings_table(summary) -> list[str]:
    rows = []
    for s in summary["rk_saving"]:
        rows.append([
            f"Coulomb {_onoff(s['coulomb'])}", s["constraints"], _fmt(s["mean"], 2, " %"),
            s["n"], _fmt(s["mean_feasible"], 2, " %"), s["n_feasible"],
            f"{_fmt(s['min'], 2)} to {_fmt(s['max'], 2)} %", f"{s['published']:g} %",
        ])  # fmt: skip
    return _md_table(
        ["friction", "set", "mean saving (all speeds)", "speeds", "mean (both feasible)",
         "speeds", "range", "published"],
        rows,
    )  # fmt: skip


def _ratio_table(summary) -> list[str]:
    rows = []
    for c in summary["coulomb_ratio"]:
        rows.append([
            c["knee"].upper(), c["constraints"],
            f"{_fmt(c['low'], 2)} at {c['low_speed']:g} m/s"
            + ("" if c["low_feasible"] else " (infeasible)"),
            f"{_fmt(c['high'], 2)} at {c['high_speed']:g} m/s"
            + ("" if c["high_feasible"] else " (infeasible)"),
            f"~{c['published_low']:g} / ~{c['published_high']:g}",
        ])  # fmt: skip
    return _md_table(
        ["knee", "set", "C_on / C_off, lowest speed", "C_on / C_off, highest speed",
         "published (low / high)"],
        rows,
    )  # fmt: skip


def _infeasible_section(summary, n) -> list[str]:
    bad = summary["infeasible"]
    if not bad:
        if n == 1:
            return ["The one gait is feasible on the dense resampling."]
        return [f"All {n} gaits feasible on the dense resampling."]
    lines = [f"{len(bad)} of {n} optima are **infeasible** on the dense resampling "
             "(kept in every table and figure, marked with crosses):", ""]  # fmt: skip
    rows = [
        [str(b["knee"]).upper(), f"{_f(b['r1']):g}, {_f(b['r2']):g}",
         _onoff(b["coulomb"]), b["constraints"], f"{_f(b['speed']):g}",
         _fmt(b["criterion"], 2), _fmt(b["penalized"], 2), b["source"] or "-"]
        for b in bad
    ]  # fmt: skip
    return lines + _md_table(
        ["knee", "r1, r2 [m]", "Coulomb", "set", "v [m/s]", "C [J/m]", "C_E [J/m]", "source"],
        rows,
    )  # fmt: skip


def _ratio_words(x: float) -> str:
    """x = published / jaxgait, in words relative to the study."""
    if not math.isfinite(x) or x <= 0:
        return "n/a"
    if x >= 1:
        return f"{x:.2f}x below the study's"
    return f"{1 / x:.2f}x above the study's"


def _span(values, digits: int, unit: str = "") -> str:
    """'a to b' (or 'a' when they agree to the digits shown), with a unit."""
    a, b = _fmt(min(values), digits), _fmt(max(values), digits)
    return f"{a}{unit}" if a == b else f"{a} to {b}{unit}"


def _at_table_speed(summary) -> str:
    """'at 1 m/s', or 'near 1 m/s (at 0.8 m/s)' when the run lacks 1 m/s."""
    speeds = sorted({
        pt["speed"] for row in summary["table1"] for pt in (row["paper"], row["physical"])
        if pt is not None
    })  # fmt: skip
    if all(abs(v - TABLE_SPEED) < 1e-9 for v in speeds):
        return f"at {TABLE_SPEED:g} m/s"
    return f"near {TABLE_SPEED:g} m/s (at {', '.join(f'{v:g}' for v in speeds)} m/s)"


def _cost_factors(t1, cset) -> dict[str, float]:
    """{series: published cost of transport / jaxgait's} near 1 m/s, for one set."""
    f = {}
    for row in t1:
        pt = row[cset]
        if pt is None:
            continue
        cot = pt["cost_of_transport"]
        if math.isfinite(cot) and cot > 0:
            f[_series_name(row["knee"], row["coulomb"])] = row["published_cost_of_transport"] / cot
    return f


def _paper_paragraphs(records, summary, gaits: _Gaits) -> list[str]:
    out = []
    fp = _cost_factors(summary["table1"], "paper")
    at = _at_table_speed(summary)
    if fp:
        lo, hi = min(fp.values()), max(fp.values())
        each = "; ".join(f"{k} {_ratio_words(v)}" for k, v in fp.items())
        if lo > 1.5:
            head = (f"jaxgait's optima {at} are {_span([lo, hi], 1)} times cheaper than "
                    "the study's")  # fmt: skip
        elif 0.9 <= lo and hi <= 1.1:
            dev = 100 * max(abs(lo - 1), abs(hi - 1))
            head = f"jaxgait's optima {at} agree with the study's within {dev:.0f} %"
        else:
            head = f"jaxgait's optima {at} compare with the study's as follows"
        out.append(f'**"paper" set.** {head} (cost of transport: {each}).')
    cp = summary.get("cheapest_paper")
    if cp is None:
        return out
    rec = next(r for r in records if _key(r) == _key({**cp, "constraints": "paper"}))
    try:
        _, ev = gaits.get(rec, "paper")
        h = swing_foot_heights(ev)
    except Exception as e:  # the report must still be written
        out.append(f"(The cheapest paper-set gait could not be re-evaluated: {e}.)")
        return out
    cadence = 1.0 / cp["period"] if cp["period"] > 0 else math.nan
    text = (
        f"The cheapest paper-set gait of the run ({_series_name(cp['knee'], cp['coulomb'])}, "
        f"{'feasible' if cp['feasible'] else 'infeasible'}) walks at {cp['speed']:g} m/s "
        f"with steps of L = {_fmt(cp['step_length'], 3)} m every T = "
        f"{_fmt(cp['period'], 3)} s ({_fmt(cadence, 1)} steps/s) for C = "
        f"{_fmt(cp['criterion'], 1)} J/m (cost of transport "
        f"{_fmt(cp['cost_of_transport'], 3)}). The lower point of its swing foot (heel or "
        f"toe) rises at most {1e3 * h['peak']:.3g} mm above the ground; it is "
        f"{1e3 * h['mid']:.3g} mm high at mid-step and at least {1e3 * h['min_mid']:.3g} mm "
        "between 0.1 T and 0.9 T (it leaves and meets the ground, 0 mm, at t = 0 and T). "
    )
    if h["peak"] < SHUFFLE_HEIGHT:
        text += (
            "This is a shuffling gait: the study's constraints (Psi6, Psi7 >= 0: swing heel "
            "and toe not below the ground) let the foot skim the floor, and short, quick, "
            "nearly straight-legged steps cost far less than a normal walk. The study's "
            "numbers are those of a local search started from a normal walking gait, not "
            "optima of the problem as written (MODEL.md 7b)."
        )
    else:
        text += (f"It lifts the foot by more than {1e3 * SHUFFLE_HEIGHT:g} mm, so it is not a "
                 "shuffling gait.")  # fmt: skip
    out.append(text)
    return out


def _physical_paragraph(summary) -> str | None:
    t1 = summary["table1"]
    fx = _cost_factors(t1, "physical")
    if not fx:
        return None
    lo, hi = min(fx.values()), max(fx.values())
    each = "; ".join(f"{k} {_ratio_words(v)}" for k, v in fx.items())
    at = _at_table_speed(summary)
    text = (
        '**"physical" set.** It adds what a real gait needs and the study did not state: '
        "swing-foot clearance (heel and toe above the envelope 0.02 m (4 s (1 - s))^2, 2 cm at "
        "mid-step), no slip in the single support (|Fx| <= 0.8 Fz), and impact conditions "
        "at landing (the impulse pushes up, does not slip, and its centre of pressure lies "
        f"within the landing sole). {at[0].upper() + at[1:]} its optima are: {each} (cost of "
        "transport)."
    )
    fp = _cost_factors(t1, "paper")
    common = [k for k in fx if k in fp]
    if common:
        g = [fp[k] / fx[k] for k in common]  # C_physical / C_paper
        text += f" The added constraints raise the optimum {_span(g, 2)} times over the paper set."
    if lo > 1.1:
        text += (" Even so these optima lie below the study's: the search finds gaits that "
                 "clear the ground, do not slip and land on the sole, yet cost less than the "
                 "study's local optimum.")  # fmt: skip
    elif hi < 0.9:
        text += (" They cost more than the study's gaits, which had to satisfy the paper "
                 "constraints only.")  # fmt: skip
    elif 0.9 <= lo and hi <= 1.1:
        text += " They are close to the study's."
    imp = [(row["physical"]["impact_loss_per_m"], row["physical"]["criterion"])
           for row in t1 if row["physical"] is not None]  # fmt: skip
    imp = [(a, b) for a, b in imp if math.isfinite(a) and math.isfinite(b) and b > 0]
    if imp:
        text += (
            " C counts the actuators' losses only, as in the study; the kinetic energy lost "
            "at each landing, which the motors must put back, is "
            f"{_span([a for a, _ in imp], 1)} J/m {at} ({_span([a / b for a, b in imp], 2)} "
            "times C) and is not charged, so the optimum may favour hard landings."
        )
    return text


def _differences(records, summary, run_info, gaits: _Gaits) -> list[str]:
    """The "where and why" paragraphs, generated from the numbers."""
    out = _paper_paragraphs(records, summary, gaits)
    phys = _physical_paragraph(summary)
    if phys:
        out.append(phys)
    if summary["rk_saving"]:
        parts = []
        for s in summary["rk_saving"]:
            d = s["mean"] - s["published"]
            parts.append(
                f"Coulomb {_onoff(s['coulomb'])}, {s['constraints']}: {_fmt(s['mean'], 2)} % "
                f"over {s['n']} speeds against {s['published']:g} % "
                f"({'+' if d >= 0 else ''}{_fmt(d, 2)} points)"
            )
        neg = [s for s in summary["rk_saving"] if s["mean"] < 0]
        out.append(
            "**RK saving.** " + "; ".join(parts) + "."
            + (" RK is on average costlier than CK in " + ", ".join(
                f"{s['constraints']} / Coulomb {_onoff(s['coulomb'])}" for s in neg) + "."
               if neg else "")
        )  # fmt: skip
    if summary["coulomb_ratio"]:
        parts = [
            f"{c['knee'].upper()}, {c['constraints']}: {_fmt(c['low'], 2)} at "
            f"{c['low_speed']:g} m/s, {_fmt(c['high'], 2)} at {c['high_speed']:g} m/s"
            for c in summary["coulomb_ratio"]
        ]
        c0 = summary["coulomb_ratio"][0]
        falling = [c for c in summary["coulomb_ratio"] if c["high"] < c["low"]]
        trend = (
            "as in the study, the ratio falls with speed in every series"
            if len(falling) == len(summary["coulomb_ratio"])
            else f"the ratio falls with speed in {len(falling)} of "
            f"{len(summary['coulomb_ratio'])} series (the study: it falls)"
        )
        out.append(
            f"**Coulomb ratio** C(on) / C(off), against the study's ~{c0['published_low']:g} "
            f"at low and ~{c0['published_high']:g} at high speed: "
            + "; ".join(parts)
            + "; "
            + trend
            + "."
        )
    settings = run_info.get("settings") or {}
    sources = Counter(str(r.get("source", "?")) for r in records)
    wide = 0
    for r in records:
        sp = r.get("spread") or {}
        a, b = _f(sp.get("min")), _f(sp.get("max"))
        if math.isfinite(a) and math.isfinite(b) and a > 0 and (b - a) / a > 0.05:
            wide += 1
    evals = [int(r["n_evals"]) for r in records if r.get("n_evals") is not None]
    text = (
        f"**Local optima.** Each optimum is the best of {settings.get('starts', 'several')} "
        "local searches (Nelder-Mead from perturbed starting gaits"
        + (", continuation from the neighbouring speed" if settings.get("continuation") else "")
        + (", then a gradient refinement" if settings.get("refine") else "")
        + "); nothing guarantees a global optimum, for jaxgait or for the study. "
        f"Best gait found by: {', '.join(f'{k} {v}' for k, v in sorted(sources.items()))}. "
        f"In {wide} of {len(records)} problems the starts' final criteria differ by more "
        "than 5 % (best to worst), a sign of several local optima."
    )
    if evals:
        text += f" Criterion evaluations per problem: median {int(np.median(evals))}."
    out.append(text)
    return out


def _report_text(records, run_info, summary, written, skipped, gaits) -> str:
    import jaxgait as jg

    settings = run_info.get("settings") or {}
    mass = _f(run_info.get("total_mass", TOTAL_MASS))
    name = settings.get("name", "study")
    wall = _f(run_info.get("wall_time_s"))
    lines = [
        f"# jaxgait study: {name}",
        "",
        f"Run {run_info.get('started', '?')} to {run_info.get('finished', '?')}, wall time "
        f"{_fmt(wall, 0, ' s')}, jaxgait {run_info.get('jaxgait_version', jg.__version__)}, "
        f"seed {run_info.get('seed', '?')}, machine {run_info.get('machine', '?')}.",
        "",
        f"Settings: {_settings_line(settings)}.",
        "",
    ]
    if not records:
        lines += ["No records: nothing was optimised.", ""]
        return "\n".join(lines)
    n = len(_dedup(records))
    rk = summary["rk_radii"]
    lines += [
        "## Table I: cost of transport at 1 m/s",
        "",
        "Cost of transport C / (M g) with M = "
        f"{mass:.3f} kg (the sum of HYDROID's bodies), g = {PUBLISHED_GRAVITY} m/s^2; the "
        f"study quotes M = {STUDY_QUOTED_MASS} kg (with it, jaxgait's costs of transport "
        f"would be {100 * (1 - mass / STUDY_QUOTED_MASS):.1f} % lower). The published "
        f"criterion is the published cost of transport x {mass:.3f} kg x g. RK: r1 = "
        + (f"{rk[0]:g} m, r2 = {rk[1]:g} m." if rk else "(no RK records).")
        + " (infeasible) marks an optimum that violates a constraint.",
        "",
        *_table1(summary),
        "",
        "The gaits of Table I:",
        "",
        *_detail_table(summary),
        "",
        "## RK saving over speeds",
        "",
        "Mean over the speeds of 100 (C_CK - C_RK) / C_CK, against the study's 4.6 % "
        "(Coulomb off) and 4.4 % (Coulomb on).",
        "",
        *(_savings_table(summary) if summary["rk_saving"] else ["(no speed with both knees)"]),
        "",
        "## Coulomb ratio",
        "",
        "C(Coulomb on) / C(Coulomb off) at the lowest and the highest speed, against the "
        "study's ~6 (low speed) and ~2 (high speed).",
        "",
        *(_ratio_table(summary) if summary["coulomb_ratio"]
          else ["(no speed with both Coulomb settings)"]),
        "",
        "## Feasibility",
        "",
        *_infeasible_section(summary, n),
        "",
    ]  # fmt: skip
    if len(summary["radius_pairs"]) >= 2:
        lines += ["## Radius study", "", *_radius_section(records), ""]
    lines += ["## Figures", ""]
    captions = {
        "fig3_paper": 'Fig. 3, optimal criterion vs speed, "paper" constraints',
        "fig3_physical": 'Fig. 3, optimal criterion vs speed, "physical" constraints',
        "fig4_ck": 'Fig. 4, CK gait near 1 m/s ("physical", Coulomb on)',
        "fig4_rk": 'Fig. 4, RK gait near 1 m/s ("physical", Coulomb on)',
        "fig5": 'Fig. 5, joint torques near 1 m/s ("physical", Coulomb on)',
        "coulomb_ratio": "Coulomb ratio vs speed",
        "rk_saving": "RK saving vs speed",
        "radius_map": "criterion over the knee radii",
    }
    for key, file in written.items():
        lines += [f"![{captions[key]}]({file})", ""]
    relevant = {k: v for k, v in skipped.items()
                if k != "radius_map" or len(summary["radius_pairs"]) >= 2}  # fmt: skip
    if relevant:
        lines += ["Figures not drawn:", ""]
        lines += [f"- `{FIGURES[k]}`: {why}" for k, why in relevant.items()]
        lines.append("")
    lines += ["## Where and why jaxgait differs from the study", ""]
    for para in _differences(_dedup(records), summary, run_info, gaits):
        lines += [para, ""]
    return "\n".join(lines)


def _radius_section(records) -> list[str]:
    rows_all, label = _radius_subset(_dedup(records))
    lines = [f"Best feasible radii per speed ({label}); CK is r1 = r2 = 0.", ""]
    rows = []
    for v in sorted({_f(r["speed"]) for r in rows_all}):
        at = [r for r in rows_all if _f(r["speed"]) == v]
        good = [r for r in at if bool(r["feasible"])]
        ck = [r for r in at if str(r["knee"]) == "ck"]
        ck_c = _f(ck[0]["criterion"]) if ck else math.nan
        if good:
            b = min(good, key=lambda r: _f(r["criterion"]))
            saving = 100 * (ck_c - _f(b["criterion"])) / ck_c if ck else math.nan
            rows.append([f"{v:g}", f"{_f(b['r1']):g}", f"{_f(b['r2']):g}",
                         _fmt(b["criterion"], 1), _fmt(ck_c, 1), _fmt(saving, 2, " %"),
                         f"{len(good)} / {len(at)}"])  # fmt: skip
        else:
            rows.append([f"{v:g}", "-", "-", "-", _fmt(ck_c, 1), "-", f"0 / {len(at)}"])
    return lines + _md_table(
        ["v [m/s]", "best r1 [m]", "best r2 [m]", "C [J/m]", "CK C [J/m]", "saving vs CK",
         "feasible"],
        rows,
    )  # fmt: skip
