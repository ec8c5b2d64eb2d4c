"""Robust planning: one plan for a range of crane parameters (the payload mass first).

A grapple of logs weighs anything from 250 to 1500 kg; a plan made for one mass leaves a
large part of the quintic's residual sway at another. `plan_robust` makes one input sequence
for a set of parameter samples theta_s with weights omega_s (`ParameterSamples`, from
`parameter_range`), minimising

    sum_k (w / 2) |u_k - r_k|^2 + (p / 2) sum_s omega_s |x_N(theta_s) - x_f|^2      (eq. 27)

in one of two forms (`FORMS`):

* ``"samples"`` (multi-model): S copies of the crane, one per sample, driven by the same
  inputs, their terminal errors penalized together (`jaxdp.planning.models.ensemble`). Each
  LQ pass solves the stacked system (12 S states, block-diagonal A_k) by the configured
  solver; the iterated method's line search judges the trial steps on every copy.
* ``"sensitivity"``: the crane at the samples' weighted mean theta_bar and the derivatives
  dx / dtheta_j of its state with respect to each varying parameter, penalized at the end
  with the parameter's weighted standard deviation sigma_j
  (`jaxdp.planning.models.sensitivity`): the first-order expansion of the same cost about
  theta_bar, as ZVD's derivative condition is for a shaper's frequency. One copy of the crane
  and J of its tangents instead of S copies.

With the weights summing to 1, a single sample (or samples that coincide) gives the single-model
plan of `jaxdp.plan`. Placement (`PLACEMENTS`) matters for the payloads between the samples:
``"gauss"`` puts Gauss-Legendre nodes and weights on each range, so that the penalty is a
quadrature of the mean terminal cost over a uniformly distributed parameter (exact for a
cost polynomial in theta of degree 2 S - 1), ``"lobatto"`` Gauss-Lobatto's (the range's ends
included), ``"uniform"`` evenly spaced samples (ends included) of equal weights.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .. import validation
from ..integrate import simulate
from ..model.maneuvers import Maneuver, goal_state, initial_state, validate_maneuver
from ..model.params import CraneParams
from ..model.validity import physically_valid, validate_params
from . import models
from .planner import Plan, PlannerConfig, _is_concrete, _nominal_inputs, _optimize

__all__ = ["FORMS", "PLACEMENTS", "ROBUST_PASSES", "ParameterSamples", "RobustPlan",
           "parameter_range", "plan_robust", "robust_config", "balance"]

#: Forms of `plan_robust`.
FORMS = ("samples", "sensitivity")
#: Sample placements of `parameter_range`.
PLACEMENTS = ("gauss", "lobatto", "uniform")

#: The iterated method's passes for a robust plan when `PlannerConfig.passes` is None (a
#: plain plan's default is 8): over the closed-loop fleet's 60 random scenarios (tf 3-6 s, up
#: to 20 deg of initial sway, 5 Lobatto samples of 250-1500 kg) 8 passes met the convergence
#: test in 19, 16 in 46 and 32 in 58 (experiments/robust_fleet.py). A plan that converges
#: sooner stops there with the same result; a batch under vmap runs all of them.
ROBUST_PASSES = 32

_SCALAR_FIELDS = tuple(f for f, v in CraneParams._field_defaults.items()
                       if isinstance(v, float))


@functools.partial(jax.tree_util.register_dataclass, data_fields=["params", "weights"],
                   meta_fields=["varying"])
@dataclasses.dataclass(frozen=True)
class ParameterSamples:
    """Weighted samples of the crane's parameters (a pytree: `params` and `weights` are its
    leaves, `varying` static).

    Attributes:
      params: `CraneParams` whose every leaf has a leading axis S, one row per sample.
      weights: (S,) positive weights summing to 1.
      varying: names of the `CraneParams` fields that differ between the samples.
    """

    params: CraneParams
    weights: Float[ArrayLike, " S"]
    varying: tuple[str, ...] = ()

    @property
    def count(self) -> int:
        """S, the number of samples."""
        return int(self.weights.shape[0])

    def mean(self) -> CraneParams:
        """theta_bar: the weighted mean of every field."""
        w = self.weights
        return jax.tree.map(lambda v: jnp.tensordot(w, v, axes=1), self.params)

    def spread(self) -> dict[str, float]:
        """sigma_j: the weighted standard deviation of each varying field."""
        w = np.asarray(self.weights, float)
        out = {}
        for name in self.varying:
            v = np.asarray(getattr(self.params, name), float)
            out[name] = float(np.sqrt(np.sum(w * (v - np.sum(w * v)) ** 2)))
        return out


def _nodes(low: float, high: float, count: int, placement: str):
    """Nodes on [low, high] and weights summing to 1."""
    if count == 1:
        return np.array([0.5 * (low + high)]), np.ones(1)
    if placement == "gauss":
        x, w = np.polynomial.legendre.leggauss(count)
    elif placement == "lobatto":
        # Gauss-Lobatto-Legendre: the ends and the roots of P'_{n-1}, weights 2 / (n (n-1) P^2)
        inner = np.polynomial.legendre.Legendre.basis(count - 1).deriv().roots()
        x = np.concatenate([[-1.0], np.sort(inner.real), [1.0]])
        P = np.polynomial.legendre.Legendre.basis(count - 1)(x)
        w = 2.0 / (count * (count - 1) * P**2)
    else:
        x, w = np.linspace(-1.0, 1.0, count), np.ones(count)
    return low + 0.5 * (x + 1.0) * (high - low), w / w.sum()


def parameter_range(params: CraneParams = CraneParams(), count: int = 5,
                    placement: str = "gauss", **ranges) -> ParameterSamples:
    """Samples of `params` with the named fields spread over ranges.

    Args:
      params: the parameters the samples start from (every field not named keeps its value).
      count: samples per range (the tensor product for several ranges), at least 1.
      placement: "gauss", "lobatto" or "uniform" (`PLACEMENTS`, the module docstring).
      **ranges: field=(low, high), e.g. ``m=(250.0, 1500.0)`` for the payload mass [kg],
        ``l2=(0.6, 1.0)`` for the payload's distance below the second hinge [m]; low <= high.
        Any scalar `CraneParams` field.

    Returns:
      `ParameterSamples` (count ** len(ranges) samples).

    Examples:
      >>> import jaxdp
      >>> s = jaxdp.parameter_range(m=(250.0, 1500.0), count=3, placement="uniform")
      >>> [float(v) for v in s.params.m], [round(float(w), 3) for w in s.weights]
      ([250.0, 875.0, 1500.0], [0.333, 0.333, 0.333])
    """
    validation.integer("count", count, 1)
    validation.choice("placement", placement, PLACEMENTS)
    if placement == "lobatto" and count == 2:
        placement = "uniform"  # the two ends, equal weights: the same rule
    if not ranges:
        raise validation.SettingError("ranges", "name at least one parameter range, e.g. "
                                      "m=(250.0, 1500.0)")
    axes = []
    for name, bounds in ranges.items():
        if name not in _SCALAR_FIELDS:
            raise validation.SettingError(
                name, f"{name!r} is not a scalar CraneParams field (one of "
                f"{', '.join(_SCALAR_FIELDS)})")
        try:
            low, high = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise validation.SettingError(name, f"{name} must be a (low, high) pair, got "
                                          f"{bounds!r}") from None
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise validation.SettingError(name, f"{name} range must be finite with low <= high, "
                                          f"got ({low!r}, {high!r})")
        if name in ("m", "m0", "l0", "l2", "g") and not low > 0:
            raise validation.SettingError(name, f"{name} must be > 0 over its range, got "
                                          f"low = {low!r}")
        if name in ("b5", "b6") and not low >= 0:
            raise validation.SettingError(name, f"{name} must be >= 0 over its range, got "
                                          f"low = {low!r}")
        axes.append((name, *_nodes(low, high, count, placement)))
    grids = np.meshgrid(*[a[1] for a in axes], indexing="ij")
    weights = np.prod(np.meshgrid(*[a[2] for a in axes], indexing="ij"), axis=0).reshape(-1)
    values = {name: g.reshape(-1) for (name, _, _), g in zip(axes, grids)}
    S = weights.size
    stacked = jax.tree.map(lambda v: np.broadcast_to(np.asarray(v, float),
                                                     (S,) + np.shape(v)).copy(), params)
    stacked = stacked._replace(**values)
    varying = tuple(n for n in values if np.ptp(values[n]) > 0)
    return ParameterSamples(stacked, weights / weights.sum(), varying)


class RobustPlan(NamedTuple):
    """A plan for a set of parameter samples.

    Attributes:
      us: the planned held joint accelerations, (N, 4).
      xs: its nonlinear rollout for each sample, (S, N + 1, 12).
      nominal_us: the quintic's inputs, (N, 4); nominal_xs: their rollout per sample.
      h: step tf / N [s].
      cost: the robust cost after each pass (the form's: samples' or first-order), (passes,).
      terminal_error: |x_N - x_f| of each sample's nonlinear rollout of the final plan, (S,).
      iterations, converged, finite: as `Plan`'s.
      valid: the maneuver and every sample's crane are physical (`jaxdp.model.validity`).
    """

    us: Float[Array, "*batch N 4"]
    xs: Float[Array, "*batch S N+1 12"]
    nominal_us: Float[Array, "*batch N 4"]
    nominal_xs: Float[Array, "*batch S N+1 12"]
    h: Float[Array, "*batch"]
    cost: Float[Array, "*batch passes"]
    terminal_error: Float[Array, "*batch S"]
    iterations: Int[Array, "*batch"]
    converged: Bool[Array, "*batch"]
    finite: Bool[Array, "*batch"]
    valid: Bool[Array, "*batch"]


def _as_arrays(params: CraneParams, dtype) -> CraneParams:
    return jax.tree.map(lambda v: jnp.asarray(v, dtype), params)


def _plan_robust_impl(m: Maneuver, samples: ParameterSamples, config: PlannerConfig,
                      form: str) -> RobustPlan:
    h, x0, ubar = _nominal_inputs(m, config)
    x_goal = goal_state(m).astype(x0.dtype)
    params = _as_arrays(samples.params, x0.dtype)
    weights = jnp.asarray(samples.weights, x0.dtype)
    common = dict(substeps=config.substeps, unroll=config.unroll)
    if form == "samples":
        model = models.ensemble(x0, x_goal, h, params, weights, config.discretization,
                                **common)
    else:
        centre = jax.tree.map(lambda v: jnp.tensordot(weights, v, axes=1), params)
        names = samples.varying
        spreads = jnp.stack([jnp.sqrt(weights @ (getattr(params, n) - getattr(centre, n)) ** 2)
                             for n in names])
        zero = jax.tree.map(jnp.zeros_like, centre)
        directions = jax.tree.map(lambda *v: jnp.stack(v), *[
            zero._replace(**{n: jnp.ones_like(getattr(centre, n))}) for n in names])
        model = models.sensitivity(x0, x_goal, h, centre, directions, spreads, **common)
    opt = _optimize(model, ubar, h, config)
    per_sample = lambda us: jax.vmap(
        lambda p: simulate(x0, us, h, p, config.substeps, unroll=config.unroll))(params)
    xs, nominal_xs = per_sample(opt.us), per_sample(ubar)
    err = jnp.linalg.norm(xs[:, -1] - x_goal[None], axis=-1)
    finite = jnp.all(jnp.isfinite(opt.us)) & jnp.all(jnp.isfinite(xs))
    valid = jnp.all(jax.vmap(lambda p: physically_valid(m, p))(params))
    return RobustPlan(opt.us, xs, ubar, nominal_xs, h, opt.cost, err, opt.iterations,
                      opt.converged, finite, valid)


def robust_plan_on(m: Maneuver, samples: ParameterSamples, params: CraneParams,
                   config: PlannerConfig, form: str = "samples") -> Plan:
    """`plan_robust`'s plan as a `Plan` on one crane `params` (traceable): the plan's and the
    quintic's rollouts there (a payload the plan was not told, say), and terminal_error the
    samples' largest (one value per pass)."""
    r = _plan_robust_jit(m, samples, config, form)
    x0 = initial_state(m).astype(r.us.dtype)
    run = lambda us: simulate(x0, us, r.h, params, config.substeps, unroll=config.unroll)
    worst = jnp.full_like(r.cost, jnp.max(r.terminal_error))
    return Plan(r.us, run(r.us), r.nominal_us, run(r.nominal_us), r.h, r.cost, worst,
                r.iterations, r.converged, r.finite, r.valid & physically_valid(m, params))


