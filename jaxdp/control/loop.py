"""The closed loop on the model: a sensor at 60 Hz, a controller, the crane between the ticks.

A controller (`Controller`) runs at the sensor's rate. At tick i (time t_i = i / rate) the
sensor samples the true state: the sway th5, th6 and their rates with Gaussian noise, the joints
and joint rates exactly (the crane's own encoders). The controller receives the sample taken
`latency` ticks before, and returns the joint accelerations for the `substeps` fine RK4 steps
until the next tick; the crane (`true_params`: its payload, its damping) moves under them.

`run_controller` simulates that on a fine grid (`loop_grid`: RK4 steps of at most 1 ms, the
ticks covering tf plus the hold time over which residual sway is measured) and returns a
`ClosedLoop`: the true state, the applied inputs, and, for comparison, the plan's reference
state on the same grid and the controller's correction to the plan's inputs. After tf the
crane holds still (joint rates and inputs zero) and the sway decays on its own. The
controllers apply, over each fine step, the mean of their held inputs over it
(`held_mean`), so the joints follow the plan exactly whether or not its grid and the loop's
align.

Controllers (`jaxdp.control.open_loop`, `feedback`, `replanning`) are pairs of pure functions
over their own state, so the whole loop is one `lax.scan`: jit it, vmap it over keys, payloads
or maneuvers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from .. import validation
from ..integrate import hermite_joint_stages, rk4_step
from ..metrics import HOLD_TIME
from ..model import state
from ..model.dynamics import sway_forcing
from ..model.maneuvers import Maneuver, initial_state
from ..model.params import CraneParams

__all__ = ["Sensor", "Controller", "LoopGrid", "ClosedLoop", "loop_grid", "run_controller",
           "plan_inputs_on_grid", "predict_forward", "measured_forcing"]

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

    def sigma(self, dtype=None) -> Float[Array, " 12"]:
        """The noise's standard deviation per state component [rad, rad/s] (zero on the
        joints)."""
        s = jnp.zeros(12, dtype).at[state.SWAY_ANGLES].set(self.noise_deg * _DEG)
        return s.at[state.SWAY_RATES].set(self.noise_rate_deg_s * _DEG)


class LoopGrid(NamedTuple):
    """What every controller is told about the loop's time grid (static but for `tf`).

    Attributes:
      tf: the maneuver's time [s] (may be traced).
      dt: the fine RK4 step [s], 1 / (rate_hz substeps).
      substeps: fine steps a tick.
      latency: the sensor's latency in ticks.
    """

    tf: Float[Array, ""]
    dt: Float[Array, ""]
    substeps: int
    latency: int

    def tick_time(self, i) -> Float[Array, ""]:
        """t_i, the time of tick i [s]."""
        return i * self.substeps * self.dt

    def step_times(self, i) -> Float[Array, " substeps"]:
        """The start times of tick i's fine steps [s]."""
        return (i * self.substeps + jnp.arange(self.substeps)) * self.dt

    def until_tf(self, i, u: Float[Array, "substeps 4"]) -> Float[Array, "substeps 4"]:
        """Tick i's inputs with those of the fine steps from tf on set to zero (the hold)."""
        return jnp.where((self.step_times(i) < self.tf)[:, None], u, 0.0)


class Controller(NamedTuple):
    """A controller as two pure functions (optax-style):

    * ``init(x0) -> state``: its state before the first tick, from the known initial state;
    * ``tick(state, sample, i) -> (state, u, info)``: at tick i, given the sensor sample
      taken `latency` ticks before (12,), the joint accelerations u (substeps, 4) to apply
      until the next tick, zero from tf on, and what the controller reports of the tick (a
      pytree, recorded per tick in `ClosedLoop.info`; () for none).
    """

    init: Callable[[Array], Any]
    tick: Callable[[Any, Array, Array], tuple[Any, Array]]


