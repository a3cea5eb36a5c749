"""Friction models beyond the study's constant Coulomb and viscous terms (docs/friction.md):
the extra loss power of each joint's transmission at one sample.

The study's actuator model (docs/model.md §4) loses Cs_j |dtheta_j| + Fv_j dtheta_j^2 at
joint j. Two models add to it, per joint:

* **load-dependent** (a gear train's friction grows with the torque it carries, and
  differs when the drive drives and when it is driven):
  mu_j |Gamma_j dtheta_j| while the joint's power Gamma_j dtheta_j >= 0 (driving), and
  mu_back_j |Gamma_j dtheta_j| while it is < 0 (driven) [W]; a gear of efficiency eta
  when driving loses (1 - eta) of its input, mu = (1 - eta) / eta of its output.
* **Stribeck** (friction higher at low speed, falling to the Coulomb level):
  (Cst_j - Cs_j) exp(-(dtheta_j / v_j)^2) |dtheta_j| [W], `static_excess` = Cst - Cs.

All coefficients zero is the study's model exactly (the extra power is 0).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array

from .robot import Friction


def gear_loads(efficiency_driving, efficiency_driven) -> tuple[float, float]:
    """(mu, mu_back) of a gear train from its efficiencies (0, 1]: driving, the output
    is eta of the input, so the loss is (1 - eta) / eta of the output power; driven, the
    loss is (1 - eta_back) of the power fed back into it."""
    for name, eta in (("efficiency_driving", efficiency_driving),
                      ("efficiency_driven", efficiency_driven)):  # fmt: skip
        if not (isinstance(eta, int | float) and 0 < eta <= 1):
            raise ValueError(f"{name} must be in (0, 1], got {eta!r}")
    return (1 - efficiency_driving) / efficiency_driving, 1 - efficiency_driven


# The kinks smoothed, so that the criterion is differentiable where a joint's power or
# rate crosses zero and the exact solve's KKT conditions can hold there: |x| becomes
# sqrt(x^2 + eps^2) - eps (below |x|, by at most eps) and the driving/driven switch a
# tanh of width eps. The loss changes by at most mu * POWER_SMOOTHING + (Cst - Cs) *
# RATE_SMOOTHING per joint [W].
POWER_SMOOTHING = 1e-2  # W
RATE_SMOOTHING = 1e-3  # rad/s


def _smooth_abs(x, eps):
    return jnp.sqrt(x * x + eps * eps) - eps


def joint_extra_power(load, load_back, static_excess, stribeck_speed, torque, rate):
    """The extra loss power [W] of joints with these coefficients, torques and rates,
    elementwise (the one formula: `extra_power` applies it to the six joints at once,
    the criterion's sample loops joint by joint); kinks smoothed (`POWER_SMOOTHING`,
    `RATE_SMOOTHING`)."""
    power = torque * rate
    mu = 0.5 * (load + load_back) + 0.5 * (load - load_back) * jnp.tanh(power / POWER_SMOOTHING)
    stribeck = static_excess * jnp.exp(-((rate / stribeck_speed) ** 2))
    return mu * _smooth_abs(power, POWER_SMOOTHING) + stribeck * _smooth_abs(rate, RATE_SMOOTHING)


def extra_power(friction: Friction, torque, dtheta) -> Array:
    """The extra loss power of each joint [W] (6,) at one sample: the load-dependent and
    the Stribeck terms (module docstring) for the joint torques Gamma (6,) and rates
    dtheta (6,); >= 0, and 0 when every coefficient is."""
    fr = friction
    return joint_extra_power(fr.load, fr.load_back, fr.static_excess, fr.stribeck_speed,
                             jnp.asarray(torque), jnp.asarray(dtheta))  # fmt: skip
