"""Figures of gaits and of speed / radius studies (matplotlib; an edge of the package).

``import jaxgait`` never imports this module (nor matplotlib); use
``from jaxgait import plots``. Every function draws with matplotlib's object API on the
Axes it is given (``ax=None`` creates a new figure) and returns that Axes, or the Figure
for multi-panel plots. Nothing is shown (no ``plt.show()``); `save` writes a PNG.

Units: lengths in m, time in s (or t/T, the normalised time), torques in N m,
criterion in J/m (energy lost per metre walked, docs/model.md §7).
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence

import numpy as np

from . import files

__all__ = [
    "PUBLISHED_COST_OF_TRANSPORT",
    "PUBLISHED_MASS",
    "PUBLISHED_GRAVITY",
    "published_criterion",
    "stick_diagram",
    "torque_profiles",
    "constraint_traces",
    "criterion_vs_speed",
    "coulomb_ratio_vs_speed",
    "rk_saving_vs_speed",
    "radius_map",
    "gait_figure",
    "save",
    "frame_indices",
    "whole_body_com",
]

# The study's cost of transport at 1 m/s (docs/model.md §8), keyed by (knee, coulomb).
PUBLISHED_COST_OF_TRANSPORT = {
    ("ck", False): 0.295,
    ("ck", True): 0.60,
    ("rk", False): 0.292,
    ("rk", True): 0.58,
}
PUBLISHED_MASS = 45.052  # kg: the sum of HYDROID's bodies (docs/model.md §3)
PUBLISHED_GRAVITY = 9.81  # m/s^2
PUBLISHED_SPEED = 1.0  # m/s
PUBLISHED_COULOMB_RATIO = {"low speed": 6.0, "high speed": 2.0}
PUBLISHED_RK_SAVING = {False: 4.6, True: 4.4}  # % (Coulomb off, on)
FEAS_TOL = -1e-9  # a constraint trace below this is violated (docs/model.md §7)

_KNEE_COLOR = {"ck": "tab:blue", "rk": "tab:orange"}
_COULOMB_STYLE = {False: ("-", "o"), True: ("--", "s")}
_COULOMB_COLOR = {False: "tab:green", True: "tab:red"}
_SET_STYLE = {"physical": "-", "paper": ":"}
_JOINT_COLOR = {"ankle": "tab:green", "knee": "tab:orange", "hip": "tab:blue"}


def published_criterion(knee: str, coulomb: bool) -> float:
    """The study's optimal criterion at 1 m/s [J/m]: cost of transport x M g."""
    cot = PUBLISHED_COST_OF_TRANSPORT[(knee.lower(), bool(coulomb))]
    return cot * PUBLISHED_MASS * PUBLISHED_GRAVITY


# --------------------------------------------------------------------------------------
# helpers


def _pyplot():
    import matplotlib.pyplot as plt  # lazy: importing this module selects no backend

    return plt


def _colormap(name):
    import matplotlib

    return matplotlib.colormaps[name]


def _axes(ax, figsize=(6.4, 4.2)):
    if ax is not None:
        return ax
    _, ax = _pyplot().subplots(figsize=figsize, layout="constrained")
    return ax


