"""One gait's result as text (`optimize` prints it, `show` reads it back): no JAX."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ._common import UsageError


def load_gait(path: Path) -> dict:
    """The record in an optimize run's gait.json (an object with the record's keys)."""
    try:
        rec = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise UsageError(f"{path}: not a readable gait file ({e})") from None
    need = ("knee", "speed", "coulomb", "constraints", "criterion", "feasible")
    if not isinstance(rec, dict) or any(k not in rec for k in need):
        raise UsageError(f"{path}: not a gait record (it needs the keys {list(need)})")
    return rec


def _num(x, digits: int) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "-"
    return f"{x:.{digits}f}" if math.isfinite(x) else str(x)


def problem_name(rec: dict) -> str:
    knee = str(rec["knee"]).upper()
    if knee == "RK":
        knee += f" (r1 {float(rec['r1']):g} m, r2 {float(rec['r2']):g} m)"
    step = float(rec.get("prescribed_step") or 0.0)
    step = f", step length {step:g} m (prescribed)" if step > 0 else ""
    words = {
        "hip_min": "hip >= {:g} m",
        "hip_max": "hip <= {:g} m",
        "clearance": "clearance {:g} m",
        "clearance_power": "clearance power {:g}",
    }
    step += "".join(
        f", {w.format(float(rec[k]))}" for k, w in words.items() if rec.get(k) is not None
    )  # (a record keeps the limits it was given)
    friction = f"Coulomb {'on' if rec['coulomb'] else 'off'}" + friction_text(rec)
    cons = f"{rec['constraints']} constraints"
    return f"{knee} at {float(rec['speed']):g} m/s, {friction}, {cons}{step}"


def friction_text(rec: dict) -> str:
    """The transmission's friction models a record carries (its friction_* keys, only
    where one is set), as ", transmission mu 0.15 / 0.3, Stribeck 0.8 N m at 0.3 rad/s";
    "" for the study's model."""
    val = {k: float(rec.get(f"friction_{k}") or 0.0)
           for k in ("load", "load_back", "static_excess", "stribeck_speed")}  # fmt: skip
    out = ""
    if val["load"] > 0 or val["load_back"] > 0:
        out += f", transmission mu {val['load']:g} / {val['load_back']:g} (driving / driven)"
    if val["static_excess"] > 0:
        out += f", Stribeck {val['static_excess']:g} N m at {val['stribeck_speed']:g} rad/s"
    return out


def _agreement(rec: dict) -> str:
    if rec.get("n_exact") is not None:  # the exact stage decided (docs/exact.md)
        kkt = rec.get("kkt_residual")
        kkt = "no KKT certificate" if kkt is None else f"KKT residual {float(kkt):.1e}"
        return f" ({rec.get('n_agree')} of {rec['n_exact']} exact solves agree, {kkt})"
    n, of = rec.get("n_agree"), rec.get("n_lineages", rec.get("n_starts"))
    return f" ({n} of {of} searches agree)" if n is not None and of is not None else ""


def gait_lines(rec: dict, saved: str) -> list[str]:
    """The result block: problem, criterion (and the transmission loss, with friction
    models), cost of transport, feasible, converged, the linear drives' ranges, files."""
    conv = rec.get("converged")
    feasible = "yes" if rec["feasible"] else "NO"
    if not rec["feasible"] and rec.get("max_violation") is not None:
        feasible += f" (worst constraint violated by {float(rec['max_violation']):.3g})"
    loss = []  # the transmission's friction, where the record has friction models
    if rec.get("transmission") is not None:
        loss = [f"  transmission loss  {_num(rec['transmission'], 2)} J/m (part of the criterion)"]
    return [
        problem_name(rec),
        f"  criterion          {_num(rec['criterion'], 2)} J/m",
        *loss,
        f"  cost of transport  {_num(rec.get('cost_of_transport'), 3)}",
        f"  feasible           {feasible}",
        f"  converged          {'unknown' if conv is None else 'yes' if conv else 'NO'}"
        f"{_agreement(rec)}",
        *drive_lines(rec.get("drive_ranges") or []),
        f"  saved              {saved}",
    ]


def drive_lines(ranges: list[dict]) -> list[str]:
    """The linear drives' ranges at the optimum (gait.json's `drive_ranges`, written by
    `_commands.drive_ranges`) as the result block's lines."""
    out = []
    for r in ranges:
        lim = r["limits"]
        hi = "inf" if lim["stroke_max"] is None else f"{lim['stroke_max']:.4g}"
        fmax = "none" if lim["force_max"] is None else f"|F| <= {lim['force_max']:.4g} N"
        out += [f"  drive {r['joint']}: stroke {r['stroke'][0]:.4f} to {r['stroke'][1]:.4f} m "
                f"(limits {lim['stroke_min']:.4g} to {hi} m), force {r['force'][0]:.1f} to "
                f"{r['force'][1]:.1f} N (limit: {fmax}), moment arm {r['moment_arm'][0]:.4f} "
                f"to {r['moment_arm'][1]:.4f} m"]  # fmt: skip
    return out


def verdict(rec: dict) -> list[str]:
    """Plain lines for a result that must not be taken as an optimum (exit code 3)."""
    lines = []
    if rec.get("converged") is False:
        lines.append(
            f"NOT CONVERGED: the searches do not confirm this optimum{_agreement(rec)}; it is "
            "the best gait found. Try more --starts, or a --search file with larger budgets."
        )
    if not rec["feasible"]:
        lines.append(
            "INFEASIBLE: the best gait found violates a constraint; it is no walking gait."
        )
    return lines
