"""Batch planning: many maneuvers at once, in chunks, over all local devices.

`plan_batch(scenarios, config)` plans every case of a `jaxdp.fleet.Scenarios` with the
single-maneuver planner (`jaxdp.plan`) under `jax.vmap`, judges each plan and its quintic on
the nonlinear model (`jaxdp.metrics.judge`, the check's RK4 step at most `check_dt`, 1 ms by
default, for the longest tf), and returns one `BatchResult` of per-case arrays. The batch runs
on the batching engine (`jaxdp.batching.map_chunks`): chunks of one compiled size spread over
the devices, a progress bar over the chunks, `on_chunk(start, stop, chunk_result)` after each
and, with a `jaxdp.batching.ChunkStore`, resumable.

Failures never poison the batch: cases are independent under vmap, and each carries a
`status` (`STATUS`), judged on the result, the first that applies of: 1 the maneuver or the
crane is not physical (`jaxdp.model.validity`); 2 the plan is not finite; 3 the simulation
of the plan or the quintic is not finite; 4 residual sway above the tolerance
(`SafetyBounds.residual_sway_deg`, 0.5 deg by default); 5 the goal missed (a joint's terminal
error above `SafetyBounds.terminal_tol`); 6 the actuator limits exceeded; 7 the sway during
the maneuver above `SafetyBounds.max_sway_deg` (where set); 8 a joint past its range
(`CraneParams.joint_lower` .. `joint_upper`) somewhere on [0, tf], judged exactly
(`jaxdp.limits.joint_range_use`, in `LimitReport.joint_range`). `ok` is status == 0, the
same verdict as `jaxdp.check_plan`'s `ok` on the case's own plan. Whether
the optimizer converged is reported beside it (`converged`), not in it: a plan whose loop
stopped early but that meets the tolerances is ok. The values of a failed case are kept as
they came (NaN included) for inspection; `summarize` reports the ratio statistics over every
finite case and over the ok cases, and names the worst case.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float, Int

from .. import batching, validation
from ..limits import ACTUATORS, RESIDUAL_SWAY, SWAY, TERMINAL, SafetyBounds, limit_report
from ..metrics import Check, judge
from ..model.params import CraneParams
from ..planning.planner import Plan, PlannerConfig, plan
from ..planning.robust import (
    FORMS,
    ParameterSamples,
    robust_config,
    robust_plan_on,
    validate_samples,
)
from . import compaction
from .scenarios import Scenarios, validate_scenarios

__all__ = [
    "BatchResult",
    "STATUS",
    "VERDICT_VERSION",
    "case_status",
    "plan_batch",
    "summarize",
    "batch_check",
    "chunk_planner",
    "auto_chunk_size",
    "chunk_bytes_per_case",
    "check_chunk_size",
    "AUTO_UNPROBED_PER_DEVICE",
    "AUTO_MAX_PER_DEVICE",
]

#: Meaning of `BatchResult.status`.
STATUS = {0: "ok", 1: "invalid input", 2: "plan not finite", 3: "simulation not finite",
          4: "residual sway above tolerance", 5: "goal missed", 6: "limits exceeded",
          7: "sway above max_sway", 8: "joint range exceeded"}
#: The version of the rule `STATUS` is judged by, recorded with a sweep's chunks
#: (`jaxdp.fleet.sweep`): 2 judges the joint ranges (status 8); 1, recorded as no version,
#: did not.
VERDICT_VERSION = 2


class BatchResult(NamedTuple):
    """Per-case results of `plan_batch` (NumPy arrays, leading axis B).

    Attributes:
      residual_sway: DP plan's max |th5|, |th6| over [tf, tf + 6 s] (B, 2) [rad].
      quintic_residual_sway: the quintic's (B, 2) [rad].
      ratio: residual_sway / quintic_residual_sway (B, 2).
      terminal_error: |x_N - x_f| of the plan's own rollout (B,).
      terminal_joint_error: max |q(tf) - qf| in the check (B,) [rad or m].
      peak_velocity: max |joint rate| per joint (B, 4).
      violation: the plan's largest normalized constraint, the joint ranges' included
        (`jaxdp.limits.LimitReport.violation`; <= 0: ok) (B,).
      quintic_feasible: the quintic of the same maneuver is within the actuator limits and
        the joint ranges (B,) (where it is not, tf is shorter than the actuators allow for the
        move: a quintic between poses within the ranges keeps within them).
      joint_range: how far each joint of the plan goes past its range over [0, tf], a
        fraction of the range's half-span (`LimitReport.joint_range`; <= 0 within) (B, 4).
      iterations: DP passes taken (B,); converged: the optimizer met its tolerance (B,) bool
        (`Plan.converged`; not part of `ok`).
      status: (B,) int, see `STATUS`; ok: status == 0.
      us: the plans' held accelerations (B, N, 4), or None unless keep_plans.
    """

    residual_sway: Float[np.ndarray, "B 2"]
    quintic_residual_sway: Float[np.ndarray, "B 2"]
    ratio: Float[np.ndarray, "B 2"]
    terminal_error: Float[np.ndarray, " B"]
    terminal_joint_error: Float[np.ndarray, " B"]
    peak_velocity: Float[np.ndarray, "B 4"]
    iterations: Int[np.ndarray, " B"]
    converged: Bool[np.ndarray, " B"]
    status: Int[np.ndarray, " B"]
    ok: Bool[np.ndarray, " B"]
    us: Float[np.ndarray, "B N 4"] | None = None
    violation: Float[np.ndarray, " B"] | None = None
    quintic_feasible: Bool[np.ndarray, " B"] | None = None
    joint_range: Float[np.ndarray, "B 4"] | None = None

    @classmethod
    def from_arrays(cls, arrays: dict) -> BatchResult:
        """From a chunk's (or a whole batch's) arrays by name; `ok` follows from `status`."""
        fields = {k: arrays[k] for k in cls._fields if k in arrays and k != "ok"}
        return cls(**fields, ok=np.asarray(arrays["status"]) == 0)


def case_status(valid, plan_finite, simulated_finite, constraints, joint_range):
    """`STATUS` of one case from its verdict's parts: the first that applies (the module
    docstring), 0 if none; `constraints` and `joint_range` the plan's `LimitReport`'s."""
    g = constraints
    met = lambda group: jnp.all(g[group] <= 0.0)
    finite = simulated_finite & jnp.all(jnp.isfinite(g)) & jnp.all(jnp.isfinite(joint_range))
    conditions = (~valid, ~plan_finite, ~finite, ~met(RESIDUAL_SWAY), ~met(TERMINAL),
                  ~met(ACTUATORS), ~met(SWAY), ~jnp.all(joint_range <= 0.0))
    status = jnp.array(0)
    for code in range(len(conditions), 0, -1):  # the first condition wins
        status = jnp.where(conditions[code - 1], code, status)
    return status.astype(jnp.int32)


def _case(m, mass, params: CraneParams, config: PlannerConfig, check: Check, keep_plans: bool,
          samples: ParameterSamples | None = None, form: str = "samples",
          bounds: SafetyBounds = SafetyBounds()):
    p = params._replace(m=mass)
    dp = plan(m, p, config) if samples is None else robust_plan_on(m, samples, p, config, form)
    return _verdict(dp, m, p, config, check, keep_plans, bounds)


def _verdict(dp: Plan, m, p: CraneParams, config: PlannerConfig, check: Check,
             keep_plans: bool, bounds: SafetyBounds):
    """A case's row of `BatchResult` (but `ok`) from its plan `dp`, judged with crane `p`."""
    # The plan and its quintic (the planner's nominal input) judged in one vmapped call.
    both_us = jnp.stack([dp.us, dp.nominal_us])
    metrics, trajectory = jax.vmap(
        lambda xs, us: judge(xs, us, m, p, check, config.substeps, config.unroll)
    )(jnp.stack([dp.xs, dp.nominal_xs]), both_us)
    md, mq = jax.tree.map(lambda v: v[0], metrics), jax.tree.map(lambda v: v[1], metrics)
    reports = jax.vmap(lambda mm, tt, us: limit_report(mm, tt, config.steps, p, bounds,
                                                       us=us))(metrics, trajectory, both_us)
    report = jax.tree.map(lambda v: v[0], reports)
    status = case_status(dp.valid, dp.finite, md.finite & mq.finite, report.constraints,
                         report.joint_range)
    out = dict(
        residual_sway=md.residual_sway,
        quintic_residual_sway=mq.residual_sway,
        ratio=md.residual_sway / mq.residual_sway,
        terminal_error=dp.terminal_error[-1],
        terminal_joint_error=jnp.max(md.terminal_joint_error),
        peak_velocity=md.peak_velocity,
        violation=report.violation,
        quintic_feasible=reports.feasible[1],
        joint_range=report.joint_range,
        iterations=dp.iterations,
        converged=dp.converged,
        status=status,
    )
    if keep_plans:
        out["us"] = dp.us
    return out


