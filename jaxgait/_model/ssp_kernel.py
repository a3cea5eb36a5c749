"""The single support's inverse dynamics at one sample, as scalar arithmetic: the kernel
of the batched programs' loops over a step's samples (the search objective and its
gradient, a batched `evaluate`'s sums, check grid and traces), with the step's landing
impact, swing-foot end velocities and the pieces `_runtime/form` routes here.

It computes what `_dynamics.ssp_point` computes from the same kinematic table
(`_kinematics._TERMS`), but term by term: each point's position and acceleration is the
short sum of its non-zero table entries, and every value is a scalar. Under `jax.vmap`
each scalar is an array over the batch, so a loop's body becomes one elementwise kernel
that XLA's CPU backend keeps in registers; the same arithmetic on small arrays (the
array form of `_model/kinematics`/`_model/dynamics`) stores each intermediate array and ran the
batched objective several times slower (benchmarks/bench_program.py measures both). The
price is program size: a sample is about 1,760 jaxpr equations (`_objective._integrand`)
against about 480 in array form. tests/test_ssp_kernel.py holds it equal to the array
form to rounding.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._runtime.form import array_form
from .._runtime.fusion import materialize
from . import dynamics as _dynamics
from .kinematics import _TERMS, COMS, G1, G2, LENGTHS, N_ANG, knee_weights
from .robot import Robot
from .trig import sincos


def point_table(robot: Robot) -> dict:
    """name -> ((angle k, "u" | "v", coefficient), ...): the non-zero entries of each
    point's row of the kinematic table (docs/model.md §2), each coefficient a scalar."""
    forms: dict = {}

    def coefficient(form):
        key = form.tobytes()
        if key not in forms:
            total = 0.0
            for j in np.flatnonzero(form):
                term = getattr(robot, LENGTHS[j])
                total = total + (term if form[j] == 1.0 else form[j] * term)
            forms[key] = total
        return forms[key]

    return {name: tuple((k, kind, coefficient(form)) for kind, k, form in terms)
            for name, terms in _TERMS}  # fmt: skip


def _angles(G, q):
    """The angle basis (9 scalars) from q (7 scalars) and the knee weights G = (w1, w2)."""
    w1, w2 = G
    qs = [q[i] for i in range(7)]
    return qs + [w1 * qs[1] + w2 * qs[2], w1 * qs[4] + w2 * qs[3]]


def _to_q(G, d_ang):
    """Chain rule: a row over the angle basis (9 entries, None = 0) -> over q (7)."""
    w1, w2 = G
    out = list(d_ang[:7])

    def add(i, x):
        out[i] = x if out[i] is None else out[i] + x

    if d_ang[G1] is not None:
        add(1, w1 * d_ang[G1])
        add(2, w2 * d_ang[G1])
    if d_ang[G2] is not None:
        add(4, w1 * d_ang[G2])
        add(3, w2 * d_ang[G2])
    return out


class _Trig:
    """sin and cos of the angle basis (lists of scalars), and their negations, each
    negated once where first asked for. NOTE: one sincos per angle: the 9 angles as one
    array, sliced back into scalars, ran the batched objective 1.7x slower."""

    def __init__(self, ang):
        sc = [sincos(a) for a in ang]
        self.s, self.c = [x[0] for x in sc], [x[1] for x in sc]
        self._neg: dict = {}

    def neg(self, which: str, k: int):
        key = (which, k)
        if key not in self._neg:
            self._neg[key] = -(self.s if which == "s" else self.c)[k]
        return self._neg[key]


def _unit(trig, k, kind):
    """(x, z) of u(ang_k) or v(ang_k), and of its derivative d/dang_k."""
    s, c = trig.s[k], trig.c[k]
    if kind == "u":  # u = (-s, c), u' = -v = (-c, -s)
        return (trig.neg("s", k), c), (trig.neg("c", k), trig.neg("s", k))
    return (c, s), (trig.neg("s", k), c)  # v = (c, s), v' = u


