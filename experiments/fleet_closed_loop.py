"""Open loop, robust, feedback and replanning against input shaping, in MuJoCo, over a fleet.

Random scenarios (`jaxdp.random_scenarios`: the sweep's maneuvers, tf and initial sway), each
with a payload drawn uniform in 250-1500 kg that no plan is told and servo bandwidths drawn
uniform in 2-8 Hz; the sway sensed at 60 Hz with 0.1 deg (and 0.1 deg/s) of noise, one sample
late. Every method runs through the same path (`jaxdp.simulator.controlled`: C MuJoCo or MJX, the
physical hinge, servo-aware 60 Hz commands corrected online on the controller's model of a
495 kg payload, gravity feed-forward) and is judged by its residual sway over the quintic's in
the same scenario:

* the quintic; the best of ZV, ZVD and EI shaping at the same tf (where the shaper fits);
  two-mode ZVD at its longer tf (the quintic's plus the shaper's); all designed on the sway
  modes at the goal for 875 kg, the middle of the range;
* the nominal DP plan (iterated, N = 350, for 495 kg) open loop; the robust plan for
  250-1500 kg (5 Gauss-Lobatto samples) open loop;
* TV-LQR feedback along the nominal plan; replanning at every tick on the plan's payload and
  with the payload estimated from the sway (`jaxdp.control.replanning`).

Reported: p50, p95 and the worst ratio per method, and a figure of the ratio against the
payload for maneuver B (servos at 4 Hz, no noise draw beyond the seed) with every method.

Writes results/fleet_closed_loop.json and .md and figures/fleet_closed_loop_B.png (with
--sim mjx: fleet_closed_loop_mjx.*); about 25 minutes for 100 scenarios on the 2-core CPU in C
MuJoCo (the replanning runs dominate). On a GPU (`experiments/gpu/fleet_closed_loop_mjx.sh`)
each method is one MJX run of the whole fleet (`execute_controller(sim="mjx")`).

    python experiments/fleet_closed_loop.py [--n 100] [--seed 0] [--sim mjx --n 1000]
"""

from __future__ import annotations

import argparse
import time
from typing import NamedTuple

import _common as C

from jaxdp.control import EstimatorConfig, ReplanConfig, Sensor, controller_spec
from jaxdp.planning import shaping
from jaxdp.simulator.controlled import ControlCases, execute_controller
from jaxdp.simulator.servo import ServoGains, servo_gains, servo_model

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

RANGE = (250.0, 1500.0)
N = 350
METHODS = ("quintic", "shaper at equal tf (best)", "ZVD, extended tf", "nominal plan",
           "robust plan", "feedback", "replanning, plan's payload",
           "replanning with payload estimate")


class Fleet(NamedTuple):
    """The study's random scenarios: maneuvers, the payload [kg] and servo bandwidth [Hz] no
    plan is told, and the sensor-noise keys, one each."""

    maneuvers: object
    mass: object
    bandwidth: object
    keys: object


def draw_fleet(n: int, seed: int, params) -> Fleet:
    """`n` scenarios of `seed`, drawn in the order every fleet study shares (so that the same
    seed gives the same cases in each)."""
    rng = np.random.default_rng(seed)
    fleet = jaxdp.random_scenarios(n, seed=seed, params=params)
    mass = rng.uniform(*RANGE, size=n)
    bandwidth = rng.uniform(2.0, 8.0, size=n)
    keys = jax.random.split(jax.random.key(seed), n)
    return Fleet(fleet.maneuver, mass, bandwidth, keys)


def servo_gain_arrays(model, maneuvers, bandwidth):
    """(kp, kv), each (B, ...): every case's servo gains for its bandwidth, tuned at its
    start."""
    x0 = np.asarray(jax.vmap(C.initial_state)(maneuvers))
    gains = [servo_gains(model, x0[b], ServoGains((float(w),) * 4))
             for b, w in enumerate(bandwidth)]
    return np.stack([g[0] for g in gains]), np.stack([g[1] for g in gains])


def _plans(maneuvers, params, robust=True):
    """The quintic's inputs, nominal and robust plans (B, N, 4); robust None unless asked."""
    config = jaxdp.PlannerConfig(steps=N)
    nominal = jax.jit(jax.vmap(lambda m: jaxdp.plan(m, params, config).us))(maneuvers)
    if robust:
        samples = jaxdp.parameter_range(params, count=5, placement="lobatto", m=RANGE)
        robust = jax.jit(jax.vmap(lambda m: jaxdp.plan_robust(m, samples, config).us))(
            maneuvers)
    else:
        robust = None
    quintic = jax.vmap(lambda m: jaxdp.plan_quintic(m, params, N)[0])(maneuvers)
    return quintic, nominal, robust


def _modes(maneuvers, params):
    """Every case's sway modes at its goal, for the middle of the payload range."""
    design = params._replace(m=0.5 * sum(RANGE))
    return [shaping.sway_modes(qf, design) for qf in np.asarray(maneuvers.qf)]


