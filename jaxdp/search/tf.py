"""The shortest safe maneuver: gradient-based search for the minimum tf.

For a maneuver (q0, qf, initial sway) and a planner (`PlannerConfig`, N fixed, h = tf / N),
find the smallest maneuver time tf whose DP plan is **ok** (`jaxdp.limits`; in this module
a tf is called feasible when its plan is ok): joint rates and accelerations within
`CraneParams.velocity_limit` / `acceleration_limit`, the joints within their ranges over
[0, tf], residual sway at most `SafetyBounds.residual_sway_deg` (default 0.5 deg) on the
nonlinear model, optionally the sway during the maneuver at most `max_sway_deg`, and the goal
reached:

    minimize tf  subject to  g_i(tf) = value_i(plan(tf)) / bound_i - 1 <= 0,  i = 1..13,
                             and every joint within its range (`LimitReport.joint_range`).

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
   (or after `iterations` steps, or `patience` steps without progress: no new feasible tf
   below the best and no smaller true violation, as at an infeasible local minimum of a
   constraint that is not monotone in tf). In 1-D this is Newton's method on the binding
   constraint: a few steps from the warm start.
3. *Polish* with the true metrics (`LimitReport.ok`, the joint ranges included: they have no
   smooth surrogate, so the gradient phase does not see them): every iteration's plan
   (gradient steps included) updates a bracket, the smallest feasible tf (hi) and the largest
   infeasible tf below it (lo); probes continue by Newton on the binding constraint (the
   one largest at lo, the same at both ends; its smooth surrogate's slope, or the joint
   rates' scaling g + 1 ~ 1 / tf where it is a joint range or the slope has the wrong sign)
   aimed rtol / 3 past the root, a one-sided step at least twice the last, the secant or
   bisection inside a bracket, until hi / lo - 1 <= `rtol`
   (0.1 %). The answer tf_min = hi is always verified feasible.

**True metrics**: the plan re-simulated on the nonlinear model with RK4 steps of at most
`check_dt` (1 ms by default) over [0, tf] and the 6 s residual window (`jaxdp.metrics`); where
check_dt >= tf / N for the whole interval, the planner's own rollout is judged and only the
window is simulated (`check_dt=0.02`: a fraction of the cost, the same residual sway to about
5e-4 deg), as in `jaxdp.fleet.plan_batch` (`jaxdp.metrics.judge`). The search and the grid
(`jaxdp.search.grid`) judge alike.

Status per maneuver (`STATUS`): 0 converged (tf_min feasible, an infeasible tf within rtol
below it, or tf_min at the lower bound); 1 infeasible (infeasible even at the interval's
upper end); 2 iteration limit (out of probes: tf_min, if finite, is feasible but not proven
minimal); 3 not finite (no finite plan at the probes).

**Brute force**: `jaxdp.search.grid` plans and judges every case at every point of a grid, to
verify the search.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real

from .. import batching, validation
from ..fleet.scenarios import Scenarios, validate_scenarios
from ..limits import (
    CONSTRAINT_NAMES,
    JOINT_RANGE_NAMES,
    LimitReport,
    SafetyBounds,
    limit_report,
    limits_array,
    smooth_constraints,
    validate_limits,
)
from ..metrics import Check, judge
from ..model.maneuvers import Maneuver
from ..model.params import CraneParams
from ..planning.planner import Plan, PlannerConfig, _is_concrete, plan
from ..planning.robust import FORMS, ParameterSamples, RobustPlan, robust_config, validate_samples
from ..planning.robust import _plan_robust_jit as plan_robust_traced

__all__ = [
    "STATUS",
    "OPTIMIZERS",
    "TFSearchSettings",
    "TimeBounds",
    "SearchResult",
    "time_bounds",
    "tf_constraints",
    "smooth_tf_constraints",
    "constraint_slopes",
    "penalty",
    "search_tf",
    "search_tf_batch",
    "search_check",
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
      patience: it also stops after this many steps without progress (no new smallest
        feasible tf and no smaller true violation): stuck at an infeasible local minimum of
        the surrogates, which a constraint non-monotone in tf (a robust plan's) can have,
        the probes go to the polish instead (>= 1).
      polish_steps: true-metric probes of the polish, >= 1, and the gradient steps left
        unused (a case takes at most iterations + polish_steps probes in all).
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
    patience: int = 3
    polish_steps: int = 10
    polish_step: float = 0.01
    rtol: float = 1e-3
    upper_factor: float = 2.5
    tf_range: tuple = (0.5, 20.0)
    hold_steps: int = 300

    def to_json(self) -> dict:
        """A JSON-able dict of the settings, the unit of each timed field in its key."""
        d = self._asdict()
        d["bounds"] = SafetyBounds(*self.bounds)._asdict()
        d["tf_range_s"] = [float(v) for v in d.pop("tf_range")]
        return d

    def validate(self) -> TFSearchSettings:
        """Raise `SettingError` naming the field; return self."""
        v = validation
        SafetyBounds(*self.bounds).validate()
        v.integer("iterations", self.iterations, 0)
        v.integer("polish_steps", self.polish_steps, 1)
        v.integer("patience", self.patience, 1)
        v.integer("hold_steps", self.hold_steps, 1)
        v.choice("optimizer", self.optimizer, OPTIMIZERS)
        for name in ("learning_rate", "final_learning_rate", "rho", "max_step", "temperature",
                     "xtol", "polish_step", "rtol"):
            v.number(name, getattr(self, name), above=0)
        v.number("upper_factor", self.upper_factor, above=1)
        lo, hi = v.interval("tf_range", self.tf_range, positive=True, unit="s")
        if not lo < hi:
            raise v.SettingError("tf_range", f"tf_range must have low < high, got "
                                 f"{v.shown(self.tf_range)}")
        return self


class TimeBounds(NamedTuple):
    """Time bounds of one maneuver [s] (shape () each, or (B,) for a batch).

    Attributes:
      bang_bang: no rest-to-rest motion within the limits is shorter (per joint bang-bang).
      quintic: the quintic's minimum time at the limits (warm start).
      lower, upper: the search interval (bang_bang and upper_factor * quintic, clipped).
    """

    bang_bang: Float[ArrayLike, "*batch"]
    quintic: Float[ArrayLike, "*batch"]
    lower: Float[ArrayLike, "*batch"]
    upper: Float[ArrayLike, "*batch"]


class SearchResult(NamedTuple):
    """Per-maneuver results of the search (leading axis B in `search_tf_batch`, NumPy there).

    Attributes:
      tf_min: the shortest verified-feasible tf [s] (NaN if none found), shape ().
      status: `STATUS` code, shape () int.
      tf_below: the largest tf found infeasible below tf_min (0 if none), shape ().
      report: `LimitReport` of the plan at tf_min (residual sway, peaks, constraints, joint
        ranges).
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

    tf_min: Float[ArrayLike, "*batch"]
    status: Int[ArrayLike, "*batch"]
    tf_below: Float[ArrayLike, "*batch"]
    report: LimitReport
    bounds: TimeBounds
    tf_history: Float[ArrayLike, "*batch K"]
    phase_history: Int[ArrayLike, "*batch K"]
    violation_history: Float[ArrayLike, "*batch K"]
    smooth_history: Float[ArrayLike, "*batch K"]
    gradient_steps: Int[ArrayLike, "*batch"]
    probes: Int[ArrayLike, "*batch"]


