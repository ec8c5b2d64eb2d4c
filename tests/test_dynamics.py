"""Sway dynamics (eqs. 10-11) against an independent Euler-Lagrange derivation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.model.dynamics import sway_accelerations
from jaxdp.model.kinematics import dh_chain, grapple_positions
from jaxdp.model.params import CraneParams

P = CraneParams()


def lagrangian(q, qd, s, sd, params):
    """L = T - V of the two point masses, the crane joints q(t) prescribed."""
    pos = lambda q_, s_: grapple_positions(q_, s_[0], s_[1], params)
    (p0, p1), (v0, v1) = jax.jvp(pos, (q, s), (qd, sd))
    T = 0.5 * params.m0 * v0 @ v0 + 0.5 * params.m * v1 @ v1
    V = params.g * (params.m0 * p0[2] + params.m * p1[2])
    return T - V


def damped_angles(q, s, params):
    """The angles the two dampers act on, from the geometry alone: th5's damper turns with
    the angle of the grapple's first link in the slew plane, measured from F_C1 (the paper,
    hinge_coupling 0) or from the boom's last link (a hinge fixed to the boom tip, coupling
    1), each angle read with atan2 from the link's direction (m0 from the boom tip) and the
    telescope's (the z axis of the DH chain's last frame, the general product); th6's damper
    turns with th6 relative to F_G5."""
    frames = dh_chain(q, params)
    tip, telescope = frames[-1][:3, 3], frames[-1][:3, 2]
    link = grapple_positions(q, s[0], s[1], params)[0] - tip
    radial = jnp.stack([jnp.cos(q[0]), jnp.sin(q[0]), jnp.zeros_like(q[0])])
    up = jnp.array([0.0, 0.0, 1.0])
    in_plane = lambda v: jnp.arctan2(v @ radial, -(v @ up))  # 0 hanging, + towards +x_C1
    return jnp.stack([in_plane(link) - params.hinge_coupling * in_plane(telescope), s[1]])


def euler_lagrange_accelerations(x, u, params):
    """Solve d/dt dL/dsd - dL/ds = Q for sdd, with d/dt expanded by the chain rule and the
    damping forces Q = -dD/dsd of the Rayleigh function D = (1/2) sum_i b_i (d/dt a_i)^2 of
    the `damped_angles` a."""
    q, qd = x[jnp.array([0, 2, 4, 6])], x[jnp.array([1, 3, 5, 7])]
    s, sd = x[jnp.array([8, 10])], x[jnp.array([9, 11])]
    dL_dsd = jax.grad(lagrangian, argnums=3)
    M = jax.jacfwd(dL_dsd, argnums=3)(q, qd, s, sd, params)

    def rayleigh(sd_):
        _, rates = jax.jvp(lambda q_, s_: damped_angles(q_, s_, params), (q, s), (qd, sd_))
        return 0.5 * jnp.array([params.b5, params.b6]) @ rates**2

    rhs = (
        jax.grad(lagrangian, argnums=2)(q, qd, s, sd, params)
        - jax.jacfwd(dL_dsd, argnums=2)(q, qd, s, sd, params) @ sd
        - jax.jacfwd(dL_dsd, argnums=0)(q, qd, s, sd, params) @ qd
        - jax.jacfwd(dL_dsd, argnums=1)(q, qd, s, sd, params) @ u
        - jax.grad(rayleigh)(sd)
    )
    return jnp.linalg.solve(M, rhs)


@pytest.mark.parametrize("hinge", ["paper", "physical"])
def test_eqs_10_11_equal_euler_lagrange(hinge):
    keys = jax.random.split(jax.random.PRNGKey(1), 40)
    params = P._replace(m=800.0, b5=150.0).with_hinge(hinge)
    assert params.hinge_coupling == {"paper": 0.0, "physical": 1.0}[hinge]
    for k in keys:
        k1, k2 = jax.random.split(k)
        x = 1.5 * jax.random.normal(k1, (12,))
        u = 2.0 * jax.random.normal(k2, (4,))
        paper = _paper_fn(x, u, params)
        lagr = _lagrange_fn(x, u, params)
        np.testing.assert_allclose(paper, lagr, rtol=1e-10, atol=1e-10)


# jitted, the parameters an argument: one compilation each for both hinges, instead of
# dispatching every operation of the second-order derivatives for each of the 40 states
_paper_fn = jax.jit(lambda x, u, p: jnp.stack(sway_accelerations(x, u, p)))
_lagrange_fn = jax.jit(euler_lagrange_accelerations)


def test_small_angle_pendulum_frequency():
    # Crane still: (m0 l0^2 + m l1'^2) th5'' = -(m0 l0 + m l1') g th5 - b5 th5', l1' = l1 + l2.
    fx, _ = jax.jacfwd(jaxdp.dynamics, argnums=(0, 1))(jnp.zeros(12), jnp.zeros(4), P)
    L = P.l1 + P.l2
    I5 = P.m0 * P.l0**2 + P.m * L**2
    np.testing.assert_allclose(fx[9, 8], -(P.m0 * P.l0 + P.m * L) * P.g / I5, rtol=1e-12)
    np.testing.assert_allclose(fx[9, 9], -P.b5 / I5, rtol=1e-12)
    # th6 swings about the second joint only: m l2^2 th6'' = -m l2 g th6 - b6 th6'.
    np.testing.assert_allclose(fx[11, 10], -P.g / P.l2, rtol=1e-12)
    np.testing.assert_allclose(fx[11, 11], -P.b6 / (P.m * P.l2**2), rtol=1e-12)


def test_energy_balance_with_crane_still():
    # With the crane still, mechanical energy falls at exactly the damping power
    # b5 th5'^2 + b6 th6'^2.
    x0 = jnp.zeros(12).at[8].set(0.5).at[10].set(-0.3).at[9].set(0.2)
    x0 = x0.at[0].set(0.4).at[2].set(0.3).at[4].set(-0.8).at[6].set(1.0)

    def energy(x):
        q, s, sd = x[jnp.array([0, 2, 4, 6])], x[jnp.array([8, 10])], x[jnp.array([9, 11])]
        return lagrangian(q, jnp.zeros(4), s, sd, P) + 2 * P.g * (
            P.m0 * grapple_positions(q, s[0], s[1], P)[0][2]
            + P.m * grapple_positions(q, s[0], s[1], P)[1][2]
        )

    xdot = jaxdp.dynamics(x0, jnp.zeros(4), P)
    dE = jax.jvp(energy, (x0,), (xdot,))[1]
    np.testing.assert_allclose(dE, -(P.b5 * x0[9] ** 2 + P.b6 * x0[11] ** 2), rtol=1e-10)


def test_jacobians_against_central_differences():
    x = jax.random.normal(jax.random.PRNGKey(3), (12,))
    u = jax.random.normal(jax.random.PRNGKey(4), (4,))
    fx, fu = jax.jacfwd(jaxdp.dynamics, argnums=(0, 1))(x, u, P)
    eps = 1e-6
    fd_x = np.stack(
        [(jaxdp.dynamics(x + eps * e, u, P) - jaxdp.dynamics(x - eps * e, u, P)) / (2 * eps)
         for e in jnp.eye(12)],
        axis=1,
    )
    fd_u = np.stack(
        [(jaxdp.dynamics(x, u + eps * e, P) - jaxdp.dynamics(x, u - eps * e, P)) / (2 * eps)
         for e in jnp.eye(4)],
        axis=1,
    )
    np.testing.assert_allclose(fx, fd_x, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(fu, fd_u, rtol=1e-6, atol=1e-6)


def test_dynamics_vmaps_over_payload_mass():
    x = jnp.zeros(12).at[8].set(0.2)
    u = jnp.array([0.3, -0.2, 0.1, 0.4])
    masses = jnp.array([495.0, 900.0, 1500.0])
    in_axes = jax.tree.map(lambda _: None, P)._replace(m=0)
    batched = jax.vmap(jaxdp.dynamics, in_axes=(None, None, in_axes))(x, u, P._replace(m=masses))
    loop = jnp.stack([jaxdp.dynamics(x, u, P._replace(m=m)) for m in masses])
    np.testing.assert_allclose(batched, loop, rtol=1e-13)
