"""Mounting points of linear knee drives by gradient, jointly with the optimal gaits of
several speeds (docs/drives.md, "Co-design of the mounting points").

    python -m jaxgait.study.drive_codesign [--speeds 0.6 1.0 1.4] [--knee ck]

The design is a knee drive's two attachment points, the tibia's (x, z) and the thigh's
(x, z) in their bodies' frames, the same in both knees (the support knee's drive and its
mirror on the swing knee). J = sum_v w_v C*_v, the speed-weighted mean of the exact
optima (`jg.solve_exact`, Coulomb on, "physical"), is minimised over a box by L-BFGS-B
(scipy) with the gradient from the envelope theorem (`jg.sensitivities(...).drives`).
Every evaluation re-solves each speed from its last optimum, and refuses (J = +inf) a
design whose moment arm falls below 5 mm on the knee's range (`jg.check_drive`). A grid
of mounting points is solved the same way: the gradient's design must be at least as
good as the grid's best.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

import jaxgait as jg

# the default drive: behind the tibia 20 cm below the knee and behind the thigh 15 cm
# above it, HYDROID's knee coefficients in the drive's units at r0 = 8 cm
R0 = 0.08
START = (-0.08, -0.20, -0.08, 0.15)  # tibia x, z below the knee; thigh x, z above it [m]
BOX = ((-0.12, -0.04), (-0.30, -0.10), (-0.12, -0.04), (0.08, 0.25))
KNEE_RANGE = (0.0, 1.5)  # rad: the knee angles a design must keep a moment arm over


def knee_drive(robot, design) -> jg.LinearDrive:
    """The support knee's drive of a design (tibia x, z below the knee; thigh x, z above
    it)."""
    tx, tz, hx, hz = (float(v) for v in design)
    lp = float(robot.tibia_length - robot.r1)  # the tibia frame's origin is the ankle
    return jg.LinearDrive(1, 1, 2, [tx, lp + tz], [hx, hz], joule=0.039 * R0**2,
                          coulomb=1.26 / R0, viscous=0.207 / R0**2)  # fmt: skip


def knee_drives(robot, design) -> tuple[jg.LinearDrive, jg.LinearDrive]:
    """Both knees' drives of a design: the support knee's and the same drive on the swing
    knee (`jg.mirrored_drive`), as a robot with a linear drive in each knee has them (each
    knee is the support knee in one step and the swing knee in the next)."""
    drive = knee_drive(robot, design)
    return drive, jg.mirrored_drive(drive)


class DriveDesigner:
    """Exact optima per speed for given mounting points, warm-started, with J's gradient."""

    def __init__(self, robot, speeds, weights=None, say=print):
        self.robot, self.speeds = robot, list(speeds)
        self.w = np.full(len(self.speeds), 1.0 / len(self.speeds)) if weights is None else (
            np.asarray(weights, float))  # fmt: skip
        self.base = jg.hydroid_actuators(True)
        self.last = {v: np.asarray(jg.initial_params(robot, v, True, "physical")) for v in speeds}
        self.say, self.history = say, []

    def solve(self, design, keep=True) -> dict:
        drives = knee_drives(self.robot, design)
        try:
            for drive in drives:
                jg.check_drive(self.robot, drive, *KNEE_RANGE)
        except ValueError as e:
            self.say(f"design {np.round(design, 4).tolist()} refused: {e}")
            return {"design": list(map(float, design)), "J": float("inf"), "grad": [0.0] * 4}
        act = self.base.replace(drives=drives)
        crit, grads, certified = [], [], []
        for v in self.speeds:
            res = jg.solve_exact(self.robot, act, self.last[v], v, "physical")
            crit.append(float(res.criterion) if res.certificate.feasible else float("inf"))
            certified.append(bool(res.certified))
            s = jg.sensitivities(self.robot, act, res, v, "physical") if res.certified else None
            # both drives have the design's points: J's gradient is the sum of theirs
            pts = ("base_point", "tip_point")
            g = [sum(np.asarray(d[k], float) for d in s.drives) for k in pts] if s else None
            grads.append([*g[0], *g[1]] if g else [np.nan] * 4)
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


def optimise(designer: DriveDesigner, x0=START, maxiter: int = 10) -> dict:
    """L-BFGS-B over the mounting points in BOX from x0; the best design met."""
    from scipy.optimize import minimize

    def fun(x):
        out = designer.solve(x)
        return (out["J"] if np.isfinite(out["J"]) else 1e6), np.asarray(out["grad"])

    res = minimize(fun, np.asarray(x0, float), jac=True, method="L-BFGS-B", bounds=BOX,
                   options={"maxiter": maxiter, "ftol": 1e-9})  # fmt: skip
    best = min(designer.history, key=lambda o: o["J"])
    return {"best": best, "message": str(res.message), "nit": int(res.nit)}


def grid(designer: DriveDesigner, n: int = 2) -> list[dict]:
    """The box's corners (n = 2) or an n^4 grid, each solved warm from the last optima."""
    axes = [np.linspace(lo, hi, n) for lo, hi in BOX]
    return [designer.solve(np.array(x), keep=False) for x in itertools.product(*axes)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.6, 1.0, 1.4])
    ap.add_argument("--knee", choices=("ck", "rk"), default="ck")
    ap.add_argument("--output", default="results/drive_codesign")
    args = ap.parse_args(argv)
    designer = DriveDesigner(jg.hydroid(args.knee), args.speeds)
    opt = optimise(designer)
    pts = grid(designer)
    gbest = min(pts, key=lambda o: o["J"])
    out = {
        "speeds": args.speeds,
        "knee": args.knee,
        "optimum": opt,
        "grid": pts,
        "at_least_as_good_as_grid": bool(opt["best"]["J"] <= gbest["J"] * (1 + 1e-6)),
    }
    Path(args.output).mkdir(parents=True, exist_ok=True)
    (Path(args.output) / "drive_codesign.json").write_text(json.dumps(out, indent=1))
    cert = lambda o: "" if all(o.get("certified", [])) else " (not certified)"  # noqa: E731
    print(
        f"gradient design J = {opt['best']['J']:.4f} J/m at {opt['best']['design']}"
        f"{cert(opt['best'])}; grid best {gbest['J']:.4f} J/m at {gbest['design']}{cert(gbest)}"
    )
    return 0 if out["at_least_as_good_as_grid"] else 1


if __name__ == "__main__":
    sys.exit(main())