def _np(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _knee_name(robot) -> str:
    return "RK" if float(robot.r1) + float(robot.r2) > 0 else "CK"


def _gait_summary(robot, ev) -> str:
    L, T = float(ev.step_length), float(ev.period)
    feas = "feasible" if bool(ev.feasible) else "infeasible"
    return (
        f"{_knee_name(robot)}, v = {L / T:.2f} m/s: L = {L:.3f} m, T = {T:.3f} s, "
        f"C = {float(ev.criterion):.1f} J/m ({feas})"
    )


def _trajectory_points(robot, q) -> dict[str, np.ndarray]:
    """Every named point (N, 2) [m] for the SSP postures q (N, 7)."""
    import jax

    import jaxgait as jg

    Xs = jax.vmap(lambda qi: jg.ssp_coordinates(robot, qi)[0])(q)
    pts = jax.vmap(lambda x: jg.points(robot, x))(Xs)
    return {k: _np(v) for k, v in pts.items()}


_COM_BODIES = (
    ("com_foot0", "foot_mass"),
    ("com_tibia1", "tibia_mass"),
    ("com_thigh2", "thigh_mass"),
    ("com_thigh3", "thigh_mass"),
    ("com_tibia4", "tibia_mass"),
    ("com_foot5", "foot_mass"),
    ("com_trunk6", "trunk_mass"),
)


def whole_body_com(robot, pts: Mapping[str, np.ndarray]) -> np.ndarray:
    """Whole-robot centre of mass [m], (..., 2): the mass-weighted mean of the 7 bodies'
    CoMs, from a `jg.points` dict (single posture or batched)."""
    m = np.array([float(getattr(robot, f)) for _, f in _COM_BODIES])
    c = np.stack([_np(pts[n]) for n, _ in _COM_BODIES], axis=-2)  # (..., 7, 2)
    return np.einsum("b,...bk->...k", m, c) / m.sum()


def frame_indices(t, n_frames: int) -> np.ndarray:
    """Indices of the samples of t nearest to n_frames evenly spaced times from t[0] to
    t[-1] (both ends included; duplicates dropped, so fewer when t is coarse)."""
    t = _np(t)
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    if n_frames == 1:
        return np.array([0])
    want = np.linspace(t[0], t[-1], int(n_frames))
    return np.unique(np.abs(t[None, :] - want[:, None]).argmin(axis=1))


def _as_mapping(r) -> Mapping:
    """A record as a Mapping: dicts as they are, objects with `to_dict` (the study's
    GaitRecord) through it."""
    if isinstance(r, Mapping):
        return r
    if hasattr(r, "to_dict"):
        return r.to_dict()
    raise ValueError(f"a record must be a dict or have to_dict(), got {type(r).__name__}")


def _check_records(records, keys) -> list[Mapping]:
    out = []
    for i, r in enumerate(records):
        r = _as_mapping(r)
        missing = [k for k in keys if k not in r]
        if missing:
            raise ValueError(f"record {i} lacks key(s) {missing}; needs {list(keys)}")
        out.append(r)
    if not out:
        raise ValueError("records is empty")
    return out


def _converged(r) -> bool:
    """Whether a record is a converged optimum: converged is True (a record without the
    key counts as not converged) and its gait is not the stored start."""
    return r.get("converged") is True and r.get("source") != "start"


def _series(records, **match):
    """Sorted (speed, criterion, feasible, converged) arrays of the records matching
    `match`."""
    rows = [r for r in records if all(_same(r[k], v) for k, v in match.items())]
    rows.sort(key=lambda r: float(r["speed"]))
    v = np.array([float(r["speed"]) for r in rows])
    c = np.array([float(r["criterion"]) for r in rows])
    f = np.array([bool(r["feasible"]) for r in rows], dtype=bool)
    ok = np.array([_converged(r) for r in rows], dtype=bool)
    return v, c, f, ok


def _same(a, b) -> bool:
    if isinstance(b, str):
        return str(a).lower() == b
    if isinstance(b, bool):
        return bool(a) == b
    return a == b


def _paired_arrays(records, key, a, b, **match):
    """Speeds where both records (key = a) and (key = b) exist under `match`, with their
    criteria, joint feasibility and joint convergence."""
    va, ca, fa, oka = _series(records, **{key: a}, **match)
    vb, cb, fb, okb = _series(records, **{key: b}, **match)
    common = np.intersect1d(va, vb)
    ia, ib = np.searchsorted(va, common), np.searchsorted(vb, common)
    return common, ca[ia], cb[ib], fa[ia] & fb[ib], oka[ia] & okb[ib]


def _plot_series(ax, x, y, feas, conv, color, ls, marker, label):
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


def _status_proxies(ax, any_bad: bool, any_weak: bool):
    """Legend entries for the infeasible and the not-converged markers."""
    if any_weak:
        ax.plot([], [], ls="none", marker="o", mfc="white", mec="0.4", mew=1.4,
                label="not converged")  # fmt: skip
    if any_bad:
        ax.plot([], [], ls="none", marker="x", color="0.3", mew=1.6, label="infeasible")


# --------------------------------------------------------------------------------------
# one gait


def stick_diagram(robot, ev, n_frames: int = 8, ax=None, com: bool = True, title=None):
    """Successive postures of one step (the study's Fig. 4), from t = 0 to T.

    Every link is drawn: feet as polygons heel-ankle-toe, tibias and thighs (for RK knees
    with r1 + r2 > 0 also the rolling cylinders, circles of radii r1 on the tibia and r2
    on the thigh, and the bar C1C2 between their centres), the trunk from the hip to its
    top. The swing leg is dashed. Later frames are darker and more opaque. With `com`,
    the whole-robot centre of mass of each frame (mass-weighted mean of the 7 bodies'
    CoMs) is marked (a scatter with gid "com") and its path over the step drawn thinly.
    Axes: x and z [m], equal aspect, ground line at z = 0. `title=None` writes a summary
    (knee, speed, L, T, C); pass "" for none. Returns the Axes.

    Artists carry gids for inspection: f"frame{k}_support_foot", f"frame{k}_swing_foot"
    (polygons), f"frame{k}_support_leg", f"frame{k}_swing_leg", f"frame{k}_trunk".
    """
    ax = _axes(ax, figsize=(8.0, 4.6))
    t = _np(ev.t)
    pts = _trajectory_points(robot, ev.q)
    idx = frame_indices(t, n_frames)
    T = t[-1] if t[-1] > 0 else 1.0
    cmap = _colormap("viridis")
    n = len(idx)
    for k, i in enumerate(idx):
        s = k / max(n - 1, 1)
        color = cmap(0.85 * (1 - s))  # light yellow-green early, dark blue-purple late
        _draw_frame(ax, robot, {nm: v[i] for nm, v in pts.items()}, k, color, 0.3 + 0.7 * s)
        if k in (0, n - 1):  # legend entries for the time colours
            ax.plot([], [], color=color, lw=2, label=f"t = {t[i]:.3f} s ({t[i] / T:.2f} T)")
    if com:
        com_xy = whole_body_com(robot, pts)
        ax.plot(com_xy[:, 0], com_xy[:, 1], color="tab:red", lw=0.8, alpha=0.6, zorder=1)
        ax.scatter(
            com_xy[idx, 0], com_xy[idx, 1], s=36, marker="o", facecolor="white",
            edgecolor="tab:red", linewidth=1.5, zorder=3 + n, gid="com",
            label="centre of mass",
        )  # fmt: skip
    _draw_ground(ax, pts, idx)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.legend(loc="upper right", fontsize="small", framealpha=0.85)
    ax.set_title(_gait_summary(robot, ev) if title is None else title, fontsize="medium")
    return ax


def _draw_frame(ax, robot, xy: Mapping[str, np.ndarray], k: int, color, alpha: float):
    """One posture of the stick diagram: feet, legs (swing dashed), trunk, knees (the
    rolling cylinders for RK), from the points `xy` (name -> (2,)) of frame k."""
    from matplotlib.patches import Circle, Polygon

    z = 2 + k
    kw = dict(color=color, alpha=alpha, zorder=z, solid_capstyle="round")
    for side, names in (("support", ("heel0", "ankle0", "toe0")),
                        ("swing", ("heel5", "ankle5", "toe5"))):  # fmt: skip
        ax.add_patch(Polygon(
            np.array([xy[nm] for nm in names]), closed=True, facecolor=color, edgecolor=color,
            alpha=alpha, lw=1.2, zorder=z, gid=f"frame{k}_{side}_foot",
        ))  # fmt: skip
    sup = np.array([xy[nm] for nm in ("ankle0", "knee_c1", "knee_c2", "hip")])
    swg = np.array([xy[nm] for nm in ("hip", "knee_c2_swing", "knee_c1_swing", "ankle5")])
    trunk = np.array([xy["hip"], xy["trunk_top"]])
    ax.plot(sup[:, 0], sup[:, 1], lw=2.0, gid=f"frame{k}_support_leg", **kw)
    ax.plot(swg[:, 0], swg[:, 1], lw=1.6, ls="--", gid=f"frame{k}_swing_leg", **kw)
    ax.plot(trunk[:, 0], trunk[:, 1], lw=3.0, gid=f"frame{k}_trunk", **kw)
    ax.plot(*sup[-1], "o", ms=4, color=color, alpha=alpha, zorder=z)  # hip joint
    r1, r2 = float(robot.r1), float(robot.r2)
    if r1 + r2 > 0:
        for c1, c2 in (("knee_c1", "knee_c2"), ("knee_c1_swing", "knee_c2_swing")):
            for name, r in ((c1, r1), (c2, r2)):
                if r > 0:
                    ax.add_patch(Circle(xy[name], r, fill=False, edgecolor=color, alpha=alpha,
                                        lw=0.9, zorder=z))  # fmt: skip
    else:
        for name in ("knee_c1", "knee_c1_swing"):
            ax.plot(*xy[name], "o", ms=3, color=color, alpha=alpha, zorder=z)


def _draw_ground(ax, pts, idx):
    """The ground (a line at z = 0, gid "ground", light grey below it) and equal-aspect
    limits around the drawn frames."""
    allx = np.concatenate([pts[nm][idx, 0] for nm in pts])
    allz = np.concatenate([pts[nm][idx, 1] for nm in pts])
    pad = 0.08
    x0, x1 = allx.min() - pad, allx.max() + pad
    ax.axhline(0.0, color="0.25", lw=1.2, zorder=1, gid="ground")
    ax.fill_between([x0, x1], -0.04, 0.0, color="0.85", zorder=0, lw=0)
    ax.update_datalim([(x0, -0.04), (x1, allz.max() + pad)])
    ax.margins(0.0)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")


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

    ax = _axes(ax)
    t = _np(ev.t)
    x = t / t[-1] if normalized else t
    tau = _np(ev.torque)
    ax.axhline(0.0, color="0.6", lw=0.8, label="_nolegend_")
    for j in _joint_indices(joints):
        name = jg.JOINTS[j]
        side, kind = name.split()
        ls = "-" if side == "support" else "--"
        ax.plot(x, tau[:, j], ls=ls, color=_JOINT_COLOR.get(kind), lw=1.6, label=name)
    ax.set_xlabel("t / T" if normalized else "t [s]")
    ax.set_ylabel("joint torque [N m]")
    if normalized:
        ax.set_xlim(0, 1)
    ax.legend(fontsize="small", ncol=2)
    ax.grid(alpha=0.3)
    return ax


def constraint_traces(ev, ax=None):
    """The active SSP constraint traces Psi_i (`ev.active`, names `jg.SSP_CONSTRAINTS`),
    each divided by its largest |value| over the step, against t/T, with the zero line.

    All must be >= 0; samples where a trace is below -1e-9 (in its own unit) are marked
    with red crosses (gid "violated") and their time spans shaded. The title says how
    many traces are violated and the worst raw value (SI unit of that trace). Returns
    the Axes.
    """
    import jaxgait as jg

    ax = _axes(ax)
    t = _np(ev.t)
    s = t / t[-1]
    psi = _np(ev.psi)
    active = np.asarray(ev.active, dtype=bool)
    cmap = _colormap("tab20")
    ax.axhline(0.0, color="k", lw=1.0, label="_nolegend_", gid="zero")
    bad_any = np.zeros(len(t), bool)
    n_bad, worst = 0, 0.0
    for i, name in enumerate(jg.SSP_CONSTRAINTS):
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
    # shade the spans (between neighbouring samples) where any trace is violated
    for k in np.flatnonzero(bad_any):
        lo = 0.5 * (s[k] + s[max(k - 1, 0)])
        hi = 0.5 * (s[k] + s[min(k + 1, len(s) - 1)])
        ax.axvspan(lo, hi, color="red", alpha=0.15, lw=0)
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


def gait_figure(robot, ev, path=None):
    """One figure of a gait: stick diagram (left), torque profiles and constraint traces
    (right); the summary (knee, speed, L, T, C, feasibility) as its title. With `path`,
    saved there as a PNG via `save` (which also closes it from pyplot). Evaluate the gait
    on a fine grid (e.g. `n_samples=201`, `jaxgait.study.report.FIGURE_SAMPLES`) for smooth
    torque curves. Returns the Figure."""
    plt = _pyplot()
    fig = plt.figure(figsize=(14.0, 6.4), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1.0])
    stick_diagram(robot, ev, ax=fig.add_subplot(gs[:, 0]), title="")
    torque_profiles(ev, ax=fig.add_subplot(gs[0, 1]))
    constraint_traces(ev, ax=fig.add_subplot(gs[1, 1]))
    extra = (
        f"; joule {float(ev.joule):.1f}, coulomb {float(ev.coulomb):.1f}, "
        f"viscous {float(ev.viscous):.1f} J/m; cost of transport "
        f"{float(ev.cost_of_transport):.3f}"
    )
    fig.suptitle(_gait_summary(robot, ev) + extra)
    if path is not None:
        save(fig, path)
    return fig


