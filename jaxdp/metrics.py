"""The check: a plan judged on the nonlinear model (eqs. 10-11).

Residual sway (the paper's measure, Section IV): the maximum of |th5| and of |th6| over
[tf, tf + 6 s], with the crane held still at the pose it reached at tf
(`jaxdp.integrate.simulate_hold`). Also the peak joint rates and accelerations of the plan and
its terminal joint error (`Metrics`).

`resimulate` re-simulates a plan's held inputs with the `Check`'s RK4 steps, independently of
how the planner simulated them, so plans made with different N or discretizations are
compared on the same footing; `measure` measures a rollout already made; `judge` is the rule
that picks between them (a plan's own rollout is judged where the check's step is the
planner's).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from . import validation
from .integrate import simulate, simulate_hold
from .model import state
from .model.maneuvers import Maneuver, initial_state
from .model.params import CraneParams
from .planning.nominal import quintic_inputs
from .planning.robust import ParameterSamples

__all__ = ["Metrics", "Trajectory", "Check", "resimulate", "measure", "judge", "sampled_peak",
           "sample_residuals", "default_substeps", "validate_check_dt", "HOLD_TIME"]

HOLD_TIME = 6.0  # s, the paper's residual-sway window


class Metrics(NamedTuple):
    """Measures of one maneuver (SI units, radians).

    Attributes:
      residual_sway: max |th5| and max |th6| over [tf, tf + hold], shape (2,).
      peak_velocity: max |joint rate| over [0, tf], per joint, shape (4,).
      peak_acceleration: max |joint acceleration| over [0, tf], shape (4,).
      terminal_joint_error: |q(tf) - qf| per joint, shape (4,).
      terminal_joint_rate: |qd(tf)| per joint (the crane is then stopped), shape (4,).
      finite: whether the simulation stayed finite.
    """

    residual_sway: Float[Array, "*batch 2"]
    peak_velocity: Float[Array, "*batch 4"]
    peak_acceleration: Float[Array, "*batch 4"]
    terminal_joint_error: Float[Array, "*batch 4"]
    terminal_joint_rate: Float[Array, "*batch 4"]
    finite: Bool[Array, "*batch"]


class Trajectory(NamedTuple):
    """A simulated time history: times t, shape (T,), and states x, shape (T, 12)."""

    t: Float[Array, "*batch T"]
    x: Float[Array, "*batch T 12"]


def default_substeps(tf: float, steps: int, max_dt: float = 1e-3) -> int:
    """RK4 substeps per plan step so that the evaluation step is at most `max_dt` seconds."""
    return max(1, math.ceil(float(tf) / steps / max_dt - 1e-9))


def validate_check_dt(check_dt) -> float:
    """`check_dt` as a float if it is a step in (0, 0.1] s, else `SettingError`."""
    if not (validation.is_number(check_dt) and 0 < check_dt <= 0.1):
        raise validation.SettingError(
            "check_dt", f"check_dt must be a step in (0, 0.1] s, got {validation.shown(check_dt)}")
    return float(check_dt)


class Check(NamedTuple):
    """How a plan is judged on the nonlinear model: the integration of the check (static,
    hashable).

    Attributes:
      substeps: RK4 steps per plan step over [0, tf].
      hold_steps: samples of the residual window [tf, tf + hold_time]; the maxima are taken
        over them (`sampled_peak`).
      hold_substeps: RK4 steps per sample of the window.
      hold_time: the residual window [s] (the paper's 6 s).

    `Check.with_step(check_dt, tf_max, steps)` gives the check whose RK4 steps are at most
    `check_dt` seconds for plans of `steps` steps up to `tf_max`; the default, a 1 ms bound,
    is the library's evaluation standard.
    """

    substeps: int = 4
    hold_steps: int = 1200
    hold_substeps: int = 2
    hold_time: float = HOLD_TIME

    @classmethod
    def with_step(cls, check_dt: float, tf_max: float, steps: int) -> Check:
        """The check with RK4 steps of at most `check_dt` seconds (0 < check_dt <= 0.1).

        Over [0, tf] the substeps per plan step keep the step at most check_dt
        (`default_substeps`, for the longest tf, `tf_max`). Up to check_dt = 5 ms the window
        is sampled every 5 ms with 2.5 ms RK4 steps (1200 x 2 over 6 s, the default); above,
        one RK4 step per sample, at most check_dt apart (check_dt = 1/60: the 60 Hz of a
        controller, 360 samples).
        """
        check_dt = validate_check_dt(check_dt)
        substeps = default_substeps(tf_max, steps, check_dt)
        if check_dt <= 5e-3:
            return cls(substeps, 1200, 2)
        return cls(substeps, math.ceil(HOLD_TIME / check_dt - 1e-9), 1)


@functools.partial(jax.jit, static_argnames=("check", "unroll"))
def resimulate(
    us: Float[ArrayLike, "N 4"],
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    check: Check = Check(),
    unroll: int = 1,
) -> tuple[Metrics, Trajectory]:
    """Simulate held inputs on the nonlinear model with the check's steps and measure them.

    Args:
      us: joint accelerations held over steps of tf / N, shape (N, 4).
      maneuver: the maneuver (start state, goal, tf).
      params: crane parameters.
      check: the check's integration (static).
      unroll: `lax.scan` unrolling of the rollouts (static).

    Returns:
      (Metrics, Trajectory) with the trajectory over [0, tf + check.hold_time] (jitted;
      vmappable).

    Examples:
      >>> import jax.numpy as jnp, jaxdp
      >>> m = jaxdp.maneuver("B")
      >>> us, _ = jaxdp.plan_quintic(m, steps=35)  # the quintic baseline
      >>> check = jaxdp.Check(substeps=4, hold_steps=300, hold_substeps=1)
      >>> metrics, trajectory = jaxdp.resimulate(us, m, check=check)
      >>> trajectory.x.shape  # x_0 .. x_35, then 300 samples of the 6 s window
      (336, 12)
      >>> [round(float(v), 1) for v in jnp.degrees(metrics.residual_sway)]  # th5, th6 [deg]
      [8.7, 9.3]
    """
    N = us.shape[0]
    x0 = initial_state(maneuver).astype(us.dtype)
    xs = simulate(x0, us, maneuver.tf / N, params, check.substeps, unroll=unroll)
    return measure(xs, us, maneuver, params, check, unroll)


def measure(
    xs: Float[ArrayLike, "T 12"],
    us: Float[ArrayLike, "T-1 4"],
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    check: Check = Check(),
    unroll: int = 1,
) -> tuple[Metrics, Trajectory]:
    """Measure a maneuver from its rollout on the plan's grid (`resimulate` without the
    rollout).

    For a rollout already made with the check's step, such as `Plan.xs` (and
    `Plan.nominal_xs`, the quintic's) when the check runs on the planning grid: only the
    residual window after tf is simulated (`check.hold_steps` samples of `check.hold_substeps`
    RK4 steps; `check.substeps` is not used).

    Args:
      xs: states x_0 .. x_N under `us`, shape (N + 1, 12).
      us: the held inputs, shape (N, 4).
      maneuver, params, check, unroll: as for `resimulate`.

    Returns:
      (Metrics, Trajectory), as `resimulate`.
    """
    N = us.shape[0]
    h = maneuver.tf / N
    hold_time, hold_steps = check.hold_time, check.hold_steps
    hold = simulate_hold(xs[-1], hold_time, params, hold_steps, check.hold_substeps, unroll)
    window = jnp.concatenate([state.sway_angles(xs[-1:]), state.sway_angles(hold)], axis=0)
    metrics = Metrics(
        residual_sway=sampled_peak(jnp.abs(window)),
        peak_velocity=jnp.max(jnp.abs(state.joint_rates(xs)), axis=0),
        peak_acceleration=jnp.max(jnp.abs(us), axis=0),
        terminal_joint_error=jnp.abs(state.joints(xs[-1]) - maneuver.qf),
        terminal_joint_rate=jnp.abs(state.joint_rates(xs[-1])),
        finite=jnp.all(jnp.isfinite(xs)) & jnp.all(jnp.isfinite(hold)),
    )
    t = jnp.concatenate(
        [
            jnp.arange(N + 1, dtype=us.dtype) * h,
            maneuver.tf + hold_time * jnp.arange(1, hold_steps + 1, dtype=us.dtype) / hold_steps,
        ]
    )
    return metrics, Trajectory(t, jnp.concatenate([xs, hold], axis=0))


def judge(
    xs: Float[ArrayLike, "T 12"],
    us: Float[ArrayLike, "T-1 4"],
    maneuver: Maneuver,
    params: CraneParams,
    check: Check,
    planner_substeps: int = 1,
    unroll: int = 1,
) -> tuple[Metrics, Trajectory]:
    """Metrics of a plan by the check: its own rollout where the check's step is the
    planner's, else a re-simulation.

    Args:
      xs: the planner's rollout of `us` (`Plan.xs`), shape (N + 1, 12).
      us: the plan's held inputs, shape (N, 4).
      maneuver, params: as for `resimulate`.
      check: the check (static).
      planner_substeps: RK4 substeps per step of the planner's rollout (static;
        `PlannerConfig.substeps`). Equal to `check.substeps`, `xs` is what the check would
        compute: only the window is simulated (`measure`); otherwise `resimulate`.
      unroll: `lax.scan` unrolling (static).

    Returns:
      (Metrics, Trajectory).
    """
    if check.substeps == planner_substeps:
        return measure(xs, us, maneuver, params, check, unroll)
    return resimulate(us, maneuver, params, check, unroll)


def sampled_peak(a: Float[ArrayLike, " T *rest"]) -> Float[Array, "*rest"]:
    """max over axis 0 of samples `a` (T, ...) of a smooth signal, each interior local maximum
    refined by the vertex of the parabola through it and its two neighbours.

    The plain maximum of samples dt apart under-reads a swing of angular frequency w by up to
    (w dt)^2 / 8 of its amplitude (0.4 % at 60 Hz for w = 3 rad/s); the parabola's vertex
    leaves O((w dt)^4). Used on |sway|, whose kinks at zero are minima, never refined.
    """
    left, mid, right = a[:-2], a[1:-1], a[2:]
    curvature = left - 2.0 * mid + right
    is_peak = (mid >= left) & (mid >= right) & (curvature < 0)
    safe = jnp.where(is_peak, curvature, -1.0)
    # Vertex above the middle sample: (left - right)^2 / (-8 curvature), at most -curvature / 8.
    refined = jnp.where(is_peak, mid - (left - right) ** 2 / (8.0 * safe), mid)
    return jnp.maximum(jnp.max(a, axis=0), jnp.max(refined, axis=0, initial=-jnp.inf))


def sample_residuals(us: Float[ArrayLike, "N 4"], maneuver: Maneuver, samples: ParameterSamples,
                     check: Check = Check()) -> Float[Array, " S"]:
    """What held inputs `us` leave on each sample's crane over what the quintic leaves on it:
    the larger residual sway angle (`resimulate` with `check`) of `us` over the quintic's, per
    sample of a robust plan's `samples` (jitted; vmapped over the samples). The measure a
    robust plan's sample weights are balanced by (`jaxdp.search.balance.plan_balanced`)."""
    us = jnp.asarray(us)
    quintic = quintic_inputs(maneuver.q0, maneuver.qf, maneuver.tf, us.shape[0]).astype(us.dtype)
    return _sample_residuals(us, quintic, maneuver, samples, check)


@functools.partial(jax.jit, static_argnames=("check",))
def _sample_residuals(us, quintic, maneuver, samples, check):
    def one(params):
        left = lambda inputs: jnp.max(resimulate(inputs, maneuver, params, check)[0].residual_sway)
        return left(us) / left(quintic)

    return jax.vmap(one)(samples.params)
