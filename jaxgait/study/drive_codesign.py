"""Mounting points of linear drives by gradient, jointly with the optimal gaits of several
speeds (docs/drives.md, "Co-design of the mounting points").

    python -m jaxgait.study.drive_codesign [--joints knee hip] [--speeds 0.6 1.0 1.4]
                                           [--knee ck] [--maxiter 10]

A joint's drive (`PLACEMENTS`: the knee between thigh and tibia, the hip between trunk
and thigh, the ankle between tibia and foot) is designed by its two attachment points,
four numbers measured from the joint (x behind < 0; z along each body, below the joint
< 0), the same in both legs (the support joint's drive and its mirror on the swing
joint, `jg.mirrored_drive`). Several joints (`--joints knee hip`: the study's proposal,
the knee drive on the thigh and the hip drive on the trunk) are designed together. J =
sum_v w_v C*_v, the speed-weighted mean of the exact optima (`jg.solve_exact`, Coulomb
on, "physical"), is minimised over each joint's box by L-BFGS-B (scipy) with the
gradient from the envelope theorem (`jg.sensitivities(...).drives`, summed over a
joint's two drives). Every evaluation re-solves each speed from its last optimum, and
refuses (J = +inf) a design whose moment arm falls below 5 mm or changes sign on its
joint's range (`jg.check_drive`). The corners of each joint's box (the other joints'
points at their starts) are solved the same way: the gradient's design must be at least
as good as their best. The best design is solved once more from the stored gaits (not
the chain of warm starts): that is the optimum reported, and a design whose optima are
not all certified says so.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

import jaxgait as jg

R0 = 0.08  # m: a drive's coefficients are its joint's rotary ones at this moment arm


class Placement(NamedTuple):
    """Where a joint's drive sits: the support joint, the base and tip bodies, the start
    design and its box [(base x, base z, tip x, tip z) in m from the joint] and the
    joint angles [rad] over which a design must keep its moment arm."""

    joint: int
    base: int
    tip: int
    start: tuple
    box: tuple
    angles: tuple


PLACEMENTS = {
    # behind the tibia 20 cm below the knee, behind the thigh 15 cm above it
    "knee": Placement(1, 1, 2, (-0.08, -0.20, -0.08, 0.15),
                      ((-0.12, -0.04), (-0.30, -0.10), (-0.12, -0.04), (0.08, 0.25)),
                      (0.0, 1.5)),
    # behind the trunk 15 cm above the hip, behind the thigh 15 cm below it
    "hip": Placement(2, 6, 2, (-0.08, 0.15, -0.08, -0.15),
                     ((-0.12, -0.04), (0.08, 0.25), (-0.12, -0.04), (-0.30, -0.08)),
                     (-0.9, 0.5)),
    # behind the ankle on the foot (2 cm below it), behind the tibia 15 cm above it
    "ankle": Placement(0, 0, 1, (-0.05, -0.02, -0.05, 0.15),
                       ((-0.08, -0.03), (-0.04, 0.02), (-0.08, -0.03), (0.08, 0.25)),
                       (-0.6, 0.5)),
}  # fmt: skip
START, BOX = PLACEMENTS["knee"].start, PLACEMENTS["knee"].box  # the knee's (kept names)
KNEE_RANGE = PLACEMENTS["knee"].angles


def _origin_offset(robot, body: int) -> float:
    """The joint's height in a body's frame [m]: its frame's origin is its lower joint,
    so a point measured from the upper joint (the knee on a tibia, the hip on a thigh)
    is shifted by the body's length between the two."""
    if body in (1, 4):  # a tibia: the knee's centre C1 above the ankle
        return float(robot.tibia_length - robot.r1)
    if body in (2, 3):  # a thigh: the hip above the centre C2 (for a hip drive)
        return float(robot.thigh_length - robot.r2)
    return 0.0


def joint_drive(robot, name: str, design) -> jg.LinearDrive:
    """The support joint's drive `name` (`PLACEMENTS`) at `design` (4 numbers)."""
    pl = PLACEMENTS[name]
    bx, bz, tx, tz = (float(v) for v in design)
    act = jg.hydroid_actuators(True)
    j = pl.joint
    base_z = bz + (_origin_offset(robot, pl.base) if name == "knee" else 0.0)
    tip_z = tz + (_origin_offset(robot, pl.tip) if name == "hip" else 0.0)
    return jg.LinearDrive(j, pl.base, pl.tip, [bx, base_z], [tx, tip_z],
                          joule=float(act.joule[j]) * R0**2, coulomb=float(act.coulomb[j]) / R0,
                          viscous=float(act.viscous[j]) / R0**2)  # fmt: skip