# --------------------------------------------------------------------------------------
# studies over speed


_RECORD_KEYS = ("knee", "coulomb", "constraints", "speed", "criterion", "feasible")
_PUBLISHED_MARKER = {"ck": ("*", 300), "rk": ("D", 55)}  # CK and RK nearly coincide


def _published_markers(ax):
    """The study's four optima at 1 m/s (cost of transport x M g): CK a large star, RK a
    small diamond (knee: shape and colour), filled with Coulomb on and hollow with it
    off; each its own legend entry (gid "published")."""
    for (knee, coulomb), cot in PUBLISHED_COST_OF_TRANSPORT.items():
        marker, size = _PUBLISHED_MARKER[knee]
        color = _KNEE_COLOR[knee]
        ax.scatter(
            [PUBLISHED_SPEED], [published_criterion(knee, coulomb)], marker=marker, s=size,
            facecolors=color if coulomb else "white", edgecolors="k" if coulomb else color,
            linewidths=0.9 if coulomb else 1.6, zorder=6 if knee == "rk" else 5,
            gid="published",
            label=f"study: {knee.upper()}, Coulomb {'on' if coulomb else 'off'} ({cot:g})",
        )  # fmt: skip


def criterion_vs_speed(records, constraints: str = "physical", ax=None, published=True):
    """Optimal criterion C [J/m] against speed [m/s] for CK/RK x Coulomb off/on (the
    study's Fig. 3), from records of constraint set `constraints`: dicts (or the study's
    GaitRecords) with keys knee "ck"/"rk", coulomb (bool), constraints
    "paper"/"physical", speed, criterion, feasible, and optionally converged and source.

    Colour: knee; line style and marker shape: Coulomb (solid circles off, dashed
    squares on). A line joins each series' feasible points; converged optima get filled
    markers, feasible ones that did not converge (converged not True — a record without
    the key counts as not converged — or source "start", the unoptimised starting
    gait) hollow ones (gid "not_converged", legend entry "not converged"), infeasible
    ones crosses (gid "infeasible"). With `published`, the study's four optima at 1 m/s
    (cost of transport x M g, M = 45.052 kg, g = 9.81): a star for CK, a diamond for
    RK, filled with Coulomb on, hollow with it off, each its own legend entry (gid
    "published"). Returns the Axes.
    """
    records = _check_records(records, _RECORD_KEYS)
    constraints = str(constraints).lower()
    ax = _axes(ax)
    any_bad = any_weak = False
    for knee in ("ck", "rk"):
        for coulomb in (False, True):
            v, c, f, ok = _series(records, knee=knee, coulomb=coulomb, constraints=constraints)
            if len(v) == 0:
                continue
            ls, marker = _COULOMB_STYLE[coulomb]
            label = f"{knee.upper()}, Coulomb {'on' if coulomb else 'off'}"
            _plot_series(ax, v, c, f, ok, _KNEE_COLOR[knee], ls, marker, label)
            any_bad |= bool(np.any(~f))
            any_weak |= bool(np.any(f & ~ok))
    if published:
        _published_markers(ax)
    _status_proxies(ax, any_bad, any_weak)
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("optimal criterion C [J/m]")
    ax.set_title(f'optimal criterion ("{constraints}" constraints)', fontsize="medium")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize="x-small", ncol=2)
    ax.grid(alpha=0.3)
    return ax


