"""Planning under inequality constraints: the iterated method with an augmented Lagrangian.

The unconstrained planners minimise eq. 27 and check the actuator limits afterwards
(`jaxdp.limits`). Here the same problem is solved subject to stage constraints

    minimise  sum_k (w / 2) |u_k - r_k|^2 + (p / 2) |s * (X_N - X_f)|^2        (eq. 27)
    s.t.      g(x_k, u_k) <= 0,   k = 0 .. N - 1,

with g, for each step, the joint accelerations within +-`acceleration_limit`, the joint rates
within +-`velocity_limit` (both of `CraneParams`, each as a fraction of the limit so that every
constraint is dimensionless), the joints within their ranges `joint_lower` .. `joint_upper`
over the whole step (`jaxdp.model.validity.joint_range_values` at the joints' exact extremes
under the held input, `jaxdp.model.validity.joint_extremes`: past either end as a fraction of the
range's half-span), and any extra constraint the caller gives (`Constraints.stage`: the
clearance of the grapple from a work site's obstacles, say).

The limits and the ranges are held `ALConfig.tol` inside themselves (the accelerations and
rates at (1 - tol) of their limits, each range tol of its half-span in from either end), so
that a plan the loop counts as met (every g <= tol) is within them exactly, as the verdict
judges them (`jaxdp.limits.limit_report`, `jaxdp.check_plan`). A range is never tightened so
far as to leave out the maneuver's start or goal: where one lies within that margin of an
end, that end is held at it, but at least tol^2 of the half-span inside the true end at
every step after the first (which leaves the start itself). So a plan whose start or goal
sits on an end may touch it without passing it by the loop's residual (about 1e-9 of the
half-span once converged) or a rounding, and reaches such a goal to within tol^2 of the
half-span (1.25 um of the telescope at the default tol).

Method (AL-iLQR, as in ALTRO): an outer loop over Powell-Hestenes-Rockafellar augmented
Lagrangians

    L = Gamma + sum_{k,i} (max(0, lambda_ki + mu g_ki)^2 - lambda_ki^2) / (2 mu),

each minimised by `inner` Gauss-Newton passes of the DP of eqs. 19-22 with stage costs (the
Riccati recursion of `jaxdp.planning.lq.riccati`: the Gauss-Newton terms of the active
constraints, and of those met within `ALConfig.tol` of their bound, give Q_k, R_k, S_k, y_k,
z_k) and a line search over closed-loop forward passes on the true L;
then lambda <- max(0, lambda + mu g) and mu <- `growth` mu. Every loop is a `lax.scan` of fixed
length, so the planner vmaps over maneuvers and differentiates in tf like the others. Work
that cannot change the answer is skipped (`lax.cond`; under vmap both branches run, so a
batch gains nothing but keeps the same answers): after a pass whose line search found no
descent, the update's remaining passes (each would repeat it exactly); and with
`ALConfig.early_stop`, every update after the first whose cost changed by at most the
planner's tol with every constraint met within tol^2 (the margin of a range's end held at a
start or goal).

Timed waypoints (`Waypoints`, the follow-up planners' waypoint-timed variant): at chosen
steps k the joints q(x_k) must lie within `tol` of given poses q_k*, as the inequalities
+-(q(x_k) - q_k*) - tol <= 0 (inactive, -1, at every other step): a plan that passes a global
path's via-points at the path's own times (`jaxdp.plan_cycle(..., waypoint_tol=)`).

A path to follow (`Corridor`, the path-following variant): at every step the joints keep
within `tol` of a joint-space polyline, d(q(x_k), path) / tol - 1 <= 0 with d the Euclidean
distance to the nearest point of any of its segments (`path_distance`), whatever the time at
which the plan passes each part of it: a plan that keeps to a global path's certified
geometry with its timing free (`jaxdp.plan_cycle(..., path_tol=)`).

`max_violation` is the largest g, as held, over the final plan's steps (<= 0: every
constraint met with the margin); `feasible` is ``max_violation <= tol``: the actuator limits
and the joint ranges hold exactly (an end held at a start or goal, to within the loop's
residual less tol^2), the other constraints within tol. The plan starts from the
unconstrained planner's first guess (the quintic) or a given warm start; for a robust plan
(`jaxdp.planning.models.ensemble`) the joints are shared by every copy, so the limits are
those of the first copy's state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .. import validation
from ..cycle.site import BodyRadii, Site, body_distances, validate_site
from ..model import state
from ..model.maneuvers import Maneuver, goal_state, validate_maneuver
from ..model.params import CraneParams
from ..model.validity import (
    joint_extremes,
    joint_range_values,
    physically_valid,
    validate_params,
)
from . import models
from .lq.riccati import LQProblem, rollout_lq, solve_lq
from .planner import (
    Plan,
    PlannerConfig,
    _closed_loop_rollout,
    _effort_weight,
    _is_concrete,
    _nominal_inputs,
    problem_cost,
)
from .robust import ParameterSamples, validate_samples

#: The line search's step sizes (`optimize_constrained`).
_LINE_SEARCH_AL = tuple(0.5**i for i in range(14))

__all__ = ["Constraints", "ALConfig", "ConstrainedPlan", "Waypoints", "waypoints_at",
           "Corridor", "corridor_along", "path_distance", "constraint_values",
           "plan_constrained"]


class Constraints(NamedTuple):
    """Which inequality constraints the plan must meet (static, hashable).

    Attributes:
      acceleration: |u_j| <= fraction * acceleration_limit_j at every step.
      velocity: |qd_j| <= fraction * velocity_limit_j at every step's start state.
      fraction: the share of the limits the plan may use, in (0, 1] (headroom for what the
        servos add; the planner's own margin, `ALConfig.tol`, comes on top of it).
      stage: extra constraints, a function (x (12,), u (4,)) -> g (m,), met where g <= 0 (a
        hashable function: define it once at module level); None for none.
      clearance: with a work site given to `plan_constrained`, the least distance [m] every
        crane body (boom tip, grapple, payload: `jaxdp.cycle.site.body_distances`, the
        grapple and payload where the sway puts them) keeps from every obstacle at every
        step, >= 0 (None: the site is not a constraint).
      radii: the bodies' radii (`jaxdp.cycle.site.BodyRadii`).
      joint_range: every joint within its range (`CraneParams.joint_lower` ..
        `joint_upper`) over every step (at its exact extremes between the grid points), the
        range shrunk to `fraction` of its half-span about its centre, then by
        `ALConfig.tol`, but never so far as to leave out the maneuver's own start and goal
        (`jaxdp.model.validity.joint_range_values`; the module docstring).
    """

    acceleration: bool = True
    velocity: bool = True
    fraction: float = 1.0
    stage: Callable | None = None
    clearance: float | None = None
    radii: BodyRadii = BodyRadii()
    joint_range: bool = True

    def validate(self) -> Constraints:
        """Raise `SettingError` naming the field out of its range; return self."""
        validation.number("fraction", self.fraction, above=0, at_most=1)
        if self.stage is not None and not callable(self.stage):
            raise validation.SettingError("stage", "stage must be a function (x, u) -> g or None")
        if self.clearance is not None:
            validation.number("clearance", self.clearance, at_least=0, unit="m")
        return self._replace(radii=BodyRadii(*self.radii))


class ALConfig(NamedTuple):
    """Settings of the augmented-Lagrangian loop (static, hashable).

    Attributes:
      outer: multiplier updates, >= 1.
      inner: Gauss-Newton passes per update, >= 1.
      mu: the first penalty weight, > 0.
      growth: the penalty's factor per update, >= 1.
      tol: the largest violation g (a fraction of a limit) still counted as met, >= 0 and
        below `Constraints.fraction`; the limits and the joint ranges are held this far
        inside themselves, so that within it they are met exactly.
      early_stop: stop the updates once one has converged (its eq. 27 cost within the
        planner's tol of the update before, every constraint met within tol^2, the margin a
        joint range keeps at a start or goal on its end); False runs all `outer` of them.
    """

    outer: int = 14
    inner: int = 4
    mu: float = 1.0
    growth: float = 4.0
    tol: float = 1e-3
    early_stop: bool = True

    def validate(self) -> ALConfig:
        """Raise `SettingError` naming the field out of its range; return self."""
        validation.integer("outer", self.outer, 1)
        validation.integer("inner", self.inner, 1)
        validation.number("mu", self.mu, above=0)
        validation.number("growth", self.growth, at_least=1)
        validation.number("tol", self.tol, at_least=0)
        validation.choice("early_stop", self.early_stop, (True, False))
        return self


class Waypoints(NamedTuple):
    """Timed waypoints: poses the joints pass at given steps (data; vmappable).

    Attributes:
      q: the pose q_k* at each step k (th1, th2, th3 [rad], d4 [m]), shape (N, 4) (any values
        where not active).
      active: the steps with a waypoint, shape (N,) bool (step k: the state x_k at t_k).
      tol: each joint within this of q_k* at an active step [rad, m], scalar > 0.
    """

    q: Float[Array, "N 4"]
    active: Array
    tol: Float[Array, ""]


def waypoints_at(steps, poses, n_steps: int, tol: float = 0.01) -> Waypoints:
    """`Waypoints` on an `n_steps` grid from grid indices `steps` (K,), each in [1, N - 1]
    (the start and the goal are the maneuver's own), and their poses (K, 4)."""
    import numpy as np

    steps = np.asarray(steps, dtype=int).reshape(-1)
    poses = np.asarray(poses, dtype=float).reshape(-1, 4)
    if steps.shape[0] != poses.shape[0]:
        raise validation.SettingError(
            "waypoints", f"waypoints need one pose per step, got {steps.shape[0]} steps and "
            f"{poses.shape[0]} poses")
    if np.any((steps < 1) | (steps > n_steps - 1)):
        raise validation.SettingError(
            "waypoints", f"waypoint steps must be within 1 .. {n_steps - 1} (the start and "
            f"the goal are the maneuver's own), got {steps.tolist()}")
    if not np.all(np.isfinite(poses)):
        raise validation.SettingError("waypoints", "waypoint poses must be finite")
    validation.number("tol", tol, above=0)
    q = np.zeros((n_steps, 4))
    q[steps] = poses
    active = np.zeros(n_steps, bool)
    active[steps] = True
    return Waypoints(jnp.asarray(q), jnp.asarray(active), jnp.asarray(float(tol)))


class Corridor(NamedTuple):
    """A path to follow: a tube about a joint-space polyline that the joints keep within at
    every step, at no given time (data; vmappable).

    Attributes:
      vertices: the polyline's vertices (th1, th2, th3 [rad], d4 [m]), shape (K, 4), K >= 2
        (a global path's `via_points`).
      tol: the tube's radius: the largest distance of q(x_k) from the polyline
        (`path_distance`: Euclidean in joint space, radians and metres as one), scalar > 0.
    """

    vertices: Float[Array, "K 4"]
    tol: Float[Array, ""]


def corridor_along(vertices, tol: float) -> Corridor:
    """A `Corridor` of radius `tol` (> 0) about the polyline through `vertices` (K, 4), K >= 2
    finite poses; `SettingError` named ``corridor`` or ``tol`` otherwise."""
    import numpy as np

    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 4 or v.shape[0] < 2:
        raise validation.SettingError(
            "corridor", f"a corridor needs at least 2 poses (K, 4) as its polyline's vertices, "
            f"got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise validation.SettingError("corridor", "the corridor's vertices must be finite")
    tol = validation.number("tol", tol, above=0)
    return Corridor(jnp.asarray(v), jnp.asarray(tol))


def _safe_sqrt(s):
    """sqrt(s) for s >= 0 with the derivative 0, not NaN, at s = 0 (a pose on the path)."""
    positive = s > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, s, 1.0)), 0.0)


