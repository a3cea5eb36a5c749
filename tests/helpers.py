"""Shared test helpers: synthetic study records (the records the study's runner writes,
with convergence evidence, or "old" ones without it), a run_info, PNG and Axes checks.

Import with ``from helpers import ...`` (pytest puts tests/ on sys.path: it has no
__init__.py). Others may append helpers here.
"""

from __future__ import annotations

import functools
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxgait as jg
from jaxgait._runtime.jit import one_gait_jit

M_G = 45.052 * 9.81  # N: HYDROID's weight, C / (M g) is the cost of transport
SPEEDS = [round(0.2 + 0.1 * i, 10) for i in range(13)]  # the friction study's speeds
NEW_KEYS = ("max_violation", "n_starts", "n_agree", "converged", "last_improvement",
            "agree_range")  # fmt: skip
AGREE_WIDTH = 0.004  # relative width of a synthetic converged record's agree_range

RUN_INFO = {
    "settings": {
        "name": "friction_study", "knees": ["ck", "rk"], "coulomb": [False, True],
        "constraints": ["paper", "physical"], "speeds": SPEEDS, "starts": 4,
        "n_samples": jg.DEFAULT_SAMPLES, "continuation": True, "refine": False,
    },
    "seed": 7,
    "jaxgait_version": jg.__version__,
    "wall_time_s": 1234.5,
    "started": "2025-01-01T10:00:00",
    "finished": "2025-01-01T10:20:34",
    "machine": "test-box",
    "total_mass": 45.052,
}  # fmt: skip


@functools.cache
def initial_p(speed: float) -> tuple[float, ...]:
    """A valid gait at `speed` (the stored starting table serves both knees)."""
    return tuple(float(x) for x in jg.initial_params(jg.hydroid("ck"), speed))


def model_criterion(knee, coulomb, cset, v) -> float:
    """A smooth study-like optimum [J/m]: Coulomb ratio 6 at 0.2 m/s falling to 2 at
    1.4 m/s, RK 3-6 % below CK, the paper set at 15 % of the physical one (so no
    dominance violation)."""
    base = 130.0 * (0.7 + 0.3 * (v - 1.0) ** 2 + 0.1 * v)
    ratio = 6.0 - 4.0 * (v - 0.2) / 1.2 if coulomb else 1.0
    saving = (0.03 + 0.02 * v) if knee == "rk" else 0.0
    scale = 1.0 if cset == "physical" else 0.15
    return scale * base * ratio * (1.0 - saving)


def make_record(knee, coulomb, cset, v, *, r1=None, r2=None, criterion=None, feasible=True,
                converged=True, old=False, with_p=True) -> dict:  # fmt: skip
    """One record as the study's runner writes it. `converged=False`: 1 lineage of 6
    agrees and the last round still gained 3 %; `old=True`: without the convergence keys
    (a record of an older run)."""
    c = model_criterion(knee, coulomb, cset, v) if criterion is None else criterion
    p = list(initial_p(v)) if with_p else None
    T = initial_p(v)[-1] if with_p else 0.5
    if r1 is None:
        r1 = r2 = 0.05 if knee == "rk" else 0.0
    rec = {
        "knee": knee, "r1": r1, "r2": r2, "coulomb": coulomb, "constraints": cset,
        "speed": v, "p": p, "criterion": c, "penalized": c, "cost_of_transport": c / M_G,
        "feasible": feasible, "max_violation": 0.0 if feasible else 0.02,
        "impact_loss_per_m": 20.0 + 10 * v, "step_length": v * T, "period": T,
        "source": "multistart" if v < 0.8 else "restart" if v < 1.2 else "cross",
        "n_evals": 1500 + int(100 * v), "n_starts": 6, "n_agree": 5 if converged else 1,
        "converged": converged, "last_improvement": 2e-4 if converged else 0.03,
        "agree_range": [c, c * (1 + AGREE_WIDTH)] if converged else [c, c],
        "spread": {"min": c, "median": c * 1.02, "max": c * 1.2, "n_feasible": 4},
    }  # fmt: skip
    if p is None:
        del rec["p"]
    if old:
        for k in NEW_KEYS:
            del rec[k]
    return rec


