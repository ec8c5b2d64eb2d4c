"""``jaxdp evaluate``: plan one maneuver and execute it and the quintic in the MuJoCo simulator.

The DP plan and the quintic become 60 Hz servo commands (`jaxdp.simulator.feedforward`) and
run on the MuJoCo forwarder's position servos (`jaxdp.simulator.evaluate_plans`); the
residual sway is measured in the simulator (the paper's Section IV-B/C check).
"""

from __future__ import annotations

import argparse
import json
import os
import time

from .. import units
from ..control.kinds import CONTROLLERS
from ..metrics import HOLD_TIME
from ..model import state
from ..simulator.model import INSTALL_HINT
from ..validation import SettingError
from . import args as cli_args
from .plan import plan_summary, setup, shaped_baseline
from .report import (
    EXIT_FAILED,
    EXIT_NOT_OK,
    PlanFailed,
    emit,
    error,
    files_line,
    finite_or_none,
    notice,
    row,
    verdict_line,
)

__all__ = ["add_parser", "run", "format_evaluate_table", "MUJOCO_MISSING"]

#: The error when MuJoCo is not installed.
MUJOCO_MISSING = f"jaxdp evaluate needs MuJoCo: {INSTALL_HINT}"

EPILOG = """\
The DP plan and the quintic get the same kind of command (--command), so the
ratio compares plans. Residual sway = max |th5|, |th6| in the simulator over
[tf, tf + 6 s]. With --hinge physical (default) the DP plans on the simulator's
hinge damping; the paper's damping form is --hinge paper.

output (unless --no-files), in --out DIR:
  command.csv          the 60 Hz joint positions commanded for the DP plan
                       (time_s, th1_deg, th2_deg, th3_deg, d4_m)
  command_quintic.csv  the same for the quintic
  simulation.npz       t, x_dp, x_quintic (simulated states, eq. 23, every 10 ms),
                       samples_t, samples_q_dp, samples_q_quintic, us, quintic_us
  simulation.csv       t_s, then th1_deg..d4_m, th5_deg, th6_deg of both runs
  sway_joints.png      simulated sway and joints, quintic vs DP
  summary.json         the JSON summary (also --json FILE, '-' = stdout)

JSON keys: residual_sway_deg {quintic: [th5, th6], dp: [th5, th6]} measured in
  the simulator, ratio, equations {residual_sway_deg, ratio} (the same plans on
  jaxdp's equations), diverged {quintic, dp}, sim, command_kind,
  interpolation, hinge, servo {bandwidth_hz, damping_ratio, timestep_s,
  rate_hz}, payload_mass_kg, simulate_seconds, and the keys of jaxdp plan's
  JSON for the plan itself (plan_seconds, method, steps, tf_s, maneuver, ...).

With --controller the DP plan runs through a controller at 60 Hz on sway
sensed in the simulator (--sensor-noise, --latency): open-loop, feedback
(TV-LQR along the plan) or mpc (replanning every tick with the payload
estimated from the sway); the quintic, and the shaped quintic of --shaper,
run open loop through the same command path (--command servo-aware corrects
each sample online, plain sends the motion as it is). --payload-actual KG
sets the simulated payload, --payload-range LO HI plans robustly and bounds
the mpc's estimate. JSON adds controller {kind, sensor_noise_deg, ...,
payload_estimate_kg} and shaper {residual_sway_deg, ratio, tf_s}.

The verdict (ok, verdict {...}) judges what the simulator measured: the DP
plan within the actuator limits, the joint ranges and the goal tolerance on the
equations, and its residual sway in the simulator within the tolerance (0.5
deg).

exit codes: 0 the DP plan's result is ok; 3 it is finite and written but not
  ok (verdict.reasons); 1 a plan that is not finite or a simulation that
  diverged; 2 bad input.

example: jaxdp evaluate --maneuver B --json -
"""