# --------------------------------------------------------------------------- bounds


def time_bounds(
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    settings: TFSearchSettings | None = None,
) -> TimeBounds:
    """The bang-bang lower bound, the quintic warm start and the search interval.

    Args:
      maneuver: one maneuver (q0, qf shape (4,)) or a batch (B, 4) (tf is ignored).
      params: the crane (limits).
      settings: `TFSearchSettings` (interval); default `TFSearchSettings()`.

    Returns:
      `TimeBounds`, each of shape () (or (B,)).

    Examples:
      >>> import jaxdp
      >>> from jaxdp.search import time_bounds
      >>> b = time_bounds(jaxdp.maneuver("B"))  # the slew, 45 deg within 30 deg/s^2, binds
      >>> round(float(b.quintic), 3), round(float(b.bang_bang), 3)
      (2.943, 2.5)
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


# --------------------------------------------------------------------------- constraints


def tf_constraints(
    tf: Real[ArrayLike, ""],
    maneuver: Maneuver,
    params: CraneParams | ParameterSamples,
    config: PlannerConfig,
    bounds: SafetyBounds = SafetyBounds(),
    check: Check = Check(substeps=10),
    form: str = "samples",
) -> tuple[LimitReport, Plan | RobustPlan]:
    """Plan at tf and judge it with the true metrics: (`LimitReport`, `Plan`).

    Args:
      tf: maneuver time [s], scalar (traced: no recompilation per tf).
      maneuver: the maneuver (its own tf is replaced).
      params: the crane, or `ParameterSamples` for the robust plan (`plan_robust`) judged on
        every sample (`RobustPlan` and the worst sample's values).
      config: planner settings (static); bounds: sway and goal bounds (static).
      check: the true metrics' integration (static; `search_check` or `Check.with_step`).
        With `check.substeps` equal to `config.substeps` the plan's own rollout is judged and
        only the window simulated (`jaxdp.metrics.judge`).
      form: the robust plan's form (static; `jaxdp.planning.robust.FORMS`).
    """
    m = maneuver._replace(tf=jnp.asarray(tf, maneuver.q0.dtype))
    p, us, xss, rows, finite = _plans(m, params, config, form)
    return _report(us, xss, finite, m, rows, config, bounds, check), p


def _plans(m, params, config, form):
    """The plan at m.tf for one crane, or robust for `ParameterSamples`: (plan, us, the rollout
    of each sample (S, N + 1, 12), the samples' parameters (leaves with a leading axis S),
    finite). One crane is S = 1."""
    if isinstance(params, ParameterSamples):
        r = plan_robust_traced(m, params, config, form)
        return r, r.us, r.xs, params.params, r.finite
    p = plan(m, params, config)
    rows = jax.tree.map(lambda v: jnp.asarray(v)[None], params)
    return p, p.us, p.xs[None], rows, p.finite


def _worst(reports: LimitReport) -> LimitReport:
    """One report for S samples (leading axis): each value's maximum, each flag's all."""
    return jax.tree.map(lambda v: jnp.all(v, axis=0) if v.dtype == jnp.bool_ else
                        jnp.max(v, axis=0), reports)


def _report(us, xss, plan_finite, m, rows, config, bounds, check):
    """True-metric `LimitReport` of a plan on each of S samples (`_plans`), the worst sample's
    (not finite: infeasible, violation inf)."""

    def one(xs, params):
        metrics, trajectory = judge(xs, us, m, params, check, config.substeps, config.unroll)
        report = limit_report(metrics, trajectory, config.steps, params, bounds, us=us)
        finite = report.finite & plan_finite
        return report._replace(finite=finite, feasible=report.feasible & finite,
                               ok=report.ok & finite,
                               violation=jnp.where(finite, report.violation, jnp.inf))

    if xss.shape[0] == 1:
        return one(xss[0], jax.tree.map(lambda v: v[0], rows))
    return _worst(jax.vmap(one)(xss, rows))


def _smooth(us, xss, m, rows, bounds, settings):
    """The smooth constraints of a plan on each of S samples, the largest of each, (13,)."""
    one = lambda xs, params: smooth_constraints(xs, us, m, params, bounds, settings.temperature,
                                                settings.hold_steps)
    if xss.shape[0] == 1:
        return one(xss[0], jax.tree.map(lambda v: v[0], rows))
    return jnp.max(jax.vmap(one)(xss, rows), axis=0)


def _crane(params: CraneParams | ParameterSamples) -> CraneParams:
    """The crane whose limits and joint ranges apply: params, or the first sample's (every
    sample shares them)."""
    if isinstance(params, ParameterSamples):
        return jax.tree.map(lambda v: v[0], params.params)
    return params


def smooth_tf_constraints(
    tf: Real[ArrayLike, ""],
    maneuver: Maneuver,
    params: CraneParams | ParameterSamples,
    config: PlannerConfig,
    settings: TFSearchSettings = TFSearchSettings(),
    form: str = "samples",
) -> tuple[Float[Array, " 13"], Bool[Array, ""]]:
    """The smooth surrogate constraints at tf, shape (13,) (`CONSTRAINT_NAMES`), and the
    plan's `finite` flag; differentiable in tf (`jax.grad`), jittable, vmappable.

    Args:
      tf: maneuver time [s], scalar (traced).
      maneuver, params: the maneuver (its tf replaced) and the crane, or `ParameterSamples`
        (the robust plan; each constraint the largest over the samples).
      config: planner settings (static); settings: search settings (static).
      form: the robust plan's form (static).

    Returns:
      (g, finite): g_i = soft value_i / bound_i - 1, shape (13,); finite shape () bool.
    """
    m = maneuver._replace(tf=jnp.asarray(tf, maneuver.q0.dtype))
    _, us, xss, rows, finite = _plans(m, params, config, form)
    g = _smooth(us, xss, m, rows, settings.bounds, settings)
    return g, finite & jnp.all(jnp.isfinite(g))


# --------------------------------------------------------------------------- search


def constraint_slopes(
    s: Float[ArrayLike, ""],
    maneuver: Maneuver,
    params: CraneParams | ParameterSamples,
    config: PlannerConfig,
    settings: TFSearchSettings,
    form: str = "samples",
) -> tuple[Float[Array, " 13"], Float[Array, " 13"]]:
    """Smooth constraints at tf = exp(s) and their derivatives d g / d log tf, by forward-mode
    autodiff (one `jax.jvp` through the planner: a scalar input, so forward mode gives all 13
    derivatives at about twice the cost of a plan, with no reverse-mode tape).

    Returns:
      (g, dg), shape (13,) each.
    """
    f = lambda s_: smooth_tf_constraints(jnp.exp(s_), maneuver, params, config, settings,
                                         form)[0]
    return jax.jvp(f, (s,), (jnp.ones_like(s),))


def penalty(
    s: Float[ArrayLike, ""], g: Float[ArrayLike, " n"], rho: Float[ArrayLike, ""]
) -> Float[Array, ""]:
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


def _probe(s, m, params, config, settings, check, slopes: bool, form: str = "samples"):
    """Plan at tf = exp(s): smooth constraints g, their slopes dg / dlog tf (forward mode,
    NaN if not `slopes`) and the plan's true-metric `LimitReport` (`_report`)."""
    bounds = settings.bounds

    def smooth(s_):
        mm = m._replace(tf=jnp.exp(s_))
        _, us, xss, rows, _ = _plans(mm, params, config, form)
        return _smooth(us, xss, mm, rows, bounds, settings), (us, xss, rows)

    if slopes:
        (g, (us, xss, rows)), (dg, _) = jax.jvp(smooth, (s,), (jnp.ones_like(s),))
    else:
        g, (us, xss, rows) = smooth(s)
        dg = jnp.full_like(g, jnp.nan)
    finite = jnp.all(jnp.isfinite(us)) & jnp.all(jnp.isfinite(g))
    report = _report(us, xss, finite, m._replace(tf=jnp.exp(s)), rows, config, bounds, check)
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
    v_lo: jnp.ndarray  # the true constraints at lo and hi: constraints, joint ranges (17,)
    hi: jnp.ndarray
    v_hi: jnp.ndarray
    rep_hi: LimitReport
    step: jnp.ndarray  # polish step without a slope (log), doubling
    last: jnp.ndarray  # the last one-sided polish step (log; 0 once bracketed)
    best_v: jnp.ndarray  # the smallest true violation so far
    stall: jnp.ndarray  # gradient steps since the last progress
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
    """The next probe (log tf) from the true bracket (see `search_tf`); returns (r, step,
    last)."""
    offset = math.log1p(settings.rtol) / 3.0
    have_hi, have_lo = jnp.isfinite(st.hi), st.lo > 0
    a = jnp.log(jnp.maximum(st.lo, 1e-30))
    b = jnp.log(jnp.where(have_hi, st.hi, 1.0))
    # the binding constraint: the infeasible end's largest (else the feasible end's), the same
    # one at both ends, so that a constraint resting at 0 (a joint at its range's end) does
    # not hide the feasible end's margin
    i = jnp.argmax(jnp.where(have_lo, st.v_lo, st.v_hi))
    v_a, v_b, slope = st.v_lo[i], st.v_hi[i], slope[i]
    slope_ok = jnp.isfinite(slope) & (slope < 0)
    # Newton on its value v from the end just probed (v / slope, the slope of its smooth
    # surrogate), aimed rtol / 3 past the root so that the next probe lands on the other side
    # of it. Without a usable slope (a joint range, or a surrogate growing with tf) the slope
    # is taken as -1, the joint rates' scaling (g + 1 ~ 1 / tf; an acceleration's, 1 / tf^2,
    # would give a step half as long): a nearly feasible probe then moves a little, not by
    # the doubling step
    end, v_end = jnp.where(feasible, b, a), jnp.where(feasible, v_b, v_a)
    dx = -v_end / jnp.where(slope_ok, slope, -1.0)
    newton_ok = jnp.isfinite(dx)
    aim = jnp.where(feasible, -offset, offset)
    r_newton = end + jnp.where(newton_ok, dx, 0.0) + aim
    # bracketed: Newton if it stays inside, else the secant, every third probe bisection
    v_a = jnp.where(jnp.isfinite(v_a), v_a, 1.0)
    frac = jnp.clip(v_a / jnp.maximum(v_a - v_b, 1e-30), 0.0, 1.0)
    r_secant = a + (b - a) * frac + aim
    guard = jnp.minimum(0.25 * (b - a), offset)
    inside = slope_ok & newton_ok & (r_newton > a + guard) & (r_newton < b - guard)
    r_in = jnp.where(inside, r_newton, r_secant)
    r_in = jnp.where(st.n_polish % 3 == 2, 0.5 * (a + b), r_in)
    r_in = jnp.clip(r_in, a + guard, b - guard)
    # one side only: Newton (at most 4 steps away) or a doubling step, and at least twice
    # the last one-sided step, so that a Newton step falling short again and again (a
    # constraint flatter in tf than its slope says) still reaches the other side in a few
    # probes
    least = jnp.maximum(offset, 2.0 * st.last)
    down = b + jnp.clip(jnp.where(newton_ok, r_newton - b, -st.step), -4.0 * st.step, -least)
    up_from = jnp.log(jnp.maximum(st.lo, t))
    up = up_from + jnp.clip(jnp.where(newton_ok, r_newton - up_from, st.step), least,
                            4.0 * st.step)
    both = have_hi & have_lo
    r = jnp.clip(jnp.where(both, r_in, jnp.where(have_hi, down, up)), log_lo, log_hi)
    step = jnp.where(both, st.step, 2.0 * st.step)
    last = jnp.where(both, 0.0, jnp.abs(r - jnp.where(have_hi, b, up_from)))
    return r, step, last