def _kin_point(terms, trig, dang, ddang, pos=True, acc=True):
    """pos and acc (each an (x, z) pair of scalars, or None where not asked for) of one
    point relative to the hip, term by term."""
    px = pz = ax = az = 0.0
    for k, kind, coef in terms:
        (ex, ez), (dx, dz) = _unit(trig, k, kind)
        w, al = dang[k], ddang[k]
        if pos:
            px, pz = px + coef * ex, pz + coef * ez
        if acc:
            cw2 = coef * w * w
            # d2/dt2 e(ang) = e'(ang) ddang - e(ang) dang^2  (e'' = -e for u and v)
            ax, az = ax + coef * al * dx - cw2 * ex, az + coef * al * dz - cw2 * ez
    return (px, pz) if pos else None, (ax, az) if acc else None


def _jacobian_rows(terms, trig, G):
    """d(point - hip)/dq as two rows (x, z) of 7 entries each (None = 0)."""
    jx, jz = [None] * N_ANG, [None] * N_ANG
    for k, kind, coef in terms:
        _, (dx, dz) = _unit(trig, k, kind)
        jx[k] = coef * dx if jx[k] is None else jx[k] + coef * dx
        jz[k] = coef * dz if jz[k] is None else jz[k] + coef * dz
    return _to_q(G, jx), _to_q(G, jz)


def _masses(robot):
    r = robot
    m = (r.foot_mass, r.tibia_mass, r.thigh_mass, r.thigh_mass, r.tibia_mass, r.foot_mass,
         r.trunk_mass)  # fmt: skip
    i = (r.foot_inertia, r.tibia_inertia, r.thigh_inertia, r.thigh_inertia, r.tibia_inertia,
         r.foot_inertia, r.trunk_inertia)  # fmt: skip
    return m, i


def _generalized_forces(robot, table, G, trig, dang, ddang, ddq, ddhip):
    """tau = D ddX + H + Q (9 scalars) from the bodies' CoM accelerations:
    tau_ang_k = sum_b m_b (a_b + g e_z) . d(CoM_b)/d ang_k, then the chain rule to q."""
    m, inertia = _masses(robot)
    tau_ang = [None] * N_ANG
    fx_tot = fz_tot = 0.0
    for b, name in enumerate(COMS):
        _, (ax, az) = _kin_point(table[name], trig, dang, ddang, pos=False)
        fx = m[b] * (ax + ddhip[0])
        fz = m[b] * (az + ddhip[1] + robot.gravity)
        fx_tot, fz_tot = fx_tot + fx, fz_tot + fz
        for k, kind, coef in table[name]:
            _, (dx, dz) = _unit(trig, k, kind)
            t = coef * (dx * fx + dz * fz)
            tau_ang[k] = t if tau_ang[k] is None else tau_ang[k] + t
    tau_q = [t + inertia[i] * ddq[i] for i, t in enumerate(_to_q(G, tau_ang))]
    return tau_q + [fx_tot, fz_tot]


def _back_substitute(tau, jac_sole):
    """Solve tau = S^T Gamma + A^T F for Gamma (6) and F (3), A the support-foot Jacobian:
    the constant maps `_dynamics._BACK_TAU`, `_BACK_F` (entries 0 and +-1) applied term
    by term."""
    fx, fz = tau[7], tau[8]
    jx, jz = jac_sole
    fg = [fx * a + fz * b for a, b in zip(jx[:3], jz[:3], strict=True)]  # (A^T F)_q0..2
    out = []
    for row_t, row_f in zip(_dynamics._BACK_TAU, _dynamics._BACK_F, strict=True):
        v = 0.0
        for coef, x in zip(np.concatenate([row_t, row_f]), list(tau[:7]) + fg, strict=True):
            if coef:
                v = v + x if coef > 0 else v - x
        out.append(v)
    return out[:6], [fx, fz, out[6]]


def ssp_point(robot, table, G, q, dq, ddq, names=("heel5", "toe5")):
    """SSP inverse dynamics as lists of scalars: torques (6), [Fx, Fz, My] (3), and the
    absolute (x, z) of the named points ("hip": the hip joint H); `table` =
    point_table(robot), G = its knee weights; q, dq, ddq: 7 scalars each (q0's may be
    Python zeros)."""
    trig = _Trig(_angles(G, q))
    dang, ddang = _angles(G, dq), _angles(G, ddq)
    (px, pz), (ax, az) = _kin_point(table["sole0"], trig, dang, ddang)
    hip, ddhip = (-px, -pz), (-ax, -az)  # O0 is fixed at the origin
    tau = _generalized_forces(robot, table, G, trig, dang, ddang, ddq, ddhip)
    jx, jz = _jacobian_rows(table["sole0"], trig, G)
    torque, force = _back_substitute(tau, (jx, jz))
    pos = [(0.0, 0.0) if n == "hip" else _kin_point(table[n], trig, dang, ddang, acc=False)[0]
           for n in names]  # fmt: skip
    return torque, force, [(hip[0] + x, hip[1] + y) for x, y in pos]