def _sets(records):
    names = sorted({str(r["constraints"]).lower() for r in records})
    return sorted(names, key=lambda s: s != "physical")


def coulomb_ratio_vs_speed(records, ax=None):
    """C(Coulomb on) / C(Coulomb off) against speed [m/s], one line per knee (colour)
    and constraint set (solid "physical", dotted "paper"), from the same records as
    `criterion_vs_speed`, paired at equal speed. Points where either optimum is
    infeasible are crosses (gid "infeasible"), where either did not converge hollow
    markers (gid "not_converged"). Grey dashed reference lines at the
    study's ratios, ~6 at low speed and ~2 at high speed (gid "reference"), with a light
    band between them. Returns the Axes.
    """
    records = _check_records(records, _RECORD_KEYS)
    ax = _axes(ax)
    lo, hi = PUBLISHED_COULOMB_RATIO["high speed"], PUBLISHED_COULOMB_RATIO["low speed"]
    ax.axhspan(lo, hi, color="0.9", zorder=0)
    for name, y in PUBLISHED_COULOMB_RATIO.items():
        ax.axhline(y, color="0.4", ls="--", lw=1.0, gid="reference", label="_nolegend_")
        ax.annotate(
            f"study: ~{y:g} ({name})", (1.0, y), xycoords=("axes fraction", "data"),
            xytext=(-4, 3), textcoords="offset points", ha="right", fontsize="small",
            color="0.3",
        )  # fmt: skip
    any_bad = any_weak = False
    for cset in _sets(records):
        for knee in ("ck", "rk"):
            v, off, on, f, ok = _paired_arrays(records, "coulomb", False, True, knee=knee,
                                        constraints=cset)  # fmt: skip
            if len(v) == 0:
                continue
            label = f'{knee.upper()}, "{cset}"'
            ls = _SET_STYLE.get(cset, "-.")
            _plot_series(ax, v, on / off, f, ok, _KNEE_COLOR[knee], ls, "o", label)
            any_bad |= bool(np.any(~f))
            any_weak |= bool(np.any(f & ~ok))
    _status_proxies(ax, any_bad, any_weak)
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("C(Coulomb on) / C(Coulomb off)")
    ax.set_title("effect of Coulomb friction", fontsize="medium")
    ax.set_ylim(bottom=min(1.0, ax.get_ylim()[0]))
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return ax


