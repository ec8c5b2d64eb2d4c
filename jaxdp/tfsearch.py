"""The shortest safe maneuver: gradient-based search for the minimum tf (issue 5).

For a maneuver (q0, qf, initial sway) and a planner (`PlannerConfig`, N fixed, h = tf / N),
find the smallest maneuver time tf whose DP plan is **feasible** (`jaxdp.limits`): joint
rates and accelerations within `CraneParams.velocity_limit` / `acceleration_limit`, residual
sway at most `SafetyBounds.residual_sway_deg` (default 0.5 deg) on the nonlinear model,
optionally the sway during the maneuver at most `max_sway_deg`, and the goal reached:

    minimize tf  subject to  g_i(tf) = value_i(plan(tf)) / bound_i - 1 <= 0,  i = 1..13.

**Derivatives.** Every g_i is a differentiable function of tf through the quintic nominal,
the linearization, the DP (or its closed-form Gramian solve) and the nonlinear rollout:
`plan` is jitted with tf traced, so a new tf never recompiles. tf is a scalar, so the search
takes d g / d log tf by **forward mode** (`jax.jvp`, `constraint_slopes`): all 13
derivatives in one pass at about twice a plan's cost, with no reverse-mode tape, and it
compiles in a third of the time of `jax.grad` through the planner (whose linearization is
already a Jacobian: reverse over forward). `jax.grad` works as well (tests/test_planner.py).
The iterated planner is differentiated **unrolled**: its fixed-length `lax.scan` of
Gauss-Newton steps as computed. Implicit differentiation would assume the stationarity
condition holds exactly, which a tolerance-stopped, line-searched iteration does not give; the
unrolled derivative is the exact derivative of the plan actually used, and the quantity the
search needs.

**Search** (`search_tf` for one maneuver, pure and vmappable; `search_tf_batch` for a batch,
vmapped in chunks, each case with its own tf), one `lax.while_loop` whose every iteration
plans at the current tf, takes the slopes of the smooth surrogates and judges the plan with
the true metrics:

1. *Bounds and warm start* (`time_bounds`): per joint with displacement D, the quintic (peak
   velocity 1.875 D / tf, peak acceleration (10 / sqrt 3) D / tf^2) meets the limits from
   tf_quintic = max_j max(1.875 D_j / vmax_j, sqrt(5.7735 D_j / amax_j)): the warm start. No
   rest-to-rest motion meets them below the bang-bang time, max_j of 2 sqrt(D_j / amax_j) if
   D_j <= vmax_j^2 / amax_j else D_j / vmax_j + vmax_j / amax_j: the interval's lower end;
   the upper end is `upper_factor` (2.5) x tf_quintic (both clipped to `tf_range`).
2. *Gradient phase*: minimize the smooth penalty s + (rho / 2) sum_i max(0, g_i(s))^2 over
   s = log tf, g_i the log-sum-exp surrogates of `jaxdp.limits.smooth_constraints` (biased
   upwards by a fraction of `temperature`). The update is optax's (`optimizer="newton"`: the
   gradient preconditioned by the Gauss-Newton curvature rho sum g_i'^2, clipped to
   `max_step`, through `optax.sgd`; or `"adam"`), safeguarded like a safeguarded Newton root
   finder: the points where the penalty's derivative was negative and positive bracket its
   minimum, and a step leaving the bracket is a bisection. A case stops when |d s| < `xtol`
   (or after `iterations` steps). In 1-D this is Newton's method on the binding constraint:
   a few steps from the warm start.
3. *Polish* with the true metrics: every iteration's plan (gradient steps included) updates a
   bracket, the smallest feasible tf (hi) and the largest infeasible tf below it (lo); probes
   continue by Newton on the true violation (with the smooth slope of the binding constraint)
   aimed rtol / 3 past the root, the secant or bisection inside a bracket, until
   hi / lo - 1 <= `rtol` (0.1 %). The answer tf_min = hi is always verified feasible.

**True metrics**: the plan re-simulated on the nonlinear model with RK4 steps of at most
`check_dt` (1 ms by default) over [0, tf] and the 6 s residual window (`jaxdp.metrics`); where
check_dt >= tf / N for the whole interval, the planner's own rollout is judged and only the
window is simulated (`check_dt=0.02`: a fraction of the cost, the same residual sway to about
5e-4 deg), as in `jaxdp.batch.plan_batch`. The search and the grid judge alike.

Status per maneuver (`STATUS`): 0 converged (tf_min feasible, an infeasible tf within rtol
below it, or tf_min at the lower bound); 1 infeasible (infeasible even at the interval's
upper end); 2 iteration limit (out of probes: tf_min, if finite, is feasible but not proven
minimal); 3 not finite (no finite plan at the probes).

**Brute force** (`tf_grid`, `default_grid`, `grid_minimum`): plan and judge every case at every
point of a grid (per-case geometric grids over the same interval, spacing 0.25 % by default);
the grid's minimum is its smallest feasible point, and `tf_min_connected` the smallest point
from which every larger one is feasible. Feasibility in tf can be non-monotone (LNT's residual
sway oscillates with tf); the search finds a boundary (feasible tf_min with an infeasible tf
just below), which is the grid's minimum unless a feasible island lies below it.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .batch import batch_mesh, progress_bar
from .crane.params import CraneParams
from .limits import (
    CONSTRAINT_NAMES,
    LimitReport,
    SafetyBounds,
    limit_report,
    limits_array,
    smooth_constraints,
)
from .maneuvers import Maneuver, validate_maneuver
from .metrics import HOLD_TIME, check_steps, default_substeps, evaluate, measure
from .planner import PlannerConfig, plan
from .scenarios import Scenarios

__all__ = [
    "STATUS",
    "simulate_tf_min",
    "TFSearchSettings",
    "TimeBounds",
    "SearchResult",
    "GridResult",
    "time_bounds",
    "tf_constraints",
    "smooth_tf_constraints",
    "constraint_slopes",
    "penalty",
    "OPTIMIZERS",
    "search_tf",
    "search_tf_batch",
    "tf_grid",
    "default_grid",
    "grid_minimum",
    "eval_substeps",
    "tip_distance",
    "plot_progress",
    "plot_tf_min",
    "CONSTRAINT_NAMES",
]

#: Gradient-phase optimizers (`TFSearchSettings.optimizer`).
OPTIMIZERS = ("newton", "adam")
#: Meaning of `SearchResult.status`.
STATUS = {0: "converged", 1: "infeasible", 2: "iteration limit", 3: "not finite"}


class TFSearchSettings(NamedTuple):
    """Static search settings (hashable; changing one recompiles).

    Attributes:
      bounds: sway and goal bounds (`SafetyBounds`: residual sway 0.5 deg, no sway bound
        during the maneuver, terminal joint error 1e-3).
      optimizer: the gradient phase's optax update: "newton" (default; the penalty's
        gradient divided by its Gauss-Newton curvature, clipped to max_step, `optax.sgd`) or
        "adam" (`optax.adam` on the raw gradient, learning rate decaying exponentially from
        learning_rate to final_learning_rate, clipped to max_step).
      iterations: maximum gradient steps, >= 0 (0: the polish from the warm start only, a
        derivative-free bracketing bisection: the baseline).
      rho: penalty weight on the normalized constraints (> 0); the penalty's minimum violates
        the active smooth constraint by 1 / (rho |dg / dlog tf|), 0.1 % at most by default.
      max_step: largest change of log tf per gradient step (trust region).
      learning_rate, final_learning_rate: Adam's step schedule (optimizer "adam" only).
      temperature: soft-max temperature of the surrogates, a fraction of each bound (> 0).
      xtol: the gradient phase stops a case when |d log tf| < xtol.
      polish_steps: maximum true-metric probes of the polish, >= 1.
      polish_step: first relative step of the bracketing when no slope is known (doubles).
      rtol: converged when an infeasible tf lies within tf_min / (1 + rtol).
      upper_factor: the interval's upper end, as a multiple of the quintic warm start (> 1).
      tf_range: absolute clip (low, high) of the interval [s].
      hold_steps: samples of the 6 s hold in the smooth residual-sway surrogate.
    """

    bounds: SafetyBounds = SafetyBounds()
    optimizer: str = "newton"
    iterations: int = 12
    rho: float = 1e3
    max_step: float = 0.15
    learning_rate: float = 0.03
    final_learning_rate: float = 0.002
    temperature: float = 0.003
    xtol: float = 1e-4
    polish_steps: int = 10
    polish_step: float = 0.01
    rtol: float = 1e-3
    upper_factor: float = 2.5
    tf_range: tuple = (0.5, 20.0)
    hold_steps: int = 300

    def validate(self) -> TFSearchSettings:
        """Raise ValueError naming the field; return self."""
        SafetyBounds(*self.bounds).validate()
        for name in ("iterations", "polish_steps", "hold_steps"):
            v = getattr(self, name)
            low = 0 if name == "iterations" else 1
            if not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        for name in ("learning_rate", "final_learning_rate", "rho", "max_step", "temperature",
                     "xtol", "polish_step", "rtol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.upper_factor) and self.upper_factor > 1):
            raise ValueError(f"upper_factor must be a finite number > 1, got {self.upper_factor!r}")
        lo, hi = (float(v) for v in self.tf_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"tf_range must be (low, high) seconds with 0 < low < high, got "
                             f"{self.tf_range!r}")
        return self


class TimeBounds(NamedTuple):
    """Time bounds of one maneuver [s] (shape () each, or (B,) for a batch).

    Attributes:
      bang_bang: no rest-to-rest motion within the limits is shorter (per joint bang-bang).
      quintic: the quintic's minimum time at the limits (warm start).
      lower, upper: the search interval (bang_bang and upper_factor * quintic, clipped).
    """

    bang_bang: jnp.ndarray
    quintic: jnp.ndarray
    lower: jnp.ndarray
    upper: jnp.ndarray


class SearchResult(NamedTuple):
    """Per-maneuver results of the search (leading axis B in `search_tf_batch`, NumPy there).

    Attributes:
      tf_min: the shortest verified-feasible tf [s] (NaN if none found), shape ().
      status: `STATUS` code, shape () int.
      tf_below: the largest tf found infeasible below tf_min (0 if none), shape ().
      report: `LimitReport` of the plan at tf_min (residual sway, peaks, constraints).
      bounds: `TimeBounds` (warm start, interval).
      tf_history: the tf of each iteration (entry 0 the warm start; NaN once stopped),
        shape (iterations + polish_steps,).
      phase_history: 0 for a gradient step, 1 for a polish probe, -1 once stopped (same
        shape).
      violation_history: true max constraint (`LimitReport.violation`) at each iteration.
      smooth_history: max smooth constraint at each iteration (NaN without derivatives).
      gradient_steps: gradient steps taken, shape () int.
      probes: polish probes taken, shape () int (plans evaluated: gradient_steps + probes,
        each a forward-mode derivative of the plan (a plain plan if iterations = 0) and its
        true-metric evaluation).
    """

    tf_min: jnp.ndarray
    status: jnp.ndarray
    tf_below: jnp.ndarray
    report: LimitReport
    bounds: TimeBounds
    tf_history: jnp.ndarray
    phase_history: jnp.ndarray
    violation_history: jnp.ndarray
    smooth_history: jnp.ndarray
    gradient_steps: jnp.ndarray
    probes: jnp.ndarray


class GridResult(NamedTuple):
    """A brute-force sweep over tf (NumPy arrays, leading axis B).

    Attributes:
      tf: the grid, shape (B, G) [s].
      violation: max normalized constraint of the plan at each point (inf if not finite),
        shape (B, G); feasible: violation <= 0, shape (B, G).
      constraints: every normalized constraint, shape (B, G, 13) (`CONSTRAINT_NAMES`).
      tf_min: the smallest feasible grid point (NaN if none), shape (B,).
      tf_min_connected: the smallest grid point from which every larger grid point is
        feasible (NaN if the last one is not), shape (B,).
      index: grid index of tf_min (-1 if none), shape (B,).
    """

    tf: np.ndarray
    violation: np.ndarray
    feasible: np.ndarray
    constraints: np.ndarray
    tf_min: np.ndarray
    tf_min_connected: np.ndarray
    index: np.ndarray


# --------------------------------------------------------------------------- bounds


def time_bounds(
    maneuver: Maneuver, params: CraneParams = CraneParams(), settings=None
) -> TimeBounds:
    """The bang-bang lower bound, the quintic warm start and the search interval.

    Args:
      maneuver: one maneuver (q0, qf shape (4,)) or a batch (B, 4) (tf is ignored).
      params: the crane (limits).
      settings: `TFSearchSettings` (interval); default `TFSearchSettings()`.

    Returns:
      `TimeBounds`, each of shape () (or (B,)).

    >>> import jaxdp
    >>> from jaxdp.tfsearch import time_bounds
    >>> round(float(time_bounds(jaxdp.maneuver("B")).quintic), 3)   # slew 45 deg at 30 deg/s
    2.812
    """
    settings = TFSearchSettings() if settings is None else settings
    d = jnp.abs(maneuver.qf - maneuver.q0)
    vmax, amax = (jnp.broadcast_to(v, d.shape) for v in limits_array(params, d.dtype))
    quintic = jnp.maximum(1.875 * d / vmax, jnp.sqrt(10.0 / math.sqrt(3.0) * d / amax))
    triangle = d <= vmax**2 / amax
    bang = jnp.where(triangle, 2.0 * jnp.sqrt(d / amax), d / vmax + vmax / amax)
    quintic, bang = jnp.max(quintic, axis=-1), jnp.max(bang, axis=-1)
    lo, hi = (float(v) for v in settings.tf_range)
    lower = jnp.clip(bang, lo, hi)
    upper = jnp.clip(settings.upper_factor * quintic, lo, hi)
    upper = jnp.maximum(upper, jnp.minimum(lower * settings.upper_factor, hi))
    return TimeBounds(bang, quintic, lower, upper)


def eval_substeps(tf_max: float, steps: int) -> int:
    """RK4 substeps per plan step for a true-metric evaluation step <= 1 ms up to tf_max."""
    return default_substeps(float(tf_max), steps)


# --------------------------------------------------------------------------- constraints


def tf_constraints(
    tf,
    maneuver: Maneuver,
    params: CraneParams,
    config: PlannerConfig,
    bounds: SafetyBounds = SafetyBounds(),
    substeps: int = 10,
    hold_steps: int = 1200,
    hold_substeps: int = 2,
):
    """Plan at tf and judge it with the true metrics: (`LimitReport`, `Plan`).

    Args:
      tf: maneuver time [s], scalar (traced: no recompilation per tf).
      maneuver: the maneuver (its own tf is replaced); params: the crane.
      config: planner settings (static); bounds: sway and goal bounds (static).
      substeps: RK4 substeps per step of the evaluation (static; `eval_substeps`). Equal to
        `config.substeps`, the plan's own rollout is judged and only the window simulated.
      hold_steps, hold_substeps: samples of the 6 s residual window and RK4 steps per sample
        (static; `jaxdp.metrics.check_steps` gives all three for a step bound).
    """
    m = maneuver._replace(tf=jnp.asarray(tf, maneuver.q0.dtype))
    p = plan(m, params, config)
    check = (substeps, hold_steps, hold_substeps)
    return _judge(p.us, p.xs, p.finite, m, params, config, bounds, check), p


def _judge(us, xs, plan_finite, m, params, config, bounds, check):
    """True-metric `LimitReport` of held inputs (not finite: infeasible, violation inf).

    check = (substeps, hold_steps, hold_substeps); where substeps is the planner's, its
    rollout `xs` is the check's and only the residual window is simulated (as `plan_batch`).
    """
    substeps, hold_steps, hold_substeps = check
    if substeps == config.substeps:
        metrics, trajectory = measure(xs, us, m, params, HOLD_TIME, hold_steps, hold_substeps,
                                      config.unroll)
    else:
        metrics, trajectory = evaluate(us, m, params, substeps, HOLD_TIME, hold_steps,
                                       hold_substeps, config.unroll)
    report = limit_report(metrics, trajectory, config.steps, params, bounds)
    finite = report.finite & plan_finite
    return report._replace(finite=finite, feasible=report.feasible & finite,
                           violation=jnp.where(finite, report.violation, jnp.inf))


def smooth_tf_constraints(
    tf,
    maneuver: Maneuver,
    params: CraneParams,
    config: PlannerConfig,
    settings: TFSearchSettings = TFSearchSettings(),
):
    """The smooth surrogate constraints at tf, shape (13,) (`CONSTRAINT_NAMES`), and the
    plan's `finite` flag; differentiable in tf (`jax.grad`), jittable, vmappable.

    Args:
      tf: maneuver time [s], scalar (traced).
      maneuver, params: the maneuver (its tf replaced) and the crane.
      config: planner settings (static); settings: search settings (static).

    Returns:
      (g, finite): g_i = soft value_i / bound_i - 1, shape (13,); finite shape () bool.
    """
    m = maneuver._replace(tf=jnp.asarray(tf, maneuver.q0.dtype))
    p = plan(m, params, config)
    g = smooth_constraints(p.xs, p.us, m, params, settings.bounds, settings.temperature,
                           settings.hold_steps)
    return g, p.finite & jnp.all(jnp.isfinite(g))


# --------------------------------------------------------------------------- search


def constraint_slopes(s, maneuver, params, config, settings):
    """Smooth constraints at tf = exp(s) and their derivatives d g / d log tf, by forward-mode
    autodiff (one `jax.jvp` through the planner: a scalar input, so forward mode gives all 13
    derivatives at about twice the cost of a plan, with no reverse-mode tape).

    Returns:
      (g, dg), shape (13,) each.
    """
    f = lambda s_: smooth_tf_constraints(jnp.exp(s_), maneuver, params, config, settings)[0]
    return jax.jvp(f, (s,), (jnp.ones_like(s),))


def penalty(s, g, rho):
    """The smooth penalty objective of the gradient phase: s + (rho / 2) sum max(0, g)^2."""
    return s + 0.5 * rho * jnp.sum(jnp.maximum(g, 0.0) ** 2)


def _optimizer(settings):
    import optax  # here, so that `import jaxdp` stays light

    if settings.optimizer == "newton":
        # the update is the Gauss-Newton-preconditioned gradient, clipped (a trust region)
        return optax.chain(optax.clip(settings.max_step), optax.sgd(1.0))
    K = max(settings.iterations, 1)
    decay = (settings.final_learning_rate / settings.learning_rate) ** (1.0 / K)
    schedule = optax.exponential_decay(settings.learning_rate, 1, decay)
    return optax.chain(optax.adam(schedule), optax.clip(settings.max_step))


def _probe(s, m, params, config, settings, check, slopes: bool):
    """Plan at tf = exp(s): smooth constraints g, their slopes dg / dlog tf (forward mode,
    NaN if not `slopes`) and the plan's true-metric `LimitReport` (check as `_judge`)."""
    bounds = settings.bounds

    def smooth(s_):
        mm = m._replace(tf=jnp.exp(s_))
        p = plan(mm, params, config)
        g = smooth_constraints(p.xs, p.us, mm, params, bounds, settings.temperature,
                               settings.hold_steps)
        return g, (p.us, p.xs)

    if slopes:
        (g, (us, xs)), (dg, _) = jax.jvp(smooth, (s,), (jnp.ones_like(s),))
    else:
        g, (us, xs) = smooth(s)
        dg = jnp.full_like(g, jnp.nan)
    finite = jnp.all(jnp.isfinite(us)) & jnp.all(jnp.isfinite(g))
    report = _judge(us, xs, finite, m._replace(tf=jnp.exp(s)), params, config, bounds, check)
    return g, dg, report


