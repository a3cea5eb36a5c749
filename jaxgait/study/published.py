"""The published study's own procedure, replayed: one Nelder-Mead search per problem from a
normal walking gait, with the settings the study states (seed text, section IV: its
criterion (41) with K = 1e6, Nelder-Mead after its reference [11]).

Two parts, each a plain function of one problem:

* `human_like_start(robot, actuators, speed)`: a walking gait built from human walking
  scaled to the robot's leg, with no reference to the energy criterion (docs/model.md,
  "Why the published numbers are higher"): the step length of dynamically similar human
  walking (Alexander's relative stride, stride / leg = 2.3 Fr^0.3 with the Froude number
  Fr = v^2 / (g leg)), the hip mid-way between the feet at the height of nearly straight
  legs (KNEE_FLEX of the straight-leg height), the trunk upright, and the swing chosen as
  the smoothest motion (least mean squared joint acceleration) that meets the physical
  constraint set (2 cm swing-foot clearance, no slip): the start a designer would try.
* `replay(...)`: scipy's Nelder-Mead with its default options, which are those of
  MATLAB's fminsearch (Lagarias et al., the study's reference [11]): at most 200 n
  evaluations and iterations (3,200 for the 16 parameters), tolerances 1e-4 on x and f,
  an initial simplex of 5 % of each non-zero coordinate. Its objective is the study's
  C_E (`jg.penalized`: margin 0, K = 1e6) on 33 samples.

The replay is scipy's own search, decision for decision: this module only supplies the
objective and the start and reads off where it stopped.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

import jaxgait as jg

GRAVITY = 9.81  # m/s^2
STRIDE_COEF, STRIDE_EXP = 2.3, 0.3  # stride / leg = 2.3 Fr^0.3 (Alexander 1984)
KNEE_FLEX = 0.98  # the start's hip height: this fraction of the straight-leg height
SMOOTH_EVALS = 6000  # Nelder-Mead evaluations that shape the start's swing
N_SAMPLES = 33  # the study's samples per step


def leg_length(robot) -> float:
    """Hip to ground with the leg straight [m]: ankle height + tibia + thigh."""
    return float(robot.ankle_height + robot.tibia_length + robot.thigh_length)


def human_step_length(robot, speed: float) -> float:
    """Half of the stride of dynamically similar human walking [m]."""
    leg = leg_length(robot)
    froude = speed**2 / (GRAVITY * leg)
    return 0.5 * STRIDE_COEF * leg * froude**STRIDE_EXP


@dataclasses.dataclass(frozen=True)
class Start:
    """A human-like start: p (16,), its step length [m], and whether it meets the
    physical constraint set on `jg.check_feasible`'s grid (max_violation in scaled units)."""

    p: np.ndarray
    step_length: float
    feasible: bool
    max_violation: float


def human_like_start(robot, actuators, speed: float, n_samples: int = N_SAMPLES) -> Start:
    """The human-like start at `speed` [m/s] (module doc). Deterministic."""
    if not np.isfinite(speed) or speed <= 0:
        raise ValueError(f"speed must be a finite number > 0 m/s, got {speed!r}")
    L = human_step_length(robot, speed)
    upper = float(robot.tibia_length + robot.thigh_length)
    if L / 2 >= upper:
        raise ValueError(f"speed = {speed!r} m/s: the human-like step of {L:.3f} m is beyond "
                         "the legs' reach")  # fmt: skip
    z = float(robot.ankle_height) + KNEE_FLEX * np.sqrt(upper**2 - (L / 2) ** 2)
    fixed = np.array([-L / 2, z, 0.0])
    T = L / speed
    cons = jg.constraint_set("physical", margin=0.05)

    def full(z12):
        return jnp.concatenate([jnp.asarray(fixed), z12, jnp.asarray([T])])

    @jax.jit
    def cost(z12):
        ev = jg.evaluate(robot, actuators, full(z12), speed, n_samples, cons, dense=False)
        smooth = jnp.mean(jnp.sum(ev.ddq[:, 1:] ** 2, axis=-1))  # (rad/s^2)^2
        return 1e-3 * smooth + (ev.penalized - ev.criterion)

    res = minimize(lambda x: float(cost(jnp.asarray(x))), np.zeros(12), method="Nelder-Mead",
                   options={"maxfev": SMOOTH_EVALS, "maxiter": SMOOTH_EVALS, "xatol": 1e-6,
                            "fatol": 1e-9, "adaptive": True})  # fmt: skip
    p = np.asarray(full(jnp.asarray(res.x)))
    ok, viol = jg.check_feasible(robot, actuators, p, speed, "physical")
    return Start(p, L, bool(ok), float(viol))


@dataclasses.dataclass(frozen=True)
class Replay:
    """Where the study's procedure stops: the gait p, its criterion C [J/m], cost of
    transport, feasibility (on `jg.check_feasible`'s grid, the replay's constraint set),
    step length [m], scipy's counts and message, and the start's criterion."""

    p: np.ndarray
    criterion: float
    cost_of_transport: float
    feasible: bool
    step_length: float
    n_evals: int
    n_iter: int
    message: str
    start_criterion: float
    wall_time: float


def replay(robot, actuators, speed: float, start, constraints: str = "paper",
           n_samples: int = N_SAMPLES) -> Replay:  # fmt: skip
    """scipy's Nelder-Mead, default options, on the study's C_E from `start` (16,)."""
    start = np.asarray(start, dtype=float)
    if start.shape != (16,) or not np.all(np.isfinite(start)):
        raise ValueError(f"start must be 16 finite gait parameters, got shape {start.shape}")
    cons = jg.constraint_set(constraints)
    f = jax.jit(lambda p: jg.penalized(robot, actuators, p, speed, n_samples, cons))
    t0 = time.perf_counter()
    res = minimize(lambda x: float(f(jnp.asarray(x))), start, method="Nelder-Mead")
    wall = time.perf_counter() - t0
    p = np.asarray(res.x)
    ev = jg.evaluate(robot, actuators, p, speed, n_samples, cons, traces=False)
    ev0 = jg.evaluate(robot, actuators, start, speed, n_samples, cons, traces=False)
    ok, _ = jg.check_feasible(robot, actuators, p, speed, cons)
    return Replay(p, float(ev.criterion), float(ev.cost_of_transport), bool(ok) and bool(ev.feasible),
                  float(ev.step_length), int(res.nfev), int(res.nit), str(res.message),
                  float(ev0.criterion), wall)  # fmt: skip
