"""Knee co-design by gradient (`make codesign`): the rolling knee's radii (r1, r2) chosen
jointly with the optimal gaits of several speeds.

    python -m jaxgait.study.codesign [--output results/codesign] [--speeds 0.5 1.0 1.4]

J(r1, r2) = sum_v w_v C*_v(r1, r2), the speed-weighted mean of the exact optima
(`jg.solve_exact`, Coulomb on, "physical" constraints by default), is minimised over the
box [0, R_MAX]^2 by L-BFGS-B (scipy) with the gradient from the envelope theorem
(`jg.sensitivities`: dC*/dr1, dC*/dr2 at each speed's certified optimum). Every J
evaluation re-solves each speed from its last optimum (warm start). The radius grid
of `sweeps/radius_study.toml` (r in {0, 0.05, 0.1}^2, r = 0 is CK) is solved the same
way for comparison: the gradient optimum must be at least as good as the best grid
point, and the report says plainly if it is not. Writes codesign.json, report.md and
codesign.png (the grid's J with the optimiser's path) into the output folder.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

R_MAX = 0.1  # m: the design box of the radius study
GRID = (0.0, 0.05, 0.1)
HYDROID = (0.05, 0.05)
# Two certified exact solves of one design from different starts agree to ~1e-7 relative
# (distinct KKT points, practically equal): J values within this are the same J
SAME_J = 1e-6


def _radius_gradient(s) -> list[float]:
    """(dC*/dr1, dC*/dr2); at the revolute knee, where one radius alone changes nothing,
    both are dC*/dR, the derivative along r1 = r2 = R / 2 (the one direction that
    leaves the revolute knee)."""
    if np.isfinite(s.r1) and np.isfinite(s.r2):
        return [s.r1, s.r2]
    return [s.R, s.R]


class Designer:
    """Exact optima per speed for given radii, warm-started, with their gradients."""

    def __init__(self, speeds, weights, coulomb=True, constraints="physical", say=print):
        import jaxgait as jg

        self.jg = jg
        self.speeds, self.w = list(speeds), np.asarray(weights, float)
        self.act = jg.hydroid_actuators(coulomb)
        self.constraints = constraints
        self.say = say
        self.last = {v: self._start(v) for v in self.speeds}
        self.history: list[dict] = []

    def _start(self, v):
        robot = self.jg.hydroid("rk", r1=HYDROID[0], r2=HYDROID[1])
        return np.asarray(self.jg.initial_params(robot, v, True, self.constraints))

    def solve(self, r1: float, r2: float, keep=True) -> dict:
        """C*_v, dC*/dr_v, feasible, certified at each speed, and J with its gradient."""
        jg = self.jg
        knee = "ck" if r1 == 0 and r2 == 0 else "rk"
        robot = jg.hydroid(knee, r1=float(r1), r2=float(r2))
        t0 = time.perf_counter()
        rows = []
        for v in self.speeds:
            res = jg.solve_exact(robot, self.act, self.last[v], v, self.constraints)
            if not res.certified:  # the warm start led nowhere certified: solve from cold
                cold = jg.solve_exact(robot, self.act, self._start(v), v, self.constraints)
                if cold.certificate.feasible and cold.criterion <= res.criterion * (1 + 1e-6):
                    res = cold
            ok, cert = res.certified, res.certificate
            grad = (_radius_gradient(jg.sensitivities(robot, self.act, res, v, self.constraints))
                    if ok else [float("nan")] * 2)  # fmt: skip
            rows.append({"speed": v, "criterion": res.criterion, "feasible": bool(cert.feasible),
                         "kkt_residual": float(cert.kkt_residual), "certified": ok,
                         "grad": grad,
                         "p": [float(x) for x in res.p]})  # fmt: skip
            if keep and cert.feasible:
                self.last[v] = np.asarray(res.p)
        J = float(np.dot(self.w, [r["criterion"] for r in rows]))
        g = np.sum(self.w[:, None] * np.array([r["grad"] for r in rows]), axis=0)
        out = {"r1": float(r1), "r2": float(r2), "J": J, "grad": [float(x) for x in g],
               "per_speed": rows, "wall_time": time.perf_counter() - t0}  # fmt: skip
        self.say(f"r1 = {r1:.4f} m, r2 = {r2:.4f} m: J = {J:.4f} J/m, dJ/dr = "
                 f"({g[0]:+.2f}, {g[1]:+.2f}) J/m per m ({out['wall_time']:.0f} s)")  # fmt: skip
        return out


def optimise(designer: Designer, x0=HYDROID, maxiter: int = 15) -> dict:
    """L-BFGS-B over the radii in [0, R_MAX]^2 from x0; every evaluation is recorded."""
    from scipy.optimize import minimize

    path = []

    def fun(x):
        out = designer.solve(float(x[0]), float(x[1]))
        path.append(out)
        g = np.asarray(out["grad"])
        return out["J"], np.where(np.isfinite(g), g, 0.0)

    opts = {"maxiter": maxiter, "ftol": 1e-9}
    res = minimize(fun, np.asarray(x0, float), jac=True, method="L-BFGS-B",
                   bounds=[(0.0, R_MAX)] * 2, options=opts)  # fmt: skip
    best = min(path, key=lambda o: o["J"])
    return {"best": best, "path": path, "message": str(res.message), "nit": int(res.nit)}


def grid(designer: Designer) -> list[dict]:
    """The radius grid, each point warm-started from the designer's last optima."""
    return [designer.solve(a, b, keep=False) for a in GRID for b in GRID]