def rk_saving_vs_speed(records, ax=None):
    """RK saving 100 (C_CK - C_RK) / C_CK [%] against speed [m/s], one line per Coulomb
    setting (colour) and constraint set (solid "physical", dotted "paper"), paired at
    equal speed. Crosses where either optimum is infeasible (gid "infeasible"), hollow
    markers where either did not converge (gid "not_converged").
    Horizontal reference lines at the study's average savings, 4.6 % (Coulomb off) and
    4.4 % (on), in the setting's colour (gid "reference"). Returns the Axes.
    """
    records = _check_records(records, _RECORD_KEYS)
    ax = _axes(ax)
    ax.axhline(0.0, color="0.5", lw=0.8, label="_nolegend_")
    for coulomb, y in PUBLISHED_RK_SAVING.items():
        ax.axhline(
            y, color=_COULOMB_COLOR[coulomb], ls="--", lw=1.0, alpha=0.8, gid="reference",
            label=f"study, Coulomb {'on' if coulomb else 'off'}: {y:g} %",
        )  # fmt: skip
    any_bad = any_weak = False
    for cset in _sets(records):
        for coulomb in (False, True):
            v, ck, rk, f, ok = _paired_arrays(records, "knee", "ck", "rk", coulomb=coulomb,
                                       constraints=cset)  # fmt: skip
            if len(v) == 0:
                continue
            label = f'Coulomb {"on" if coulomb else "off"}, "{cset}"'
            ls = _SET_STYLE.get(cset, "-.")
            saving = 100.0 * (ck - rk) / ck
            _plot_series(ax, v, saving, f, ok, _COULOMB_COLOR[coulomb], ls, "o", label)
            any_bad |= bool(np.any(~f))
            any_weak |= bool(np.any(f & ~ok))
    _status_proxies(ax, any_bad, any_weak)
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("RK saving 100 (C_CK - C_RK) / C_CK [%]")
    ax.set_title("rolling knees vs revolute knees", fontsize="medium")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return ax


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres v (midpoints; half a step beyond the ends)."""
    if len(v) == 1:
        return np.array([v[0] - 0.005, v[0] + 0.005])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def radius_map(records, ax=None):
    """Criterion C [J/m] over the knee radii (r1, r2) [m], one panel per speed.

    records: dicts with keys r1, r2 [m], speed [m/s], criterion [J/m], feasible. Each
    panel is a colour map over the (r1, r2) grid (cells without a record left blank), its
    own colour bar; infeasible cells are crossed (gid "infeasible") and the best
    feasible cell is starred (gid "best"). `ax`: None (a new figure), or one Axes per
    speed (a single Axes when there is one speed). Returns the Figure.
    """
    records = _check_records(records, ("r1", "r2", "speed", "criterion", "feasible"))
    speeds = sorted({float(r["speed"]) for r in records})
    if ax is None:
        n = len(speeds)
        ncol = min(n, 3)
        nrow = -(-n // ncol)
        fig, axs = _pyplot().subplots(
            nrow, ncol, figsize=(4.6 * ncol, 3.9 * nrow), layout="constrained", squeeze=False
        )
        axs = list(axs.ravel())
        for extra in axs[n:]:
            extra.set_visible(False)
        axs = axs[:n]
    else:
        axs = [ax] if not isinstance(ax, Sequence | np.ndarray) else list(np.ravel(ax))
        if len(axs) != len(speeds):
            raise ValueError(f"radius_map needs {len(speeds)} Axes (one per speed), got {len(axs)}")
        fig = axs[0].figure
    for a, v in zip(axs, speeds, strict=True):
        _radius_panel(fig, a, [r for r in records if float(r["speed"]) == v], v)
    return fig


def _radius_panel(fig, a, rows, v):
    """One speed's panel of `radius_map`: the colour map, its colour bar, crosses at the
    infeasible cells, a star at the best feasible one."""
    r1s = np.unique([float(r["r1"]) for r in rows])
    r2s = np.unique([float(r["r2"]) for r in rows])
    C = np.full((len(r2s), len(r1s)), np.nan)
    F = np.zeros_like(C, dtype=bool)
    for r in rows:
        i, j = np.searchsorted(r2s, float(r["r2"])), np.searchsorted(r1s, float(r["r1"]))
        C[i, j], F[i, j] = float(r["criterion"]), bool(r["feasible"])
    mesh = a.pcolormesh(_edges(r1s), _edges(r2s), np.ma.masked_invalid(C), cmap="viridis",
                        shading="flat")  # fmt: skip
    fig.colorbar(mesh, ax=a, label="C [J/m]")
    has = np.isfinite(C)
    bi, bj = np.nonzero(has & ~F)
    if len(bi):
        a.plot(r1s[bj], r2s[bi], ls="none", marker="x", color="red", ms=8, mew=1.8,
               gid="infeasible", label="infeasible")  # fmt: skip
    good = np.where(has & F, C, np.inf)
    if np.isfinite(good).any():
        i, j = np.unravel_index(np.argmin(good), good.shape)
        a.plot(r1s[j], r2s[i], ls="none", marker="*", color="white", mec="k", ms=14,
               gid="best", label=f"best feasible: {C[i, j]:.1f} J/m")  # fmt: skip
    if np.isfinite(C[0, 0]) and r1s[0] == 0 and r2s[0] == 0:
        a.annotate("CK", (0.0, 0.0), ha="center", va="center", fontsize="small", color="w")
    a.set_xlabel("r1 (tibia) [m]")
    a.set_ylabel("r2 (thigh) [m]")
    a.set_title(f"v = {v:g} m/s", fontsize="medium")
    if len(bi) or np.isfinite(good).any():
        a.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2,
                 frameon=False)  # fmt: skip


# --------------------------------------------------------------------------------------
# output


def save(fig, path, dpi: int = 120):
    """Write `fig` as a PNG at `path` atomically (`jaxgait.files.atomic_write`: a
    temporary file in the same folder, then `os.replace`), creating parent folders; then
    close the figure (pyplot). Accepts a Figure or an Axes (its figure). Returns the
    path."""
    if not hasattr(fig, "savefig"):
        fig = fig.figure
    try:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        files.atomic_write(path, buf.getvalue())
    finally:
        _pyplot().close(fig)
    return os.fspath(path)
