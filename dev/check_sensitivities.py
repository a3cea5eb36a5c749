"""Envelope-theorem sensitivities dC*/dtheta against re-optimised differences, to check
`jg.sensitivities` (docs/exact_solvers.md).

    .venv/bin/python dev/check_sensitivities.py [--problems rk-on-physical-1.0 ...] [--rel 5e-3]

Per problem: `jg.solve_exact` from the friction study's stored gait, `jg.sensitivities` at
its optimum, then for each parameter the problem re-solved with `jg.solve_exact` from that
optimum with theta + h and theta - h, and (C+ - C-) / 2h. Parameters at a bound of their
domain (Cs = 0 with Coulomb off, r1 = r2 = 0 for CK: Actuators and Robot take no negative
values) are differenced upward only, with Richardson's extrapolation
2 (C(h) - C0) / h - (C(2h) - C0) / 2h (second order, as the central difference). The step
h is `--rel` times the parameter (times a reference value where the parameter is 0).

Prints a Markdown table: problem, parameter, envelope value, re-optimised difference,
relative difference, and whether the binding set of the perturbed solves is the base's
(names and times to 1e-4: the points added where a trace dips move with theta, so "no"
is the rule; the multipliers' count is what matters).
"""

# ruff: noqa: B023 (the closures are called inside the loop iteration that defines them)

import argparse
import json
import time
from pathlib import Path

import numpy as np

import jaxgait as jg
from jaxgait._solvers.sensitivity import MASS_FIELDS

N = 33
GAITS = Path(__file__).resolve().parents[1] / "docs/results/friction_study/gaits.json"
PROBLEMS = {
    "rk-on-physical-1.0": ("rk", True, "physical", 1.0),
    "ck-off-paper-0.6": ("ck", False, "paper", 0.6),
    "ck-on-physical-1.4": ("ck", True, "physical", 1.4),
    "rk-off-paper-1.0": ("rk", False, "paper", 1.0),
}
CS_REF = np.asarray(jg.hydroid_actuators(True).coulomb)  # the reference where Cs = 0
R_REF = 0.05  # m, the reference where r1 = r2 = 0 (CK)


