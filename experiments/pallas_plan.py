"""The whole LNT plan in one Pallas kernel against the XLA batch plan, same process.

`jaxdp.experimental.pallas_plan` runs a complete LNT plan per maneuver (the quintic's
rollout, the structured step Jacobians, the Gramian solve, the plan's rollout and the grid
check's residual sway of the plan and its quintic) in one kernel, `--blocks` maneuvers a
program. For each batch of random maneuvers (`random_scenarios`, a payload each), N =
`--steps`, rows:

* ``xla plan_batch chunk``: `jaxdp.plan_batch`'s chunk function with the grid check
  (`check_dt=0.02`; `experiments/batch_throughput.py`'s ``gramian-grid``, the recorded
  129,600 plans/s on the H100): plans, verdicts, limits; the baseline;
* ``xla plan + residuals``: the vmapped `jaxdp.plan` and the grid-check residual sway of the
  plan and the quintic, nothing else: the kernel's outputs, computed by XLA; the reference the
  differences are taken against;
* ``pallas kernel``: `pallas_plan.plan_kernel` on the batch-last columns, each `--blocks` and
  `--num-warps`;
* ``pallas plan_batch_pallas``: the same with the layout (columns in, batch-first out), the
  first block and warps;
* ``plan_batch chunk, kernel='pallas'``: the chunk function with
  `PlannerConfig(kernel="pallas")` (the kernel's plans, judged by XLA's check).

Per row: compile s, ms a call (median of `--repeats`), plans/s, the fraction of the card's
FP32 (FP64) peak at `experiments/flop_count.py`'s count of one LNT grid-check plan (13.5
MFLOP at N = 350, float32, forward-mode Jacobians; the kernel's structured Jacobians need
fewer, printed beside it), and the largest difference of the plans' inputs (relative to the
largest |u|) and of the residual sway [rad] to the reference row.

    python experiments/pallas_plan.py --platform cuda --batches 8192 32768 65536 \\
        --blocks 32 64 128 --num-warps 1 2 4 --json pallas_plan_gpu.json         # GPU
    python experiments/pallas_plan.py --interpret --dtype float64 --batches 8 --steps 40
        # CPU: the Pallas interpreter, correctness only (its times are not the kernel's)
"""

from __future__ import annotations

import argparse
import json

