"""The payload-robust open-loop plan over the closed-loop fleet's random scenarios: how many
passes of the iterated method it needs, in the model and in MuJoCo.

The same scenarios as experiments/fleet_closed_loop.py (random maneuvers, tf 3-6 s, up to 20 deg
of initial sway; payload uniform in 250-1500 kg unknown to the plan; servos 2-8 Hz), the robust
plan for 250-1500 kg (5 Gauss-Lobatto samples, N = 350) made with the iterated method's default
8 passes and with more. Reported per setting: how many plans met the planner's convergence
test; the residual sway over the quintic's at each scenario's payload in the model (the check's
RK4 simulation) and through the fleet study's MuJoCo path (servo-aware 60 Hz commands, the
physical hinge), p50 / p95 / worst; the worst over 26 payloads across 250-1500 kg in the model;
and the peak planned joint acceleration over its limit (p95 and worst over the scenarios).

Writes results/robust_fleet.json and .md; about 10 minutes on the 2-core CPU.

    python experiments/robust_fleet.py [--n 60] [--seed 0] [--passes 8 16 32]
"""

from __future__ import annotations

import argparse
import time

import _common as C
import fleet_closed_loop as F

from jaxdp.control import Sensor
from jaxdp.simulator.servo import servo_model

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

GRID = np.linspace(*F.RANGE, 26)


def _pcts(r):
    p50, p95 = np.percentile(r, [50, 95])
    return f"{100 * p50:.3g} / {100 * p95:.3g} / {100 * r.max():.3g} %"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=60, help="random scenarios (default 60)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--passes", type=int, nargs="+", default=[8, 16, 32])
    args = ap.parse_args()
    began = time.perf_counter()
    params = jaxdp.CraneParams().with_hinge("physical")
    model = servo_model(params)
    sensor = Sensor()
    maneuvers, mass, bandwidth, keys = F.draw_fleet(args.n, args.seed, params)
    kp, kv = F.servo_gain_arrays(model, maneuvers, bandwidth)
    check = jaxdp.Check()

    def sway_at(us, m, payload):
        metrics, _ = jaxdp.resimulate(us, m, params._replace(m=payload), check)
        return metrics.residual_sway.max()

    at_payload = jax.jit(jax.vmap(sway_at))
    over_range = jax.jit(jax.vmap(jax.vmap(sway_at, (None, None, 0)), (0, 0, None)))
    quintic = jax.vmap(lambda m: jaxdp.plan_quintic(m, params, F.N)[0])(maneuvers)
    q_model = np.asarray(at_payload(quintic, maneuvers, jnp.asarray(mass)))
    q_range = np.asarray(over_range(quintic, maneuvers, jnp.asarray(GRID)))
    q_mujoco, _ = F._run(model, "open-loop", quintic, maneuvers, params, mass, kp, kv, keys,
                         sensor)
    q_mujoco = np.asarray(q_mujoco)
    samples = jaxdp.parameter_range(params, count=5, placement="lobatto", m=F.RANGE)
    limit = np.asarray(params.acceleration_limit)
    rows, table = [], []
    for passes in args.passes:
        C.log(f"robust plans, {passes} passes")
        start = time.perf_counter()
        config = jaxdp.PlannerConfig(steps=F.N, passes=passes)
        plans = jax.jit(jax.vmap(lambda m: jaxdp.plan_robust(m, samples, config)))(maneuvers)
        us = plans.us.block_until_ready()
        seconds = time.perf_counter() - start
        model_ratio = np.asarray(at_payload(us, maneuvers, jnp.asarray(mass))) / q_model
        range_ratio = (np.asarray(over_range(us, maneuvers, jnp.asarray(GRID))) / q_range).max(1)
        mujoco, diverged = F._run(model, "open-loop", us, maneuvers, params, mass, kp, kv, keys,
                                  sensor)
        mujoco_ratio = np.asarray(mujoco) / q_mujoco
        share = (np.abs(np.asarray(us)) / limit).max(axis=(1, 2))
        row = dict(passes=passes, converged=int(np.sum(plans.converged)),
                   iterations=np.asarray(plans.iterations).tolist(), plan_seconds=seconds,
                   model=model_ratio.tolist(), model_over_range=range_ratio.tolist(),
                   mujoco=mujoco_ratio.tolist(), diverged=int(np.sum(diverged)),
                   acceleration_share=share.tolist())
        rows.append(row)
        table.append(f"| {passes} | {row['converged']} / {args.n} | {_pcts(model_ratio)} | "
                     f"{_pcts(range_ratio)} | {_pcts(mujoco_ratio)} | "
                     f"{np.percentile(share, 95):.3g} / {share.max():.3g} | {seconds:.0f} s |")
        print(table[-1], flush=True)
    mach = C.machine()
    md = (f"{args.n} random scenarios (seed {args.seed}) as in the closed-loop fleet study; the "
          "robust open-loop plan for 250-1500 kg (5 Gauss-Lobatto samples, iterated, N = 350); "
          "residual sway over the quintic's, p50 / p95 / worst. "
          f"{mach['cpu']}, {(time.perf_counter() - began) / 60:.0f} min in all.\n\n"
          "| passes | converged | model, at the payload | model, worst over 250-1500 kg | "
          "MuJoCo, at the payload | peak acceleration / limit, p95 / worst | planning |\n"
          "|---|---|---|---|---|---|---|\n" + "\n".join(table) + "\n")
    C.write_json("robust_fleet.json", dict(n=args.n, seed=args.seed, payload=mass,
                                           bandwidth=bandwidth, rows=rows, machine=mach))
    C.write_text("robust_fleet.md", md)
    print(md)


if __name__ == "__main__":
    main()
