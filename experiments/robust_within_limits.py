"""Payload-robust plans within the actuator limits: the augmented-Lagrangian planner against
the unconstrained robust plan at the paper's tf = 3.5 s.

For maneuvers A, B and C (N = 350), one plan for every payload of 250-1500 kg (5 Gauss-Lobatto
samples, the best placement of `robust_vs_payload.py`): `jaxdp.plan_robust` (unconstrained)
and `jaxdp.planning.constrained.plan_constrained(samples=...)` with the joint accelerations and
rates within the crane's limits; the nominal 495 kg plan for reference. Judged on jaxdp's
nonlinear model at 11 payloads (RK4 steps of at most 1 ms, the 6 s window), each residual sway
over the 3.5 s quintic's with the same payload; the peak joint acceleration and rate as a
fraction of the limits (above 1: not executable as planned).

The balanced row reweights the samples toward those the constrained plan serves worst
(`jaxdp.search.balance.plan_balanced`, one round by default) and plans again.

Writes results/robust_within_limits.json and .md; about 4 minutes on the 2-core CPU.

    python experiments/robust_within_limits.py [--steps 350] [--count 5] [--maneuvers ABC]
        [--rounds 1] [--outer 20]
"""

from __future__ import annotations

import argparse
import time

import _common as C
from robust_vs_payload import PAYLOADS, RANGE, TF, _percent  # the same payloads and format

from jaxdp.planning.constrained import plan_constrained
from jaxdp.search.balance import BALANCED_AL, plan_balanced

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=350)
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--maneuvers", default="ABC")
    ap.add_argument("--rounds", type=int, default=1,
                    help="reweightings of the balanced constrained plan (default 1)")
    ap.add_argument("--outer", type=int, default=BALANCED_AL.outer,
                    help="augmented-Lagrangian updates of the balanced plan (default "
                    f"{BALANCED_AL.outer}, jaxdp.search.balance.BALANCED_AL)")
    args = ap.parse_args()
    N = args.steps
    params = jaxdp.CraneParams()
    config = jaxdp.PlannerConfig(steps=N)
    masses = jnp.asarray(PAYLOADS)
    a_max = np.asarray(params.acceleration_limit)
    v_max = np.asarray(params.velocity_limit)
    rows, lines = [], []
    for name in args.maneuvers:
        m = jaxdp.maneuver(name)
        check = jaxdp.Check.with_step(1e-3, TF, N)

        def judge(us, m=m, check=check):
            sway = jax.vmap(lambda w: jaxdp.resimulate(us, m, params._replace(m=w),
                                                       check)[0].residual_sway)(masses)
            return np.asarray(sway).max(axis=-1)

        base = judge(jaxdp.plan_quintic(m, params, N)[0])
        samples = jaxdp.parameter_range(params, count=args.count, placement="lobatto", m=RANGE)
        plans = {}
        t0 = time.perf_counter()
        plans["DP plan (495 kg)"] = (jaxdp.plan(m, params, config), None)
        plans["robust, unconstrained"] = (jaxdp.plan_robust(m, samples, config), None)
        t1 = time.perf_counter()
        c = plan_constrained(m, params, config, samples=samples)
        jax.block_until_ready(c)
        seconds = time.perf_counter() - t1  # with compilation
        plans["robust, within the limits"] = (c.plan, c)
        C.log(name, f"plans in {t1 - t0:.1f} s + {seconds:.1f} s (constrained, compiling)")
        al = BALANCED_AL._replace(outer=args.outer)
        b, balanced = plan_balanced(
            lambda s: plan_constrained(m, params, config, al=al, samples=s), m, samples,
            rounds=args.rounds)
        plans["robust, within the limits, balanced"] = (b.plan, b)
        C.log(name, "balanced weights", np.round(np.asarray(balanced.weights), 3))
        for label, (p, con) in plans.items():
            us = np.asarray(p.us)
            xs = np.asarray(jaxdp.simulate(jaxdp.model.maneuvers.initial_state(m), p.us,
                                           TF / N, params))
            ratio = judge(p.us) / base
            accel = float((np.abs(us).max(0) / a_max).max())
            rate = float((np.abs(xs[:, 1:8:2]).max(0) / v_max).max())
            row = dict(maneuver=name, plan=label, payload_kg=list(PAYLOADS),
                       ratio=ratio.tolist(), worst_ratio=float(ratio.max()),
                       peak_acceleration_over_limit=accel, peak_rate_over_limit=rate,
                       feasible=None if con is None else bool(con.feasible),
                       max_violation=None if con is None else float(con.max_violation))
            rows.append(row)
            lines.append(f"| {name} | {label} | " + " | ".join(_percent(v) for v in ratio)
                         + f" | **{_percent(ratio.max())}** | {accel:.2f} | {rate:.2f} |")
            C.log(name, label, f"worst {_percent(ratio.max())}", f"accel/limit {accel:.3f}",
                  f"rate/limit {rate:.3f}")
    cols = " | ".join(f"{w:g}" for w in PAYLOADS)
    head = (f"| maneuver | plan | {cols} | worst | peak accel / limit | peak rate / limit |\n"
            "|---|---|" + "---|" * (len(PAYLOADS) + 3))
    md = (f"Residual sway over the plain quintic's (tf = 3.5 s) with the same payload [kg], the "
          f"worse of th5 and th6, on jaxdp's nonlinear model (RK4 steps <= 1 ms, 6 s window); "
          f"N = {N}; robust plans for m in 250-1500 kg ({args.count} Gauss-Lobatto samples); "
          f"within the limits: `plan_constrained` (augmented Lagrangian, joint accelerations "
          f"and rates within the crane's limits); balanced: `plan_balanced` ({args.rounds} "
          f"round(s) of reweighting the samples by what the plan leaves on each, "
          f"{args.outer} multiplier updates). Measured on {C.machine()['cpu']}.\n\n"
          f"{head}\n" + "\n".join(lines))
    C.write_json("robust_within_limits.json", dict(steps=N, count=args.count,
                                                   payloads_kg=list(PAYLOADS), rows=rows,
                                                   machine=C.machine()))
    C.write_text("robust_within_limits.md", md + "\n")
    print(md)


if __name__ == "__main__":
    main()