class _State(NamedTuple):
    k: jnp.ndarray  # iterations done
    s: jnp.ndarray  # log tf of the next probe
    phase: jnp.ndarray  # 0 gradient, 1 polish
    n_grad: jnp.ndarray
    n_polish: jnp.ndarray
    opt_state: tuple
    left: jnp.ndarray  # penalty bracket in log tf: d penalty / ds < 0 at left, > 0 at right
    right: jnp.ndarray
    lo: jnp.ndarray  # true bracket in tf: lo infeasible (0: none), hi feasible (inf: none)
    v_lo: jnp.ndarray
    hi: jnp.ndarray
    v_hi: jnp.ndarray
    rep_hi: LimitReport
    step: jnp.ndarray  # polish step without a slope (log), doubling
    done: jnp.ndarray
    closed: jnp.ndarray
    top: jnp.ndarray  # infeasible at the interval's upper end
    nonfinite: jnp.ndarray
    hist_t: jnp.ndarray
    hist_phase: jnp.ndarray
    hist_v: jnp.ndarray
    hist_g: jnp.ndarray


def _gradient_step(st: _State, g, dg, opt, settings, s_lo, s_hi):
    """One safeguarded step on the smooth penalty; returns (s_new, opt_state, left, right,
    converged)."""
    s, rho = st.s, settings.rho
    ok = jnp.all(jnp.isfinite(g)) & jnp.all(jnp.isfinite(dg))
    g, dg = jnp.where(ok, g, 0.0), jnp.where(ok, dg, 0.0)
    i = jnp.argmax(g)
    active = g > 0.0
    dpen = 1.0 + rho * jnp.sum(jnp.where(active, g * dg, 0.0))  # d penalty / ds
    grad = dpen
    if settings.optimizer == "newton":
        # Gauss-Newton on the penalty with the constraints linearized in s; the largest
        # constraint counts as active if it grows as tf shrinks (dg < 0), so from a feasible
        # point the step goes to the linearized penalty's minimum, -1 / (rho dg^2) - g / dg
        # for one constraint, instead of the whole trust region
        model = active | ((jnp.arange(g.shape[0]) == i) & (dg < 0))
        gn_grad = 1.0 + rho * jnp.sum(jnp.where(model, g * dg, 0.0))
        curvature = rho * jnp.sum(jnp.where(model, dg**2, 0.0))
        grad = jnp.where(curvature > 0, gn_grad / jnp.maximum(curvature, 1e-30),
                         settings.max_step)
    updates, opt_state = opt.update(grad, st.opt_state, s)
    # Safeguard (as in a safeguarded Newton root finder): d penalty / ds changes sign at the
    # penalty's minimum, so the points where it was negative (left) and positive (right)
    # bracket it; a step out of the bracket becomes a bisection. Not finite (too short a tf)
    # counts as left.
    dpen = jnp.where(ok, dpen, -1.0)
    left = jnp.where(dpen < 0, jnp.maximum(st.left, s), st.left)
    right = jnp.where(dpen > 0, jnp.minimum(st.right, s), st.right)
    s_new = jnp.where(ok, s + updates, s + settings.max_step)
    both = jnp.isfinite(left) & jnp.isfinite(right)
    s_new = jnp.where(both & ((s_new <= left) | (s_new >= right)), 0.5 * (left + right), s_new)
    s_new = jnp.clip(s_new, s_lo, s_hi)
    converged = ok & ((jnp.abs(s_new - s) < settings.xtol) | (both & (right - left <
                                                                     settings.xtol)))
    return s_new, opt_state, left, right, converged