def _shaped(maneuvers, modes, kind, timing):
    """Shaped quintics (B, N, 4) and their tf, or None where the shaper does not fit."""
    B = maneuvers.tf.shape[0]
    us, tfs, ok = [], [], []
    for b in range(B):
        m = jax.tree.map(lambda a: a[b], maneuvers)
        shaper = shaping.design(kind, modes[b])
        try:
            u, tf = shaping.shaped_quintic(m, shaper, N, timing)
            us.append(np.asarray(u)), tfs.append(float(tf)), ok.append(True)
        except jaxdp.SettingError:  # longer than tf in same-tf timing
            us.append(np.zeros((N, 4))), tfs.append(float(m.tf)), ok.append(False)
    return jnp.asarray(np.stack(us)), np.asarray(tfs), np.asarray(ok)


SIM = {"sim": "mujoco"}  # the simulator, set by --sim


def _run(model, kind, us, maneuvers, plan_params, mass, kp, kv, keys, sensor, replan=None,
         mode="linear"):
    """Every case's residual sway (the larger angle) and diverged flag."""
    out = _execute(model, kind, us, maneuvers, plan_params, mass, kp, kv, keys, sensor, replan,
                   mode)
    return out.residual_sway.max(axis=1), out.diverged


def _execute(model, kind, us, maneuvers, plan_params, mass, kp, kv, keys, sensor,
             replan=None, mode="linear"):
    """The whole `ControlledExecution` of one method over the cases (`mode`: the servo
    command between 60 Hz samples, `jaxdp.simulator.command`)."""
    spec = controller_spec(kind, sensor, replan=replan or ReplanConfig())
    B = mass.shape[0]
    cases = ControlCases(maneuvers, us, plan_params, mass, np.full(B, float(plan_params.b5)),
                         np.full(B, float(plan_params.b6)), kp, kv, keys)
    if SIM["sim"] == "mjx":
        progress = True
    else:
        def progress(i, n):
            if i % 120 == 0:
                C.log(f"  {kind}: {i}/{n} ticks")
    start = time.perf_counter()
    out = execute_controller(model, spec, cases, sensor, progress=progress, sim=SIM["sim"],
                             chunk_size=SIM.get("chunk", 1024), mode=mode)
    C.log(f"  {kind}: {B} cases in {time.perf_counter() - start:.1f} s")
    return out


def _all_methods(model, maneuvers, params, mass, bandwidth, keys, sensor):
    """Residual sway over the quintic's per method (dict of (B,) arrays, NaN where a shaper
    does not fit), and the diverged flags: every method one batch of all the cases."""
    kp, kv = servo_gain_arrays(model, maneuvers, bandwidth)
    quintic, nominal, robust = _plans(maneuvers, params)
    C.log("plans made")
    estimating = ReplanConfig(estimator=EstimatorConfig(*RANGE))
    # the most telling first (a run cut short keeps them: --sim mjx writes each as it is done)
    runs = {"quintic": ("open-loop", quintic, maneuvers, None),
            "replanning with payload estimate": ("mpc", nominal, maneuvers, estimating),
            "robust plan": ("open-loop", robust, maneuvers, None),
            "feedback": ("feedback", nominal, maneuvers, None),
            "nominal plan": ("open-loop", nominal, maneuvers, None),
            "replanning, plan's payload": ("mpc", nominal, maneuvers,
                                           estimating._replace(estimate=False))}
    fits = {}
    modes = _modes(maneuvers, params)
    for kind in shaping.SHAPERS:
        us, tf, ok = _shaped(maneuvers, modes, kind, "same-tf")
        runs[f"{kind} at equal tf"] = ("open-loop", us, maneuvers, None)
        fits[f"{kind} at equal tf"] = ok
    us, tf, _ = _shaped(maneuvers, modes, "zvd", "extended")
    runs["ZVD, extended tf"] = ("open-loop", us, maneuvers._replace(tf=jnp.asarray(tf)), None)
    sway, diverged = {}, {}
    for label, (kind, us, mans, replan) in runs.items():
        C.log(label)
        sway[label], diverged[label] = _run(model, kind, us, mans, params, mass, kp, kv, keys,
                                            sensor, replan)
        if SIM.get("partial"):  # what is done so far, should the run be cut short
            C.write_json(SIM["partial"], dict(payload=mass, bandwidth=bandwidth,
                                              residual_sway=sway, diverged=diverged))
    ratio = {k: v / sway["quintic"] for k, v in sway.items()}
    for k, ok in fits.items():
        ratio[k] = np.where(ok, ratio[k], np.nan)
    return ratio, diverged


