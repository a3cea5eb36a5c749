"""report.md: a study's results as a Markdown report, generated from `summarize`'s numbers.

The title says "not converged: k of n problems" whenever a problem's search did not
converge (or carries no evidence that it did), and every table marks such entries, so a
stalled search is never read as an optimum. Sections: convergence (the list of problems
that did not converge, the stages that found the best gaits), the dominance check,
Table I (with the impact loss per metre beside the criterion) and its gaits, the RK saving
and the Coulomb ratio per speed with bands from the agreeing lineages, feasibility, the
radius study (when several RK radii were run), the figures, and where and why jaxgait
differs from the published study (`discussion`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .config import friction_on
from .discussion import differences
from .figures import CAPTIONS, FIGURE_SAMPLES, FIGURES, radius_subset
from .records import SETS, TABLE_SPEED, dedup
from .summary import DOMINANCE_TOL
from .text import band, fmt, md_table, num, onoff, supply_section

__all__ = ["report_text", "title"]

TOTAL_MASS = 45.052  # kg: the sum of HYDROID's bodies (docs/model.md §3), used for C / (M g)
STUDY_QUOTED_MASS = 45.36  # kg: the total mass the study quotes
GRAVITY = 9.81  # m/s^2
NOT_CONVERGED = "(not converged)"
JOINT_SHORT = ("sa", "sk", "sh", "wh", "wk", "wa")


def title(name: str, summary: Mapping[str, Any] | None) -> str:
    """The report's first line: "# Friction study", with " — not converged: k of n
    problems" when any problem did not converge."""
    words = str(name).replace("_", " ").strip() or "study"
    head = f"# {words[0].upper()}{words[1:]}"
    if summary is None:
        return head
    n = summary["n_records"]
    k = n - summary["n_converged"]
    return f"{head} — not converged: {k} of {n} problems" if k else head


def _settings_line(settings: Mapping[str, Any]) -> str:
    parts = []
    if "knees" in settings:
        parts.append("knees " + "/".join(str(k).upper() for k in settings["knees"]))
    if settings.get("radii"):
        parts.append(f"{len(settings['radii'])} radius pairs")
    elif "r1" in settings:
        parts.append(f"RK radii r1 = {settings['r1']:g} m, r2 = {settings.get('r2', 0):g} m")
    if "coulomb" in settings:
        parts.append("Coulomb " + "/".join(onoff(c) for c in settings["coulomb"]))
    if "constraints" in settings:
        parts.append("constraints " + "/".join(str(c) for c in settings["constraints"]))
    sp = settings.get("speeds")
    if isinstance(sp, list | tuple) and sp:
        parts.append(f"{len(sp)} speeds {min(sp):g}-{max(sp):g} m/s")
    for k, label in (("starts", "starts"), ("start_spread", "start spread"),
                     ("n_samples", "samples"), ("max_evals", "max evals")):  # fmt: skip
        if k in settings:
            parts.append(f"{label} {settings[k]}")
    flags = [k for k in ("adaptive", "continuation", "refine") if settings.get(k)]
    if flags:
        parts.append("with " + ", ".join(flags))
    return "; ".join(parts) if parts else "(no settings recorded)"


def friction_line(settings: Mapping[str, Any], records=()) -> str | None:
    """The report's line on the transmission's friction models (docs/friction.md) that
    the study's settings set, with the range of the optima's transmission loss among
    `records` (GaitRecords); None for the study's model."""
    if not friction_on(settings):
        return None
    mu, back = num(settings.get("friction_load")), num(settings.get("friction_load_back"))
    excess = num(settings.get("friction_static_excess"))
    parts = []
    if mu > 0 or back > 0:
        parts.append(f"load-dependent, mu = {mu:g} driving and mu_back = {back:g} driven")
    if excess > 0:
        vs = num(settings.get("friction_stribeck_speed"))
        parts.append(f"Stribeck, Cst - Cs = {excess:g} N m and v_s = {vs:g} rad/s")
    text = ("Transmission friction (docs/friction.md; every joint alike, part of C): "
            + "; ".join(parts))  # fmt: skip
    loss = [float(r.extra["transmission"]) for r in records
            if r.extra.get("transmission") is not None]  # fmt: skip
    if loss:
        text += f"; its loss at the optima {min(loss):.3g} to {max(loss):.3g} J/m"
    return text + "."


