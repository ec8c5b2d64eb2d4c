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
(1/60 s), each applying the plan's held inputs averaged over it. At every tick the sensor
samples the true sway (Gaussian noise), the joints are read exactly (the crane's own
encoders), and the controller uses the sample from `latency` ticks before. With `compensate`
the delayed sample is predicted forward to now through the nominal model under the inputs
applied since (a Smith predictor); the correction is held until the next tick.

Everything is a pure function of arrays (`jax.jit`, `jax.vmap` over keys, payloads or
maneuvers).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .. import validation
from ..model import state
from ..model.maneuvers import Maneuver
from ..model.params import CraneParams
from ..planning.linearize import linearize
from ..planning.lq.riccati import LQProblem, solve_lq
from .loop import (
    ClosedLoop,
    Controller,
    LoopGrid,
    Sensor,
    grid_of,
    plan_inputs_on_grid,
    predict_forward,
    run_controller,
)

__all__ = ["FeedbackWeights", "tracking_gains", "open_loop", "feedback", "run_closed_loop"]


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


def open_loop(plan_us: Float[ArrayLike, "N 4"], grid: LoopGrid) -> Controller:
    """The plan's inputs as they are (no measurement used)."""
    plan_us = jnp.asarray(plan_us)

    def tick(ctrl, sample, i):
        u = grid.until_tf(i, plan_inputs_on_grid(plan_us, grid.tf, grid.step_times(i), grid.dt))
        return ctrl, u, ()

    return Controller(lambda x0: (), tick)


def feedback(plan_us: Float[ArrayLike, "N 4"], gains: Float[ArrayLike, "N 4 12"],
             plan_params: CraneParams, grid: LoopGrid, compensate: bool = True) -> Controller:
    """TV-LQR sway feedback along a plan (the module docstring): u = u_k + K_k (x_hat - x_bar),
    held over each tick. x_hat's sway is the delayed sample predicted forward to now through
    the model under the inputs applied since (`compensate`, static) or the delayed sample
    itself; its joints are the command's own (the controller integrates what it sends, so a
    servo's lag is a disturbance the sway shows, not a joint error to chase)."""
    plan_us = jnp.asarray(plan_us)
    K = jnp.asarray(gains, plan_us.dtype)
    N = plan_us.shape[0]
    h = grid.tf / N
    dt, sub, L = grid.dt, grid.substeps, grid.latency
    roll = lambda x, us: predict_forward(x, us, dt, plan_params)

    def init(x0):
        # The reference x_bar and the command's own state at the ticks are rolled out
        # alongside, and the inputs of the last L ticks kept for the predictor.
        return x0, x0, jnp.zeros((L * sub, 4), plan_us.dtype)

    def tick(ctrl, sample, i):
        x_bar, x_cmd, applied = ctrl
        x_hat = predict_forward(sample, applied, dt, plan_params) if compensate else sample
        x_hat = x_hat.at[state.JOINTS].set(x_cmd[state.JOINTS]).at[state.JOINT_RATES].set(
            x_cmd[state.JOINT_RATES])
        k = jnp.clip(jnp.floor(grid.tick_time(i) / h).astype(jnp.int32), 0, N - 1)
        u_ff = plan_inputs_on_grid(plan_us, grid.tf, grid.step_times(i), dt)
        u = grid.until_tf(i, u_ff + (K[k] @ (x_hat - x_bar))[None])
        applied = jnp.concatenate([applied, u], axis=0)[u.shape[0]:]
        return (roll(x_bar, u_ff), roll(x_cmd, u), applied), u, ()

    return Controller(init, tick)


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
      `ClosedLoop` (`jaxdp.control.run_controller` with `open_loop` or `feedback`).
    """
    us = jnp.asarray(us)
    grid = grid_of(maneuver, sensor, substeps, us.dtype)
    controller = (open_loop(us, grid) if gains is None
                  else feedback(us, gains, plan_params, grid, compensate))
    return run_controller(maneuver, controller, us, plan_params, true_params, key, sensor,
                          substeps=substeps, ticks=ticks)