def path_distance(q: Float[ArrayLike, " 4"],
                  vertices: Float[ArrayLike, "K 4"]) -> Float[Array, ""]:
    """The distance from the pose q (4,) to the polyline through `vertices` (K, 4), K >= 2:
    min over the segments [a, b] of |q - a - t (b - a)|, t = <q - a, b - a> / |b - a|^2 clipped
    to [0, 1] (the nearest point of the segment), Euclidean in joint space (radians and metres
    as one). Differentiable wherever one segment is the nearest, its derivative the unit
    vector from that point to q (0, not NaN, where the distance is exactly 0: the augmented
    Lagrangian's Jacobians stay finite on the path); a segment of zero length is its vertex.

    Examples:
      >>> import jax.numpy as jnp
      >>> from jaxdp.planning.constrained import path_distance
      >>> v = jnp.array([[0.0, 0, 0, 0], [1.0, 0, 0, 0], [1.0, 1, 0, 0]])
      >>> float(path_distance(jnp.array([0.5, 0.3, 0.0, 0.0]), v))
      0.3
    """
    q, vertices = jnp.asarray(q), jnp.asarray(vertices)
    a, e = vertices[:-1], vertices[1:] - vertices[:-1]
    length2 = jnp.sum(e * e, axis=-1)
    along = jnp.sum((q[None] - a) * e, axis=-1) / jnp.where(length2 > 0, length2, 1.0)
    t = jnp.where(length2 > 0, jnp.clip(along, 0.0, 1.0), 0.0)
    off = q[None] - a - t[:, None] * e
    return _safe_sqrt(jnp.min(jnp.sum(off * off, axis=-1)))


