"""The closed-form (Gramian) solution of the planner's LQ problem (jaxdp.planning.lq.gramian)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.model.maneuvers import goal_state
from jaxdp.planning.linearize import linearize
from jaxdp.planning.lq.gramian import solve_terminal_lq, solve_terminal_lq_fused, suffix_products
from jaxdp.planning.lq.riccati import LQProblem, rollout_lq, solve_lq
from jaxdp.planning.planner import PlannerConfig, _nominal

NX, NU, N = 6, 2, 25


def _random_problem(seed):
    rng = np.random.default_rng(seed)
    A = np.eye(NX)[None] + 0.1 * rng.standard_normal((N, NX, NX))
    B = 0.2 * rng.standard_normal((N, NX, NU))
    d = rng.standard_normal((N, NU))
    e = rng.standard_normal(NX)
    z0 = rng.standard_normal(NX)
    return A, B, d, e, z0


def _dense_solution(A, B, d, e, z0, w, p):
    """Stack z_N = M v + c and solve the normal equations of the quadratic directly."""
    M = np.zeros((NX, N * NU))
    phi = np.eye(NX)
    for k in range(N - 1, -1, -1):
        M[:, k * NU:(k + 1) * NU] = phi @ B[k]
        phi = phi @ A[k]
    c = phi @ z0
    lhs = w * np.eye(N * NU) + p * M.T @ M
    rhs = -w * d.reshape(-1) - p * M.T @ (c + e)
    return np.linalg.solve(lhs, rhs).reshape(N, NU)


@pytest.mark.parametrize("parallel", [False, True])
def test_gramian_equals_dense_solve_and_riccati(parallel):
    A, B, d, e, z0 = _random_problem(0)
    w, p = 0.3, 50.0
    sol = solve_terminal_lq(*map(jnp.asarray, (A, B, d, e)), w, p, jnp.asarray(z0), parallel)
    np.testing.assert_allclose(sol.v, _dense_solution(A, B, d, e, z0, w, p), rtol=1e-9,
                               atol=1e-11)
    # The DP of eqs. 19-22 on the same problem, rolled out from z0.
    prob = LQProblem(
        A=A, B=B, c=np.zeros((N, NX)), Q=np.zeros((N, NX, NX)), R=np.zeros((N, NX, NU)),
        S=np.broadcast_to(w * np.eye(NU), (N, NU, NU)), y=np.zeros((N, NX)), z=w * d,
        eta=0.5 * w * np.sum(d**2, -1), QN=p * np.eye(NX), yN=p * e, etaN=0.5 * p * e @ e,
    )
    prob = jax.tree.map(jnp.asarray, prob)
    zs, v = rollout_lq(solve_lq(prob), prob, jnp.asarray(z0))
    np.testing.assert_allclose(sol.v, v, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(sol.z_terminal, zs[-1], rtol=1e-9, atol=1e-11)


def test_fused_gramian_equals_dense_solve():
    """A_k, B_k formed inside the suffix-product scan (here looked up from the step's
    linearization point, x_k = k) give the dense solution as well."""
    A, B, d, e, z0 = _random_problem(2)
    w, p = 0.7, 20.0
    xs = jnp.arange(N + 1, dtype=jnp.float64)[:, None] * jnp.ones((1, NX))
    jac = lambda x, u: (jnp.asarray(A)[x[0].astype(int)], jnp.asarray(B)[x[0].astype(int)])
    sol = solve_terminal_lq_fused(jac, xs, jnp.zeros((N, NU)), jnp.asarray(d), jnp.asarray(e),
                                  w, p, jnp.asarray(z0))
    np.testing.assert_allclose(sol.v, _dense_solution(A, B, d, e, z0, w, p), rtol=1e-9,
                               atol=1e-11)
    ref = solve_terminal_lq(*map(jnp.asarray, (A, B, d, e)), w, p, jnp.asarray(z0))
    np.testing.assert_allclose(sol.gramian, ref.gramian, rtol=1e-12, atol=1e-12)


def test_suffix_products_parallel_equals_sequential_and_loop():
    A = jnp.asarray(_random_problem(1)[0])
    seq, par = suffix_products(A), suffix_products(A, parallel=True)
    phi = np.eye(NX)
    for k in range(N - 1, -2, -1):  # Phi_k = A_{N-1} ... A_{k+1}
        np.testing.assert_allclose(seq[k + 1], phi, rtol=1e-12, atol=1e-12)
        if k >= 0:
            phi = phi @ np.asarray(A[k])
    np.testing.assert_allclose(par, seq, rtol=1e-11, atol=1e-12)


LNT = PlannerConfig(method="lnt").validate()


@jax.jit  # one compilation for every maneuver (eagerly, every operation compiles on its own)
def _linearized(m, params):
    h, x0, ubar, xbar = _nominal(m, params, LNT)
    A, B = linearize(xbar, ubar, h, params)
    return A, B, xbar[-1] - goal_state(m), h


def _maneuver_problem(name):
    return *_linearized(jaxdp.maneuver(name), jaxdp.CraneParams()), LNT.penalty


_solve = jax.jit(solve_terminal_lq, static_argnames=("parallel",))


@pytest.mark.parametrize("name", ["A", "C"])
def test_gramian_is_accurate_in_float32_where_riccati_is_not_needed(name):
    """The planner's LNT correction at p = 1e6, h = 0.01 s (p / w = 1e8) in float32 agrees
    with float64 to 1e-4 of its size (the Riccati recursion loses it: jaxdp README)."""
    A, B, e, h, p = _maneuver_problem(name)
    ref = _solve(A, B, jnp.zeros((A.shape[0], 4)), e, h, p).v
    f32 = lambda a: jnp.asarray(a, jnp.float32)
    for parallel in (False, True):
        v32 = _solve(f32(A), f32(B), jnp.zeros((A.shape[0], 4), jnp.float32), f32(e), f32(h),
                     p, parallel=parallel).v
        assert v32.dtype == jnp.float32
        rel = float(jnp.max(jnp.abs(v32 - ref)) / jnp.max(jnp.abs(ref)))
        assert rel < 1e-4, rel


def test_planner_solvers_agree():
    m, P = jaxdp.maneuver("B"), jaxdp.CraneParams()
    for method in ("lnt", "lcsi"):
        a = jaxdp.plan(m, P, PlannerConfig(steps=120, method=method, solver="riccati"))
        b = jaxdp.plan(m, P, PlannerConfig(steps=120, method=method, solver="gramian"))
        c = jaxdp.plan(m, P, PlannerConfig(steps=120, method=method, parallel=True))
        f = jaxdp.plan(m, P, PlannerConfig(steps=120, method=method, fused=True))
        scale = float(jnp.max(jnp.abs(a.us - a.nominal_us)))
        assert float(jnp.max(jnp.abs(a.us - b.us))) < 1e-6 * scale
        assert float(jnp.max(jnp.abs(c.us - b.us))) < 1e-9 * scale
        assert float(jnp.max(jnp.abs(f.us - b.us))) < 1e-12 * scale


def test_solver_config_errors():
    with pytest.raises(ValueError, match="solver must be one of"):
        PlannerConfig(solver="qr").validate()
    with pytest.raises(ValueError, match="parallel=True needs solver='gramian'"):
        PlannerConfig(solver="riccati", parallel=True).validate()
    with pytest.raises(ValueError, match="fused needs the Gramian solver"):
        PlannerConfig(method="lnt", solver="riccati", fused=True).validate()
    with pytest.raises(ValueError, match="unroll must be an integer >= 1"):
        PlannerConfig(unroll=0).validate()
