"""jaxgait.plots: every figure on real gaits or synthetic study records (tests/helpers.py),
with content checks against independent computations; PNGs written by a few of them."""

import os
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

import jaxgait as jg  # noqa: E402
from jaxgait import plots  # noqa: E402
from jaxgait.study import report  # noqa: E402
from jaxgait.study.records import GaitRecord  # noqa: E402

from helpers import (  # noqa: E402  # isort: skip
    M_G, SPEEDS, assert_png, by_gid, find, labelled_lines, make_records,
)  # fmt: skip

ACT = jg.hydroid_actuators(coulomb=True)
FINE = report.FIGURE_SAMPLES
PHYS_BAD = tuple(("rk", c, "physical", v) for c in (False, True) for v in (1.3, 1.4))
PHYS_WEAK = (("ck", False, "physical", 0.5), ("rk", True, "physical", 0.9))
START = ("ck", True, "physical", 0.2)  # its best gait is the stored start: not optimised


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def gaits():
    out = {}
    for knee in ("ck", "rk"):
        robot = jg.hydroid(knee)
        # the report's grid: one compilation for this module and the report's figures
        ev = jg.evaluate(robot, ACT, jg.initial_params(robot, 1.0), 1.0, n_samples=FINE)
        out[knee] = (robot, ev)
    return out


def synthetic_records(**kw):
    """13 speeds x (CK, RK) x (Coulomb off, on) x (paper, physical), study-like numbers
    (helpers.model_criterion); 4 physical optima infeasible, 2 not converged, one the
    stored start."""
    recs = make_records(infeasible=PHYS_BAD, unconverged=PHYS_WEAK, with_p=False, **kw)
    find(recs, *START)["source"] = "start"
    return recs


def weak(r):
    """Feasible but not a converged optimum (the figures' hollow markers)."""
    return r["feasible"] and (r.get("converged") is not True or r["source"] == "start")


