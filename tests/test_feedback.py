"""Sway feedback (`jaxdp.control`): the TV-LQR gains against a dense solution, the closed loop
against the equations, latency compensation, the payload it was not told, vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.control import FeedbackWeights, Sensor, loop_grid, run_closed_loop, tracking_gains
from jaxdp.planning.linearize import linearize

P = jaxdp.CraneParams()
B = jaxdp.maneuver("B")
N = 100
SUB, TICKS = loop_grid(3.5, Sensor())


@pytest.fixture(scope="module")
def planned():
    return jaxdp.plan(B, P, jaxdp.PlannerConfig(steps=N))


def _run(plan_us, gains, true_params, sensor=Sensor(), key=0, compensate=True):
    return run_closed_loop(B, plan_us, gains, P, true_params, jax.random.key(key), sensor,
                           substeps=SUB, ticks=TICKS, compensate=compensate)


def test_gains_minimise_the_tracking_cost_of_the_linearization():
    # The LTV system dx' = A dx + B du about a plan: the feedback's rollout from dx_0 equals
    # the dense minimiser of sum_k h (dx'Q dx + w |du|^2) / 2 + p |dx_N|^2 / 2 over du.
    steps = 12
    plan = jaxdp.plan(B, P, jaxdp.PlannerConfig(steps=steps, method="lnt"))
    weights = FeedbackWeights()
    K = tracking_gains(plan.xs, plan.us, plan.h, P, weights)
    A, Bk = linearize(plan.xs, plan.us, plan.h, P)
    h = float(plan.h)
    q = weights.state_weights(jnp.float64)
    dx0 = jnp.asarray(np.random.default_rng(0).normal(size=12)) * 1e-2

    def states(du):  # (steps + 1, 12)
        def body(x, k):
            x_next = A[k] @ x + Bk[k] @ du[k]
            return x_next, x_next
        _, xs = jax.lax.scan(body, dx0, jnp.arange(steps))
        return jnp.concatenate([dx0[None], xs], axis=0)

    def cost(flat):
        du = flat.reshape(steps, 4)
        x = states(du)
        running = 0.5 * h * (jnp.sum(q[None] * x[:-1] ** 2) + weights.effort * jnp.sum(du**2))
        return running + 0.5 * weights.terminal * x[-1] @ x[-1]

    z = jnp.zeros(steps * 4)
    # jitted: one compilation instead of one for every operation of the Hessian's rollouts
    H, g = jax.jit(lambda z: (jax.hessian(cost)(z), jax.grad(cost)(z)))(z)
    dense = -jnp.linalg.solve(H, g).reshape(steps, 4)

    def feedback(x, k):
        du = K[k] @ x
        return A[k] @ x + Bk[k] @ du, du

    _, du = jax.lax.scan(feedback, dx0, jnp.arange(steps))
    np.testing.assert_allclose(du, dense, rtol=1e-8, atol=1e-12)


def test_open_loop_run_reproduces_the_equations(planned):
    # gains None, the plan's own crane: the loop's fine grid against jaxdp.resimulate
    q_us, _ = jaxdp.plan_quintic(B, P, N)
    run = _run(q_us, None, P, Sensor(noise_deg=0.0, noise_rate_deg_s=0.0))
    check = jaxdp.Check.with_step(1e-3, 3.5, N)
    expected = jaxdp.resimulate(q_us, B, P, check)[0].residual_sway
    np.testing.assert_allclose(run.residual_sway, expected, rtol=5e-3)
    assert bool(run.finite)
    np.testing.assert_allclose(run.correction, 0.0, atol=1e-12)  # zero up to round-off


def test_exact_model_and_sensor_leave_nothing_to_correct(planned):
    # No mismatch, no noise: the delayed sample predicted forward is the reference exactly.
    K = tracking_gains(planned.xs, planned.us, planned.h, P)
    quiet = Sensor(noise_deg=0.0, noise_rate_deg_s=0.0, latency=1)
    run = _run(planned.us, K, P, quiet)
    assert float(jnp.max(jnp.abs(run.correction))) < 1e-9
    np.testing.assert_allclose(run.x, run.reference, atol=1e-10)
    # without the predictor the stale sample differs from the reference of now
    stale = _run(planned.us, K, P, quiet, compensate=False)
    assert float(jnp.max(jnp.abs(stale.correction))) > 1e-4


def test_feedback_recovers_a_payload_the_plan_was_not_told(planned):
    K = tracking_gains(planned.xs, planned.us, planned.h, P)
    heavy = P._replace(m=1500.0)
    q_us, _ = jaxdp.plan_quintic(B, P, N)
    quintic = _run(q_us, None, heavy).residual_sway.max()
    open_loop = _run(planned.us, None, heavy).residual_sway.max()
    closed = _run(planned.us, K, heavy).residual_sway.max()  # 0.1 deg noise, 1 tick late
    assert open_loop > 0.1 * quintic  # the 495 kg plan loses most of its benefit at 1500 kg
    assert closed < 0.1 * open_loop and closed < 0.02 * quintic, (closed, open_loop, quintic)
    # the terminal-cost-only gains of the planner (no state cost along the way) do worse
    terminal_only = FeedbackWeights(sway=0.0, sway_rate=0.0, joints=0.0, joint_rates=0.0,
                                    terminal=1e6)
    K0 = tracking_gains(planned.xs, planned.us, planned.h, P, terminal_only)
    assert _run(planned.us, K0, heavy).residual_sway.max() > 3 * closed


def test_vmap_over_noise_and_payload_equals_a_loop(planned):
    K = tracking_gains(planned.xs, planned.us, planned.h, P)
    masses = jnp.array([300.0, 1200.0])
    keys = jax.random.split(jax.random.key(3), 2)
    one = jax.jit(lambda w, key: run_closed_loop(B, planned.us, K, P, P._replace(m=w), key,
                                                 Sensor(), substeps=SUB, ticks=TICKS
                                                 ).residual_sway)
    batch = jax.vmap(one)(masses, keys)
    for i in range(2):
        np.testing.assert_allclose(batch[i], one(masses[i], keys[i]), rtol=1e-9)
    assert not np.allclose(one(masses[0], keys[0]), one(masses[0], keys[1]))  # noise matters


@pytest.mark.parametrize("settings, name", [
    (Sensor(rate_hz=0.0), "rate_hz"), (Sensor(noise_deg=-0.1), "noise_deg"),
    (Sensor(noise_rate_deg_s=float("nan")), "noise_rate_deg_s"), (Sensor(latency=-1), "latency"),
    (FeedbackWeights(sway=-1.0), "sway"), (FeedbackWeights(effort=0.0), "effort"),
    (FeedbackWeights(terminal=float("inf")), "terminal"),
])
def test_bad_settings_name_the_field(settings, name):
    with pytest.raises(jaxdp.SettingError) as e:
        settings.validate()
    assert e.value.name == name
