"""The public batched evaluation against a Pinocchio-based per-gait criterion, in one run.

    .venv/bin/python benchmarks/bench_pinocchio.py

Pinocchio (`pip install pin`, the `bench` extra) is given the same 7-body planar HYDROID
(CK knee) built programmatically from jaxgait's Robot: the support foot is the fixed
base (flat, sole point O0 at the origin, docs/model.md §5), then six revolute joints
about the y axis in chain order, support ankle, knee, hip, swing hip, knee, ankle, with
the lengths, masses, CoM positions and inertias of docs/model.md §3. A joint coordinate
is minus the relative angle from the parent body to the child (Pinocchio turns about +y,
docs/model.md §1 counts angles counter-clockwise in the x-z picture), so its torque is
+-Gamma_j (docs/model.md §1: theta_4..6 run from the child to the parent); the criterion
only reads Gamma_j^2.

One gait's criterion per call, in a Python loop (docs/model.md §7): the step (spline
coefficients, T, L) from p by the NumPy oracle (tests/oracles/numpy_criterion.py,
`build_step`); q, dq, ddq at the 33 Gauss-Lobatto nodes (NumPy, all nodes at once); the
torques by `pinocchio.rnea` at each node; Joule and viscous summed with the weights; the
Coulomb term as Cs x the exact total variation of each theta_j (the oracle's). Two
per-gait figures: "full" (p to C, as a user without jaxgait would compute it) and
"rnea" (the step given: torques, sums and Coulomb only). jaxgait's side:
`jax.jit(jax.vmap(lambda p, v: jg.evaluate(robot, act, p, v).criterion))` at batch
1,024, and `jg.penalized` the same way, timed in the same rounds.
Writes results/bench/bench_pinocchio.json.
"""

from __future__ import annotations

import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))  # the oracles
sys.path.insert(0, os.path.dirname(__file__))
import _common as cm  # noqa: E402
from oracles import numpy_criterion as nc  # noqa: E402

BATCH = 1024
N_GAITS = 50  # gaits per per-gait repeat
REPEATS = 3
OUT = "bench_pinocchio.json"
AGREE_RTOL = 1e-9  # Pinocchio's C against jg.evaluate's, on gaits in reach


def pinocchio():
    """The `pinocchio` module, or None when it is not installed."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    return pin


def build_model(pin, robot):
    """The SSP robot (CK knee) as a fixed-base Pinocchio model: the support foot is the
    base; joints 1..6 in the theta order of docs/model.md §1, each revolute about y."""
    r = {k: float(getattr(robot, k)) for k in (
        "ankle_height", "foot_mass", "foot_inertia", "foot_com_x", "foot_com_z",
        "tibia_length", "tibia_mass", "tibia_inertia", "tibia_com", "thigh_length",
        "thigh_mass", "thigh_inertia", "thigh_com", "trunk_mass", "trunk_inertia",
        "trunk_com", "r1", "r2", "gravity")}  # fmt: skip
    if r["r1"] != 0.0 or r["r2"] != 0.0:
        raise ValueError("the Pinocchio model is the CK robot (r1 = r2 = 0)")
    hp, l1, l2 = r["ankle_height"], r["tibia_length"], r["thigh_length"]
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -r["gravity"]])

    def inertia(mass, com_z, izz, com_x=0.0):
        # planar: only I_yy enters; the other axes are given the same value
        return pin.Inertia(mass, np.array([com_x, 0.0, com_z]), np.eye(3) * izz)

    def xyz(z):
        return pin.SE3(np.eye(3), np.array([0.0, 0.0, z]))

    # (joint name, parent joint, placement in the parent's frame, body inertia)
    chain = [
        ("support_ankle", 0, xyz(hp), inertia(r["tibia_mass"], l1 - r["tibia_com"],
                                              r["tibia_inertia"])),
        ("support_knee", 1, xyz(l1), inertia(r["thigh_mass"], l2 - r["thigh_com"],
                                             r["thigh_inertia"])),
        ("support_hip", 2, xyz(l2), inertia(r["trunk_mass"], r["trunk_com"],
                                            r["trunk_inertia"])),
        ("swing_hip", 3, xyz(0.0), inertia(r["thigh_mass"], -r["thigh_com"],
                                           r["thigh_inertia"])),
        ("swing_knee", 4, xyz(-l2), inertia(r["tibia_mass"], -r["tibia_com"],
                                            r["tibia_inertia"])),
        ("swing_ankle", 5, xyz(-l1), inertia(r["foot_mass"], r["foot_com_z"] - hp,
                                             r["foot_inertia"], r["foot_com_x"])),
    ]  # fmt: skip
    for name, parent, placement, body in chain:
        jid = model.addJoint(parent, pin.JointModelRY(), placement, name)
        model.appendBodyToJoint(jid, body, pin.SE3.Identity())
    return model


# joint coordinates phi (n, 6) = PHI @ q (n, 7): child angle minus parent angle, chain order
PHI = np.zeros((6, 7))
for j, (child, parent) in enumerate(((1, 0), (2, 1), (6, 2), (3, 6), (4, 3), (5, 4))):
    PHI[j, child], PHI[j, parent] = 1.0, -1.0


def nodes_state(step, s):
    """q, dq, ddq (n, 7) at nodes s (n,) of the oracle's step, NumPy, vectorised."""
    first = s <= 0.5
    x = np.where(first, s, 1.0 - s)[:, None]
    sg = np.where(first, 1.0, -1.0)[:, None]
    A, B, T = step["A"], step["B"], step["T"]
    c = np.where(first[:, None, None], A[None], B[None])  # (n, 7, 4)
    q = c[..., 0] + x * (c[..., 1] + x * (c[..., 2] + x * c[..., 3]))
    dq = sg * (c[..., 1] + x * (2 * c[..., 2] + 3 * x * c[..., 3])) / T
    ddq = (2 * c[..., 2] + 6 * x * c[..., 3]) / T**2
    return q, dq, ddq