def _plan_robust_full_precision(m, samples, config, form):
    with jax.default_matmul_precision("highest"):
        return _plan_robust_impl(m, samples, config, form)


_plan_robust_jit = jax.jit(_plan_robust_full_precision, static_argnames=("config", "form"))


def robust_config(config: PlannerConfig) -> PlannerConfig:
    """`config` validated with a robust plan's defaults: `ROBUST_PASSES` passes of the
    iterated method where `passes` is None."""
    config = PlannerConfig(*config)
    if config.passes is None and config.method == "iterated":
        config = config._replace(passes=ROBUST_PASSES)
    return config.validate()


def validate_samples(samples: ParameterSamples) -> ParameterSamples:
    """Raise `SettingError` naming the problem if concrete `samples` are malformed."""
    if not isinstance(samples, ParameterSamples):
        raise validation.SettingError(
            "samples", "samples must be ParameterSamples (jaxdp.parameter_range(m=(lo, hi)), "
            f"say), got {type(samples).__name__}")
    w = np.asarray(samples.weights, float)
    if w.ndim != 1 or w.size < 1:
        raise validation.SettingError("weights", f"weights must have shape (S,), got {w.shape}")
    if not np.all(np.isfinite(w) & (w > 0)):
        raise validation.SettingError("weights", "weights must be finite and > 0")
    if abs(w.sum() - 1.0) > 1e-9:
        raise validation.SettingError("weights", f"weights must sum to 1, got {w.sum():.12g}")
    for path, v in jax.tree_util.tree_leaves_with_path(samples.params):
        if np.shape(v)[:1] != (w.size,):
            name = jax.tree_util.keystr(path, simple=True, separator=".")
            raise validation.SettingError(
                name, f"params.{name} must have a leading axis of {w.size} samples, got shape "
                f"{np.shape(v)}")
    for name in ("joint_lower", "joint_upper", "velocity_limit", "acceleration_limit"):
        rows = np.asarray(getattr(samples.params, name), float)  # (4, S)
        if not np.all(rows == rows[:, :1]):
            raise validation.SettingError(
                name, f"params.{name} must be the same for every sample (the crane's joints "
                "and actuators are not uncertain), got different rows")
    validate_params(samples.params)  # every sample's masses, lengths and dampers physical
    return samples