@functools.partial(jax.jit, static_argnames=("config", "check", "keep_plans", "form", "bounds"))
def _plan_chunk(m, mass, params, config, check, keep_plans, samples=None, form="samples",
                bounds=SafetyBounds()):
    return jax.vmap(lambda mi, wi: _case(mi, wi, params, config, check, keep_plans, samples,
                                         form, bounds))(m, mass)


@functools.partial(jax.jit, static_argnames=("config", "check", "keep_plans", "bounds"))
def _judge_chunk(plans, m, mass, params, config, check, keep_plans, bounds=SafetyBounds()):
    return jax.vmap(lambda dp, mi, wi: _verdict(dp, mi, params._replace(m=wi), config, check,
                                                keep_plans, bounds))(plans, m, mass)


def _plan_chunk_compacted(m, mass, params, config, check, keep_plans, bounds=SafetyBounds()):
    # The iterated passes with the finished cases dropped (`jaxdp.fleet.compaction`), then the
    # same verdicts as `_plan_chunk` on the whole chunk.
    n_dev = len(getattr(getattr(mass, "sharding", None), "device_set", ())) or 1
    plans, _ = compaction.plan_iterated(m, mass, params, config, multiple=n_dev)
    return _judge_chunk(plans, m, mass, params, config, check, keep_plans, bounds)


