"""Plain NumPy versions of jaxgait's computations, as a user would write them without JAX:
one state (or one gait) at a time, Python loops over samples. Benchmarks time them
beside jaxgait in the same run."""

import numpy as np


def _u(a):
    return np.array([-np.sin(a), np.cos(a)])


def _v(a):
    return np.array([np.cos(a), np.sin(a)])


def _du(a):
    return -_v(a)


def _dv(a):
    return _u(a)


class NumpyRobot:
    """Plain floats taken from a jaxgait.Robot."""

    def __init__(self, robot):
        for name in robot.__dataclass_fields__:
            setattr(self, name, float(getattr(robot, name)))
        rs = self.r1 + self.r2
        self.w1 = self.r1 / rs if rs > 0 else 0.5
        self.w2 = 1.0 - self.w1
        self.m = np.array(
            [
                self.foot_mass,
                self.tibia_mass,
                self.thigh_mass,
                self.thigh_mass,
                self.tibia_mass,
                self.foot_mass,
                self.trunk_mass,
            ]
        )
        self.inertia = np.array(
            [
                self.foot_inertia,
                self.tibia_inertia,
                self.thigh_inertia,
                self.thigh_inertia,
                self.tibia_inertia,
                self.foot_inertia,
                self.trunk_inertia,
            ]
        )


def _terms(r):
    """For each CoM and the support sole point: list of (coef, kind, angle index) relative
    to the hip. Angle indices 0..6 are q, 7 is g1, 8 is g2."""
    R = r.r1 + r.r2
    l1p, l2p = r.tibia_length - r.r1, r.thigh_length - r.r2
    hp, sx, sz = r.ankle_height, r.foot_com_x, r.foot_com_z
    tib = r.tibia_length - r.tibia_com
    a1 = [(-l2p, "u", 2), (-R, "u", 7), (-l1p, "u", 1)]
    a2 = [(-l2p, "u", 3), (-R, "u", 8), (-l1p, "u", 4)]
    coms = [
        a1 + [(sx, "v", 0), (sz - hp, "u", 0)],
        a1 + [(tib, "u", 1)],
        [(-r.thigh_com, "u", 2)],
        [(-r.thigh_com, "u", 3)],
        a2 + [(tib, "u", 4)],
        a2 + [(sx, "v", 5), (sz - hp, "u", 5)],
        [(r.trunk_com, "u", 6)],
    ]
    sole0 = a1 + [(-hp, "u", 0)]
    return coms, sole0


def _angles(r, q):
    return np.concatenate([q, [r.w1 * q[1] + r.w2 * q[2], r.w1 * q[4] + r.w2 * q[3]]])


def _dang_dq(r):
    G = np.zeros((9, 7))
    G[:7, :7] = np.eye(7)
    G[7, 1], G[7, 2] = r.w1, r.w2
    G[8, 4], G[8, 3] = r.w1, r.w2
    return G


def _body_point(terms, ang, dang, ddang):
    acc = np.zeros(2)
    jac = np.zeros((2, 9))
    for c, kind, k in terms:
        a, w, al = ang[k], dang[k], ddang[k]
        if kind == "u":
            acc += c * (_du(a) * al - _u(a) * w * w)
            jac[:, k] += c * _du(a)
        else:
            acc += c * (_dv(a) * al - _v(a) * w * w)
            jac[:, k] += c * _dv(a)
    return acc, jac


def ssp_inverse_dynamics(r, q, dq, ddq):
    """Torques (6,) and [Fx, Fz, My] for one state; same equations as jaxgait."""
    G = _dang_dq(r)
    ang, dang, ddang = _angles(r, q), G @ dq, G @ ddq
    coms, sole0 = _terms(r)
    acc_sole, jac_sole = _body_point(sole0, ang, dang, ddang)
    ddhip = -acc_sole
    tau = np.zeros(9)
    for b, terms in enumerate(coms):
        acc, jac = _body_point(terms, ang, dang, ddang)
        f = r.m[b] * (acc + ddhip + np.array([0.0, r.gravity]))
        tau[:7] += (jac @ G).T @ f
        tau[7:] += f
        tau[b] += r.inertia[b] * ddq[b]
    fg = tau[7:] @ (jac_sole @ G)
    g5 = -tau[5]
    g4 = g5 - tau[4]
    g3 = g4 - tau[3]
    g2 = tau[6] - g3
    g1 = tau[2] + g2 - fg[2]
    g0 = tau[1] + g1 - fg[1]
    my = tau[0] + g0 - fg[0]
    return np.array([g0, g1, g2, g3, g4, g5]), np.array([tau[7], tau[8], my])
