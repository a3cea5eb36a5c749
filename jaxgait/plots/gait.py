"""Figures of one evaluated gait: its joint torques (the study's Fig. 5), its constraint
traces with the violated samples marked, and `gait_figure`, which puts them beside the
stick diagram."""

from __future__ import annotations

import numpy as np

from .stick import gait_summary, stick_diagram
from .style import JOINT_COLOR, axes_or_new, colormap, floats, pyplot, save

FEAS_TOL = -1e-9  # a constraint trace below this is violated (docs/model.md §7)


def _joint_indices(joints) -> list[int]:
    import jaxgait as jg

    if joints is None:
        return list(range(len(jg.JOINTS)))
    out = []
    for j in joints:
        if isinstance(j, str):
            if j not in jg.JOINTS:
                raise ValueError(f"unknown joint {j!r}; valid: {jg.JOINTS}")
            out.append(jg.JOINTS.index(j))
        else:
            out.append(int(j))
    return out


def torque_profiles(ev, ax=None, joints=None, normalized: bool = True):
    """Joint torques Gamma [N m] over one step (the study's Fig. 5).

    One line per joint, labelled with its name in `jg.JOINTS` (support joints solid,
    swing joints dashed; colour by ankle / knee / hip). `joints`: None for all 6, or
    names / indices of `jg.JOINTS`. `normalized`: x is t/T (default) or t [s]. The
    curves join ev's samples: evaluate the gait on a fine grid for smooth curves (e.g.
    `jg.evaluate(..., n_samples=201)`, as the study's figures do; a search's 33 nodes
    give a polygon). Returns the Axes.
    """
    import jaxgait as jg

    ax = axes_or_new(ax)
    t = floats(ev.t)
    x = t / t[-1] if normalized else t
    tau = floats(ev.torque)
    ax.axhline(0.0, color="0.6", lw=0.8, label="_nolegend_")
    for j in _joint_indices(joints):
        name = jg.JOINTS[j]
        side, kind = name.split()
        ls = "-" if side == "support" else "--"
        ax.plot(x, tau[:, j], ls=ls, color=JOINT_COLOR.get(kind), lw=1.6, label=name)
    ax.set_xlabel("t / T" if normalized else "t [s]")
    ax.set_ylabel("joint torque [N m]")
    if normalized:
        ax.set_xlim(0, 1)
    ax.legend(fontsize="small", ncol=2)
    ax.grid(alpha=0.3)
    return ax


def constraint_traces(ev, ax=None, names=None):
    """The active SSP constraint traces Psi_i (`ev.active`, names `jg.SSP_CONSTRAINTS`;
    `names`: the columns' own, `jg.sample_constraints(actuators)` for a gait with linear
    drives, whose limits' rows follow), each divided by its largest |value| over the
    step, against t/T, with the zero line.

    All must be >= 0; samples where a trace is below -1e-9 (in its own unit) are marked
    with red crosses (gid "violated") and their time spans shaded. The title says how
    many traces are violated and the worst raw value (SI unit of that trace). Returns
    the Axes.
    """
    ax = axes_or_new(ax)
    t = floats(ev.t)
    s = t / t[-1]
    ax.axhline(0.0, color="k", lw=1.0, label="_nolegend_", gid="zero")
    bad_any, n_bad, worst = _draw_traces(ax, s, floats(ev.psi), np.asarray(ev.active, bool),
                                         names)  # fmt: skip
    _shade_samples(ax, s, bad_any)
    if n_bad:
        ax.plot([], [], ls="none", marker="x", color="red", mew=1.5, label="< 0 (violated)")
    ax.set_xlim(0, 1)
    ax.set_ylim(min(-0.1, ax.get_ylim()[0]), 1.05)
    ax.set_xlabel("t / T")
    ax.set_ylabel("Psi / max|Psi|")
    status = f"{n_bad} violated, worst {worst:.2g}" if n_bad else "all >= 0"
    ax.set_title(f"constraint traces ({status})", fontsize="medium")
    ax.legend(fontsize="x-small", loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.grid(alpha=0.3)
    return ax


def _draw_traces(ax, s, psi, active, names=None):
    """Each active trace of psi (N, K) against s, divided by its largest |value|, with
    red crosses (gid "violated") at its samples below FEAS_TOL (names: the K columns';
    default `jg.SSP_CONSTRAINTS`, any further column "drive limit k"). Returns (the
    samples where any trace is violated (N,), how many traces are, the worst raw value)."""
    import jaxgait as jg

    cmap = colormap("tab20")
    bad_any = np.zeros(len(s), bool)
    n_bad, worst = 0, 0.0
    names = list(names or jg.SSP_CONSTRAINTS)
    names += [f"drive limit {k}" for k in range(psi.shape[1] - len(names))]
    for i, name in enumerate(names[: psi.shape[1]]):
        if not active[i]:
            continue
        y = psi[:, i]
        scale = np.max(np.abs(y))
        yn = y / scale if scale > 0 else y
        ax.plot(s, yn, color=cmap(i % 20), lw=1.4, label=name)
        bad = y < FEAS_TOL
        if np.any(bad):
            n_bad += 1
            bad_any |= bad
            worst = min(worst, float(y.min()))
            ax.plot(
                s[bad], yn[bad], ls="none", marker="x", color="red", ms=6, mew=1.5,
                gid="violated", label="_nolegend_",
            )  # fmt: skip
    return bad_any, n_bad, worst


def _shade_samples(ax, s, flagged):
    """Shade the span of each flagged sample of s (halfway to its neighbours) in red."""
    for k in np.flatnonzero(flagged):
        lo = 0.5 * (s[k] + s[max(k - 1, 0)])
        hi = 0.5 * (s[k] + s[min(k + 1, len(s) - 1)])
        ax.axvspan(lo, hi, color="red", alpha=0.15, lw=0)


def gait_figure(robot, ev, path=None, names=None):
    """One figure of a gait: stick diagram (left), torque profiles and constraint traces
    (right; `names`: as `constraint_traces`); the summary (knee, speed, L, T, C,
    feasibility) as its title. With `path`,
    saved there as a PNG via `save` (which also closes it from pyplot). Evaluate the gait
    on a fine grid (e.g. `n_samples=201`, `jaxgait.study.report.FIGURE_SAMPLES`) for smooth
    torque curves. Returns the Figure."""
    fig = pyplot().figure(figsize=(14.0, 6.4), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1.0])
    stick_diagram(robot, ev, ax=fig.add_subplot(gs[:, 0]), title="")
    torque_profiles(ev, ax=fig.add_subplot(gs[0, 1]))
    constraint_traces(ev, ax=fig.add_subplot(gs[1, 1]), names=names)
    extra = (
        f"; joule {float(ev.joule):.1f}, coulomb {float(ev.coulomb):.1f}, "
        f"viscous {float(ev.viscous):.1f} J/m; cost of transport "
        f"{float(ev.cost_of_transport):.3f}"
    )
    fig.suptitle(gait_summary(robot, ev) + extra)
    if path is not None:
        save(fig, path)
    return fig
