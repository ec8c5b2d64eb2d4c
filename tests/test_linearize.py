"""Discrete linearizations A_k, B_k (eq. 35 and the RK4 step) against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.integrate import euler_step, rk4_step
from jaxdp.planning.linearize import linearize, step_jacobians, structured_step_jacobians

P = jaxdp.CraneParams()


@pytest.mark.parametrize("discretization, step", [("euler", euler_step), ("rk4", rk4_step),
                                                 ("rk4-structured", rk4_step)])
def test_discrete_jacobians_match_central_differences(discretization, step):
    m = jaxdp.maneuver("C")
    us, xs = jaxdp.plan_quintic(m, P, steps=10)
    h = m.tf / 10
    A, B = linearize(xs, us, h, P, discretization)
    eps = 1e-6
    for k in (0, 4, 9):
        F = lambda x, u: step(x, u, h, P)
        dx = lambda e: (F(xs[k] + eps * e, us[k]) - F(xs[k] - eps * e, us[k])) / (2 * eps)
        du = lambda e: (F(xs[k], us[k] + eps * e) - F(xs[k], us[k] - eps * e)) / (2 * eps)
        fd_A = np.stack([dx(e) for e in jnp.eye(12)], 1)
        fd_B = np.stack([du(e) for e in jnp.eye(4)], 1)
        np.testing.assert_allclose(A[k], fd_A, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(B[k], fd_B, rtol=1e-6, atol=1e-8)


def test_euler_is_eq_35():
    x = jax.random.normal(jax.random.PRNGKey(0), (1, 12))
    u = jax.random.normal(jax.random.PRNGKey(1), (1, 4))
    A, B = linearize(x, u, 0.01, P, "euler")
    fx, fu = jax.jacfwd(jaxdp.dynamics, argnums=(0, 1))(x[0], u[0], P)
    np.testing.assert_allclose(A[0], np.eye(12) + 0.01 * fx, rtol=1e-14)
    np.testing.assert_allclose(B[0], 0.01 * fu, rtol=1e-14)


def test_unknown_discretization():
    with pytest.raises(ValueError, match="discretization must be one of"):
        linearize(jnp.zeros((2, 12)), jnp.zeros((1, 4)), 0.1, P, "midpoint")


@pytest.mark.parametrize("hinge", ["paper", "physical"])
@pytest.mark.parametrize("substeps", [1, 3])
def test_structured_jacobians_equal_jacfwd_of_the_rk4_step(hinge, substeps):
    params = P.with_hinge(hinge)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    xs = jax.random.normal(keys[0], (16, 12)) * 0.6  # far from the hanging pose, fast sway
    us = jax.random.normal(keys[1], (16, 4))
    jac = lambda f: jax.vmap(lambda x, u: f(x, u, 0.02, params, substeps=substeps))(xs, us)
    A0, B0 = jac(step_jacobians)
    A1, B1 = jac(structured_step_jacobians)
    np.testing.assert_allclose(A1, A0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(B1, B0, rtol=0, atol=1e-13)
    # ... and a loop gives what vmap does
    A2, B2 = structured_step_jacobians(xs[5], us[5], 0.02, params, substeps=substeps)
    np.testing.assert_allclose(A2, A1[5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(B2, B1[5], rtol=0, atol=1e-15)


def test_plans_with_structured_jacobians_equal_the_autodiff_ones():
    m = jaxdp.maneuver("B")
    for method in ("lnt", "iterated"):
        plans = [jaxdp.plan(m, P, jaxdp.PlannerConfig(steps=60, method=method, discretization=d))
                 for d in ("rk4", "rk4-structured")]
        np.testing.assert_allclose(plans[1].us, plans[0].us, rtol=0, atol=1e-9)
