"""The planner: LNT, LCSI and iterated LNT on the nonlinear model; tf traced; batching."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.metrics import Check, default_substeps, resimulate
from jaxdp.planning.planner import _plan_jit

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
    # Converged: the terminal error has stopped changing.
    errs = np.asarray(it.terminal_error)
    assert abs(errs[-1] - errs[-2]) <= 1e-3 * errs[-1] + 1e-12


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


def test_effort_sum_with_scaled_penalty_is_the_same_problem():
    # eq. 27 as printed (w = 1) with p / h has the same minimiser as the h-weighted form with p.
    m, N, p = jaxdp.maneuver("C"), 60, 1e5
    a = jaxdp.plan(m, P, jaxdp.PlannerConfig(steps=N, method="lnt", penalty=p))
    b = jaxdp.plan(m, P, jaxdp.PlannerConfig(steps=N, method="lnt", penalty=p * N / 3.5,
                                             effort="sum"))
    np.testing.assert_allclose(a.us, b.us, rtol=1e-7, atol=1e-9)


def test_changing_tf_does_not_recompile():
    cfg = jaxdp.PlannerConfig(steps=40, method="iterated", passes=3)  # as the vmap test's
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
