"""Actuator limits and sway bounds: peaks, smooth peaks and the verdict on a plan.

A plan (held joint accelerations u_0 .. u_{N-1}, h = tf / N) is **feasible** when, on the
nonlinear model (`jaxdp.metrics.resimulate`, the plan re-simulated with RK4 substeps), its
values are finite, the actuators can follow it and its joints keep within their ranges:

* |qd_j(t)| <= vmax_j on [0, tf] for each joint j (`CraneParams.velocity_limit`); under held
  inputs qd is piecewise linear, so its maximum over the grid points is the maximum over t;
* |u_j| <= amax_j (`CraneParams.acceleration_limit`; u is eq. 24's input, piecewise constant);
* `CraneParams.joint_lower` <= q_j(t) <= `joint_upper` on [0, tf]: `joint_range_values`
  normalizes a pose's distance past either end by the range's half-span (the form the
  constrained planner, `jaxdp.planning.constrained`, keeps <= 0 at every step), and
  `joint_range_use` judges a plan's whole motion with it, exactly (under held inputs each
  joint is a parabola within a step, `joint_extremes`). `LimitReport.joint_range` holds it,
  one entry a joint (`JOINT_RANGE_NAMES`, <= 0 within); `joint_range_reasons` words a joint
  past its range for a verdict.

It is **ok**, the verdict every front end reports (the same for every method), when it is
feasible and meets the user's tolerances (`SafetyBounds`):

* residual sway, max |th5| and max |th6| over [tf, tf + 6 s] (the paper's measure, crane held
  still after tf) <= `SafetyBounds.residual_sway_deg` (default 0.5 deg);
* optionally, the sway during the maneuver, max |th5| and |th6| over [0, tf] (sampled at the
  plan's grid points), <= `SafetyBounds.max_sway_deg` (default None: no bound);
* the goal is reached: |q_j(tf) - qf_j| <= `SafetyBounds.terminal_tol` (rad or m);
* every value is finite.

Each condition is a normalized constraint g = value / bound - 1 (met: g <= 0), in the
fixed order `CONSTRAINT_NAMES` (13 entries; a disabled sway bound gives g = -1). `violation`
is the largest of these and of the four joint-range entries (inf when not finite), so a plan
is ok iff violation <= 0; feasible iff the first eight (the actuators') and the joint ranges
are met. The minimum-tf search (`jaxdp.search`) looks for the shortest tf whose plan is ok.
`check_plan`, the batch path (`jaxdp.fleet.plan_batch`), the tf search and `jaxdp plan` /
`evaluate` all judge with `limit_report`, so they judge alike.

The maxima are not differentiable where the maximizing sample changes. `soft_abs_max` is a
log-sum-exp surrogate with a one-sided, bounded bias (max |v| <= soft <= max |v| + T log(2 n));
`smooth_constraints` builds the same 13 constraints from it (not the joint ranges), on the
planner's own rollout and a coarser hold simulation, for gradient-based search
(`jaxdp.search`). Feasibility is always judged with the true maxima and the exact joint
ranges (`limit_report`, `check_plan`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from . import units, validation
from .integrate import simulate_hold
from .metrics import HOLD_TIME, Check, Metrics, Trajectory, resimulate
from .model import state
from .model.maneuvers import Maneuver
from .model.params import CraneParams
from .model.validity import joint_extremes, joint_range_values

__all__ = [
    "SafetyBounds",
    "LimitReport",
    "CONSTRAINT_NAMES",
    "ACTUATORS",
    "RESIDUAL_SWAY",
    "SWAY",
    "TERMINAL",
    "plan_peaks",
    "soft_abs_max",
    "constraint_vector",
    "limit_report",
    "check_plan",
    "smooth_constraints",
    "limits_array",
    "validate_limits",
    "JOINT_RANGE_NAMES",
    "joint_range_values",
    "joint_extremes",
    "joint_range_use",
    "joint_range_reasons",
]

_DEG = math.pi / 180.0

#: Order of the normalized constraints (value / bound - 1 <= 0).
CONSTRAINT_NAMES = (
    tuple(f"velocity {j}" for j in state.JOINT_NAMES)
    + tuple(f"acceleration {j}" for j in state.JOINT_NAMES)
    + ("residual sway th5", "residual sway th6", "sway th5", "sway th6", "terminal error")
)
#: The groups of `CONSTRAINT_NAMES`, slices of the constraint vector: the actuator limits (a
#: feasible plan meets these), the residual sway, the sway during the maneuver, the goal.
ACTUATORS, RESIDUAL_SWAY, SWAY, TERMINAL = slice(0, 8), slice(8, 10), slice(10, 12), slice(12, 13)
#: The joint ranges' entries (`joint_range_use`), one a joint.
JOINT_RANGE_NAMES = tuple(f"joint range {j}" for j in state.JOINT_NAMES)


class SafetyBounds(NamedTuple):
    """The tolerances of an ok plan: sway and goal bounds (static, hashable; the actuator
    limits are in `CraneParams`).

    Attributes:
      residual_sway_deg: bound on max |th5| and max |th6| over [tf, tf + 6 s] (deg), > 0.
      max_sway_deg: bound on |th5| and |th6| during the maneuver (deg), > 0, or None (no
        bound).
      terminal_tol: bound on |q_j(tf) - qf_j| [rad for th1-th3, m for d4], > 0.
    """

    residual_sway_deg: float = 0.5
    max_sway_deg: float | None = None
    terminal_tol: float = 1e-3

    def validate(self) -> SafetyBounds:
        """Raise `SettingError` naming the field if a bound is not a finite number > 0."""
        validation.number("residual_sway_deg", self.residual_sway_deg, above=0, unit="deg")
        if self.max_sway_deg is not None:
            validation.number("max_sway_deg", self.max_sway_deg, above=0, unit="deg")
        validation.number("terminal_tol", self.terminal_tol, above=0)
        return self


class LimitReport(NamedTuple):
    """Peaks of a plan, whether it is feasible and whether it is ok (SI units, radians;
    leading batch axes if vmapped).

    Attributes:
      peak_velocity: max |joint rate| over [0, tf], per joint, shape (4,).
      peak_acceleration: max |joint acceleration|, shape (4,).
      residual_sway: max |th5|, |th6| over [tf, tf + 6 s], shape (2,).
      peak_sway: max |th5|, |th6| over [0, tf] (at the plan's grid points), shape (2,).
      terminal_joint_error: |q(tf) - qf|, shape (4,).
      constraints: normalized constraints (value / bound - 1), shape (13,), `CONSTRAINT_NAMES`.
      violation: the largest of `constraints` and `joint_range` (inf if not finite),
        shape ().
      feasible: finite, the velocity and acceleration limits hold and every joint keeps
        within its range, shape () bool.
      ok: violation <= 0: feasible, and every sway and goal bound holds, shape () bool.
      finite: the simulation stayed finite, shape () bool.
      joint_range: how far each joint goes past its range over [0, tf], a fraction of the
        range's half-span (`joint_range_use`; <= 0 within), shape (4,) (`JOINT_RANGE_NAMES`).
    """

    peak_velocity: Float[ArrayLike, "*batch 4"]
    peak_acceleration: Float[ArrayLike, "*batch 4"]
    residual_sway: Float[ArrayLike, "*batch 2"]
    peak_sway: Float[ArrayLike, "*batch 2"]
    terminal_joint_error: Float[ArrayLike, "*batch 4"]
    constraints: Float[ArrayLike, "*batch 13"]
    violation: Float[ArrayLike, "*batch"]
    feasible: Bool[ArrayLike, "*batch"]
    ok: Bool[ArrayLike, "*batch"]
    finite: Bool[ArrayLike, "*batch"]
    joint_range: Float[ArrayLike, "*batch 4"]


def validate_limits(params: CraneParams) -> None:
    """Raise `SettingError` unless params.velocity_limit and acceleration_limit are 4 finite
    numbers > 0 each (concrete values)."""
    for name in ("velocity_limit", "acceleration_limit"):
        v = np.asarray(getattr(params, name), float)
        if v.shape != (4,) or not (np.all(np.isfinite(v)) and np.all(v > 0)):
            raise validation.SettingError(
                name, f"{name} must be 4 finite numbers > 0, got {v.tolist()}")


def limits_array(
    params: CraneParams, dtype=None
) -> tuple[Float[Array, " 4"], Float[Array, " 4"]]:
    """(velocity_limit, acceleration_limit) as arrays of shape (4,) (traceable)."""
    v = jnp.stack([jnp.asarray(x, dtype) for x in params.velocity_limit])
    a = jnp.stack([jnp.asarray(x, dtype) for x in params.acceleration_limit])
    return v, a


def plan_peaks(
    xs: Float[ArrayLike, "T 12"], us: Float[ArrayLike, "T-1 4"]
) -> tuple[Float[Array, " 4"], Float[Array, " 4"]]:
    """Exact peak |joint rate| and |joint acceleration| of held inputs and their rollout.

    Args:
      xs: rollout (for instance `Plan.xs`), shape (N + 1, 12).
      us: held joint accelerations (`Plan.us`), shape (N, 4).

    Returns:
      (peak_velocity, peak_acceleration), each shape (4,). Under held inputs the joint rates
      are linear within a step, so these are the maxima over [0, tf].
    """
    return jnp.max(jnp.abs(state.joint_rates(xs)), axis=0), jnp.max(jnp.abs(us), axis=0)


def soft_abs_max(
    v: Float[ArrayLike, " ..."], temperature: Float[ArrayLike, ""], axis: int = 0
) -> Float[Array, " ..."]:
    """Smooth surrogate of max |v| along `axis`: T log sum_i (exp(v_i / T) + exp(-v_i / T)).

    It is smooth everywhere (also at v = 0) and biased upwards by a bounded amount:
    max |v| <= soft_abs_max(v) <= max |v| + T log(2 n), n the number of entries; for samples
    of a smooth peak the bias is about T log(number of samples within ~T of the peak). Scale
    v first (jaxdp divides by the bound, so T is a fraction of it).

    Args:
      v: values, any shape.
      temperature: T > 0 (scalar).
      axis: the axis reduced.
    """
    both = jnp.concatenate([v, -v], axis=axis) / temperature
    return temperature * jax.scipy.special.logsumexp(both, axis=axis)


def constraint_vector(
    peak_velocity: Float[ArrayLike, " 4"],
    peak_acceleration: Float[ArrayLike, " 4"],
    residual_sway: Float[ArrayLike, " 2"],
    peak_sway: Float[ArrayLike, " 2"],
    terminal_joint_error: Float[ArrayLike, " 4"] | Float[ArrayLike, ""],
    params: CraneParams,
    bounds: SafetyBounds,
) -> Float[Array, " 13"]:
    """The normalized constraints value / bound - 1, shape (13,) (`CONSTRAINT_NAMES`).

    `terminal_joint_error` may be shape (4,) (reduced by max) or a scalar already reduced
    (normalized by `bounds.terminal_tol` either way). A disabled sway bound gives -1.
    """
    dtype = jnp.result_type(peak_velocity)
    vmax, amax = limits_array(params, dtype)
    thr = bounds.residual_sway_deg * _DEG
    if bounds.max_sway_deg is None:
        sway = -jnp.ones(2, dtype)
    else:
        sway = peak_sway / (bounds.max_sway_deg * _DEG) - 1.0
    term = jnp.max(jnp.atleast_1d(terminal_joint_error)) / bounds.terminal_tol - 1.0
    return jnp.concatenate([
        peak_velocity / vmax - 1.0,
        peak_acceleration / amax - 1.0,
        residual_sway / thr - 1.0,
        sway,
        term[None],
    ])  # fmt: skip


def _report(peaks_v, peaks_a, residual, peak_sway, term_err, finite, ranges, params, bounds):
    g = constraint_vector(peaks_v, peaks_a, residual, peak_sway, term_err, params, bounds)
    finite = finite & jnp.all(jnp.isfinite(g)) & jnp.all(jnp.isfinite(ranges))
    violation = jnp.where(finite, jnp.maximum(jnp.max(g), jnp.max(ranges)), jnp.inf)
    within = finite & jnp.all(g[ACTUATORS] <= 0.0) & jnp.all(ranges <= 0.0)
    return LimitReport(
        peak_velocity=peaks_v,
        peak_acceleration=peaks_a,
        residual_sway=residual,
        peak_sway=peak_sway,
        terminal_joint_error=term_err,
        constraints=g,
        violation=violation,
        feasible=within,
        ok=violation <= 0.0,
        finite=finite,
        joint_range=ranges,
    )


def limit_report(
    metrics: Metrics,
    trajectory: Trajectory,
    steps: int,
    params: CraneParams = CraneParams(),
    bounds: SafetyBounds = SafetyBounds(),
    *,
    us: Float[ArrayLike, "N 4"],
) -> LimitReport:
    """Peaks, feasibility and the verdict of a plan from its check (`jaxdp.metrics.resimulate`
    or `judge`).

    Args:
      metrics, trajectory: `resimulate(us, maneuver, params, check)`'s outputs.
      steps: the plan's N (the first N + 1 trajectory samples are the maneuver's grid, their
        times 0, h, .., tf).
      params: the crane (its velocity and acceleration limits and its joint ranges are used).
      bounds: sway and goal bounds.
      us: the plan's held accelerations, shape (N, 4) (keyword only, required): with the
        grid's states they give each joint's exact extremes between the grid points, which
        the joint ranges are judged on (`joint_range_use`).

    Returns:
      `LimitReport`.
    """
    grid = trajectory.x[: steps + 1]
    peak_sway = jnp.max(jnp.abs(state.sway_angles(grid)), axis=0)
    ranges = joint_range_use(grid, us, trajectory.t[1] - trajectory.t[0], params)
    return _report(metrics.peak_velocity, metrics.peak_acceleration, metrics.residual_sway,
                   peak_sway, metrics.terminal_joint_error, metrics.finite, ranges, params,
                   bounds)


@functools.partial(jax.jit, static_argnames=("bounds", "check"))
def check_plan(
    us: Float[ArrayLike, "N 4"],
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    bounds: SafetyBounds = SafetyBounds(),
    check: Check = Check(substeps=10),
) -> LimitReport:
    """Re-simulate held inputs on the nonlinear model and report peaks, the joint ranges,
    feasibility and the verdict (`LimitReport.ok`).

    Args:
      us: held joint accelerations (`Plan.us`), shape (N, 4).
      maneuver: the maneuver (its tf sets h = tf / N).
      params: the crane (dynamics, limits and joint ranges).
      bounds: sway and goal bounds (static).
      check: the check's integration (static); `Check.with_step(1e-3, tf, N)` gives RK4 steps
        of at most 1 ms, the library's evaluation standard.

    Returns:
      `LimitReport` (jitted; vmappable).

    Examples:
      >>> import jaxdp
      >>> from jaxdp.limits import check_plan
      >>> m = jaxdp.maneuver("B")
      >>> p = jaxdp.plan(m, config=jaxdp.PlannerConfig(steps=50, method="lnt"))
      >>> bool(check_plan(p.us, m, check=jaxdp.Check(substeps=70)).feasible)
      True
    """
    metrics, trajectory = resimulate(us, maneuver, params, check)
    return limit_report(metrics, trajectory, us.shape[0], params, bounds, us=us)


def smooth_constraints(
    xs: Float[ArrayLike, "T 12"],
    us: Float[ArrayLike, "T-1 4"],
    maneuver: Maneuver,
    params: CraneParams,
    bounds: SafetyBounds,
    temperature: Float[ArrayLike, ""] = 0.003,
    hold_steps: int = 300,
) -> Float[Array, " 13"]:
    """Smooth surrogate of `limit_report(...).constraints`, for gradients, shape (13,).

    Built from the planner's own rollout (`Plan.xs`, `Plan.us`; RK4 on the plan grid, exact for
    the joints) and a hold simulation from xs[-1] with `hold_steps` samples of 6 s / hold_steps
    (one RK4 step each; 20 ms by default, against the true measure's 5 ms in two substeps).
    Every maximum is `soft_abs_max` of the values divided by their bound, with temperature
    `temperature` (a fraction of the bound), so each surrogate is at least the sampled
    constraint and at most temperature * log(2 n) above it.

    Args:
      xs: rollout, shape (N + 1, 12); us: held accelerations, shape (N, 4).
      maneuver: the maneuver (goal qf); params: the crane; bounds: the bounds (static).
      temperature: soft-max temperature T > 0 (static or traced).
      hold_steps: samples of the 6 s hold (static).
    """
    dtype = xs.dtype
    vmax, amax = limits_array(params, dtype)
    smax = lambda v: soft_abs_max(v, temperature, axis=0)
    thr = bounds.residual_sway_deg * _DEG
    hold = simulate_hold(xs[-1], HOLD_TIME, params, hold_steps, 1)
    window = jnp.concatenate([state.sway_angles(xs[-1:]), state.sway_angles(hold)], axis=0)
    if bounds.max_sway_deg is None:
        sway = -jnp.ones(2, dtype)
    else:
        sway = smax(state.sway_angles(xs) / (bounds.max_sway_deg * _DEG)) - 1.0
    term = smax((state.joints(xs[-1]) - maneuver.qf) / bounds.terminal_tol)
    return jnp.concatenate([
        smax(state.joint_rates(xs) / vmax[None, :]) - 1.0,
        smax(us / amax[None, :]) - 1.0,
        smax(window / thr) - 1.0,
        sway,
        (term - 1.0)[None],
    ])  # fmt: skip


def joint_range_use(
    xs: Float[ArrayLike, "T 12"],
    us: Float[ArrayLike, "T-1 4"],
    h: Float[ArrayLike, ""],
    params: CraneParams,
) -> Float[Array, " 4"]:
    """How far a plan's joints go past their ranges over [0, tf], per joint
    (`JOINT_RANGE_NAMES`): the larger of its two `joint_range_values` at the joint's exact
    extremes (`joint_extremes`), shape (4,); <= 0 where the joint stays within its range."""
    q_min, q_max = joint_extremes(xs, us, h)
    g = jnp.maximum(joint_range_values(q_max, params), joint_range_values(q_min, params))
    return jnp.maximum(g[:4], g[4:])


def joint_range_reasons(use: Float[ArrayLike, " 4"], params: CraneParams) -> tuple[str, ...]:
    """The verdict's reasons for the joints past their ranges: for each joint whose
    `joint_range_use` entry is not <= 0, its `JOINT_RANGE_NAMES` entry and how far past the
    range it went, in degrees or metres (``"joint range d4 exceeded by 0.0101 m"``; ``"joint
    range th2 not finite"``). Empty when every joint keeps within its range.

    Args:
      use: `joint_range_use` of a plan, shape (4,) (concrete values).
      params: the crane whose ranges it was judged against (their half-spans scale it back).
    """
    use = np.asarray(use, float).reshape(4)
    half = (np.asarray(params.joint_upper, float) - np.asarray(params.joint_lower, float)) / 2
    past = use * half * units.joint_scale()
    out = []
    for j, (name, g, amount) in enumerate(zip(JOINT_RANGE_NAMES, use, past)):
        if g <= 0:
            continue
        out.append(f"{name} exceeded by {amount:.3g} {units.joint_unit(j)}"
                   if math.isfinite(amount) else f"{name} not finite")
    return tuple(out)
