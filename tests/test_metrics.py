"""The residual-sway metric against analytic cases: a damped pendulum whose peak falls between
the window's samples, and a growing swing whose peak is at the window's end (the 6 s hold)."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxdp
from jaxdp.metrics import HOLD_TIME, Check, measure

P = jaxdp.CraneParams()
B = jaxdp.maneuver("B")
V0 = 1e-3  # rad/s: th6' at tf, th6 = 0 there; small enough for the linear pendulum (~1e-7)
# 120 samples of the default window, 0.05 s apart (5 RK4 steps each): the damped swing's
# first peak, 0.419 s after tf, falls 0.019 s from the nearest sample, where the plain maximum
# of the samples under-reads it by 0.2 %; the growing swing's, 5.838 s after tf, by 0.1 %.
CHECK = Check(hold_steps=120, hold_substeps=5)


def swing(b6, window):
    """The th6 pendulum with the crane held still (m l2^2 th6'' = -m l2 g th6 - b6 th6'),
    from th6 = 0, th6' = V0: max |th6| over [0, window] and when, from the closed form
    th6 = V0 / wd exp(-s t) sin(wd t) on a dense grid."""
    s = b6 / (2 * P.m * P.l2**2)
    wd = np.sqrt(P.g / P.l2 - s**2)
    t = np.linspace(0.0, window, 3_000_001)
    th = np.abs(V0 / wd * np.exp(-s * t) * np.sin(wd * t))
    return th.max(), t[th.argmax()]


_measure = jax.jit(lambda xs, us, params: measure(xs, us, B, params, CHECK))


def measured(b6, th6=0.0, th6_rate=V0):
    """The metric of a plan that ends at B's goal, still, with th6 and th6' given (the rollout
    given directly: `measure` simulates only the window after tf)."""
    x = jnp.zeros(12).at[jnp.array([0, 2, 4, 6])].set(B.qf).at[10].set(th6).at[11].set(th6_rate)
    return _measure(jnp.stack([x, x]), jnp.zeros((1, 4)), P._replace(b6=b6))


def test_residual_sway_reads_a_damped_peak_between_samples():
    metrics, traj = measured(P.b6)
    peak, when = swing(P.b6, 6.0)
    assert 0.3 < when < 0.5  # the first swing, between samples 0.05 s apart
    np.testing.assert_allclose(metrics.residual_sway[1], peak, rtol=1e-4)
    # the samples themselves miss it by more than that: the metric refines between them
    assert float(jnp.max(jnp.abs(traj.x[:, 10]))) < peak * (1 - 1e-3)
    assert float(metrics.residual_sway[0]) == 0.0  # th5 stays at rest (decoupled at th5 = 0)


def test_residual_window_starts_at_tf():
    # th6 at its largest at tf (0.01 rad, at rest): the damped swing never comes back to it,
    # so the metric is the sample at tf itself (the hold's first sample, 0.05 s later, reads
    # 1.5 % less)
    metrics, _ = measured(P.b6, th6=0.01, th6_rate=0.0)
    np.testing.assert_allclose(metrics.residual_sway[1], 0.01, rtol=1e-12)


def test_residual_window_is_six_seconds_long():
    # A swing that grows (negative damping, b6 = -40): its largest value is the last peak
    # inside the window, 5.84 s after tf; a 1 s window would read 0.71 of it.
    metrics, traj = measured(-40.0)
    peak, when = swing(-40.0, 6.0)
    assert when > 5.5
    assert swing(-40.0, 1.0)[0] < 0.75 * peak
    np.testing.assert_allclose(metrics.residual_sway[1], peak, rtol=1e-4)
    np.testing.assert_allclose(traj.t[-1] - B.tf, 6.0, rtol=1e-12)
    assert HOLD_TIME == 6.0 and Check().hold_time == 6.0  # the paper's window


def test_resimulated_metric_equals_the_measured_one():
    # resimulate = the rollout with the check's steps, then measure: at rest at the goal with
    # th6' = V0 and zero input, over a 1-step plan of tf, the window starts where the rollout
    # ends (a swing of the same pendulum over tf first)
    m = B._replace(q0=B.qf, sway0=jnp.array([0.0, 0.0, 0.0, V0]))
    metrics, _ = jaxdp.resimulate(jnp.zeros((1, 4)), m, P, Check(350, 120, 5))
    # th6 after tf + 6 s of the closed form: |th6| max over [tf, tf + 6]
    s = P.b6 / (2 * P.m * P.l2**2)
    wd = np.sqrt(P.g / P.l2 - s**2)
    t = np.linspace(float(m.tf), float(m.tf) + 6.0, 3_000_001)
    peak = np.abs(V0 / wd * np.exp(-s * t) * np.sin(wd * t)).max()
    np.testing.assert_allclose(metrics.residual_sway[1], peak, rtol=1e-4)