class ClosedLoop(NamedTuple):
    """A closed-loop run on the fine grid (leading batch axes if vmapped).

    Attributes:
      t: times of the grid [s], (T + 1,).
      x: the true state, (T + 1, 12).
      reference: the planned (nominal) state x_bar on the same grid, (T + 1, 12).
      u: the applied inputs, (T, 4) (zero after tf).
      correction: the applied inputs less the plan's, held over each step, (T, 4).
      residual_sway: max |th5|, |th6| of the true state over [tf, tf + hold_time], (2,).
      finite: the run stayed finite.
      info: the controller's per-tick reports, each leaf with a leading axis of ticks (the
        replanner's payload estimate, for one).
    """

    t: Float[Array, "*batch T+1"]
    x: Float[Array, "*batch T+1 12"]
    reference: Float[Array, "*batch T+1 12"]
    u: Float[Array, "*batch T 4"]
    correction: Float[Array, "*batch T 4"]
    residual_sway: Float[Array, "*batch 2"]
    finite: Bool[Array, "*batch"]
    info: Any = ()


def loop_grid(tf: float, sensor: Sensor = Sensor(), max_dt: float = 1e-3,
              hold_time: float = HOLD_TIME) -> tuple[int, int]:
    """(substeps a tick, ticks) of the closed loop's grid: RK4 steps of at most `max_dt`, the
    ticks covering [0, tf + hold_time]."""
    tick = 1.0 / sensor.rate_hz
    substeps = max(1, math.ceil(tick / max_dt - 1e-9))
    return substeps, math.ceil((tf + hold_time) / tick - 1e-9)


def held_mean(us: Float[Array, "M 4"], start, h, t: Float[Array, " T"],
              dt) -> Float[Array, "T 4"]:
    """The mean over [t, t + dt] of inputs `us` held over steps of `h` from `start` (zero
    outside [start, start + M h]): exactly what a fine step of `dt` from t must apply for the
    joint rates to follow the held inputs without drift, whether or not the grids align."""
    M = us.shape[0]

    def rate(tau):  # the integral of the held inputs from start to tau, (T, 4)
        s = jnp.clip((tau - start) / h, 0.0, M)
        k = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, M - 1)
        before = jnp.concatenate([jnp.zeros((1, 4), us.dtype), jnp.cumsum(us, axis=0)])[k]
        return h * (before + (s - k)[:, None] * us[k])

    return (rate(t + dt) - rate(t)) / dt


def plan_inputs_on_grid(us: Float[Array, "N 4"], tf, t: Float[Array, " T"],
                        dt) -> Float[Array, "T 4"]:
    """The plan's inputs over fine steps of `dt` from times t (`held_mean`; zero from tf on)."""
    return held_mean(us, 0.0, tf / us.shape[0], t, dt)


def predict_forward(sample: Float[Array, " 12"], applied: Float[Array, "L 4"], dt,
                    params: CraneParams) -> Float[Array, " 12"]:
    """A state carried through the model under held fine-step inputs: a delayed sample to now
    under the inputs applied since (a Smith predictor), or an estimate through a tick;
    `applied` may be empty."""
    if applied.shape[0] == 0:
        return sample
    return jax.lax.scan(lambda z, u: (rk4_step(z, u, dt, params), None), sample, applied)[0]


def measured_forcing(last: Float[Array, " 12"], sample: Float[Array, " 12"], grid: LoopGrid,
                     params: CraneParams) -> Float[Array, "substeps 4 8"]:
    """The crane's forcing of the sway (`jaxdp.model.dynamics.sway_forcing`) at the RK4 stages
    of the fine steps between two samples one tick apart, from the encoders: the joints
    follow the cubic through both samples' positions and rates
    (`jaxdp.integrate.hermite_joint_stages`), so a servo's lag is in it."""
    q, qd, u = hermite_joint_stages(last[state.JOINTS], last[state.JOINT_RATES],
                                    sample[state.JOINTS], sample[state.JOINT_RATES],
                                    grid.substeps * grid.dt, grid.substeps)
    per_stage = jax.vmap(sway_forcing, in_axes=(0, 0, 0, None))
    return jax.vmap(per_stage, in_axes=(0, 0, 0, None))(q, qd, u, params)