def test_importing_jaxgait_does_not_import_matplotlib():
    code = (
        "import sys, jaxgait; assert 'matplotlib' not in sys.modules;"
        "from jaxgait import plots; assert 'matplotlib.pyplot' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ})


# every public name the plots had as one module, before they became the package jaxgait/plots/
PUBLIC_NAMES = (
    "FEAS_TOL", "PUBLISHED_COST_OF_TRANSPORT", "PUBLISHED_COULOMB_RATIO", "PUBLISHED_GRAVITY",
    "PUBLISHED_MASS", "PUBLISHED_RK_SAVING", "PUBLISHED_SPEED", "constraint_traces",
    "coulomb_ratio_vs_speed", "criterion_vs_speed", "frame_indices", "gait_figure",
    "published_criterion", "radius_map", "rk_saving_vs_speed", "save", "stick_diagram",
    "torque_profiles", "whole_body_com",
)  # fmt: skip


def test_the_public_names_are_all_there():
    missing = [name for name in PUBLIC_NAMES if not hasattr(plots, name)]
    assert not missing, missing
    assert set(plots.__all__) <= set(PUBLIC_NAMES)
    assert all(hasattr(plots, name) for name in plots.__all__)
    assert callable(plots._pyplot)  # jaxgait/study/published_report.py uses it
    assert plots.published_criterion("ck", True) == 0.60 * 45.052 * 9.81


@pytest.mark.parametrize("knee", ["ck", "rk"])
def test_stick_diagram(gaits, knee):
    robot, ev = gaits[knee]
    ax = plots.stick_diagram(robot, ev, n_frames=8)
    assert isinstance(ax, Axes)
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "z [m]"
    assert ax.get_aspect() == 1.0
    assert "1.00 m/s" in ax.get_title() and knee.upper() in ax.get_title()

    t = np.asarray(ev.t)
    idx = np.unique([np.argmin(np.abs(t - s)) for s in np.linspace(0, t[-1], 8)])
    assert len(idx) == 8
    feet = [p for p in ax.patches if isinstance(p, Polygon)]
    assert len(feet) == 16
    # independent positions from jg.points, frame by frame
    fields = ["foot", "tibia", "thigh", "thigh", "tibia", "foot", "trunk"]
    masses = np.array([float(getattr(robot, f + "_mass")) for f in fields])
    coms = ["com_foot0", "com_tibia1", "com_thigh2", "com_thigh3", "com_tibia4", "com_foot5"]
    coms.append("com_trunk6")
    want_com = []
    for k, i in enumerate(idx):
        X, _ = jg.ssp_coordinates(robot, ev.q[i])
        pts = {n: np.asarray(v) for n, v in jg.points(robot, X).items()}
        want_com.append(sum(m * pts[n] for m, n in zip(masses, coms)) / masses.sum())
        (sup,) = by_gid(ax, f"frame{k}_support_foot")
        (swg,) = by_gid(ax, f"frame{k}_swing_foot")
        np.testing.assert_allclose(sup.get_xy()[:3], [pts["heel0"], pts["ankle0"], pts["toe0"]],
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(swg.get_xy()[:3], [pts["heel5"], pts["ankle5"], pts["toe5"]],
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(sup.get_xy()[[0, 2], 1], 0.0, atol=1e-12)  # support flat
        (trunk,) = by_gid(ax, f"frame{k}_trunk")
        np.testing.assert_allclose(trunk.get_xydata(), [pts["hip"], pts["trunk_top"]], atol=1e-12)
        assert len(by_gid(ax, f"frame{k}_support_leg")) == 1
        assert len(by_gid(ax, f"frame{k}_swing_leg")) == 1
    # at t = 0 every ground-contact point (heel, toe of both feet) is at z = 0
    (sup0,) = by_gid(ax, "frame0_support_foot")
    (swg0,) = by_gid(ax, "frame0_swing_foot")
    np.testing.assert_allclose(sup0.get_xy()[[0, 2], 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(swg0.get_xy()[[0, 2], 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(swg0.get_xy()[0, 0], -float(ev.step_length) - robot.heel_to_ankle,
                               atol=1e-12)  # fmt: skip
    (com,) = by_gid(ax, "com")
    np.testing.assert_allclose(com.get_offsets(), np.array(want_com), atol=1e-12)
    assert 0.6 < np.min(np.array(want_com)[:, 1]) < 1.0  # CoM near hip height
    assert len(by_gid(ax, "ground")) == 1
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(circles) == (4 * 8 if knee == "rk" else 0)
    if knee == "rk":
        assert {round(c.get_radius(), 12) for c in circles} == {0.05}


def test_stick_diagram_options(gaits):
    robot, ev = gaits["ck"]
    fig, ax = plt.subplots()
    out = plots.stick_diagram(robot, ev, n_frames=3, ax=ax, com=False, title="mine")
    assert out is ax and ax.get_title() == "mine"
    assert by_gid(ax, "com") == [] and len(by_gid(ax, "frame2_trunk")) == 1
    assert by_gid(ax, "frame3_trunk") == []


def test_torque_profiles(gaits):
    _, ev = gaits["ck"]
    ax = plots.torque_profiles(ev)
    lines = labelled_lines(ax)
    assert [ln.get_label() for ln in lines] == list(jg.JOINTS)
    t = np.asarray(ev.t)
    for j, ln in enumerate(lines):
        np.testing.assert_allclose(ln.get_xdata(), t / t[-1])
        np.testing.assert_allclose(ln.get_ydata(), np.asarray(ev.torque)[:, j])
    assert ax.get_xlabel() == "t / T" and "[N m]" in ax.get_ylabel()
    ax2 = plots.torque_profiles(ev, joints=["swing knee", 0], normalized=False)
    lines2 = labelled_lines(ax2)
    assert [ln.get_label() for ln in lines2] == ["swing knee", "support ankle"]
    np.testing.assert_allclose(lines2[0].get_xdata(), t)
    assert ax2.get_xlabel() == "t [s]"
    with pytest.raises(ValueError, match="unknown joint"):
        plots.torque_profiles(ev, joints=["elbow"])


def test_constraint_traces_feasible_and_paper(gaits):
    robot, ev = gaits["rk"]
    ax = plots.constraint_traces(ev)
    lines = labelled_lines(ax)
    on = np.asarray(ev.active)  # (the hip-height rows are off: no bounds given)
    assert [ln.get_label() for ln in lines] == list(np.array(jg.SSP_CONSTRAINTS)[on])
    assert on.sum() == 11
    psi = np.asarray(ev.psi)[:, on]
    for i, ln in enumerate(lines):
        assert np.max(np.abs(ln.get_ydata())) == pytest.approx(1.0)
        np.testing.assert_allclose(ln.get_ydata(), psi[:, i] / np.max(np.abs(psi[:, i])))
    n_bad = int(np.sum(psi.min(axis=0) < -1e-9))  # 0 for a feasible starting gait
    assert len(by_gid(ax, "violated")) == n_bad
    assert ("all >= 0" in ax.get_title()) == (n_bad == 0)
    (zero,) = by_gid(ax, "zero")
    assert list(zero.get_ydata()) == [0, 0]
    ev_paper = jg.evaluate(robot, ACT, jg.initial_params(robot, 1.0), 1.0, n_samples=FINE,
                          constraints="paper")  # fmt: skip
    ax_p = plots.constraint_traces(ev_paper)
    assert [ln.get_label() for ln in labelled_lines(ax_p)] == list(jg.SSP_CONSTRAINTS[:7])


def test_constraint_traces_marks_violations(gaits):
    _, ev = gaits["ck"]
    psi = np.asarray(ev.psi).copy()
    psi[10:14, 3] = -0.01  # support knee hyperextended on 4 samples
    psi[20, 9] = -1e-8  # a tiny slip
    ax = plots.constraint_traces(ev._replace(psi=psi))
    marks = by_gid(ax, "violated")
    assert len(marks) == 2
    s = np.asarray(ev.t) / float(ev.t[-1])
    np.testing.assert_allclose(marks[0].get_xdata(), s[10:14])
    np.testing.assert_allclose(marks[1].get_xdata(), [s[20]])
    assert all(y < 0 for y in marks[0].get_ydata())
    assert "2 violated" in ax.get_title()


def test_criterion_vs_speed(tmp_path):
    recs = synthetic_records()
    phys = [r for r in recs if r["constraints"] == "physical"]
    ax = plots.criterion_vs_speed(recs, constraints="physical")
    lines = labelled_lines(ax)
    labels = [ln.get_label() for ln in lines]
    assert labels[:4] == ["CK, Coulomb off", "CK, Coulomb on", "RK, Coulomb off", "RK, Coulomb on"]
    ck_on = [r for r in phys if r["knee"] == "ck" and r["coulomb"]]
    np.testing.assert_allclose(lines[1].get_xdata(), [r["speed"] for r in ck_on])
    np.testing.assert_allclose(lines[1].get_ydata(), [r["criterion"] for r in ck_on])
    # filled markers at the converged optima only; the start (0.2 m/s) is not one
    assert lines[1].get_markevery() == [not weak(r) for r in ck_on]
    assert lines[1].get_markevery()[0] is False
    # not converged or not optimised: hollow markers, drawn, with a legend entry
    hollow = by_gid(ax, "not_converged")
    assert sum(len(h.get_xdata()) for h in hollow) == sum(map(weak, phys)) == 3
    assert all(h.get_markerfacecolor() == "white" for h in hollow)
    xs = sorted(float(x) for h in hollow for x in h.get_xdata())
    assert xs == [0.2, 0.5, 0.9]
    # infeasible optima are drawn (crosses), not dropped
    crosses = by_gid(ax, "infeasible")
    assert sum(len(c.get_xdata()) for c in crosses) == len(PHYS_BAD) == 4
    assert all(c.get_marker() == "x" for c in crosses)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "not converged" in legend and "infeasible" in legend
    # the study's four numbers at 1 m/s, in J/m, each its own marker and legend entry
    pub = by_gid(ax, "published")
    assert len(pub) == 4
    want = {("ck", False): 0.295, ("ck", True): 0.60, ("rk", False): 0.292, ("rk", True): 0.58}
    for pc, ((knee, coulomb), cot) in zip(pub, want.items(), strict=True):
        np.testing.assert_allclose(pc.get_offsets(), [[1.0, cot * M_G]])
        label = f"study: {knee.upper()}, Coulomb {'on' if coulomb else 'off'} ({cot:g})"
        assert pc.get_label() == label and label in legend
        white = np.allclose(pc.get_facecolor()[0], [1, 1, 1, 1])
        assert white == (not coulomb)  # filled with Coulomb on, hollow with it off
    shape = [tuple(map(tuple, pc.get_paths()[0].vertices.round(6))) for pc in pub]
    assert shape[0] == shape[1] and shape[2] == shape[3] and shape[0] != shape[2]  # CK / RK
    assert "[J/m]" in ax.get_ylabel() and "[m/s]" in ax.get_xlabel()
    assert by_gid(plots.criterion_vs_speed(recs, "paper", published=False), "published") == []
    with pytest.raises(ValueError, match="lacks key"):
        plots.criterion_vs_speed([{"knee": "ck"}])
    path = tmp_path / "criterion.png"
    plots.save(ax.figure, path)
    assert_png(path)


def test_criterion_vs_speed_records_and_old_records():
    recs = synthetic_records()
    ax = plots.criterion_vs_speed([GaitRecord.from_dict(r) for r in recs], "paper")
    ax_d = plots.criterion_vs_speed(recs, "paper")
    for a, b in zip(labelled_lines(ax), labelled_lines(ax_d), strict=True):
        np.testing.assert_array_equal(a.get_ydata(), b.get_ydata())
    assert by_gid(ax, "not_converged") == []  # the paper set: all converged
    # records without the convergence keys: every point hollow (unknown = not converged)
    old = synthetic_records(old=True)
    ax = plots.criterion_vs_speed(old, "paper")
    n = sum(len(h.get_xdata()) for h in by_gid(ax, "not_converged"))
    assert n == sum(r["constraints"] == "paper" for r in old) == 52


def test_coulomb_ratio_vs_speed():
    recs = synthetic_records()
    ax = plots.coulomb_ratio_vs_speed(recs)
    lines = {ln.get_label(): ln for ln in labelled_lines(ax)}
    assert set(lines) >= {'CK, "physical"', 'RK, "physical"', 'CK, "paper"', 'RK, "paper"'}
    for (knee, cset), name in ((("ck", "paper"), 'CK, "paper"'),
                               (("rk", "physical"), 'RK, "physical"')):  # fmt: skip
        pairs = [(find(recs, knee, False, cset, v), find(recs, knee, True, cset, v))
                 for v in SPEEDS]  # fmt: skip
        pairs = [(a, b) for a, b in pairs if a["feasible"] and b["feasible"]]
        np.testing.assert_allclose(lines[name].get_xdata(), [a["speed"] for a, _ in pairs])
        np.testing.assert_allclose(lines[name].get_ydata(),
                                   [b["criterion"] / a["criterion"] for a, b in pairs])  # fmt: skip
    assert sum(len(c.get_xdata()) for c in by_gid(ax, "infeasible")) == 2
    # a pair is hollow when either problem is not a converged optimum
    assert sum(len(h.get_xdata()) for h in by_gid(ax, "not_converged")) == 3
    refs = sorted(ln.get_ydata()[0] for ln in by_gid(ax, "reference"))
    assert refs == [2.0, 6.0]


def test_rk_saving_vs_speed(tmp_path):
    recs = synthetic_records()
    ax = plots.rk_saving_vs_speed(recs)
    lines = {ln.get_label(): ln for ln in labelled_lines(ax)}
    want = [100 * (1 - find(recs, "rk", True, "paper", v)["criterion"]
                   / find(recs, "ck", True, "paper", v)["criterion"]) for v in SPEEDS]  # fmt: skip
    np.testing.assert_allclose(lines['Coulomb on, "paper"'].get_ydata(), want)
    np.testing.assert_allclose(lines['Coulomb off, "physical"'].get_xdata(),
                               [v for v in SPEEDS if v < 1.25])  # fmt: skip
    refs = sorted(ln.get_ydata()[0] for ln in by_gid(ax, "reference"))
    assert refs == [4.4, 4.6]
    assert "%" in ax.get_ylabel()
    path = tmp_path / "saving.png"
    plots.save(ax.figure, path)
    assert_png(path)


def test_radius_map(tmp_path):
    radii = [0.0, 0.025, 0.05, 0.075, 0.1]
    recs = []
    for v in (0.5, 1.0):
        for r1 in radii:
            for r2 in radii:
                c = 200 * v + 300 * (r1 - 0.05) ** 2 + 100 * (r2 - 0.03) ** 2 - 50 * r1
                recs.append(dict(r1=r1, r2=r2, speed=v, criterion=c, feasible=r1 + r2 < 0.14))
    fig = plots.radius_map(recs)
    assert isinstance(fig, Figure)
    panels = [a for a in fig.axes if a.get_title().startswith("v = ")]
    assert [a.get_title() for a in panels] == ["v = 0.5 m/s", "v = 1 m/s"]
    for a, v in zip(panels, (0.5, 1.0)):
        (mesh,) = a.collections
        rows = sorted((r for r in recs if r["speed"] == v), key=lambda r: (r["r2"], r["r1"]))
        np.testing.assert_allclose(np.ravel(mesh.get_array()), [r["criterion"] for r in rows])
        n_bad = sum(not r["feasible"] for r in rows)
        assert sum(len(c.get_xdata()) for c in by_gid(a, "infeasible")) == n_bad == 6
        (best,) = by_gid(a, "best")
        good = [r for r in rows if r["feasible"]]
        b = min(good, key=lambda r: r["criterion"])
        assert (best.get_xdata()[0], best.get_ydata()[0]) == (b["r1"], b["r2"])
        assert a.get_xlabel().endswith("[m]") and a.get_ylabel().endswith("[m]")
    fig2, axs = plt.subplots(1, 2)
    assert plots.radius_map(recs, ax=axs) is fig2
    with pytest.raises(ValueError, match="one per speed"):
        plots.radius_map(recs, ax=axs[0])
    path = tmp_path / "radii.png"
    plots.save(fig, path)
    assert_png(path)


def test_gait_figure_and_save(gaits, tmp_path):
    robot, ev = gaits["rk"]
    path = tmp_path / "deep" / "er" / "gait.png"
    fig = plots.gait_figure(robot, ev, path=path)
    assert isinstance(fig, Figure)
    assert_png(path)
    assert os.listdir(path.parent) == ["gait.png"]  # no temporary file left behind
    assert fig.number not in plt.get_fignums()  # save closed it
    xlabels = [a.get_xlabel() for a in fig.axes]
    assert xlabels[:3] == ["x [m]", "t / T", "t / T"]
    assert "RK" in fig.get_suptitle() and "J/m" in fig.get_suptitle()
    fig2 = plots.gait_figure(robot, ev)  # no path: nothing written, still open
    assert fig2.number in plt.get_fignums()
    # save overwrites atomically and accepts an Axes
    ax = plots.torque_profiles(ev)
    plots.save(ax, path)
    assert_png(path)
    assert os.listdir(path.parent) == ["gait.png"]
