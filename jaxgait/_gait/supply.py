"""The energy the motors draw from their supply over one step, per metre (docs/friction.md,
"The energy the supply delivers").

The study's criterion C counts losses only. A motor's electrical power is its winding's
loss plus the mechanical power at its shaft,

    P_j = kJ_j Gamma_m,j^2 + Gamma_m,j dtheta_j,
    Gamma_m,j dtheta_j = Gamma_j dtheta_j + Cs_j |dtheta_j| + Fv_j dtheta_j^2 (+ the
    transmission's extra friction, `Actuators.friction`),

with Gamma_m = Gamma + Fv dtheta + Cs sign(dtheta) the motor torque (docs/model.md §4).
With regeneration (a motor driven backwards returns power to the supply) the supply
delivers int sum_j P_j dt; without it (a drive that cannot take power back) it delivers
int sum_j max(P_j, 0) dt. Over a cyclic step the joints' work int Gamma . dtheta dt
equals the kinetic energy the landing takes away (the step starts where it ended, the
ground does no work on the flat support foot), so the regenerative supply energy is the
criterion with the Joule loss on the motor torque plus the impact loss per metre: the
criterion "supply" (`jg.CRITERIA`), which `evaluate`, the search objective and
`solve_exact` take.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._model.dynamics import joint_matrix, ssp_inverse_dynamics
from .._model.friction import extra_power
from .constraints import constraint_set
from .evaluation import evaluate
from .step import build_step, sample

_S7 = np.asarray(joint_matrix())[:, :7]


class Supply(NamedTuple):
    """Supply energy per metre [J/m]: `regenerative` int sum_j P_j dt / L (the criterion
    with the Joule loss on the motor torque plus the impact loss per metre),
    `no_regeneration` int sum_j max(P_j, 0) dt / L (>= regenerative), and `work` the
    joints' mechanical work int Gamma . dtheta dt / L (the impact loss per metre for a
    cyclic step) — the last two on `n_uniform` equally spaced samples (trapezoid rule)."""

    regenerative: Array
    no_regeneration: Array
    work: Array


def _motor_powers(robot, act, p, speed, n_uniform):
    """(s (n,), P (n, 6) each motor's electrical power [W], Gamma . dtheta (n,) [W])."""
    step = build_step(robot, p, speed)
    s = jnp.linspace(0.0, 1.0, n_uniform)
    q, dq, ddq = sample(step, s)
    torque = jax.vmap(lambda a, b, c: ssp_inverse_dynamics(robot, a, b, c).torque)(q, dq, ddq)
    rates = dq @ _S7.T
    motor = torque + act.viscous * rates + act.coulomb * jnp.sign(rates)
    shaft = torque * rates + act.coulomb * jnp.abs(rates) + act.viscous * rates**2
    if act.friction is not None:
        extra = jax.vmap(lambda g, d: extra_power(act.friction, g, d))(torque, rates)
        shaft = shaft + extra
    return step, s, act.joule * motor**2 + shaft, jnp.sum(torque * rates, axis=1)


def supply_energy(robot, actuators, p, speed, constraints="physical", n_uniform: int = 4001):
    """`Supply` of one gait (p (16,), speed [m/s]) for its robot and actuators; the
    constraints only choose the set `evaluate` builds the criterion with (they do not
    change it)."""
    if not (isinstance(n_uniform, int) and n_uniform >= 3):
        raise ValueError(f"n_uniform must be an integer >= 3, got {n_uniform!r}")
    p = jnp.asarray(p, dtype=float)
    cons = constraint_set(constraints) if isinstance(constraints, str) else constraints
    ev = evaluate(robot, actuators, p, speed, constraints=cons, criterion="supply",
                  traces=False)  # fmt: skip
    step, s, P, work = _motor_powers(robot, actuators, p, speed, n_uniform)
    t = np.asarray(s) * float(step.period)
    per_m = lambda y: float(np.trapezoid(np.asarray(y), t)) / float(step.step_length)  # noqa: E731
    return Supply(regenerative=ev.criterion,
                  no_regeneration=jnp.asarray(per_m(jnp.sum(jnp.maximum(P, 0.0), axis=1))),
                  work=jnp.asarray(per_m(work)))  # fmt: skip
