"""The report's "where and why jaxgait differs from the study" paragraphs, written from
the numbers of `summarize` (docs/model.md §7b and §8): the paper set's shuffling optima, what the
"physical" set adds, the RK saving, the Coulomb ratio, and how far to trust the optima.
"""

from __future__ import annotations

import math

import numpy as np

from .records import swing_foot_heights
from .text import fmt, onoff, span

__all__ = ["differences", "SHUFFLE_HEIGHT"]

SHUFFLE_HEIGHT = 0.005  # m: a swing foot that never rises above this is shuffling
TABLE_SPEED = 1.0  # m/s


def _series_name(knee, coulomb) -> str:
    return f"{str(knee).upper()}, Coulomb {onoff(coulomb)}"


def _ratio_words(x: float) -> str:
    """x = published / jaxgait, in words relative to the study."""
    if not math.isfinite(x) or x <= 0:
        return "n/a"
    if x >= 1:
        return f"{x:.2f}x below the study's"
    return f"{1 / x:.2f}x above the study's"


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


def _paper_head(summary) -> list[str]:
    fp = _cost_factors(summary["table1"], "paper")
    if not fp:
        return []
    at = _at_table_speed(summary)
    lo, hi = min(fp.values()), max(fp.values())
    each = "; ".join(f"{k} {_ratio_words(v)}" for k, v in fp.items())
    if lo > 1.5:
        head = f"jaxgait's optima {at} are {span([lo, hi], 1)} times cheaper than the study's"
    elif 0.9 <= lo and hi <= 1.1:
        dev = 100 * max(abs(lo - 1), abs(hi - 1))
        head = f"jaxgait's optima {at} agree with the study's within {dev:.0f} %"
    else:
        head = f"jaxgait's optima {at} compare with the study's as follows"
    return [f'**"paper" set.** {head} (cost of transport: {each}).']


def _cheapest_paper(records, summary, gaits) -> str | None:
    cp = summary.get("cheapest_paper")
    if cp is None:
        return None
    rec = next(r for r in records if r.constraints == "paper" and r.knee == cp["knee"]
               and r.radii == (cp["r1"], cp["r2"]) and r.coulomb == cp["coulomb"]
               and r.speed == cp["speed"])  # fmt: skip
    try:
        _, ev = gaits.get(rec, "paper")
        h = swing_foot_heights(ev)
    except Exception as e:  # the report must still be written
        return f"(The cheapest paper-set gait could not be re-evaluated: {e}.)"
    cadence = 1.0 / cp["period"] if cp["period"] > 0 else math.nan
    text = (
        f"The cheapest paper-set gait of the run ({_series_name(cp['knee'], cp['coulomb'])}, "
        f"{'feasible' if cp['feasible'] else 'infeasible'}"
        f"{'' if cp['converged'] else ', not converged'}) walks at {cp['speed']:g} m/s "
        f"with steps of L = {fmt(cp['step_length'], 3)} m every T = "
        f"{fmt(cp['period'], 3)} s ({fmt(cadence, 1)} steps/s) for C = "
        f"{fmt(cp['criterion'], 1)} J/m (cost of transport "
        f"{fmt(cp['cost_of_transport'], 3)}). The lower point of its swing foot (heel or "
        f"toe) rises at most {1e3 * h['peak']:.3g} mm above the ground; it is "
        f"{1e3 * h['mid']:.3g} mm high at mid-step and at least {1e3 * h['min_mid']:.3g} mm "
        "between 0.1 T and 0.9 T (it leaves and meets the ground, 0 mm, at t = 0 and T). "
    )
    if h["peak"] < SHUFFLE_HEIGHT:
        return text + (
            "This is a shuffling gait: the study's constraints (Psi6, Psi7 >= 0: swing heel "
            "and toe not below the ground) let the foot skim the floor, and short, quick, "
            "nearly straight-legged steps cost far less than a normal walk. The study's "
            "numbers are those of a local search started from a normal walking gait, not "
            "optima of the problem as written (docs/model.md §7b)."
        )
    return text + (f"It lifts the foot by more than {1e3 * SHUFFLE_HEIGHT:g} mm, so it is not "
                   "a shuffling gait.")  # fmt: skip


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
        text += f" The added constraints raise the optimum {span(g, 2)} times over the paper set."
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
            f"{span([a for a, _ in imp], 1)} J/m {at} ({span([a / b for a, b in imp], 2)} "
            "times C) and is not charged, so the optimum may favour hard landings."
        )
    return text


