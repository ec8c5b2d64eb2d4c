"""Quality measures of a planned maneuver, on the nonlinear model.

Residual sway (the paper's measure, Section IV): the maximum of |th5| and of
|th6| over [tf, tf + 6 s], with the crane held still at the pose it reached
at tf (`jaxdp.sim.simulate_hold`). Also the peak joint rates and
accelerations of the plan and its terminal joint error.

The plan's held inputs are re-simulated here with `substeps` RK4 steps per
plan step, independently of how the planner simulated them, so plans made
with different N or discretizations are compared on the same footing.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .crane.params import CraneParams
from .maneuvers import Maneuver, initial_state
from .sim import simulate, simulate_hold

__all__ = ["Metrics", "Trajectory", "evaluate", "measure", "sampled_peak", "check_steps",
           "default_substeps", "HOLD_TIME"]

HOLD_TIME = 6.0  # s, the paper's residual-sway window
_Q = np.array([0, 2, 4, 6])
_QD = np.array([1, 3, 5, 7])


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

    residual_sway: jnp.ndarray
    peak_velocity: jnp.ndarray
    peak_acceleration: jnp.ndarray
    terminal_joint_error: jnp.ndarray
    terminal_joint_rate: jnp.ndarray
    finite: jnp.ndarray


class Trajectory(NamedTuple):
    """A simulated time history: times t, shape (T,), and states x, shape (T, 12)."""

    t: jnp.ndarray
    x: jnp.ndarray


def default_substeps(tf: float, steps: int, max_dt: float = 1e-3) -> int:
    """RK4 substeps per plan step so that the evaluation step is at most `max_dt` seconds."""
    return max(1, math.ceil(float(tf) / steps / max_dt - 1e-9))


def evaluate(
    us,
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    substeps: int = 4,
    hold_time: float = HOLD_TIME,
    hold_steps: int = 1200,
    hold_substeps: int = 2,
    unroll: int = 1,
):
    """Simulate held inputs and measure the maneuver.

    Args:
      us: joint accelerations held over steps of tf / N, shape (N, 4).
      maneuver: the maneuver (start state, goal, tf).
      params: crane parameters.
      substeps: RK4 steps per plan step over [0, tf] (static).
      hold_time: residual window after tf [s].
      hold_steps: samples in the window (static); the maximum is taken over them.
      hold_substeps: RK4 steps per sample (static).
      unroll: `lax.scan` unrolling of the rollouts (static).

    Returns:
      (Metrics, Trajectory) with the trajectory over [0, tf + hold_time].
    """
    N = us.shape[0]
    x0 = initial_state(maneuver).astype(us.dtype)
    xs = simulate(x0, us, maneuver.tf / N, params, substeps, unroll=unroll)
    return measure(xs, us, maneuver, params, hold_time, hold_steps, hold_substeps, unroll)


def measure(
    xs,
    us,
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    hold_time: float = HOLD_TIME,
    hold_steps: int = 1200,
    hold_substeps: int = 2,
    unroll: int = 1,
):
    """Measure a maneuver from its rollout on the plan's grid (`evaluate` without the rollout).

    For a rollout already made with the check's step, such as `Plan.xs` (and
    `Plan.nominal_xs`, the quintic's) when the check runs on the planning grid: only the
    residual window after tf is simulated.

    Args:
      xs: states x_0 .. x_N under `us`, shape (N + 1, 12).
      us: the held inputs, shape (N, 4).
      maneuver, params, hold_time, hold_steps, hold_substeps, unroll: as for `evaluate`.

    Returns:
      (Metrics, Trajectory), as `evaluate`.
    """
    N = us.shape[0]
    h = maneuver.tf / N
    hold = simulate_hold(xs[-1], hold_time, params, hold_steps, hold_substeps, unroll)
    window = jnp.concatenate([xs[-1:, jnp.array([8, 10])], hold[:, jnp.array([8, 10])]], axis=0)
    metrics = Metrics(
        residual_sway=sampled_peak(jnp.abs(window)),
        peak_velocity=jnp.max(jnp.abs(xs[:, _QD]), axis=0),
        peak_acceleration=jnp.max(jnp.abs(us), axis=0),
        terminal_joint_error=jnp.abs(xs[-1, _Q] - maneuver.qf),
        terminal_joint_rate=jnp.abs(xs[-1, _QD]),
        finite=jnp.all(jnp.isfinite(xs)) & jnp.all(jnp.isfinite(hold)),
    )
    t = jnp.concatenate(
        [
            jnp.arange(N + 1, dtype=us.dtype) * h,
            maneuver.tf + hold_time * jnp.arange(1, hold_steps + 1, dtype=us.dtype) / hold_steps,
        ]
    )
    return metrics, Trajectory(t, jnp.concatenate([xs, hold], axis=0))


def sampled_peak(a):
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


def check_steps(tf: float, steps: int, check_dt: float = 1e-3) -> tuple[int, int, int]:
    """Integration settings of the nonlinear check for a step bound `check_dt` [s].

    Returns (substeps, hold_steps, hold_substeps): RK4 substeps per plan step over [0, tf]
    (step at most check_dt, `default_substeps`), and the residual window's samples and RK4
    steps per sample. Up to check_dt = 5 ms the window is sampled every 5 ms with 2.5 ms RK4
    steps (1200 x 2 over 6 s, the default); above, one RK4 step per sample, at most check_dt
    apart (check_dt = 1/60: the 60 Hz of a controller, 360 samples). Raises ValueError
    unless 0 < check_dt <= 0.1 s.
    """
    if not (isinstance(check_dt, (int, float, np.floating)) and 0 < check_dt <= 0.1):
        raise ValueError(f"check_dt must be a step in (0, 0.1] s, got {check_dt!r}")
    check_dt = float(check_dt)
    substeps = default_substeps(tf, steps, check_dt)
    if check_dt <= 5e-3:
        return substeps, 1200, 2
    return substeps, math.ceil(HOLD_TIME / check_dt - 1e-9), 1


evaluate_jit = jax.jit(
    evaluate, static_argnames=("substeps", "hold_steps", "hold_substeps", "unroll")
)