def binding_names(res):
    """The binding set as a set of (name, t/T rounded), bounds included."""
    return {(n, None if t is None else round(t, 4)) for n, t, _ in res.certificate.binding}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--problems", nargs="+", default=list(PROBLEMS)[:3], choices=list(PROBLEMS))
    ap.add_argument("--rel", type=float, default=5e-3)
    ap.add_argument("--only", nargs="+", help="these parameters only (Cs, foot_mass, R, ...)")
    args = ap.parse_args()
    recs = json.loads(GAITS.read_text())["records"]
    gaits = {(r["knee"], r["coulomb"], r["constraints"], round(r["speed"], 3)): r for r in recs}
    rows = []
    for key in args.problems:
        knee, coulomb, cset, speed = PROBLEMS[key]
        robot = jg.hydroid(knee)
        act = jg.hydroid_actuators(coulomb)
        p0 = np.asarray(gaits[(knee, coulomb, cset, speed)]["p"], float)
        t0 = time.perf_counter()
        base = jg.solve_exact(robot, act, p0, speed, cset, N)
        sens = jg.sensitivities(robot, act, base, speed, cset, N)
        name = f"{knee.upper()} Coulomb {'on' if coulomb else 'off'} {cset} {speed:g}"
        cert = base.certificate
        print(f"{name}: C* {base.criterion:.8g} (start {base.stats.start_criterion:.6g}), "
              f"feasible {cert.feasible}, KKT {cert.kkt_residual:.1e}, "
              f"{len(cert.binding)} binding, {time.perf_counter() - t0:.1f} s",
              flush=True)  # fmt: skip
        base_binding = binding_names(base)
        j_cs = int(np.argmax(np.abs(sens.Cs)))
        j_fv = int(np.argmax(np.abs(sens.Fv)))
        j_kj = int(np.argmax(np.abs(sens.kJ)))
        # (label, envelope value, theta, rebuild(theta) -> (robot, act, kwargs), one-sided)
        cases = []
        for label, field, j, env in (("Cs", "coulomb", j_cs, sens.Cs),
                                     ("Fv", "viscous", j_fv, sens.Fv),
                                     ("kJ", "joule", j_kj, sens.kJ)):  # fmt: skip
            vec = np.asarray(getattr(act, field), float)
            ref = vec[j] if vec[j] > 0 else CS_REF[j]

            def make(th, field=field, j=j, vec=vec):
                v = vec.copy()
                v[j] = th
                return robot, act.replace(**{field: v}), {}

            cases.append((f"{label}[{j}]", env[j], vec[j], ref, make, vec[j] == 0))
        for k, field in enumerate(MASS_FIELDS):
            th = float(getattr(robot, field))

            def make(t, field=field):
                return robot.replace(**{field: t}), act, {}

            cases.append((field, sens.mass_pairs[k], th, th, make, False))
        for field, env in (("r1", sens.r1), ("r2", sens.r2)):
            th = float(getattr(robot, field))

            def make(t, field=field):
                return robot.replace(**{field: t}), act, {}

            cases.append((field, env, th, th if th > 0 else R_REF, make, th == 0))
        if knee == "ck":
            # r1 = r2 = 0: the knee weights w_i = r_i / (r1 + r2) are 1/2 by convention
            # (`knee_weights`) and their derivatives 0, so the envelope's r1, r2 are taken
            # with w frozen at 1/2. A model with only r1 (or only r2) > 0 has w = (1, 0) (or
            # (0, 1)): a revolute knee again (dC*/dr = 0). The family that keeps w = 1/2 is
            # r1 = r2 = R/2, whose derivative is (dC/dr1 + dC/dr2) / 2.
            def make(t):
                return robot.replace(r1=t / 2, r2=t / 2), act, {}

            cases.append(("R (r1 = r2 = R/2)", (sens.r1 + sens.r2) / 2, 0.0, R_REF, make, True))
        if cset == "physical":
            cases.append(("mu", sens.mu, 0.8, 0.8, lambda t: (robot, act, {"mu": t}), False))
            cases.append(("h_clear", sens.h_clear, 0.02, 0.02,
                          lambda t: (robot, act, {"clearance": t}), False))  # fmt: skip
        if args.only:
            cases = [c for c in cases if c[0].split("[")[0].split(" ")[0] in args.only]
        for label, env, th, ref, make, one_sided in cases:
            h = args.rel * ref
            t0 = time.perf_counter()

            def solve(t):
                r, a, kw = make(t)
                return jg.solve_exact(r, a, base.p, speed, cset, N, **kw)

            if one_sided:
                r1, r2 = solve(th + h), solve(th + 2 * h)
                c0 = base.criterion
                diff = 2 * (r1.criterion - c0) / h - (r2.criterion - c0) / (2 * h)
                how = "one-sided (Richardson)"
            else:
                r1, r2 = solve(th + h), solve(th - h)
                diff = (r1.criterion - r2.criterion) / (2 * h)
                how = "central"
            same = all(binding_names(r) == base_binding for r in (r1, r2))
            ok = all(r.certificate.feasible for r in (r1, r2))
            kkt = max(r1.certificate.kkt_residual, r2.certificate.kkt_residual)
            rel = abs(env - diff) / max(abs(diff), 1e-300)
            row = dict(problem=name, param=label, env=float(env), diff=float(diff), rel=rel,
                       h=h, how=how, same_active=same, feasible=ok, kkt=kkt,
                       n_added=int(max(r.stats.grid_added_on.sum() for r in (r1, r2))),
                       base_added=int(base.stats.grid_added_on.sum()),
                       wall=time.perf_counter() - t0)  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
    print()
    print("| problem | parameter | h | envelope dC*/dθ | re-optimised difference | relative "
          "difference | difference | same active set | max KKT of the re-solves |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---|---|---:|")
    for r in rows:
        print(f"| {r['problem']} | {r['param']} | {r['h']:.3g} | {r['env']:.6g} | "
              f"{r['diff']:.6g} | {100 * r['rel']:.3f} % | {r['how']} | "
              f"{'yes' if r['same_active'] else 'no'} | {r['kkt']:.1e} |")  # fmt: skip


if __name__ == "__main__":
    main()