def drives_line(settings: Mapping[str, Any]) -> str | None:
    """The report's line on the study's linear drives (settings' `drives`, docs/drives.md),
    None without any."""
    drives = settings.get("drives") or []
    if not drives:
        return None

    def limits(d):
        lo, hi, f = d.get("stroke_min") or 0.0, d.get("stroke_max"), d.get("force_max")
        out = [f"stroke {lo:g} to {'inf' if hi is None else f'{hi:g}'} m"] if lo or hi else []
        return out + ([f"|F| <= {f:g} N"] if f is not None else [])

    parts = [", ".join([f"{d['joint']}: {d['base']} ({d['base_point'][0]:g}, "
                        f"{d['base_point'][1]:g}) m to {d['tip']} ({d['tip_point'][0]:g}, "
                        f"{d['tip_point'][1]:g}) m, kJ_lin {d['joule']:g} W/N^2, Cs_lin "
                        f"{d.get('coulomb', 0.0):g} N, Fv_lin {d.get('viscous', 0.0):g} N s/m",
                        *limits(d)]) for d in drives]  # fmt: skip
    return "Linear drives (docs/drives.md; their limits are constraints): " + "; ".join(parts) + "."


def _problem_cells(b) -> list[str]:
    return [b["knee"].upper(), f"{num(b['r1']):g}, {num(b['r2']):g}", b["constraints"],
            onoff(b["coulomb"]), f"{num(b['speed']):g}"]  # fmt: skip


# --------------------------------------------------------------------------------------
# convergence and dominance


def _convergence_section(summary) -> list[str]:
    n, k = summary["n_records"], summary["n_converged"]
    stages = ", ".join(f"{s} {c}" for s, c in summary["stages"].items())
    if summary.get("n_exact_records"):
        lines = [
            f"{k} of {n} problems converged: the exact-constraint solve's optimum is "
            "certified (feasible on any grid: the 2,001-sample check refined between its "
            "samples; KKT residual <= 1e-6) and at least 3 exact solves from distinct "
            "search results ended within 1 % of it. "
            f"{summary['n_certified']} of {n} optima are certified. The stage that found "
            f"each best gait: {stages}.",
        ]
    else:
        lines = [
            f"{k} of {n} problems converged: at least 3 independent lineages ended within "
            "1 % of the best criterion, and the last restart round improved the best by "
            f"less than 0.1 %. The stage that found each best gait: {stages}.",
        ]
    if summary.get("run_n_converged") is not None and summary["run_n_converged"] != k:
        lines[0] += f" (The run itself counted {summary['run_n_converged']} converged.)"
    bad = summary["not_converged"]
    if not bad:
        return lines
    unknown = summary["n_unknown"]
    lines += ["", f"**{len(bad)} problems did not converge**: their entries below are the "
              f"best gaits found, not optima, and are marked {NOT_CONVERGED}."]  # fmt: skip
    if unknown:
        lines[-1] += (f" {unknown} of them carry no convergence evidence (records written "
                      "before the search recorded it) and count as not converged.")  # fmt: skip

    def agreeing(b):
        of = b.get("n_exact") if b.get("n_exact") is not None else b["n_lineages"]
        return (
            "?" if b["n_agree"] is None else f"{b['n_agree']}" + ("" if of is None else f" of {of}")
        )

    kkt = lambda b: "-" if b.get("kkt_residual") is None else f"{b['kkt_residual']:.1e}"
    rows = [
        [*_problem_cells(b), fmt(b["criterion"], 2) + ("" if b["feasible"] else " (infeasible)"),
         agreeing(b), kkt(b), fmt(100 * num(b["last_improvement"]), 3, " %"),
         b["source"] or "-"]
        for b in bad
    ]  # fmt: skip
    return lines + ["", *md_table(
        ["knee", "r1, r2 [m]", "set", "Coulomb", "v [m/s]", "C [J/m]", "solves agreeing",
         "KKT residual", "search's last improvement", "source"], rows)]  # fmt: skip