class ConstrainedPlan(NamedTuple):
    """A plan under constraints.

    Attributes:
      plan: the `Plan` (its `cost` the augmented Lagrangian's eq. 27 part after each outer
        update, repeated after an early stop; `iterations` the Gauss-Newton passes computed;
        `converged` that the last update changed the multipliers' objective by at most the
        planner's tol and every constraint is met).
      max_violation: the largest g over every step of the final plan, the limits and the
        ranges as held (`ALConfig.tol` inside themselves; <= 0 where all hold).
      feasible: max_violation <= `ALConfig.tol`: the actuator limits and the joint ranges
        hold exactly as `jaxdp.check_plan` judges them (the module docstring says how near
        an end a start or goal sits on), the other constraints within tol.
      multipliers: lambda, (N, m).
    """

    plan: Plan
    max_violation: Float[Array, "*batch"]
    feasible: Array
    multipliers: Float[Array, "*batch N m"]


def constraint_values(x: Float[Array, " nX"], u: Float[Array, " 4"], params: CraneParams,
                      constraints: Constraints, site: Site | None = None,
                      waypoint=None, corridor: Corridor | None = None,
                      ends: Float[ArrayLike, "n 4"] | None = None,
                      h: Float[ArrayLike, ""] | None = None,
                      margin: float = 0.0) -> Float[Array, " m"]:
    """g(x, u) of one step (met where <= 0), in this order: the selected limits as fractions
    (accelerations, rates; then the joint ranges, `jaxdp.model.validity.joint_range_values`, holding
    the poses `ends` (n, 4), the maneuver's start and goal, however small the fraction), the
    caller's `stage` constraints, with a `site` and `Constraints.clearance`, clearance - d for
    every (body, obstacle) pair [m], with a `corridor`, d(q, path) / tol - 1
    (`path_distance`), then, with a `waypoint` (this step's pose (4,), whether it is
    active, the tolerance), +-(q - pose) - tol [rad, m] where active (-1 elsewhere); x is the
    crane's state (12,) or a robust model's stack (S copies of 12, the same joints): the
    limits, the path and the waypoints read the first copy, the clearance every copy (each
    sample's grapple and payload swing their own way).

    With the step `h` [s] the joint ranges hold over the whole step, not at x only: at each
    joint's least and largest value under the held u (`jaxdp.model.validity.joint_extremes`, the
    verdict's own count: eq. 24's parabola to the next grid point). A `margin` > 0 holds the
    limits and the ranges that far inside (a fraction of the limit, of the half-span: the
    limits at (1 - margin) `fraction` of themselves, the ranges at `fraction` - margin of the
    half-span about the centre), the ranges never so far as to leave out `ends`."""
    copies = x.reshape(-1, 12)
    x = copies[0]
    parts = []
    frac = constraints.fraction
    if constraints.acceleration:
        a = jnp.asarray(params.acceleration_limit, u.dtype)
        parts += [u / (frac * a) - 1.0 + margin, -u / (frac * a) - 1.0 + margin]
    if constraints.velocity:
        v = jnp.asarray(params.velocity_limit, x.dtype)
        qd = x[state.JOINT_RATES]
        parts += [qd / (frac * v) - 1.0 + margin, -qd / (frac * v) - 1.0 + margin]
    if constraints.joint_range:
        q_min = q_max = x[state.JOINTS]
        if h is not None:  # over the step: the joints are eq. 24's double integrators of u
            q, qd = x[state.JOINTS], x[state.JOINT_RATES]
            end = x.at[state.JOINTS].set(q + qd * h + 0.5 * u * h**2)
            end = end.at[state.JOINT_RATES].set(qd + u * h)
            q_min, q_max = joint_extremes(jnp.stack([x, end]), u[None], h)
        share = frac - margin
        parts += [joint_range_values(q_max, params, share, ends)[:4],
                  joint_range_values(q_min, params, share, ends)[4:]]
    if constraints.stage is not None:
        parts.append(jnp.atleast_1d(constraints.stage(x, u)))
    if site is not None and constraints.clearance is not None:
        d = jax.vmap(lambda c: body_distances(c, site, params, constraints.radii))(copies)
        parts.append((constraints.clearance - d).reshape(-1).astype(u.dtype))
    if corridor is not None:
        vertices, tol = corridor
        d = path_distance(x[state.JOINTS], jnp.asarray(vertices, x.dtype))
        parts.append((d / tol - 1.0)[None])
    if waypoint is not None:
        pose, active, tol = waypoint
        off = x[state.JOINTS] - pose.astype(x.dtype)
        parts.append(jnp.where(active, jnp.concatenate([off - tol, -off - tol]), -1.0))
    if not parts:
        return jnp.zeros((0,), u.dtype)
    return jnp.concatenate(parts)


