"""Receding-horizon replanning: the rest of the maneuver planned again at every sensor tick.

At tick i (time t_i < tf) the replanner starts from an observer's state x_hat(t_i): the joints
are the command's own (the controller integrates what it sends, so a servo that lags behind is
a disturbance the sway shows, not a new start the plan would be shifted by), the sway the
model's prediction under the inputs sent, corrected by each delayed sample's innovation, with
the latency handled by prediction: by a fixed gain `observer_gain` on each component
(`observer="fixed"`, the default), or by a Kalman filter on the four sway states (th5, th5',
th6, th6'; `observer="kalman"`, `jaxdp.control.observer`): their covariance carried through
the model's Jacobian over each tick, grown by a white sway-acceleration noise of density
`process_noise` (what the model does not know), optionally with two states of a wandering
offset of the sway accelerations (`bias_noise`), and the gain weighing it against the sensor's
noise, so that the precise rate samples steady the angles through the dynamics. In the model
the filter tracks the sway several times closer than the fixed gain; in MuJoCo, where the
servos and the physics depart from the model systematically, it measured worse
(`ReplanConfig.observer`).
From there it solves the planner's own problem (eq. 27) for what is left
of the maneuver:

    minimise  sum_j (w / 2) |u_j - r_j|^2 + (p / 2) |x_M - x_f|^2,   x_0 = x_hat(t_i),

on M steps of (tf - t_i) / M (a shrinking horizon: the grid contracts with the time left, the
problem keeps its shape, so one compiled tick serves the whole maneuver), r the quintic's held
inputs on that grid (`jaxdp.planning.nominal.quintic_inputs` from t_i), by the configured
planner method, warm-started from the previous tick's solution resampled onto the new grid.
With an exact model and sensor the first tick's solution is the plan itself, and by the
principle of optimality later ticks keep it (up to the grid's change; tested).

Between ticks the solution's inputs are applied interpolated linearly between its steps'
midpoints (`interpolate_inputs`; the same velocity change as the held inputs over the horizon):
held inputs on a grid coarser than the plan's step every (tf - t_i) / M, which servos turn
into sway the model does not have (in MuJoCo, maneuver B at the design payload with no sensor
noise and the observer off: 0.55 % of the quintic's residual held, 0.16 % interpolated, the
plan's own open-loop figure).

The model the replanner solves on carries the payload estimate (`jaxdp.control.estimate`),
updated from the measured sway before each solve (certainty equivalence), or the plan's payload
if estimation is off. With less than `min_horizon` left the last solution runs out as it is:
corrections in the last instants would need accelerations without bound (the terminal penalty
of eq. 27 over a vanishing horizon). After tf the crane holds still.

`replan_tick` is one whole tick as one jitted call (the figure of merit for a real-time
controller: experiments/replan_tick_latency.py measures it); `replanning` builds the
`Controller` that `jaxdp.control.run_controller` runs.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .. import validation
from ..model import state
from ..model.maneuvers import Maneuver, goal_state
from ..model.params import CraneParams
from ..planning import models
from ..planning.nominal import quintic_inputs
from ..planning.planner import PlannerConfig, _optimize
from . import observer
from .estimate import EstimatorConfig, payload_estimator
from .loop import Controller, LoopGrid, Sensor, held_mean, predict_forward

__all__ = ["INTERPOLATIONS", "OBSERVERS", "ReplanConfig", "Replan", "replan_tick",
           "resample_inputs", "interpolate_inputs", "replanning"]

#: How a replanned solution is applied between ticks (`ReplanConfig.interpolation`).
INTERPOLATIONS = ("linear", "hold")
#: How the replanner's state follows the sensor (`ReplanConfig.observer`).
OBSERVERS = ("kalman", "fixed")


class ReplanConfig(NamedTuple):
    """Settings of the replanner (static, hashable).

    Attributes:
      planner: the solver of each tick (`PlannerConfig`; `steps` is M, the horizon's steps).
        The default, LNT about the warm start (one Gauss-Newton step from the previous
        solution, the Gramian solver) on M = 100 steps, is the fastest that measured as good
        as the iterated method (experiments/replan_tick_latency.py); the iterated method
        takes `passes` steps with a line search.
      min_horizon: no replanning with less than this left [s] (> 0): the last solution runs
        out. The default 0.1 s measured best in MuJoCo over the closed-loop fleet (p95 of the
        residual over the quintic's 0.34 %, against 0.35 % at 0.05 s, 0.37 % at 0.15 s,
        0.39 % at 0.25 s and 0.41 % at 0.4 s; the command's peak acceleration unchanged:
        experiments/observer_study.py).
      estimate: estimate the payload from the measured sway and replan with the estimate
        (False: replan on the plan's own crane).
      estimator: the estimator's settings (its payload range).
      observer: how the state the replanner starts from follows the delayed samples:
        "fixed" (default: the model's prediction moved by `observer_gain` times each sample's
        innovation) or "kalman" (a Kalman filter on the sway, the module docstring). Over the
        closed-loop fleet in MuJoCo (experiments/observer_study.py, min_horizon 0.25 s) the
        filter left p95 0.44 % of the quintic's residual at `process_noise` 0.01, 0.76 % at
        0.03 and 0.85 % at 0.003, against 0.39 % for the fixed gain 0.01.
      process_noise: the Kalman filter's sway-acceleration noise density q [deg/s^2/sqrt(Hz)]
        (> 0; default 0.01, the best of those measured): each tick adds
        q^2 (tick^3 / 3, tick^2 / 2; tick^2 / 2, tick) to each angle's and rate's covariance.
        Larger follows the model's errors faster and filters the noise less.
      bias_noise: the Kalman filter's sway-acceleration bias: a random walk of this density
        q_b [deg/s^2/sqrt(s)] on an offset of each sway acceleration that the filter
        estimates and predicts with (>= 0; 0, the default: no bias states;
        `jaxdp.control.observer`). Over the closed-loop fleet in MuJoCo, q = 0.01 with
        q_b = 0.03 left p95 0.54 % of the quintic's residual, against 0.34 % for the fixed
        gain (experiments/observer_study.py).
      observer_gain: alpha in (0, 1] of the fixed-gain observer (1: the delayed sample itself,
        predicted forward; smaller filters the sensor noise, which a plan from a noisy state
        otherwise carries into the residual). The default 0.01 measured best of 0.005, 0.01
        and 0.02 in MuJoCo over random scenarios with 0.1 deg of noise (min_horizon 0.25 s:
        p95 of the residual over the quintic's 0.39 %, against 0.42 % and 0.60 %;
        experiments/fleet_closed_loop.py), and of 0.007, 0.01 and 0.015 at min_horizon 0.1 s
        (0.35, 0.34 and 0.42 %; experiments/observer_study.py).
      interpolation: how the solution's inputs are applied between replans: "linear"
        (default: interpolated linearly between the midpoints of its steps, so the joints'
        accelerations change smoothly and servos see no step every M-th of the horizon) or
        "hold" (held over its steps, exactly as solved). Either way the next tick's replan
        starts from the state they led to.
    """

    planner: PlannerConfig = PlannerConfig(steps=100, method="lnt")
    min_horizon: float = 0.1
    estimate: bool = True
    estimator: EstimatorConfig = EstimatorConfig()
    observer: str = "fixed"
    process_noise: float = 0.01
    bias_noise: float = 0.0
    observer_gain: float = 0.01
    interpolation: str = "linear"

    def validate(self) -> ReplanConfig:
        """Raise `SettingError` naming the field out of its range; return self with the
        planner's defaults filled in."""
        validation.number("min_horizon", self.min_horizon, above=0, unit="s")
        validation.choice("observer", self.observer, OBSERVERS)
        validation.number("process_noise", self.process_noise, above=0, unit="deg/s^2/sqrt(Hz)")
        validation.number("bias_noise", self.bias_noise, at_least=0, unit="deg/s^2/sqrt(s)")
        validation.number("observer_gain", self.observer_gain, above=0, at_most=1)
        validation.choice("interpolation", self.interpolation, INTERPOLATIONS)
        return self._replace(planner=PlannerConfig(*self.planner).validate(),
                             estimator=EstimatorConfig(*self.estimator).validate())


class Replan(NamedTuple):
    """One tick's solution: held inputs over the rest of the maneuver.

    Attributes:
      us: inputs (M, 4), held over steps of `h` from `start`.
      start: the tick's time t_i [s]; h: the step (tf - t_i) / M [s].
      cost: eq. 27 of the solution on the replanner's model.
      iterations: planner passes taken; converged: the planner's verdict.
    """

    us: Float[Array, "M 4"]
    start: Float[Array, ""]
    h: Float[Array, ""]
    cost: Float[Array, ""]
    iterations: Int[Array, ""]
    converged: Bool[Array, ""]


def resample_inputs(us: Float[Array, "M 4"], start, h,
                    t: Float[Array, " T"]) -> Float[Array, "T 4"]:
    """Held inputs `us` (steps of `h` from `start`) read at times t (the first or last step's
    outside)."""
    k = jnp.clip(jnp.floor((t - start) / h).astype(jnp.int32), 0, us.shape[0] - 1)
    return us[k]


def interpolate_inputs(us: Float[Array, "M 4"], start, h,
                       t: Float[Array, " T"]) -> Float[Array, "T 4"]:
    """Held inputs `us` (steps of `h` from `start`) made piecewise linear: interpolated
    between the steps' midpoints, held at the first and last values outside them, read at
    times t."""
    s = jnp.clip((t - start) / h - 0.5, 0.0, us.shape[0] - 1)
    k = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, max(us.shape[0] - 2, 0))
    w = (s - k)[:, None]
    return (1.0 - w) * us[k] + w * us[jnp.minimum(k + 1, us.shape[0] - 1)]


def replan_tick(
    maneuver: Maneuver,
    x: Float[ArrayLike, " 12"],
    t: Float[ArrayLike, ""],
    guess: Float[ArrayLike, "M 4"] | None,
    params: CraneParams,
    config: PlannerConfig,
) -> Replan:
    """The rest of the maneuver from state `x` at time `t` < tf (the module docstring).

    Args:
      maneuver: the maneuver (goal, tf).
      x: the state now (the predicted measurement).
      t: now [s].
      guess: the warm start on the tick's grid (M, 4) (`resample_inputs` of the previous
        solution), or None for a cold start from the quintic's inputs.
      params: the crane to plan on (with the payload estimate).
      config: the planner (validated; `steps` is M).

    Returns:
      `Replan`.
    """
    x = jnp.asarray(x)
    dtype = x.dtype
    t = jnp.asarray(t, dtype)
    tf = jnp.asarray(maneuver.tf, dtype)
    M = config.steps
    h = (tf - t) / M
    ubar = quintic_inputs(maneuver.q0, maneuver.qf, tf, M, start=t).astype(dtype)
    x_goal = goal_state(maneuver).astype(dtype)
    model = models.single(x, x_goal, h, params, config.discretization, config.substeps,
                          config.unroll)
    with jax.default_matmul_precision("highest"):
        opt = _optimize(model, ubar, h, config, guess)
    return Replan(opt.us, t, h, opt.cost[-1], jnp.asarray(opt.iterations, jnp.int32),
                  jnp.asarray(opt.converged))


def replanning(plan_us: Float[ArrayLike, "N 4"], maneuver: Maneuver, plan_params: CraneParams,
               grid: LoopGrid, sensor: Sensor = Sensor(),
               config: ReplanConfig = ReplanConfig()) -> Controller:
    """Receding-horizon replanning from the plan `plan_us` (made for `plan_params`): a
    `Controller` for `jaxdp.control.run_controller` whose per-tick `info` holds the payload
    estimate ``mass`` [kg], whether the tick replanned (``replanned``), the planner's
    ``iterations`` and the observer's ``sway`` at the tick (th5, th5', th6, th6'), the state
    the tick planned from."""
    config = config.validate()
    plan_us = jnp.asarray(plan_us)
    dtype = plan_us.dtype
    M = config.planner.steps
    N = plan_us.shape[0]
    tf = grid.tf
    dt = grid.dt
    estimator = payload_estimator(plan_params, grid, sensor, config.estimator)

    tick_s = grid.substeps * dt
    R = observer.sensor_noise(sensor.sigma(dtype)[state.SWAY])
    Q = observer.process_noise(config.process_noise, tick_s, dtype)
    # the Kalman filter's sway-acceleration bias states (observer module docstring)
    n_bias = 2 if config.observer == "kalman" and config.bias_noise > 0 else 0
    if n_bias:
        G = observer.bias_input(tick_s, dtype)
        Q = jax.scipy.linalg.block_diag(Q, observer.bias_noise(config.bias_noise, tick_s, dtype))

    def init(x0):
        h0 = tf / M
        mids = (jnp.arange(M, dtype=dtype) + 0.5) * h0
        us = resample_inputs(plan_us, jnp.zeros((), dtype), tf / N, mids)
        current = Replan(us, jnp.zeros((), dtype), h0, jnp.zeros((), dtype),
                         jnp.zeros((), jnp.int32), jnp.array(True))
        # the initial state is known: the sway's covariance starts at zero; the bias's (if
        # carried) at one second of its random walk
        P0 = jnp.zeros((4 + n_bias, 4 + n_bias), dtype)
        if n_bias:
            P0 = P0.at[4:, 4:].set(observer.bias_noise(config.bias_noise, 1.0, dtype))
        sway_filter = (x0, jnp.broadcast_to(x0, (grid.latency + 1, 12)), P0,
                       jnp.zeros(n_bias, dtype))
        return current, estimator.init(x0), sway_filter

    def tick(ctrl, sample, i):
        current, est, (x_obs, past, P, bias) = ctrl
        t = grid.tick_time(i)
        if config.estimate:
            est = estimator.observe(est, sample, i)
            params = plan_params._replace(m=est.mass.astype(dtype))
        else:
            params = plan_params
        # The observer: its sway now, corrected by the delayed sample's innovation (the
        # correction shifts the predictions still waiting for their samples too, to first
        # order over the latency, so that no innovation is counted twice); its joints are the
        # command's own. The repeats of the first sample (i < latency) carry no news.
        innovation = (sample - past[0])[state.SWAY]
        if config.observer == "kalman":
            news = i >= grid.latency
            gain, after = observer.kalman_correct(P, R)
            gain, P = jnp.where(news, gain, 0.0), jnp.where(news, after, P)
            bias = bias + gain[4:] @ innovation
            gain = gain[:4]
        else:
            gain = config.observer_gain * jnp.eye(4, dtype=dtype)
        correction = jnp.zeros(12, dtype).at[state.SWAY].set(gain @ innovation)
        past = past + correction[None]
        x_hat = x_obs + correction

        def solve(current):
            h = (tf - t) / M
            mids = t + (jnp.arange(M, dtype=dtype) + 0.5) * h
            guess = resample_inputs(current.us, current.start, current.h, mids)
            return replan_tick(maneuver, x_hat, t, guess, params, config.planner)

        replan = (tf - t) >= config.min_horizon
        current = jax.lax.cond(replan, solve, lambda c: c, current)
        if config.interpolation == "linear":  # read at the fine steps' midpoints
            u = interpolate_inputs(current.us, current.start, current.h,
                                   grid.step_times(i) + 0.5 * dt)
        else:
            u = held_mean(current.us, current.start, current.h, grid.step_times(i), dt)
        u = grid.until_tf(i, u)
        if config.observer == "kalman":  # the prediction and its Jacobian in the sway
            def through(sway):
                x = predict_forward(x_hat.at[state.SWAY].set(sway), u, dt, params)
                return x[state.SWAY], x

            F, x_obs = jax.jacfwd(through, has_aux=True)(x_hat[state.SWAY])
            if n_bias:  # the bias's tick: [[F, G], [0, I]]
                x_obs = x_obs.at[state.SWAY].add(G @ bias)
                F = jnp.block([[F, G], [jnp.zeros((2, 4), dtype), jnp.eye(2, dtype=dtype)]])
            P = observer.kalman_predict(P, F, Q)
        else:
            x_obs = predict_forward(x_hat, u, dt, params)
        past = jnp.concatenate([past[1:], x_obs[None]], axis=0)
        info = {"mass": est.mass if config.estimate else jnp.asarray(plan_params.m, dtype),
                "replanned": replan, "iterations": jnp.where(replan, current.iterations, 0),
                "sway": x_hat[state.SWAY]}
        if n_bias:
            info["bias"] = bias
        return (current, est, (x_obs, past, P, bias)), u, info

    return Controller(init, tick)