def batch_check(scenarios: Scenarios, config: PlannerConfig, check_dt: float = 1e-3) -> Check:
    """The check of a batch: RK4 steps of at most `check_dt` for its longest tf."""
    tf_max = float(np.max(np.asarray(scenarios.maneuver.tf)))
    return Check.with_step(check_dt, tf_max, config.steps)


def chunk_planner(config: PlannerConfig, params: CraneParams, check: Check,
                  keep_plans: bool = False, samples: ParameterSamples | None = None,
                  form: str = "samples", bounds: SafetyBounds = SafetyBounds(),
                  compact: bool = False) -> Callable:
    """The function `plan_batch` maps over chunks: Scenarios chunk -> dict of per-case arrays
    (`BatchResult`'s fields but `ok`; "us" only with keep_plans), judged against `bounds`;
    with `compact` (the iterated method, no samples) its passes drop the finished cases
    (`jaxdp.fleet.compaction`)."""
    if compact and config.method == "iterated" and samples is None:
        return lambda sc: _plan_chunk_compacted(sc.maneuver, sc.payload_mass, params, config,
                                                check, keep_plans, bounds)
    return lambda sc: _plan_chunk(sc.maneuver, sc.payload_mass, params, config, check,
                                  keep_plans, samples, form, bounds)


# --------------------------------------------------------------------------- chunk sizing

#: `auto_chunk_size`: batches of at most this many cases a device run as one chunk, unprobed.
AUTO_UNPROBED_PER_DEVICE = 256
#: `auto_chunk_size`'s largest chunk a device (GPU throughput is flat beyond it).
AUTO_MAX_PER_DEVICE = 65536