SENS_ROWS = (
    [(f"Cs {j}", "Cs", k, "J/m per N m") for k, j in enumerate(JOINT_SHORT)]
    + [(f"Fv {j}", "Fv", k, "J/m per N m s") for k, j in enumerate(JOINT_SHORT)]
    + [(f"kJ {j}", "kJ", k, "J/m per W/(N m)^2") for k, j in enumerate(JOINT_SHORT)]
    + [(f"mass, one {b}", "mass", k, "J/m per kg") for k, b in
       enumerate(("foot", "tibia", "thigh"))] + [("mass, trunk", "mass", 6, "J/m per kg")]
    + [("r1", "r1", None, "J/m per m"), ("r2", "r2", None, "J/m per m"),
       ("R (r1 = r2 = R/2)", "R", None, "J/m per m"),
       ("mu", "mu", None, "J/m per unit"), ("h_clear", "h_clear", None, "J/m per m")]
)  # fmt: skip


def _sensitivity_section(records, speed: float = 1.0) -> list[str]:
    """The sensitivities of the optima nearest `speed` (one column per problem)."""
    have = [r for r in records if r.sensitivities]
    if not have:
        return ["No record carries sensitivities (the exact stage did not run, or kept "
                "the search's gaits)."]  # fmt: skip
    v = min({r.speed for r in have}, key=lambda s: abs(s - speed))
    cols = sorted((r for r in have if r.speed == v), key=lambda r: r.key)
    head = ["parameter", "unit"] + [
        f"{r.knee.upper()} {r.constraints} Coulomb {onoff(r.coulomb)}" for r in cols
    ]
    rows = []
    for label, key, k, unit in SENS_ROWS:
        vals = [r.sensitivities.get(key) for r in cols]
        vals = [None if x is None else (x[k] if k is not None else x) for x in vals]
        rows.append([label, unit] + ["-" if x is None else f"{x:.4g}" for x in vals])
    return [
        f"dC*/dtheta at {v:g} m/s, by the envelope theorem at each certified optimum "
        "(`jg.sensitivities`): what one unit more of each parameter costs in J/m, the "
        "gait re-optimised. Cs, Fv, kJ per joint (sa/sk/sh: support ankle, knee, hip; "
        "wh/wk/wa: swing hip, knee, ankle); the masses per body (each leg is the support "
        "leg one step and the swing leg the next, so a foot, tibia or thigh costs half what "
        "the pair costs) and the trunk; r1, r2 each alone (- at CK, where one radius alone "
        "leaves a revolute knee), R both together; mu and h_clear enter the physical set "
        "only.", "",
        *md_table(head, rows), "",
        f"Over the speeds: [{FIGURES['sensitivities']}]({FIGURES['sensitivities']}) "
        "(when drawn; the figures section says).",
    ]  # fmt: skip