def _inside_ends(ends, params: CraneParams, hair: float):
    """The poses `ends` (n, 4) moved, where they lie within `hair` of the half-span of a
    joint range's end, to that distance inside it."""
    lo, hi = (jnp.stack([jnp.asarray(v, ends.dtype) for v in b])[None]
              for b in (params.joint_lower, params.joint_upper))
    return jnp.clip(ends, lo + hair * (hi - lo) / 2, hi - hair * (hi - lo) / 2)


def _al_terms(g, lam, mu):
    """sum_i (max(0, lambda + mu g)^2 - lambda^2) / (2 mu)."""
    return jnp.sum(jnp.maximum(0.0, lam + mu * g) ** 2 - lam**2) / (2.0 * mu)


def optimize_constrained(model: models.PlanningModel, ubar, h, params: CraneParams,
                         config: PlannerConfig, constraints: Constraints, al: ALConfig,
                         guess=None, site: Site | None = None,
                         waypoints: Waypoints | None = None,
                         corridor: Corridor | None = None):
    """AL-iLQR on `model` (the module docstring). Returns (us, xs, cost per outer update
    (repeated once stopped), multipliers, max violation, converged, passes taken)."""
    x_goal, scale = model.goal, model.scale
    s2 = jnp.ones_like(x_goal) if scale is None else scale**2
    w = _effort_weight(h, config)
    p = jnp.asarray(config.penalty, x_goal.dtype)
    N = ubar.shape[0]
    if waypoints is None:  # no step's waypoint active
        waypoints = Waypoints(jnp.zeros((N, 4), ubar.dtype), jnp.zeros(N, bool),
                              jnp.ones((), ubar.dtype))
        use_waypoints = False
    else:
        use_waypoints = True
    us0 = ubar if guess is None else guess
    xs0 = model.simulate(us0)
    # The limits and ranges held al.tol inside themselves (the module docstring); the ranges
    # still hold the maneuver's start and goal poses: the first step the start itself (x_0 is
    # given), every later one at least tol^2 of the half-span inside the ends.
    ends = jnp.stack([xs0[0].reshape(-1, 12)[0], x_goal.reshape(-1, 12)[0]])[:, state.JOINTS]
    ends_by_step = jnp.where((jnp.arange(N) == 0)[:, None, None], ends[None],
                             _inside_ends(ends, params, al.tol**2)[None])
    per_step = (waypoints.q, waypoints.active, ends_by_step)

    def g_of(x, u, pose, active, held):
        wp = (pose, active, waypoints.tol) if use_waypoints else None
        return constraint_values(x, u, params, constraints, site, wp, corridor, held, h,
                                 al.tol)

    g_all = lambda xs, us: jax.vmap(g_of)(xs[:-1], us, *per_step)
    eq27 = lambda xs, us: problem_cost(xs, us, ubar, x_goal, h, config, scale)
    m = g_all(xs0, us0).shape[-1]
    # Step sizes down to 2^-13: with the penalty grown large the Gauss-Newton step can
    # overshoot the nonlinear rollout by far more than the unconstrained method's 2^-7 covers
    # (A's robust plan stalled at 17 % of a limit violated with those).
    alphas = jnp.asarray(_LINE_SEARCH_AL, x_goal.dtype)
    nX = x_goal.shape[0]

    def lagrangian(xs, us, lam, mu):
        return eq27(xs, us) + jax.vmap(_al_terms, in_axes=(0, 0, None))(
            g_all(xs, us), lam, mu).sum()

    def pass_(xs, us, lam, mu):
        """One Gauss-Newton pass with its line search: (xs, us, accepted)."""
        A, B = jax.vmap(model.jacobians)(xs[:-1], us)
        g = g_all(xs, us)
        gx, gu = jax.vmap(jax.jacfwd(g_of, argnums=(0, 1)))(xs[:-1], us, *per_step)
        # (N, m, nX), (N, m, 4)
        force = jnp.maximum(0.0, lam + mu * g)  # the active constraints' multipliers
        # The Gauss-Newton terms also of the rows met but within tol of their bound: left out,
        # a step that pushes such a row past it is found only by the line search, which with
        # mu grown large takes steps of 2^-10 or less (the robust B plan at 3.5 s stalled 4.6 %
        # over its slew's acceleration limit); with them the step stays at the bound.
        active = ((lam + mu * g > 0) | (g > -al.tol)).astype(g.dtype)
        Q = mu * jnp.einsum("km,kmi,kmj->kij", active, gx, gx)
        R = mu * jnp.einsum("km,kmi,kmj->kij", active, gx, gu)
        S = w * jnp.eye(4, dtype=g.dtype)[None] + mu * jnp.einsum("km,kmi,kmj->kij", active,
                                                                  gu, gu)
        y = jnp.einsum("km,kmi->ki", force, gx)
        z = w * (us - ubar) + jnp.einsum("km,kmi->ki", force, gu)
        problem = LQProblem(A, B, jnp.zeros((N, nX), g.dtype), Q, R, S, y, z,
                            jnp.zeros(N, g.dtype), p * jnp.diag(s2), p * s2 * (xs[-1] - x_goal),
                            jnp.zeros((), g.dtype))
        sol = solve_lq(problem, config.unroll)

        # closed loop: u = u_hat + alpha k + K (x - x_hat), the gains on the unscaled state
        unscaled = model._replace(scale=None)
        forward = lambda alpha: _closed_loop_rollout(unscaled, xs, us, sol.K, sol.k, alpha,
                                                     config.unroll)
        # Line search over open-loop steps u_hat + alpha du (du the LQ's own rollout: robust
        # far from the optimum, as in the iterated method) and closed-loop ones (iLQR).
        _, dus = rollout_lq(sol, problem, jnp.zeros(nX, g.dtype), config.unroll)
        open_us = us[None] + alphas[:, None, None] * dus[None]
        open_xs = jax.vmap(model.simulate)(open_us)
        closed_xs, closed_us = jax.vmap(forward)(alphas)
        trial_xs = jnp.concatenate([open_xs, closed_xs])
        trial_us = jnp.concatenate([open_us, closed_us])
        Ls = jax.vmap(lambda a, b: lagrangian(a, b, lam, mu))(trial_xs, trial_us)
        Ls = jnp.where(jnp.isfinite(Ls), Ls, jnp.inf)
        best = jnp.argmin(Ls)
        accept = Ls[best] < lagrangian(xs, us, lam, mu)
        xs = jnp.where(accept, trial_xs[best], xs)
        us = jnp.where(accept, trial_us[best], us)
        return xs, us, accept

    def gauss_newton(carry, _):
        # after a pass without descent the next would repeat it exactly: skipped
        xs, us, lam, mu, stalled, passes = carry
        xs, us, accept = jax.lax.cond(stalled, lambda: (xs, us, jnp.array(False)),
                                      lambda: pass_(xs, us, lam, mu))
        return (xs, us, lam, mu, stalled | ~accept, passes + ~stalled), None

    def update(carry):
        xs, us, lam, mu, _, cost_before, passes = carry
        (xs, us, lam, mu, _, passes), _ = jax.lax.scan(
            gauss_newton, (xs, us, lam, mu, jnp.array(False), passes), None, length=al.inner)
        g = g_all(xs, us)
        cost = eq27(xs, us)
        worst = jnp.max(g, initial=-jnp.inf)
        # converged: the cost settled since the update before, every constraint met within
        # tol^2, the margin a range keeps at a start or goal on its end (within tol it could
        # pass that end; the loop run on drives its residual to about 1e-9)
        done = ((jnp.abs(cost - cost_before) <= config.tol * jnp.abs(cost))
                & (worst <= al.tol**2))
        return (xs, us, jnp.maximum(0.0, lam + mu * g), mu * al.growth, done, cost, passes)

    def outer(carry, _):
        stop = carry[4] if al.early_stop else jnp.array(False)
        carry = jax.lax.cond(stop, lambda c: c, update, carry)
        return carry, carry[5]

    lam0 = jnp.zeros((us0.shape[0], m), x_goal.dtype)
    # the first update is never converged: its "cost before" is NaN
    init = (xs0, us0, lam0, jnp.asarray(al.mu, x_goal.dtype), jnp.array(False),
            jnp.full((), jnp.nan, x_goal.dtype), jnp.array(0))
    (xs, us, lam, _, settled, _, passes), cost = jax.lax.scan(outer, init, None,
                                                              length=al.outer)
    worst = jnp.max(g_all(xs, us), initial=-jnp.inf)
    settled = settled if al.outer > 1 else jnp.array(True)
    return us, xs, cost, lam, worst, settled & (worst <= al.tol), passes