def plan_robust(maneuver: Maneuver, samples: ParameterSamples,
                config: PlannerConfig = PlannerConfig(), form: str = "samples") -> RobustPlan:
    """Plan one anti-sway trajectory for every parameter sample (jitted; vmap it over
    maneuvers with the samples shared, ``in_axes=(0, None)``).

    Args:
      maneuver: start, goal, tf and initial sway.
      samples: weighted parameter samples (`parameter_range`).
      config: static planner settings (`PlannerConfig`): every method and solver; the
        iterated method's `passes` default here to `ROBUST_PASSES` (32).
      form: "samples" (multi-model) or "sensitivity" (`FORMS`, the module docstring).

    Returns:
      A `RobustPlan`. With concrete inputs, the maneuver (against every sample's joint
      ranges), the samples and the config are validated first (ValueError naming the
      parameter).

    Examples:
      >>> import jaxdp
      >>> samples = jaxdp.parameter_range(m=(250.0, 1500.0), count=3)
      >>> config = jaxdp.PlannerConfig(steps=30, method="lnt")
      >>> jaxdp.plan_robust(jaxdp.maneuver("B"), samples, config).xs.shape
      (3, 31, 12)
    """
    config = robust_config(config)
    validation.choice("form", form, FORMS)
    if _is_concrete(samples):
        validate_samples(samples)
    if form == "sensitivity":
        if not samples.varying:
            raise validation.SettingError("form", "form 'sensitivity' needs samples whose "
                                          "parameters vary (parameter_range with low < high)")
        if config.discretization != "rk4":
            raise validation.SettingError(
                "discretization", "form 'sensitivity' propagates the RK4 step's own "
                f"sensitivities: it needs discretization 'rk4', got {config.discretization!r}")
    if _is_concrete(maneuver) and _is_concrete(samples):
        validate_maneuver(maneuver, jax.tree.map(lambda v: np.asarray(v)[0], samples.params))
    return _plan_robust_jit(maneuver, samples, config, form)


def balance(samples: ParameterSamples, ratios: Float[ArrayLike, " S"],
            power: float = 1.0) -> ParameterSamples:
    """The samples reweighted toward those a plan serves worst: omega_s <- omega_s
    (r_s / mean r)^power, normalized (`ratios` from `jaxdp.metrics.sample_residuals`;
    power >= 0, 0 keeps the weights; `jaxdp.search.balance.plan_balanced` plans with it)."""
    validation.number("power", power, at_least=0)
    r = np.asarray(ratios, float)
    w = np.asarray(samples.weights, float)
    if r.shape != w.shape or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise validation.SettingError(
            "ratios", f"ratios must be finite and > 0, one per sample ({w.shape[0]}), got "
            f"{r.tolist()}")
    w = w * (r / r.mean()) ** power
    return ParameterSamples(samples.params, jnp.asarray(w / w.sum(),
                                                        jnp.asarray(samples.weights).dtype),
                            samples.varying)
