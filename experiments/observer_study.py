"""The replanner's sway observer in MuJoCo over the closed-loop fleet: Kalman filters of
several process-noise densities against fixed gains.

The same scenarios as experiments/fleet_closed_loop.py (random maneuvers, tf and initial
sway; payload uniform in 250-1500 kg unknown to the plan; servos 2-8 Hz; 0.1 deg and 0.1 deg/s
of noise at 60 Hz, one sample late; C MuJoCo, the physical hinge), replanning at every tick
with the payload estimate; only the observer (or another replanner setting) changes. Reported
per setting: p50, p95 and the worst residual sway over the quintic's in the same scenario (the
quintic run once), and the 60 Hz command's peak joint acceleration (its rate's change over a
tick) as a share of the acceleration limit, p95 and worst over the scenarios.

Writes results/observer_study.json and .md; about 6 minutes a setting for 60 scenarios on the
2-core CPU.

    python experiments/observer_study.py [--n 60] [--seed 0]
        [--settings kalman:0.03 fixed:0.01 fixed:0.01,min_horizon=0.15
                    kalman:0.01,bias_noise=0.03 fixed:0.01,noise_deg=0,noise_rate_deg_s=0
                    fixed:0.01,mode=cubic]
"""

from __future__ import annotations

import argparse
import time

import _common as C
import fleet_closed_loop as F

from jaxdp.control import EstimatorConfig, ReplanConfig, Sensor
from jaxdp.simulator.servo import servo_model

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp


def _setting(text: str) -> tuple[ReplanConfig, Sensor, str]:
    """kalman:Q or fixed:ALPHA, optionally followed by ,field=value for other ReplanConfig
    fields (min_horizon=0.15, bias_noise=0.03), the sensor's (noise_deg=0) or the servo
    command's mode between samples (mode=cubic)."""
    head, *extra = text.split(",")
    sensor = Sensor()
    mode = "linear"
    kind, value = head.split(":")
    base = ReplanConfig(estimator=EstimatorConfig(*F.RANGE))
    if kind == "kalman":
        base = base._replace(observer="kalman", process_noise=float(value))
    elif kind == "fixed":
        base = base._replace(observer="fixed", observer_gain=float(value))
    else:
        raise SystemExit(f"--settings: kalman:Q or fixed:ALPHA, not {text!r}")
    for item in extra:
        field, number = item.split("=")
        if field == "mode":
            mode = number
        elif field in Sensor._fields:
            sensor = sensor._replace(**{field: type(getattr(sensor, field))(float(number))})
        else:
            base = base._replace(**{field: float(number)})
    return base.validate(), sensor.validate(), mode


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=60, help="random scenarios (default 60)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--settings", nargs="+", default=["fixed:0.01", "kalman:0.01",
                                                      "kalman:0.03", "kalman:0.1"],
                    help="observers: kalman:Q (process noise, deg/s^2/sqrt(Hz)) or "
                         "fixed:ALPHA (gain)")
    args = ap.parse_args()
    configs = {s: _setting(s) for s in args.settings}
    began = time.perf_counter()
    params = jaxdp.CraneParams().with_hinge("physical")
    model = servo_model(params)
    sensor = Sensor()
    maneuvers, mass, bandwidth, keys = F.draw_fleet(args.n, args.seed, params)
    kp, kv = F.servo_gain_arrays(model, maneuvers, bandwidth)
    quintic, nominal, _ = F._plans(maneuvers, params, robust=False)
    bases = {}  # the quintic's residual under each command mode, run once
    rows, table = [], []
    for name, (config, sensed, mode) in configs.items():
        if mode not in bases:
            bases[mode], _ = F._run(model, "open-loop", quintic, maneuvers, params, mass, kp, kv,
                                    keys, sensor, mode=mode)
        C.log(name)
        start = time.perf_counter()
        out = F._execute(model, "mpc", nominal, maneuvers, params, mass, kp, kv, keys, sensed,
                         config, mode)
        r = np.asarray(out.residual_sway.max(axis=1) / bases[mode])
        # the command's peak joint acceleration over each 60 Hz tick, as a share of the limit
        qd = out.command[..., 4:]
        accel = np.abs(np.diff(qd, axis=1)) * sensor.rate_hz
        share = (accel / np.asarray(params.acceleration_limit)).max(axis=(1, 2))
        row = dict(setting=name, p50=float(np.percentile(r, 50)),
                   p95=float(np.percentile(r, 95)), worst=float(r.max()),
                   diverged=int(np.sum(out.diverged)), seconds=time.perf_counter() - start,
                   peak_acceleration_share=float(share.max()),
                   peak_acceleration_share_p95=float(np.percentile(share, 95)),
                   ratio=r.tolist())
        rows.append(row)
        table.append(f"| {name} | {100 * row['p50']:.3g} % | {100 * row['p95']:.3g} % | "
                     f"{100 * row['worst']:.3g} % | {row['diverged']} | "
                     f"{100 * row['peak_acceleration_share_p95']:.0f} % / "
                     f"{100 * row['peak_acceleration_share']:.0f} % |")
        print(table[-1], flush=True)
        C.write_json("observer_study_partial.json", dict(rows=rows))  # a cut-short run keeps these
    mach = C.machine()
    md = (f"{args.n} random scenarios (seed {args.seed}) as in the closed-loop fleet study, "
          "replanning with the payload estimate; residual sway over the quintic's. C MuJoCo on "
          f"{mach['cpu']}, {(time.perf_counter() - began) / 60:.0f} min in all.\n\n"
          "| observer | p50 | p95 | worst | diverged | peak command acceleration / limit, "
          "p95 / worst |\n|---|---|---|---|---|---|\n"
          + "\n".join(table) + "\n")
    C.write_json("observer_study.json", dict(n=args.n, seed=args.seed, rows=rows,
                                             payload=mass, bandwidth=bandwidth, machine=mach))
    C.write_text("observer_study.md", md)
    print(md)


if __name__ == "__main__":
    main()