def _subset(ratio, diverged, index):
    """The cases `index` of every method, and the best shaper at equal tf over them (by p95)."""
    ratio = {k: v[index] for k, v in ratio.items()}
    diverged = {k: v[index] for k, v in diverged.items()}
    shaped = [f"{k} at equal tf" for k in shaping.SHAPERS]
    p95 = {k: np.nanpercentile(ratio[k], 95) if np.any(np.isfinite(ratio[k])) else np.inf
           for k in shaped}
    best = min(shaped, key=p95.get)
    ratio["shaper at equal tf (best)"] = ratio[best]
    diverged["shaper at equal tf (best)"] = diverged[best]
    return ratio, diverged, best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100, help="random scenarios (default 100)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sim", default="mujoco", choices=("mujoco", "mjx"),
                    help="C MuJoCo on the CPU (default) or MJX (a GPU)")
    ap.add_argument("--chunk", type=int, default=1024, help="MJX: cases a compiled call")
    args = ap.parse_args()
    partial = None if args.sim == "mujoco" else f"fleet_closed_loop_{args.sim}_partial.json"
    SIM.update(sim=args.sim, chunk=args.chunk, partial=partial)
    began = time.perf_counter()
    params = jaxdp.CraneParams().with_hinge("physical")
    model = servo_model(params)
    sensor = Sensor()
    fleet = draw_fleet(args.n, args.seed, params)
    mass, bandwidth, keys = fleet.mass, fleet.bandwidth, fleet.keys
    # One maneuver, every method, against the payload (4 Hz servos), in the same batch as the
    # fleet (one compiled run a method in MJX).
    masses = np.array([250.0, 350.0, 495.0, 700.0, 900.0, 1200.0, 1500.0])
    B = masses.size
    b = jaxdp.maneuver("B")
    mans = jax.tree.map(lambda f, one: jnp.concatenate([f, jnp.stack([one] * B)]),
                        fleet.maneuvers, b)
    all_keys = jnp.concatenate([keys, jax.random.split(jax.random.key(1), B)])
    ratio, diverged = _all_methods(model, mans, params, np.concatenate([mass, masses]),
                                   np.concatenate([bandwidth, np.full(B, 4.0)]), all_keys,
                                   sensor)
    fleet_cases = np.arange(args.n)
    curve, _, best_b = _subset(ratio, diverged, args.n + np.arange(B))
    ratio, diverged, best = _subset(ratio, diverged, fleet_cases)
    rows, table = [], []
    for k in METHODS:
        r = ratio[k]
        fin = r[np.isfinite(r)]
        row = dict(method=k, cases=int(fin.size), p50=float(np.percentile(fin, 50)),
                   p95=float(np.percentile(fin, 95)), worst=float(fin.max()),
                   diverged=int(diverged[k].sum()))
        if k == "shaper at equal tf (best)":
            row["shaper"] = best
        rows.append(row)
        name = f"{k} ({best.split()[0].upper()})" if k.startswith("shaper") else k
        table.append(f"| {name} | {row['cases']} | {100 * row['p50']:.3g} % | "
                     f"{100 * row['p95']:.3g} % | {100 * row['worst']:.3g} % |")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for k in METHODS[1:]:
        label = f"{k} ({best_b.split()[0].upper()})" if k.startswith("shaper") else k
        ax.semilogy(masses, 100 * np.asarray(curve[k]), "o-", label=label)
    ax.axvline(495.0, color="0.6", lw=0.8)
    ax.set_xlabel("actual payload [kg] (plans made for 495 kg)")
    ax.set_ylabel("residual sway / quintic's [%]")
    ax.set_title("Maneuver B in MuJoCo, 4 Hz servos, 0.1 deg sensor noise")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    name = "fleet_closed_loop" + ("" if args.sim == "mujoco" else f"_{args.sim}")
    C.savefig(fig, C.FIGURES / f"{name}_B.png")

    mach = C.machine()
    seconds = time.perf_counter() - began
    where = (f"C MuJoCo on {mach['cpu']}" if args.sim == "mujoco"
             else f"MJX in float64 on {mach['devices'][0]}")
    md = (f"{args.n} random scenarios (seed {args.seed}), payload uniform in 250-1500 kg unknown "
          f"to the plans, servo bandwidth uniform in 2-8 Hz, sway sensed at 60 Hz with 0.1 deg "
          f"of noise one sample late; servo-aware 60 Hz commands; residual sway over the "
          f"quintic's in the same scenario. {where}, {seconds / 60:.0f} min in all.\n\n"
          "| method | scenarios | p50 | p95 | worst |\n|---|---|---|---|---|\n"
          + "\n".join(table) + "\n\nManeuver B, 4 Hz servos, against the payload:\n\n"
          "| method | " + " | ".join(f"{m:g} kg" for m in masses) + " |\n|---|"
          + "---|" * B + "\n" + "\n".join(
              f"| {k} | " + " | ".join(f"{100 * v:.2g} %" for v in curve[k]) + " |"
              for k in METHODS[1:]) + "\n")
    C.write_json(f"{name}.json", dict(
        n=args.n, seed=args.seed, sim=args.sim, seconds=seconds, rows=rows,
        payloads_B=masses.tolist(),
        curve_B={k: np.asarray(v).tolist() for k, v in curve.items()}, machine=mach))
    C.write_text(f"{name}.md", md)
    print(md)


if __name__ == "__main__":
    main()