def _dominance_section(summary) -> list[str]:
    dom = summary["dominance"]
    lines = [
        f"**Dominance violations: {dom['n']}** (of {dom['n_pairs']} pairs checked). Coulomb "
        'friction only adds cost and the "physical" set only adds constraints, so for every '
        "knee, set and speed C*(Coulomb on) >= C*(off), and for every knee, friction and "
        f"speed C*(physical) >= C*(paper), within {100 * DOMINANCE_TOL:g} % (an infeasible "
        "optimum counts as infinite). A violation means the search missed a cheaper gait of "
        "the cheaper problem.",
    ]
    if dom.get("run") is not None:
        lines[0] += f" The run reported {dom['run']}."
    if summary.get("electrical", {}).get("name", "C_imp") != "C_imp":
        lines[0] += (f" The electrical criterion {summary['electrical']['name']}* obeys the "
                     "physical >= paper and the step relations (not Coulomb on >= off: its "
                     "Joule term on the motor torque may fall with friction); those pairs "
                     "are counted too.")  # fmt: skip
    elif any(row[c] and row[c].get("electrical") for row in summary["table1"] for c in SETS):
        lines[0] += (" With the electrical criterion, C_imp* >= C* for every problem (the impact "
                     "loss is >= 0 under the same constraints) and C_imp* obeys the same two "
                     "relations; those pairs are counted too.")  # fmt: skip
    if not dom["violations"]:
        return lines
    rows = []
    for v in dom["violations"]:
        what = {"coulomb": "Coulomb on < off", "constraints": "physical < paper",
                "step": "prescribed step < free", "electrical >= C": "C_imp* < C*",
                "electrical coulomb": "C_imp*: Coulomb on < off",
                "electrical constraints": "C_imp*: physical < paper",
                "electrical step": "C_imp*: prescribed step < free"}[v["kind"]]  # fmt: skip
        what = what.replace("C_imp", summary.get("electrical", {}).get("name", "C_imp"))
        hi, lo = v["expected_higher"], v["lower"]
        rows.append([*_problem_cells(v), what,
                     fmt(hi["criterion"], 2) + ("" if hi["feasible"] else " (infeasible)"),
                     fmt(lo["criterion"], 2) + ("" if lo["feasible"] else " (infeasible)"),
                     fmt(v["deficit"], 2, " %")])  # fmt: skip
    return lines + ["", *md_table(
        ["knee", "r1, r2 [m]", "set", "Coulomb", "v [m/s]", "violation",
         "C* expected higher [J/m]", "C* of the other [J/m]", "below it by"], rows)]  # fmt: skip


# --------------------------------------------------------------------------------------
# Table I and its gaits


def _cell(pt, key, digits) -> str:
    if pt is None:
        return "-"
    s = fmt(pt[key], digits)
    if not pt["feasible"]:
        s += " (infeasible)"
    if pt["converged"] is not True:
        s += " " + NOT_CONVERGED
    return s