def add_parser(sub) -> None:
    from ..simulator.execute import SIMULATORS
    from ..simulator.feedforward import COMMANDS

    e = sub.add_parser(
        "evaluate",
        help="plan one maneuver and execute it and the quintic in the MuJoCo simulator",
        description="Plan one maneuver by DP (as `jaxdp plan`), turn the DP plan and the "
        "quintic into 60 Hz joint-position commands, execute both on position servos of the "
        "MuJoCo forwarder model (physical hinge, 1 ms physics) and report the residual sway "
        "measured in the simulator (the paper's Section IV-B/C check).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cli_args.add_maneuver_arguments(e)
    cli_args.add_planner_arguments(e)
    cli_args.add_output_arguments(e, "out/evaluate_<MANEUVER>_<METHOD>")
    cli_args.add_dtype_argument(e)

    e.add_argument(
        "--sim",
        default="mujoco",
        choices=SIMULATORS,
        help="mujoco: C MuJoCo on the CPU (default); mjx: MuJoCo MJX under JAX (GPU; slow "
        "on a CPU, where it compiles for about 20 s and steps about 100 times slower)",
    )
    e.add_argument(
        "--command",
        default="servo-aware",
        choices=COMMANDS,
        help="how a plan becomes 60 Hz samples: plain (the paper's: the planned positions), "
        "servo-aware (default: corrected through the servo and the machine's inverse "
        "dynamics), ilc (servo-aware, then learning iterations on the simulator)",
    )
    e.add_argument(
        "--interpolation",
        default="linear",
        choices=("linear", "cubic", "hold"),
        help="between 60 Hz samples: linear (default), cubic (through both samples' "
        "positions and rates, so the rate reference has no step at each sample) or hold "
        "(zero-order hold)",
    )
    e.add_argument(
        "--hinge",
        default="physical",
        choices=("physical", "paper"),
        help="the damping model the DP plans on: physical (default; the simulator's hinge, "
        "hinge_coupling = 1) or paper (eq. 10 as printed; the plan then meets a model it did "
        "not assume)",
    )
    e.add_argument(
        "--bandwidth",
        type=float,
        default=4.0,
        help="servo bandwidth [Hz] of all four joints, > 0 (default 4, critically damped)",
    )
    e.add_argument(
        "--payload", "--payload-actual",
        dest="payload",
        type=float,
        default=None,
        help="simulated payload mass m [kg] (grapple and logs), > 0 (default Table I's "
        "495); the plan keeps assuming 495 (or --payload-range)",
    )
    cli_args.add_robust_arguments(e)
    cli_args.add_shaper_arguments(e)
    g = e.add_argument_group("closed loop (a controller on measured sway)")
    g.add_argument("--controller", default=None, choices=CONTROLLERS,
                   help="run the plan through a controller at 60 Hz on the simulator's sensed "
                   "sway: open-loop (the plan as planned), feedback (TV-LQR along the plan), "
                   "mpc (replanning at every tick with the payload estimated from the sway, "
                   "over --payload-range or 250-1500 kg); the quintic (and the shaper) run open "
                   "loop through the same command path. Without it: the offline command of "
                   "--command")
    g.add_argument("--sensor-noise", type=float, default=0.1,
                   help="--controller: sensor noise [deg] on th5, th6 (and deg/s on their "
                   "rates), >= 0 (default 0.1)")
    g.add_argument("--latency", type=int, default=1,
                   help="--controller: the controller uses the sample this many 60 Hz ticks "
                   "old, >= 0 (default 1)")
    g.add_argument("--seed", type=int, default=0, help="--controller: sensor-noise seed")
    e.set_defaults(func=run)


def run(args) -> int:
    from ..model.params import check_payload
    from ..simulator.servo import ServoGains

    gains = ServoGains(bandwidth_hz=(args.bandwidth,) * 4).validate()
    if args.payload is not None:
        check_payload(args.payload)
    name, m, params, config, custom = setup(args, "evaluate")
    samples = cli_args.robust_samples(args, params.with_hinge(args.hinge))
    sensor = _sensor(args)
    shaped = None
    if args.shaper is not None:
        if args.controller is None:
            raise SettingError("--shaper", "--shaper needs --controller (the shaped quintic "
                               "runs through the controller's command path)")
        shaped = shaped_baseline(m, params, config.steps, args.shaper, args.shaper_timing,
                                 args.payload_range)
    if args.controller is not None and args.command == "ilc":
        raise SettingError("--command", "--command ilc needs a repeated maneuver; with "
                           "--controller use servo-aware or plain")
    if samples is not None and args.controller is None:
        raise SettingError("--payload-range", "--payload-range needs --controller (the "
                           "robust plan runs through the controller's command path)")
    try:
        import mujoco  # noqa: F401
    except ImportError:
        error(MUJOCO_MISSING)
        return EXIT_FAILED
    import numpy as np

    from ..simulator.evaluate import evaluate_plans

    plan_params = params.with_hinge(args.hinge)
    notice(args, f"jaxdp evaluate: maneuver {name}, {config.method}, N = {config.steps}: "
           "compiling the planner and the check on first use")
    try:
        summary, arrays = plan_summary(name, m, plan_params, config, custom,
                                       cache=args.compile_cache, samples=samples,
                                       form=args.robust_form, payload_range=args.payload_range)
    except PlanFailed as e:
        error(str(e))
        return EXIT_FAILED
    sim_params = params if args.payload is None else params._replace(m=args.payload)
    if args.controller is not None:
        return _run_controlled(args, name, m, plan_params, sim_params, config, summary, arrays,
                               gains, sensor, shaped)
    t0 = time.perf_counter()
    sim = evaluate_plans(
        {"quintic": arrays["quintic_us"], "dp": arrays["us"]},
        m,
        sim_params,
        sim=args.sim,
        command=args.command,
        mode=args.interpolation,
        gains=gains,
        hold=HOLD_TIME,
    )
    sim_seconds = time.perf_counter() - t0
    equations = {"residual_sway_deg": summary["residual_sway_deg"], "ratio": summary["ratio"]}
    res = np.degrees(sim.residual_sway)
    residual = {"quintic": res[0].tolist(), "dp": res[1].tolist()}
    summary.update(
        command="evaluate",
        residual_sway_deg=residual,
        ratio=[finite_or_none(d / q) if q > 0 else None for d, q in zip(res[1], res[0])],
        equations=equations,
        diverged={"quintic": bool(sim.diverged[0]), "dp": bool(sim.diverged[1])},
        sim=args.sim,
        command_kind=args.command,
        interpolation=args.interpolation,
        hinge=args.hinge,
        servo={"bandwidth_hz": list(gains.bandwidth_hz), "damping_ratio": list(gains.damping_ratio),
               "timestep_s": 1e-3, "rate_hz": 60.0},
        payload_mass_kg=float(sim_params.m),
        simulate_seconds=sim_seconds,
    )
    summary["units"]["residual_sway_deg"] = "deg (th5, th6), measured in the simulator"
    simulated_verdict(summary)
    if sim.diverged.any() or not np.all(np.isfinite(res)):
        error(f"the simulation diverged (quintic {bool(sim.diverged[0])}, dp "
              f"{bool(sim.diverged[1])}); try a lower --bandwidth")
        return EXIT_FAILED
    if not args.no_files:
        outdir = args.out or os.path.join("out", f"evaluate_{name}_{config.method}")
        summary["files"] = write_sim_files(outdir, m, summary, arrays, sim)
    return _emit_judged(args, summary)


def _emit_judged(args, summary: dict) -> int:
    """The summary (its verdict judged on the simulator: `simulated_verdict`) emitted, and the
    exit code."""
    code = emit(args, summary, format_evaluate_table)
    return code if summary["ok"] else EXIT_NOT_OK


def simulated_verdict(summary: dict) -> dict:
    """`summary` with its verdict judged on the simulator: the plan's verdict on the equations
    (limits, goal; `verdict.equations_ok`), and the residual sway measured in the simulator
    within the tolerance (`verdict.simulated_residual_sway_ok`; the equations' residual is
    then not part of the verdict)."""
    from ..limits import CONSTRAINT_NAMES, RESIDUAL_SWAY

    v = summary["verdict"]
    bound = summary["limits"]["residual_sway_deg"]
    sim_ok = bool(max(summary["residual_sway_deg"]["dp"]) <= bound)
    reasons = [r for r in v["reasons"] if r not in CONSTRAINT_NAMES[RESIDUAL_SWAY]]
    if not sim_ok:
        reasons.append("residual sway in the simulator")
    v.update(equations_ok=v["ok"], simulated_residual_sway_ok=sim_ok, reasons=reasons,
             ok=bool(v["finite"] and v["feasible"] and v["sway_ok"] and v["terminal_error_ok"]
                     and sim_ok))
    summary["ok"] = v["ok"]
    return summary


def _sensor(args):
    from ..control import Sensor

    return Sensor(noise_deg=args.sensor_noise, noise_rate_deg_s=args.sensor_noise,
                  latency=args.latency).validate()


def _run_controlled(args, name, m, plan_params, sim_params, config, summary, arrays, gains,
                    sensor, shaped) -> int:
    """--controller: the plan through the controller, the quintic (and the shaped quintic) open
    loop, all on the simulator's sensed sway (`jaxdp.simulator.controlled`)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ..control import EstimatorConfig, ReplanConfig, controller_spec
    from ..model.maneuvers import initial_state
    from ..simulator.controlled import ControlCases, execute_controller
    from ..simulator.evaluate import SimulatedPlans
    from ..simulator.servo import servo_gains, servo_model

    lo, hi = args.payload_range if args.payload_range is not None else (250.0, 1500.0)
    replan = ReplanConfig(estimator=EstimatorConfig(low=lo, high=hi) if lo < hi
                          else EstimatorConfig())
    model = servo_model(sim_params)
    x0 = np.asarray(initial_state(m), float)
    kp, kv = servo_gains(model, x0, gains)
    key = jax.random.key(args.seed)
    runs = {"quintic": ("open-loop", arrays["quintic_us"], m),
            "dp": (args.controller, arrays["us"], m)}
    if shaped is not None:
        runs["shaper"] = ("open-loop", np.asarray(shaped["us"]), m._replace(tf=shaped["tf"]))
    results = {}
    t0 = time.perf_counter()
    for label, (kind, us, maneuver) in runs.items():
        notice(args, f"jaxdp evaluate: {label} ({kind}) in {args.sim}")
        us = jnp.asarray(us)
        one = lambda v: jax.tree.map(lambda a: jnp.asarray(a)[None], v)
        cases = ControlCases(one(maneuver), us[None], plan_params,
                             np.array([float(sim_params.m)]), np.array([float(sim_params.b5)]),
                             np.array([float(sim_params.b6)]), kp[None], kv[None], key[None])
        spec = controller_spec(kind, sensor, replan=replan)
        results[label] = execute_controller(model, spec, cases, sensor, HOLD_TIME,
                                            command=args.command, sim=args.sim,
                                            mode=args.interpolation)
    sim_seconds = time.perf_counter() - t0
    res = {k: np.degrees(r.residual_sway[0]) for k, r in results.items()}
    q = res["quintic"]
    ratio = lambda v: [finite_or_none(d / b) if b > 0 else None for d, b in zip(v, q)]
    equations = {"residual_sway_deg": summary["residual_sway_deg"], "ratio": summary["ratio"]}
    controller = {"kind": args.controller, "sensor_noise_deg": sensor.noise_deg,
                  "sensor_noise_deg_s": sensor.noise_rate_deg_s, "latency_ticks": sensor.latency,
                  "rate_hz": sensor.rate_hz, "seed": args.seed}
    dp_info = results["dp"].info
    if args.controller == "mpc":
        controller.update(payload_estimate_kg=float(dp_info["mass"][0, -1]),
                          estimator_range_kg=[lo, hi])
    diverged = {k: bool(r.diverged[0]) for k, r in results.items()}
    summary.update(
        command="evaluate", residual_sway_deg={"quintic": q.tolist(), "dp": res["dp"].tolist()},
        ratio=ratio(res["dp"]), equations=equations, diverged=diverged, sim=args.sim,
        command_kind=args.command, interpolation=args.interpolation, hinge=args.hinge,
        servo={"bandwidth_hz": list(gains.bandwidth_hz),
               "damping_ratio": list(gains.damping_ratio), "timestep_s": 1e-3, "rate_hz": 60.0},
        payload_mass_kg=float(sim_params.m), simulate_seconds=sim_seconds, controller=controller)
    if shaped is not None:
        summary["shaper"] = {"kind": shaped["kind"], "timing": shaped["timing"],
                             "design_payload_kg": shaped["design_payload_kg"],
                             "tf_s": float(shaped["tf"]), "shaper_s": shaped["shaper_seconds"],
                             "residual_sway_deg": res["shaper"].tolist(),
                             "ratio": ratio(res["shaper"])}
    summary["units"]["residual_sway_deg"] = "deg (th5, th6), measured in the simulator"
    simulated_verdict(summary)
    if any(diverged.values()) or not all(np.all(np.isfinite(v)) for v in res.values()):
        error(f"the simulation diverged ({diverged}); try a lower --bandwidth")
        return EXIT_FAILED
    if not args.no_files:
        outdir = args.out or os.path.join("out", f"evaluate_{name}_{config.method}_"
                                          f"{args.controller}")
        qr, dr = results["quintic"], results["dp"]
        ticks = np.arange(dr.command.shape[1]) / sensor.rate_hz
        n = min(qr.command.shape[1], dr.command.shape[1])
        sim = SimulatedPlans(("quintic", "dp"), dr.t, np.stack([qr.x[0], dr.x[0]]), ticks[:n],
                             np.stack([qr.command[0, :n, :4], dr.command[0, :n, :4]]),
                             np.stack([qr.command[0, :n, 4:], dr.command[0, :n, 4:]]),
                             np.stack([qr.residual_sway[0], dr.residual_sway[0]]),
                             np.array([diverged["quintic"], diverged["dp"]]))
        summary["files"] = write_sim_files(outdir, m, summary, arrays, sim)
    return _emit_judged(args, summary)


def write_sim_files(outdir: str, m, summary: dict, arrays: dict, sim) -> dict:
    import numpy as np

    from .. import io, plotting
    from ..simulator.command import CommandedTrajectory, write_command_csv

    os.makedirs(outdir, exist_ok=True)
    files = {}
    for i, label in enumerate(sim.labels):
        path = os.path.join(outdir, "command.csv" if label == "dp" else f"command_{label}.csv")
        write_command_csv(
            path, CommandedTrajectory(sim.samples_t, sim.samples_q[i], sim.samples_qd[i])
        )
        files["command_csv" if label == "dp" else f"command_{label}_csv"] = path
    npz = os.path.join(outdir, "simulation.npz")
    io.write_npz_atomic(
        npz,
        t=sim.t,
        x_dp=sim.x[1],
        x_quintic=sim.x[0],
        samples_t=sim.samples_t,
        samples_q_dp=sim.samples_q[1],
        samples_q_quintic=sim.samples_q[0],
        us=arrays["us"],
        quintic_us=arrays["quintic_us"],
        info=json.dumps({k: v for k, v in summary.items() if k != "files"}),
    )
    csv_path = os.path.join(outdir, "simulation.csv")
    names = units.joint_keys("position") + units.sway_keys()
    cols = ["t_s"] + [f"{lab}_{n}" for lab in ("quintic", "dp") for n in names]
    table = np.column_stack(
        [sim.t] + [np.column_stack([state.joints(sim.x[i]) * units.joint_scale(),
                                    state.sway_angles(sim.x[i]) * units.DEG_PER_RAD])
                   for i in range(2)]
    )
    io.write_atomic(csv_path, lambda f: np.savetxt(f, table, delimiter=",",
                                                   header=",".join(cols), comments="",
                                                   fmt="%.10g"))
    r = summary["residual_sway_deg"]
    png = os.path.join(outdir, "sway_joints.png")
    title = (
        f"Maneuver {summary['maneuver']['name']} in MuJoCo ({summary['sim']}, "
        f"{summary['command_kind']} 60 Hz command, {summary['interpolation']}): "
        f"{summary['method']} DP vs quintic\nresidual sway th5 / th6 after tf: quintic "
        f"{r['quintic'][0]:.3g} / {r['quintic'][1]:.3g} deg, DP {r['dp'][0]:.2g} / "
        f"{r['dp'][1]:.2g} deg"
    )
    tf = summary["tf_s"]
    plotting.plot_plan(
        sim.t,
        {"quintic (5OP)": sim.x[0], f"DP ({summary['method']})": sim.x[1]},
        tf,
        png,
        sway_t_end=tf + HOLD_TIME,
        joints_t_end=tf * 1.2,
        title=title,
    )
    files.update(npz=npz, csv=csv_path, png=png, summary=os.path.join(outdir, "summary.json"))
    return files


def format_evaluate_table(summary: dict) -> str:
    """The human-readable table of an ``evaluate`` summary."""
    s = summary
    r, e = s["residual_sway_deg"], s["equations"]["residual_sway_deg"]
    lines = [
        f"jaxdp evaluate: maneuver {s['maneuver']['name']}, method {s['method']} "
        f"(N = {s['steps']}, tf = {s['tf_s']:g} s, planned on the {s['hinge']} hinge), "
        f"{s['sim']} simulator, {s['command_kind']} 60 Hz command ({s['interpolation']}), "
        f"servos {s['servo']['bandwidth_hz'][0]:g} Hz, payload {s['payload_mass_kg']:g} kg",
        f"{'':<40}{'quintic':>12} {'dp':>12} {'dp/quintic':>12}",
    ]
    for i, name in enumerate(("th5", "th6")):
        lines.append(row(f"simulator: residual sway {name} [deg]", r["quintic"][i], r["dp"][i],
                          True, width=40))
    for i, name in enumerate(("th5", "th6")):
        lines.append(row(f"equations: residual sway {name} [deg]", e["quintic"][i], e["dp"][i],
                          True, width=40))
    if "controller" in s:
        c = s["controller"]
        est = (f", payload estimate {c['payload_estimate_kg']:.0f} kg"
               if "payload_estimate_kg" in c else "")
        lines.append(f"controller: {c['kind']} on sway sensed at {c['rate_hz']:g} Hz, "
                     f"{c['sensor_noise_deg']:g} deg noise, {c['latency_ticks']} tick(s) "
                     f"late{est}")
    if "shaper" in s:
        b = s["shaper"]
        lines.append(row(f"{b['kind'].upper()} shaper (tf {b['tf_s']:.2f} s): residual [deg]",
                         r["quintic"][0], b["residual_sway_deg"][0], True, width=40))
    lines.append(verdict_line(s["verdict"]))
    lines.append(
        f"time: plan {s['plan_seconds']:.4f} s (jitted), simulate {s['simulate_seconds']:.2f} s "
        "(both plans, command design included)"
    )
    return "\n".join(lines + files_line(s))
