"""Iterated batch plans that stop when done: finished cases dropped between passes.

The iterated planner (`PlannerConfig(method="iterated")`) runs at most `passes` Gauss-Newton
passes in a `lax.scan`, a pass skipped by `lax.cond` once the plan has converged or stalled.
Under `jax.vmap` that `cond` becomes a select, so every case of a batch pays for all `passes`
passes, though most stop after about half of them. Here the passes are driven from the host
instead, one jitted, vmapped pass (`jaxdp.planning.planner.iterated_pass`, the very function the
scan runs) at a time:

1. every case's state (`IteratedCarry`) is started (`iterated_start`) and the first pass runs on
   the whole batch;
2. after each pass the host reads which cases still run (B booleans), gathers them into a
   smaller batch, padded to a bucket size (`bucket_size`) by repeating a running case, runs the
   next pass on it, and scatters the real cases' new states back (the padding dropped);
3. until none runs or `passes` passes have run. The plans (`Plan`) are then formed on the
   whole batch as the planner forms them.

Bucket sizes: the batch's own size for the first pass, then the smallest power of two times
`multiple` (the device count, so that a bucket splits over the devices) that holds the running
cases, at least `min_bucket` and at most the batch (`bucket_ladder`). A batch of B cases
compiles the pass for at most 1 + ceil(log2(B / min_bucket)) shapes (the gather and the scatter
too, each much smaller), reused by every later batch of the same size.

The results equal the vmapped scan's (`jaxdp.plan` under `jax.vmap`): the same pass on the
same states, the same iteration counts and convergence flags, the inputs to round-off (a
pass's arithmetic on a batch of another size may round differently; measured within 1e-12 in
float64, tests/test_compaction.py). The passes are sequential host round trips, so what this
saves is the work of the finished cases, paid for by a host sync and a gather a pass, and by a
compilation a bucket size on first use (`experiments/iterated_compaction.py` measures both).
Tested on one device; on a mesh the buckets are multiples of the device count but their
placement is left to XLA.

Use it through `jaxdp.fleet.plan_batch(..., compact=True)`, or `plan_iterated` for the plans.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import validation
from ..model.params import CraneParams
from ..planning.planner import (
    IteratedCarry,
    Plan,
    PlannerConfig,
    _Optimum,
    _plan_of,
    _single_problem,
    iterated_pass,
    iterated_start,
)

__all__ = ["CompactedRun", "bucket_size", "bucket_ladder", "iterate", "plan_iterated"]

#: `bucket_size`'s default smallest bucket.
MIN_BUCKET = 8


def bucket_size(running: int, total: int, multiple: int = 1, min_bucket: int = MIN_BUCKET) -> int:
    """The batch a pass of `running` cases (of a batch of `total`) runs at: the smallest
    `multiple` * 2^j >= running, at least `min_bucket` (rounded up to a multiple of
    `multiple`), at most `total`.

    Examples:
      >>> bucket_size(300, 1024), bucket_size(3, 1024), bucket_size(700, 1000)
      (512, 8, 1000)
    """
    floor = -(-max(int(min_bucket), 1) // multiple) * multiple
    size = multiple
    while size < running or size < floor:
        size *= 2
    return min(size, int(total))


def bucket_ladder(total: int, multiple: int = 1, min_bucket: int = MIN_BUCKET) -> tuple:
    """Every batch size `iterate` may run a pass at, for a batch of `total`: `total` and the
    buckets below it, largest first.

    Examples:
      >>> bucket_ladder(1000)
      (1000, 512, 256, 128, 64, 32, 16, 8)
    """
    return tuple(sorted({int(total)} | {bucket_size(n, total, multiple, min_bucket)
                                        for n in range(1, int(total) + 1)}, reverse=True))


class CompactedRun(NamedTuple):
    """The iterated passes of a batch, driven by `iterate`.

    Attributes:
      carry: every case's final `IteratedCarry` (leading axis B).
      cost: Gamma after each pass (B, passes), as `Plan.cost` (repeating once a case stops).
      final_states: X_N after each pass (B, passes, nX).
      sizes: the batch size each pass ran at, the first the batch's own.
      running: how many cases each pass was run for.
    """

    carry: IteratedCarry
    cost: jax.Array
    final_states: jax.Array
    sizes: tuple
    running: tuple


def _per_case(m, mass, params: CraneParams, config: PlannerConfig, fn):
    # The planner's problem of one case (its payload mass `mass`), at full float32 matmul
    # precision as `jaxdp.plan` (TF32 on NVIDIA GPUs otherwise).
    with jax.default_matmul_precision("highest"):
        h, ubar, model = _single_problem(m, params._replace(m=mass), config)
        return fn(h, ubar, model)


@functools.partial(jax.jit, static_argnames=("config",))
def _start(m, mass, params, config):
    return jax.vmap(lambda mi, wi: _per_case(
        mi, wi, params, config, lambda h, ubar, model: iterated_start(model, ubar, h, config)
    ))(m, mass)


@functools.partial(jax.jit, static_argnames=("config",))
def _pass(m, mass, params, config, carry):
    return jax.vmap(lambda mi, wi, c: _per_case(
        mi, wi, params, config, lambda h, ubar, model: iterated_pass(model, ubar, h, config, c)
    ))(m, mass, carry)


@jax.jit
def _gather(tree, index):
    return jax.tree.map(lambda v: v[index], tree)


@jax.jit
def _scatter(tree, index, part):
    # Padding rows carry an index past the end: dropped.
    return jax.tree.map(lambda v, p: v.at[index].set(p, mode="drop"), tree, part)


@jax.jit
def _select(running, new, old):
    # The whole batch passed: the finished cases keep their state (the scan's select).
    return jax.tree.map(lambda n, o: jnp.where(
        running.reshape(running.shape + (1,) * (n.ndim - 1)), n, o), new, old)


@functools.partial(jax.jit, static_argnames=("config",))
def _plans(m, mass, params, config, carry, cost, final_states):
    def one(mi, wi, c, J, X):
        p = params._replace(m=wi)

        def form(h, ubar, model):
            opt = _Optimum(c.us, c.xs, model.simulate(ubar), J, X, c.count, c.converged)
            return _plan_of(mi, p, h, ubar, model, opt)

        return _per_case(mi, wi, params, config, form)

    return jax.vmap(one)(m, mass, carry, cost, final_states)


def iterate(maneuvers, masses, params: CraneParams, config: PlannerConfig, *,
            multiple: int = 1, min_bucket: int = MIN_BUCKET,
            on_pass: Callable | None = None) -> CompactedRun:
    """The iterated method's passes over a batch, the finished cases dropped between passes
    (the module docstring).

    Args:
      maneuvers: `Maneuver` with a leading axis B on every leaf; masses: payload masses (B,),
        replacing `params.m` case by case (as `jaxdp.fleet.plan_batch`).
      params: the crane; config: a validated iterated `PlannerConfig` (static).
      multiple: bucket sizes are multiples of it (the devices the batch is spread over).
      min_bucket: the smallest bucket (`bucket_size`).
      on_pass: called as on_pass(pass_index, running, size) before each pass.

    Returns:
      `CompactedRun`.
    """
    if config.method != "iterated":
        raise validation.SettingError(
            "method", f"compaction drives the iterated method's passes, got method "
            f"{config.method!r}")
    validation.integer("min_bucket", min_bucket, 1)
    validation.integer("multiple", multiple, 1)
    total = int(np.shape(masses)[0])
    cases = (maneuvers, masses)
    full = _start(maneuvers, masses, params, config)
    costs, finals, sizes, counts = [], [], [], []
    for i in range(config.passes):
        running = np.flatnonzero(np.asarray(full.running))
        if running.size == 0:
            break
        size = bucket_size(running.size, total, multiple, min_bucket)
        if on_pass is not None:
            on_pass(i, int(running.size), size)
        if size == total:  # the whole batch (the finished cases' passes are discarded)
            full = _select(full.running, _pass(*cases, params, config, full), full)
        else:
            pad = size - running.size
            take = np.concatenate([running, np.full(pad, running[0])])
            put = np.concatenate([running, np.full(pad, total)])
            part = _pass(*_gather(cases, take), params, config, _gather(full, take))
            full = _scatter(full, put, part)
        sizes.append(size)
        counts.append(int(running.size))
        costs.append(full.cost)
        finals.append(full.xs[:, -1])
    while len(costs) < config.passes:  # stopped early: the last values repeat, as in the scan
        costs.append(full.cost)
        finals.append(full.xs[:, -1])
    return CompactedRun(full, jnp.stack(costs, axis=1), jnp.stack(finals, axis=1),
                        tuple(sizes), tuple(counts))


def plan_iterated(maneuvers, masses, params: CraneParams = CraneParams(),
                  config: PlannerConfig = PlannerConfig(), **options) -> tuple[Plan, CompactedRun]:
    """`jaxdp.plan` of every case of a batch with the iterated method, by `iterate`.

    Args:
      maneuvers, masses, params: as for `iterate`; config: an iterated `PlannerConfig`
        (validated here).
      options: `iterate`'s keyword arguments (multiple, min_bucket, on_pass).

    Returns:
      (the batch's `Plan`, leading axis B, equal to the vmapped `jaxdp.plan`'s to round-off;
      the `CompactedRun`).
    """
    config = PlannerConfig(*config).validate()
    run = iterate(maneuvers, masses, params, config, **options)
    return _plans(maneuvers, masses, params, config, run.carry, run.cost,
                  run.final_states), run