_FREE = (0, 1, 2, 3, 4, 6)  # the angles left free once the landing foot 5 is at rest


def _ldl_solve(M, b):
    """Solve M x = b for a symmetric positive definite M (nested lists of scalars) by
    L D L^T with one reciprocal per pivot (no square roots)."""
    n = len(M)
    L = [[None] * n for _ in range(n)]
    d, inv = [None] * n, [None] * n
    for j in range(n):
        d[j] = M[j][j] - sum((L[j][k] * L[j][k] * d[k] for k in range(j)), 0.0)
        inv[j] = 1.0 / jnp.maximum(d[j], 1e-300)
        for i in range(j + 1, n):
            L[i][j] = (M[i][j] - sum((L[i][k] * L[j][k] * d[k] for k in range(j)), 0.0)) * inv[j]
    y = [None] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), 0.0)
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] * inv[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), 0.0)
    return x


def _row(r):
    return [0.0 if e is None else e for e in r]


@jax.custom_jvp
def impact_scalar(robot, q, dq):
    """`_dynamics.impact` term by term (lists of scalars): the form batched programs use."""
    # NOTE: the reduced 6 x 6 system of `_dynamics._impact`. After landing, foot 5 is
    # at rest: dq5+ = 0 and the hip moves with vH+ = -J5 dq+ (J5 = d(O5 - H)/dq), so
    # dX+ = N nu for the free rates nu. N^T A^T = 0, hence N^T D N nu = N^T D dX-: a 6 x 6
    # system whose matrix is the mass matrix of the chain pivoting on O5 (CoM Jacobians
    # relative to O5) and whose right side is the pre-impact momentum about it. The
    # impulse is read off rows xH, zH and q5 of D (dX+ - dX-) = A^T I (A's columns for
    # xH, zH are the identity), with no further solve.
    table, G = point_table(robot), knee_weights(robot)
    m, inertia = _masses(robot)
    trig = _Trig(_angles(G, [q[i] for i in range(7)]))
    trig.s, trig.c = [materialize(x) for x in trig.s], [materialize(x) for x in trig.c]
    j5 = [_row(r) for r in _jacobian_rows(table["sole5"], trig, G)]
    j0 = [_row(r) for r in _jacobian_rows(table["sole0"], trig, G)]
    nq = len(_FREE)
    jac = [[_row(r) for r in _jacobian_rows(table[name], trig, G)] for name in COMS]
    rel, v_minus = [], []
    for jb in jac:
        rel.append([[jb[a][k] - j5[a][k] for k in _FREE] for a in range(2)])
        # pre-impact CoM velocity: the support sole O0 is at rest
        v_minus.append([sum((jb[a][k] - j0[a][k]) * dq[k] for k in range(7)) for a in range(2)])
    M = [[None] * nq for _ in range(nq)]
    for i in range(nq):
        for j in range(i, nq):
            e = sum(m[b] * (rel[b][0][i] * rel[b][0][j] + rel[b][1][i] * rel[b][1][j])
                    for b in range(7))  # fmt: skip
            if i == j:
                e = e + inertia[_FREE[i]]  # body k turns with q_k (BODY_ANGLE)
            M[i][j] = M[j][i] = e
    rhs = [
        sum(m[b] * (rel[b][0][i] * v_minus[b][0] + rel[b][1][i] * v_minus[b][1]) for b in range(7))
        + inertia[_FREE[i]] * dq[_FREE[i]]
        for i in range(nq)
    ]
    nu = [materialize(x) for x in _ldl_solve(M, rhs)]
    z = jnp.zeros_like(q[0])
    dq_plus = [z] * 7
    for i, k in enumerate(_FREE):
        dq_plus[k] = nu[i]
    v_plus = [[sum(rel[b][a][i] * nu[i] for i in range(nq)) for a in range(2)] for b in range(7)]
    ix = sum(m[b] * (v_plus[b][0] - v_minus[b][0]) for b in range(7))
    iz = sum(m[b] * (v_plus[b][1] - v_minus[b][1]) for b in range(7))
    # row q5 of D (dX+ - dX-): only foot 5's CoM moves with q5
    jf5 = jac[5]
    row5 = m[5] * (jf5[0][5] * (v_plus[5][0] - v_minus[5][0])
                   + jf5[1][5] * (v_plus[5][1] - v_minus[5][1])) - inertia[5] * dq[5]  # fmt: skip
    my = row5 - j5[0][5] * ix - j5[1][5] * iz
    ke_minus = sum(m[b] * (v_minus[b][0] ** 2 + v_minus[b][1] ** 2) + inertia[b] * dq[b] ** 2
                   for b in range(7))  # fmt: skip
    ke_plus = sum(m[b] * (v_plus[b][0] ** 2 + v_plus[b][1] ** 2) for b in range(7)) + sum(
        inertia[k] * dq_plus[k] ** 2 for k in _FREE
    )
    # the hip's velocity after landing: vH+ = -J5 dq+
    vh = [-sum(j5[a][k] * dq_plus[k] for k in range(7)) for a in range(2)]
    return _dynamics.Impact(
        dX=jnp.stack([z + e for e in dq_plus + vh]),
        impulse=jnp.stack([ix, iz, my]),
        kinetic_energy_loss=0.5 * (ke_minus - ke_plus),
    )