class PinocchioCriterion:
    """C [J/m] of one gait with Pinocchio's RNEA (docs/model.md §7)."""

    def __init__(self, pin, robot, act, n_samples=jg.DEFAULT_SAMPLES):
        self.pin = pin
        self.model = build_model(pin, robot)
        self.data = self.model.createData()
        self.m = nc.Model(robot, act)
        self.s, self.w = nc.lobatto(n_samples)

    def torques(self, q, dq, ddq):
        """Gamma (n, 6) [N m] (signs as `jg.ssp_inverse_dynamics`'s) from q, dq, ddq (n, 7)."""
        pin, model, data = self.pin, self.model, self.data
        phi, dphi, ddphi = -(q @ PHI.T), -(dq @ PHI.T), -(ddq @ PHI.T)
        tau = np.stack([pin.rnea(model, data, phi[k], dphi[k], ddphi[k])
                        for k in range(len(phi))])  # fmt: skip
        return tau * np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0])

    def from_step(self, step):
        q, dq, ddq = nodes_state(step, self.s)
        tau = self.torques(q, dq, ddq)
        dtheta = dq @ nc.S_JOINT.T
        T, L, m = step["T"], step["L"], self.m
        joule = T * float(self.w @ (tau**2 @ m.kj)) / L
        viscous = T * float(self.w @ (dtheta**2 @ m.fv)) / L
        coulomb = float(m.cs @ nc.total_variation(step)) / L
        return joule + viscous + coulomb

    def __call__(self, p, speed):
        return self.from_step(nc.build_step(self.m, p, speed))


def run(knee="ck"):
    """The comparison as a dict (None values and a reason when Pinocchio is missing)."""
    pin = pinocchio()
    if pin is None:
        return {"pinocchio": None, "reason": "pinocchio is not installed (pip install pin)"}
    robot, act = jg.hydroid(knee), jg.hydroid_actuators(True)
    pc = PinocchioCriterion(pin, robot, act)
    pa, va = cm.gaits(robot, BATCH)  # bench_criterion.py's
    p, v = jnp.asarray(pa), jnp.asarray(va)
    public = jax.jit(jax.vmap(lambda p, v: jg.evaluate(robot, act, p, v).criterion))
    pen = jax.jit(jax.vmap(lambda p, v: jg.penalized(robot, act, p, v)))
    jax.block_until_ready((public(p, v), pen(p, v)))

    # agreement: Pinocchio's C and torques against jaxgait's, on N_GAITS gaits
    c_jx = np.asarray(public(p, v))[:N_GAITS]
    c_pin = np.array([pc(pa[i], va[i]) for i in range(N_GAITS)])
    reach = np.array([nc.build_step(pc.m, pa[i], va[i])["out_of_reach"] == 0
                      for i in range(N_GAITS)])  # fmt: skip
    rel = np.abs(c_pin - c_jx) / np.abs(c_jx)
    ev = jg.evaluate(robot, act, p[0], v[0])
    tau_pin = pc.torques(*(np.asarray(x) for x in (ev.q, ev.dq, ev.ddq)))
    tau_rel = float(np.max(np.abs(tau_pin - np.asarray(ev.torque))) /
                    np.max(np.abs(np.asarray(ev.torque))))  # fmt: skip

    steps = [nc.build_step(pc.m, pa[i], va[i]) for i in range(N_GAITS)]
    fns = {
        "evaluate": (lambda: public(p, v), BATCH),
        "penalized": (lambda: pen(p, v), BATCH),
        "pinocchio_full": (lambda: [pc(pa[i], va[i]) for i in range(N_GAITS)], N_GAITS),
        "pinocchio_rnea": (lambda: [pc.from_step(s) for s in steps], N_GAITS),
    }
    rates = cm.rates(fns, repeats=REPEATS)
    return {
        "pinocchio": pin.__version__,
        "knee": knee,
        "batch": BATCH,
        "rates": rates,
        "evaluate_over_penalized_time": rates["penalized"] / rates["evaluate"],
        "ratio_full": rates["evaluate"] / rates["pinocchio_full"],
        "ratio_rnea": rates["evaluate"] / rates["pinocchio_rnea"],
        "gaits_compared": N_GAITS,
        "in_reach": int(reach.sum()),
        "max_rel_diff_criterion_in_reach": float(np.max(rel[reach], initial=0.0)),
        "max_rel_diff_criterion": float(np.max(rel)),
        "max_rel_diff_torque": tau_rel,
        "agree_rtol": AGREE_RTOL,
        "agree": bool(np.max(rel[reach], initial=0.0) <= AGREE_RTOL),
    }


