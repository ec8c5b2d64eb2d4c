"""Fixed-step integration: convergence order, exactness on the joints, the hold after tf."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
import jaxdp.integrate
from jaxdp.integrate import euler_step, simulate, simulate_hold

P = jaxdp.CraneParams()


def _final_state(substeps, step=None):
    m = jaxdp.maneuver("C")
    us = jaxdp.plan_quintic(m, P, steps=20)[0]
    x0 = jaxdp.model.maneuvers.initial_state(m)
    kw = {} if step is None else {"step": step}
    return simulate(x0, us, m.tf / 20, P, substeps, **kw)[-1]


def test_rk4_fourth_order_on_the_nonlinear_model():
    ref = _final_state(400)
    errs = np.array([np.abs(_final_state(s) - ref).max() for s in (5, 10, 20)])
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all(orders > 3.7) and np.all(orders < 4.3), orders


def test_euler_first_order():
    ref = _final_state(400)
    errs = np.array([np.abs(_final_state(s, euler_step) - ref).max() for s in (40, 80, 160)])
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all(orders > 0.85) and np.all(orders < 1.15), orders


def test_joints_integrate_exactly_under_held_input():
    x0 = jnp.zeros(12)
    us = jnp.tile(jnp.array([0.3, -0.2, 0.5, 0.1]), (10, 1))
    xs = simulate(x0, us, 0.05, P)
    t = 0.5
    np.testing.assert_allclose(np.asarray(xs)[-1, [0, 2, 4, 6]], 0.5 * us[0] * t**2, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(xs)[-1, [1, 3, 5, 7]], us[0] * t, rtol=1e-12)


def test_hold_keeps_crane_still_and_sway_decays():
    x_end = jnp.zeros(12).at[1].set(0.4).at[8].set(0.1).at[2].set(0.5)
    hold = simulate_hold(x_end, 6.0, P, steps=600)
    np.testing.assert_allclose(np.asarray(hold)[:, [1, 3, 5, 7]], 0.0)
    joints = [0, 2, 4, 6]
    np.testing.assert_allclose(np.asarray(hold)[:, joints] - np.asarray(x_end)[joints], 0.0)
    amp = np.abs(hold[:, 8])
    assert amp[-100:].max() < amp[:100].max()  # the damper b5 dissipates the swing


@pytest.mark.parametrize("substeps", [1, 3])
def test_split_rollout_equals_full_state_rk4(substeps):
    """simulate's default path (joints in closed form, the sway alone on the sequential
    path) is the same arithmetic as a scan of rk4_step on the full state."""
    P = jaxdp.CraneParams(hinge_coupling=1.0)
    m = jaxdp.maneuver("C")
    x0 = jaxdp.model.maneuvers.initial_state(m)
    rng = np.random.default_rng(3)
    us = jnp.asarray(rng.standard_normal((40, 4)))
    split = jaxdp.simulate(x0, us, 0.02, P, substeps)
    full = jaxdp.simulate(x0, us, 0.02, P, substeps, step=jaxdp.integrate.rk4_step)
    np.testing.assert_allclose(split, full, rtol=0, atol=1e-12)
    unrolled = jaxdp.simulate(x0, us, 0.02, P, substeps, unroll=4)
    np.testing.assert_allclose(unrolled, split, rtol=0, atol=1e-13)


def test_sampled_peak_reads_a_swing_between_samples():
    """The residual sway's maximum from samples dt apart: the plain maximum under-reads the
    amplitude by up to (w dt)^2 / 8; the parabola through each local maximum and its
    neighbours leaves O((w dt)^4)."""
    from jaxdp.metrics import sampled_peak

    w, amp, dt = 3.0, 0.2, 1 / 60
    worst_plain = worst_refined = 0.0
    for phase in np.linspace(0.0, 1.0, 7):
        t = np.arange(0.0, 6.0, dt) + phase * dt
        a = np.abs(amp * np.exp(-0.05 * t) * np.cos(w * t + 0.3))
        true = amp * np.exp(-0.05 * t[0]) * 1.0  # the envelope's largest swing, near t = 0
        tt = np.linspace(t[0], t[-1], 200001)
        true = np.max(np.abs(amp * np.exp(-0.05 * tt) * np.cos(w * tt + 0.3)))
        worst_plain = max(worst_plain, true - a.max())
        worst_refined = max(worst_refined, abs(float(sampled_peak(jnp.asarray(a))) - true))
    assert worst_plain < amp * (w * dt) ** 2 / 8 * 1.01
    assert worst_refined < amp * (w * dt) ** 4 / 8
    assert worst_refined < worst_plain / 50
    # Columns are separate signals; a signal that only falls keeps its first sample.
    cols = jnp.stack([jnp.linspace(1.0, 0.0, 50), jnp.sin(jnp.linspace(0.0, 3.0, 50))], axis=1)
    np.testing.assert_allclose(sampled_peak(cols), [1.0, 1.0], atol=1e-5)


def test_hermite_joint_stages_are_the_cubic_through_both_samples():
    # Any cubic joint motion is met exactly at every stage time (positions, rates,
    # accelerations); under a constant acceleration the rates are `joint_stages`' (whose
    # positions are RK4's stage predictions, not the motion's own).
    from jaxdp.integrate import hermite_joint_stages, joint_stages

    rng = np.random.default_rng(0)
    c = rng.normal(size=(4, 4))  # q(t) = c0 + c1 t + c2 t^2 + c3 t^3 per joint
    q = lambda t: c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3
    qd = lambda t: c[1] + 2 * c[2] * t + 3 * c[3] * t**2
    qdd = lambda t: 2 * c[2] + 6 * c[3] * t
    T, S = 1 / 60, 3
    qs, qds, us = hermite_joint_stages(q(0.0), qd(0.0), q(T), qd(T), T, S)
    tau = (np.arange(S)[:, None] + np.array([0.0, 0.5, 0.5, 1.0])) * T / S
    for f, got in ((q, qs), (qd, qds), (qdd, us)):
        np.testing.assert_allclose(got, f(tau[..., None]), rtol=1e-10, atol=1e-10)
    a = rng.normal(size=4)
    q1, qd1 = c[0] + c[1] * T + 0.5 * a * T**2, c[1] + a * T
    qs, qds, us = hermite_joint_stages(c[0], c[1], q1, qd1, T, 1)
    _, ref_qd = joint_stages(c[0], c[1], a, T)
    np.testing.assert_allclose(qds[0], ref_qd, atol=1e-12)
    np.testing.assert_allclose(us[0], np.broadcast_to(a, (4, 4)), atol=1e-9)
