"""report.md and the figures of `make published` (jaxgait/study/published_run.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import jaxgait as jg

from .published import MASS, SERIES, SPEEDS, G, curve, matched_length, replay_key
from .published_text import report_text, stick_figure

FRICTION_STUDY = Path("docs/results/friction_study/gaits.json")


def _published(knee, coulomb) -> float:
    from jaxgait import plots

    return plots.published_criterion(knee, coulomb)


def _fig_curves(out: Path, records, speed: float, name: str):
    from jaxgait import plots

    plt = plots._pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    colors = {("ck", False): "tab:blue", ("ck", True): "tab:cyan",
              ("rk", False): "tab:orange", ("rk", True): "tab:red"}  # fmt: skip
    for ax, cset in zip(axes, ("paper", "physical"), strict=True):
        for (knee, c), col in colors.items():
            L, C, ok, free = curve(records, knee, c, cset, speed)
            lab = f"{knee.upper()} Coulomb {'on' if c else 'off'}"
            ax.plot(L, C, "-", color=col, label=lab)
            ax.plot(L[~ok], C[~ok], "x", color=col)
            if free is not None:
                ax.plot([free["step_length"]], [free["criterion"]], "o", color=col)
            if speed == 1.0:
                ax.axhline(_published(knee, c), color=col, ls=":", lw=1)
        ax.set_title(f"{cset} constraints, {speed:g} m/s")
        ax.set_xlabel("prescribed step length L [m]")
        sec = ax.secondary_yaxis("right", functions=(lambda y: y / (MASS * G),
                                                     lambda t: t * MASS * G))  # fmt: skip
        sec.set_ylabel("cost of transport")
    axes[0].set_ylabel("C*(L) [J/m]")
    axes[0].legend(fontsize=8, title="o: free optimum; x: not converged; dotted: published",
                   title_fontsize=7)  # fmt: skip
    plots.save(fig, out / name)
    plt.close(fig)


def _fig_sticks(out: Path, records, replays, knee, coulomb, cset):
    """The free optimum, the step-matched optimum (the longest step where C*(L) stays
    below the published value) and the replay's end (Fig. 4 form) of one series."""
    from jaxgait import plots

    plt = plots._pyplot()
    L, C, _, free = curve(records, knee, coulomb, cset, 1.0)
    Lm = matched_length(L, C, _published(knee, coulomb))
    pick = fixed_at(records, knee, coulomb, cset, L[np.nanargmin(np.abs(L - (Lm or L[-1])))])
    rep = replays.get(replay_key(knee, coulomb, cset, 1.0))
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(coulomb)
    at = f"optimum at L = {pick['prescribed_step']:g} m"
    at += "" if Lm else " (published not reached)"
    gaits = [("jaxgait's optimum", free), (at, pick),
             ("the study's procedure, replayed", rep)]  # fmt: skip
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.8))
    fig.subplots_adjust(top=0.8, wspace=0.3)  # room for the series' title above the panels
    for ax, (title, r) in zip(axes, gaits, strict=True):
        if r is None:
            ax.set_axis_off()
            continue
        ev = jg.evaluate(robot, act, np.asarray(r["p"]), 1.0, 65, cset)
        plots.stick_diagram(robot, ev, ax=ax, title=f"{title}\nC = {float(ev.criterion):.1f} J/m, "
                            f"L = {float(ev.step_length):.2f} m")  # fmt: skip
    fig.suptitle(f"{knee.upper()}, Coulomb {'on' if coulomb else 'off'}, {cset}, 1 m/s",
                 y=0.98, fontweight="bold")  # fmt: skip
    plots.save(fig, out / stick_figure(knee, coulomb, cset))
    plt.close(fig)


def fixed_at(records, knee, coulomb, cset, L):
    """The record of a prescribed step length L at 1 m/s."""
    want = (knee, coulomb, cset, 1.0, L)
    return next(r for r in records if (r["knee"], bool(r["coulomb"]), r["constraints"],
                                       r["speed"], r.get("prescribed_step")) == want)  # fmt: skip


def _trends_of(c) -> dict:
    """The RK saving (mean over the speeds, %) and the Coulomb ratio at 0.2 and 1.4 m/s
    of the criteria c(knee, coulomb, speed)."""
    out = {}
    for on in (False, True):
        saving = [(c("ck", on, v) - c("rk", on, v)) / c("ck", on, v) for v in SPEEDS]
        out[f"rk_saving_{'on' if on else 'off'}"] = 100 * float(np.mean(saving))
    for k in ("ck", "rk"):
        for v in (SPEEDS[0], SPEEDS[-1]):
            out[f"ratio_{k}_{v:g}"] = c(k, True, v) / c(k, False, v)
    return out


def _trends(replays) -> dict:
    """`_trends_of` the replays ("paper" set)."""
    return _trends_of(lambda k, on, v: replays[replay_key(k, on, "paper", v)]["criterion"])


def _friction_trends() -> dict:
    """`_trends_of` jaxgait's committed friction study ("paper" set)."""
    recs = json.loads(FRICTION_STUDY.read_text())["records"]
    by = {(r["knee"], bool(r["coulomb"]), round(r["speed"], 9)): r["criterion"]
          for r in recs if r["constraints"] == "paper"}  # fmt: skip
    return _trends_of(lambda k, on, v: by[(k, on, round(v, 9))])


def write_report(out: Path, replays: dict, sweeps: dict, choices: list) -> None:
    recs = sweeps["step_length_1ms"]
    _fig_curves(out, recs, 1.0, "c_star_vs_step_length_1.0.png")
    for v in (0.6, 1.4):
        _fig_curves(out, sweeps["step_length_speeds"], v, f"c_star_vs_step_length_{v:g}.png")
    for knee, c, cset in SERIES:
        _fig_sticks(out, recs, replays, knee, c, cset)
    text = report_text(replays, sweeps, choices, _trends(replays), _friction_trends())
    (out / "report.md").write_text(text)
