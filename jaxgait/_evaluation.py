"""`Evaluation`: what `jg.evaluate` returns for one gait (docs/model.md §7, 9)."""

from __future__ import annotations

from typing import NamedTuple

from jaxtyping import Array


class Evaluation(NamedTuple):
    """Everything `evaluate` computes for one gait (SI units; docs/model.md §7).

    N = n_samples (the quadrature nodes, 0 and T included); N_d = 8 (N - 1) + 1 (the
    uniform check grid). Scalars, always computed (`evaluate`'s sample loops):

    - ``criterion``: C = joule + coulomb + viscous (+ impact_loss_per_m when
      ``electrical``) [J/m].
    - ``penalized``: C_E = C + the penalties (docs/model.md §7) [J/m]; never NaN, +inf for
      non-finite input under jit.
    - ``cost_of_transport``: C / (M g) [dimensionless].
    - ``feasible``: every enforced constraint >= -1e-9 (in its SI unit) on the check grid
      (the N nodes, the N_d uniform points and `END_POINTS`), the impact and end
      conditions hold, both hips in reach, period >= 0.01 s, angles in the exact sin/cos
      range [bool].
    - ``max_violation``: the largest violation, in each constraint's scale
      (`jaxgait._constraints.ROWS`: 1 = 100 N, 1 cm of ZMP, 2 mm of height, 1 cm/s, ...;
      an out-of-reach hip in units of 2 mm, a period below 0.01 s relative to 0.01 s, an
      angle beyond the range in units of 0.1 rad); 0 exactly when feasible
      [dimensionless]. Neither ``feasible`` nor ``max_violation`` carries a derivative
      (their check loop is cut from the tangents; differentiate ``psi_min*``).
    - ``active``: (11,) which SSP constraints (`jg.SSP_CONSTRAINTS` order) the set
      enforces [bool].
    - ``psi_min``: (11,) each SSP constraint's minimum over the N nodes [its SI unit:
      N, m, rad].
    - ``psi_min_dense``: (11,) its minimum over the nodes and the N_d uniform points
      (``psi_min`` when ``dense=False``) [SI].
    - ``psi_min_ends``: (11,) its minimum over `END_POINTS` (``psi_min`` when
      ``dense=False``) [SI].
    - ``impact_psi``: (5,) the impact conditions (`jg.IMPACT_CONSTRAINTS`) [N s, N m s].
    - ``end_psi``: (6,) the end rows (`jg.END_CONSTRAINTS`): the four end conditions
      [m/s] and the prescribed step length's band [m] (off unless
      `Constraints.step_length` > 0).
    - ``impulse``: (3,) the landing impulse [Ix N s, Iz N s, My N m s about the landing
      sole point].
    - ``impact_loss_per_m``: the kinetic energy lost at landing over L [J/m].
    - ``out_of_reach``: how far the hip is beyond the legs' reach, summed over both legs
      [m] (0 when both reach).
    - ``reach_slack``: (2,) the support and swing legs' reach slack at t = 0 (signed,
      smooth, > 0 inside the reach) [m].
    - ``step_length``: L = speed x T [m].
    - ``period``: T (clamped at 0.01 s) [s].
    - ``joule``, ``coulomb``, ``viscous``: the energy terms per metre [J/m].

    Traces, computed when ``traces=True`` (the default; ``None`` otherwise):

    - ``t``: (N,) the node times, 0 to T inclusive [s].
    - ``q``, ``dq``, ``ddq``: (N, 7) the 7 angles and their time derivatives
      [rad, rad/s, rad/s^2]; q[:, 0] = 0 (the support foot is flat).
    - ``torque``: (N, 6) the joint torques Gamma [N m].
    - ``force``: (N, 3) the ground wrench [Fx N, Fz N, My N m about O0].
    - ``zmp``: (N,) the ZMP's x from O0 [m].
    - ``psi``: (N, 11) the SSP constraint traces (`jg.SSP_CONSTRAINTS` order) [SI].
    - ``psi_dense``: (N_d, 11) the traces on the uniform check grid (``psi`` when
      ``dense=False``) [SI].
    """

    criterion: Array
    penalized: Array
    cost_of_transport: Array
    feasible: Array
    max_violation: Array
    t: Array | None
    q: Array | None
    dq: Array | None
    ddq: Array | None
    torque: Array | None
    force: Array | None
    zmp: Array | None
    psi: Array | None
    active: Array
    psi_min: Array
    psi_min_dense: Array
    psi_min_ends: Array
    psi_dense: Array | None
    impact_psi: Array
    end_psi: Array
    impulse: Array
    impact_loss_per_m: Array
    out_of_reach: Array
    reach_slack: Array
    step_length: Array
    period: Array
    joule: Array
    coulomb: Array
    viscous: Array


TRACE_FIELDS = ("t", "q", "dq", "ddq", "torque", "force", "zmp", "psi", "psi_dense")