import _device


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    _device.add_device_arguments(ap, repeats=3)
    ap.add_argument("--batches", type=int, nargs="+", default=[8192])
    ap.add_argument("--steps", type=int, default=350)
    ap.add_argument("--blocks", type=int, nargs="+", default=[64])
    ap.add_argument("--num-warps", type=int, nargs="+", default=[4])
    ap.add_argument("--num-stages", type=int, default=None)
    ap.add_argument("--interpret", action="store_true",
                    help="Pallas interpreter (CPU): correctness only")
    ap.add_argument("--skip-chunk", action="store_true",
                    help="leave out the two plan_batch chunk rows")
    ap.add_argument("--no-reference", action="store_true",
                    help="leave out every XLA row (batches too large for XLA's memory): no "
                         "differences then")
    ap.add_argument("--peak-tflops", type=float, default=None,
                    help="the card's peak (default: the H100/H200 data sheet's by device name)")
    args = ap.parse_args()
    jax, dev = _device.init_jax(args)
    import jax.numpy as jnp

    x64 = bool(jax.config.jax_enable_x64)
    import flop_count  # (its _common turns float64 on: back to this run's setting)

    jax.config.update("jax_enable_x64", x64)

    import jaxdp
    from jaxdp.experimental import pallas_plan as pk
    from jaxdp.fleet.batch import _plan_chunk
    from jaxdp.fleet.scenarios import random_scenarios
    from jaxdp.metrics import measure
    from jaxdp.model.maneuvers import initial_state
    from jaxdp.planning.linearize import structured_step_jacobians

    dtype = jnp.dtype(args.dtype)
    n = args.steps
    kind = dev.device_kind
    card = next((c for c in flop_count.PEAKS if c in kind), None)
    fp32, fp64, _ = flop_count.PEAKS.get(card, (float("nan"),) * 3)
    peak = args.peak_tflops or (fp64 if args.dtype == "float64" else fp32)
    p32 = flop_count.pieces(jnp.float32)
    counts = flop_count.plan_counts(p32, n)["lnt gramian, grid check"]
    m_a = jaxdp.maneuver("A", dtype=jnp.float32)
    x = initial_state(m_a)
    structured = flop_count._cost(
        lambda x, u: structured_step_jacobians(x, u, jnp.float32(0.01), jaxdp.CraneParams()),
        x, jnp.ones(4, jnp.float32))
    flops = counts["flops"]
    flops_structured = flops + n * (structured["flops"] - p32["step_jacobians"]["flops"])
    print(f"device {dev.platform} ({kind}), jax {jax.__version__}, {args.dtype}, N = {n}; "
          f"{flops / 1e6:.2f} MFLOP a plan (flop_count, LNT grid check), "
          f"{flops_structured / 1e6:.2f} with structured Jacobians; peak {peak} TFLOP/s"
          + ("; INTERPRETER: times are not the kernel's" if args.interpret else ""), flush=True)

    params = jaxdp.CraneParams()
    cfg = jaxdp.PlannerConfig(steps=n, method="lnt", solver="gramian")
    # The grid check: the planner's own rollouts and the 6 s window in 300 steps of 20 ms
    # (= Check.with_step(0.02, tf, N) where tf / N <= 20 ms, as at N = 350 for tf <= 7 s).
    check = pk.GRID_CHECK
    rows = []

    def save():
        if args.json:
            with open(args.json, "w") as f:
                json.dump(dict(device=f"{dev.platform} ({kind})", jax=jax.__version__,
                               dtype=args.dtype, steps=n, interpret=args.interpret,
                               flops_per_plan=flops, flops_per_plan_structured=flops_structured,
                               peak_tflops=peak, rows=rows), f, indent=1)

    print("| batch | variant | compile s | ms a call | plans/s | of peak | of peak (structured "
          "count) | max rel. diff us | max diff residual [rad] |\n|---|---|---|---|---|---|---|"
          "---|---|", flush=True)

    def row(b, name, first, call, us=None, res=None, ref=None):
        rate = b / call
        d_us = d_res = float("nan")
        if ref is not None and us is not None:
            d_us = float(jnp.abs(us - ref[0]).max() / jnp.abs(ref[0]).max())
        if ref is not None and res is not None:
            d_res = float(jnp.abs(res - ref[1]).max())
        r = dict(batch=b, variant=name, first_s=first, call_ms=call * 1e3, plans_per_second=rate,
                 fraction_of_peak=rate * flops / (peak * 1e12),
                 fraction_of_peak_structured=rate * flops_structured / (peak * 1e12),
                 max_rel_diff_us=d_us, max_diff_residual_rad=d_res)
        rows.append(r)
        print(f"| {b} | {name} | {first:.1f} | {call * 1e3:.4g} | {rate:,.0f} | "
              f"{100 * r['fraction_of_peak']:.2f} % | "
              f"{100 * r['fraction_of_peak_structured']:.2f} % | {d_us:.1e} | {d_res:.1e} |",
              flush=True)
        save()

    def timed(fn, *a):
        return _device.timed(fn, *a, repeats=args.repeats)

    @jax.jit
    def xla_plans(m, mass):  # the kernel's outputs by XLA
        def one(mm, w):
            p = params._replace(m=w)
            dp = jaxdp.plan(mm, p, cfg)
            res = measure(dp.xs, dp.us, mm, p, check)[0].residual_sway
            qres = measure(dp.nominal_xs, dp.nominal_us, mm, p, check)[0].residual_sway
            return dp.us, jnp.concatenate([res, qres])

        return jax.vmap(one)(m, mass)

    for b in args.batches:
        s = random_scenarios(b, seed=0, dtype=dtype)
        m, mass = s.maneuver, s.payload_mass
        p = jax.tree.map(lambda v: jnp.asarray(v, dtype), params)
        chunk_rows = not (args.skip_chunk or args.no_reference)
        ref = None
        if chunk_rows:
            fn = lambda m, w: _plan_chunk(m, w, p, cfg, check, True)
            out, c_first, c_call = timed(fn, m, mass)
            res = jnp.concatenate([out["residual_sway"], out["quintic_residual_sway"]], axis=1)
            chunk = (out["us"], res)
        if not args.no_reference:
            (us_ref, res_ref), first, call = timed(xla_plans, m, mass)
            ref = (us_ref, res_ref)
            if chunk_rows:
                row(b, "xla plan_batch chunk (gramian-grid, baseline)", c_first, c_call,
                    *chunk, ref=ref)
            row(b, "xla plan + residuals (reference)", first, call, us_ref, res_ref, ref)
        cases = pk.case_columns(m, dtype)
        cols = pk.param_columns(params._replace(m=mass), b, dtype)
        for block in args.blocks:
            for warps in args.num_warps:
                if b % block:
                    continue
                kern = lambda c, q, block=block, warps=warps: pk.plan_kernel(
                    c, q, steps=n, penalty=cfg.penalty, check=check, block=block,
                    interpret=args.interpret, num_warps=warps, num_stages=args.num_stages)
                try:
                    out, first, call = timed(kern, cases, cols)
                except Exception as e:  # a kernel that does not compile: say so, keep the rest
                    print(f"| {b} | pallas kernel, block {block}, warps {warps} | failed: "
                          f"{type(e).__name__}: {str(e)[:400]} |", flush=True)
                    continue
                us = jnp.moveaxis(out[0], -1, 0)
                res = jnp.moveaxis(out[4], -1, 0)
                row(b, f"pallas kernel, block {block}, warps {warps}", first, call, us, res,
                    ref)
        block, warps = args.blocks[0], args.num_warps[0]
        whole = jax.jit(lambda m, w: pk.plan_batch_pallas(
            m, params._replace(m=w), cfg, block=block, interpret=args.interpret,
            num_warps=warps, num_stages=args.num_stages))
        try:
            out, first, call = timed(whole, m, mass)
            row(b, f"pallas plan_batch_pallas (layout included), block {block}, warps {warps}",
                first, call, out.us, jnp.concatenate([out.residual_sway,
                                                      out.quintic_residual_sway], axis=1), ref)
        except Exception as e:
            print(f"| {b} | plan_batch_pallas | failed: {type(e).__name__}: {str(e)[:400]} |",
                  flush=True)
        if chunk_rows and not args.interpret:  # (interpreted: the tests cover it)
            kcfg = cfg._replace(kernel="pallas")
            try:
                out, first, call = timed(lambda m, w: _plan_chunk(m, w, p, kcfg, check, True),
                                         m, mass)
                res = jnp.concatenate([out["residual_sway"], out["quintic_residual_sway"]],
                                      axis=1)
                row(b, "plan_batch chunk, kernel='pallas' (XLA check)", first, call,
                    out["us"], res, ref)
            except Exception as e:
                print(f"| {b} | plan_batch chunk, kernel='pallas' | failed: "
                      f"{type(e).__name__}: {str(e)[:400]} |", flush=True)


if __name__ == "__main__":
    main()
