"""The text of `make published`'s report.md (its numbers are computed, its words fixed)."""

from __future__ import annotations

import numpy as np

from jaxgait import plots

from .published import (
    KNEE_FLEX,
    MASS,
    PERTURBATION,
    PERTURBED,
    SERIES,
    STRIDE_COEF,
    STRIDE_EXP,
    G,
    curve,
    matched_length,
    replay_key,
    spread,
)

PUBLISHED_TRENDS = {"rk_saving_off": 4.6, "rk_saving_on": 4.4}


def _f(x, nd=1):
    return "-" if x is None or not np.isfinite(x) else f"{x:.{nd}f}"


def _main_table(replays, recs) -> list[str]:
    lines = ["| series (1 m/s) | published C (CoT) | replayed procedure: C (CoT), L, feasible "
             f"on its samples / on 2,001 | the same from {PERTURBED + 1} starts: C median "
             "[min, max] | C*(L) reaches the published C at L = "
             "| jaxgait's optimum: C* (CoT), L |",
             "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for knee, c, cset in SERIES:
        name = f"{knee.upper()}, Coulomb {'on' if c else 'off'}, {cset}"
        pub = plots.published_criterion(knee, c)
        rep = replays.get(replay_key(knee, c, cset, 1.0))
        L, C, ok, free = curve(recs, knee, c, cset, 1.0)
        Lm = matched_length(L, C, pub)
        reach = (
            f"{Lm:.2f} m" if Lm is not None else f"not by {L.max():.2f} m (C* {_f(np.nanmax(C))})"
        )
        yes = lambda b: "yes" if b else "no"  # noqa: E731
        r = "-"
        if rep:
            r = (f"{_f(rep['criterion'])} ({_f(rep['cost_of_transport'], 3)}), "
                 f"{rep['step_length']:.2f} m, {yes(rep['feasible_on_samples'])} / "
                 f"{yes(rep['feasible'])}")  # fmt: skip
        fr = (
            (
                f"{_f(free['criterion'])} ({_f(free['criterion'] / (MASS * G), 3)}), "
                f"{free['step_length']:.2f} m"
            )
            if free
            else "-"
        )
        lines.append(f"| {name} | {_f(pub)} ({pub / (MASS * G):.3f}) | {r} | "
                     f"{_spread_cell(replays, knee, c, cset)} | {reach} | {fr} |")  # fmt: skip
    return lines


def _spread_cell(replays, knee, c, cset) -> str:
    C = spread(replays, knee, c, cset)
    if len(C) < 2:
        return "-"
    ok = spread(replays, knee, c, cset, field="feasible_on_samples")
    return (f"{_f(np.median(C))} [{_f(C.min())}, {_f(C.max())}], {int(np.sum(ok))} of "
            f"{len(C)} feasible on their samples")  # fmt: skip


def _spread_words(replays) -> str:
    """How far apart the replays from nearly the same start stop, in words."""
    runs = {(k, c, s): spread(replays, k, c, s) for k, c, s in SERIES}
    if min(len(C) for C in runs.values()) < 2:
        return ""
    width = [C.max() / C.min() for C in runs.values()]
    inside = sum(C.min() <= plots.published_criterion(k, c) <= C.max()
                 for (k, c, _), C in runs.items())  # fmt: skip
    save = [100 * (1 - runs[("rk", c, "paper")] / runs[("ck", c, "paper")])
            for c in (False, True)
            if len(runs[("rk", c, "paper")]) == len(runs[("ck", c, "paper")])]  # fmt: skip
    words = (
        f"*From {PERTURBED + 1} starts*: the replay again from {PERTURBED} starts that "
        f"differ from the human-like one by {PERTURBATION:.1%} per parameter (normal, "
        f"seeded 1 to {PERTURBED}): within a series, the largest C is {min(width):.2f} to "
        f"{max(width):.2f} times the smallest, and the published C lies between the "
        f"smallest and the largest in {inside} of the {len(runs)} series. Where the "
        "procedure stops is a draw, not a number: the study's own runs are one draw each, "
        "and no difference between two replays smaller than this spread is a finding. "
        "From the same start the replay is the same bit for bit (tests/test_published.py)."
    )
    if save:
        s = np.concatenate(save)
        words += (f" The RK saving at 1 m/s (\"paper\" set, start k of CK against start k "
                  f"of RK) ranges from {s.min():.0f} % to {s.max():.0f} %.")  # fmt: skip
    return words


def _speed_table(replays) -> list[str]:
    lines = ["| knee, Coulomb | " + " | ".join(f"{v:g}" for v in (0.2, 0.6, 1.0, 1.4)) + " |",
             "|---|" + "---:|" * 4]  # fmt: skip
    for knee in ("ck", "rk"):
        for c in (False, True):
            vals = [
                replays[replay_key(knee, c, "paper", v)]["criterion"] for v in (0.2, 0.6, 1.0, 1.4)
            ]
            lines.append(f"| {knee.upper()}, {'on' if c else 'off'} | "
                         + " | ".join(_f(x) for x in vals) + " |")  # fmt: skip
    return lines


def _trend_table(trends, ours) -> list[str]:
    rows = [("RK saving, Coulomb off [%]", "rk_saving_off", "4.6"),
            ("RK saving, Coulomb on [%]", "rk_saving_on", "4.4"),
            ("Coulomb ratio CK at 0.2 m/s", "ratio_ck_0.2", "about 6"),
            ("Coulomb ratio CK at 1.4 m/s", "ratio_ck_1.4", "about 2"),
            ("Coulomb ratio RK at 0.2 m/s", "ratio_rk_0.2", "about 6"),
            ("Coulomb ratio RK at 1.4 m/s", "ratio_rk_1.4", "about 2")]  # fmt: skip
    lines = [
        "| quantity | published | replayed procedure | jaxgait's optima |",
        "|---|---:|---:|---:|",
    ]
    lines += [f"| {n} | {p} | {_f(trends[k], 2)} | {_f(ours[k], 2)} |" for n, k, p in rows]
    return lines


def _choice_table(choices) -> list[str]:
    lines = [
        "| choice | series | the model's reading | value | the alternative | value |",
        "|---|---|---|---:|---|---:|",
    ]
    for r in choices:
        nd = (3 if r["unit"] == "CoT" or r["choice"].startswith("quadrature")
              else 6 if r["choice"].startswith("samples") else 2)  # fmt: skip
        lines.append(f"| {r['choice']} ({r['unit']}) | {r['series']} | {r['model']} | "
                     f"{_f(r['model_value'], nd)} | {r['alternative']} | "
                     f"{_f(r['alternative_value'], nd)} |")  # fmt: skip
    return lines


def stick_figure(knee, coulomb, cset) -> str:
    """The file name of a series' stick diagrams at 1 m/s (published_report.py draws them)."""
    return f"fig4_sticks_{knee}_{'on' if coulomb else 'off'}_{cset}_1.0.png"


def _stick_lines() -> list[str]:
    lines = [
        "Stick diagrams at 1 m/s (the seed's Fig. 4 form), per series: jaxgait's optimum, "
        "the optimum at the step length where C*(L) reaches the published value (the "
        "longest, 0.75 m, where it does not) and where the replayed procedure stops:",
        "",
    ]
    for knee, c, cset in SERIES:
        name = f"{knee.upper()}, Coulomb {'on' if c else 'off'}, {cset}"
        lines += [f"![{name}]({stick_figure(knee, c, cset)})", ""]
    return lines[:-1]


def _starts_line(replays) -> str:
    starts = {k: v for k, v in replays.items() if k.startswith("start/")}
    bad = [k.removeprefix("start/") for k, v in starts.items() if not v["feasible"]]
    worst = max((v["max_violation"] for v in starts.values()), default=0.0)
    if not bad:
        return f"All {len(starts)} human-like starts meet the physical constraint set."
    return (
        f"{len(starts) - len(bad)} of {len(starts)} human-like starts meet the physical "
        f"constraint set; {', '.join(bad)} miss it by at most {worst:.3g} scaled units "
        "(their replays are reported all the same)."
    )


def _trend_words(trends, ours) -> str:
    """The trends in words, from the numbers of `_trend_table`."""
    return (
        f"The trends: the replayed procedure's RK saving is {_f(trends['rk_saving_off'])} % "
        f"(Coulomb off) and {_f(trends['rk_saving_on'])} % (on), and its Coulomb ratio "
        f"{_f(trends['ratio_ck_0.2'], 2)} (CK) and {_f(trends['ratio_rk_0.2'], 2)} (RK) at "
        f"0.2 m/s, {_f(trends['ratio_ck_1.4'], 2)} and {_f(trends['ratio_rk_1.4'], 2)} at "
        "1.4 m/s: they follow where each search ran out of evaluations (a ratio below 1, "
        "friction making a gait cheaper, is no optimum). The converged optima give a "
        f"saving of {_f(ours['rk_saving_off'])} % and {_f(ours['rk_saving_on'])} % and a "
        f"Coulomb ratio of {_f(ours['ratio_ck_0.2'], 2)} at 0.2 m/s and "
        f"{_f(ours['ratio_ck_1.4'], 2)} at 1.4 m/s (CK): the published trend of the ratio "
        "(about 6 falling to 2) is that of converged optima, its level that of a stopped "
        "search."
    )


def report_text(replays, sweeps, choices, trends, ours) -> str:
    recs = sweeps["step_length_1ms"]
    n_conv = sum(bool(r.get("converged")) for s in sweeps.values() for r in s)
    n_all = sum(len(s) for s in sweeps.values())
    out = [
        "# Why the published numbers are higher",
        "",
        "Made by `make published` (jaxgait/study/published_run.py). C is the criterion "
        "[J/m], CoT = C / (M g) with M = 45.052 kg. The published C is its cost of transport "
        "times M g (docs/model.md §8).",
        "",
        "## The numbers side by side",
        "",
        *_main_table(replays, recs),
        "",
        "*Replayed procedure*: scipy's Nelder-Mead with its default options (those of "
        "MATLAB's fminsearch: at most 3,200 evaluations, tolerances 1e-4, a 5 % initial "
        "simplex) on the study's C_E (K = 1e6, no margin, 33 samples), from a human-like "
        f"gait: the step of dynamically similar human walking (stride / leg = {STRIDE_COEF} "
        f"Fr^{STRIDE_EXP}), the hip mid-way between the feet at {KNEE_FLEX:.0%} of the "
        "straight-leg height, the trunk upright, a swing that meets the physical set. "
        "*feasible*: on the replay's own 33 samples (the study's check) and on 2,001. "
        "*C*(L)*: the optimum with the step length "
        "prescribed (to 1e-7 m), solved and certified as the friction study's optima are "
        f"({n_conv} of {n_all} problems of the two step-length studies converged).",
        "",
        _spread_words(replays),
        "",
        _starts_line(replays),
        "",
        "![C*(L) at 1 m/s](c_star_vs_step_length_1.0.png)",
        "",
        "The same at 0.6 and 1.4 m/s: ![0.6 m/s](c_star_vs_step_length_0.6.png) "
        "![1.4 m/s](c_star_vs_step_length_1.4.png)",
        "",
        *_stick_lines(),
        "",
        '## The replayed procedure across speeds ("paper" set)',
        "",
        "C [J/m] where the replay stops (one start each; at 1 m/s the spread above):",
        "",
        *_speed_table(replays),
        "",
        *_trend_table(trends, ours),
        "",
        "## The model's interpretive choices",
        "",
        *_choice_table(choices),
        "",
        "## What this shows",
        "",
        CONCLUSION,
        "",
        _trend_words(trends, ours),
        "",
    ]
    return "\n".join(out)


CONCLUSION = (
    "The model is not changed here; only the procedure and the gait are. Three things are "
    "shown. (1) The study's own procedure, a single Nelder-Mead search of at most 3,200 "
    "evaluations from a normal walking gait, stops at its evaluation budget, far above the "
    "converged optimum, at criteria of the published magnitude, and far from where it "
    "stops from a start that differs by 0.1 %: the budget and the start, not the model, "
    "set the published numbers. (2) Walking with a human step length costs "
    "more: the optimum with the step length prescribed rises with L; where it reaches the "
    "published value the table says so, and where it does not, a longer step alone does "
    "not explain the gap. (3) The interpretive choices (the mass, the distance d, the "
    "samples and their quadrature, the Joule term, the margin) move C* by a few per cent "
    "or by an exact factor (d), far less than the 7-9x between the published numbers and "
    "jaxgait's optima. Not "
    "shown: the study's exact start, its own stopping point and its own grid, which its "
    "text does not give; the replay reads them as stated above, so its numbers are one "
    "reading of the procedure, not the study's runs."
)