def _polish_step(st: _State, t, feasible, slope, settings, log_lo, log_hi):
    """The next probe (log tf) from the true bracket (see `search_tf`); returns (r, step)."""
    offset = math.log1p(settings.rtol) / 3.0
    have_hi, have_lo = jnp.isfinite(st.hi), st.lo > 0
    a = jnp.log(jnp.maximum(st.lo, 1e-30))
    b = jnp.log(jnp.where(have_hi, st.hi, 1.0))
    slope_ok = jnp.isfinite(slope) & (slope < 0)
    # Newton on the violation v from the end just probed (v / slope, the slope of the
    # binding constraint's smooth surrogate), aimed rtol / 3 past the root so that the next
    # probe lands on the other side of it
    end, v_end = jnp.where(feasible, b, a), jnp.where(feasible, st.v_hi, st.v_lo)
    dx = -v_end / jnp.where(slope_ok, slope, -1.0)
    newton_ok = slope_ok & jnp.isfinite(dx)
    aim = jnp.where(feasible, -offset, offset)
    r_newton = end + jnp.where(newton_ok, dx, 0.0) + aim
    # bracketed: Newton if it stays inside, else the secant, every third probe bisection
    v_a = jnp.where(jnp.isfinite(st.v_lo), st.v_lo, 1.0)
    frac = jnp.clip(v_a / jnp.maximum(v_a - st.v_hi, 1e-30), 0.0, 1.0)
    r_secant = a + (b - a) * frac + aim
    guard = jnp.minimum(0.25 * (b - a), offset)
    inside = newton_ok & (r_newton > a + guard) & (r_newton < b - guard)
    r_in = jnp.where(inside, r_newton, r_secant)
    r_in = jnp.where(st.n_polish % 3 == 2, 0.5 * (a + b), r_in)
    r_in = jnp.clip(r_in, a + guard, b - guard)
    # one side only: Newton (at most 4 steps away) or a doubling step
    down = b + jnp.clip(jnp.where(newton_ok, r_newton - b, -st.step), -4.0 * st.step, -offset)
    up_from = jnp.log(jnp.maximum(st.lo, t))
    up = up_from + jnp.clip(jnp.where(newton_ok, r_newton - up_from, st.step), offset,
                            4.0 * st.step)
    r = jnp.where(have_hi & have_lo, r_in, jnp.where(have_hi, down, up))
    step = jnp.where(have_hi & have_lo, st.step, 2.0 * st.step)
    return jnp.clip(r, log_lo, log_hi), step