def report(out: dict) -> str:
    """report.md of a co-design run."""
    best, pts = out["optimum"]["best"], out["grid"]
    gbest = min(pts, key=lambda o: o["J"])
    ck = next(o for o in pts if o["r1"] == 0 and o["r2"] == 0)
    hyd = next(o for o in pts if (o["r1"], o["r2"]) == HYDROID)
    ok = best["J"] <= gbest["J"] * (1 + SAME_J)
    lines = [
        "# Knee co-design by gradient",
        "",
        f"Minimise J(r1, r2) = mean over speeds {out['speeds']} m/s of the exact optimum C* "
        f"(Coulomb {'on' if out['coulomb'] else 'off'}, {out['constraints']} constraints) "
        f"over r1, r2 in [0, {R_MAX}] m, by L-BFGS-B with dC*/dr from the envelope theorem. "
        f"Wall time {out['wall_time']:.0f} s on {out['machine']}.",
        "",
        f"**Optimum: r1 = {best['r1']:.4f} m, r2 = {best['r2']:.4f} m, J = {best['J']:.3f} J/m** "
        f"({len(out['optimum']['path'])} evaluations, {out['optimum']['message']}).",
        "",
        f"Best grid point: r1 = {gbest['r1']:g}, r2 = {gbest['r2']:g} m, J = {gbest['J']:.3f} "
        "J/m. " + (f"The gradient optimum is at least as good (within {SAME_J:g} relative, the "
                   "precision of two certified solves of one design from different "
                   "starts)." if ok else
                   "**The gradient optimum is worse than the best grid point**: the search "
                   "stopped in another basin; take the grid point."),
        "",
        "| speed [m/s] | optimum C* [J/m] | CK C* [J/m] | saving vs CK | HYDROID 0.05/0.05 C* "
        "[J/m] | saving vs HYDROID | certified |",
        "|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for a, c, h in zip(best["per_speed"], ck["per_speed"], hyd["per_speed"], strict=True):
        lines.append(
            f"| {a['speed']:g} | {a['criterion']:.3f} | {c['criterion']:.3f} | "
            f"{100 * (1 - a['criterion'] / c['criterion']):.2f} % | {h['criterion']:.3f} | "
            f"{100 * (1 - a['criterion'] / h['criterion']):.2f} % | "
            f"{'yes' if a['certified'] else 'no'} |"
        )
    if min(best["r1"], best["r2"]) < 1e-3:
        lines += ["", "A rolling knee with one radius 0 is a revolute knee: the contact point is "
                  "fixed on both bodies (rolling without slip, r1 dtheta1 = r2 dtheta2), so C* "
                  "is the CK's all along both axes, and an optimum there means that no "
                  "rolling knee in the box beats the revolute one at these speeds."]  # fmt: skip
    lines += ["", "## The radius grid", "", "| r1 [m] | r2 [m] | J [J/m] | dJ/dr1 | dJ/dr2 |",
              "|---|---|---|---|---|"]  # fmt: skip
    for o in pts:
        lines.append(f"| {o['r1']:g} | {o['r2']:g} | {o['J']:.3f} | {o['grad'][0]:+.2f} | "
                     f"{o['grad'][1]:+.2f} |")  # fmt: skip
    lines += ["", "## The optimiser's path", "", "| r1 [m] | r2 [m] | J [J/m] |", "|---|---|---|"]
    lines += [f"| {o['r1']:.4f} | {o['r2']:.4f} | {o['J']:.4f} |" for o in out["optimum"]["path"]]
    lines += ["", "![J over the radii](codesign.png)", ""]
    return "\n".join(lines)


def figure(out: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    from .. import plots

    pts = out["grid"]
    fig = Figure(figsize=(5.6, 4.6), layout="constrained")
    ax = fig.subplots()
    sc = ax.scatter([o["r1"] for o in pts], [o["r2"] for o in pts], c=[o["J"] for o in pts],
                    s=260, cmap="viridis", marker="s")  # fmt: skip
    fig.colorbar(sc, ax=ax, label="J: mean C* over speeds [J/m]")
    p = out["optimum"]["path"]
    ax.plot([o["r1"] for o in p], [o["r2"] for o in p], "o-", color="tab:red", ms=3,
            label="L-BFGS-B path")  # fmt: skip
    b = out["optimum"]["best"]
    ax.plot([b["r1"]], [b["r2"]], "*", color="tab:red", ms=14, label="gradient optimum")
    ax.set_xlabel("r1 (tibia) [m]")
    ax.set_ylabel("r2 (thigh) [m]")
    ax.legend(loc="best", fontsize=8)
    plots.save(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m jaxgait.study.codesign",
                                 description=__doc__.split("\n\n")[0])  # fmt: skip
    ap.add_argument("--output", default="results/codesign")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0, 1.4])
    ap.add_argument("--maxiter", type=int, default=15)
    args = ap.parse_args(argv)
    if any(not (0 < v <= 5) for v in args.speeds):
        print(f"codesign: --speeds must be in (0, 5] m/s, got {args.speeds}", file=sys.stderr)
        return 2
    import os
    import platform

    import jax

    import jaxgait as jg

    jg.enable_compilation_cache()
    folder = Path(args.output)
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    say = lambda s: print(f"[{time.perf_counter() - t0:6.0f} s] {s}", flush=True)  # noqa: E731
    say(f"co-design over r1, r2 in [0, {R_MAX}] m at {args.speeds} m/s (compiling first)")
    d = Designer(args.speeds, np.full(len(args.speeds), 1 / len(args.speeds)), say=say)
    opt = optimise(d, maxiter=args.maxiter)
    say("the radius grid, for comparison")
    pts = grid(d)
    machine = f"{platform.machine()}, {os.cpu_count()} CPUs, jax {jax.__version__}"
    out = {"speeds": args.speeds, "coulomb": True, "constraints": "physical", "r_max": R_MAX,
           "optimum": opt, "grid": pts, "wall_time": time.perf_counter() - t0,
           "machine": machine}  # fmt: skip
    from .io import atomic_write

    atomic_write(folder / "codesign.json", json.dumps(out, indent=1))
    figure(out, folder / "codesign.png")
    atomic_write(folder / "report.md", report(out))
    say(f"wrote {folder / 'report.md'}: r1 = {opt['best']['r1']:.4f} m, "
        f"r2 = {opt['best']['r2']:.4f} m, J = {opt['best']['J']:.3f} J/m")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
