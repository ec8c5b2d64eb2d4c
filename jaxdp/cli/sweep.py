"""``jaxdp sweep``: plan a batch of seeded random maneuvers (optionally evaluate them in the
simulator), written chunk by chunk and resumable (`jaxdp.fleet.run_sweep`)."""

from __future__ import annotations

import argparse
import os
import sys

from . import args as cli_args
from .report import emit, files_line, notice
from .resumable import run_resumable
from .sweep_cycles import CYCLE_ONLY, MANEUVER_ONLY, SIZED_BY_KIND, check_flags, run_cycles

__all__ = ["add_parser", "run", "run_resumable", "format_sweep_table", "settings_from_args"]

EPILOG = """\
output, in --out DIR (rerun the same command on it to resume an interrupted sweep):
  meta.json        the settings (a rerun with other settings is refused)
  chunks/          chunk_NNNNNN.npz, each written whole when its chunk is done
  results.npz      scenarios (q0, qf, tf, sway0, payload_mass) and per-case results
                   (residual_sway, quintic_residual_sway, ratio, status, ...)
  summary.json     the summary (also --json FILE)
  histograms.png   distribution of the residual-sway ratios
with --cycles (resumable the same way):
  cycle_chunks/    meta.json (the settings), paths/ and plans/ (a chunk file each)
  cycles.csv       one row per case (with --evaluate mujoco also the sim_* columns)
  cycles.npz       the same arrays, with each failure's detail
  summary.json     the summary (also --json FILE)

A case is ok when its plan is finite, within the actuator limits, reaches the
goal (1e-3 rad or m) and leaves at most --tolerance-deg of residual sway on the
equations; a failure is a case that is not ok, counted by its first reason
(invalid input, plan not finite, simulation not finite, residual sway above
tolerance, goal missed, limits exceeded; limits_exceeded_quintic_too counts the
cases whose tf is too short even for the quintic). Whether the optimizer
converged is reported beside it (not_converged, not_converged_but_ok).

JSON keys: n, ok, failures, failure_reasons, failed_cases (the first 20 indices),
  not_converged, not_converged_but_ok, ratio_median, ratio_p95, ratio_max,
  ratio_worst_case (the worse of th5, th6 of DP / quintic residual sway, over every
  finite case; worst_case its index), ok_ratio_median, ok_ratio_p95, ok_ratio_max,
  ok_ratio_worst_case (over the ok cases), tolerance_deg, plans_per_second
  (after the first chunk; with a single chunk compilation included, and
  plans_per_second_includes_compile true), plans_per_second_with_compile, settings,
  device; with
  --evaluate also sim_ratio_median, sim_ratio_p95, sim_ratio_max, sim_diverged,
  simulate_seconds (the throughput figures count planning only); with
  --controller also controller, payload_estimate_error_p95 (mpc) and, with --shaper,
  shaper, sim_shaped_ratio_median, sim_shaped_ratio_p95.

examples: jaxdp sweep --n 2000 --seed 1 --json -
          jaxdp sweep --n 200 --evaluate mujoco --controller mpc --plan-payload 495 \
              --payload 250 1500 --shaper zvd
"""