def report(res) -> list[str]:
    """Printed lines of a `run` result."""
    if res.get("pinocchio") is None:
        return [f"Pinocchio comparison skipped: {res['reason']}"]
    r = res["rates"]
    return [
        f"public evaluate(...).criterion, jit(vmap), batch {res['batch']}: "
        f"{r['evaluate']:.4g} /s; jg.penalized: {r['penalized']:.4g} /s "
        f"(evaluate time / penalized time {res['evaluate_over_penalized_time']:.2f})",
        f"Pinocchio {res['pinocchio']} per gait ({res['knee'].upper()}): p to C "
        f"{r['pinocchio_full']:.4g} /s (evaluate {res['ratio_full']:.0f}x), step given "
        f"{r['pinocchio_rnea']:.4g} /s (evaluate {res['ratio_rnea']:.0f}x)",
        f"agreement with jg.evaluate: C max rel. diff {res['max_rel_diff_criterion_in_reach']:.1e} "
        f"on the {res['in_reach']} of {res['gaits_compared']} gaits in reach "
        f"(tolerance {res['agree_rtol']:.0e}: {'ok' if res['agree'] else 'FAILED'}); "
        f"torques {res['max_rel_diff_torque']:.1e} of the largest",
    ]


def summary_rows(res: dict) -> list[dict]:
    """This comparison's rows of `make bench`'s summary table."""
    if res.get("pinocchio") is None:
        return [cm.row("evals/s Pinocchio per-gait criterion", None, None, None, res["reason"])]
    r, rows = res["rates"], []
    rows.append(cm.row(f"evals/s jg.evaluate(...).criterion CK batch {res['batch']}",
                       r["evaluate"], r["penalized"], r["evaluate"] / r["penalized"],
                       "jit(vmap); baseline: jit(vmap(jg.penalized)), same run"))  # fmt: skip
    rows.append(cm.row("evals/s Pinocchio per-gait criterion CK, step given",
                       r["pinocchio_rnea"], None, None,
                       "rnea at 33 nodes + sums + Coulomb; one gait per call"))  # fmt: skip
    rows.append(cm.row(f"jg.evaluate criterion vs Pinocchio per gait, batch {res['batch']}",
                       r["evaluate"], r["pinocchio_rnea"], res["ratio_rnea"],
                       f"step given; with the step built per gait (NumPy): "
                       f"{res['ratio_full']:.0f}x; C agrees to "
                       f"{res['max_rel_diff_criterion_in_reach']:.0e}"))  # fmt: skip
    return rows


def main():
    print(f"jax {jax.__version__}, devices {jax.devices()}, x64 {jax.config.jax_enable_x64}")
    print(cm.uptime())
    t0 = time.perf_counter()
    res = run()
    for line in report(res):
        print(line)
    print(cm.uptime())
    out = {"meta": {**cm.meta(), "wall_s": time.perf_counter() - t0}, "result": res}
    out["summary"] = summary_rows(cm.as_json(res))
    print(f"wrote {os.path.relpath(cm.write_json(OUT, out))}")


if __name__ == "__main__":
    main()