def _table1(summary) -> list[str]:
    rows = []
    for row in summary["table1"]:
        p, x = row["paper"], row["physical"]
        rows.append([
            f"{row['knee'].upper()}, Coulomb {onoff(row['coulomb'])}",
            f"{row['published_cost_of_transport']:.3f}", _cell(p, "cost_of_transport", 3),
            _cell(x, "cost_of_transport", 3), f"{row['published_criterion']:.1f}",
            _cell(p, "criterion", 1), "-" if p is None else fmt(p["impact_loss_per_m"], 1),
            _cell(x, "criterion", 1), "-" if x is None else fmt(x["impact_loss_per_m"], 1),
        ])  # fmt: skip
    lines = md_table(
        ["series", "published CoT", 'jaxgait "paper" CoT', 'jaxgait "physical" CoT',
         "published C [J/m]", '"paper" C [J/m]', '"paper" impact loss [J/m]',
         '"physical" C [J/m]', '"physical" impact loss [J/m]'],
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
            conv = {True: "yes", False: "**no**", None: "unknown"}[pt["converged"]]
            rows.append([
                f"{row['knee'].upper()}, Coulomb {onoff(row['coulomb'])}", cset,
                f"{pt['speed']:g}", fmt(pt["criterion"], 1), fmt(pt["impact_loss_per_m"], 1),
                fmt(pt["step_length"], 3), fmt(pt["period"], 3),
                "yes" if pt["feasible"] else "**no**", conv,
                "?" if pt["n_agree"] is None else pt["n_agree"], band(pt["agree_range"], 1),
                pt["source"] or "-", "-" if pt["n_evals"] is None else pt["n_evals"],
            ])  # fmt: skip
    return md_table(
        ["series", "set", "v [m/s]", "C [J/m]", "impact loss [J/m]", "L [m]", "T [s]",
         "feasible", "converged", "lineages agreeing", "their C [J/m]", "source", "evals"],
        rows,
    )  # fmt: skip


# --------------------------------------------------------------------------------------
# RK saving and Coulomb ratio


def _savings_table(summary) -> list[str]:
    rows = []
    for s in summary["rk_saving"]:
        rows.append([
            f"Coulomb {onoff(s['coulomb'])}", s["constraints"], fmt(s["mean"], 2, " %"),
            s["n"], fmt(s["mean_feasible"], 2, " %"), s["n_feasible"],
            fmt(s["mean_converged"], 2, " %"), s["n_converged"],
            f"{fmt(s['min'], 2)} to {fmt(s['max'], 2)} %", f"{s['published']:g} %",
        ])  # fmt: skip
    return md_table(
        ["friction", "set", "mean saving (all speeds)", "speeds", "mean (both feasible)",
         "speeds", "mean (both feasible and converged)", "speeds", "range", "published"],
        rows,
    )  # fmt: skip


def _ratio_table(summary) -> list[str]:
    rows = []
    for c in summary["coulomb_ratio"]:
        rows.append([
            c["knee"].upper(), c["constraints"],
            f"{fmt(c['low'], 2)} at {c['low_speed']:g} m/s"
            + ("" if c["low_feasible"] else " (infeasible)"),
            f"{fmt(c['high'], 2)} at {c['high_speed']:g} m/s"
            + ("" if c["high_feasible"] else " (infeasible)"),
            f"~{c['published_low']:g} / ~{c['published_high']:g}",
        ])  # fmt: skip
    return md_table(
        ["knee", "set", "C_on / C_off, lowest speed", "C_on / C_off, highest speed",
         "published (low / high)"],
        rows,
    )  # fmt: skip


def _per_speed_table(series, value_key, names) -> list[str]:
    """One row per speed, one column per series: value [band] with marks."""
    speeds = sorted({x["speed"] for s in series for x in s["per_speed"]})
    rows = []
    for v in speeds:
        row = [f"{v:g}"]
        for s in series:
            x = next((x for x in s["per_speed"] if x["speed"] == v), None)
            if x is None:
                row.append("-")
                continue
            cell = f"{fmt(x[value_key], 2)} {band(x['band'], 2)}".strip()
            cell += ("" if x["feasible"] else " ×") + ("" if x["converged"] else " ?")
            row.append(cell)
        rows.append(row)
    return md_table(["v [m/s]", *names], rows) + [
        "",
        "[lo, hi]: the band spanned by the lineages that agree within 1 % of each best (all "
        "combinations of the two problems' ranges; none where a record carries no range); "
        "×: an optimum infeasible; ?: a problem not converged.",
    ]


def _saving_section(summary) -> list[str]:
    if not summary["rk_saving"]:
        return ["(no speed with both knees)"]
    names = [f"Coulomb {onoff(s['coulomb'])}, {s['constraints']} [%]"
             for s in summary["rk_saving"]]  # fmt: skip
    return [*_savings_table(summary), "", "Per speed, 100 (C_CK - C_RK) / C_CK [%]:", "",
            *_per_speed_table(summary["rk_saving"], "saving", names)]  # fmt: skip


def _ratio_section(summary) -> list[str]:
    if not summary["coulomb_ratio"]:
        return ["(no speed with both Coulomb settings)"]
    names = [f"{c['knee'].upper()}, {c['constraints']}" for c in summary["coulomb_ratio"]]
    return [*_ratio_table(summary), "", "Per speed, C(on) / C(off):", "",
            *_per_speed_table(summary["coulomb_ratio"], "ratio", names)]  # fmt: skip


# --------------------------------------------------------------------------------------
# feasibility, radii, figures


def _infeasible_section(summary, n) -> list[str]:
    bad = summary["infeasible"]
    if not bad:
        if n == 1:
            return ["The one gait is feasible on the dense resampling."]
        return [f"All {n} gaits feasible on the dense resampling."]
    lines = [f"{len(bad)} of {n} optima are **infeasible** on the dense resampling "
             "(kept in every table and figure, marked with crosses):", ""]  # fmt: skip
    rows = [[*_problem_cells(b), fmt(b["criterion"], 2), fmt(b["penalized"], 2),
             fmt(b["max_violation"], 3), b["source"] or "-"] for b in bad]  # fmt: skip
    return lines + md_table(
        ["knee", "r1, r2 [m]", "set", "Coulomb", "v [m/s]", "C [J/m]", "C_imp [J/m]",
         "max violation", "source"],
        rows,
    )  # fmt: skip


def _radius_section(records) -> list[str]:
    rows_all, label = radius_subset(dedup(records))
    lines = [f"Best feasible radii per speed ({label}); CK is r1 = r2 = 0.", ""]
    rows = []
    for v in sorted({r.speed for r in rows_all}):
        at = [r for r in rows_all if r.speed == v]
        good = [r for r in at if r.feasible]
        ck = [r for r in at if r.knee == "ck"]
        ck_c = ck[0].criterion if ck else float("nan")
        if good:
            b = min(good, key=lambda r: r.criterion)
            saving = 100 * (ck_c - b.criterion) / ck_c if ck else float("nan")
            c = fmt(b.criterion, 1) + ("" if b.is_converged else f" {NOT_CONVERGED}")
            rows.append([f"{v:g}", f"{b.r1:g}", f"{b.r2:g}", c, fmt(ck_c, 1),
                         fmt(saving, 2, " %"), f"{len(good)} / {len(at)}"])  # fmt: skip
        else:
            rows.append([f"{v:g}", "-", "-", "-", fmt(ck_c, 1), "-", f"0 / {len(at)}"])
    return lines + md_table(
        ["v [m/s]", "best r1 [m]", "best r2 [m]", "C [J/m]", "CK C [J/m]", "saving vs CK",
         "feasible"],
        rows,
    )  # fmt: skip


def _figures_section(summary, written, skipped) -> list[str]:
    lines = ["## Figures", "",
             "Fig. 3: filled markers are converged optima, hollow ones problems that did not "
             "converge (or the starting gait), crosses infeasible ones; the study's optima "
             "at 1 m/s are a star (CK) and a diamond (RK), filled with Coulomb on. Figs. 4 "
             f"and 5 re-evaluate the gaits on {FIGURE_SAMPLES} samples.", ""]  # fmt: skip
    for key, file in written.items():
        lines += [f"![{CAPTIONS[key]}]({file})", ""]
    relevant = {k: v for k, v in skipped.items()
                if k != "radius_map" or len(summary["radius_pairs"]) >= 2}  # fmt: skip
    if relevant:
        lines += ["Figures not drawn:", ""]
        lines += [f"- `{FIGURES[k]}`: {why}" for k, why in relevant.items()]
        lines.append("")
    return lines


# --------------------------------------------------------------------------------------
# the whole report


def _header(run_info, summary, records=()) -> list[str]:
    import jaxgait as jg

    settings = run_info.get("settings") or {}
    friction = friction_line(settings, records)
    drives = drives_line(settings)
    return [
        title(settings.get("name", "study"), summary),
        "",
        f"Run {run_info.get('started', '?')} to {run_info.get('finished', '?')}, wall time "
        f"{fmt(run_info.get('wall_time_s'), 0, ' s')}, jaxgait "
        f"{run_info.get('jaxgait_version', jg.__version__)}, seed {run_info.get('seed', '?')}, "
        f"machine {run_info.get('machine', '?')}.",
        "",
        f"Settings: {_settings_line(settings)}.",
        "",
        *([friction, ""] if friction else []),
        *([drives, ""] if drives else []),
    ]


def _table1_section(summary, mass) -> list[str]:
    rk = summary["rk_radii"]
    return [
        "## Table I: cost of transport at 1 m/s",
        "",
        f"Cost of transport C / (M g) with M = {mass:.3f} kg (the sum of HYDROID's bodies), "
        f"g = {GRAVITY} m/s^2; the study quotes M = {STUDY_QUOTED_MASS} kg (with it, "
        f"jaxgait's costs of transport would be {100 * (1 - mass / STUDY_QUOTED_MASS):.1f} % "
        f"lower). The published criterion is the published cost of transport x {mass:.3f} kg "
        "x g. RK: r1 = " + (f"{rk[0]:g} m, r2 = {rk[1]:g} m." if rk else "(no RK records).")
        + " (infeasible) marks an optimum that violates a constraint, "
        f"{NOT_CONVERGED} a search that did not converge. The impact loss is the kinetic "
        "energy lost at landing per metre, not part of C.",
        "",
        *_table1(summary),
        "",
        "The gaits of Table I:",
        "",
        *_detail_table(summary),
    ]  # fmt: skip


def _electrical_section(summary) -> list[str]:
    """Table I's electrical column: C_imp* = min (C + impact loss / L) beside C*, per series
    and set, at the table's speed; [] when the run did not solve it."""
    rows = []
    for row in summary["table1"]:
        for cset in SETS:
            pt = row[cset]
            e = pt and pt.get("electrical")
            if not e:
                continue
            rows.append([
                f"{row['knee'].upper()}, Coulomb {onoff(row['coulomb'])}", cset,
                fmt(pt["speed"], 1), _cell(pt, "criterion", 2), fmt(e["at_c_optimum"], 2),
                fmt(e["criterion"], 2) + ("" if e["feasible"] else " (infeasible)")
                + ("" if e["converged"] else " " + NOT_CONVERGED),
                fmt(e["criterion_C"], 2), fmt(e["impact_loss_per_m"], 2),
                fmt(e["impact_share"], 1, " %"),
            ])  # fmt: skip
    if not rows:
        return []
    conv = summary["electrical"]
    weak = [f"{b['knee'].upper()} {b['constraints']} Coulomb {onoff(b['coulomb'])} "
            f"{b['speed']:g} m/s" for b in conv["not_converged"]]  # fmt: skip
    if conv.get("name", "C_imp") != "C_imp":
        return supply_section(conv, weak, rows)
    return [
        "## Table I, electrical criterion", "",
        f"{conv['n_converged']} of {conv['n']} C_imp* optima converged (certified, and at "
        f"least 3 exact solves from distinct starts within 1 %), {conv['n_certified']} "
        "certified" + (f"; not converged: {', '.join(weak)}." if weak else "."), "",
        "C_imp = C + impact loss / L: the kinetic energy lost at landing, which the motors "
        "must restore, charged to the criterion (`search.electrical = true`; docs/study.md). "
        "C_imp* is solved for on its own (exact solves from the C optimum and the search's "
        "next best gaits); beside it, C* and the C optimum's own C + impact loss, then C_imp* "
        "split into C and the impact loss of its gait.", "",
        *md_table(["series", "set", "v [m/s]", "C* [J/m]", "C* + its impact [J/m]",
                   "C_imp* [J/m]", "of which C [J/m]", "of which impact [J/m]",
                   "impact share"], rows),
    ]  # fmt: skip


def report_text(records, run_info, summary, written, skipped, gaits) -> str:
    """report.md's text. `records`: GaitRecords; `summary`: summarize(records, run_info)
    (None without records); `written` / `skipped`: the figures drawn ({name: file}) and
    not drawn ({name: reason}); `gaits`: a GaitCache for re-evaluating gaits."""
    lines = _header(run_info, summary, dedup(records) if records else ())
    if not records:
        return "\n".join([*lines, "No records: nothing was optimised.", ""])
    records = dedup(records)
    lines += [
        "## Convergence", "", *_convergence_section(summary), "",
        "## Dominance check", "", *_dominance_section(summary), "",
        *_table1_section(summary, num(run_info.get("total_mass", TOTAL_MASS))), "",
        *_electrical_section(summary), "",
        "## RK saving over speeds", "",
        "Mean over the speeds of 100 (C_CK - C_RK) / C_CK, against the study's 4.6 % "
        "(Coulomb off) and 4.4 % (Coulomb on).", "",
        *_saving_section(summary), "",
        "## Coulomb ratio", "",
        "C(Coulomb on) / C(Coulomb off) at the lowest and the highest speed, against the "
        "study's ~6 (low speed) and ~2 (high speed).", "",
        *_ratio_section(summary), "",
        "## Feasibility", "", *_infeasible_section(summary, len(records)), "",
        "## Sensitivities of the optimum", "", *_sensitivity_section(records), "",
    ]  # fmt: skip
    if len(summary["radius_pairs"]) >= 2:
        lines += ["## Radius study", "", *_radius_section(records), ""]
    lines += _figures_section(summary, written, skipped)
    lines += ["## Where and why jaxgait differs from the study", ""]
    for para in differences(records, summary, run_info, gaits):
        lines += [para, ""]
    return "\n".join(lines)