def add_parser(sub) -> None:
    from ..control.kinds import CONTROLLERS
    from ..planning.planner import METHODS, SOLVERS, PlannerConfig
    from ..simulator.execute import SIMULATORS
    from ..simulator.feedforward import COMMANDS

    defaults = PlannerConfig()
    w = sub.add_parser(
        "sweep",
        help="plan a batch of seeded random maneuvers (optionally simulate them), resumable",
        description="Plan N seeded random maneuvers (jaxdp.fleet.random_scenarios: start and "
        "goal in the joint ranges and the boom-tip workspace, random tf, initial sway and "
        "payload) in chunks over all local devices, write each chunk as it is done (an "
        "interrupted sweep resumes), and summarize the residual-sway ratios, failures and "
        "throughput.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    which = w.add_mutually_exclusive_group(required=True)
    which.add_argument("--n", type=int, help="number of random maneuvers, >= 1")
    which.add_argument("--cycles", type=int, metavar="N",
                       help="sweep N random work-cycle moves instead (jaxdp.cycle.random_cycles: "
                       "a pick on a log pile, a drop in the load space; jaxdp.cycle.plan_cycles), "
                       ">= 1, in chunks of --chunk-size cases (default 8), resumable; with --site, "
                       "--clearance, --waypoint-tol, --path-tol, --payload-range, --steps, --seed, "
                       "--evaluate mujoco, --command and the output flags only")
    w.add_argument("--seed", type=int, default=0,
                   help="scenario seed (default 0); with --cycles also the paths' seed")
    w.add_argument("--method", default=defaults.method, choices=METHODS,
                   help="planner method (default %(default)s)")
    w.add_argument("--steps", type=int, default=defaults.steps, help="DP steps N (default 350)")
    w.add_argument("--passes", type=int, default=None,
                   help="LCSI passes or iterated's maximum iterations (default 4 / 8); under vmap "
                   "every case runs all of them, and on random maneuvers 8 leave ~7 %% flagged "
                   "'not converged' (their plans reach ~1e-6 of the quintic), 16 about 1 %%")
    w.add_argument("--solver", default=None, choices=SOLVERS, help=cli_args.SOLVER_HELP)
    w.add_argument("--dtype", default="float64", choices=("float64", "float32"),
                   help="array precision (default float64)")
    w.add_argument("--chunk-size", type=cli_args.chunk_size_arg, default=1024,
                   help="cases per compiled call, or 'auto': sized to the devices' free memory "
                   "(one extra compilation above 256 cases a device) (default 1024; rounded up "
                   "to a multiple of the device count); with --cycles the cases a chunk file "
                   "holds (default 8)")
    w.add_argument("--tf-range", type=float, nargs=2, default=(3.0, 6.0), metavar=("LO", "HI"),
                   help="maneuver time range [s] (default 3 6)")
    w.add_argument("--sway-deg", type=float, default=20.0,
                   help="initial sway angles uniform in +-this [deg] (default 20)")
    w.add_argument("--sway-rate", type=float, default=25.0,
                   help="initial sway rates uniform in +-this [deg/s] (default 25)")
    w.add_argument("--payload", type=float, nargs=2, default=(495.0, 1500.0), metavar=("LO", "HI"),
                   help="payload mass range [kg] (default 495 1500)")
    w.add_argument("--hinge", default="paper", choices=("paper", "physical"),
                   help="damping model planned on (default paper, eq. 10)")
    w.add_argument("--fused", action="store_true",
                   help="form A_k, B_k inside the Gramian's scan instead of storing them (LNT, "
                   "LCSI or --solver gramian): 6-7 times less memory a case, for large GPU "
                   "batches; faster at batch on a CPU, slower for one plan")
    w.add_argument("--check-dt", type=float, default=1e-3, metavar="SECONDS",
                   help="RK4 step bound of the nonlinear check (default 0.001); 0.02 judges "
                   "the planner's own rollouts where tf/N <= 0.02 s and the 6 s window in 20 ms "
                   "steps: about 5 times faster, residual sway within 5e-4 deg of the default "
                   "on random maneuvers")
    w.add_argument("--evaluate", default=None, choices=SIMULATORS,
                   help="also execute each plan and its quintic in the simulator on 60 Hz servo "
                   "commands: mjx (GPU) or mujoco (C, CPU); with --cycles, mujoco only: each "
                   "move on the site as collision geometry (contacts, MuJoCo's least clearance "
                   "and residual sway, the sim_* columns of cycles.csv)")
    w.add_argument("--command", default=None, choices=COMMANDS,
                   help="with --evaluate: the 60 Hz command (default plain: the planned "
                   "positions and rates, vectorized; servo-aware: corrected for the servos' lag, "
                   "about 1 s of CPU work per plan; with --hinge physical, A, B and C at their "
                   "minimum tf leave 0.007-0.023 deg with it against 0.29-0.60 deg plain); with "
                   "--controller servo-aware (default, corrected online) or plain; with --cycles "
                   "default servo-aware")
    w.add_argument("--plan-payload", type=float, default=None, metavar="KG",
                   help="plan every case for this payload [kg], > 0; the case's drawn payload "
                   "(--payload) is then the actual one, unknown to the plan (default: each case "
                   "planned for its own)")
    cli_args.add_robust_arguments(w)
    cli_args.add_shaper_arguments(w)
    g = w.add_argument_group("closed loop (a controller on measured sway, with --evaluate)")
    g.add_argument("--controller", default=None, choices=CONTROLLERS,
                   help="run each plan through a controller at 60 Hz on the simulator's sensed "
                   "sway against its case's payload: open-loop, feedback (TV-LQR) or mpc "
                   "(replanning with the payload estimated over --payload); the quintic (and "
                   "--shaper) open loop through the same path; needs --plan-payload or "
                   "--payload-range")
    g.add_argument("--sensor-noise", type=float, default=0.1,
                   help="--controller: sensor noise [deg] on th5, th6 (deg/s on their rates), "
                   ">= 0 (default 0.1)")
    g.add_argument("--latency", type=int, default=1,
                   help="--controller: the sample's age in 60 Hz ticks, >= 0 (default 1)")
    c = w.add_argument_group("work cycles (with --cycles)")
    c.add_argument("--site", metavar="FILE", default=None,
                   help="the work site as JSON (jaxdp.cycle.save_site's form; default: "
                   "jaxdp.cycle.default_site())")
    c.add_argument("--clearance", type=float, default=0.05, metavar="M",
                   help="distance every body keeps from every obstacle at every step [m], >= 0 "
                   "(default 0.05)")
    c.add_argument("--waypoint-tol", type=float, default=None, metavar="TOL",
                   help="the waypoint-timed variant (as jaxdp cycle's): each move's plan passes "
                   "its global path's via-points at its timed path's own times, each joint "
                   "within TOL [rad, m], > 0 (default: the path is each plan's reference and "
                   "first guess only)")
    c.add_argument("--path-tol", type=float, default=None, metavar="M",
                   help="the path-following variant (as jaxdp cycle's): at every step each "
                   "move's joints keep within M of its global path's polyline (Euclidean in "
                   "joint space [rad, m]), > 0 (default: free to leave the path wherever the "
                   "clearance allows)")
    w.add_argument("--tolerance-deg", type=float, default=0.5, metavar="DEG",
                   help="a case is ok when its residual sway (max |th5|, |th6| over the 6 s "
                   "after tf, on the equations) is at most this [deg], > 0 (default 0.5), its "
                   "goal reached and its plan within the actuator limits")
    w.add_argument("--out", metavar="DIR", default=None,
                   help="folder (default out/sweep_<N>_seed<SEED>); rerun on it to resume")
    cli_args.add_force_argument(w)
    w.add_argument("--json", metavar="FILE", default=None,
                   help="also write the summary JSON to FILE ('-' = stdout)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.add_argument("--quiet", action="store_true", help="print no summary table")
    _record_given(w, MANEUVER_ONLY + CYCLE_ONLY + SIZED_BY_KIND)
    w.set_defaults(func=run, given_flags=())


def _record_given(parser, flags) -> None:
    """Make the actions of `flags` note, when given, their flag in ``args.given_flags`` (so
    that a flag of the other kind of sweep is refused even when given its default value)."""
    for action in parser._actions:
        if not set(action.option_strings) & set(flags):
            continue
        base = type(action)

        def call(self, parser, namespace, values, option_string=None, _base=base):
            _base.__call__(self, parser, namespace, values, option_string)
            namespace.given_flags = (*namespace.given_flags, option_string)

        action.__class__ = type(f"Given{base.__name__}", (base,), {"__call__": call})


def settings_from_args(args):
    """The validated `SweepSettings` of the options."""
    from ..fleet.scenarios import RandomScenarios
    from ..fleet.sweep import SweepSettings
    from ..planning.planner import PlannerConfig

    scenarios = RandomScenarios(n=args.n, seed=args.seed, tf_range=tuple(args.tf_range),
                                sway_deg=args.sway_deg, sway_rate_deg_s=args.sway_rate,
                                payload_kg=tuple(args.payload))
    planner = PlannerConfig(steps=args.steps, method=args.method, passes=args.passes,
                            solver=args.solver, fused=args.fused)
    command = args.command or ("servo-aware" if args.controller else "plain")
    return SweepSettings(scenarios=scenarios, planner=planner, dtype=args.dtype,
                         chunk_size=args.chunk_size, hinge=args.hinge, check_dt=args.check_dt,
                         evaluate=args.evaluate, command=command,
                         plan_payload=args.plan_payload,
                         payload_range=(None if args.payload_range is None
                                        else tuple(args.payload_range)),
                         samples=args.samples, placement=args.placement,
                         robust_form=args.robust_form, controller=args.controller,
                         sensor_noise_deg=args.sensor_noise, latency=args.latency,
                         shaper=args.shaper, shaper_timing=args.shaper_timing,
                         tolerance_deg=args.tolerance_deg).validate()


def run(args) -> int:
    from ..fleet.sweep import run_sweep

    if args.cycles is not None:
        return run_cycles(args)
    check_flags(args)
    settings = settings_from_args(args)
    out = cli_args.check_outputs(args, "sweep", args.out or os.path.join(
        "out", f"sweep_{args.n}_seed{args.seed}"))
    cli_args.set_precision(settings.dtype)
    cli_args.check_memory(settings.planner, settings.dtype, cases=settings.scenarios.n,
                          chunk=settings.chunk_size)
    log = lambda *a: print(*a, file=sys.stderr)
    notice(args, f"jaxdp sweep: {settings.scenarios.n} maneuvers, {settings.planner.method}, "
           f"N = {settings.planner.steps}: compiling the planner on the first chunk")
    summary, code = run_resumable(
        lambda: run_sweep(settings, out, progress=not args.no_progress, log=log), out)
    return code if code is not None else emit(args, summary, format_sweep_table)


def format_sweep_table(s: dict) -> str:
    """The human-readable summary of a ``sweep``."""
    fmt = lambda v, spec: "-" if v is None else format(v, spec)
    planner = s["settings"]["planner"]
    reasons = ", ".join(f"{k}: {v}" for k, v in s["failure_reasons"].items() if v) or "none"
    lines = [
        f"jaxdp sweep: {s['n']} maneuvers (seed {s['settings']['scenarios']['seed']}), method "
        f"{planner['method']}, N = {planner['steps']}, {s['settings']['dtype']} on "
        f"{s['device_count']} x {s['device']}",
        f"ok: {s['ok']} of {s['n']} (residual sway <= {s['tolerance_deg']:g} deg, goal "
        f"reached, within the limits); failures: {s['failures']} ({reasons})"
        + (f", first cases {s['failed_cases'][:8]}" if s["failures"] else ""),
        *([f"  limits exceeded where the quintic exceeds them too (tf shorter than the "
           f"actuators allow for the move; jaxdp tf-search finds the shortest): "
           f"{s['limits_exceeded_quintic_too']}"] if s.get("limits_exceeded_quintic_too")
          else []),
        f"residual-sway ratio DP / quintic (worse of th5, th6), every finite case: median "
        f"{fmt(s['ratio_median'], '.3g')}, p95 {fmt(s['ratio_p95'], '.3g')}, max "
        f"{fmt(s['ratio_max'], '.3g')} (case {fmt(s['ratio_worst_case'], 'd')})",
    ]
    if s["failures"]:
        lines.append(f"  ok cases only: median {fmt(s['ok_ratio_median'], '.3g')}, p95 "
                     f"{fmt(s['ok_ratio_p95'], '.3g')}, max {fmt(s['ok_ratio_max'], '.3g')}")
    if s.get("not_converged"):
        lines.append(f"optimizer not converged: {s['not_converged']} cases "
                     f"({s['not_converged_but_ok']} of them ok)")
    if s.get("sim"):
        c = s.get("controller")
        how = (f"{s['settings']['command']} 60 Hz command" if c is None else
               f"{c['kind']} controller, {c['command']} command, plans for "
               + (f"{c['payload_range_kg'][0]:g}-{c['payload_range_kg'][1]:g} kg"
                  if c["payload_range_kg"] else f"{c['plan_payload_kg']:g} kg"))
        lines.append(f"in the simulator ({s['sim']}, {how}): median "
                     f"{fmt(s['sim_ratio_median'], '.3g')}, p95 {fmt(s['sim_ratio_p95'], '.3g')}"
                     f", max {fmt(s.get('sim_ratio_max'), '.3g')}, diverged {s['sim_diverged']}")
        if s.get("shaper"):
            lines.append(f"{s['shaper'].upper()} shaper ({s['shaper_timing']}) / quintic in "
                         f"the simulator: median {fmt(s['sim_shaped_ratio_median'], '.3g')}, "
                         f"p95 {fmt(s['sim_shaped_ratio_p95'], '.3g')} "
                         f"({s['shaper_cases']} cases it fits)")
        if s.get("payload_estimate_error_p95") is not None:
            lines.append(f"payload estimate error p95: "
                         f"{100 * s['payload_estimate_error_p95']:.2g} %")
    lines.append(
        f"throughput: {fmt(s['plans_per_second'], '.4g')} plans/s "
        + ("(one chunk: compilation included), " if s.get("plans_per_second_includes_compile")
           else "(after the first chunk), ")
        + f"{fmt(s['plans_per_second_with_compile'], '.4g')} with compilation; "
        f"{s['planned_this_run']} planned this run"
        + (f", resumed at chunk {s['resumed_from_chunk']}" if s["resumed_from_chunk"] else "")
    )
    return "\n".join(lines + files_line(s))
