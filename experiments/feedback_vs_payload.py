"""Feedback and replanning on sensed sway: how much of the payload mismatch does the loop recover?

For maneuvers A, B and C (tf = 3.5 s, iterated DP plan for 495 kg, N = 350), executed on
jaxdp's nonlinear model with payloads of 250-1500 kg (`jaxdp.control.run_closed_loop`: RK4
steps of about 1 ms, th5, th6 and their rates sensed at 60 Hz with 0.1 deg and 0.1 deg/s of
noise and one sample of latency, joints exact):

* open loop: the plan as planned;
* terminal-only TV-LQR: the gains of the planner's own cost (no state cost along the way,
  terminal weight 1e6), with the latency predictor;
* TV-LQR with the default state cost (`FeedbackWeights()`), without and with the latency
  predictor;
* receding-horizon replanning at every tick (`jaxdp.control.replanning`, default settings:
  LNT about the warm start on M = 100 steps, an observer, 0.25 s minimum horizon) on the
  plan's payload, and with the payload estimated from the measured sway (the default).

Each residual sway (max |th5|, |th6| over [tf, tf + 6 s]) is divided by the quintic's with
the same payload, executed open loop in the same simulation; the worst over `--seeds` noise
draws is reported, and the peak joint acceleration over its limit.

Writes results/feedback_vs_payload.json and .md; about 15 minutes on the 2-core CPU.

    python experiments/feedback_vs_payload.py [--steps 350] [--seeds 4]
"""

from __future__ import annotations

import argparse

import _common as C

from jaxdp.control import (
    FeedbackWeights,
    ReplanConfig,
    Sensor,
    grid_of,
    loop_grid,
    replanning,
    run_closed_loop,
    run_controller,
    tracking_gains,
)
from jaxdp.limits import limits_array

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

PAYLOADS = (250.0, 350.0, 495.0, 700.0, 900.0, 1200.0, 1500.0)


def _percent(v: float) -> str:
    return f"{100 * v:.2g} %" if v < 0.1 else f"{100 * v:.0f} %"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=350, help="N of the plans (default 350)")
    ap.add_argument("--seeds", type=int, default=4, help="noise draws a case (default 4)")
    args = ap.parse_args()
    N = args.steps
    params = jaxdp.CraneParams()
    sensor = Sensor()
    substeps, ticks = loop_grid(3.5, sensor)
    masses = jnp.asarray(PAYLOADS)
    keys = jax.random.split(jax.random.key(0), args.seeds)
    amax = np.asarray(limits_array(params)[1])
    terminal_only = FeedbackWeights(sway=0.0, sway_rate=0.0, joints=0.0, joint_rates=0.0,
                                    terminal=1e6)
    controllers = [("open loop", None, True), ("TV-LQR, terminal cost only", terminal_only, True),
                   ("TV-LQR, state cost, no latency predictor", FeedbackWeights(), False),
                   ("TV-LQR, state cost", FeedbackWeights(), True),
                   ("replanning, plan's payload", ReplanConfig(estimate=False), True),
                   ("replanning with payload estimate", ReplanConfig(), True)]

    rows, table = [], []
    for name in "ABC":
        m = jaxdp.maneuver(name)

        def execute(us, gains, compensate, replan=None):
            """Residual sway (payloads, seeds, 2) and peak |u| (payloads, seeds, 4)."""
            def one(w, key):
                if replan is None:
                    r = run_closed_loop(m, us, gains, params, params._replace(m=w), key,
                                        sensor, substeps=substeps, ticks=ticks,
                                        compensate=compensate)
                else:
                    grid = grid_of(m, sensor, substeps, us.dtype)
                    r = run_controller(m, replanning(us, m, params, grid, sensor, replan), us,
                                       params, params._replace(m=w), key, sensor,
                                       substeps=substeps, ticks=ticks)
                return r.residual_sway, jnp.max(jnp.abs(r.u), axis=0)
            f = jax.jit(jax.vmap(jax.vmap(one, (None, 0)), (0, None)))
            sway, peak = f(masses, keys)
            return np.asarray(sway), np.asarray(peak)

        q_us, _ = jaxdp.plan_quintic(m, params, N)
        base, _ = execute(q_us, None, True)
        base = base.max(axis=-1)  # (payloads, seeds)
        dp = jaxdp.plan(m, params, jaxdp.PlannerConfig(steps=N))
        for label, weights, compensate in controllers:
            if isinstance(weights, ReplanConfig):
                sway, peak = execute(dp.us, None, True, weights)
            else:
                gains = None if weights is None else tracking_gains(dp.xs, dp.us, dp.h, params,
                                                                    weights)
                sway, peak = execute(dp.us, gains, compensate)
            ratio = (sway.max(axis=-1) / base).max(axis=1)  # worst over seeds
            accel = float((peak / amax).max())
            rows.append(dict(maneuver=name, controller=label, payload_kg=list(PAYLOADS),
                             worst_ratio=ratio.tolist(), worst_over_range=float(ratio.max()),
                             peak_acceleration_over_limit=accel,
                             worst_residual_deg=float(np.degrees(sway.max()))))
            table.append(f"| {name} | {label} | " + " | ".join(_percent(v) for v in ratio)
                         + f" | **{_percent(ratio.max())}** | {accel:.2f} |")
            C.log(table[-1])
    cols = " | ".join(f"{w:g} kg" for w in PAYLOADS)
    md = (f"Residual sway over the quintic's with the same payload (tf = 3.5 s, both executed on "
          f"jaxdp's nonlinear model, RK4 steps of {1000 / 60 / substeps:.2f} ms), the worse of th5 "
          f"and th6 and the worst of {args.seeds} noise draws; the iterated DP plan (N = {N}) "
          f"made for 495 kg; sway sensed at {sensor.rate_hz:g} Hz with {sensor.noise_deg:g} deg "
          f"and {sensor.noise_rate_deg_s:g} deg/s of noise and {sensor.latency} sample of "
          f"latency. Peak accel / limit: the largest joint acceleration over its limit. "
          f"Measured on {C.machine()['cpu']}.\n\n"
          f"| maneuver | controller | {cols} | worst | peak accel / limit |\n"
          f"|---|---|{'---|' * (len(PAYLOADS) + 2)}\n" + "\n".join(table) + "\n")
    C.write_json("feedback_vs_payload.json", dict(steps=N, seeds=args.seeds,
                                                  sensor=sensor._asdict(),
                                                  weights=FeedbackWeights()._asdict(),
                                                  payloads_kg=list(PAYLOADS), rows=rows,
                                                  machine=C.machine()))
    C.write_text("feedback_vs_payload.md", md)
    print(md)


if __name__ == "__main__":
    main()