def knee_drive(robot, design) -> jg.LinearDrive:
    """The support knee's drive of a design (tibia x, z below the knee; thigh x, z above
    it)."""
    return joint_drive(robot, "knee", design)


def knee_drives(robot, design) -> tuple[jg.LinearDrive, jg.LinearDrive]:
    """Both knees' drives of a design: the support knee's and the same drive on the swing
    knee (`jg.mirrored_drive`), as a robot with a linear drive in each knee has them (each
    knee is the support knee in one step and the swing knee in the next)."""
    drive = knee_drive(robot, design)
    return drive, jg.mirrored_drive(drive)


def drives_of(robot, joints, design) -> tuple:
    """Both legs' drives of each joint in `joints`, design = 4 numbers per joint."""
    design = np.asarray(design, float).reshape(len(joints), 4)
    out = []
    for name, x in zip(joints, design, strict=True):
        drive = joint_drive(robot, name, x)
        out += [drive, jg.mirrored_drive(drive)]
    return tuple(out)


class DriveDesigner:
    """Exact optima per speed for given mounting points of `joints`' drives, warm-started,
    with J's gradient."""

    def __init__(self, robot, speeds, weights=None, say=print, joints=("knee",)):
        unknown = [j for j in joints if j not in PLACEMENTS]
        if unknown or not joints or len(set(joints)) != len(joints):
            raise ValueError(f"joints must be distinct names of {sorted(PLACEMENTS)}, "
                             f"got {list(joints)}")  # fmt: skip
        self.robot, self.speeds, self.joints = robot, list(speeds), tuple(joints)
        self.w = np.full(len(self.speeds), 1.0 / len(self.speeds)) if weights is None else (
            np.asarray(weights, float))  # fmt: skip
        self.base = jg.hydroid_actuators(True)
        self.last = {v: np.asarray(jg.initial_params(robot, v, True, "physical")) for v in speeds}
        self.say, self.history = say, []

    @property
    def start(self) -> np.ndarray:
        return np.concatenate([PLACEMENTS[j].start for j in self.joints])

    @property
    def box(self) -> list:
        return [b for j in self.joints for b in PLACEMENTS[j].box]

    def solve(self, design, keep=True) -> dict:
        n = 4 * len(self.joints)
        drives = drives_of(self.robot, self.joints, design)
        try:
            for k, drive in enumerate(drives):
                jg.check_drive(self.robot, drive, *PLACEMENTS[self.joints[k // 2]].angles)
        except ValueError as e:
            self.say(f"design {np.round(design, 4).tolist()} refused: {e}")
            return {"design": list(map(float, design)), "J": float("inf"), "grad": [0.0] * n,
                    "certified": [False] * len(self.speeds)}  # fmt: skip
        act = self.base.replace(drives=drives)
        crit, grads, certified = [], [], []
        for v in self.speeds:
            res = jg.solve_exact(self.robot, act, self.last[v], v, "physical")
            crit.append(float(res.criterion) if res.certificate.feasible else float("inf"))
            certified.append(bool(res.certified))
            s = jg.sensitivities(self.robot, act, res, v, "physical") if res.certified else None
            grads.append(self._gradient(s.drives) if s else [np.nan] * n)
            if keep and res.certificate.feasible:
                self.last[v] = np.asarray(res.p)
        J = float(np.dot(self.w, crit))
        grad = np.nansum(self.w[:, None] * np.asarray(grads, float), axis=0)
        out = {"design": list(map(float, design)), "J": J, "grad": grad.tolist(),
               "per_speed": crit, "certified": certified}  # fmt: skip
        self.history.append(out)
        note = "" if all(certified) else " (not certified: a KKT residual above jg.KKT_TOL)"
        self.say(f"design {np.round(design, 4).tolist()}: J = {J:.4f} J/m{note}")
        return out

    def fresh(self, design) -> dict:
        """The design solved again from the stored gaits (`jg.initial_params`), not from
        the chain of warm starts: the optimum reported, with its certificates."""
        last = self.last
        self.last = {v: np.asarray(jg.initial_params(self.robot, v, True, "physical"))
                     for v in self.speeds}  # fmt: skip
        try:
            return self.solve(design, keep=False)
        finally:
            self.last = last

    @staticmethod
    def _gradient(sens) -> list[float]:
        """dJ/d(design): each joint's two drives have its design's points (a translation
        of them in the bodies' frames), so its gradient is the sum of theirs."""
        out = []
        for k in range(0, len(sens), 2):
            pair = sens[k : k + 2]
            for key in ("base_point", "tip_point"):
                out += list(sum(np.asarray(d[key], float) for d in pair))
        return out


def optimise(designer: DriveDesigner, x0=None, maxiter: int = 10) -> dict:
    """L-BFGS-B over the mounting points in the designer's box from x0 (its start); the
    best design met."""
    from scipy.optimize import minimize

    def fun(x):
        out = designer.solve(x)
        return (out["J"] if np.isfinite(out["J"]) else 1e6), np.asarray(out["grad"])

    x0 = designer.start if x0 is None else np.asarray(x0, float)
    res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=designer.box,
                   options={"maxiter": maxiter, "ftol": 1e-9})  # fmt: skip
    best = min(designer.history, key=lambda o: o["J"])
    return {"best": best, "message": str(res.message), "nit": int(res.nit)}


def grid(designer: DriveDesigner, n: int = 2) -> list[dict]:
    """Each joint's box corners (n = 2) or n^4 grid, the other joints at their starts,
    each solved warm from the last optima."""
    out = []
    for k, name in enumerate(designer.joints):
        axes = [np.linspace(lo, hi, n) for lo, hi in PLACEMENTS[name].box]
        for x in itertools.product(*axes):
            design = designer.start.copy()
            design[4 * k : 4 * k + 4] = x
            out.append(designer.solve(design, keep=False))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--joints", nargs="+", default=["knee"], choices=sorted(PLACEMENTS))
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.6, 1.0, 1.4])
    ap.add_argument("--knee", choices=("ck", "rk"), default="ck")
    ap.add_argument("--maxiter", type=int, default=10)
    ap.add_argument("--output", default="results/drive_codesign")
    args = ap.parse_args(argv)
    robot = jg.hydroid(args.knee)
    designer = DriveDesigner(robot, args.speeds, joints=args.joints)
    rotary = designer.base
    rot = [jg.solve_exact(robot, rotary, designer.last[v], v, "physical") for v in args.speeds]
    opt = optimise(designer, maxiter=args.maxiter)
    pts = grid(designer)
    gbest = min(pts, key=lambda o: o["J"])
    final = designer.fresh(opt["best"]["design"])
    out = {
        "speeds": args.speeds,
        "knee": args.knee,
        "joints": args.joints,
        "rotary": {
            "J": float(np.dot(designer.w, [r.criterion for r in rot])),
            "certified": [bool(r.certified) for r in rot],
        },  # fmt: skip
        "start": designer.history[0],
        "optimum": opt,
        "final": final,
        "grid": pts,
        "at_least_as_good_as_grid": bool(opt["best"]["J"] <= gbest["J"] * (1 + 1e-6)),
    }
    Path(args.output).mkdir(parents=True, exist_ok=True)
    (Path(args.output) / "drive_codesign.json").write_text(json.dumps(out, indent=1))
    cert = lambda o: "" if all(o.get("certified", [])) else " (not certified)"  # noqa: E731
    print(
        f"{args.knee.upper()} {'+'.join(args.joints)} drives: rotary J = "
        f"{out['rotary']['J']:.4f} J/m{cert(out['rotary'])}; start {out['start']['J']:.4f}; "
        f"gradient design J = {opt['best']['J']:.4f} J/m at "
        f"{np.round(opt['best']['design'], 4).tolist()}{cert(opt['best'])}, solved again "
        f"from the stored gaits {final['J']:.5f} J/m{cert(final)}; corners' best "
        f"{gbest['J']:.4f} J/m at {np.round(gbest['design'], 4).tolist()}{cert(gbest)}"
    )
    return 0 if out["at_least_as_good_as_grid"] else 1


if __name__ == "__main__":
    sys.exit(main())