def _search(m, params, config, settings, check):
    tb = time_bounds(m, params, settings)
    log_lo, log_hi = jnp.log(tb.lower), jnp.log(tb.upper)
    s0 = jnp.clip(jnp.log(tb.quintic), log_lo, log_hi)
    dtype = s0.dtype
    K, P = settings.iterations, settings.polish_steps
    total = K + P
    slopes = K > 0
    opt = _optimizer(settings)
    log_rtol = math.log1p(settings.rtol)
    inf = jnp.asarray(jnp.inf, dtype)
    shapes = jax.eval_shape(lambda s_: _probe(s_, m, params, config, settings, check,
                                              False)[2], s0)
    empty = jax.tree.map(
        lambda v: jnp.full(v.shape, jnp.nan if v.dtype.kind == "f" else False, v.dtype), shapes
    )
    false = jnp.array(False)
    nan_hist = jnp.full((total,), jnp.nan, dtype)
    init = _State(
        k=jnp.array(0), s=s0, phase=jnp.array(0 if slopes else 1), n_grad=jnp.array(0),
        n_polish=jnp.array(0), opt_state=opt.init(s0), left=-inf, right=inf,
        lo=jnp.zeros((), dtype), v_lo=inf, hi=inf, v_hi=inf, rep_hi=empty,
        step=jnp.asarray(math.log1p(settings.polish_step), dtype), done=false, closed=false,
        top=false, nonfinite=false, hist_t=nan_hist, hist_phase=jnp.full((total,), -1),
        hist_v=nan_hist, hist_g=nan_hist,
    )  # fmt: skip

    def body(st: _State) -> _State:
        g, dg, rep = _probe(st.s, m, params, config, settings, check, slopes)
        t, v, feas = jnp.exp(st.s), rep.violation, rep.feasible
        # the true bracket: every probe counts, gradient steps included
        better = feas & (t < st.hi)
        hi, v_hi = jnp.where(better, t, st.hi), jnp.where(better, v, st.v_hi)
        rep_hi = jax.tree.map(lambda x, y: jnp.where(better, x, y), rep, st.rep_hi)
        new_lo = ~feas & (t > st.lo) & (t < hi)
        lo, v_lo = jnp.where(new_lo, t, st.lo), jnp.where(new_lo, v, st.v_lo)
        reset = lo >= hi
        lo, v_lo = jnp.where(reset, 0.0, lo), jnp.where(reset, inf, v_lo)
        top = st.top | (~feas & (st.s >= log_hi - 1e-12))
        nonfinite = st.nonfinite | ~rep.finite
        have_hi = jnp.isfinite(hi)
        closed = have_hi & (lo > 0) & (jnp.log(hi) - jnp.log(jnp.maximum(lo, 1e-30))
                                       <= log_rtol)
        closed = closed | (have_hi & (hi <= tb.lower * (1.0 + 1e-12)))
        st = st._replace(lo=lo, v_lo=v_lo, hi=hi, v_hi=v_hi, rep_hi=rep_hi, top=top,
                         nonfinite=nonfinite, closed=closed,
                         hist_t=st.hist_t.at[st.k].set(t),
                         hist_phase=st.hist_phase.at[st.k].set(st.phase),
                         hist_v=st.hist_v.at[st.k].set(v),
                         hist_g=st.hist_g.at[st.k].set(jnp.max(g)))
        # proposals of both phases; the gradient phase ends when it converged or ran out
        in_grad = st.phase == 0
        if slopes:
            s_g, opt_state, left, right, conv = _gradient_step(st, g, dg, opt, settings,
                                                               log_lo, log_hi)
            n_grad = st.n_grad + in_grad
            grad_next = in_grad & ~conv & (n_grad < K)
        else:
            s_g, opt_state, left, right = st.s, st.opt_state, st.left, st.right
            n_grad, grad_next = st.n_grad, false
        slope = dg[jnp.argmax(rep.constraints)]  # the true binding constraint's
        s_p, step = _polish_step(st, t, feas, slope, settings, log_lo, log_hi)
        n_polish = st.n_polish + ~in_grad
        phase = jnp.where(grad_next, 0, 1)
        done = closed | (top & ~have_hi) | (n_polish >= P)
        return st._replace(
            k=st.k + 1, s=jnp.where(grad_next, s_g, s_p), phase=phase, n_grad=n_grad,
            n_polish=n_polish, opt_state=opt_state, left=left, right=right,
            step=jnp.where(grad_next, st.step, step), done=done,
        )  # fmt: skip

    st = jax.lax.while_loop(lambda st: (st.k < total) & ~st.done, body, init)
    found = jnp.isfinite(st.hi)
    status = jnp.where(found & st.closed, 0, jnp.where(
        found, 2, jnp.where(st.top, 1, jnp.where(st.nonfinite, 3, 2))))
    return SearchResult(
        tf_min=jnp.where(found, st.hi, jnp.nan), status=status.astype(jnp.int32),
        tf_below=st.lo, report=st.rep_hi, bounds=tb, tf_history=st.hist_t,
        phase_history=st.hist_phase, violation_history=st.hist_v, smooth_history=st.hist_g,
        gradient_steps=st.n_grad, probes=st.n_polish,
    )  # fmt: skip