def _saving_paragraph(summary) -> str | None:
    if not summary["rk_saving"]:
        return None
    parts = []
    for s in summary["rk_saving"]:
        d = s["mean"] - s["published"]
        parts.append(
            f"Coulomb {onoff(s['coulomb'])}, {s['constraints']}: {fmt(s['mean'], 2)} % "
            f"over {s['n']} speeds against {s['published']:g} % "
            f"({'+' if d >= 0 else ''}{fmt(d, 2)} points)"
        )
    neg = [s for s in summary["rk_saving"] if s["mean"] < 0]
    text = "**RK saving.** " + "; ".join(parts) + "."
    if neg:
        text += " RK is on average costlier than CK in " + ", ".join(
            f"{s['constraints']} / Coulomb {onoff(s['coulomb'])}" for s in neg) + "."  # fmt: skip
    return text


def _ratio_paragraph(summary) -> str | None:
    ratios = summary["coulomb_ratio"]
    if not ratios:
        return None
    parts = [
        f"{c['knee'].upper()}, {c['constraints']}: {fmt(c['low'], 2)} at "
        f"{c['low_speed']:g} m/s, {fmt(c['high'], 2)} at {c['high_speed']:g} m/s"
        for c in ratios
    ]
    falling = [c for c in ratios if c["high"] < c["low"]]
    trend = (
        "as in the study, the ratio falls with speed in every series"
        if len(falling) == len(ratios)
        else f"the ratio falls with speed in {len(falling)} of {len(ratios)} series "
        "(the study: it falls)"
    )
    return (f"**Coulomb ratio** C(on) / C(off), against the study's "
            f"~{ratios[0]['published_low']:g} at low and ~{ratios[0]['published_high']:g} at "
            "high speed: " + "; ".join(parts) + "; " + trend + ".")  # fmt: skip


def _trust_paragraph(records, summary, run_info) -> str:
    settings = run_info.get("settings") or {}
    n = len(records)
    wide = sum(1 for r in records if r.spread and r.spread.relative_width > 0.05)
    evals = [r.n_evals for r in records if r.n_evals is not None]
    stages = ", ".join(f"{k} {v}" for k, v in summary["stages"].items())
    text = (
        f"**Local optima.** Each gait is the best of {settings.get('starts', 'several')} "
        "or more local searches (independent lineages of Nelder-Mead searches, restarted, "
        "and seeded from related problems' gaits); nothing guarantees a global optimum, for "
        f"jaxgait or for the study. Best gait found by stage: {stages}. "
        f"{summary['n_converged']} of {n} problems converged (3 or more lineages within 1 % "
        "of the best and less than 0.1 % gained in the last restart round); dominance "
        f"violations: {summary['dominance']['n']}. In {wide} of {n} problems the "
        "lineages' final criteria differ by more than 5 % (best to worst), a sign of several "
        "local optima."
    )
    if evals:
        text += f" Criterion evaluations per problem: median {int(np.median(evals))}."
    return text


def differences(records, summary, run_info, gaits) -> list[str]:
    """The "where and why" paragraphs. `records`: deduplicated GaitRecords; `gaits`: a
    GaitCache (the cheapest paper-set gait is re-evaluated to measure its swing foot)."""
    out = _paper_head(summary)
    for para in (
        _cheapest_paper(records, summary, gaits),
        _physical_paragraph(summary),
        _saving_paragraph(summary),
        _ratio_paragraph(summary),
        _trust_paragraph(records, summary, run_info),
    ):
        if para:
            out.append(para)
    return out