def _mass_entries(robot, table, G, trig):
    """D(X) as 9 x 9 nested lists of scalars: sum_b m_b J_b^T J_b + I_b e_b e_b^T, J_b the
    CoM Jacobian over [q0..q6, xH, zH] (its xH, zH columns are the identity)."""
    m, inertia = _masses(robot)
    D = [[0.0] * 9 for _ in range(9)]
    for b, name in enumerate(COMS):
        jx, jz = _jacobian_rows(table[name], trig, G)
        jx, jz = list(jx) + [1.0, None], list(jz) + [None, 1.0]
        for i in range(9):
            for j in range(i, 9):
                t = None
                if jx[i] is not None and jx[j] is not None:
                    t = jx[i] * jx[j]
                if jz[i] is not None and jz[j] is not None:
                    t = jz[i] * jz[j] if t is None else t + jz[i] * jz[j]
                if t is not None:
                    D[i][j] = D[i][j] + m[b] * t
    for b in range(7):  # body b turns with q_b
        D[b][b] = D[b][b] + inertia[b]
    for i in range(9):
        for j in range(i):
            D[i][j] = D[j][i]
    return D


def _velocity(terms, trig, dang):
    """(x, z) velocity of one point relative to the hip, term by term."""
    vx = vz = 0.0
    for k, kind, coef in terms:
        _, (dx, dz) = _unit(trig, k, kind)
        vx, vz = vx + coef * dang[k] * dx, vz + coef * dang[k] * dz
    return vx, vz


def _impact_kkt_scalar(robot, q, dq):
    """`_dynamics._impact_kkt` with D, A and dX- assembled from scalars (the derivative
    of `impact_scalar`; assembled from arrays, the batched gradient ran slower)."""
    table, G = point_table(robot), knee_weights(robot)
    qs, dqs = [q[i] for i in range(7)], [dq[i] for i in range(7)]
    trig, dang = _Trig(_angles(G, qs)), _angles(G, dqs)
    vx, vz = _velocity(table["sole0"], trig, dang)
    jx, jz = _jacobian_rows(table["sole5"], trig, G)
    rows = [list(jx) + [1.0, None], list(jz) + [None, 1.0], [None] * 5 + [1.0] + [None] * 3]
    z = jnp.zeros_like(q[0])
    D = jnp.stack([jnp.stack([z + e for e in row])
                   for row in _mass_entries(robot, table, G, trig)])  # fmt: skip
    A = jnp.stack([jnp.stack([z + (0.0 if e is None else e) for e in r]) for r in rows])
    dXm = jnp.stack([z + e for e in dqs + [-vx, -vz]])
    return _dynamics.impact_from_kkt(D, A, dXm)