def make_records(knees=("ck", "rk"), coulombs=(False, True), sets=("paper", "physical"),
                 speeds=SPEEDS, infeasible=(("rk", True, "physical", 1.4),), unconverged=(),
                 **kw) -> list[dict]:  # fmt: skip
    """knees x Coulomb x sets x speeds records; the problems (knee, coulomb, set, speed)
    in `infeasible` / `unconverged` marked so; `kw` goes to every `make_record`."""
    bad, weak = set(infeasible), set(unconverged)
    return [
        make_record(k, c, s, v, feasible=(k, c, s, v) not in bad,
                    converged=(k, c, s, v) not in weak, **kw)
        for s in sets for k in knees for c in coulombs for v in speeds
    ]  # fmt: skip


def find(records, knee, coulomb, cset, v) -> dict:
    """The one record of a problem."""
    (r,) = [
        r for r in records
        if r["knee"] == knee and r["coulomb"] == coulomb and r["constraints"] == cset
        and r["speed"] == v
    ]  # fmt: skip
    return r


def assert_png(path):
    assert os.path.getsize(path) > 1000
    with open(path, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def labelled_lines(ax):
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def by_gid(ax, gid):
    return [a for a in ax.get_children() if a.get_gid() == gid]


# --- robots, actuators and finite differences shared by the numerical tests ---------------

CK, RK = jg.hydroid("ck"), jg.hydroid("rk")
RK_ASYM = jg.hydroid("rk", r1=0.03, r2=0.07)  # unequal radii: the bar weights matter
ROBOTS = {"ck": CK, "rk": RK, "rk-asym": RK_ASYM}
KNEES = {"ck": CK, "rk": RK}
ON, OFF = jg.hydroid_actuators(True), jg.hydroid_actuators(False)  # Coulomb on, off


def central_fd(f, x, h):
    """Central differences of f at x, one row per coordinate: (f(x + h_i e_i) -
    f(x - h_i e_i)) / (2 h_i); `h` holds one step per coordinate."""
    x = np.asarray(x, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), x.shape)
    e = np.eye(x.size)
    return np.stack([(f(x + h[i] * e[i]) - f(x - h[i] * e[i])) / (2 * h[i]) for i in range(x.size)])


@functools.cache
def _generic_table():
    from oracles.generic_gaits import GAITS

    from jaxgait._gait.initial import table_arrays

    return table_arrays(GAITS)


def generic_params(robot, speed, coulomb: bool = True, constraints: str = "physical"):
    """`jg.initial_params` on the generic table (tests/oracles/generic_gaits.py: feasible
    gaits, none at an exact optimum), by its rule (`jaxgait._gait.initial.from_table`). For the
    tests that compare two implementations or take finite differences (jit/vmap-able)."""
    from jaxgait._gait.initial import from_table

    return from_table(*_generic_table(), robot, speed, coulomb, constraints)


# A generic gait for derivative tests: the feasible start of the earlier stored table at
# 1 m/s. The stored starts are now optima, where the penalty and the Coulomb term have
# kinks (active constraints, joint rates that vanish), so central differences around
# them are not a fair check of a gradient.
GENERIC_P = (
    -0.1536851828,
    0.7209546556,
    0.15,
    1.013931572,
    0.3337990121,
    3.103246918,
    -1.32999509,
    0.1406662774,
    1.350485403,
    3.849431909,
    -4.163180146,
    0.283937024,
    -5.020734873,
    0.821031513,
    0.3595372698,
    0.4916244833,
)


# --- the derivative checks' compiled programs ---------------------------------------------
# One jitted function per quantity with the robot, the actuators, the constraint set and
# the speed as arguments (traced): CK, RK and any radii are one pytree structure, so each
# program compiles once for every test and knee that uses it (closing over the robot
# would bake it in as constants: one compile per knee and per test).
# tests/test_gait.py, test_fast_gradients.py and test_feasibility.py share them (one
# xdist group, tests/conftest.py). They are one gait's programs, compiled as jaxgait
# compiles its own (`one_gait_jit`: the exact stage's Jacobians, `sensitivities`).