def chunk_bytes_per_case(
    scenarios: Scenarios,
    config: PlannerConfig = PlannerConfig(),
    params: CraneParams = CraneParams(),
    *,
    devices=None,
    keep_plans: bool = False,
    check_dt: float = 1e-3,
    probe_per_device: int = 16,
    samples: ParameterSamples | None = None,
    form: str = "samples",
) -> float:
    """Device memory a case of a `plan_batch` chunk takes [bytes], from XLA's own account.

    Compiles the chunk for `probe_per_device` cases a device (the first cases of
    `scenarios`, the longest tf setting the check) and divides its buffers (`memory_analysis`:
    temporaries, arguments and outputs, per device) by the cases a device. Fixed costs are
    counted per case too, so the figure is an upper bound; it is proportional to the chunk
    (LNT, N = 350, float64 on the CPU: 3.21 MB a case at 16 and at 256 cases, 0.46 MB fused).
    With `samples` (robust plans) the chunk holds S copies of the crane a case.
    """
    config = PlannerConfig(*config).validate()
    mesh = batching.batch_mesh(devices)
    probe = int(probe_per_device) * mesh.devices.size
    check = batch_check(scenarios, config, check_dt)
    sc = batching.shard(jax.tree.map(np.asarray, scenarios.take(np.arange(probe) %
                                                                scenarios.size)), mesh)
    compiled = _plan_chunk.lower(sc.maneuver, sc.payload_mass, params, config, check,
                                 keep_plans, samples, form).compile()
    ma = compiled.memory_analysis()
    ma = ma[0] if isinstance(ma, (list, tuple)) else ma
    total = ma.temp_size_in_bytes + ma.argument_size_in_bytes + ma.output_size_in_bytes
    return float(total) / int(probe_per_device)


