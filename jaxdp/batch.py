"""Batch planning: many maneuvers at once, in chunks, over all local devices.

`plan_batch(scenarios, config)` plans every case of a `jaxdp.scenarios.Scenarios` with the
single-maneuver planner (`jaxdp.plan`) under `jax.vmap`, judges each plan and its quintic on
the nonlinear model (`jaxdp.metrics.evaluate`, evaluation step <= 1 ms for the longest tf),
and returns one `BatchResult` of per-case arrays. The batch is cut into chunks of
`chunk_size` cases (one compilation: the last chunk is padded by repeating its first case,
the padding dropped), each chunk spread over `devices` along its batch axis with
`jax.sharding` (a 1-D mesh "batch"; with one device this is plain vmap), and a progress bar
(tqdm, stderr) counts the chunks. `on_chunk(start, stop, chunk_result)` is called after each
chunk (the sweep command writes it to disk there).

Failures never poison the batch: cases are independent under vmap, and each carries a
`status` (`STATUS`): 0 ok; 1 the plan is not finite; 2 the iterated method did not converge
within its passes; 3 the simulation of the plan or the quintic is not finite. `ok` is
status == 0; the values of a failed case are kept as they came (NaN included) for inspection,
and summaries (`summarize`) count failures and use only ok cases.

Multi-host runs: call `jax.distributed.initialize()` on every host first, then pass
`devices=jax.devices()` (all hosts' devices): each chunk is then one global array over all
of them; every host runs the same program and must get the same scenarios (same seed). See
the README's "Sweeps" section.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .crane.params import CraneParams
from .maneuvers import Maneuver, validate_maneuver
from .metrics import HOLD_TIME, check_steps, evaluate, measure
from .planner import PlannerConfig, plan
from .scenarios import Scenarios

__all__ = [
    "BatchResult",
    "STATUS",
    "plan_batch",
    "summarize",
    "batch_mesh",
    "auto_chunk_size",
    "chunk_bytes_per_case",
    "chunk_for_memory",
    "free_memory_bytes",
]

#: Meaning of `BatchResult.status`.
STATUS = {0: "ok", 1: "plan not finite", 2: "not converged", 3: "simulation not finite"}


class BatchResult(NamedTuple):
    """Per-case results of `plan_batch` (NumPy arrays, leading axis B).

    Attributes:
      residual_sway: DP plan's max |th5|, |th6| over [tf, tf + 6 s] (B, 2) [rad].
      quintic_residual_sway: the quintic's (B, 2) [rad].
      ratio: residual_sway / quintic_residual_sway (B, 2).
      terminal_error: |x_N - x_f| of the plan's own rollout (B,).
      terminal_joint_error: max |q(tf) - qf| in the evaluation (B,) [rad or m].
      peak_velocity: max |joint rate| per joint (B, 4).
      iterations: DP passes taken (B,); converged: (B,) bool.
      status: (B,) int, see `STATUS`; ok: status == 0.
      us: the plans' held accelerations (B, N, 4), or None unless keep_plans.
    """

    residual_sway: np.ndarray
    quintic_residual_sway: np.ndarray
    ratio: np.ndarray
    terminal_error: np.ndarray
    terminal_joint_error: np.ndarray
    peak_velocity: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    status: np.ndarray
    ok: np.ndarray
    us: np.ndarray | None = None


def _case(m: Maneuver, mass, params: CraneParams, config: PlannerConfig, check: tuple,
          keep_plans: bool):
    p = params._replace(m=mass)
    dp = plan(m, p, config)
    substeps, hold_steps, hold_substeps = check
    # The plan and its quintic (the planner's nominal input) judged in one vmapped call.
    us_both = jnp.stack([dp.us, dp.nominal_us])
    if substeps == config.substeps:
        # The check's step is the planner's: its rollouts are the planner's own.
        both = jax.vmap(
            lambda xs, us: measure(xs, us, m, p, HOLD_TIME, hold_steps, hold_substeps,
                                   config.unroll)[0]
        )(jnp.stack([dp.xs, dp.nominal_xs]), us_both)
    else:
        both = jax.vmap(
            lambda us: evaluate(us, m, p, substeps, HOLD_TIME, hold_steps, hold_substeps,
                                config.unroll)[0]
        )(us_both)
    md, mq = jax.tree.map(lambda v: v[0], both), jax.tree.map(lambda v: v[1], both)
    status = jnp.where(
        ~dp.finite, 1, jnp.where(~dp.converged, 2, jnp.where(~(md.finite & mq.finite), 3, 0))
    )
    out = dict(
        residual_sway=md.residual_sway,
        quintic_residual_sway=mq.residual_sway,
        ratio=md.residual_sway / mq.residual_sway,
        terminal_error=dp.terminal_error[-1],
        terminal_joint_error=jnp.max(md.terminal_joint_error),
        peak_velocity=md.peak_velocity,
        iterations=dp.iterations,
        converged=dp.converged,
        status=status.astype(jnp.int32),
    )
    if keep_plans:
        out["us"] = dp.us
    return out


@functools.partial(jax.jit, static_argnames=("config", "check", "keep_plans"))
def _plan_chunk(m, mass, params, config, check, keep_plans):
    return jax.vmap(lambda mi, wi: _case(mi, wi, params, config, check, keep_plans))(m, mass)


def batch_mesh(devices=None):
    """A 1-D mesh named "batch" over `devices` (default all local devices)."""
    devices = jax.local_devices() if devices is None else list(devices)
    return jax.sharding.Mesh(np.array(devices), ("batch",))


# --------------------------------------------------------------------------- chunk sizing

#: `auto_chunk_size`: batches of at most this many cases a device run as one chunk, unprobed.
AUTO_UNPROBED_PER_DEVICE = 256
#: `auto_chunk_size`'s largest chunk a device (GPU throughput is flat beyond it).
AUTO_MAX_PER_DEVICE = 65536


def free_memory_bytes(device) -> int:
    """Free memory of one device [bytes]: the allocator's limit less its use where the backend
    reports them (GPU, TPU), else the host's available physical memory shared by the local
    devices of that platform (the CPU)."""
    try:
        stats = device.memory_stats()
    except Exception:  # not every backend reports memory
        stats = None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    peers = [d for d in jax.local_devices() if d.platform == device.platform]
    return int(avail) // max(1, len(peers))


def chunk_for_memory(bytes_per_case: float, budget_bytes: float, n_dev: int, batch: int,
                     max_per_device: int = AUTO_MAX_PER_DEVICE, multiple: int = 64) -> int:
    """The largest chunk whose buffers fit `budget_bytes` on each of `n_dev` devices.

    Per device floor(budget / bytes_per_case) cases, at least 1, at most `max_per_device` and
    the batch's share ceil(batch / n_dev); below the share and above `multiple`, rounded down
    to a multiple of it (fewer distinct shapes to compile). Returns the chunk (all devices).
    """
    if not (bytes_per_case > 0 and math.isfinite(bytes_per_case)):
        raise ValueError(f"bytes_per_case must be a finite number > 0, got {bytes_per_case!r}")
    if not (budget_bytes >= 0 and math.isfinite(budget_bytes)):
        raise ValueError(f"budget_bytes must be a finite number >= 0, got {budget_bytes!r}")
    share = -(-int(batch) // int(n_dev))
    per = max(1, min(int(budget_bytes // bytes_per_case), share, int(max_per_device)))
    if multiple < per < share:
        per -= per % multiple
    return per * int(n_dev)


def chunk_bytes_per_case(
    scenarios: Scenarios,
    config: PlannerConfig = PlannerConfig(),
    params: CraneParams = CraneParams(),
    *,
    devices=None,
    keep_plans: bool = False,
    check_dt: float = 1e-3,
    probe_per_device: int = 16,
) -> float:
    """Device memory a case of a `plan_batch` chunk takes [bytes], from XLA's own account.

    Compiles the chunk for `probe_per_device` cases a device (the first cases of
    `scenarios`, the longest tf setting the check) and divides its buffers (`memory_analysis`:
    temporaries, arguments and outputs, per device) by the cases a device. Fixed costs are
    counted per case too, so the figure is an upper bound; it is proportional to the chunk
    (LNT, N = 350, float64 on the CPU: 3.21 MB a case at 16 and at 256 cases, 0.46 MB fused).
    """
    config = PlannerConfig(*config).validate()
    mesh = batch_mesh(devices)
    n_dev = mesh.devices.size
    probe = int(probe_per_device) * n_dev
    check = check_steps(float(np.max(np.asarray(scenarios.maneuver.tf))), config.steps, check_dt)
    index = np.arange(probe) % scenarios.size
    sc = scenarios.take(index)
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    m_dev, w_dev = jax.device_put((sc.maneuver, sc.payload_mass), sharding)
    compiled = _plan_chunk.lower(m_dev, w_dev, jax.device_put(params, replicated), config, check,
                                 keep_plans).compile()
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
) -> int:
    """A `plan_batch` chunk size sized to the devices' free memory (`chunk_size="auto"`).

    A batch of at most `AUTO_UNPROBED_PER_DEVICE` (256) cases a device is one chunk. A larger
    one: the chunk's memory a case is measured by compiling a probe chunk
    (`chunk_bytes_per_case`; one extra compilation) and the chunk is the largest whose
    buffers take at most `memory_fraction` of the smallest free memory of the devices
    (`free_memory_bytes`), at most `AUTO_MAX_PER_DEVICE` (65536) cases a device.

    Args:
      scenarios, config, params, devices, keep_plans, check_dt: as for `plan_batch`.
      memory_fraction: the share of free memory the chunk's buffers may take, in (0, 1].
      memory_bytes: free memory a device [bytes] instead of the measured one.
      bytes_per_case: memory a case [bytes] instead of compiling the probe.
      max_per_device: the largest chunk a device (default `AUTO_MAX_PER_DEVICE`).
      log: called with a one-line account (str), or None.

    Returns:
      the chunk size (a multiple of the device count).
    """
    if not (isinstance(memory_fraction, (int, float)) and 0 < memory_fraction <= 1):
        raise ValueError(f"memory_fraction must lie in (0, 1], got {memory_fraction!r}")
    mesh = batch_mesh(devices)
    n_dev = mesh.devices.size
    b = scenarios.size
    if bytes_per_case is None and b <= AUTO_UNPROBED_PER_DEVICE * n_dev:
        return -(-b // n_dev) * n_dev
    if memory_bytes is None:
        memory_bytes = min(free_memory_bytes(d) for d in mesh.devices.flat)
    if bytes_per_case is None:
        bytes_per_case = chunk_bytes_per_case(scenarios, config, params, devices=devices,
                                              keep_plans=keep_plans, check_dt=check_dt)
    chunk = chunk_for_memory(bytes_per_case, memory_fraction * memory_bytes, n_dev, b,
                             max_per_device)
    if log is not None:
        log(f"chunk size {chunk}: {bytes_per_case / 2**20:.3g} MB a case, "
            f"{memory_fraction:g} of {memory_bytes / 2**30:.3g} GB free a device, {n_dev} "
            f"device{'s' if n_dev != 1 else ''}")
    return chunk


def _check(scenarios: Scenarios, params: CraneParams):
    if not isinstance(scenarios, Scenarios):
        raise ValueError(f"scenarios must be a jaxdp.scenarios.Scenarios, got {type(scenarios)}")
    b = scenarios.size
    m = scenarios.maneuver
    for name, v, shape in (("q0", m.q0, (b, 4)), ("qf", m.qf, (b, 4)), ("tf", m.tf, (b,)),
                           ("sway0", m.sway0, (b, 4)),
                           ("payload_mass", scenarios.payload_mass, (b,))):
        if np.shape(v) != shape:
            raise ValueError(f"scenarios {name} must have shape {shape}, got {np.shape(v)}")
    validate_maneuver(m, params)
    mass = np.asarray(scenarios.payload_mass, float)
    if not (np.all(np.isfinite(mass)) and np.all(mass > 0)):
        raise ValueError(f"scenarios payload_mass must be finite and > 0 kg, got min {mass.min()}")
    sway = np.asarray(m.sway0, float)[:, [0, 2]]
    if np.any(np.abs(sway) >= math.pi / 2):
        raise ValueError("scenarios sway0 angles (th5, th6) must lie within (-90, 90) deg")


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
    start_chunk: int = 0,
    check_dt: float = 1e-3,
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
      start_chunk: skip the chunks before this one (resuming); their rows are NaN / status -1.
      check_dt: the nonlinear check's RK4 step is at most this [s] (`jaxdp.metrics.check_steps`;
        default 1 ms over [0, tf], as for `jaxdp plan`, and the 6 s window after tf sampled
        every 5 ms with 2.5 ms RK4 steps). Where its substeps are the planner's (check_dt >=
        tf / N with the default `PlannerConfig.substeps=1`) the planner's own rollouts are
        judged and only the window is simulated; above 5 ms the window is sampled every
        check_dt. 0.02 at N = 350: about 5 times cheaper than 1 ms, residual sway within
        5e-4 deg of it on random maneuvers (`experiments/check_accuracy.py`).

    Returns:
      `BatchResult` (NumPy arrays).
    """
    config = PlannerConfig(*config).validate()
    _check(scenarios, params)
    check = check_steps(float(np.max(np.asarray(scenarios.maneuver.tf))), config.steps, check_dt)
    if isinstance(chunk_size, str) and chunk_size == "auto":
        chunk_size = auto_chunk_size(scenarios, config, params, devices=devices,
                                     keep_plans=keep_plans, check_dt=check_dt)
    if not (isinstance(chunk_size, (int, np.integer)) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be an int >= 1 or 'auto', got {chunk_size!r}")
    mesh = batch_mesh(devices)
    n_dev = mesh.devices.size
    b = scenarios.size
    # A batch smaller than a chunk is one chunk of its own size (no padding to chunk_size).
    chunk = -(-min(int(chunk_size), b) // n_dev) * n_dev
    n_chunks = -(-b // chunk)
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    params_dev = jax.device_put(params, replicated)
    parts = []
    bar = progress_bar(n_chunks - start_chunk, progress, f"planning ({chunk} cases a chunk)")
    for c in range(start_chunk, n_chunks):
        lo, hi = c * chunk, min((c + 1) * chunk, b)
        index = np.concatenate([np.arange(lo, hi), np.full(chunk - (hi - lo), lo)])
        sc = scenarios.take(index)
        m_dev, w_dev = jax.device_put((sc.maneuver, sc.payload_mass), sharding)
        out = _plan_chunk(m_dev, w_dev, params_dev, config, check, keep_plans)
        out = {k: np.asarray(v)[: hi - lo] for k, v in out.items()}
        res = _result(out)
        parts.append(res)
        if on_chunk is not None:
            on_chunk(lo, hi, res)
        bar.update(1)
    bar.close()
    if start_chunk:
        skipped = _empty(start_chunk * chunk, parts[0] if parts else None, keep_plans, config)
        parts.insert(0, skipped)
    return concat_results(parts)


def _result(out: dict) -> BatchResult:
    status = out["status"]
    return BatchResult(
        residual_sway=out["residual_sway"],
        quintic_residual_sway=out["quintic_residual_sway"],
        ratio=out["ratio"],
        terminal_error=out["terminal_error"],
        terminal_joint_error=out["terminal_joint_error"],
        peak_velocity=out["peak_velocity"],
        iterations=out["iterations"],
        converged=out["converged"],
        status=status,
        ok=status == 0,
        us=out.get("us"),
    )


def _empty(n, like, keep_plans, config):
    f = np.full
    return BatchResult(f((n, 2), np.nan), f((n, 2), np.nan), f((n, 2), np.nan), f(n, np.nan),
                       f(n, np.nan), f((n, 4), np.nan), f(n, -1), f(n, False), f(n, -1),
                       f(n, False), f((n, config.steps, 4), np.nan) if keep_plans else None)


def concat_results(parts) -> BatchResult:
    """One `BatchResult` from chunk results, in order."""
    fields = {}
    for name in BatchResult._fields:
        vals = [getattr(p, name) for p in parts]
        fields[name] = None if any(v is None for v in vals) else np.concatenate(vals)
    return BatchResult(**fields)


def summarize(result: BatchResult) -> dict:
    """Failures and the distribution of residual-sway ratios over the ok cases (JSON-able)."""
    ok = np.asarray(result.ok, bool)
    status = np.asarray(result.status)
    worst = np.max(result.ratio[ok], axis=1) if ok.any() else np.zeros(0)

    def q(p, v):
        return float(np.percentile(v, p)) if v.size else None

    counts = {STATUS[k]: int(np.sum(status == k)) for k in STATUS if k}
    return {
        "n": int(ok.size),
        "ok": int(ok.sum()),
        "failures": int((~ok).sum()),
        "failure_reasons": counts,
        "ratio_median": q(50, worst),
        "ratio_p95": q(95, worst),
        "ratio_max": float(worst.max()) if worst.size else None,
        "ratio_median_th5_th6": [q(50, result.ratio[ok, j]) for j in range(2)],
        "ratio_p95_th5_th6": [q(95, result.ratio[ok, j]) for j in range(2)],
        "residual_deg_median": q(50, np.degrees(np.max(result.residual_sway[ok], axis=1))
                                 if ok.any() else np.zeros(0)),
        "iterations_mean": float(np.mean(result.iterations[ok])) if ok.any() else None,
    }


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def progress_bar(total: int, enabled: bool, desc: str):
    """A tqdm bar over `total` host-side chunks on stderr, or a silent stand-in."""
    if not enabled or total <= 0:
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="chunk", desc=desc, file=sys.stderr, dynamic_ncols=True)
