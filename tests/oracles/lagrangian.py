"""A second, deliberately slow implementation of the dynamics, for tests only.

Positions are written straight from docs/model.md §2 (no coefficient tables), the
Lagrangian L = T - V is differentiated by JAX autodiff, and every system is solved with
a dense linear solve. Nothing here is shared with jaxgait's production code except the
Robot parameters.
"""

import jax
import jax.numpy as jnp


def u(a):
    return jnp.array([-jnp.sin(a), jnp.cos(a)])


def v(a):
    return jnp.array([jnp.cos(a), jnp.sin(a)])


def bar_weights(r):
    s = r.r1 + r.r2
    w1 = jnp.where(s > 0, r.r1 / jnp.where(s > 0, s, 1.0), 0.5)
    return w1, 1.0 - w1


def body_frames(r, X):
    """CoM positions (7, 2), body angles (7,), and the landing/support sole points."""
    q = X[:7]
    H = X[7:9]
    w1, w2 = bar_weights(r)
    R = r.r1 + r.r2
    l1p = r.tibia_length - r.r1
    l2p = r.thigh_length - r.r2
    g1 = w1 * q[1] + w2 * q[2]
    g2 = w1 * q[4] + w2 * q[3]
    # support leg, from the hip down
    C2 = H - l2p * u(q[2])
    C1 = C2 - R * u(g1)
    A1 = C1 - l1p * u(q[1])
    # swing leg
    C2s = H - l2p * u(q[3])
    C1s = C2s - R * u(g2)
    A2 = C1s - l1p * u(q[4])

    def foot_point(A, a, x, z):  # point (x, z) of the foot frame with origin at the ankle
        return A + x * v(a) + z * u(a)

    hp = r.ankle_height
    coms = jnp.stack(
        [
            foot_point(A1, q[0], r.foot_com_x, r.foot_com_z - hp),
            A1 + (r.tibia_length - r.tibia_com) * u(q[1]),
            H - r.thigh_com * u(q[2]),
            H - r.thigh_com * u(q[3]),
            A2 + (r.tibia_length - r.tibia_com) * u(q[4]),
            foot_point(A2, q[5], r.foot_com_x, r.foot_com_z - hp),
            H + r.trunk_com * u(q[6]),
        ]
    )
    sole0 = foot_point(A1, q[0], 0.0, -hp)
    sole5 = foot_point(A2, q[5], 0.0, -hp)
    heel5 = foot_point(A2, q[5], -r.heel_to_ankle, -hp)
    toe5 = foot_point(A2, q[5], r.foot_length - r.heel_to_ankle, -hp)
    return coms, q, dict(sole0=sole0, sole5=sole5, heel5=heel5, toe5=toe5, A1=A1, A2=A2, H=H)


def masses(r):
    m = jnp.stack(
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
    i = jnp.stack(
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
    return m, i


def kinetic(r, X, dX):
    m, inertia = masses(r)
    _, jvp = jax.jvp(lambda x: body_frames(r, x)[0], (X,), (dX,))
    return 0.5 * jnp.sum(m * jnp.sum(jvp**2, axis=1)) + 0.5 * jnp.sum(inertia * dX[:7] ** 2)


def potential(r, X):
    m, _ = masses(r)
    return jnp.sum(m * r.gravity * body_frames(r, X)[0][:, 1])


@jax.jit
def D(r, X):
    return jax.hessian(lambda dX: kinetic(r, X, dX))(jnp.zeros(9))


@jax.jit
def Q(r, X):
    return jax.grad(lambda x: potential(r, x))(X)


@jax.jit
def H(r, X, dX):
    """Coriolis/centrifugal terms d/dt(dT/ddX) - dT/dX minus D ddX."""
    dTdv = lambda x, v_: jax.grad(kinetic, argnums=2)(r, x, v_)
    # d/dt (dT/ddX) = (d/dX dT/ddX) dX + D ddX
    mixed = jax.jacfwd(dTdv, argnums=0)(X, dX) @ dX
    return mixed - jax.grad(kinetic, argnums=1)(r, X, dX)


def S():
    s = jnp.zeros((6, 9))
    pairs = [(1, 0), (2, 1), (6, 2), (6, 3), (3, 4), (4, 5)]
    for j, (a, b) in enumerate(pairs):
        s = s.at[j, a].add(1.0).at[j, b].add(-1.0)
    return s


def ssp_state(r, q, dq, ddq):
    """xH, zH and their derivatives with the support sole point fixed at the origin."""
    rel = lambda qq: body_frames(r, jnp.concatenate([qq, jnp.zeros(2)]))[2]["sole0"]
    hip = -rel(q)
    dhip = -jax.jvp(rel, (q,), (dq,))[1]
    # second derivative: d/dt (J dq) = J ddq + (dJ/dt) dq
    Jdq = lambda qq, dqq: jax.jvp(rel, (qq,), (dqq,))[1]
    ddhip = -(Jdq(q, ddq) + jax.jvp(lambda qq: Jdq(qq, dq), (q,), (dq,))[1])
    cat = jnp.concatenate
    return cat([q, hip]), cat([dq, dhip]), cat([ddq, ddhip])


@jax.jit
def inverse_dynamics(r, q, dq, ddq):
    """Gamma (6), F = [Fx, Fz, My] at O0, by a 9 x 9 dense solve."""
    X, dX, ddX = ssp_state(r, q, dq, ddq)
    tau = D(r, X) @ ddX + H(r, X, dX) + Q(r, X)
    A = jax.jacfwd(lambda x: jnp.concatenate([body_frames(r, x)[2]["sole0"], x[:1]]))(X)
    M = jnp.concatenate([S().T, A.T], axis=1)
    sol = jnp.linalg.solve(M, tau)
    return sol[:6], sol[6:]


@jax.jit
def impact(r, q, dq):
    X, dX, _ = ssp_state(r, q, dq, jnp.zeros(7))
    Dm = D(r, X)
    A = jax.jacfwd(lambda x: jnp.concatenate([body_frames(r, x)[2]["sole5"], x[5:6]]))(X)
    # minimise kinetic energy change subject to the landing constraint, via the KKT system
    top = jnp.concatenate([Dm, -A.T], axis=1)
    bot = jnp.concatenate([A, jnp.zeros((3, 3))], axis=1)
    sol = jnp.linalg.solve(jnp.concatenate([top, bot]), jnp.concatenate([Dm @ dX, jnp.zeros(3)]))
    return sol[:9], sol[9:]