def search_tf(
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    config: PlannerConfig = PlannerConfig(),
    settings: TFSearchSettings = TFSearchSettings(),
    substeps: int | None = None,
    check_dt: float = 1e-3,
) -> SearchResult:
    """Minimum feasible tf of one maneuver (pure; jit and vmap it, or use `search_tf_batch`).

    Args:
      maneuver: the maneuver (its tf is ignored).
      params: the crane (dynamics and actuator limits; may be traced or batched).
      config: planner settings (static); N is fixed, h = tf / N.
      settings: search settings (static).
      substeps: RK4 substeps per plan step of the true-metric evaluation (static), with the
        default window (1200 samples of 2 RK4 steps); default from check_dt.
      check_dt: the true-metric check's step bound [s] up to `settings.tf_range[1]`
        (`jaxdp.metrics.check_steps`; 1 ms by default, as `plan_batch`).

    Returns:
      `SearchResult` (see the module docstring for the stages and status codes).
    """
    config = PlannerConfig(*config).validate()
    if substeps is None:
        check = check_steps(float(settings.tf_range[1]), config.steps, check_dt)
    else:
        check = (int(substeps), 1200, 2)
    return _search(maneuver, params, config, settings, check)


@functools.partial(jax.jit, static_argnames=("config", "settings", "check"))
def _search_chunk(m, mass, params, config, settings, check):
    one = lambda mi, wi: _search(mi, params._replace(m=wi), config, settings, check)
    return jax.vmap(one)(m, mass)


