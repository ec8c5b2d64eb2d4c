"""One move of the work cycle: from a pick point to a drop point, clear of the site, sway-free.

A move is the pipeline of `jaxdp.cycle.path` and `jaxdp.planning.constrained` in one call
(`plan_cycle`):

1. The end poses. The pick and drop are points in F_0 where the payload's centre m (eqs. 7-9,
   the grapple hanging still) is to be; `jaxdp.cycle.path.hanging_poses` solves eqs. 1-3 for
   the poses that hang it there (telescope extensions and both elbows). Of those clear of the
   site by the path's margin (`jaxdp.cycle.path.check_pose`), the move takes the pick pose and
   the drop pose nearest each other in time at the velocity limits, max_j |dq_j| / v_j (the
   path's metric): the crane does not fold over to the other elbow between them when it need
   not. Poses off the ends of the joint ranges come first (the telescope fully in is such an
   end): the plan moves the joints about the path to damp the sway, and at a range's end it
   could only do so one way.
2. The global path. `jaxdp.cycle.path.find_path`: a joint-space polyline whose every edge
   keeps the hanging grapple's envelope clear of the site by `PathConfig.margin`.
3. Its timing. `jaxdp.cycle.path.time_parameterize`: rest-to-rest on the N-step grid, the
   shortest within the velocity and acceleration limits (or a given tf); its held inputs are
   the planner's nominal r_k.
4. The plan. `jaxdp.plan_constrained` minimises eq. 27 about that nominal (``reference=``,
   also the first guess) subject to the joint acceleration and rate limits, the joint ranges
   and, at every step k, clearance - d_bo(x_k) <= 0 for every body b (boom tip, grapple at
   m0, payload at m) and obstacle o of the site (`jaxdp.cycle.site.body_distances` of the
   state of eq. 23: the grapple and payload where the plan's own sway puts them). With a
   payload range, one input sequence for Gauss-Lobatto samples of the payload mass m
   (`jaxdp.parameter_range`), each sample's swinging bodies kept clear. Two variants keep the
   plan to the path itself: ``waypoint_tol`` (the joints at the path's interior via-points at
   the timed path's own steps, `jaxdp.planning.constrained.Waypoints`) and ``path_tol`` (the
   joints within that distance of the path's polyline at every step, at whatever time:
   `jaxdp.planning.constrained.Corridor`).
5. The judgement, on the plan's held inputs: the least distance between any body and any
   obstacle at each step of the plan's rollout on the nonlinear model (eqs. 10-11, the
   planner's RK4 steps) for each payload judged, and the residual sway after tf by the
   library's check (`jaxdp.metrics.resimulate` with RK4 steps of at most 1 ms, the crane held
   still for 6 s), with the actuator limits and the goal (`jaxdp.limits.limit_report`), the
   joints' exact excursion over [0, tf] against their ranges (`jaxdp.limits.joint_range_use`)
   and the plan's largest distance from the path (`jaxdp.planning.constrained.path_distance`).

The move is collision-free when that least distance is > 0 at every step of the plan and at
every step of the check (between the plan's steps, at most 1 ms apart, and after tf; the
constraints of step 4 hold at the plan's steps only, so the check is what says whether the
bodies stay clear between them), and ok when it is
collision-free, the constrained plan is feasible, and the plan is finite, within the actuator
limits and the joint ranges and reaches the goal with at most `SafetyBounds.residual_sway_deg`
of residual sway at every payload judged: the verdict of `jaxdp plan`, with the site and the
joint ranges.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .. import validation
from ..limits import (
    CONSTRAINT_NAMES,
    SafetyBounds,
    joint_range_reasons,
    limit_report,
)
from ..metrics import Check, resimulate
from ..model import state
from ..model.maneuvers import Maneuver, initial_state
from ..model.params import CraneParams
from ..model.validity import validate_params
from ..planning.constrained import (
    ALConfig,
    ConstrainedPlan,
    Constraints,
    corridor_along,
    path_distance,
    plan_constrained,
    waypoints_at,
)
from ..planning.planner import PlannerConfig
from ..planning.robust import ParameterSamples, parameter_range
from .path import (
    Path,
    PathConfig,
    PathTrajectory,
    check_pose,
    find_path,
    hanging_poses,
    pose_clearances,
    time_parameterize,
)
from .site import BODY_NAMES, Site, body_distances, obstacle_names, validate_site

__all__ = ["RANGE_PAYLOADS", "Nearest", "CycleMove", "plan_cycle"]

#: Payloads evenly across a payload range at which a move is judged (besides its samples).
RANGE_PAYLOADS = 5

#: The most payload samples a robust move plans for (each one a copy of the crane).
MAX_PAYLOAD_SAMPLES = 16


class Nearest(NamedTuple):
    """Where a move comes nearest the site.

    Attributes:
      body: the crane body (`jaxdp.cycle.site.BODY_NAMES`).
      obstacle: the obstacle (`jaxdp.cycle.site.obstacle_names`).
      step: the plan's grid index k (t_k = k tf / N).
      t: the time t_k [s].
      payload_kg: the payload mass of the rollout it happens in [kg].
    """

    body: str
    obstacle: str
    step: int
    t: float
    payload_kg: float


class CycleMove(NamedTuple):
    """One move of the work cycle (`plan_cycle`; NumPy values and Python scalars, except the
    plan's arrays).

    Attributes:
      pick, drop: the points in F_0 where the payload's centre hangs at the start and the end
        [m], shape (3,).
      q_pick, q_drop: the poses that hang it there (th1, th2, th3 [rad], d4 [m]), shape (4,).
      path: the global path (`jaxdp.cycle.path.Path`; its `via_points` (K, 4)).
      timed: the path timed on the plan's grid (`jaxdp.cycle.path.PathTrajectory`): the
        planner's nominal.
      maneuver: the move as a `jaxdp.Maneuver` (q_pick to q_drop in tf, from rest).
      constrained: the plan (`jaxdp.ConstrainedPlan`; `constrained.plan.us` (N, 4) the held
        joint accelerations, `constrained.plan.xs` (N + 1, 12) its rollout on `params`).
      samples: the payload samples planned for (`jaxdp.ParameterSamples`), None without a
        payload range.
      tf: the move's duration [s] (the timed path's).
      clearance: the clearance the plan was asked to keep [m].
      payloads_kg: the payload masses judged, shape (M,): the model's without a range; with
        one, the samples and `RANGE_PAYLOADS` evenly across the range.
      states_by_payload: the plan's rollout on the nonlinear model (eqs. 10-11, the planner's
        RK4 steps) for each payload judged, shape (M, N + 1, 12).
      clearance_m: the least distance of any body to any obstacle at each step of the plan,
        for each payload judged [m], shape (M, N + 1) (negative: a body inside an obstacle).
      min_clearance_m: its minimum [m].
      nearest: where that minimum is (`Nearest`).
      min_clearance_check_m: the least distance of any body to any obstacle between the
        steps too: over the library's check of the plan (`jaxdp.metrics.resimulate`: [0, tf]
        in RK4 steps of at most 1 ms, then the 6 s after tf with the crane held still and the
        grapple swinging), for every payload judged [m].
      clearance_check_t: when that least distance happens [s].
      collision_free: min_clearance_m > 0 and min_clearance_check_m > 0: no body touches the
        site at any step of the plan, nor between its steps at the check's 1 ms resolution,
        nor while the grapple swings out after tf, at any payload judged.
      residual_sway_deg: the largest residual sway, max |th5|, |th6| over [tf, tf + 6 s]
        with the crane held still after tf, over the payloads judged [deg].
      residual_sway_by_payload_deg: [th5, th6] for each payload judged [deg], shape (M, 2).
      constraints: the normalized constraints of `jaxdp.limits.CONSTRAINT_NAMES` (value / bound
        - 1, met where <= 0), the largest over the payloads judged, shape (13,).
      joint_range: how far the joints go past their ranges over [0, tf], exactly, as fractions
        of each range's half-span (`jaxdp.limits.joint_range_use`, `JOINT_RANGE_NAMES`; met
        where <= 0), shape (4,).
      feasible: the constrained plan met every constraint (limits, joint ranges, clearance,
        the path's with ``path_tol`` or ``waypoint_tol``) within its augmented Lagrangian's
        tolerance (`ConstrainedPlan.feasible`), and its joints stay within their ranges
        (`joint_range` <= 0).
      finite: the plan and its judgement are finite.
      ok: finite, collision-free, feasible, and every constraint of `constraints` met.
      reasons: why not ok, empty when ok.
      path_seconds: the global path's planning time [s] (`Path.seconds`).
      plan_seconds: the constrained planning's wall time [s], compilation included on a first
        call with these shapes and settings.
      seconds: the whole call's wall time [s].
      path_deviation: the largest distance of the plan's joints from the global path's
        polyline over the plan's N + 1 steps (`jaxdp.planning.constrained.path_distance`,
        Euclidean in joint space [rad, m]), whichever variant planned it.
      path_tol: the path-following variant's tolerance, None without it.
      waypoint_error: with ``waypoint_tol``, the largest |q(x_k) - q_via| over the path's
        interior via-points at their timed steps k and the joints [rad, m]; NaN without.
    """

    pick: Float[np.ndarray, " 3"]
    drop: Float[np.ndarray, " 3"]
    q_pick: Float[np.ndarray, " 4"]
    q_drop: Float[np.ndarray, " 4"]
    path: Path
    timed: PathTrajectory
    maneuver: Maneuver
    constrained: ConstrainedPlan
    samples: ParameterSamples | None
    tf: float
    clearance: float
    payloads_kg: Float[np.ndarray, " M"]
    states_by_payload: Float[np.ndarray, "M N1 12"]
    clearance_m: Float[np.ndarray, "M N1"]
    min_clearance_m: float
    nearest: Nearest
    min_clearance_check_m: float
    clearance_check_t: float
    collision_free: bool
    residual_sway_deg: float
    residual_sway_by_payload_deg: Float[np.ndarray, "M 2"]
    constraints: Float[np.ndarray, " 13"]
    joint_range: Float[np.ndarray, " 4"]
    feasible: bool
    finite: bool
    ok: bool
    reasons: tuple
    path_seconds: float
    plan_seconds: float
    seconds: float
    path_deviation: float
    path_tol: float | None = None
    waypoint_error: float = math.nan


def _point(name: str, value) -> np.ndarray:
    """`value` as a float64 point (3,) in F_0, else `SettingError` named `name`."""
    message = (f"{name} must be 3 finite numbers (x, y, z of the payload's centre in the "
               f"crane's base frame F_0 [m]), got {validation.shown(value)}")
    try:
        p = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise validation.SettingError(name, message) from None
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise validation.SettingError(name, message)
    return p


def _payload_range(value) -> tuple[float, float] | None:
    if value is None:
        return None
    lo, hi = validation.interval("payload_range", value, positive=True, unit="kg")
    if not lo < hi:
        raise validation.SettingError(
            "payload_range", f"payload_range must have low < high [kg], got "
            f"{validation.shown(value)} (for one payload, give CraneParams(m=...) instead)")
    return lo, hi


def _end_poses(pick, drop, site, params, config) -> tuple[np.ndarray, np.ndarray]:
    """The pick and drop poses: of the poses that hang the payload at each point
    (`hanging_poses`) and clear the site by the path's margin with the grapple hanging still,
    the pair nearest each other in time at the velocity limits, max_j |dq_j| / v_j (the path's
    metric), of poses off the ends of the joint ranges where there are such (the plan moves
    the joints about the path to damp the sway, at a range's end one way only). A
    `SettingError` named ``pick`` or ``drop`` when a point is out of reach or none of its poses
    is clear (naming the body and the obstacle of its clearest pose)."""
    clear = []
    for name, point in (("pick", pick), ("drop", drop)):
        poses = hanging_poses(point, params)
        if not len(poses):
            raise validation.SettingError(
                name, f"{name} {validation.shown(point)} is out of the crane's reach with the "
                "grapple hanging still, within the joint ranges")
        c = pose_clearances(poses, site, params, config.radii)
        if not np.any(c >= config.margin):
            best = poses[int(np.argmax(c))]
            check_pose(name, best, site, params, config.radii, config.margin)  # names the body
            raise validation.SettingError(name, f"{name} has no pose clear of the site by the "
                                          f"margin {config.margin:g} m")
        clear.append(poses[c >= config.margin])
    v = np.asarray(params.velocity_limit, float)
    lo, hi = np.asarray(params.joint_lower, float), np.asarray(params.joint_upper, float)
    inside = [np.all((q > lo) & (q < hi), axis=-1) for q in clear]  # not at a range's end
    times = np.max(np.abs(clear[0][:, None, :] - clear[1][None, :, :]) / v, axis=-1)
    times = times + np.where(inside[0][:, None] & inside[1][None, :], 0.0, 1e6)
    i, j = np.unravel_index(int(np.argmin(times)), times.shape)
    return clear[0][i], clear[1][j]


def _judge(us, m, params, masses, site, radii, check, steps, bounds, substeps):
    """The plan's rollout on the plan's grid (the planner's RK4 steps) for each payload mass
    (M, N + 1, 12) and every body's distance to every obstacle at every step of it
    (M, N + 1, 3, n); its check (`resimulate`: the residual sway (M, 2)), normalized
    constraints (M, 13), the joints against their ranges over [0, tf] (M, 4;
    `LimitReport.joint_range`), whether all of it is finite (M,), and the least distance of any body
    to any obstacle over the check's fine trajectory (M,) with its time (M,)."""
    from ..integrate import simulate

    x0 = initial_state(m).astype(us.dtype)
    h = m.tf / us.shape[0]

    def one(mass):
        p = params._replace(m=mass)
        xs = simulate(x0, us, h, p, substeps)
        d = jax.vmap(lambda x: body_distances(x, site, p, radii))(xs)
        metrics, trajectory = resimulate(us, m, p, check)
        report = limit_report(metrics, trajectory, steps, p, bounds, us=us)
        # between the steps and after tf: the check's own fine trajectory
        fine = jax.vmap(lambda x: body_distances(x, site, p, radii).min())(trajectory.x)
        finite = (metrics.finite & jnp.all(jnp.isfinite(d)) & jnp.all(jnp.isfinite(fine))
                  & report.finite)
        return (xs, d, metrics.residual_sway, report.constraints, report.joint_range, finite,
                fine.min(), trajectory.t[jnp.argmin(fine)])

    return jax.vmap(one)(masses)


_judge_jit = jax.jit(_judge, static_argnames=("check", "steps", "bounds", "substeps"))


@jax.jit
def _path_deviation(xs, vertices):
    """The plan's joints' distance from the path's polyline at each step ((N + 1,),
    `path_distance`)."""
    return jax.vmap(lambda x: path_distance(x[state.JOINTS], vertices))(xs)


def _padded(via_points) -> np.ndarray:
    """The path's via-points (K, 4) padded with the last to a power of two, at least 4: the
    added segments have no length and change no distance (`path_distance`), and paths of a
    like number of via-points share one compiled plan and judgement."""
    v = np.asarray(via_points, float)
    k = max(4, 1 << (len(v) - 1).bit_length())
    return np.concatenate([v, np.repeat(v[-1:], k - len(v), axis=0)])


def plan_cycle(
    site: Site,
    pick: ArrayLike | Sequence[float],
    drop: ArrayLike | Sequence[float],
    params: CraneParams = CraneParams(),
    *,
    payload_range: Sequence[float] | None = None,
    payload_samples: int = 5,
    clearance: float = 0.05,
    steps: int = 350,
    tf: float | None = None,
    path_config: PathConfig = PathConfig(),
    al: ALConfig = ALConfig(),
    bounds: SafetyBounds = SafetyBounds(),
    check: Check | None = None,
    progress: Callable[[str], None] | None = None,
    waypoint_tol: float | None = None,
    path_tol: float | None = None,
) -> CycleMove:
    """Plan one move of the work cycle from `pick` to `drop` (the module's text: the path, its
    timing, the plan of eq. 27 under the limits and the site's clearance, its judgement).

    Every setting is checked before any JAX work. The constrained planner holds the
    acceleration and rate limits and the joint ranges `al.tol` inside themselves (never past
    the pick and drop poses, which may lie on a range's end), and the path's tolerance is
    planned at 1 - `al.tol` of ``path_tol``, so that a plan that meets them within the
    augmented Lagrangian's tolerance meets them themselves, as the check of `jaxdp plan`
    wants the limits.

    Args:
      site: the work site (`jaxdp.cycle.site.Site`, one site).
      pick, drop: the payload's centre at the start and at the end, (x, y, z) in F_0 [m],
        shape (3,); each must be within the crane's reach with the grapple hanging still and
        its pose clear of the site by `path_config.margin`.
      params: the crane (geometry, limits, the payload m planned for without a range).
      payload_range: (low, high) payload mass [kg], 0 < low < high: one input sequence for the
        range, planned on `payload_samples` Gauss-Lobatto samples (the ends included) and
        judged at those and `RANGE_PAYLOADS` payloads evenly across it; None plans for
        params.m.
      payload_samples: samples of a payload range, 2-16.
      clearance: the distance every body keeps from every obstacle at every step [m], >= 0.
      steps: the plan's grid N (h = tf / N), >= 2 (and >= 2 per segment of the path).
      tf: the move's duration [s], > 0; None: the path's shortest timing within the limits.
      path_config: the global path's planner (`jaxdp.cycle.path.PathConfig`: method, seed,
        margin, the bodies' radii, which the clearance constraints use too).
      al: the augmented-Lagrangian loop (`jaxdp.ALConfig`).
      bounds: the residual sway, sway and goal tolerances of the verdict
        (`jaxdp.limits.SafetyBounds`).
      check: the residual-sway check's integration (`jaxdp.Check`, static: a new one
        compiles the judgement again); None: RK4 steps of at most 1 ms for this move's tf,
        ``Check.with_step(1e-3, tf, steps)`` (`jaxdp.cycle.plan_cycles` passes one for the
        longest tf of its batch, so that its moves share one compiled judgement).
      progress: called with a line of text before each stage (None: silent).
      waypoint_tol: the waypoint-timed variant: the plan passes the global path's interior
        via-points at the timed path's own steps, each joint within this [rad, m], > 0
        (`jaxdp.planning.constrained.Waypoints`); None: the path is the plan's reference and
        first guess only.
      path_tol: the path-following variant: at every step the joints keep within this of
        the global path's polyline (`jaxdp.planning.constrained.path_distance`, Euclidean in
        joint space [rad, m]), > 0, whenever the plan passes each part of it
        (`jaxdp.planning.constrained.Corridor`); None: free to leave the path wherever the
        clearance allows. With ``waypoint_tol`` as well, both hold.

    Returns:
      `CycleMove`.

    Raises:
      SettingError: a setting out of its range, named by its parameter (``pick``, ``drop``,
        ``payload_range``, ``clearance``, ``steps``, ``tf``, ``waypoint_tol``, ``path_tol``, a
        field of the site or of a config); a pick or drop out of reach (``pick [20.0, 0.0,
        0.0] is out of the crane's reach ...``) or whose pose is not clear of the site (``drop
        puts the payload (hanging still) 0.55 m inside pile_0``).
      NoPathError: no path found (`jaxdp.cycle.path.find_path`; its ``path.reason`` says
        why).

    Examples:
      Maneuver B's start and goal as the payload's points over the default site:

      >>> import jaxdp
      >>> from jaxdp.cycle import default_site, plan_cycle
      >>> move = plan_cycle(default_site(), [4.24, 0.0, 1.72], [4.13, 4.13, -0.2], steps=100)
      >>> move.collision_free, move.feasible, move.min_clearance_m > 0.049
      (True, True, True)
      >>> move.residual_sway_deg < 0.01, move.ok
      (True, True)
    """
    start = time.perf_counter()
    say = progress or (lambda text: None)
    pick, drop = _point("pick", pick), _point("drop", drop)
    s = _settings(site, params, payload_range, payload_samples, clearance, steps, tf,
                  path_config, al, bounds, check, waypoint_tol, path_tol)
    route = _route(site, pick, drop, params, s, say)
    return _plan_route(site, pick, drop, params, s, route, s.check, say, start)


class _Settings(NamedTuple):
    """`plan_cycle`'s settings, checked (`_settings`)."""

    payload_range: tuple[float, float] | None
    samples: ParameterSamples | None
    clearance: float
    steps: int
    tf: float | None
    path_config: PathConfig
    al: ALConfig
    bounds: SafetyBounds
    check: Check | None
    waypoint_tol: float | None = None
    path_tol: float | None = None


def _tolerance(name: str, value) -> float | None:
    """A tolerance of the path's variants (``waypoint_tol``, ``path_tol``) as a float, None
    for None; `SettingError` named `name` unless a finite number > 0 [rad, m]."""
    return None if value is None else validation.number(name, value, above=0)


def _settings(site, params, payload_range, payload_samples, clearance, steps, tf, path_config,
              al, bounds, check, waypoint_tol=None, path_tol=None) -> _Settings:
    """Every setting of `plan_cycle` but the points checked (`SettingError` naming it)."""
    payload_range = _payload_range(payload_range)
    payload_samples = validation.integer("payload_samples", payload_samples, 2)
    if payload_samples > MAX_PAYLOAD_SAMPLES:
        raise validation.SettingError(
            "payload_samples", f"payload_samples must be at most {MAX_PAYLOAD_SAMPLES}, got "
            f"{payload_samples}")
    clearance = validation.number("clearance", clearance, at_least=0, unit="m")
    steps = validation.integer("steps", steps, 2)
    if tf is not None:
        tf = validation.number("tf", tf, above=0, unit="s")
    if check is not None and not isinstance(check, Check):
        raise validation.SettingError("check", f"check must be a jaxdp.Check or None, got "
                                      f"{type(check).__name__}")
    waypoint_tol = _tolerance("waypoint_tol", waypoint_tol)
    path_tol = _tolerance("path_tol", path_tol)
    path_config = PathConfig(*path_config).validate()
    al = ALConfig(*al).validate()
    bounds = SafetyBounds(*bounds).validate()
    validate_params(params, scalar=True)
    validate_site(site)
    samples = (None if payload_range is None else
               parameter_range(params, count=payload_samples, placement="lobatto",
                               m=payload_range))
    return _Settings(payload_range, samples, clearance, steps, tf, path_config, al, bounds,
                     check, waypoint_tol, path_tol)


def _route(site, pick, drop, params, s: _Settings, say) -> tuple:
    """The host's part of a move (NumPy): the end poses, the global path and its timing,
    (q_pick, q_drop, path, timed); `SettingError` (a point out of reach or not clear) or
    `NoPathError`."""
    say("placing the pick and drop poses")
    q_pick, q_drop = _end_poses(pick, drop, site, params, s.path_config)
    say(f"planning the global path ({s.path_config.method}, seed {s.path_config.seed})")
    path = find_path(site, q_pick, q_drop, params, s.path_config)
    return q_pick, q_drop, path, time_parameterize(path, params, s.tf, s.steps)


def _plan_route(site, pick, drop, params, s: _Settings, route, check, say, start) -> CycleMove:
    """The device's part of a move along its `route` (`_route`): the constrained plan and its
    judgement with `check` (None: 1 ms steps for this tf)."""
    q_pick, q_drop, path, timed = route
    samples, steps, al, bounds, path_config = s.samples, s.steps, s.al, s.bounds, s.path_config
    clearance, payload_range = s.clearance, s.payload_range
    say(f"planning the move under the site and the limits (N = {steps}, tf = "
        f"{timed.tf:.3g} s{'' if samples is None else f', {samples.count} payload samples'}; "
        "compiling on first use)")
    dtype = jnp.asarray(0.0).dtype
    m = Maneuver(jnp.asarray(q_pick, dtype), jnp.asarray(q_drop, dtype),
                 jnp.asarray(timed.tf, dtype), jnp.zeros(4, dtype))
    config = PlannerConfig(steps=steps)
    constraints = Constraints(clearance=clearance, radii=path_config.radii)
    interior = (np.asarray(timed.via_index[1:-1], int), np.asarray(path.via_points[1:-1]))
    waypoints = (waypoints_at(*interior, steps, s.waypoint_tol)
                 if s.waypoint_tol is not None and len(interior[0]) else None)
    vertices = _padded(path.via_points)
    corridor = (None if s.path_tol is None else
                corridor_along(vertices, (1.0 - al.tol) * s.path_tol))
    t0 = time.perf_counter()
    constrained = jax.block_until_ready(plan_constrained(
        m, params, config, constraints, al, samples=samples, site=site,
        reference=jnp.asarray(timed.us, dtype), waypoints=waypoints, corridor=corridor))
    plan_seconds = time.perf_counter() - t0

    say("judging the move")
    if samples is None:
        masses = np.array([float(params.m)])
    else:
        masses = np.unique(np.concatenate([np.asarray(samples.params.m, float),
                                           np.linspace(*payload_range, RANGE_PAYLOADS)]))
    check = check if check is not None else Check.with_step(1e-3, timed.tf, steps)
    xs, d, residual, g, by_mass, finite, fine, fine_t = (np.asarray(v) for v in _judge_jit(
        constrained.plan.us, m, params, jnp.asarray(masses, dtype), site, path_config.radii,
        check=check, steps=steps, bounds=bounds, substeps=config.substeps))
    by_step = d.min(axis=(2, 3))  # (M, N + 1)
    where = np.unravel_index(int(np.argmin(d)), d.shape)
    nearest = Nearest(BODY_NAMES[where[2]], obstacle_names(site)[where[3]], int(where[1]),
                      float(where[1] * timed.tf / steps), float(masses[where[0]]))
    min_clearance = float(d.min())
    finite = bool(np.all(finite)) and bool(constrained.plan.finite) and math.isfinite(
        min_clearance)
    min_clearance_check = float(fine.min())
    finite = finite and math.isfinite(min_clearance_check)
    collision_free = finite and min_clearance > 0.0 and min_clearance_check > 0.0
    plan = constrained.plan
    # the joints do not depend on the payload: every sample's check judges the same ranges
    ranges = by_mass.max(axis=0)
    deviation = np.asarray(_path_deviation(plan.xs, jnp.asarray(vertices, dtype)))
    feasible = bool(constrained.feasible) and bool(np.all(ranges <= 0))
    worst = g.max(axis=0)
    reasons = tuple(
        (["not finite"] if not finite else [])
        + ([f"a body inside {nearest.obstacle}"] if finite and not collision_free else [])
        + ([f"constraints violated by {float(constrained.max_violation):.3g}"]
           if not constrained.feasible else [])
        + list(joint_range_reasons(ranges, params))
        + [n for n, v in zip(CONSTRAINT_NAMES, worst) if not v <= 0])
    residual_deg = residual * (180.0 / math.pi)
    waypoint_error = math.nan
    if s.waypoint_tol is not None:
        q = np.asarray(constrained.plan.xs)[interior[0]][:, state.JOINTS]
        waypoint_error = float(np.abs(q - interior[1]).max()) if len(interior[0]) else 0.0
    return CycleMove(
        pick=pick, drop=drop, q_pick=q_pick, q_drop=q_drop, path=path, timed=timed,
        maneuver=m, constrained=constrained, samples=samples, tf=float(timed.tf),
        clearance=clearance, payloads_kg=masses, states_by_payload=xs, clearance_m=by_step,
        min_clearance_m=min_clearance, nearest=nearest,
        min_clearance_check_m=min_clearance_check,
        clearance_check_t=float(fine_t[int(np.argmin(fine))]), collision_free=collision_free,
        residual_sway_deg=float(residual_deg.max()), residual_sway_by_payload_deg=residual_deg,
        constraints=worst, joint_range=ranges, feasible=feasible, finite=finite,
        ok=finite and collision_free and feasible and not reasons, reasons=reasons,
        path_seconds=float(path.seconds), plan_seconds=plan_seconds,
        seconds=time.perf_counter() - start, path_deviation=float(deviation.max()),
        path_tol=s.path_tol, waypoint_error=waypoint_error)