def _search(m, params, config, settings, check, form="samples"):
    tb = time_bounds(m, _crane(params), settings)
    log_lo, log_hi = jnp.log(tb.lower), jnp.log(tb.upper)
    s0 = jnp.clip(jnp.log(tb.quintic), log_lo, log_hi)
    dtype = s0.dtype
    K, P = settings.iterations, settings.polish_steps
    total = K + P
    slopes = K > 0
    opt = _optimizer(settings)
    log_rtol = math.log1p(settings.rtol)
    inf = jnp.asarray(jnp.inf, dtype)
    n_constraints = len(CONSTRAINT_NAMES) + len(JOINT_RANGE_NAMES)
    inf_c = jnp.full((n_constraints,), jnp.inf, dtype)
    shapes = jax.eval_shape(lambda s_: _probe(s_, m, params, config, settings, check,
                                              False, form)[2], s0)
    empty = jax.tree.map(
        lambda v: jnp.full(v.shape, jnp.nan if v.dtype.kind == "f" else False, v.dtype), shapes
    )
    false = jnp.array(False)
    nan_hist = jnp.full((total,), jnp.nan, dtype)
    init = _State(
        k=jnp.array(0), s=s0, phase=jnp.array(0 if slopes else 1), n_grad=jnp.array(0),
        n_polish=jnp.array(0), opt_state=opt.init(s0), left=-inf, right=inf,
        lo=jnp.zeros((), dtype), v_lo=inf_c, hi=inf, v_hi=inf_c, rep_hi=empty,
        step=jnp.asarray(math.log1p(settings.polish_step), dtype), last=jnp.zeros((), dtype),
        best_v=inf, stall=jnp.array(0),
        done=false, closed=false,
        top=false, nonfinite=false, hist_t=nan_hist, hist_phase=jnp.full((total,), -1),
        hist_v=nan_hist, hist_g=nan_hist,
    )  # fmt: skip

    def body(st: _State) -> _State:
        g, dg, rep = _probe(st.s, m, params, config, settings, check, slopes, form)
        t, v, feas = jnp.exp(st.s), rep.violation, rep.ok
        c = jnp.where(rep.finite, jnp.concatenate([rep.constraints, rep.joint_range]), inf)
        # the true bracket: every probe counts, gradient steps included
        better = feas & (t < st.hi)
        hi, v_hi = jnp.where(better, t, st.hi), jnp.where(better, c, st.v_hi)
        rep_hi = jax.tree.map(lambda x, y: jnp.where(better, x, y), rep, st.rep_hi)
        new_lo = ~feas & (t > st.lo) & (t < hi)
        lo, v_lo = jnp.where(new_lo, t, st.lo), jnp.where(new_lo, c, st.v_lo)
        reset = lo >= hi
        lo, v_lo = jnp.where(reset, 0.0, lo), jnp.where(reset, inf_c, v_lo)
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
            margin = jnp.where(jnp.isfinite(st.best_v), 1e-3 * jnp.abs(st.best_v), 0.0)
            progress = better | (v < st.best_v - margin)
            stall = jnp.where(progress, 0, st.stall + 1)
            grad_next = in_grad & ~conv & (n_grad < K) & (stall < settings.patience)
        else:
            s_g, opt_state, left, right = st.s, st.opt_state, st.left, st.right
            n_grad, grad_next, stall = st.n_grad, false, st.stall
        # the true constraints' slopes at this probe; a joint range has no smooth surrogate
        # (NaN: the polish assumes the joint rates' scaling for it)
        slope = jnp.concatenate([dg, jnp.full((len(JOINT_RANGE_NAMES),), jnp.nan, dg.dtype)])
        s_p, step, last = _polish_step(st, t, feas, slope, settings, log_lo, log_hi)
        n_polish = st.n_polish + ~in_grad
        phase = jnp.where(grad_next, 0, 1)
        # (the probe budget, iterations + polish_steps in all, is the loop's own bound)
        done = closed | (top & ~have_hi)
        return st._replace(
            k=st.k + 1, s=jnp.where(grad_next, s_g, s_p), phase=phase, n_grad=n_grad,
            n_polish=n_polish, opt_state=opt_state, left=left, right=right,
            step=jnp.where(grad_next, st.step, step), last=jnp.where(grad_next, st.last, last),
            best_v=jnp.minimum(st.best_v, v), stall=stall,
            done=done,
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


def search_check(config: PlannerConfig, tf_max: float, check_dt: float = 1e-3) -> Check:
    """The search's true-metric check: RK4 steps of at most `check_dt` for every tf up to
    `tf_max` (the interval's upper end)."""
    return Check.with_step(check_dt, tf_max, config.steps)


def _search_config(config: PlannerConfig, params) -> PlannerConfig:
    """`config` validated with a robust plan's defaults for `ParameterSamples`, a plain
    plan's otherwise."""
    if isinstance(params, ParameterSamples):
        return robust_config(config)
    return PlannerConfig(*config).validate()


def _validate_robust(params, form):
    validation.choice("form", form, FORMS)
    if isinstance(params, ParameterSamples) and _is_concrete(params):
        validate_samples(params)


def search_tf(
    maneuver: Maneuver,
    params: CraneParams | ParameterSamples = CraneParams(),
    config: PlannerConfig = PlannerConfig(),
    settings: TFSearchSettings = TFSearchSettings(),
    check_dt: float = 1e-3,
    form: str = "samples",
) -> SearchResult:
    """Minimum feasible tf of one maneuver (pure; jit and vmap it, or use `search_tf_batch`).

    Args:
      maneuver: the maneuver (its tf is ignored).
      params: the crane (dynamics and actuator limits; may be traced or batched), or
        `ParameterSamples` (`jaxdp.parameter_range`): the shortest robust maneuver, its plan
        `plan_robust`'s and feasible on every sample.
      config: planner settings (static); N is fixed, h = tf / N.
      settings: search settings (static).
      check_dt: the true-metric check's step bound [s] up to `settings.tf_range[1]`
        (`search_check`; 1 ms by default, as `plan_batch`).
      form: the robust plan's form, "samples" or "sensitivity" (static; with
        `ParameterSamples` only).

    Returns:
      `SearchResult` (see the module docstring for the stages and status codes); with
      samples, its report holds the worst sample's values.
    """
    config = _search_config(config, params)
    _validate_robust(params, form)
    check = search_check(config, float(settings.tf_range[1]), check_dt)
    return _search(maneuver, params, config, settings, check, form)


@functools.partial(jax.jit, static_argnames=("config", "settings", "check", "form"))
def _search_chunk(m, mass, params, config, settings, check, form="samples"):
    if isinstance(params, ParameterSamples):  # the samples' payloads, not the cases'
        return jax.vmap(lambda mi: _search(mi, params, config, settings, check, form))(m)
    one = lambda mi, wi: _search(mi, params._replace(m=wi), config, settings, check)
    return jax.vmap(one)(m, mass)


def search_tf_batch(
    scenarios: Scenarios,
    config: PlannerConfig = PlannerConfig(),
    settings: TFSearchSettings = TFSearchSettings(),
    params: CraneParams | ParameterSamples = CraneParams(),
    *,
    chunk_size: int = 256,
    progress: bool = True,
    check_dt: float = 1e-3,
    devices=None,
    form: str = "samples",
) -> SearchResult:
    """Minimum feasible tf of every case (its own tf each, vmapped, in chunks on the batching
    engine, `jaxdp.batching.map_chunks`).

    Args:
      scenarios: the batch (`jaxdp.fleet.Scenarios`); each case's tf is ignored, its payload
        mass replaces params.m.
      config: planner settings (static); settings: search settings (static).
      params: the crane (limits; m replaced per case), or `ParameterSamples` for the
        shortest robust maneuvers (as `search_tf`; the scenarios' payload masses are then not
        used).
      chunk_size: cases per compiled call (the last chunk is padded, the padding dropped).
        On a GPU the search's cost is its sequential depth (one plan and check per probe,
        up to iterations + polish_steps probes per chunk), so one chunk for the whole batch
        is fastest there; on the CPU the size matters little.
      progress: a tqdm progress bar over chunks on stderr.
      check_dt: the true-metric check's step bound [s] (`search_check`, as
        `plan_batch(check_dt=...)`): 1 ms by default; where check_dt >= tf / N for every tf
        of the interval, the planner's own rollout is judged and only the 6 s window is
        simulated, in steps of check_dt (0.02: the 1 ms check's residual sway to about 5e-4
        deg, `experiments/check_dt_accuracy.py`).
      devices: devices to spread each chunk over along its batch axis (default all local
        devices, as `plan_batch`; the chunk is rounded up to a multiple of their count).
      form: the robust plan's form (with `ParameterSamples` only).

    Returns:
      `SearchResult` of NumPy arrays with a leading axis B.
    """
    config = _search_config(config, params)
    settings = TFSearchSettings(*settings).validate()
    _validate_robust(params, form)
    crane = _crane(params)
    validate_scenarios(scenarios, crane, with_tf=False)
    validate_limits(crane)
    tb = time_bounds(scenarios.maneuver, crane, settings)
    check = search_check(config, float(np.max(np.asarray(tb.upper))), check_dt)
    fn = lambda sc: _search_chunk(sc.maneuver, sc.payload_mass, params, config, settings, check,
                                  form)
    return batching.map_chunks(fn, scenarios, chunk_size=chunk_size, devices=devices,
                               progress=progress, desc="tf search")
