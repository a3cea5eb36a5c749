"""The published study's own procedure, replayed: one Nelder-Mead search per problem from a
normal walking gait, with the settings the study states (seed text, section IV: its
criterion (41) with K = 1e6, the simplex method of its reference [11]).

* `human_like_start(robot, speed)`: a walking gait built from human walking scaled to
  the robot's leg, chosen without the energy criterion: the step length of dynamically
  similar human walking (Alexander's relative stride, stride / leg = 2.3 Fr^0.3, with
  the Froude number Fr = v^2 / (g leg)), the hip mid-way between the feet at KNEE_FLEX
  of the straight-leg height, the trunk upright, and a swing made to meet the physical
  constraint set (2 cm of foot clearance, no slip, a landing impact) — docs/model.md,
  "Why the published numbers are higher", gives the construction step by step.
* `replay(...)`: scipy's Nelder-Mead with its default options, which are those of
  MATLAB's fminsearch (Lagarias et al., the study's reference [11]): at most 200 n
  evaluations and iterations (3,200 for the 16 parameters), tolerances 1e-4 on x and
  on f, an initial simplex of 5 % of each non-zero coordinate (0.00025 for a zero one).
  Its objective is the study's C_E (`jg.penalized`: K = 1e6, no margin) on 33 samples.
  The replay is scipy's own search, decision for decision; this module supplies the
  objective and the start and reads off where the search stopped.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

import jaxgait as jg
from jaxgait import END_SCALE, IMPACT_SCALE, SSP_SCALE
from jaxgait import SSP_ZERO_AT_ENDS as END_ZERO

STRIDE_COEF, STRIDE_EXP = 2.3, 0.3  # stride / leg = 2.3 Fr^0.3 (Alexander 1984)
KNEE_FLEX = 0.98  # the start's hip height: this fraction of the straight-leg height
N_SAMPLES = 33  # the study's samples per step
START_MARGIN = 0.05  # scaled units: the start meets its constraints with this margin
START_SAMPLES = 129  # the start's constraints are judged on this many samples (no dips)
SMOOTH_WEIGHT = 1e-6  # weight of the mean squared joint acceleration [(rad/s^2)^2]
STAGES = 5  # continuation stages from the stored gait's posture to the human one
# the last stage may move the hip (+-5 cm forward, -2 / +0.5 cm in height) and the trunk
# (+-0.1 rad) to make the start feasible: a human-like posture, not an exact one
POSTURE_ROOM = ((-0.05, 0.05), (-0.02, 0.005), (-0.1, 0.1))
POLISH_ROUNDS = 6
# the replay's spread: at 1 m/s each series is replayed again from PERTURBED starts, the
# human-like start with each parameter scaled by 1 + PERTURBATION z (z standard normal,
# seeded 1..PERTURBED): a start defined to three digits, as a described walking gait is
PERTURBED, PERTURBATION = 8, 1e-3


MASS, G = 45.052, 9.81  # kg (the bodies of docs/model.md §3), m/s^2: CoT = C / (M g)
SPEEDS = tuple(round(0.2 + 0.1 * i, 10) for i in range(13))  # the study's speeds [m/s]
SERIES = tuple((k, c, s) for k in ("ck", "rk") for c in (False, True)
               for s in ("paper", "physical"))  # fmt: skip


def replay_key(knee, coulomb, cset, speed) -> str:
    """The name of a replay in replays.json."""
    return f"{knee}/{'on' if coulomb else 'off'}/{cset}/{speed:g}"


def perturbed_start(p, k: int) -> np.ndarray:
    """The start p (16,) with each parameter scaled by 1 + PERTURBATION z, z drawn with
    seed k (a zero parameter stays zero, as it does in the replay's initial simplex)."""
    z = np.random.default_rng(k).standard_normal(len(p))
    return np.asarray(p, float) * (1.0 + PERTURBATION * z)


def spread(replays: dict, knee, coulomb, cset, speed: float = 1.0, field: str = "criterion"):
    """`field` (the criterion [J/m] by default) of the replays from the start and from
    each perturbed start held in `replays` (the start's first), as an array."""
    key = replay_key(knee, coulomb, cset, speed)
    keys = [key] + [f"{key}/start{k}" for k in range(1, PERTURBED + 1)]
    return np.array([replays[k][field] for k in keys if k in replays])


def curve(records, knee, coulomb, cset, speed):
    """(L [m], C* [J/m], certified) of the prescribed steps, and the free record."""
    rows = [r for r in records if (r["knee"], bool(r["coulomb"]), r["constraints"]) ==
            (knee, coulomb, cset) and abs(r["speed"] - speed) < 1e-9]  # fmt: skip
    free = next((r for r in rows if not r.get("prescribed_step")), None)
    fixed = sorted(
        (r for r in rows if r.get("prescribed_step")), key=lambda r: r["prescribed_step"]
    )
    L = np.array([r["prescribed_step"] for r in fixed])
    C = np.array([r["criterion"] if r["feasible"] else np.nan for r in fixed])
    ok = np.array([bool(r.get("converged")) for r in fixed])
    return L, C, ok, free


def matched_length(L, C, target) -> float | None:
    """The first step length at which C*(L) reaches `target` (linear between points)."""
    for k in range(1, len(L)):
        if np.isfinite(C[k - 1]) and np.isfinite(C[k]) and C[k - 1] < target <= C[k]:
            return float(L[k - 1] + (target - C[k - 1]) * (L[k] - L[k - 1]) / (C[k] - C[k - 1]))
    return None


def leg_length(robot) -> float:
    """Hip to ground with the leg straight [m]: ankle height + tibia + thigh."""
    return float(robot.ankle_height + robot.tibia_length + robot.thigh_length)


def human_step_length(robot, speed: float) -> float:
    """Half of the stride of dynamically similar human walking [m]."""
    leg = leg_length(robot)
    return 0.5 * STRIDE_COEF * leg * (speed**2 / (G * leg)) ** STRIDE_EXP


def human_posture(robot, speed: float) -> np.ndarray:
    """[xH(0), zH(0), a60, T] of the human-like start (module doc)."""
    L = human_step_length(robot, speed)
    upper = float(robot.tibia_length + robot.thigh_length)
    if L / 2 >= upper:
        raise ValueError(f"speed = {speed!r} m/s: the human-like step of {L:.3f} m is "
                         "beyond the legs' reach")  # fmt: skip
    z = float(robot.ankle_height) + KNEE_FLEX * np.sqrt(upper**2 - (L / 2) ** 2)
    return np.array([-L / 2, z, 0.0, L / speed])


@dataclasses.dataclass(frozen=True)
class Start:
    """A human-like start: p (16,), its step length [m], whether it meets the physical
    constraint set on `jg.check_feasible`'s grid, and its worst violation (scaled)."""

    p: np.ndarray
    step_length: float
    feasible: bool
    max_violation: float


def _start_cost(robot, speed):
    """(cost(z12, posture, w), cost15(x15, T)): the squared shortfalls of the physical
    set's constraints below START_MARGIN (scaled units) plus w x the mean squared joint
    acceleration, as a function of the 12 free parameters at a posture [xH, zH, a60, T],
    and (w = 0) of [xH, zH, a60] and those 12 at a fixed T."""
    act = jg.hydroid_actuators(False)  # (the constraints do not depend on the actuators)
    cons = jg.constraint_set("physical")
    ends = np.zeros((START_SAMPLES, len(SSP_SCALE)), bool)
    ends[0] = ends[-1] = END_ZERO  # identically 0 there
    ends |= ~np.asarray(cons.mask("ssp"))[None, :]  # rows the set leaves off (hip bounds)

    def cost(z12, post, w):
        p = jnp.concatenate([post[:3], z12, post[3:]])
        ev = jg.evaluate(robot, act, p, speed, START_SAMPLES, cons, dense=False)
        short = lambda c, s: jax.nn.relu(START_MARGIN - c / s) ** 2  # noqa: E731
        ssp = jnp.where(jnp.asarray(ends), 0.0, short(ev.psi, SSP_SCALE))
        feas = (
            jnp.mean(jnp.sum(ssp, axis=1))
            + jnp.sum(short(ev.impact_psi, IMPACT_SCALE))
            + jnp.sum(short(ev.end_psi[:4], END_SCALE[:4]))
            + 1e3 * ev.out_of_reach
        )
        return feas + w * jnp.mean(jnp.sum(ev.ddq[:, 1:] ** 2, axis=-1))

    value_grad = jax.jit(jax.value_and_grad(cost))
    cost15 = jax.jit(lambda x, T: cost(x[3:], jnp.concatenate([x[:3], T[None]]), 0.0))
    return value_grad, cost15


def human_like_start(robot, speed: float) -> Start:
    """The human-like start at `speed` [m/s] (module doc). Deterministic: a continuation
    from the stored gait's posture (`jg.initial_params`, Coulomb off, physical set) to
    the human one in STAGES L-BFGS-B solves of the 12 free parameters, then
    POLISH_ROUNDS Nelder-Mead solves with POSTURE_ROOM that lower the shortfalls, stopping
    early only once they are 0 and the start passes `jg.check_feasible`. In the three
    measured (CK 1.0, RK 0.6, CK 1.4 m/s) none stops early: the shortfalls end at 4e-5 to
    1e-4. Of the 26 starts of `make published`, 23 pass the check and 3 (CK 0.2 and 0.3
    m/s, RK 0.2 m/s) miss it by at most 0.035 scaled units, which `Start` reports."""
    if not (isinstance(speed, int | float) and np.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a finite number > 0 m/s, got {speed!r}")
    target = human_posture(robot, speed)
    p0 = np.asarray(jg.initial_params(robot, speed, False, "physical"), float)
    here = p0[[0, 1, 2, 15]]
    value_grad, cost15 = _start_cost(robot, speed)
    z12 = p0[3:15]
    for lam in np.linspace(0.0, 1.0, STAGES):
        post = jnp.asarray((1 - lam) * here + lam * target)
        fg = lambda x: tuple(np.asarray(t, float) for t in value_grad(jnp.asarray(x), post,  # noqa: B023
                                                                      SMOOTH_WEIGHT))  # fmt: skip
        z12 = minimize(fg, z12, jac=True, method="L-BFGS-B", options={"maxiter": 500}).x
    x15 = np.concatenate([target[:3], z12])
    bounds = [(t + lo, t + hi) for t, (lo, hi) in zip(target[:3], POSTURE_ROOM, strict=True)]
    bounds += [(None, None)] * 12
    T = jnp.asarray(target[3])
    act = jg.hydroid_actuators(False)
    for _ in range(POLISH_ROUNDS):  # Nelder-Mead restarted while a margin is unmet
        res = minimize(lambda x: float(cost15(jnp.asarray(x), T)), x15, method="Nelder-Mead",
                       bounds=bounds, options={"maxfev": 4000, "adaptive": True,
                                               "fatol": 1e-14, "xatol": 1e-10})  # fmt: skip
        x15 = res.x
        p = np.concatenate([x15, target[3:]])
        ok, viol = jg.check_feasible(robot, act, p, speed, "physical")
        if res.fun == 0.0 and bool(ok):
            break
    return Start(p, float(speed * target[3]), bool(ok), float(viol))


@dataclasses.dataclass(frozen=True)
class Replay:
    """Where the study's procedure stops: the gait p, its criterion C [J/m], cost of
    transport, feasibility with the replay's constraint set on `jg.check_feasible`'s
    2,001 samples (`feasible`) and on the search's own samples (`feasible_on_samples`, the
    study's check), step length [m], scipy's counts and message, the start's criterion
    [J/m], seconds."""

    p: np.ndarray
    criterion: float
    cost_of_transport: float
    feasible: bool
    feasible_on_samples: bool
    step_length: float
    n_evals: int
    n_iter: int
    message: str
    start_criterion: float
    wall_time: float

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["p"] = [float(x) for x in self.p]
        return d


def replay(robot, actuators, speed: float, start, constraints: str = "paper",
           n_samples: int = N_SAMPLES, margin: float = 0.0) -> Replay:  # fmt: skip
    """scipy's Nelder-Mead, default options, on the study's C_E from `start` (16,);
    `margin` > 0 tightens the constraints inside the penalty (jaxgait's search's reading;
    the study's is 0)."""
    start = np.asarray(start, dtype=float)
    if start.shape != (16,) or not np.all(np.isfinite(start)):
        raise ValueError(f"start must be 16 finite gait parameters, got shape {start.shape}")
    cons = jg.constraint_set(constraints, margin=margin)
    f = jax.jit(lambda p: jg.penalized(robot, actuators, p, speed, n_samples, cons))
    t0 = time.perf_counter()
    res = minimize(lambda x: float(f(jnp.asarray(x))), start, method="Nelder-Mead")
    wall = time.perf_counter() - t0
    p = np.asarray(res.x)
    judge = jg.constraint_set(constraints)
    ev = jg.evaluate(robot, actuators, p, speed, n_samples, judge, dense=False, traces=False)
    ev0 = jg.evaluate(robot, actuators, start, speed, n_samples, judge, dense=False,
                      traces=False)  # fmt: skip
    ok, _ = jg.check_feasible(robot, actuators, p, speed, judge)
    return Replay(p, float(ev.criterion), float(ev.cost_of_transport), bool(ok),
                  bool(ev.feasible), float(ev.step_length), int(res.nfev), int(res.nit),
                  str(res.message), float(ev0.criterion), wall)  # fmt: skip


def quadrature_criterion(robot, act, p, speed, s, w) -> float:
    """C [J/m] of gait p with the Joule and viscous integrals taken on the nodes s (n,) in
    [0, 1] with weights w (n,) summing to 1 (the Coulomb term is jg.evaluate's, the exact
    total variation): with jg.lobatto_nodes it is jg.evaluate's criterion; with uniform
    nodes and trapezoid weights, the study's samples read as equally spaced (an
    interpretive choice: the study names 33 samples, not their rule)."""
    p = jnp.asarray(p, float)
    step = jg.build_step(robot, p, speed)
    q, dq, ddq = jg.sample_step(step, jnp.asarray(s, float))
    torque = jax.vmap(lambda a, b, c: jg.ssp_inverse_dynamics(robot, a, b, c).torque)(q, dq, ddq)
    dtheta = dq @ jg.joint_matrix()[:, :7].T
    integrand = torque**2 @ act.joule + dtheta**2 @ act.viscous
    coulomb = jg.evaluate(robot, act, p, speed, 33, "paper", dense=False, traces=False).coulomb
    return float(step.period * jnp.sum(jnp.asarray(w) * integrand) / step.step_length + coulomb)


def trapezoid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n equally spaced nodes on [0, 1] and the trapezoid rule's weights."""
    s = np.linspace(0.0, 1.0, n)
    w = np.full(n, 1.0 / (n - 1))
    w[[0, -1]] *= 0.5
    return s, w