def _check_scenarios(scenarios, params):
    if not isinstance(scenarios, Scenarios):
        raise ValueError(f"scenarios must be a jaxdp.scenarios.Scenarios, got {type(scenarios)}")
    b = scenarios.size
    m = scenarios.maneuver
    for name, v, shape in (("q0", m.q0, (b, 4)), ("qf", m.qf, (b, 4)), ("sway0", m.sway0, (b, 4)),
                           ("payload_mass", scenarios.payload_mass, (b,))):
        if np.shape(v) != shape:
            raise ValueError(f"scenarios {name} must have shape {shape}, got {np.shape(v)}")
    validate_maneuver(m._replace(tf=np.ones(b)), params)
    mass = np.asarray(scenarios.payload_mass, float)
    if not (np.all(np.isfinite(mass)) and np.all(mass > 0)):
        raise ValueError(f"scenarios payload_mass must be finite and > 0 kg, got {mass}")
    for name in ("velocity_limit", "acceleration_limit"):
        v = np.asarray(getattr(params, name), float)
        if v.shape != (4,) or not (np.all(np.isfinite(v)) and np.all(v > 0)):
            raise ValueError(f"params.{name} must be 4 finite numbers > 0, got {v.tolist()}")


def _chunks(b, chunk_size, n_dev=1):
    """(chunk, number of chunks): at most the batch, rounded up to a multiple of n_dev."""
    if not (isinstance(chunk_size, (int, np.integer)) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be an int >= 1, got {chunk_size!r}")
    chunk = -(-min(int(chunk_size), b) // n_dev) * n_dev
    return chunk, -(-b // chunk)


def _run_chunks(fn, scenarios: Scenarios, chunk_size, progress, desc, devices=None):
    """Call fn(maneuver chunk, mass chunk) on padded chunks, each spread over `devices` along
    its batch axis (as `plan_batch`); concatenate NumPy outputs."""
    b = scenarios.size
    mesh = batch_mesh(devices)
    n_dev = mesh.devices.size
    chunk, n_chunks = _chunks(b, chunk_size, n_dev)
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    bar = progress_bar(n_chunks, progress, desc)
    parts = []
    for c in range(n_chunks):
        lo, hi = c * chunk, min((c + 1) * chunk, b)
        index = np.concatenate([np.arange(lo, hi), np.full(chunk - (hi - lo), lo)])
        # NumPy leaves: the same (strong) types however the caller built its arrays, so
        # every call with the same shapes and settings hits one compilation
        sc = jax.tree.map(np.asarray, scenarios.take(index))
        if n_dev > 1:
            sc = jax.device_put(sc, sharding)
        out = fn(sc.maneuver, sc.payload_mass)
        parts.append(jax.tree.map(lambda v: np.asarray(v)[: hi - lo], out))
        bar.update(1)
    bar.close()
    return jax.tree.map(lambda *v: np.concatenate(v), *parts)


def search_tf_batch(
    scenarios: Scenarios,
    config: PlannerConfig = PlannerConfig(),
    settings: TFSearchSettings = TFSearchSettings(),
    params: CraneParams = CraneParams(),
    *,
    chunk_size: int = 256,
    progress: bool = True,
    check_dt: float = 1e-3,
    devices=None,
) -> SearchResult:
    """Minimum feasible tf of every case (its own tf each, vmapped, in chunks).

    Args:
      scenarios: the batch (`jaxdp.scenarios`); each case's tf is ignored, its payload mass
        replaces params.m.
      config: planner settings (static); settings: search settings (static).
      params: the crane (limits; m replaced per case).
      chunk_size: cases per compiled call (the last chunk is padded, the padding dropped).
        On a GPU the search's cost is its sequential depth (one plan and check per probe,
        up to iterations + polish_steps probes per chunk), so one chunk for the whole batch
        is fastest there; on the CPU the size matters little.
      progress: a tqdm progress bar over chunks on stderr.
      check_dt: the true-metric check's step bound [s] (`jaxdp.metrics.check_steps`, as
        `plan_batch(check_dt=...)`): 1 ms by default; where check_dt >= tf / N for every tf
        of the interval, the planner's own rollout is judged and only the 6 s window is
        simulated, in steps of check_dt (0.02: the 1 ms check's residual sway to about 5e-4
        deg, `experiments/check_accuracy.py`).
      devices: devices to spread each chunk over along its batch axis (default all local
        devices, as `plan_batch`; the chunk is rounded up to a multiple of their count).

    Returns:
      `SearchResult` of NumPy arrays with a leading axis B.
    """
    config = PlannerConfig(*config).validate()
    settings = TFSearchSettings(*settings).validate()
    _check_scenarios(scenarios, params)
    tb = time_bounds(scenarios.maneuver, params, settings)
    check = check_steps(float(np.max(np.asarray(tb.upper))), config.steps, check_dt)
    fn = lambda m, w: _search_chunk(m, w, params, config, settings, check)
    return _run_chunks(fn, scenarios, chunk_size, progress, "tf search", devices)


# --------------------------------------------------------------------------- grid


@functools.partial(jax.jit, static_argnames=("config", "bounds", "check"))
def _grid_chunk(m, mass, tfs, params, config, bounds, check):
    def point(mi, wi, tf):
        rep, _ = tf_constraints(tf, mi, params._replace(m=wi), config, bounds, *check)
        return rep.violation, rep.constraints

    per_case = lambda mi, wi, ti: jax.vmap(lambda t: point(mi, wi, t))(ti)
    return jax.vmap(per_case)(m, mass, tfs)


def default_grid(
    scenarios: Scenarios,
    params: CraneParams = CraneParams(),
    settings: TFSearchSettings = TFSearchSettings(),
    spacing: float = 0.0025,
) -> np.ndarray:
    """Per-case geometric grids over each case's search interval, shape (B, G).

    Each row runs from `TimeBounds.lower` to `TimeBounds.upper` with G points, G the
    smallest count that keeps every row's ratio of neighbours at most 1 + spacing.
    """
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a finite number > 0, got {spacing!r}")
    tb = time_bounds(scenarios.maneuver, params, settings)
    lo, hi = np.asarray(tb.lower, float), np.asarray(tb.upper, float)
    g = int(np.ceil(np.max(np.log(hi / lo)) / math.log1p(spacing))) + 1
    r = np.linspace(0.0, 1.0, g)
    return np.exp(np.log(lo)[:, None] + np.log(hi / lo)[:, None] * r[None, :])


def grid_minimum(tf, feasible):
    """The grid's minimum feasible tf per case (see `GridResult`).

    Args:
      tf: grid, shape (B, G), increasing along G; feasible: shape (B, G) bool.

    Returns:
      (tf_min, tf_min_connected, index): the smallest feasible point, the smallest point
      from which all larger points are feasible, and the index of tf_min; shape (B,) each.
    """
    tf, feasible = np.asarray(tf, float), np.asarray(feasible, bool)
    any_ = feasible.any(axis=1)
    index = np.where(any_, np.argmax(feasible, axis=1), -1)
    tf_min = np.where(any_, np.take_along_axis(tf, np.maximum(index, 0)[:, None], 1)[:, 0], np.nan)
    # connected: after the last infeasible point
    g = tf.shape[1]
    last_bad = np.where((~feasible).any(axis=1), g - 1 - np.argmax((~feasible)[:, ::-1], axis=1),
                        -1)
    conn_idx = last_bad + 1
    ok = conn_idx < g
    tf_conn = np.where(ok, np.take_along_axis(tf, np.minimum(conn_idx, g - 1)[:, None], 1)[:, 0],
                       np.nan)
    return tf_min, tf_conn, index


def tf_grid(
    scenarios: Scenarios,
    tfs,
    config: PlannerConfig = PlannerConfig(),
    bounds: SafetyBounds = SafetyBounds(),
    params: CraneParams = CraneParams(),
    *,
    chunk_size: int = 8,
    progress: bool = True,
    check_dt: float = 1e-3,
    devices=None,
) -> GridResult:
    """Brute force: plan and judge every case at every grid tf (batched, in chunks of cases).

    Args:
      scenarios: the batch (B cases; each case's tf is ignored).
      tfs: the grid, shape (G,) (the same for every case) or (B, G), increasing [s].
      config: planner settings (static); bounds: sway and goal bounds (static).
      params: the crane (limits; m replaced per case).
      chunk_size: cases per compiled call (each call plans chunk_size * G maneuvers).
      progress: a tqdm progress bar over chunks on stderr.
      check_dt: the true-metric check's step bound [s], as for `search_tf_batch`.
      devices: devices to spread each chunk over (default all local devices).

    Returns:
      `GridResult` (NumPy arrays).
    """
    config = PlannerConfig(*config).validate()
    bounds = SafetyBounds(*bounds).validate()
    _check_scenarios(scenarios, params)
    b = scenarios.size
    tfs = np.asarray(tfs, float)
    if tfs.ndim == 1:
        tfs = np.broadcast_to(tfs, (b, tfs.shape[0]))
    if tfs.ndim != 2 or tfs.shape[0] != b or tfs.shape[1] < 1:
        raise ValueError(f"tfs must have shape (G,) or ({b}, G), got {np.shape(tfs)}")
    if not (np.all(np.isfinite(tfs)) and np.all(tfs > 0)):
        raise ValueError("tfs must be finite and > 0 s")
    if np.any(np.diff(tfs, axis=1) <= 0):
        raise ValueError("tfs must increase along each row")
    check = check_steps(float(tfs.max()), config.steps, check_dt)
    dtype = np.asarray(scenarios.maneuver.q0).dtype
    cases = Scenarios(scenarios.maneuver._replace(tf=jnp.asarray(tfs, dtype)),
                      scenarios.payload_mass)
    fn = lambda m, w: _grid_chunk(m._replace(tf=None), w, m.tf, params, config, bounds, check)
    viol, cons = _run_chunks(fn, cases, chunk_size, progress, f"tf grid ({tfs.shape[1]} points)",
                             devices)
    feasible = viol <= 0
    tf_min, tf_conn, index = grid_minimum(tfs, feasible)
    return GridResult(tfs, viol, feasible, cons, tf_min, tf_conn, index)


# --------------------------------------------------------------------------- simulator


def simulate_tf_min(
    scenarios: Scenarios,
    result: SearchResult,
    config: PlannerConfig = PlannerConfig(),
    params: CraneParams = CraneParams(),
    *,
    sim: str = "mujoco",
    command: str = "servo-aware",
    chunk_size: int = 1024,
    progress: bool = False,
) -> dict:
    """Execute the minimum-time plans in the simulator (issue 5, item 5).

    Each maneuver with a finite tf_min is re-planned at tf_min (`plan_batch`, the same
    `config`; this reproduces the searched plan) and executed with its quintic of the same tf
    on the MuJoCo forwarder's servos at 60 Hz (`jaxdp.forwarder.evaluate.simulate_batch`: C
    MuJoCo on the CPU, ``sim="mjx"`` on a GPU). `command`: "servo-aware" (default: the 60 Hz
    samples corrected for the servos' lag: on A, B, C at tf_min 0.007-0.023 deg against
    0.29-0.60 deg with the plain samples, see the README), "plain" or "ilc". Needs the `sim`
    extra (mujoco, mujoco-mjx).

    Returns:
      dict of NumPy arrays, leading axis B (NaN / False where tf_min is not finite):
      model_residual_sway (B, 2) [rad], the re-planned plan's residual sway in the planner's
      nonlinear model; sim_residual_sway and sim_quintic_residual_sway (B, 2) [rad], max
      |th5|, |th6| over [tf_min, tf_min + 6 s] in the simulator; sim_ratio (B, 2);
      sim_diverged (B,) bool; simulated (B,) bool, the cases executed.
    """
    from .batch import plan_batch
    from .forwarder.evaluate import simulate_batch

    tf_min = np.asarray(result.tf_min, np.float64).reshape(-1)
    if tf_min.size != scenarios.size:
        raise ValueError(f"result holds {tf_min.size} maneuvers, scenarios {scenarios.size}")
    b = tf_min.size
    out = {k: np.full((b, 2), np.nan) for k in ("model_residual_sway", "sim_residual_sway",
                                                "sim_quintic_residual_sway", "sim_ratio")}
    out["sim_diverged"] = np.zeros(b, bool)
    done = np.isfinite(tf_min)
    out["simulated"] = done.copy()
    if not done.any():
        return out
    idx = np.flatnonzero(done)
    sub = scenarios.take(idx)
    m = sub.maneuver
    sub = Scenarios(m._replace(tf=jnp.asarray(tf_min[idx], jnp.asarray(m.tf).dtype)),
                    sub.payload_mass)
    plans = plan_batch(sub, config, params, chunk_size=min(chunk_size, idx.size),
                       keep_plans=True, progress=progress)
    out["model_residual_sway"][idx] = plans.residual_sway
    run = simulate_batch(sub, plans.us, params, sim=sim, command=command, progress=progress)
    for k, v in run.items():
        out[k][idx] = v
    return out


# --------------------------------------------------------------------------- figures


def tip_distance(maneuver: Maneuver, params: CraneParams = CraneParams()) -> np.ndarray:
    """Straight-line distance of the boom tip from start to goal (eqs. 1-3) [m], shape (B,)."""
    from .crane.kinematics import boom_tip_position

    q0 = jnp.atleast_2d(jnp.asarray(maneuver.q0))
    qf = jnp.atleast_2d(jnp.asarray(maneuver.qf))
    tip = jax.vmap(lambda q: boom_tip_position(q, params))
    return np.linalg.norm(np.asarray(tip(qf)) - np.asarray(tip(q0)), axis=-1)


def plot_progress(result: SearchResult, path=None, labels=None, max_lines: int = 200):
    """Search progress per maneuver: tf at each iteration (dots: gradient steps, crosses:
    polish probes; dotted: tf_min) and |tf / tf_min - 1| (log scale). Returns the `Figure`."""
    from matplotlib.figure import Figure

    from .plotting import save_figure

    hist = np.atleast_2d(np.asarray(result.tf_history, float))
    phase = np.atleast_2d(np.asarray(result.phase_history))
    tf_min = np.atleast_1d(np.asarray(result.tf_min, float))
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax, ax2 = fig.subplots(1, 2)
    n = min(hist.shape[0], max_lines)
    few = n <= 12
    alpha = 1.0 if few else max(0.15, 3.0 / np.sqrt(n))
    for i in range(n):
        used = phase[i] >= 0
        x, y, ph = np.nonzero(used)[0], hist[i][used], phase[i][used]
        label = labels[i] if labels is not None and few else None
        (line,) = ax.plot(x, y, "-", alpha=alpha, lw=1, label=label)
        c = line.get_color()
        if few:
            ax.plot(x[ph == 0], y[ph == 0], ".", color=c, ms=6)
            ax.plot(x[ph == 1], y[ph == 1], "x", color=c, ms=6)
        if np.isfinite(tf_min[i]):
            ax.axhline(tf_min[i], color=c, ls=":", lw=0.8, alpha=alpha)
            ax2.semilogy(x, np.abs(y / tf_min[i] - 1.0) + 1e-6, "-", color=c, alpha=alpha, lw=1)
    for a in (ax, ax2):
        a.set_xlabel("iteration (gradient steps, then polish probes)")
        a.grid(alpha=0.3)
    ax.set_ylabel("tf [s]")
    ax.set_title("tf during the search (. gradient, x polish, dotted: tf_min)")
    ax2.set_ylabel("|tf / tf_min - 1|  (+1e-6)")
    ax2.axhline(1e-2, color="k", lw=0.6, ls=":")
    ax2.set_title("relative distance to the final tf_min")
    if labels is not None and few:
        ax.legend(fontsize=8)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_tf_min(result: SearchResult, distance, path=None, labels=None):
    """Minimum tf against the boom tip's start-to-goal distance, by status, with the quintic
    warm start. Returns the matplotlib `Figure`."""
    from matplotlib.figure import Figure

    from .plotting import save_figure

    tf_min = np.atleast_1d(np.asarray(result.tf_min, float))
    warm = np.atleast_1d(np.asarray(result.bounds.quintic, float))
    status = np.atleast_1d(np.asarray(result.status))
    d = np.atleast_1d(np.asarray(distance, float))
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.subplots()
    ax.plot(d, warm, "x", color="0.6", ms=5, label="quintic at the limits (warm start)")
    for code, name in STATUS.items():
        sel = (status == code) & np.isfinite(tf_min)
        if sel.any():
            ax.plot(d[sel], tf_min[sel], "o", ms=5, alpha=0.8, label=f"tf_min ({name})")
    if labels is not None:
        for i, lab in enumerate(labels):
            if np.isfinite(tf_min[i]):
                ax.annotate(str(lab), (d[i], tf_min[i]), textcoords="offset points",
                            xytext=(4, 4), fontsize=8)
    ax.set_xlabel("boom-tip distance, start to goal [m]")
    ax.set_ylabel("tf [s]")
    ax.set_title("minimum feasible tf against maneuver distance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if path is not None:
        save_figure(fig, path)
    return fig