@impact_scalar.defjvp
def _impact_scalar_jvp(primals, tangents):
    """The derivative from the 12 x 12 KKT form: reverse mode through the unrolled
    factorisation made XLA recompute it per output."""
    _, tan = jax.jvp(_impact_kkt_scalar, primals, tangents)
    return impact_scalar(*primals), tan


def sample_table(robot: Robot):
    """What `sample_dynamics` reads of the robot, computed once per step: the array form's
    `Bodies` while an array-form program is traced (`_runtime/form`), else the scalar table and
    the knee weights."""
    if array_form():
        return _dynamics.ssp_model(robot), None
    return point_table(robot), knee_weights(robot)


def _as_array(v):
    """7 scalars (a list, Python zeros allowed) as an array (7,); an array as it is."""
    return v if isinstance(v, jax.Array) else jnp.stack([jnp.asarray(x, float) for x in v])


def sample_dynamics(robot, table, G, q, dq, ddq):
    """SSP inverse dynamics at one sample in the form being traced: torques (6), the
    wrench [Fx, Fz, My] (3) and the heights of the swing heel, the swing toe and the hip
    (3), each indexable by position; q, dq, ddq: 7 scalars each (Python zeros allowed),
    `table, G` from `sample_table`."""
    if array_form():
        q, dq, ddq = (_as_array(v) for v in (q, dq, ddq))
        return _dynamics.ssp_point(table, q, dq, ddq)
    names = ("heel5", "toe5", "hip")
    torque, force, ((_, heel), (_, toe), (_, hip)) = ssp_point(robot, table, G, q, dq, ddq, names)
    return torque, force, (heel, toe, hip)


def step_impact(robot, q, dq):
    """The landing impact in the form being traced (`_dynamics._impact` or
    `impact_scalar`)."""
    return _dynamics._impact(robot, q, dq) if array_form() else impact_scalar(robot, q, dq)


def end_velocities_scalar(robot, a, b, inv_T):
    """The swing heel's and toe's vertical velocities relative to the support sole at
    t = 0+ and t = T- [m/s] (heel_0, toe_0, heel_T, toe_T), term by term."""
    table, G = point_table(robot), knee_weights(robot)
    out = []
    for c, sign in ((a, 1.0), (b, -1.0)):
        rows = [jnp.unstack(r) for r in jnp.unstack(c)]
        q, dq = [r[0] for r in rows], [sign * r[1] * inv_T for r in rows]
        trig, dang = _Trig(_angles(G, q)), _angles(G, dq)
        vz = {n: _velocity(table[n], trig, dang)[1] for n in ("sole0", "heel5", "toe5")}
        out += [vz["heel5"] - vz["sole0"], vz["toe5"] - vz["sole0"]]
    return out


@jax.jit
def _ssp_inverse_dynamics_scalar(robot, q, dq, ddq):
    torque, force, _ = ssp_point(robot, point_table(robot), knee_weights(robot), q, dq, ddq)
    force = jnp.stack(force)
    return _dynamics.SSPWrench(jnp.stack(torque), force, _dynamics._safe_div(force[2], force[1]))


def ssp_inverse_dynamics(robot: Robot, q, dq, ddq) -> _dynamics.SSPWrench:
    """Joint torques and ground wrench in the single-support phase (docs/model.md §5).

    q, dq, ddq (7,): absolute angles [rad] and their time derivatives, with the support
    foot flat and at rest (q[0] = dq[0] = ddq[0] = 0) and its sole point O0 at the origin.
    One state (vmap for batches: batched, it runs the scalar kernel, docs/dynamics.md)."""
    args = (q, dq, ddq)
    if array_form() or not any(isinstance(x, jax.core.Tracer) for x in args):
        return _dynamics.ssp_inverse_dynamics(robot, q, dq, ddq)
    _dynamics.check_single(robot)
    q, dq, ddq = (_dynamics._vec(n, x, 7) for n, x in zip(("q", "dq", "ddq"), args, strict=True))
    return _ssp_inverse_dynamics_scalar(robot, q, dq, ddq)


ssp_inverse_dynamics._cache_size = _dynamics.ssp_inverse_dynamics._cache_size