def auto_chunk_size(
    scenarios: Scenarios,
    config: PlannerConfig = PlannerConfig(),
    params: CraneParams = CraneParams(),
    *,
    devices=None,
    keep_plans: bool = False,
    check_dt: float = 1e-3,
    memory_fraction: float = 0.5,
    memory_bytes: float | None = None,
    bytes_per_case: float | None = None,
    max_per_device: int = AUTO_MAX_PER_DEVICE,
    log=None,
    samples: ParameterSamples | None = None,
    form: str = "samples",
) -> int:
    """A `plan_batch` chunk size sized to the devices' free memory (`chunk_size="auto"`).

    A batch of at most `AUTO_UNPROBED_PER_DEVICE` (256) cases a device is one chunk. A larger
    one: the chunk's memory a case is measured by compiling a probe chunk
    (`chunk_bytes_per_case`; one extra compilation) and the chunk is the largest whose
    buffers take at most `memory_fraction` of the smallest free memory of the devices
    (`jaxdp.batching.free_memory_bytes`), at most `AUTO_MAX_PER_DEVICE` (65536) cases a
    device.

    Args:
      scenarios, config, params, devices, keep_plans, check_dt, samples, form: as for
        `plan_batch`.
      memory_fraction: the share of free memory the chunk's buffers may take, in (0, 1].
      memory_bytes: free memory a device [bytes] instead of the measured one.
      bytes_per_case: memory a case [bytes] instead of compiling the probe.
      max_per_device: the largest chunk a device (default `AUTO_MAX_PER_DEVICE`).
      log: called with a one-line account (str), or None.

    Returns:
      the chunk size (a multiple of the device count).
    """
    validation.number("memory_fraction", memory_fraction, above=0, at_most=1)
    mesh = batching.batch_mesh(devices)
    n_dev = mesh.devices.size
    b = scenarios.size
    if bytes_per_case is None and b <= AUTO_UNPROBED_PER_DEVICE * n_dev:
        return -(-b // n_dev) * n_dev
    if memory_bytes is None:
        memory_bytes = min(batching.free_memory_bytes(d) for d in mesh.devices.flat)
    if bytes_per_case is None:
        bytes_per_case = chunk_bytes_per_case(scenarios, config, params, devices=devices,
                                              keep_plans=keep_plans, check_dt=check_dt,
                                              samples=samples, form=form)
    chunk = batching.chunk_for_memory(bytes_per_case, memory_fraction * memory_bytes, n_dev, b,
                                      max_per_device)
    if log is not None:
        log(f"chunk size {chunk}: {bytes_per_case / 2**20:.3g} MB a case, "
            f"{memory_fraction:g} of {memory_bytes / 2**30:.3g} GB free a device, {n_dev} "
            f"device{'s' if n_dev != 1 else ''}")
    return chunk


def check_chunk_size(chunk_size):
    """`chunk_size` if it is an integer >= 1 or "auto", else `SettingError`."""
    if isinstance(chunk_size, str) and chunk_size == "auto":
        return chunk_size
    if not (validation.is_int(chunk_size) and chunk_size >= 1):
        raise validation.SettingError(
            "chunk_size", f"chunk_size must be an int >= 1 or 'auto', got "
            f"{validation.shown(chunk_size)}")
    return int(chunk_size)


def resolve_chunk_size(chunk_size, scenarios: Scenarios, config: PlannerConfig,
                       params: CraneParams, **auto) -> int:
    """`chunk_size` as an integer: itself, or `auto_chunk_size` for "auto" (`auto`: its
    keyword arguments)."""
    if check_chunk_size(chunk_size) == "auto":
        return auto_chunk_size(scenarios, config, params, **auto)
    return chunk_size


def plan_batch(
    scenarios: Scenarios,
    config: PlannerConfig = PlannerConfig(),
    params: CraneParams = CraneParams(),
    *,
    chunk_size: int | str = 1024,
    devices=None,
    keep_plans: bool = False,
    progress: bool = True,
    on_chunk: Callable | None = None,
    store: batching.ChunkStore | None = None,
    check_dt: float = 1e-3,
    samples: ParameterSamples | None = None,
    form: str = "samples",
    bounds: SafetyBounds = SafetyBounds(),
    compact: bool = False,
) -> BatchResult:
    """Plan and judge every case of `scenarios` (see the module docstring).

    Args:
      scenarios: the batch (`random_scenarios`, `grid_scenarios`).
      config: planner settings (static); params: the crane (its m is replaced per case).
      chunk_size: cases per compiled call (at most the batch; rounded up to a multiple of the
        device count), or "auto": sized to the devices' free memory (`auto_chunk_size`; for
        a batch above 256 cases a device one extra compilation, to measure a case's memory).
      devices: devices to spread each chunk over (default all local devices).
      keep_plans: also return the plans' accelerations (B, N, 4) (memory: 16 N bytes a case
        in float32).
      progress: show a progress bar over chunks (stderr).
      on_chunk: called as on_chunk(start, stop, BatchResult of that chunk) after each chunk.
      store: a `jaxdp.batching.ChunkStore`: chunks it holds are read, not planned again, and
        each chunk planned is written to it (resumable runs).
      check_dt: the nonlinear check's RK4 step is at most this [s] (`jaxdp.Check.with_step`;
        default 1 ms over [0, tf], as for `jaxdp plan`, and the 6 s window after tf sampled
        every 5 ms with 2.5 ms RK4 steps). Where its substeps are the planner's (check_dt >=
        tf / N with the default `PlannerConfig.substeps=1`) the planner's own rollouts are
        judged and only the window is simulated; above 5 ms the window is sampled every
        check_dt. 0.02 at N = 350: about 5 times cheaper than 1 ms, residual sway within
        5e-4 deg of it on random maneuvers (`experiments/check_dt_accuracy.py`).
      samples: `ParameterSamples` (`jaxdp.parameter_range`): every case's plan is the robust
        plan for them (`jaxdp.plan_robust`), judged with the case's own payload, which the
        plan is not told; terminal_error is then the samples' largest.
      form: the robust plan's form, "samples" or "sensitivity" (with `samples` only).
      bounds: the tolerances of an ok case (`jaxdp.limits.SafetyBounds`; static).
      compact: the iterated method only (ignored by LNT and LCSI, which have nothing to
        drop, and with `samples`): run its passes from the host, each on the cases still
        running (`jaxdp.fleet.compaction`), instead of all `passes` passes on every case.
        Equal results (inputs to round-off). A batch option, not a `PlannerConfig` field: it
        changes how a batch is driven, not the plan (a single `jaxdp.plan` already stops
        when done). Off by default: on the 2-core CPU it is not faster (docs/performance.md,
        "Iterated batches that stop when done").

    Returns:
      `BatchResult` (NumPy arrays).
    """
    config = (PlannerConfig(*config).validate() if samples is None
              else robust_config(config))  # a robust plan's defaults
    validate_scenarios(scenarios, params)
    validation.choice("form", form, FORMS)
    bounds = SafetyBounds(*bounds).validate()
    if samples is not None:
        validate_samples(samples)
    check = batch_check(scenarios, config, check_dt)
    chunk_size = resolve_chunk_size(chunk_size, scenarios, config, params, devices=devices,
                                    keep_plans=keep_plans, check_dt=check_dt,
                                    samples=samples, form=form)
    report = None
    if on_chunk is not None:
        report = lambda lo, hi, out: on_chunk(lo, hi, BatchResult.from_arrays(out))
    out = batching.map_chunks(chunk_planner(config, params, check, keep_plans, samples, form,
                                            bounds, compact),
                              scenarios,
                              chunk_size=chunk_size, devices=devices, progress=progress,
                              desc="planning", on_chunk=report, store=store)
    return BatchResult.from_arrays(out)


def summarize(result: BatchResult) -> dict:
    """Failures with their reasons, and the residual-sway ratios (a case's worse of th5, th6)
    over every finite case (`ratio_*`) and over the ok cases (`ok_ratio_*`), with the worst
    case's index (JSON-able)."""
    ok = np.asarray(result.ok, bool)
    status = np.asarray(result.status)
    ratio = np.max(np.asarray(result.ratio, float), axis=1)
    finite = np.isfinite(ratio) & (status != 1)  # (an unphysical case's numbers mean nothing)

    def q(p, v):
        return float(np.percentile(v, p)) if v.size else None

    def stats(mask, prefix):
        v = ratio[mask]
        worst = int(np.flatnonzero(mask)[np.argmax(v)]) if v.size else None
        return {f"{prefix}median": q(50, v), f"{prefix}p95": q(95, v),
                f"{prefix}max": float(v.max()) if v.size else None,
                f"{prefix}worst_case": worst}

    counts = {STATUS[k]: int(np.sum(status == k)) for k in STATUS if k}
    over = status == 6
    quintic_over = ~np.asarray(result.quintic_feasible, bool) if result.quintic_feasible \
        is not None else np.zeros_like(over)
    residual_deg = np.degrees(np.max(np.asarray(result.residual_sway, float), axis=1))
    converged = np.asarray(result.converged, bool)
    return {
        "n": int(ok.size),
        "ok": int(ok.sum()),
        "failures": int((~ok).sum()),
        "failure_reasons": counts,
        "failed_cases": np.flatnonzero(~ok)[:20].tolist(),
        "limits_exceeded_quintic_too": int((over & quintic_over).sum()),
        "finite": int(finite.sum()),
        **stats(finite, "ratio_"),
        **stats(ok, "ok_ratio_"),
        "ratio_median_th5_th6": [q(50, result.ratio[finite, j]) for j in range(2)],
        "ratio_p95_th5_th6": [q(95, result.ratio[finite, j]) for j in range(2)],
        "residual_deg_median": q(50, residual_deg[finite]),
        "residual_deg_max": float(residual_deg[finite].max()) if finite.any() else None,
        "not_converged": int((~converged).sum()),
        "not_converged_but_ok": int((~converged & ok).sum()),
        "iterations_mean": float(np.mean(result.iterations[finite])) if finite.any() else None,
    }
