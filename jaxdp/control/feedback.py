"""Sway feedback along a plan: time-varying LQR gains with a state cost, run on sensed sway.

A plan is open loop: the joint accelerations u_k are fixed before the maneuver. On a machine
whose payload or servos are not the model's, the sway drifts from the planned one. Feedback
measures th5, th6 and their rates during the maneuver (`Sensor`: a grapple IMU or encoders,
sampled at 60 Hz with noise and one sample of latency) and corrects the inputs,

    u(t) = u_k + K_k (x_hat(t) - x_bar(t)),            k = floor(t / h),  t < tf

with x_bar the planned (nominal) state, x_hat the estimate of the true state, and K_k the
gains of the time-varying LQR about the plan (`tracking_gains`): the DP of eqs. 13-22 on the
plan's linearization (A_k, B_k, eq. 35's RK4 counterpart) with a state cost along the way,

    sum_k h [ (1/2) dx_k' Q dx_k + (w / 2) |du_k|^2 ] + (p / 2) |dx_N|^2,

Q diagonal over the sway angles, the sway rates, the joints and the joint rates
(`FeedbackWeights`). The planner's own gains have Q = 0 (a terminal cost only): they correct
only what the end state will show, which a loop with noise and delay does poorly. After tf the
crane holds still (u = 0) and the sway decays on its own.

The loop (`run_closed_loop`) is simulated on a fine grid: `substeps` RK4 steps a sensor tick
(1/60 s), the plan's held input read at each step's time. At every tick the sensor samples the
true sway (Gaussian noise), the joints are read exactly (the crane's own encoders), and the
controller uses the sample from `latency` ticks before. With `compensate` the delayed sample is
predicted forward to now through the nominal model under the inputs applied since (a Smith
predictor); the correction is held until the next tick.

Everything is a pure function of arrays (`jax.jit`, `jax.vmap` over keys, payloads or
maneuvers).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from .. import validation
from ..integrate import rk4_step
from ..metrics import HOLD_TIME
from ..model import state
from ..model.maneuvers import Maneuver, initial_state
from ..model.params import CraneParams
from ..planning.linearize import linearize
from ..planning.lq.riccati import LQProblem, solve_lq

__all__ = ["Sensor", "FeedbackWeights", "ClosedLoop", "tracking_gains", "run_closed_loop",
           "loop_grid"]

_DEG = math.pi / 180.0


class Sensor(NamedTuple):
    """How the sway is measured (static, hashable).

    Attributes:
      rate_hz: sampling rate [Hz], > 0 (60: a grapple IMU on the crane's controller bus).
      noise_deg: standard deviation of the th5, th6 samples [deg], >= 0.
      noise_rate_deg_s: standard deviation of the th5_dot, th6_dot samples [deg/s], >= 0.
      latency: the controller uses the sample taken this many ticks before, >= 0.
    """

    rate_hz: float = 60.0
    noise_deg: float = 0.1
    noise_rate_deg_s: float = 0.1
    latency: int = 1

    def validate(self) -> Sensor:
        """Raise `SettingError` naming the field out of its range; return self."""
        validation.number("rate_hz", self.rate_hz, above=0, unit="Hz")
        validation.number("noise_deg", self.noise_deg, at_least=0, unit="deg")
        validation.number("noise_rate_deg_s", self.noise_rate_deg_s, at_least=0, unit="deg/s")
        validation.integer("latency", self.latency, 0)
        return self


class FeedbackWeights(NamedTuple):
    """The TV-LQR's cost along the way (per second) and at the end (static, hashable).

    Attributes:
      sway: weight on th5^2 + th6^2 [1 / (rad^2 s)], >= 0.
      sway_rate: weight on the sway rates squared, >= 0.
      joints: weight on the joints' deviation from the plan squared, >= 0.
      joint_rates: weight on the joint rates' deviation squared, >= 0.
      effort: w, the weight on the correction's |du|^2 (> 0).
      terminal: p, the weight on |dx_N|^2 (>= 0; the planner uses 1e6, which makes gains that
        amplify the sensor noise near tf).
    """

    sway: float = 1e3
    sway_rate: float = 1e2
    joints: float = 1e2
    joint_rates: float = 1e1
    effort: float = 1.0
    terminal: float = 1e2

    def validate(self) -> FeedbackWeights:
        """Raise `SettingError` naming the field out of its range; return self."""
        for name in ("sway", "sway_rate", "joints", "joint_rates", "terminal"):
            validation.number(name, getattr(self, name), at_least=0)
        validation.number("effort", self.effort, above=0)
        return self

    def state_weights(self, dtype=None) -> Float[Array, " 12"]:
        """The diagonal of Q, in the state's order (eq. 23)."""
        q = jnp.zeros(12, dtype)
        q = q.at[state.SWAY_ANGLES].set(self.sway).at[state.SWAY_RATES].set(self.sway_rate)
        return q.at[state.JOINTS].set(self.joints).at[state.JOINT_RATES].set(self.joint_rates)


def tracking_gains(
    xs: Float[ArrayLike, "_ 12"],
    us: Float[ArrayLike, "N 4"],
    h: Float[ArrayLike, ""],
    params: CraneParams,
    weights: FeedbackWeights = FeedbackWeights(),
) -> Float[Array, "N 4 12"]:
    """K_k of the TV-LQR about a plan (the module docstring): du_k = K_k dx_k.

    Args:
      xs, us: the plan's states and held inputs on its grid (`Plan.xs`, `Plan.us`).
      h: its step tf / N [s].
      params: the crane the gains are designed on (the plan's).
      weights: the LQR's cost.
    """
    A, B = linearize(xs, us, h, params)
    N, n = A.shape[0], A.shape[-1]
    dtype = A.dtype
    Q = h * jnp.diag(weights.state_weights(dtype))
    problem = LQProblem(
        A=A, B=B, c=jnp.zeros((N, n), dtype), Q=jnp.broadcast_to(Q, (N, n, n)),
        R=jnp.zeros((N, n, 4), dtype),
        S=jnp.broadcast_to(h * weights.effort * jnp.eye(4, dtype=dtype), (N, 4, 4)),
        y=jnp.zeros((N, n), dtype), z=jnp.zeros((N, 4), dtype), eta=jnp.zeros(N, dtype),
        QN=weights.terminal * jnp.eye(n, dtype=dtype), yN=jnp.zeros(n, dtype),
        etaN=jnp.zeros((), dtype))
    return solve_lq(problem).K


class ClosedLoop(NamedTuple):
    """A closed-loop run on the fine grid (leading batch axes if vmapped).

    Attributes:
      t: times of the grid [s], (T + 1,).
      x: the true state, (T + 1, 12).
      reference: the planned (nominal) state x_bar on the same grid, (T + 1, 12).
      u: the applied inputs, (T, 4) (zero after tf).
      correction: du = K (x_hat - x_bar) held over each step, (T, 4).
      residual_sway: max |th5|, |th6| of the true state over [tf, tf + hold_time], (2,).
      finite: the run stayed finite.
    """

    t: Float[Array, "*batch T+1"]
    x: Float[Array, "*batch T+1 12"]
    reference: Float[Array, "*batch T+1 12"]
    u: Float[Array, "*batch T 4"]
    correction: Float[Array, "*batch T 4"]
    residual_sway: Float[Array, "*batch 2"]
    finite: Bool[Array, "*batch"]


def loop_grid(tf: float, sensor: Sensor = Sensor(), max_dt: float = 1e-3,
              hold_time: float = HOLD_TIME) -> tuple[int, int]:
    """(substeps a tick, ticks) of the closed loop's grid: RK4 steps of at most `max_dt`, the
    ticks covering [0, tf + hold_time]."""
    tick = 1.0 / sensor.rate_hz
    substeps = max(1, math.ceil(tick / max_dt - 1e-9))
    return substeps, math.ceil((tf + hold_time) / tick - 1e-9)


def run_closed_loop(
    maneuver: Maneuver,
    us: Float[ArrayLike, "N 4"],
    gains: Float[ArrayLike, "N 4 12"] | None,
    plan_params: CraneParams,
    true_params: CraneParams,
    key: Array,
    sensor: Sensor = Sensor(),
    *,
    substeps: int,
    ticks: int,
    compensate: bool = True,
) -> ClosedLoop:
    """Execute a plan with sway feedback on a crane that may not be the plan's (jittable with
    `substeps`, `ticks`, `sensor` and `compensate` static; `loop_grid` gives the grid).

    Args:
      maneuver: the maneuver (start, tf).
      us: the plan's held inputs (N, 4) over steps of tf / N.
      gains: K_k (N, 4, 12) (`tracking_gains`), or None for the open-loop plan.
      plan_params: the crane the plan and the predictor assume (the reference x_bar).
      true_params: the crane that moves (its payload, its damping).
      key: `jax.random` key of the sensor noise.
      sensor: sampling, noise and latency (static).
      substeps: RK4 steps a tick; ticks: ticks simulated, from t = 0 (both static).
      compensate: predict the delayed sample forward to now (static).

    Returns:
      `ClosedLoop`.
    """
    us = jnp.asarray(us)
    dtype = us.dtype
    N = us.shape[0]
    tf = jnp.asarray(maneuver.tf, dtype)
    h = tf / N
    dt = jnp.asarray(1.0 / sensor.rate_hz / substeps, dtype)
    T = ticks * substeps
    L = sensor.latency
    x0 = initial_state(maneuver).astype(dtype)
    t = jnp.arange(T + 1, dtype=dtype) * dt
    k_of = jnp.clip(jnp.floor(t[:-1] / h).astype(jnp.int32), 0, N - 1)
    moving = t[:-1] < tf
    u_ff = jnp.where(moving[:, None], us[k_of], 0.0)

    def nominal(x, u):
        return rk4_step(x, u, dt, plan_params)

    def ref_body(x, u):
        x = nominal(x, u)
        return x, x

    _, ref = jax.lax.scan(ref_body, x0, u_ff)
    reference = jnp.concatenate([x0[None], ref], axis=0)

    sigma = jnp.zeros(12, dtype).at[state.SWAY_ANGLES].set(sensor.noise_deg * _DEG)
    sigma = sigma.at[state.SWAY_RATES].set(sensor.noise_rate_deg_s * _DEG)
    noise = jax.random.normal(key, (ticks, 12), dtype) * sigma[None]
    K = None if gains is None else jnp.asarray(gains, dtype)

    def sense(x, j):
        return x + noise[j]

    def tick_update(carry, i):
        x, du, samples, u_hist = carry
        j = i // substeps
        samples = jnp.concatenate([samples[1:], sense(x, j)[None]], axis=0)
        if K is None:
            return du, samples
        delayed = samples[0]
        if compensate and L > 0:  # the delayed sample through the inputs applied since
            delayed, _ = jax.lax.scan(lambda z, u: (nominal(z, u), None), delayed, u_hist)
        k = jnp.clip(jnp.floor(t[i] / h).astype(jnp.int32), 0, N - 1)
        du = K[k] @ (delayed - reference[i])
        return du, samples

    def body(carry, i):
        x, du, samples, u_hist = carry
        du, samples = jax.lax.cond(i % substeps == 0, tick_update,
                                   lambda c, i_: (c[1], c[2]), carry, i)
        du = jnp.where(moving[i], du, 0.0)
        u = u_ff[i] + du
        x_next = rk4_step(x, u, dt, true_params)
        if L > 0:
            u_hist = jnp.concatenate([u_hist[1:], u[None]], axis=0)
        return (x_next, du, samples, u_hist), (x_next, u, du)

    first = jnp.broadcast_to(sense(x0, 0), (L + 1, 12))
    init = (x0, jnp.zeros(4, dtype), first, jnp.zeros((L * substeps, 4), dtype))
    _, (xs, u, du) = jax.lax.scan(body, init, jnp.arange(T))
    x = jnp.concatenate([x0[None], xs], axis=0)
    after = (t >= tf)[:, None]
    sway = jnp.abs(state.sway_angles(x))
    residual = jnp.max(jnp.where(after, sway, 0.0), axis=0)
    finite = jnp.all(jnp.isfinite(x))
    return ClosedLoop(t, x, reference, u, du, residual, finite)