def _plan_constrained_impl(m: Maneuver, params: CraneParams, config: PlannerConfig,
                           constraints: Constraints, al: ALConfig,
                           samples: ParameterSamples | None,
                           site: Site | None, reference, waypoints=None,
                           corridor=None) -> ConstrainedPlan:
    h, x0, ubar = _nominal_inputs(m, config)
    if reference is not None:  # a given nominal (a timed global path) in place of the quintic
        ubar = jnp.asarray(reference, x0.dtype)
    x_goal = goal_state(m).astype(x0.dtype)
    single = models.single(x0, x_goal, h, params, config.discretization, config.substeps,
                           config.unroll)
    if samples is None:
        model = single
    else:  # one input sequence for every sample (`jaxdp.planning.models.ensemble`)
        sample_params = jax.tree.map(lambda v: jnp.asarray(v, x0.dtype), samples.params)
        model = models.ensemble(x0, x_goal, h, sample_params,
                                jnp.asarray(samples.weights, x0.dtype), config.discretization,
                                config.substeps, config.unroll)
    us, xs, cost, lam, worst, converged, passes = optimize_constrained(
        model, ubar, h, params, config, constraints, al, site=site, waypoints=waypoints,
        corridor=corridor)
    xs = single.simulate(us)  # the plan on `params`, as for any plan
    err = jnp.linalg.norm(xs[-1] - x_goal)
    finite = jnp.all(jnp.isfinite(us)) & jnp.all(jnp.isfinite(xs))
    plan = Plan(us, xs, ubar, single.simulate(ubar), h, cost, jnp.full_like(cost, err),
                passes, converged, finite,
                physically_valid(m, params))
    return ConstrainedPlan(plan, worst, worst <= al.tol, lam)


