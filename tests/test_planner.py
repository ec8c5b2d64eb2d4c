"""The planner: LNT, LCSI and iterated LNT on the nonlinear model; tf traced; batching."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.integrate import rk4_step
from jaxdp.metrics import Check, default_substeps, resimulate
from jaxdp.model.maneuvers import goal_state, initial_state
from jaxdp.planning import models
from jaxdp.planning.planner import _closed_loop_rollout, _lq_pass, _plan_jit, problem_cost

P = jaxdp.CraneParams()


def residual_ratio(m, us, steps):
    sub = default_substeps(float(m.tf), steps)
    dp = resimulate(us, m, P, check=Check(substeps=sub))[0].residual_sway
    q_us = jaxdp.plan_quintic(m, P, steps)[0]
    quintic = resimulate(q_us, m, P, check=Check(substeps=sub))[0].residual_sway
    return np.asarray(dp / quintic)


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_iterated_below_a_thousandth_of_quintic_within_5_iterations(name):
    m = jaxdp.maneuver(name)
    cfg = jaxdp.PlannerConfig(steps=350, method="iterated", passes=5)
    plan = jaxdp.plan(m, P, cfg)
    assert bool(plan.finite)
    assert int(plan.iterations) <= 5
    assert np.all(np.diff(np.asarray(plan.cost)) <= 1e-12 * np.asarray(plan.cost)[:-1])
    ratio = residual_ratio(m, plan.us, 350)
    assert np.all(ratio < 1e-3), ratio
    err = resimulate(plan.us, m, P, check=Check(substeps=10))[0].terminal_joint_error
    assert float(jnp.max(err)) < 1e-4  # rad / m


def test_iterated_converges_and_its_first_step_is_lnt_or_better():
    m = jaxdp.maneuver("B")
    lnt = jaxdp.plan(m, P, jaxdp.PlannerConfig(method="lnt"))
    it = jaxdp.plan(m, P, jaxdp.PlannerConfig(method="iterated", passes=8))
    assert bool(it.converged)
    assert float(it.cost[0]) <= float(lnt.cost[0]) * (1 + 1e-9)
    # Converged: a stationary point of the nonlinear cost Gamma (eq. 27). Its gradient with
    # respect to all 1400 inputs, by reverse mode through the rollout, is 3e-11 of the
    # quintic's (measured: 9.2e-6 against 3.7e5; LNT's, one step, 3e-2 of it).
    h, x0, x_goal = m.tf / 350, initial_state(m), goal_state(m)
    gamma = lambda us: problem_cost(jaxdp.simulate(x0, us, h, P), us, it.nominal_us, x_goal,
                                    h, jaxdp.PlannerConfig())
    grad = jax.jit(jax.grad(gamma))
    assert float(jnp.linalg.norm(grad(it.us))) < 1e-9 * float(jnp.linalg.norm(
        grad(it.nominal_us)))


def test_lnt_and_lcsi_damp_maneuver_a():
    m = jaxdp.maneuver("A")
    lnt = jaxdp.plan(m, P, jaxdp.PlannerConfig(method="lnt"))
    assert np.all(residual_ratio(m, lnt.us, 350) < 0.2)
    lcsi = jaxdp.plan(m, P, jaxdp.PlannerConfig(method="lcsi", discretization="euler", passes=4))
    assert lcsi.cost.shape == (4,)
    assert np.all(residual_ratio(m, lcsi.us, 350) < 1.0)


def test_lcsi_plans_from_the_initial_sway():
    # Maneuver C starts swinging; LCSI's absolute variables start at z_0 = x_0 (eqs. 12, 28).
    # Measured: its first pass ends 0.30 from the goal and leaves 0.32 of the quintic's th5
    # sway; planned as if from rest (z_0 = 0) it misses by 2.5 and leaves 0.90.
    m = jaxdp.maneuver("C")
    lcsi = jaxdp.plan(m, P, jaxdp.PlannerConfig(method="lcsi", discretization="euler", passes=4))
    assert float(lcsi.terminal_error[0]) < 1.0
    assert residual_ratio(m, lcsi.us, 350)[0] < 0.6


# The iterated method's steps against an independent reference at N = 40 (the planner compiled
# for the tf and vmap tests below): a dense Gauss-Newton solve, the Jacobian of the whole
# nonlinear rollout with respect to all 160 inputs by autodiff and the normal equations by
# jnp.linalg.solve in float64.
GN_N = 40
GN_CONFIG = jaxdp.PlannerConfig(steps=GN_N, method="iterated", passes=3)  # Riccati, p = 1e6
GN_C = jaxdp.maneuver("C")  # with initial sway
GN_H = GN_C.tf / GN_N  # also the effort weight w (effort="integral")
GN_X0, GN_XF = initial_state(GN_C), goal_state(GN_C)
GN_UBAR = jaxdp.plan_quintic(GN_C, P, GN_N)[0]
GN_MODEL = models.single(GN_X0, GN_XF, GN_H, P)


def gn_rollout(us):
    """x_0 .. x_N under held inputs, one RK4 step (the planner's substeps=1) each."""
    def body(x, u):
        x = rk4_step(x, u, GN_H, P)
        return x, x

    return jnp.concatenate([GN_X0[None], jax.lax.scan(body, GN_X0, us)[1]])


@jax.jit
def gn_cost(us):
    return problem_cost(gn_rollout(us), us, GN_UBAR, GN_XF, GN_H, GN_CONFIG)


@jax.jit
def gauss_newton_step(us):
    """The minimiser v of (w/2)|u + v - u_bar|^2 + (p/2)|x_N + G v - x_f|^2, with G the
    Jacobian (12, 4N) of x_N with respect to every input at once."""
    G = jax.jacfwd(lambda u: gn_rollout(u)[-1])(us).reshape(12, 4 * GN_N)
    d, e = (us - GN_UBAR).reshape(-1), gn_rollout(us)[-1] - GN_XF
    p = GN_CONFIG.penalty
    lhs = GN_H * jnp.eye(4 * GN_N) + p * G.T @ G
    return jnp.linalg.solve(lhs, -(GN_H * d + p * G.T @ e)).reshape(GN_N, 4)


# An iterate away from the quintic, so that the input offset u_hat - u_bar is not zero.
GN_US = GN_UBAR + 0.05 * jnp.asarray(np.random.default_rng(0).standard_normal((GN_N, 4)))
GN_XS = gn_rollout(GN_US)


@jax.jit
def riccati_step(xs_hat, us_hat):
    """The iterated method's LQ pass about (xs_hat, us_hat), with its feedback gains."""
    return _lq_pass(GN_MODEL, xs_hat, us_hat, us_hat - GN_UBAR, xs_hat[-1] - GN_XF,
                    jnp.zeros(12), GN_H, GN_CONFIG.validate())


closed_loop = jax.jit(lambda K, k, alpha: _closed_loop_rollout(GN_MODEL, GN_XS, GN_US, K, k,
                                                               alpha))


def test_iterated_step_equals_a_dense_gauss_newton_solve():
    step = riccati_step(GN_XS, GN_US)
    reference = gauss_newton_step(GN_US)
    scale = float(jnp.max(jnp.abs(reference)))
    assert scale > 0.1  # a real step (0.36)
    np.testing.assert_allclose(step.v, reference, rtol=0, atol=1e-8 * scale)  # (4e-9)


def test_closed_loop_trial_applies_the_riccati_policy_on_the_nonlinear_model():
    step = riccati_step(GN_XS, GN_US)
    K, k = np.asarray(step.K), np.asarray(step.k)
    rk4 = jax.jit(lambda x, u: rk4_step(x, u, GN_H, P))
    for alpha in (1.0, 0.25):
        # u_k = u_hat_k + alpha k_k + K_k (x_k - x_hat_k), x_{k+1} the RK4 step: written out
        x, us = np.asarray(GN_X0), []
        for j in range(GN_N):
            us.append(np.asarray(GN_US[j]) + alpha * k[j] + K[j] @ (x - np.asarray(GN_XS[j])))
            x = np.asarray(rk4(jnp.asarray(x), jnp.asarray(us[-1])))
        xs, trial_us = closed_loop(step.K, step.k, alpha)
        np.testing.assert_allclose(trial_us, np.stack(us), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(xs[-1], x, rtol=1e-10, atol=1e-10)
    # What the policy means: on the linear model it reproduces the open-loop step v, so for a
    # small step the closed-loop trial's inputs are u_hat + alpha v up to O(alpha^2)
    # (measured 3.6e-8 at alpha = 1e-4; with the feedback's sign flipped, it diverges).
    alpha = 1e-4
    _, small = closed_loop(step.K, step.k, alpha)
    assert float(jnp.max(jnp.abs(small - GN_US - alpha * step.v))) < 10 * alpha**2


def test_iterated_plan_beats_full_gauss_newton_steps_with_closed_loop_trials():
    us, costs = GN_UBAR, []
    for _ in range(12):  # full Gauss-Newton steps from the quintic, to the minimum
        us = us + gauss_newton_step(us)
        costs.append(float(gn_cost(us)))
    assert abs(costs[-1] - costs[-2]) < 1e-9 * costs[-1]  # converged: 0.09791395
    plan = jaxdp.plan(GN_C, P, GN_CONFIG)
    cost = np.asarray(plan.cost)
    # The first pass takes the full open-loop step from the quintic (its linearization is the
    # LNT's): Gauss-Newton's first step exactly
    np.testing.assert_allclose(cost[0], costs[0], rtol=1e-9)
    # Then the line search keeps the closed-loop trial (the Riccati gains' feedback), far
    # ahead of the open-loop step near the optimum (measured 2.41 against 34.7, then 0.1016
    # against 0.1393, the minimum 0.0979); without it the plan would be Gauss-Newton's.
    assert cost[1] < 0.2 * costs[1] and cost[2] < 0.8 * costs[2]
    assert cost[2] < 1.05 * costs[-1]


def test_effort_sum_with_scaled_penalty_is_the_same_problem():
    # eq. 27 as printed (w = 1) with p / h has the same minimiser as the h-weighted form with p.
    m, N, p = jaxdp.maneuver("C"), 60, 1e5
    a = jaxdp.plan(m, P, jaxdp.PlannerConfig(steps=N, method="lnt", penalty=p))
    b = jaxdp.plan(m, P, jaxdp.PlannerConfig(steps=N, method="lnt", penalty=p * N / 3.5,
                                             effort="sum"))
    np.testing.assert_allclose(a.us, b.us, rtol=1e-7, atol=1e-9)


def test_changing_tf_does_not_recompile():
    cfg = GN_CONFIG  # as the vmap test's and the Gauss-Newton reference's
    jaxdp.plan(jaxdp.maneuver("B", tf=3.5), P, cfg)
    before = _plan_jit._cache_size()
    for tf in (3.0, 4.2, 5.5):
        jaxdp.plan(jaxdp.maneuver("B", tf=tf), P, cfg)
    assert _plan_jit._cache_size() == before


# The iterated method on the Euler linearization: the same chain (nominal, Jacobians, Riccati
# DP, closed- and open-loop trial rollouts, line search) whose reverse mode compiles in half
# the time of the RK4 step's Jacobians (~50 s against ~95 s on 2 cores); LNT covers RK4.
@pytest.mark.parametrize("method, passes, discretization",
                         [("lnt", None, "rk4"), ("iterated", 3, "euler")])
def test_grad_wrt_tf_matches_central_differences(method, passes, discretization):
    cfg = jaxdp.PlannerConfig(steps=40, method=method, passes=passes, penalty=1e4,
                              discretization=discretization)
    base = jaxdp.maneuver("C")

    def terminal_sway_energy(tf):
        plan = jaxdp.plan(base._replace(tf=tf), P, cfg)
        return jnp.sum(plan.xs[-1, 8:] ** 2) + 1e-3 * plan.cost[-1]

    tf, eps = jnp.array(3.5), 1e-5
    g = jax.grad(terminal_sway_energy)(tf)
    # the central difference from the values of jax.grad's own compiled forward pass
    value = lambda t: jax.vjp(terminal_sway_energy, t)[0]
    fd = (value(tf + eps) - value(tf - eps)) / (2 * eps)
    assert np.isfinite(float(g))
    np.testing.assert_allclose(g, fd, rtol=1e-5)


def test_vmap_over_maneuvers_and_payload_equals_loop():
    cfg = jaxdp.PlannerConfig(steps=40, method="iterated", passes=3)
    ms = [jaxdp.maneuver(n, tf=tf) for n, tf in (("A", 3.0), ("B", 3.5), ("C", 4.0))]
    masses = jnp.array([495.0, 900.0, 1400.0])
    batch = jax.tree.map(lambda *a: jnp.stack(a), *ms)
    in_axes = jax.tree.map(lambda _: None, P)._replace(m=0)
    plans = jax.vmap(jaxdp.plan, in_axes=(0, in_axes, None))(batch, P._replace(m=masses), cfg)
    for i, (m, mass) in enumerate(zip(ms, masses)):
        single = jaxdp.plan(m, P._replace(m=mass), cfg)
        np.testing.assert_allclose(plans.us[i], single.us, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "cfg, match",
    [
        (dict(steps=1), "steps"),
        (dict(method="foo"), "method must be one of"),
        (dict(penalty=-1.0), "penalty"),
        (dict(penalty=float("nan")), "penalty"),
        (dict(discretization="midpoint"), "discretization"),
        (dict(passes=0), "passes"),
    ],
)
def test_bad_config_names_the_field(cfg, match):
    with pytest.raises(ValueError, match=match):
        jaxdp.plan(jaxdp.maneuver("A"), P, jaxdp.PlannerConfig(**cfg))


def test_bad_maneuver_is_rejected_before_planning():
    with pytest.raises(ValueError, match="tf must be > 0"):
        jaxdp.plan(jaxdp.maneuver("A", tf=-2.0))
