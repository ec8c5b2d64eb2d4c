"""Iterated batch plans with and without compaction: plans per second and iteration counts.

Question: under `jax.vmap` the iterated planner runs all `passes` (8) passes on every case,
though most cases converge in about 4. Does dropping the finished cases between passes
(`jaxdp.fleet.plan_batch(..., compact=True)`, `jaxdp.fleet.compaction`) make a batch faster?

For each dtype and batch size the same random batch (`jaxdp.random_scenarios(b, seed=0)`) is
planned and judged by `plan_batch` both ways in one process, the uncompacted (the vmapped
scan) first as the baseline: the first call's wall time (compilation included: compaction
compiles the pass once per bucket size) and the median of `--repeats` warm calls, plans per
second from that, the largest difference of the plans' inputs, whether the iteration counts
and convergence flags agree, the distribution of iteration counts, and the passes' batch sizes
under compaction (cases running at pass i: those whose count exceeds i; bucket sizes by
`jaxdp.fleet.compaction.bucket_size`).

Run: .venv/bin/python experiments/iterated_compaction.py [--steps 350] [--batches 256 1024]
  [--dtypes float64 float32] [--repeats 2] [--platform cpu]
Result: experiments/results/iterated_compaction_<platform>.json (or --json PATH)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
ap.add_argument("--steps", type=int, default=350)
ap.add_argument("--batches", type=int, nargs="+", default=[256, 1024])
ap.add_argument("--dtypes", nargs="+", default=["float64", "float32"],
                choices=("float64", "float32"))
ap.add_argument("--repeats", type=int, default=2)
ap.add_argument("--solver", default=None, help="PlannerConfig.solver (default: riccati)")
ap.add_argument("--check-dt", type=float, default=1e-3)
ap.add_argument("--platform", default="cpu")
ap.add_argument("--json", default=None, help="output path (default: results/"
                "iterated_compaction_<platform>.json)")
args = ap.parse_args()
os.environ["JAX_PLATFORMS"] = args.platform

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxdp  # noqa: E402
from jaxdp.fleet.compaction import bucket_size  # noqa: E402


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def run(dtype: str, batch: int) -> dict:
    dt = jnp.float64 if dtype == "float64" else jnp.float32
    config = jaxdp.PlannerConfig(steps=args.steps, method="iterated", solver=args.solver)
    sc = jaxdp.random_scenarios(batch, seed=0, dtype=dt)
    params = jax.tree.map(lambda v: jnp.asarray(v, dt), jaxdp.CraneParams())
    row = dict(dtype=dtype, batch=batch, steps=args.steps, config=C.describe(config))
    results = {}
    for name, compact in (("uncompacted", False), ("compacted", True)):
        call = lambda: jaxdp.plan_batch(sc, config, params, chunk_size=batch, keep_plans=True,
                                        progress=False, check_dt=args.check_dt,
                                        compact=compact)
        res, first = timed(call)
        warm = [timed(call)[1] for _ in range(args.repeats)]
        results[name] = res
        row[name] = dict(first_call_s=first, warm_s=warm, plans_per_s=batch / np.median(warm))
        C.log(f"{dtype} batch {batch} {name}: first call {first:.1f} s, warm "
              f"{np.median(warm):.2f} s, {batch / np.median(warm):.1f} plans/s")
    a, b = results["uncompacted"], results["compacted"]
    it = np.asarray(a.iterations)
    running = [int(np.sum(it > i)) for i in range(config.validate().passes)]
    row.update(
        speedup=float(np.median(row["uncompacted"]["warm_s"])
                      / np.median(row["compacted"]["warm_s"])),
        max_abs_us_difference=float(np.nanmax(np.abs(a.us - b.us))),
        max_abs_residual_sway_difference=float(np.nanmax(np.abs(a.residual_sway
                                                                - b.residual_sway))),
        iterations_equal=bool(np.array_equal(a.iterations, b.iterations)),
        converged_equal=bool(np.array_equal(a.converged, b.converged)),
        ok_equal=bool(np.array_equal(a.ok, b.ok)),
        iterations_histogram={int(k): int(v) for k, v in
                              zip(*np.unique(it, return_counts=True))},
        iterations_mean=float(it.mean()), iterations_median=float(np.median(it)),
        converged=int(np.sum(a.converged)), ok=int(np.sum(a.ok)),
        running_per_pass=running,
        bucket_per_pass=[bucket_size(n, batch) for n in running if n],
        pass_work_fraction=float(sum(bucket_size(n, batch) for n in running if n)
                                 / (batch * len(running))),
    )
    C.log(f"  speedup {row['speedup']:.2f}, iterations {row['iterations_histogram']}, "
          f"max |du| {row['max_abs_us_difference']:.2e}, buckets {row['bucket_per_pass']}")
    return row


rows = [run(d, b) for d in args.dtypes for b in args.batches]
data = dict(question="iterated batches with and without compaction", machine=C.machine(),
            jax=jax.__version__, device=str(jax.devices()[0].device_kind), rows=rows)
if args.json:  # a path of its own (the GPU scripts' $OUT)
    jaxdp.io.write_text_atomic(args.json, json.dumps(C._jsonable(data), indent=1) + "\n")
else:
    C.write_json(f"iterated_compaction_{args.platform}.json", data)