def _full_precision(m, params, config, constraints, al, samples, site, reference, waypoints,
                    corridor):
    with jax.default_matmul_precision("highest"):
        return _plan_constrained_impl(m, params, config, constraints, al, samples, site,
                                      reference, waypoints, corridor)


_plan_constrained_jit = jax.jit(_full_precision,
                                static_argnames=("config", "constraints", "al"))


def plan_constrained(maneuver: Maneuver, params: CraneParams = CraneParams(),
                     config: PlannerConfig = PlannerConfig(),
                     constraints: Constraints = Constraints(),
                     al: ALConfig = ALConfig(),
                     samples: ParameterSamples | None = None,
                     site: Site | None = None,
                     reference: Float[ArrayLike, "N 4"] | None = None,
                     waypoints: Waypoints | None = None,
                     corridor: Corridor | None = None) -> ConstrainedPlan:
    """Plan one maneuver subject to `constraints` (the module docstring; jitted, vmappable).

    Args:
      maneuver: start, goal, tf, initial sway.
      params: the crane (its limits are the constraints' bounds).
      config: the planner's grid and weights (`steps`, `penalty`, `effort`, `tol`,
        `discretization`, `substeps`); its `method`, `solver` and `passes` are not used.
      constraints: which constraints (`Constraints`).
      al: the augmented-Lagrangian loop (`ALConfig`).
      samples: for a robust plan, the parameter samples (`jaxdp.parameter_range`): one input
        sequence for all, every sample's terminal state penalized as in `plan_robust`'s
        "samples" form; the returned plan's rollout is on `params`.
      site: a work site (`jaxdp.cycle.site.Site`) whose obstacles every body keeps
        `Constraints.clearance` from (needs that field set).
      reference: held inputs (N, 4) to use in place of the quintic's, as the effort's
        reference r of eq. 27 and as the first guess: a timed global path
        (`jaxdp.cycle.path.time_parameterize`'s `us`, from the maneuver's q0 at rest to its qf
        at rest on the same N-step grid of its tf).
      waypoints: timed waypoints (`Waypoints`, `waypoints_at`) on the plan's N-step grid: the
        joints within `tol` of each pose at its step.
      corridor: a path to follow (`Corridor`, `corridor_along`): the joints within `tol` of
        its polyline at every step, at whatever time.

    Returns:
      `ConstrainedPlan`.

    Examples:
      Maneuver B at 2.8 s, where the unconstrained plan needs more than the slew's
      acceleration limit:

      >>> import jaxdp
      >>> m = jaxdp.maneuver("B", tf=2.8)
      >>> c = jaxdp.plan_constrained(m, config=jaxdp.PlannerConfig(steps=50))
      >>> bool(c.feasible), bool(c.max_violation <= 1e-3)
      (True, True)
    """
    config = PlannerConfig(*config).validate()
    constraints = Constraints(*constraints).validate()
    al = ALConfig(*al).validate()
    if not al.tol < constraints.fraction:
        raise validation.SettingError(
            "tol", f"tol must be below Constraints.fraction (the limits are held tol inside "
            f"that share of themselves), got tol {al.tol:g} and fraction "
            f"{constraints.fraction:g}")
    if _is_concrete(params):
        validate_params(params, scalar=True)
    if _is_concrete(maneuver):
        validate_maneuver(maneuver, params)
    if samples is not None:
        samples = validate_samples(samples)
    if (site is None) != (constraints.clearance is None):
        raise validation.SettingError(
            "clearance", "a site constraint needs both a site and Constraints.clearance "
            f"(got site {'None' if site is None else 'given'}, clearance "
            f"{constraints.clearance!r})")
    if site is not None and _is_concrete(site):
        validate_site(site)
    if reference is not None:
        shape = tuple(jnp.shape(reference))
        if shape != (config.steps, 4):
            raise validation.SettingError(
                "reference", f"reference must hold (steps, 4) = ({config.steps}, 4) held "
                f"inputs, got shape {shape}")
    if waypoints is not None:
        waypoints = Waypoints(*waypoints)
        shapes = (tuple(jnp.shape(waypoints.q)), tuple(jnp.shape(waypoints.active)))
        if shapes != ((config.steps, 4), (config.steps,)):
            raise validation.SettingError(
                "waypoints", f"waypoints must hold q (steps, 4) and active (steps,) on the "
                f"plan's grid of {config.steps} steps, got shapes {shapes[0]} and {shapes[1]}"
                " (jaxdp.planning.constrained.waypoints_at builds them)")
    if corridor is not None:
        corridor = Corridor(*corridor)
        shape = tuple(jnp.shape(corridor.vertices))
        if len(shape) != 2 or shape[0] < 2 or shape[1] != 4 or jnp.ndim(corridor.tol) != 0:
            raise validation.SettingError(
                "corridor", f"a corridor must hold vertices (K, 4), K >= 2, and a scalar tol, "
                f"got shapes {shape} and {tuple(jnp.shape(corridor.tol))} "
                "(jaxdp.planning.constrained.corridor_along builds one)")
    return _plan_constrained_jit(maneuver, params, config, constraints, al, samples, site,
                                 reference, waypoints, corridor)
