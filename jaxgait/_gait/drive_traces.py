"""What a gait asks of its linear drives (docs/drives.md): each drive's length, moment arm
and force over the step, and the names of a problem's per-sample rows (the SSP rows, then
the rows of its drives' limits)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._model.robot import JOINTS, Actuators
from .._model.ssp_kernel import sample_table
from .constraints import constraint_set, sample_names
from .step import sample_coefficients
from .terms import actuator_torques, check_inputs, drive_state, joint_rates, prepare, traces


class DriveTrace(NamedTuple):
    """One linear drive over one step, at the normalised times s = t/T (n,): its length
    l [m], its moment arm r = dl/dtheta [m] on its joint and its force F = Gamma / r [N]
    (positive pushing its points apart; |r| floored at 1 mm, as the criterion takes it)."""

    joint: int
    name: str
    s: Float[Array, " n"]
    length: Float[Array, " n"]
    moment_arm: Float[Array, " n"]
    force: Float[Array, " n"]


def _drive_traces(robot, act, p, speed, n):
    step, _, _ = prepare(robot, p, speed)
    s = jnp.linspace(0.0, 1.0, n)
    q, dq, ddq = sample_coefficients(step.a, step.b, 1.0 / step.period, s)
    _, wrench = traces(robot, constraint_set("paper"), *sample_table(robot), q, dq, ddq, s)
    theta = jnp.stack(joint_rates(q), axis=-1)
    # each actuator's own torque, and the states of the drives across several joints
    own, states = actuator_torques(robot, act.drives, list(theta.T), list(wrench.torque.T))
    out = []
    for d in act.drives:
        j = d.joint
        if j in states:
            ell, force, _, r = states[j]
            r = r[d.joints.index(j)]
        else:
            ell, r, force, _ = jax.vmap(lambda t, g, d=d: drive_state(robot, d, t, g))(
                theta[:, j], own[j]
            )
        out.append((s, ell, r, force))
    return out


_drive_traces_jit = jax.jit(_drive_traces, static_argnames=("n",))


def drive_traces(robot, actuators: Actuators, p, speed, n: int = 201) -> tuple[DriveTrace, ...]:
    """Each linear drive of `actuators` (`Actuators.drives`) over gait p at `speed` [m/s]:
    its length, moment arm and force at n uniform times of the step (0 and T included),
    e.g. to read the stroke and the force range a gait needs. One gait; () without drives."""
    check_inputs(robot, actuators, p, speed, 33)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    if not actuators.drives:
        return ()
    parts = _drive_traces_jit(robot, actuators, jnp.asarray(p, float), speed, n=int(n))
    return tuple(DriveTrace(d.joint, JOINTS[d.joint], *x)
                 for d, x in zip(actuators.drives, parts, strict=True))  # fmt: skip


def sample_constraints(actuators: Actuators | None = None) -> tuple[str, ...]:
    """The names of the rows evaluated at every sample, in the order of `Evaluation.psi`'s
    columns (and `active`, `psi_min`): `SSP_CONSTRAINTS`, then the rows of the linear
    drives' finite limits, e.g. "drive_force_max[support knee]" (docs/drives.md)."""
    return sample_names(actuators.drives if actuators is not None else ())
