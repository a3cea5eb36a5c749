"""The report's figures, drawn from a study's records into its results folder.

Each figure is drawn on a pyplot-free matplotlib Figure (no backend is selected, nothing
is shown) and saved with `jaxgait.plots.save` (atomic). A figure whose data is absent is
skipped with a reason; one that fails is skipped with the error and a RuntimeWarning, so a
figure never costs a run its report. The gaits of Fig. 4 and Fig. 5 (and the report's
other re-evaluations) are evaluated on `FIGURE_SAMPLES` nodes, far finer than a search's
grid, so the torque curves are smooth; one grid for all of them means one compilation.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Collection
from pathlib import Path

from .records import SERIES, SETS, GaitCache, find_record, main_records, paired, rk_pairs, select

__all__ = ["FIGURES", "CAPTIONS", "FIGURE_SAMPLES", "draw_figures", "radius_subset"]

FIGURE_SAMPLES = 201  # nodes of the re-evaluated gaits of Fig. 4 / 5 and the report (odd)

FIGURES = {
    "fig3_paper": "fig3_criterion_vs_speed_paper.png",
    "fig3_physical": "fig3_criterion_vs_speed_physical.png",
    "fig4_ck": "fig4_stick_ck_1.0.png",
    "fig4_rk": "fig4_stick_rk_1.0.png",
    "fig5": "fig5_torques_1.0.png",
    "coulomb_ratio": "coulomb_ratio.png",
    "rk_saving": "rk_saving.png",
    "radius_map": "radius_map.png",
    "sensitivities": "sensitivities_vs_speed.png",
    "fig3_electrical": "fig3_electrical_vs_speed.png",
}

CAPTIONS = {
    "fig3_paper": 'Fig. 3, optimal criterion vs speed, "paper" constraints',
    "fig3_physical": 'Fig. 3, optimal criterion vs speed, "physical" constraints',
    "fig4_ck": 'Fig. 4, CK gait near 1 m/s ("physical", Coulomb on)',
    "fig4_rk": 'Fig. 4, RK gait near 1 m/s ("physical", Coulomb on)',
    "fig5": 'Fig. 5, joint torques near 1 m/s ("physical", Coulomb on)',
    "coulomb_ratio": "Coulomb ratio vs speed",
    "rk_saving": "RK saving vs speed",
    "radius_map": "criterion over the knee radii",
    "sensitivities": "what a unit of each parameter costs at the optimum, per speed (RK, "
    '"physical", Coulomb on)',
    "fig3_electrical": "Fig. 3 for the electrical criterion: C_imp* = min (C + impact loss / L) "
    "vs speed (hollow markers: not converged), beside C*",
}


def _figure(figsize, nrows=1, ncols=1):
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, list(fig.subplots(nrows, ncols, squeeze=False).ravel())


def radius_subset(records):
    """The records of the radius map: one constraint set and Coulomb setting (preferring
    "physical" and Coulomb on), all knees and radii, CK as r1 = r2 = 0. Returns
    (records, label)."""
    import dataclasses

    combos = {(r.constraints, r.coulomb) for r in records}
    for cset, coulomb in (("physical", True), ("physical", False), ("paper", True),
                          ("paper", False)):  # fmt: skip
        if (cset, coulomb) in combos:
            rows = select(records, constraints=cset, coulomb=coulomb)
            rows = [dataclasses.replace(r, r1=0.0, r2=0.0) if r.knee == "ck" else r
                    for r in rows]  # fmt: skip
            return rows, f'"{cset}" constraints, Coulomb {"on" if coulomb else "off"}'
    raise ValueError("no records")


def _fig3(main, cset):
    from .. import plots

    def draw(path):
        rows = select(main, constraints=cset)
        if not rows:
            return f'no records of the "{cset}" constraint set'
        fig, (ax,) = _figure((6.8, 4.6))
        plots.criterion_vs_speed(rows, constraints=cset, ax=ax)
        plots.save(fig, path)

    return draw


def _fig3_electrical(main):
    """C_imp* (solid) and C* (dashed) vs speed, one panel per constraint set, one colour
    per series (knee, Coulomb)."""

    def draw(path):
        rows = [r for r in main if r.electrical and r.electrical.get("feasible")]
        if not rows:
            return "no record carries the electrical criterion (search.electrical = false)"
        sets = [c for c in SETS if any(r.constraints == c for r in rows)]
        fig, axs = _figure((6.4 * len(sets), 4.6), ncols=len(sets))
        for ax, cset in zip(axs, sets, strict=True):
            for n, (knee, coulomb) in enumerate(SERIES):
                pick = sorted((r for r in rows if r.constraints == cset and r.knee == knee
                               and r.coulomb == coulomb), key=lambda r: r.speed)  # fmt: skip
                if not pick:
                    continue
                v = [r.speed for r in pick]
                name = f"{knee.upper()}, Coulomb {'on' if coulomb else 'off'}"
                ce = [r.electrical["criterion"] for r in pick]
                crit = pick[0].electrical.get("criterion_name", "C_imp")
                ax.plot(v, ce, "o-", ms=3, color=f"C{n}", label=f"{name}: {crit}*",
                        markevery=[bool(r.electrical.get("converged")) for r in pick])  # fmt: skip
                weak = [(x, y) for x, y, r in zip(v, ce, pick, strict=True)
                        if not r.electrical.get("converged")]  # fmt: skip
                if weak:  # hollow: not converged
                    ax.plot(*zip(*weak, strict=True), "o", ms=6, mfc="white", mec=f"C{n}",
                            gid="not_converged")  # fmt: skip
                ax.plot(v, [r.criterion for r in pick], "--", color=f"C{n}", alpha=0.7,
                        label=f"{name}: C*")  # fmt: skip
            ax.set_title(f'"{cset}" constraints')
            ax.set_xlabel("speed [m/s]")
            ax.set_ylabel("criterion [J/m]")
            ax.legend(fontsize=7)
        from .. import plots

        plots.save(fig, path)

    return draw


def _fig4(rec, knee, gaits: GaitCache):
    from .. import plots

    def draw(path):
        if rec is None:
            return f'no {knee.upper()} record of the "physical" set with Coulomb on'
        robot, ev = gaits.get(rec)
        fig, (ax,) = _figure((8.0, 4.6))
        plots.stick_diagram(robot, ev, ax=ax)
        plots.save(fig, path)

    return draw


def _fig5(recs: dict, gaits: GaitCache):
    from .. import plots

    def draw(path):
        if not any(r is not None for r in recs.values()):
            return 'no record of the "physical" set with Coulomb on'
        evs = {}
        for knee, rec in recs.items():
            if rec is None:
                continue
            try:
                evs[knee] = (rec, gaits.get(rec)[1])
            except Exception:  # drawn without it; Fig. 4 reports the error
                continue
        if not evs:
            return "the gaits could not be re-evaluated (see Fig. 4)"
        fig, axs = _figure((6.0 * len(evs), 4.2), ncols=len(evs))
        for ax, (knee, (rec, ev)) in zip(axs, evs.items(), strict=True):
            plots.torque_profiles(ev, ax=ax)
            ax.set_title(f'{knee.upper()}, v = {rec.speed:g} m/s, Coulomb on, "physical" '
                         f"({FIGURE_SAMPLES} samples)", fontsize="medium")  # fmt: skip
        plots.save(fig, path)

    return draw


def _pair_figure(main, kind):
    from .. import plots

    def draw(path):
        if kind == "coulomb_ratio":
            have = any(paired(main, "coulomb", False, True, knee=k, constraints=c)
                       for k in ("ck", "rk") for c in SETS)  # fmt: skip
            why = "no speed with both Coulomb off and on for one knee and constraint set"
            plot = plots.coulomb_ratio_vs_speed
        else:
            have = any(paired(main, "knee", "ck", "rk", coulomb=cl, constraints=c)
                       for cl in (False, True) for c in SETS)  # fmt: skip
            why = "no speed with both CK and RK for one Coulomb setting and constraint set"
            plot = plots.rk_saving_vs_speed
        if not have:
            return why
        fig, (ax,) = _figure((6.4, 4.2))
        plot(main, ax=ax)
        plots.save(fig, path)

    return draw


def _radius(records):
    from .. import plots

    def draw(path):
        rows, label = radius_subset(records)
        speeds = sorted({r.speed for r in rows})
        ncol = min(len(speeds), 3)
        nrow = -(-len(speeds) // ncol)
        fig, axs = _figure((4.6 * ncol, 3.9 * nrow), nrows=nrow, ncols=ncol)
        for extra in axs[len(speeds) :]:
            extra.set_visible(False)
        plots.radius_map(rows, ax=axs[: len(speeds)])
        fig.suptitle(f"criterion over the knee radii ({label})")
        plots.save(fig, path)

    return draw


JOINTS_SHORT = ("support ankle", "support knee", "support hip", "swing hip", "swing knee",
                "swing ankle")  # fmt: skip


def _sensitivities(main, knee="rk", cset="physical", coulomb=True):
    def draw(path):
        pick = [r for r in main if r.knee == knee and r.constraints == cset
                and r.coulomb == coulomb and r.sensitivities]  # fmt: skip
        rows = sorted(pick, key=lambda r: r.speed)
        if len(rows) < 2:
            return f"fewer than 2 speeds with sensitivities ({knee}, {cset}, Coulomb {coulomb})"
        from .. import plots

        v = [r.speed for r in rows]
        S = [r.sensitivities for r in rows]
        fig, axs = _figure((11.0, 7.4), nrows=2, ncols=2)
        panels = (
            ("Cs", JOINTS_SHORT, "dC*/dCs [J/m per N m]"),
            ("kJ", JOINTS_SHORT, "dC*/dkJ [J/m per W/(N m)^2]"),
            (
                "mass",
                ((0, "a foot"), (1, "a tibia"), (2, "a thigh"), (6, "trunk")),
                "dC*/dm, one body [J/m per kg]",
            ),
        )
        for ax, (key, names, label) in zip(axs, panels, strict=False):
            for k, name in names if key == "mass" else enumerate(names):
                ax.plot(v, [s[key][k] for s in S], "o-", ms=3, label=name)
            ax.set_ylabel(label)
            ax.legend(fontsize=7)
        ax = axs[3]
        ax.plot(v, [s.get("R") if s.get("R") is not None else float("nan") for s in S], "o-",
                ms=3, label="R (r1 = r2 = R/2) [J/m per m]")  # fmt: skip
        ax.plot(v, [s["h_clear"] for s in S], "s-", ms=3, label="h_clear [J/m per m]")
        ax.legend(fontsize=7)
        for ax in axs:
            ax.set_xlabel("speed [m/s]")
            ax.grid(alpha=0.3)
        fig.suptitle(f"sensitivities of the optimum: {knee.upper()}, {cset}, Coulomb "
                     f"{'on' if coulomb else 'off'}")  # fmt: skip
        plots.save(fig, path)

    return draw


def draw_figures(out_dir: Path, records, gaits: GaitCache, names: Collection[str]):
    """Draw the figures of `names` (keys of FIGURES) whose data is present into
    `out_dir`; return ({name: file}, {name: reason not drawn})."""
    main = main_records(records)
    recs = {k: find_record(main, k, "physical", True) for k in ("ck", "rk")}
    makers: dict[str, Callable] = {f"fig3_{c}": _fig3(main, c) for c in SETS}
    for knee in ("ck", "rk"):
        makers[f"fig4_{knee}"] = _fig4(recs[knee], knee, gaits)
    makers["fig5"] = _fig5(recs, gaits)
    makers["coulomb_ratio"] = _pair_figure(main, "coulomb_ratio")
    makers["rk_saving"] = _pair_figure(main, "rk_saving")
    if len(rk_pairs(records)) >= 2:
        makers["radius_map"] = _radius(records)
    makers["sensitivities"] = _sensitivities(main)
    makers["fig3_electrical"] = _fig3_electrical(main)
    written: dict[str, str] = {}
    skipped: dict[str, str] = {}
    for name, make in makers.items():  # in FIGURES order: Fig. 4 before Fig. 5
        if name not in names:
            skipped[name] = "not drawn in this call (figures turned off)"
            continue
        try:
            reason = make(Path(out_dir) / FIGURES[name])
        except Exception as e:  # a figure must not cost the run its report
            reason = f"failed: {type(e).__name__}: {e}"
            warnings.warn(f"{FIGURES[name]} not written: {reason}", RuntimeWarning, stacklevel=3)
        if reason:
            skipped[name] = reason
        else:
            written[name] = FIGURES[name]
    return written, skipped