PENALIZED = jg.objective(jg.DEFAULT_SAMPLES)  # C_E, the fast path: f(p, robot, act, cons, v)
penalized_value = one_gait_jit(PENALIZED)


def _penalized_at(p, r1, cs_scale, trunk_mass, robot, act, cons, v):
    """C_E with the robot's r1 and trunk mass replaced and its Coulomb coefficients scaled
    (traced: `eqx.tree_at`, no validation)."""
    robot = eqx.tree_at(lambda r: (r.r1, r.trunk_mass), robot, (r1, trunk_mass))
    act = eqx.tree_at(lambda a: a.coulomb, act, act.coulomb * cs_scale)
    return PENALIZED(p, robot, act, cons, v)


@one_gait_jit
def _penalized_grad_jvp(p, dp, robot, act, cons, v):
    theta = (robot.r1, jnp.ones_like(robot.r1), robot.trunk_mass)
    grads = jax.grad(_penalized_at, argnums=(0, 1, 2, 3))(p, *theta, robot, act, cons, v)
    jvp = jax.jvp(lambda q: PENALIZED(q, robot, act, cons, v), (p,), (dp,))[1]
    return grads[0], jvp, grads[1:]


def penalized_derivatives(p, robot, act, cons, v):
    """The fast path's C_E differentiated: (reverse-mode gradient in p, forward-mode
    jacobian in p, reverse-mode gradient in (r1, Coulomb scale, trunk mass) at 1 x the
    actuators' Coulomb coefficients). One program for both modes and all three, the
    forward mode a jvp whose tangent is an argument, called once per parameter: one
    compile where three would each compile most of it, and a jvp compiles faster than a
    jacfwd (benchmarks/NOTES.md 32)."""
    p = jnp.asarray(p)
    outs = [_penalized_grad_jvp(p, e, robot, act, cons, v) for e in jnp.eye(p.size)]
    return outs[0][0], jnp.stack([o[1] for o in outs]), outs[0][2]


def _reference(p, robot, act, cons, v):
    ev = jg.evaluate(robot, act, p, v, constraints=cons, dense=False)
    return jnp.stack([ev.criterion, ev.penalized]), ev.end_psi


@one_gait_jit
def reference_values(p, robot, act, cons, v):
    """([C, C_E], end_psi) of the reference path (`jg.evaluate`, dense=False)."""
    return _reference(p, robot, act, cons, v)


@one_gait_jit
def _reference_vjp(p, w, robot, act, cons, v):
    return jax.grad(lambda q: w @ _reference(q, robot, act, cons, v)[0])(p)


def reference_gradients(p, robot, act, cons, v):
    """(2, 16): the gradients of C and C_E of the reference path in p (reverse mode: the
    pullback of each row's unit cotangent, as `jax.jacrev` applies them, from one program
    that takes the cotangent as an argument: it compiles faster than the jacrev)."""
    p = jnp.asarray(p)
    return jnp.stack([_reference_vjp(p, w, robot, act, cons, v) for w in jnp.eye(2)])


def worker_probe(delay: float = 0.0, die: bool = False, meet: str | None = None,
                 n: int = 1) -> dict:  # fmt: skip
    """What an exact-stage worker process runs on (tests/test_study.py): its process id,
    the cores it may use and XLA_FLAGS; `die`: ends the process at once; `meet`: a folder
    where the probe leaves its process id and then waits (up to 120 s) until `n`
    different processes have, so that `n` probes run on `n` workers however slowly the
    workers start."""
    import os
    import time

    if die:
        os._exit(3)
    time.sleep(delay)
    if meet is not None:
        open(os.path.join(meet, str(os.getpid())), "w").close()
        t0 = time.time()
        while len(os.listdir(meet)) < n and time.time() - t0 < 120:
            time.sleep(0.01)
    threads = [int(t) for t in os.listdir("/proc/self/task")]
    cores = set().union(*(os.sched_getaffinity(t) for t in threads))  # of every thread
    return {"pid": os.getpid(), "cores": sorted(cores), "flags": os.environ.get("XLA_FLAGS", ""),
            "threads": len(threads)}  # fmt: skip
