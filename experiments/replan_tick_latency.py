"""How long a replanning tick takes on the CPU, over whole maneuvers.

One tick of `jaxdp.control.replanning` is one jitted call: the payload estimator's update
(8 candidates with their sensitivities), the latency predictor and observer, the replan of
the rest of the maneuver (M steps, warm-started) and the estimator's advance through the
tick's inputs. Here the controller runs maneuvers B and C (tf = 3.5 s, plan for 495 kg, the
crane carrying 1500 kg, 0.1 deg sensor noise, one sample late) in a host-side loop, the
crane stepped between ticks, and every tick's call is timed (wall clock, after the result is
ready). Reported: p50, p99 and the worst tick over the ticks that replan (t < tf - 0.25 s),
and the run's residual sway over the quintic's, for each tick solver. The baseline, in the same
process: one complete N = 350 plan (`jaxdp.plan`, iterated) from scratch.

Writes results/replan_tick_latency.json and .md; about 3 minutes on the 2-core CPU.

    python experiments/replan_tick_latency.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import _common as C

from jaxdp.control import ReplanConfig, Sensor, loop_grid, open_loop, replanning, run_controller
from jaxdp.control.loop import grid_of
from jaxdp.integrate import rk4_step

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

SOLVERS = {
    "LNT about the warm start (Gramian), M = 100 (default)": jaxdp.PlannerConfig(
        steps=100, method="lnt"),
    "LNT about the warm start (Gramian), M = 350": jaxdp.PlannerConfig(steps=350, method="lnt"),
    "iterated, 1 pass, M = 100": jaxdp.PlannerConfig(steps=100, method="iterated", passes=1),
    "iterated, 2 passes, M = 100": jaxdp.PlannerConfig(steps=100, method="iterated", passes=2),
    "iterated, 2 passes, M = 350": jaxdp.PlannerConfig(steps=350, method="iterated", passes=2),
}


def _timed_run(maneuver, plan_us, params, true_params, sensor, config, key):
    """The replanning loop on the host: (per-tick seconds, replanned flags, final states)."""
    substeps, ticks = loop_grid(float(maneuver.tf), sensor)
    grid = grid_of(maneuver, sensor, substeps, jnp.float64)
    controller = replanning(plan_us, maneuver, params, grid, sensor, config)
    tick = jax.jit(controller.tick)
    plant = jax.jit(lambda x, u: jax.lax.scan(
        lambda z, u_: (rk4_step(z, u_, grid.dt, true_params),) * 2, x, u))
    x0 = C.initial_state(maneuver)
    noise = np.asarray(jax.random.normal(key, (ticks, 12))) * np.asarray(sensor.sigma())[None]
    L = sensor.latency
    samples = [np.asarray(x0) + noise[0]] * (L + 1)
    ctrl = controller.init(x0)
    jax.block_until_ready(tick(ctrl, jnp.asarray(samples[0]), jnp.asarray(0)))  # compile
    x = x0
    seconds, replanned, xs = [], [], [np.asarray(x0)]
    for i in range(ticks):
        samples = samples[1:] + [np.asarray(x) + noise[i]]
        start = time.perf_counter()
        ctrl, u, info = tick(ctrl, jnp.asarray(samples[0]), jnp.asarray(i))
        u = jax.block_until_ready(u)
        seconds.append(time.perf_counter() - start)
        replanned.append(bool(info["replanned"]))
        x, states = plant(x, u)
        xs.append(np.asarray(states))
    return np.asarray(seconds), np.asarray(replanned), np.concatenate(
        [xs[0][None]] + xs[1:], axis=0), grid


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed maneuvers per solver")
    args = ap.parse_args()
    params = jaxdp.CraneParams()
    heavy = params._replace(m=1500.0)
    sensor = Sensor()
    config = jaxdp.PlannerConfig(steps=350)
    rows, table = [], []
    for name in "BC":
        m = jaxdp.maneuver(name)
        plan = jaxdp.plan(m, params, config)
        jax.block_until_ready(jaxdp.plan(m, params, config))
        start = time.perf_counter()
        for _ in range(args.repeats):
            jax.block_until_ready(jaxdp.plan(m, params, config).us)
        plan_ms = 1e3 * (time.perf_counter() - start) / args.repeats
        q_us, _ = jaxdp.plan_quintic(m, params, 350)
        substeps, ticks = loop_grid(3.5, sensor)
        quintic = run_controller(m, open_loop(q_us, grid_of(m, sensor, substeps)), q_us, params,
                                 heavy, jax.random.key(0), sensor, substeps=substeps,
                                 ticks=ticks)
        q_res = float(jnp.max(quintic.residual_sway))
        C.log(f"{name}: complete plan {plan_ms:.2f} ms (baseline)")
        for label, solver in SOLVERS.items():
            cfg = ReplanConfig(planner=solver)
            times, ratios = [], []
            for r in range(args.repeats):
                sec, replanned, xs, grid = _timed_run(m, plan.us, params, heavy, sensor, cfg,
                                                      jax.random.key(r))
                times.append(sec[replanned])
                t = np.arange(xs.shape[0]) * float(grid.dt)
                sway = np.abs(xs[:, [8, 10]])[t >= 3.5].max()
                ratios.append(sway / q_res)
            ms = 1e3 * np.concatenate(times)
            row = {"maneuver": name, "solver": label, "ticks_timed": int(ms.size),
                   "p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
                   "max_ms": float(ms.max()), "complete_plan_ms": plan_ms,
                   "residual_over_quintic_worst": float(max(ratios))}
            rows.append(row)
            table.append([name, label, f"{row['p50_ms']:.2f}", f"{row['p99_ms']:.2f}",
                          f"{row['max_ms']:.2f}", f"{plan_ms:.1f}",
                          f"{100 * row['residual_over_quintic_worst']:.2g} %"])
            C.log(label, f"p50 {row['p50_ms']:.2f} ms, p99 {row['p99_ms']:.2f} ms, "
                  f"residual {100 * row['residual_over_quintic_worst']:.2g} % of the quintic")
    header = ["maneuver", "tick solver", "p50 [ms]", "p99 [ms]", "worst [ms]",
              "complete N = 350 plan [ms]", "residual / quintic (worst seed)"]
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in table]
    md.append("")
    mach = C.machine()
    md.append(f"Machine: {mach.get('cpu', mach)}. Payload 1500 kg (plan for 495 kg), "
              f"0.1 deg noise, one sample of latency, {args.repeats} maneuvers per row.")
    C.write_json("replan_tick_latency.json", {"machine": C.machine(), "rows": rows})
    (C.RESULTS / "replan_tick_latency.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
