"""Scale check of the verdicts: many random scenarios with large initial sway, every failure
explained.

Random scenarios (`jaxdp.random_scenarios`: the sweep's workspace and tf in 3-6 s, each case
planned for its own payload in 495-1500 kg) with initial sway up to +-30 deg and +-30 deg/s,
planned by the default iterated planner (N = 350) and judged by the batch path
(`jaxdp.plan_batch`: the check's RK4 step 20 ms on the plan grid, the 6 s window after tf;
`jaxdp.fleet.STATUS`). Reported: the non-finite results (must be zero), the failures by
reason, and for each reason what explains it:

* limits exceeded: whether the quintic of the same maneuver exceeds them too (tf shorter than
  the actuators allow for the move: the scenario, not the planner);
* residual sway above the tolerance and goal missed: the cases, their residual sway, terminal
  error and iterations, so each can be looked at;
* a false failure would be a case flagged whose plan meets every tolerance and limit when
  planned and judged again on its own with `jaxdp.check_plan` at 1 ms (re-checked for the
  first 200 failures).

    python experiments/scale_check.py [--n 100000] [--dtype float64|float32] [--chunk auto]

Writes results/scale_check_<dtype>_<platform>.json and .md. On the 2-core CPU the default
planner makes about 1.3 plans a second, so 100,000 scenarios are a GPU run
(`experiments/gpu/scale_check.sh`, float32); the CPU runs a smaller n in float64.
"""

from __future__ import annotations

import argparse
import time

import _common as C

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

from jaxdp.fleet import STATUS, plan_batch, summarize  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dtype", default="float64", choices=("float64", "float32"))
    ap.add_argument("--chunk", default="auto", help="cases a compiled call, or auto")
    ap.add_argument("--method", default="iterated")
    ap.add_argument("--steps", type=int, default=350)
    args = ap.parse_args()
    if args.dtype == "float32":
        jax.config.update("jax_enable_x64", False)
    chunk = args.chunk if args.chunk == "auto" else int(args.chunk)
    config = jaxdp.PlannerConfig(steps=args.steps, method=args.method)
    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    scen = jaxdp.random_scenarios(args.n, seed=args.seed, sway_deg=30.0, sway_rate_deg_s=30.0,
                                  dtype=dtype)
    t0 = time.perf_counter()
    r = plan_batch(scen, config, chunk_size=chunk, check_dt=0.02)
    seconds = time.perf_counter() - t0
    s = summarize(r)
    status = np.asarray(r.status)
    nonfinite = int(np.isin(status, (2, 3)).sum())
    explained = {}
    # limits: the quintic of the same maneuver over them too?
    over = status == 6
    q_over = ~np.asarray(r.quintic_feasible, bool)
    explained["limits exceeded"] = {"cases": int(over.sum()),
                                    "quintic exceeds them too": int((over & q_over).sum()),
                                    "the plan alone": np.flatnonzero(over & ~q_over).tolist()}
    # every failure re-judged alone at 1 ms: a false failure meets everything there
    failed = np.flatnonzero(status != 0)
    false_failures, rejudged = [], []
    params = jaxdp.CraneParams()
    one = jax.jit(lambda m, w: jaxdp.plan(m, params._replace(m=w), config).us)
    for i in failed[:200]:  # the first 200 (each is a plan and a 1 ms check)
        m = jax.tree.map(lambda v: jnp.asarray(np.asarray(v)[i], dtype), scen.maneuver)
        w = jnp.asarray(float(scen.payload_mass[i]), dtype)
        us = one(m, w)
        rep = jaxdp.check_plan(us, m, params._replace(m=w),
                               check=jaxdp.Check.with_step(1e-3, float(m.tf), args.steps))
        rejudged.append(dict(case=int(i), status=STATUS[int(status[i])],
                             ok_at_1ms=bool(rep.ok),
                             residual_deg=float(np.degrees(np.max(r.residual_sway[i]))),
                             violation=float(r.violation[i]),
                             iterations=int(r.iterations[i]),
                             converged=bool(r.converged[i])))
        if bool(rep.ok):
            false_failures.append(int(i))
    for code in (4, 5, 7):
        idx = np.flatnonzero(status == code)
        explained[STATUS[code]] = {"cases": int(idx.size), "first": [
            dict(case=int(i), residual_deg=float(np.degrees(np.max(r.residual_sway[i]))),
                 terminal_joint_error=float(r.terminal_joint_error[i]),
                 iterations=int(r.iterations[i]), converged=bool(r.converged[i]),
                 tf_s=float(np.asarray(scen.maneuver.tf)[i]))
            for i in idx[:20]]}
    mach = C.machine()
    platform = jax.devices()[0].platform
    out = dict(n=args.n, seed=args.seed, dtype=args.dtype, method=args.method,
               steps=args.steps, sway_deg=30.0, sway_rate_deg_s=30.0, seconds=seconds,
               nonfinite=nonfinite, summary=s, explained=explained,
               rejudged=rejudged, rejudged_count=len(rejudged),
               false_failures=false_failures, machine=mach)
    name = f"scale_check_{args.dtype}_{platform}"
    C.write_json(f"{name}.json", out)
    reasons = ", ".join(f"{k} {v}" for k, v in s["failure_reasons"].items() if v) or "none"
    md = (f"{args.n} random scenarios (seed {args.seed}, initial sway up to 30 deg and "
          f"30 deg/s), {args.method} N = {args.steps}, {args.dtype} on "
          f"{mach['devices'][0] if platform != 'cpu' else mach['cpu']}, "
          f"{seconds:.0f} s: {nonfinite} non-finite; {s['ok']} ok, {s['failures']} failures "
          f"({reasons}); limits exceeded where the quintic exceeds them too: "
          f"{explained['limits exceeded']['quintic exceeds them too']} of "
          f"{explained['limits exceeded']['cases']}; false failures (ok when re-judged alone "
          f"at 1 ms, of {len(rejudged)} re-judged): {len(false_failures)}; "
          f"residual-sway ratio over every finite case: median {s['ratio_median']:.3g}, p95 "
          f"{s['ratio_p95']:.3g}, max {s['ratio_max']:.3g} (case {s['ratio_worst_case']}).\n")
    C.write_text(f"{name}.md", md)
    print(md)


if __name__ == "__main__":
    main()
