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

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .robot import _as_leaf, _is_concrete, _value_text

KINDS = ("load", "stribeck")


class Friction(eqx.Module):
    """Per-joint coefficients (6,) of the extra friction models, in theta order: `load`
    mu and `load_back` mu_back [dimensionless], `static_excess` Cst - Cs [N m] and
    `stribeck_speed` v_s [rad/s]. Each must be finite and >= 0 (`stribeck_speed` > 0);
    a bad value fails here, naming the field."""

    load: Float[Array, "*batch 6"]
    load_back: Float[Array, "*batch 6"]
    static_excess: Float[Array, "*batch 6"]
    stribeck_speed: Float[Array, "*batch 6"]

    def __init__(self, load=0.0, load_back=0.0, static_excess=0.0, stribeck_speed=0.1):
        for name, v in (("load", load), ("load_back", load_back),
                        ("static_excess", static_excess),
                        ("stribeck_speed", stribeck_speed)):  # fmt: skip
            leaf = _as_leaf(name, v)
            if _is_concrete(leaf) and np.ndim(leaf) == 0:
                leaf = np.full(6, float(leaf))
            setattr(self, name, leaf)

    def __check_init__(self):
        for n in ("load", "load_back", "static_excess", "stribeck_speed"):
            v = getattr(self, n)
            if not _is_concrete(v):
                continue
            v = np.asarray(v)
            text = f"{v.flat[0]:g}" if v.size and np.all(v == v.flat[0]) else _value_text(v)
            if v.shape[-1:] != (6,):
                raise ValueError(f"Friction.{n} must have shape (..., 6), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Friction.{n} must be finite, got {text}")
            if n == "stribeck_speed" and not np.all(v > 0):
                raise ValueError(f"Friction.stribeck_speed must be > 0, got {text}")
            if not np.all(v >= 0):
                raise ValueError(f"Friction.{n} must be >= 0, got {text}")


def gear_loads(efficiency_driving, efficiency_driven) -> tuple[float, float]:
    """(mu, mu_back) of a gear train from its efficiencies (0, 1]: driving, the output
    is eta of the input, so the loss is (1 - eta) / eta of the output power; driven, the
    loss is (1 - eta_back) of the power fed back into it."""
    for name, eta in (("efficiency_driving", efficiency_driving),
                      ("efficiency_driven", efficiency_driven)):  # fmt: skip
        if not (isinstance(eta, int | float) and 0 < eta <= 1):
            raise ValueError(f"{name} must be in (0, 1], got {eta!r}")
    return (1 - efficiency_driving) / efficiency_driving, 1 - efficiency_driven


def extra_power(friction: Friction, torque, dtheta) -> Array:
    """The extra loss power of each joint [W] (6,) at one sample: the load-dependent and
    the Stribeck terms (module docstring) for the joint torques Gamma (6,) and rates
    dtheta (6,); >= 0, and 0 when every coefficient is."""
    torque, dtheta = jnp.asarray(torque), jnp.asarray(dtheta)
    power = torque * dtheta
    mu = jnp.where(power >= 0, friction.load, friction.load_back)
    stribeck = friction.static_excess * jnp.exp(-((dtheta / friction.stribeck_speed) ** 2))
    return mu * jnp.abs(power) + stribeck * jnp.abs(dtheta)