def run_controller(
    maneuver: Maneuver,
    controller: Controller,
    plan_us: Float[ArrayLike, "N 4"],
    plan_params: CraneParams,
    true_params: CraneParams,
    key: Array,
    sensor: Sensor = Sensor(),
    *,
    substeps: int,
    ticks: int,
) -> ClosedLoop:
    """Run `controller` on a crane that may not be the plan's (jittable with `substeps`,
    `ticks` and `sensor` static; `loop_grid` gives the grid).

    Args:
      maneuver: the maneuver (start, tf).
      controller: a `Controller` built for the same grid (`grid_of`).
      plan_us: the plan the controller executes, (N, 4): its rollout on `plan_params` is the
        run's reference, and the correction is measured against it.
      plan_params: the crane the plan assumes; true_params: the crane that moves.
      key: `jax.random` key of the sensor noise.
      sensor: sampling, noise and latency (static).
      substeps: RK4 steps a tick; ticks: ticks simulated, from t = 0 (both static).

    Returns:
      `ClosedLoop`.
    """
    plan_us = jnp.asarray(plan_us)
    dtype = plan_us.dtype
    grid = grid_of(maneuver, sensor, substeps, dtype)
    T = ticks * substeps
    x0 = initial_state(maneuver).astype(dtype)
    t = jnp.arange(T + 1, dtype=dtype) * grid.dt
    u_ff = plan_inputs_on_grid(plan_us, grid.tf, t[:-1], grid.dt)

    def held_step(params):  # one fine step; from tf on the crane holds (joint rates zero)
        def step(z, u_t):
            u_, t_ = u_t
            z = rk4_step(jnp.where(t_ >= grid.tf, state.stop_joints(z), z), u_, grid.dt, params)
            return z, z
        return step

    _, ref = jax.lax.scan(held_step(plan_params), x0, (u_ff, t[:-1]))
    reference = jnp.concatenate([x0[None], ref], axis=0)

    noise = jax.random.normal(key, (ticks, 12), dtype) * sensor.sigma(dtype)[None]
    L = sensor.latency

    def tick(carry, i):
        x, ctrl, samples = carry
        samples = jnp.concatenate([samples[1:], (x + noise[i])[None]], axis=0)
        ctrl, u, info = controller.tick(ctrl, samples[0], i)
        u = grid.until_tf(i, u)
        x_end, xs = jax.lax.scan(held_step(true_params), x, (u, grid.step_times(i)))
        return (x_end, ctrl, samples), (xs, u, info)

    first = jnp.broadcast_to(x0 + noise[0], (L + 1, 12))
    init = (x0, controller.init(x0), first)
    _, (xs, u, info) = jax.lax.scan(tick, init, jnp.arange(ticks))
    x = jnp.concatenate([x0[None], xs.reshape(T, 12)], axis=0)
    u = u.reshape(T, 4)
    after = (t >= grid.tf)[:, None]
    sway = jnp.abs(state.sway_angles(x))
    residual = jnp.max(jnp.where(after, sway, 0.0), axis=0)
    finite = jnp.all(jnp.isfinite(x))
    return ClosedLoop(t, x, reference, u, u - u_ff, residual, finite, info)


def grid_of(maneuver: Maneuver, sensor: Sensor, substeps: int, dtype=None) -> LoopGrid:
    """The `LoopGrid` of a maneuver's loop (`loop_grid` gives `substeps`)."""
    dt = jnp.asarray(1.0 / sensor.rate_hz / substeps, dtype)
    return LoopGrid(jnp.asarray(maneuver.tf, dtype), dt, substeps, sensor.latency)
