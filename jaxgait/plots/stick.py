"""The stick diagram of one step (the study's Fig. 4): the robot's postures at evenly
spaced times, its centre of mass, the ground; with the one-line summary of a gait that
the gait figures put in their titles."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .style import axes_or_new, colormap, floats


def knee_name(robot) -> str:
    return "RK" if float(robot.r1) + float(robot.r2) > 0 else "CK"


def gait_summary(robot, ev) -> str:
    """One line: knee, speed, L, T, C and feasibility of the evaluated gait `ev`."""
    L, T = float(ev.step_length), float(ev.period)
    feas = "feasible" if bool(ev.feasible) else "infeasible"
    return (
        f"{knee_name(robot)}, v = {L / T:.2f} m/s: L = {L:.3f} m, T = {T:.3f} s, "
        f"C = {float(ev.criterion):.1f} J/m ({feas})"
    )


def _trajectory_points(robot, q) -> dict[str, np.ndarray]:
    """Every named point (N, 2) [m] for the SSP postures q (N, 7)."""
    import jax

    import jaxgait as jg

    Xs = jax.vmap(lambda qi: jg.ssp_coordinates(robot, qi)[0])(q)
    pts = jax.vmap(lambda x: jg.points(robot, x))(Xs)
    return {k: floats(v) for k, v in pts.items()}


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
    c = np.stack([floats(pts[n]) for n, _ in _COM_BODIES], axis=-2)  # (..., 7, 2)
    return np.einsum("b,...bk->...k", m, c) / m.sum()


def frame_indices(t, n_frames: int) -> np.ndarray:
    """Indices of the samples of t nearest to n_frames evenly spaced times from t[0] to
    t[-1] (both ends included; duplicates dropped, so fewer when t is coarse)."""
    t = floats(t)
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    if n_frames == 1:
        return np.array([0])
    want = np.linspace(t[0], t[-1], int(n_frames))
    return np.unique(np.abs(t[None, :] - want[:, None]).argmin(axis=1))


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
    ax = axes_or_new(ax, figsize=(8.0, 4.6))
    t = floats(ev.t)
    pts = _trajectory_points(robot, ev.q)
    idx = frame_indices(t, n_frames)
    T = t[-1] if t[-1] > 0 else 1.0
    cmap = colormap("viridis")
    n = len(idx)
    for k, i in enumerate(idx):
        s = k / max(n - 1, 1)
        color = cmap(0.85 * (1 - s))  # light yellow-green early, dark blue-purple late
        _draw_frame(ax, robot, {nm: v[i] for nm, v in pts.items()}, k, color, 0.3 + 0.7 * s)
        if k in (0, n - 1):  # legend entries for the time colours
            ax.plot([], [], color=color, lw=2, label=f"t = {t[i]:.3f} s ({t[i] / T:.2f} T)")
    if com:
        _draw_com(ax, whole_body_com(robot, pts), idx, zorder=3 + n)
    _draw_ground(ax, pts, idx)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.legend(loc="upper right", fontsize="small", framealpha=0.85)
    ax.set_title(gait_summary(robot, ev) if title is None else title, fontsize="medium")
    return ax


def _draw_com(ax, com_xy: np.ndarray, idx, zorder: int):
    """The centre of mass's path over the step (thin) and its place in each drawn frame
    (gid "com"), above every frame."""
    ax.plot(com_xy[:, 0], com_xy[:, 1], color="tab:red", lw=0.8, alpha=0.6, zorder=1)
    ax.scatter(
        com_xy[idx, 0], com_xy[idx, 1], s=36, marker="o", facecolor="white",
        edgecolor="tab:red", linewidth=1.5, zorder=zorder, gid="com",
        label="centre of mass",
    )  # fmt: skip


def _draw_frame(ax, robot, xy: Mapping[str, np.ndarray], k: int, color, alpha: float):
    """One posture of the stick diagram: feet, legs (swing dashed), trunk, knees (the
    rolling cylinders for RK), from the points `xy` (name -> (2,)) of frame k."""
    from matplotlib.patches import Polygon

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
    _draw_knees(ax, robot, xy, color, alpha, z)


def _draw_knees(ax, robot, xy: Mapping[str, np.ndarray], color, alpha: float, z: int):
    """Both knees of one frame: RK's rolling cylinders (circles of radii r1, r2), or CK's
    joints as dots."""
    from matplotlib.patches import Circle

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
