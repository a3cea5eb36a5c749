"""jaxgait's gait criterion in plain NumPy, one gait at a time, Python loops over samples.

This is what a user would write without JAX, written from docs/model.md (§1-7b) and
not from jaxgait's source: its own forward kinematics, leg inverse geometry
(closed form for CK, `scipy.optimize.brentq` for the rolling knee), free-robot mass
matrix, impact (dense 12 x 12 KKT solve), cyclic splines, Gauss-Lobatto nodes and exact
total variation. Only the SSP inverse dynamics comes from `numpy_reference`.

It serves as a second, independent implementation (tests/test_numpy_reference.py
compares it with `jaxgait.evaluate`) and as the baseline of benchmarks/bench_criterion.py
and benchmarks/bench_study.py.

Units: SI throughout (m, s, rad, kg, N, N m); criteria in J/m.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .numpy_reference import NumpyRobot, ssp_inverse_dynamics

SSP_NAMES = (
    "Fz",
    "zmp_heel",
    "zmp_toe",
    "support_knee",
    "swing_knee",
    "swing_heel_z",
    "swing_toe_z",
    "heel_clearance",
    "toe_clearance",
    "no_slip_forward",
    "no_slip_backward",
    "hip_height_min",
    "hip_height_max",
)
IMPACT_NAMES = ("Iz", "mu Iz - Ix", "mu Iz + Ix", "My + lp Iz", "(Lp - lp) Iz - My")
K_PENALTY = 1e6  # weight of the penalties [J/m per unit penalty]
EXP_CLIP = 600.0  # exponent clip of the penalty
FEAS_TOL = -1e-9  # a constraint counts as satisfied down to this value
T_MIN = 0.01  # smallest step period [s]; below it T is clamped and penalised
V_MIN = 1e-6  # speeds below this [m/s] are taken as V_MIN (guard, as jaxgait does)
GUARD = 1e6  # out_of_reach [m] and the T shortfall [s] enter C_E capped at this
C_CAP = 1e300  # C_E never exceeds this
CLEARANCE = 0.02  # mid-step clearance of the "physical" envelope [m]
MU = 0.8  # friction coefficient of the "physical" set
# margin (the study's `[search] margin`): the constraints tightened inside the penalty only,
# by margin x these units (SSP_NAMES order; IMPACT_NAMES order). The study does not define it
# (docs/model.md §7 marks it a choice): taken from jaxgait's `Constraints` docstring and its
# rule that the foot heights and clearances (identically 0 at both ends of the step) are not
# tightened at the first and last node.
SSP_SCALE = np.array(
    [100.0, 0.01, 0.01, 0.1, 0.1, 0.002, 0.002, 0.002, 0.002, 20.0, 20.0, 0.01, 0.01]
)
IMPACT_SCALE = np.array([1.0, 1.0, 1.0, 0.05, 0.05])
END_ZERO = np.array([False] * 5 + [True] * 4 + [False] * 4)
END_SCALE = np.array([0.01] * 4 + [1e-6] * 2)  # m/s, m: the end rows' margin units
STEP_BAND = 1e-7  # m: a prescribed step length holds within +-STEP_BAND
END_POINTS = [10.0**-k for k in range(2, 7)] + [1.0 - 10.0**-k for k in range(2, 7)]
RELABEL = np.array([5, 4, 3, 2, 1, 0, 6])  # new q_i = old q_RELABEL[i]
# theta = S q: [support ankle, support knee, support hip, swing hip, swing knee, swing ankle]
S_JOINT = np.array(
    [
        [-1, 1, 0, 0, 0, 0, 0],
        [0, -1, 1, 0, 0, 0, 0],
        [0, 0, -1, 0, 0, 0, 1],
        [0, 0, 0, -1, 0, 0, 1],
        [0, 0, 0, 1, -1, 0, 0],
        [0, 0, 0, 0, 1, -1, 0],
    ],
    dtype=float,
)


# ---------------------------------------------------------------- planar helpers


def _u(a):
    """Unit vector of a leg/trunk link at absolute angle a [rad]: (-sin a, cos a)."""
    return np.array([-math.sin(a), math.cos(a)])


def _v(a):
    """Foot-frame x axis at angle a [rad]: (cos a, sin a)."""
    return np.array([math.cos(a), math.sin(a)])


class Model:
    """Plain-float robot and actuator data for the NumPy criterion.

    robot: a `jaxgait.Robot`; act: a `jaxgait.Actuators` (kJ [W/(N m)^2], Cs [N m],
    Fv [N m s], theta order). Builds, for each point used, its position relative to the
    hip as a list of link terms (coefficient [m], "u" or "v", weights over q (7,)).
    """

    def __init__(self, robot, act):
        r = NumpyRobot(robot)
        self.r = r
        self.kj = np.asarray(act.joule, dtype=float)
        self.cs = np.asarray(act.coulomb, dtype=float)
        self.fv = np.asarray(act.viscous, dtype=float)
        self.Lp, self.lp, self.hp = r.foot_length, r.heel_to_ankle, r.ankle_height
        self.l1, self.l2 = r.tibia_length, r.thigh_length
        self.r1, self.r2 = r.r1, r.r2
        self.R = r.r1 + r.r2
        self.l1p, self.l2p = self.l1 - self.r1, self.l2 - self.r2
        # weight of the thigh angle in the bar angle g = (r1 q_tibia + r2 q_thigh) / R
        self.wth = self.r2 / self.R if self.R > 0 else 0.5
        self.mass = np.array(
            [
                r.foot_mass,
                r.tibia_mass,
                r.thigh_mass,
                r.thigh_mass,
                r.tibia_mass,
                r.foot_mass,
                r.trunk_mass,
            ]
        )
        self.inertia = np.array(
            [
                r.foot_inertia,
                r.tibia_inertia,
                r.thigh_inertia,
                r.thigh_inertia,
                r.tibia_inertia,
                r.foot_inertia,
                r.trunk_inertia,
            ]
        )
        self.total_mass = float(self.mass.sum())
        self.g = r.gravity

        def e(i, j=None, wi=1.0):
            w = np.zeros(7)
            w[i] = wi
            if j is not None:
                w[j] = 1.0 - wi
            return w

        wtb = 1.0 - self.wth
        # ankle relative to hip, support (tibia q1, thigh q2) and swing (thigh q3, tibia q4)
        ank1 = [(-self.l2p, "u", e(2)), (-self.R, "u", e(1, 2, wtb)), (-self.l1p, "u", e(1))]
        ank2 = [(-self.l2p, "u", e(3)), (-self.R, "u", e(4, 3, wtb)), (-self.l1p, "u", e(4))]
        sx, sz, hp = r.foot_com_x, r.foot_com_z, self.hp
        tib = self.l1 - r.tibia_com  # tibia CoM from the ankle
        self.coms = [
            ank1 + [(sx, "v", e(0)), (sz - hp, "u", e(0))],
            ank1 + [(tib, "u", e(1))],
            [(-r.thigh_com, "u", e(2))],
            [(-r.thigh_com, "u", e(3))],
            ank2 + [(tib, "u", e(4))],
            ank2 + [(sx, "v", e(5)), (sz - hp, "u", e(5))],
            [(r.trunk_com, "u", e(6))],
        ]
        self.sole0 = ank1 + [(-hp, "u", e(0))]
        self.sole5 = ank2 + [(-hp, "u", e(5))]
        self.heel5 = ank2 + [(-self.lp, "v", e(5)), (-hp, "u", e(5))]
        self.toe5 = ank2 + [(self.Lp - self.lp, "v", e(5)), (-hp, "u", e(5))]


def _rel(terms, q):
    """Position (2,) [m] relative to the hip of a point given by link terms, and its
    Jacobian (2, 7) with respect to q."""
    pos = np.zeros(2)
    jac = np.zeros((2, 7))
    for c, kind, w in terms:
        a = float(w @ q)
        if kind == "u":
            pos += c * _u(a)
            jac += c * np.outer(-_v(a), w)  # du/da = -v
        else:
            pos += c * _v(a)
            jac += c * np.outer(_u(a), w)  # dv/da = u
    return pos, jac


# ---------------------------------------------------------------- inverse geometry


def _leg_local(m, k):
    """Hip minus ankle (2,) [m] in the tibia frame, for the knee angle k = thigh - tibia."""
    return m.l1p * np.array([0.0, 1.0]) + m.R * _u(m.wth * k) + m.l2p * _u(k)


def leg_inverse_geometry(m, d):
    """Tibia and thigh angles [rad] placing the hip at d = hip - ankle (2,) [m], knee bent
    forward (thigh - tibia = k in [0, pi]); out of reach, the closest posture (k = 0 or pi)
    and the distance [m] by which d is out of reach. Returns (tibia, thigh, out_of_reach)."""
    dist = math.hypot(d[0], d[1])
    far = float(np.linalg.norm(_leg_local(m, 0.0)))
    near = float(np.linalg.norm(_leg_local(m, math.pi)))
    oor = 0.0
    if dist >= far:
        oor, k = dist - far, 0.0
    elif dist <= near:
        oor, k = near - dist, math.pi
    elif m.R == 0.0:  # CK: closed form
        c = (dist * dist - m.l1**2 - m.l2**2) / (2.0 * m.l1 * m.l2)
        k = math.acos(min(1.0, max(-1.0, c)))
    else:  # RK: |local(k)| = dist, monotone in k on [0, pi]

        def f(k):
            loc = _leg_local(m, k)
            return loc @ loc - dist * dist

        k = brentq(f, 0.0, math.pi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    loc = _leg_local(m, k)
    tibia = math.atan2(-d[0], d[1]) - math.atan2(-loc[0], loc[1])
    return tibia, tibia + k, oor


# ---------------------------------------------------------------- free robot, impact


def ssp_hip(m, q, dq):
    """Hip position and velocity (2,), (2,) [m, m/s] with the support sole at the origin."""
    pos, jac = _rel(m.sole0, q)
    return -pos, -jac @ dq


def mass_matrix(m, q):
    """Mass matrix D (9, 9) of the free robot, X = [q0..q6, xH, zH] [kg, kg m, kg m^2]."""
    D = np.zeros((9, 9))
    for b, terms in enumerate(m.coms):
        _, jr = _rel(terms, q)
        J = np.hstack([jr, np.eye(2)])
        D += m.mass[b] * J.T @ J
        D[b, b] += m.inertia[b]
    return D


def impact(m, q, dq):
    """Landing of the swing foot flat at the end of the SSP, from the SSP state q, dq (7,).

    Solves [[D, -A^T], [A, 0]] [X+; I] = [D X-; 0] with A = d[x, z of O5, q5]/dX.
    Returns X+ (9,) [rad/s, m/s], impulse I = [Ix, Iz, My] [N s, N s, N m s] (My about the
    landing sole point) and the kinetic energy lost [J].
    """
    _, dh = ssp_hip(m, q, dq)
    xm = np.concatenate([dq, dh])
    D = mass_matrix(m, q)
    _, j5 = _rel(m.sole5, q)
    A = np.zeros((3, 9))
    A[:2, :7] = j5
    A[:2, 7:] = np.eye(2)
    A[2, 5] = 1.0
    kkt = np.zeros((12, 12))
    kkt[:9, :9] = D
    kkt[:9, 9:] = -A.T
    kkt[9:, :9] = A
    sol = np.linalg.solve(kkt, np.concatenate([D @ xm, np.zeros(3)]))
    xp, imp = sol[:9], sol[9:]
    loss = 0.5 * xm @ D @ xm - 0.5 * xp @ D @ xp
    return xp, imp, loss


# ---------------------------------------------------------------- gait, splines


def lobatto(n):
    """Composite Gauss-Lobatto rule on [0, 1/2] and [1/2, 1], n = 2 m - 1 nodes:
    nodes s (n,) and weights w (n,) summing to 1."""
    if n < 3 or n % 2 == 0:
        raise ValueError(f"n_samples must be odd and >= 3, got {n}")
    mh = (n + 1) // 2
    pm = np.polynomial.legendre.Legendre.basis(mh - 1)
    x = np.concatenate([[-1.0], np.sort(pm.deriv().roots().real), [1.0]])
    w = 2.0 / (mh * (mh - 1) * pm(x) ** 2)
    s = np.concatenate([(x[:-1] + 1) / 4, (x + 3) / 4])
    wt = np.concatenate([w[:-1] / 4, w / 4])
    wt[mh - 1] += w[0] / 4
    return s, wt


def _close(a0, a1, a2, b0, b1):
    """a3, b2, b3 making f (sum a_j s^j) and g (sum b_j (1-s)^j) C2 at s = 1/2."""
    h = 0.5
    M = np.array([[h**3, -(h**2), -(h**3)], [3 * h**2, 2 * h, 3 * h**2], [6 * h, -2.0, -6 * h]])
    rhs = np.array([b0 + b1 * h - a0 - a1 * h - a2 * h * h, -b1 - a1 - 2 * a2 * h, -2 * a2])
    return np.linalg.solve(M, rhs)


def build_step(m, p, speed):
    """The step defined by p (16,) at `speed` [m/s] (docs/model.md §6).

    Returns a dict: A, B (7, 4) spline coefficients of q on the two halves (q0 row zero),
    T [s] (clamped at T_MIN), L [m], out_of_reach [m], t_short (how far T was below
    T_MIN [s]), q_end, dq_end (7,) the pre-impact state, and the impact's (X+, I, loss).
    """
    p = np.asarray(p, dtype=float)
    T = float(p[15])
    t_short = max(0.0, T_MIN - T)
    T = max(T, T_MIN)
    L = max(speed, V_MIN) * T
    xh, zh = float(p[0]), float(p[1])
    q_start = np.zeros(7)
    q1, q2, o1 = leg_inverse_geometry(m, np.array([xh, zh - m.hp]))
    q4, q3, o2 = leg_inverse_geometry(m, np.array([xh + L, zh - m.hp]))
    q_start[1:5] = [q1, q2, q3, q4]
    q_start[6] = p[2]
    b0 = q_start[RELABEL]
    b1 = np.concatenate([[0.0], p[3:9]])
    a2 = np.concatenate([[0.0], p[9:15]])
    dq_end = -b1 / T
    xp, imp, loss = impact(m, b0, dq_end)
    a1 = T * xp[:7][RELABEL]
    a1[0] = 0.0
    A = np.zeros((7, 4))
    B = np.zeros((7, 4))
    for i in range(1, 7):
        a3, b2, b3 = _close(q_start[i], a1[i], a2[i], b0[i], b1[i])
        A[i] = [q_start[i], a1[i], a2[i], a3]
        B[i] = [b0[i], b1[i], b2, b3]
    return dict(
        A=A,
        B=B,
        T=T,
        L=L,
        out_of_reach=o1 + o2,
        t_short=t_short,
        q_end=b0,
        dq_end=dq_end,
        impact=(xp, imp, loss),
    )


def sample(step, s):
    """q, dq, ddq (7,) [rad, rad/s, rad/s^2] at normalised time s in [0, 1]."""
    T = step["T"]
    if s <= 0.5:
        c, x, sg = step["A"], s, 1.0
    else:
        c, x, sg = step["B"], 1.0 - s, -1.0
    q = c[:, 0] + x * (c[:, 1] + x * (c[:, 2] + x * c[:, 3]))
    dq = sg * (c[:, 1] + x * (2 * c[:, 2] + 3 * x * c[:, 3])) / T
    ddq = (2 * c[:, 2] + 6 * x * c[:, 3]) / T**2
    return q, dq, ddq


def _tv_half(c):
    """Total variation of c0 + c1 x + c2 x^2 + c3 x^3 over x in [0, 1/2]."""
    pts = [0.0, 0.5]
    d1, d2, d3 = c[1], 2 * c[2], 3 * c[3]
    if d3 != 0.0:
        disc = d2 * d2 - 4 * d3 * d1
        if disc > 0:
            sq = math.sqrt(disc)
            pts += [(-d2 - sq) / (2 * d3), (-d2 + sq) / (2 * d3)]
    elif d2 != 0.0:
        pts.append(-d1 / d2)
    pts = sorted(x for x in pts if 0.0 <= x <= 0.5)
    vals = [c[0] + x * (c[1] + x * (c[2] + x * c[3])) for x in pts]
    return sum(abs(b - a) for a, b in zip(vals[:-1], vals[1:], strict=False))


def total_variation(step):
    """Exact total variation (6,) [rad] of each joint angle theta_j over the step."""
    ta, tb = S_JOINT @ step["A"], S_JOINT @ step["B"]
    return np.array([_tv_half(ta[j]) + _tv_half(tb[j]) for j in range(6)])


def penalty(x):
    """exp(|x| - x) - 1 with the exponent clipped at EXP_CLIP (0 for x >= 0)."""
    return np.exp(np.minimum(np.abs(x) - x, EXP_CLIP)) - 1.0


def _traces(m, step, s, mu, clearance, limits=(0.0, 0.0, 2.0)):
    """At normalised time s: constraint traces (13,), torque (6,), wrench (3,), q, dq, ddq;
    limits = (hip_min, hip_max, the clearance envelope's power)."""
    q, dq, ddq = sample(step, s)
    tau, f = ssp_inverse_dynamics(m.r, q, dq, ddq)
    fx, fz, my = f
    zmp = my / fz
    hip, _ = ssp_hip(m, q, dq)
    heel = hip[1] + _rel(m.heel5, q)[0][1]
    toe = hip[1] + _rel(m.toe5, q)[0][1]
    hip_min, hip_max, power = limits
    env = clearance * (4 * s * (1 - s)) ** power
    psi = np.array(
        [
            fz,
            zmp + m.lp,
            (m.Lp - m.lp) - zmp,
            q[2] - q[1],
            q[3] - q[4],
            heel,
            toe,
            heel - env,
            toe - env,
            mu * fz - fx,
            mu * fz + fx,
            hip[1] - hip_min,
            hip_max - hip[1],
        ]
    )
    return psi, tau, f, q, dq, ddq


def end_conditions(m, step):
    """[dz/dt of the swing heel, toe at t = 0+, -dz/dt of heel, toe at t = T-] [m/s]
    (docs/model.md §7, end conditions): >= 0 when the foot neither leaves nor lands through
    the ground."""
    out = []
    for s, sign in ((0.0, 1.0), (1.0, -1.0)):
        q, dq, _ = sample(step, s)
        _, dhip = ssp_hip(m, q, dq)
        for point in (m.heel5, m.toe5):
            out.append(sign * (dhip[1] + (_rel(point, q)[1] @ dq)[1]))
    return np.array(out)


def evaluate(
    m,
    p,
    speed,
    n_samples=33,
    constraints="physical",
    dense=True,
    margin=0.0,
    step_length=0.0,
    hip_min=0.0,
    hip_max=0.0,
    clearance=CLEARANCE,
    clearance_power=2.0,
):
    """One gait's criterion, penalised criterion, traces and impact, like jaxgait.evaluate.

    m: a `Model`; p (16,); speed [m/s]; constraints "paper" or "physical"; margin >= 0
    tightens the constraints in the penalty only (SSP_SCALE, IMPACT_SCALE); step_length > 0
    [m] prescribes L = v T within +-STEP_BAND (two more end rows); hip_min, hip_max > 0
    [m] bound the hip's height (two SSP rows); clearance [m] and clearance_power shape
    the "physical" set's envelope clearance (4 s (1 - s))^power. Returns a dict
    with the fields of `jaxgait.Evaluation` (criterion, penalized, cost_of_transport [-],
    joule/coulomb/viscous/impact_loss_per_m [J/m], t [s], q/dq/ddq, torque [N m], force
    [N, N, N m], zmp [m], psi (N, 13), active (13,), psi_min, psi_min_dense, impact_psi (5,),
    impulse (3,), out_of_reach [m], step_length [m], period [s], feasible).
    """
    if constraints not in ("paper", "physical"):
        raise ValueError(f"constraints must be 'paper' or 'physical', got {constraints!r}")
    physical = constraints == "physical"
    step = build_step(m, p, speed)
    T, L = step["T"], step["L"]
    s_nodes, w = lobatto(n_samples)
    n = len(s_nodes)
    psi = np.zeros((n, len(SSP_NAMES)))
    lim = (hip_min, hip_max, clearance_power)
    torque = np.zeros((n, 6))
    force = np.zeros((n, 3))
    qs, dqs, ddqs = np.zeros((n, 7)), np.zeros((n, 7)), np.zeros((n, 7))
    for k, s in enumerate(s_nodes):
        psi[k], torque[k], force[k], qs[k], dqs[k], ddqs[k] = _traces(
            m, step, s, MU, clearance, lim
        )
    dtheta = dqs @ S_JOINT.T
    joule = T * float(w @ (torque**2 @ m.kj)) / L
    viscous = T * float(w @ (dtheta**2 @ m.fv)) / L
    coulomb = float(m.cs @ total_variation(step)) / L
    crit = joule + viscous + coulomb
    active = np.array([True] * 7 + [physical] * 4 + [hip_min > 0, hip_max > 0])
    xp, imp, loss = step["impact"]
    ix, iz, my = imp
    impact_psi = np.array([iz, MU * iz - ix, MU * iz + ix, my + m.lp * iz, (m.Lp - m.lp) * iz - my])
    shift = np.tile(margin * SSP_SCALE, (n, 1))
    shift[0, END_ZERO] = shift[-1, END_ZERO] = 0.0
    pen = T * float(w @ penalty((psi - shift)[:, active]).sum(axis=1)) / L
    if physical:
        pen += float(penalty(impact_psi - margin * IMPACT_SCALE).sum()) * T / L
    end_psi = np.concatenate(
        [end_conditions(m, step), [L - (step_length - STEP_BAND), step_length + STEP_BAND - L]]
    )
    end_on = np.array([True] * 4 + [step_length > 0] * 2)
    pen += float(penalty(end_psi - margin * END_SCALE)[end_on].sum()) * T / L
    ce = crit + K_PENALTY * pen
    oor = step["out_of_reach"]
    if oor > 0:
        ce += K_PENALTY * (1.0 + min(oor, GUARD))
    if step["t_short"] > 0:
        ce += K_PENALTY * (1.0 + min(step["t_short"], GUARD))
    ce = C_CAP if math.isnan(ce) else min(ce, C_CAP)
    psi_min = psi.min(axis=0)
    psi_min_dense = psi_min.copy()
    if dense:
        for s in np.linspace(0.0, 1.0, 8 * (n - 1) + 1):
            psi_min_dense = np.minimum(psi_min_dense, _traces(m, step, s, MU, clearance, lim)[0])
        psi_min_ends = np.min([_traces(m, step, s, MU, clearance, lim)[0] for s in END_POINTS], 0)
    else:
        psi_min_ends = psi_min
    feasible = bool(
        np.all(np.minimum(psi_min_dense, psi_min_ends)[active] >= FEAS_TOL)
        and np.all(end_psi[end_on] >= FEAS_TOL)
        and oor == 0.0
    )
    if physical:
        feasible = feasible and bool(np.all(impact_psi >= FEAS_TOL))
    return dict(
        criterion=crit,
        penalized=ce,
        cost_of_transport=crit / (m.total_mass * m.g),
        feasible=feasible,
        t=s_nodes * T,
        q=qs,
        dq=dqs,
        ddq=ddqs,
        torque=torque,
        force=force,
        zmp=force[:, 2] / force[:, 1],
        psi=psi,
        active=active,
        psi_min=psi_min,
        psi_min_dense=psi_min_dense,
        impact_psi=impact_psi,
        end_psi=end_psi,
        psi_min_ends=psi_min_ends,
        impulse=imp,
        impact_loss_per_m=loss / L,
        out_of_reach=oor,
        step_length=L,
        period=T,
        joule=joule,
        coulomb=coulomb,
        viscous=viscous,
    )


def penalized(m, p, speed, n_samples=33, constraints="physical", margin=0.0):
    """C_E [J/m] alone, without the dense resampling: the search objective."""
    return evaluate(m, p, speed, n_samples, constraints, dense=False, margin=margin)["penalized"]
