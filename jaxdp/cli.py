"""Command line interface: ``jaxdp plan ...`` (or ``python -m jaxdp plan ...``).

``jaxdp plan --maneuver B`` plans the maneuver with dynamic programming,
compares it with the quintic (5OP) baseline on the nonlinear model, prints a
table, and writes the trajectory (npz + CSV, `jaxdp.io`), a PNG of the sway
angles and joint trajectories (`jaxdp.plotting`) and a JSON summary. See
``jaxdp plan --help`` for the options and the JSON keys.

Residual sway is measured by `jaxdp.metrics.evaluate_jit` for both plans,
with ``substeps = default_substeps(tf, N)`` (evaluation step <= 1 ms), so
numbers are comparable across N and discretizations.

Exit codes: 0 success; 2 bad input (argparse errors, and values out of range,
reported as ``jaxdp: error: <message>`` naming the parameter); 1 a plan or
simulation that is not finite.

The subcommands live in `build_parser` as argparse subparsers, so new ones
(``evaluate``, ``sweep``, ``tf-search``) add a parser and a ``_cmd_*``
function.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

__all__ = [
    "main", "build_parser", "format_table", "format_evaluate_table", "format_tf_search_table",
    "PlanFailed",
]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
_DEG = math.pi / 180.0
_JOINTS = ("th1", "th2", "th3", "d4")
_HOLD_TIME = 6.0  # s; jaxdp.metrics.HOLD_TIME, the paper's residual window
_SOLVER_HELP = ("LQ solve per pass: riccati (the DP of eqs. 19-22; iLQR line search) or gramian "
                "(closed form, exact in float32); default riccati for iterated, gramian for "
                "lnt and lcsi")


class PlanFailed(RuntimeError):
    """The plan or its evaluation is not finite (exit code 1)."""


# --------------------------------------------------------------------------- parsing

_SWEEP_EPILOG = """\
output, in --out DIR (rerun the same command on it to resume an interrupted sweep):
  meta.json        the settings (a rerun with other settings is refused)
  chunks/          chunk_NNNNNN.npz, each written whole when its chunk is done
  results.npz      scenarios (q0, qf, tf, sway0, payload_mass) and per-case results
                   (residual_sway, quintic_residual_sway, ratio, status, ...)
  summary.json     the summary (also --json FILE)
  histograms.png   distribution of the residual-sway ratios

JSON keys: n, failures, failure_reasons, ratio_median, ratio_p95, ratio_max
  (the worse of th5, th6 of DP / quintic residual sway, ok cases), plans_per_second
  (after the first chunk; with a single chunk compilation included, and
  plans_per_second_includes_compile true), plans_per_second_with_compile, settings,
  device; with
  --evaluate also sim_ratio_median, sim_ratio_p95, sim_diverged.

example: jaxdp sweep --n 2000 --seed 1 --json -
"""

_EVALUATE_EPILOG = """\
The DP plan and the quintic get the same kind of command (--command), so the
ratio compares plans. Residual sway = max |th5|, |th6| in the simulator over
[tf, tf + 6 s]. With --hinge physical (default) the DP plans on the simulator's
hinge damping; the paper's damping form is --hinge paper.

output (unless --no-files), in --out DIR:
  command.csv          the 60 Hz joint positions commanded for the DP plan
                       (time, th1, th2, th3, d4; s, rad, m)
  command_quintic.csv  the same for the quintic
  simulation.npz       t, x_dp, x_quintic (simulated states, eq. 23, every 10 ms),
                       samples_t, samples_q_dp, samples_q_quintic, us, quintic_us
  simulation.csv       t, th1..d4 and th5, th6 of both runs (SI units)
  sway_joints.png      simulated sway and joints, quintic vs DP
  summary.json         the JSON summary (also --json FILE, '-' = stdout)

JSON keys: residual_sway_deg {quintic: [th5, th6], dp: [th5, th6]} measured in
  the simulator, ratio, equations {residual_sway_deg, ratio} (the same plans on
  jaxdp's equations), diverged {quintic, dp}, sim, command, interpolation,
  hinge, servo {bandwidth_hz, damping_ratio}, payload_mass, simulate_seconds,
  plan_seconds, method, steps, tf, maneuver, files.

exit codes: 0 ok, 2 bad input, 1 a plan that is not finite or a simulation
  that diverged.

example: jaxdp evaluate --maneuver B --json -
"""


_PLAN_EPILOG = """\
units: --q0/--qf are th1,th2,th3 in degrees and d4 in metres; --sway0 is
  th5,th5_dot,th6,th6_dot in deg and deg/s. Write negative lists with '=':
  --qf=-30,-30,35,1.2

output (unless --no-files), in --out DIR:
  trajectory.npz   arrays (states, held inputs, quintic, evaluation trajectories)
  trajectory.csv   t, joints, rates, accelerations, th5, th6 and quintic_* (SI units)
  sway_joints.png  sway angles over [0, tf + 6 s] and joint trajectories, quintic vs DP
  summary.json     the JSON summary (also written to --json FILE, '-' = stdout)

JSON keys: residual_sway_deg {quintic: [th5, th6], dp: [th5, th6]}, ratio
  (dp / quintic), plan_seconds (second call of the jitted planner),
  compile_seconds (first call minus second), first_call_seconds,
  peak_velocity, peak_acceleration, terminal_joint_error, terminal_joint_rate
  ({quintic: [4], dp: [4]}, SI: rad.. for th1-th3, m.. for d4; see "units"),
  iterations, converged, cost, method, discretization, effort, steps, tf,
  penalty, passes, dtype, maneuver {name, q0, qf, tf, sway0, custom},
  evaluation, jax_version, jaxdp_version, device, files;
  feasible (the DP plan within the actuator limits, residual sway <= --threshold,
  sway <= --max-sway if given, goal reached), feasibility {quintic, dp,
  violated {quintic, dp}, limit_use {velocity, acceleration} {quintic: [4], dp: [4]}
  (peak / limit), peak_sway_deg}, limits {velocity_limit, acceleration_limit,
  residual_sway_deg, max_sway_deg, terminal_tol} (SI; jaxdp.limits).

exit codes: 0 ok, 2 bad input, 1 the plan or its simulation is not finite.

example: jaxdp plan --maneuver B --steps 350 --json -
"""


def _add_plan_arguments(p, command: str) -> None:
    """The options `plan` and `evaluate` share (maneuver, planner, output)."""
    from .linearize import DISCRETIZATIONS
    from .maneuvers import MANEUVERS
    from .planner import EFFORTS, METHODS, SOLVERS, PlannerConfig

    defaults = PlannerConfig()
    p.add_argument(
        "--maneuver",
        required=True,
        type=str.upper,
        choices=tuple(MANEUVERS),
        help="the paper's maneuver (Table II; C starts with Table III's sway)",
    )
    p.add_argument(
        "--method",
        default=defaults.method,
        choices=METHODS,
        help="lnt: one DP pass about the quintic (paper); lcsi: passes about the current "
        "states and inputs (paper); iterated: LNT repeated to convergence (default)",
    )
    p.add_argument(
        "--discretization",
        default=defaults.discretization,
        choices=DISCRETIZATIONS,
        help="linearized step model: Jacobian of the RK4 step (default) or Euler, eq. 35",
    )
    p.add_argument("--tf", type=float, default=3.5, help="maneuver time [s], > 0 (default 3.5)")
    p.add_argument(
        "--steps", type=int, default=defaults.steps, help="DP steps N, >= 2 (default %(default)s)"
    )
    p.add_argument(
        "--penalty",
        type=float,
        default=defaults.penalty,
        help="terminal penalty p of eq. 27, > 0 (default %(default)g)",
    )
    p.add_argument(
        "--effort",
        default=defaults.effort,
        choices=EFFORTS,
        help="effort term weighted by h (integral, default) or as printed in eq. 27 (sum)",
    )
    p.add_argument(
        "--passes",
        type=int,
        default=None,
        help="LCSI passes (default 4) or iterated's maximum iterations (default 8), >= 1",
    )
    p.add_argument("--solver", default=None, choices=SOLVERS, help=_SOLVER_HELP)
    p.add_argument(
        "--substeps",
        type=int,
        default=defaults.substeps,
        help="RK4 substeps per step in the planner's rollouts, >= 1 (default %(default)s)",
    )
    p.add_argument("--q0", metavar="TH1,TH2,TH3,D4", help="custom start joints (deg, deg, deg, m)")
    p.add_argument("--qf", metavar="TH1,TH2,TH3,D4", help="custom goal joints (deg, deg, deg, m)")
    p.add_argument(
        "--sway0",
        metavar="TH5,TH5D,TH6,TH6D",
        help="custom initial sway (deg, deg/s, deg, deg/s); |th5|, |th6| < 90 deg",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help=f"folder for the files (default: out/{command}_<MANEUVER>_<METHOD>, relative to "
        "the current folder)",
    )
    p.add_argument("--no-files", action="store_true", help="write no files (except --json FILE)")
    p.add_argument(
        "--json",
        metavar="FILE",
        default=None,
        help="also write the JSON summary to FILE; '-' writes it to stdout (the table then "
        "goes to stderr)",
    )
    p.add_argument(
        "--dtype",
        default="float64",
        choices=("float64", "float32"),
        help="array precision (default float64: the CLI enables jax_enable_x64)",
    )
    p.add_argument("--quiet", action="store_true", help="print no table")


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxdp`` argument parser (subcommand ``plan``)."""
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="jaxdp",
        description="Dynamic-programming anti-sway trajectory planning for a forestry crane "
        "(Jebellat & Sharf), in JAX.",
    )
    parser.add_argument("--version", action="version", version=f"jaxdp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "plan",
        help="plan one maneuver by DP and compare it with the quintic baseline",
        description="Plan one maneuver (Table II A, B or C, optionally with custom start, "
        "goal or initial sway) by dynamic programming; compare its residual sway, peak "
        "joint rates and accelerations with the quintic (5OP) baseline; write the "
        "trajectory, a plot and a JSON summary.",
        epilog=_PLAN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_plan_arguments(p, "plan")
    _add_bounds_arguments(p)
    p.set_defaults(func=_cmd_plan)

    from .forwarder.batch import SIMULATORS
    from .planner import METHODS, SOLVERS, PlannerConfig

    defaults = PlannerConfig()
    e = sub.add_parser(
        "evaluate",
        help="plan one maneuver and execute it and the quintic in the MuJoCo simulator",
        description="Plan one maneuver by DP (as `jaxdp plan`), turn the DP plan and the "
        "quintic into 60 Hz joint-position commands, execute both on position servos of the "
        "MuJoCo forwarder model (physical hinge, 1 ms physics) and report the residual sway "
        "measured in the simulator (the paper's Section IV-B/C check).",
        epilog=_EVALUATE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_plan_arguments(e, "evaluate")
    from .forwarder.feedforward import COMMANDS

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
        choices=("linear", "hold"),
        help="between 60 Hz samples: linear (default) or hold (zero-order hold)",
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
        "--payload",
        type=float,
        default=None,
        help="simulated payload mass m [kg] (grapple and logs), > 0 (default Table I's "
        "495); the plan keeps assuming 495",
    )
    e.set_defaults(func=_cmd_evaluate)

    from .forwarder.feedforward import COMMANDS

    w = sub.add_parser(
        "sweep",
        help="plan a batch of seeded random maneuvers (optionally simulate them), resumable",
        description="Plan N seeded random maneuvers (jaxdp.scenarios: start and goal in the "
        "joint ranges and the boom-tip workspace, random tf, initial sway and payload) in "
        "chunks over all local devices, write each chunk as it is done (an interrupted sweep "
        "resumes), and summarize the residual-sway ratios, failures and throughput.",
        epilog=_SWEEP_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    w.add_argument("--n", type=int, required=True, help="number of maneuvers, >= 1")
    w.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    w.add_argument("--method", default=defaults.method, choices=METHODS,
                   help="planner method (default %(default)s)")
    w.add_argument("--steps", type=int, default=defaults.steps, help="DP steps N (default 350)")
    w.add_argument("--passes", type=int, default=None,
                   help="LCSI passes or iterated's maximum iterations (default 4 / 8); under vmap "
                   "every case runs all of them, and on random maneuvers 8 leave ~7 %% flagged "
                   "'not converged' (their plans reach ~1e-6 of the quintic), 16 about 1 %%")
    w.add_argument("--solver", default=None, choices=SOLVERS, help=_SOLVER_HELP)
    w.add_argument("--dtype", default="float64", choices=("float64", "float32"),
                   help="array precision (default float64)")
    w.add_argument("--chunk-size", type=_chunk_size_arg, default=1024,
                   help="cases per compiled call, or 'auto': sized to the devices' free memory "
                   "(one extra compilation above 256 cases a device) (default 1024; rounded up "
                   "to a multiple of the device count)")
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
                   "commands: mjx (GPU) or mujoco (C, CPU)")
    w.add_argument("--command", default="plain", choices=COMMANDS,
                   help="with --evaluate: the 60 Hz command (default plain: the planned "
                   "positions and rates, vectorized; servo-aware: corrected for the servos' lag, "
                   "about 1 s of CPU work per plan; with --hinge physical, A, B and C at their "
                   "minimum tf leave 0.007-0.023 deg with it against 0.29-0.60 deg plain)")
    w.add_argument("--out", metavar="DIR", default=None,
                   help="folder (default out/sweep_<N>_seed<SEED>); rerun on it to resume")
    w.add_argument("--json", metavar="FILE", default=None,
                   help="also write the summary JSON to FILE ('-' = stdout)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.add_argument("--quiet", action="store_true", help="print no summary table")
    w.set_defaults(func=_cmd_sweep)
    _add_tf_search_parser(sub)
    return parser


def _add_bounds_arguments(p) -> None:
    """--threshold and --max-sway (the sway bounds of a feasible plan, `jaxdp.limits`)."""
    p.add_argument("--threshold", type=float, default=0.5, metavar="DEG",
                   help="residual-sway bound of a feasible plan: max |th5|, |th6| over "
                   "[tf, tf + 6 s] [deg], > 0 (default 0.5)")
    p.add_argument("--max-sway", type=float, default=None, metavar="DEG",
                   help="also bound |th5|, |th6| during the maneuver [deg], > 0 (default: no "
                   "bound)")


_TF_SEARCH_EPILOG = """\
A plan is feasible when its joint rates and accelerations stay within the crane's
limits (CraneParams.velocity_limit, acceleration_limit; assumed defaults: slew
30 deg/s and 30 deg/s^2, lift 20 and 25, fold 25 and 30, telescope 0.8 m/s and
1 m/s^2), its residual sway (max |th5|, |th6| over [tf, tf + 6 s], nonlinear model,
<= 1 ms RK4) is at most --threshold, the sway during the maneuver at most --max-sway
(if given) and the goal is reached (1e-3 rad or m). The search: Adam on log tf over an
augmented Lagrangian of smooth surrogates from the quintic warm start, then a
bracketing bisection on the true metrics (jaxdp.tfsearch).

output (unless --no-files), in --out DIR:
  summary.json            the JSON summary (also --json FILE, '-' = stdout)
  results.npz             per-case arrays (tf_min, status, histories, scenarios)
  search_progress.png     tf at each gradient step and polish probe, per maneuver
  tf_min_vs_distance.png  minimum tf against the boom tip's start-to-goal distance

JSON keys: names, tf_min [s] (one per maneuver; null if none), status (converged,
  infeasible, iteration limit, not finite), status_code, tf_below (largest infeasible
  tf found below tf_min), tf_warm (quintic at the limits), tf_lower, tf_upper (search
  interval), residual_sway_deg [[th5, th6]], peak_velocity, peak_acceleration (SI, one
  per joint), limit_use_velocity, limit_use_acceleration (peak / limit), peak_sway_deg,
  binding (the constraint closest to its bound at tf_min), feasible, gradient_steps,
  probes, distance_m, settings, limits, seconds, device, files.

exit codes: 0 ok (also when some maneuvers are infeasible: see status), 2 bad input,
  1 no finite plan at all.

examples: jaxdp tf-search --maneuver A B C --json -
          jaxdp tf-search --n 20 --seed 1 --method lnt --steps 100
"""


def _add_tf_search_parser(sub) -> None:
    from .forwarder.batch import SIMULATORS
    from .forwarder.feedforward import COMMANDS
    from .linearize import DISCRETIZATIONS
    from .maneuvers import MANEUVERS
    from .planner import METHODS, SOLVERS, PlannerConfig

    defaults = PlannerConfig()
    t = sub.add_parser(
        "tf-search",
        help="find the shortest feasible maneuver time tf (actuator limits, residual sway)",
        description="Minimum-time search: for each maneuver, the smallest tf whose DP plan "
        "stays within the actuator limits and leaves at most --threshold deg of residual sway "
        "(gradient-based, batched over maneuvers).",
        epilog=_TF_SEARCH_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    which = t.add_mutually_exclusive_group(required=True)
    which.add_argument("--maneuver", nargs="+", type=str.upper, choices=tuple(MANEUVERS),
                       help="the paper's maneuvers (one or more of A B C)")
    which.add_argument("--n", type=int, help="number of seeded random maneuvers, >= 1 "
                       "(jaxdp.scenarios.random_scenarios: random initial sway and payload)")
    t.add_argument("--seed", type=int, default=0, help="scenario seed for --n (default 0)")
    _add_bounds_arguments(t)
    t.add_argument("--method", default=defaults.method, choices=METHODS,
                   help="planner method (default %(default)s)")
    t.add_argument("--discretization", default=defaults.discretization,
                   choices=DISCRETIZATIONS,
                   help="linearized step model: RK4-step Jacobian (default) or Euler, eq. 35")
    t.add_argument("--steps", type=int, default=defaults.steps,
                   help="DP steps N (fixed; h = tf / N), >= 2 (default %(default)s)")
    t.add_argument("--passes", type=int, default=None,
                   help="LCSI passes or iterated's maximum iterations, >= 1 (default 4 / 8)")
    t.add_argument("--solver", default=None, choices=SOLVERS, help=_SOLVER_HELP)
    t.add_argument("--iterations", type=int, default=None,
                   help="maximum gradient steps, >= 0 (default 25; 0: bisection from the warm "
                   "start only)")
    t.add_argument("--dtype", default="float64", choices=("float64", "float32"),
                   help="array precision (default float64)")
    t.add_argument("--chunk-size", type=int, default=256,
                   help="maneuvers per compiled call, >= 1 (default 256; on a GPU, where the "
                   "search's sequential probes are the cost, one chunk for the whole batch)")
    t.add_argument("--check-dt", type=float, default=1e-3, metavar="SECONDS",
                   help="RK4 step bound of the true-metric check (default 0.001); where it is "
                   ">= tf/N over the whole interval the planner's own rollout is judged and "
                   "only the 6 s window simulated, in steps of it (0.02: a fraction of the cost)")
    t.add_argument("--evaluate", default=None, choices=SIMULATORS,
                   help="also execute each minimum-time plan and its quintic (same tf) in the "
                   "simulator on 60 Hz servo commands: mujoco (C, CPU) or mjx (GPU)")
    t.add_argument("--hinge", default=None, choices=("paper", "physical"),
                   help="damping model planned on: paper (eq. 10) or physical (the simulator's "
                   "hinge, hinge_coupling = 1); default physical with --evaluate, else paper")
    t.add_argument("--command", default="servo-aware", choices=COMMANDS,
                   help="with --evaluate: the 60 Hz command (default servo-aware: corrected for "
                   "the servos' lag; plain: the planned positions and rates)")
    t.add_argument("--out", metavar="DIR", default=None,
                   help="folder for the files (default out/tf_search_<A-B-C> or "
                   "out/tf_search_<N>_seed<SEED>)")
    t.add_argument("--no-files", action="store_true", help="write no files (except --json FILE)")
    t.add_argument("--json", metavar="FILE", default=None,
                   help="also write the JSON summary to FILE; '-' writes it to stdout (the "
                   "table then goes to stderr)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--quiet", action="store_true", help="print no table")
    t.set_defaults(func=_cmd_tf_search)


def _vector(text: str, flag: str, units: str) -> list[float]:
    """Parse 'a,b,c,d' for `flag`, naming the flag in errors."""
    message = f"{flag} must be 4 comma-separated numbers ({units}), got {text!r}"
    parts = [s.strip() for s in text.split(",")]
    if len(parts) != 4 or not all(parts):
        raise ValueError(message)
    try:
        values = [float(s) for s in parts]
    except ValueError:
        raise ValueError(message) from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{flag} must be finite (no NaN or inf), got {text!r}")
    return values


def _check_joints(q_si: list[float], flag: str, params) -> None:
    lo, hi = params.joint_lower, params.joint_upper
    for j, name in enumerate(_JOINTS):
        scale, unit = (1.0, "m") if j == 3 else (1 / _DEG, "deg")
        if not lo[j] <= q_si[j] <= hi[j]:
            raise ValueError(
                f"{flag} {name} = {q_si[j] * scale:.6g} {unit} is outside the crane's range "
                f"[{lo[j] * scale:.6g}, {hi[j] * scale:.6g}] {unit}"
            )


def _check_output_paths(args) -> None:
    """--out must be a folder (or absent) and --json a file name or '-'. Raises ValueError."""
    if args.out is not None and os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out must be a folder, got the file {args.out!r}")
    if args.json is not None and args.json != "-" and os.path.isdir(args.json):
        raise ValueError(f"--json must be a file name or '-', got the folder {args.json!r}")


def _setup(args):
    """Validate the options; return (name, maneuver, params, config, custom). Raises ValueError."""
    if not math.isfinite(args.tf) or args.tf <= 0:
        raise ValueError(f"--tf must be a finite number of seconds > 0, got {args.tf!r}")
    if args.steps < 2:
        raise ValueError(f"--steps must be an integer >= 2, got {args.steps}")
    if not math.isfinite(args.penalty) or args.penalty <= 0:
        raise ValueError(f"--penalty must be a finite number > 0, got {args.penalty!r}")
    if args.passes is not None and args.passes < 1:
        raise ValueError(f"--passes must be an integer >= 1, got {args.passes}")
    if args.substeps < 1:
        raise ValueError(f"--substeps must be an integer >= 1, got {args.substeps}")
    _check_output_paths(args)

    from .crane.params import CraneParams

    params = CraneParams()
    custom = {}
    for flag in ("q0", "qf"):
        text = getattr(args, flag)
        if text is not None:
            deg_m = _vector(text, f"--{flag}", "th1,th2,th3 in deg, d4 in m")
            q = [v * _DEG for v in deg_m[:3]] + [deg_m[3]]
            _check_joints(q, f"--{flag}", params)
            custom[flag] = q
    if args.sway0 is not None:
        units = "th5 in deg, th5_dot in deg/s, th6 in deg, th6_dot in deg/s"
        s = _vector(args.sway0, "--sway0", units)
        for i, name in ((0, "th5"), (2, "th6")):
            if not abs(s[i]) < 90.0:
                raise ValueError(f"--sway0 {name} = {s[i]:.6g} deg must lie within (-90, 90) deg")
        custom["sway0"] = [v * _DEG for v in s]

    # Precision first, before this command makes any floating-point array.
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from .maneuvers import maneuver, validate_maneuver
    from .planner import PlannerConfig

    dtype = jnp.float64 if args.dtype == "float64" else jnp.float32
    m = maneuver(args.maneuver, tf=args.tf, dtype=dtype)
    m = m._replace(**{k: jnp.asarray(v, dtype=dtype) for k, v in custom.items()})
    validate_maneuver(m, params)
    config = PlannerConfig(
        steps=args.steps,
        method=args.method,
        discretization=args.discretization,
        penalty=args.penalty,
        effort=args.effort,
        passes=args.passes,
        substeps=args.substeps,
        solver=args.solver,
    ).validate()
    return args.maneuver, m, params, config, sorted(custom)


def _bounds(args):
    """`SafetyBounds` from --threshold / --max-sway (defaults if the command has neither)."""
    from .limits import SafetyBounds

    threshold = getattr(args, "threshold", 0.5)
    max_sway = getattr(args, "max_sway", None)
    if not (math.isfinite(threshold) and threshold > 0):
        raise ValueError(f"--threshold must be a finite number of degrees > 0, got {threshold!r}")
    if max_sway is not None and not (math.isfinite(max_sway) and max_sway > 0):
        raise ValueError(f"--max-sway must be a finite number of degrees > 0, got {max_sway!r}")
    return SafetyBounds(residual_sway_deg=float(threshold),
                        max_sway_deg=None if max_sway is None else float(max_sway))


def _limits_json(params, bounds) -> dict:
    return {
        "velocity_limit": [float(v) for v in params.velocity_limit],
        "acceleration_limit": [float(v) for v in params.acceleration_limit],
        "residual_sway_deg": bounds.residual_sway_deg,
        "max_sway_deg": bounds.max_sway_deg,
        "terminal_tol": bounds.terminal_tol,
    }


# --------------------------------------------------------------------------- running

_quintic_jit = None


def _plan_quintic(m, params, config):
    global _quintic_jit
    import jax

    from . import planner

    if _quintic_jit is None:
        _quintic_jit = jax.jit(planner.plan_quintic, static_argnames=("steps", "substeps"))
    return _quintic_jit(m, params, steps=config.steps, substeps=config.substeps)


def _timed(fn, *a):
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*a))
    return out, time.perf_counter() - t0


def _finite_or_none(v):
    return v if math.isfinite(v) else None


def _run(name, m, params, config, custom, bounds=None):
    """Plan, evaluate both plans; return (summary dict, arrays dict). Raises PlanFailed."""
    import jax
    import numpy as np

    from . import __version__, planner
    from .limits import CONSTRAINT_NAMES, SafetyBounds, limit_report

    bounds = SafetyBounds() if bounds is None else bounds
    from .maneuvers import MANEUVERS
    from .metrics import default_substeps, evaluate_jit

    p, first = _timed(planner.plan, m, params, config)
    p, second = _timed(planner.plan, m, params, config)
    where = (
        f"maneuver {name}, method {config.method} ({config.discretization}), "
        f"steps {config.steps}, tf {float(m.tf):g} s, penalty {config.penalty:g}"
    )
    if not bool(p.finite):
        raise PlanFailed(
            f"the DP plan is not finite (NaN or inf) for {where}; try --method iterated, "
            "a larger --tf or --steps, or another --penalty"
        )
    q_us, q_xs = _plan_quintic(m, params, config)
    substeps = default_substeps(float(m.tf), config.steps)
    mq, trq = evaluate_jit(q_us, m, params, substeps=substeps)
    md, trd = evaluate_jit(p.us, m, params, substeps=substeps)
    for label, mm in (("DP plan", md), ("quintic", mq)):
        if not bool(mm.finite):
            raise PlanFailed(f"the simulation of the {label} is not finite for {where}")

    def pair(field, scale=1.0):
        return {
            "quintic": (np.asarray(getattr(mq, field), np.float64) * scale).tolist(),
            "dp": (np.asarray(getattr(md, field), np.float64) * scale).tolist(),
        }

    reports = {"quintic": limit_report(mq, trq, config.steps, params, bounds),
               "dp": limit_report(md, trd, config.steps, params, bounds)}
    use = {k: {label: (np.asarray(r.constraints, np.float64)[sl] + 1.0).tolist()
               for label, r in reports.items()}
           for k, sl in (("velocity", slice(0, 4)), ("acceleration", slice(4, 8)))}
    feasibility = {
        "quintic": bool(reports["quintic"].feasible),
        "dp": bool(reports["dp"].feasible),
        "violated": {label: [n for n, g in zip(CONSTRAINT_NAMES, np.asarray(r.constraints))
                             if not g <= 0] for label, r in reports.items()},
        "limit_use": use,
        "peak_sway_deg": {label: (np.asarray(r.peak_sway, np.float64) / _DEG).tolist()
                          for label, r in reports.items()},
    }
    residual = pair("residual_sway", 1 / _DEG)
    ratio = [
        _finite_or_none(d / q) if q > 0 else None
        for d, q in zip(residual["dp"], residual["quintic"])
    ]
    dev = jax.devices()[0]
    summary = {
        "command": "plan",
        "maneuver": {
            "name": name,
            "description": MANEUVERS[name],
            "custom": custom,
            "q0": np.asarray(m.q0, np.float64).tolist(),
            "qf": np.asarray(m.qf, np.float64).tolist(),
            "tf": float(m.tf),
            "sway0": np.asarray(m.sway0, np.float64).tolist(),
        },
        "method": config.method,
        "solver": config.solver,
        "discretization": config.discretization,
        "effort": config.effort,
        "steps": config.steps,
        "tf": float(m.tf),
        "penalty": config.penalty,
        "passes": config.passes,
        "substeps": config.substeps,
        "dtype": str(np.asarray(p.us).dtype),
        "residual_sway_deg": residual,
        "ratio": ratio,
        "peak_velocity": pair("peak_velocity"),
        "peak_acceleration": pair("peak_acceleration"),
        "terminal_joint_error": pair("terminal_joint_error"),
        "terminal_joint_rate": pair("terminal_joint_rate"),
        "feasible": feasibility["dp"],
        "feasibility": feasibility,
        "limits": _limits_json(params, bounds),
        "iterations": int(p.iterations),
        "converged": bool(p.converged),
        "cost": float(np.asarray(p.cost)[-1]),
        "terminal_state_error": float(np.asarray(p.terminal_error)[-1]),
        "plan_seconds": second,
        "compile_seconds": max(first - second, 0.0),
        "first_call_seconds": first,
        "evaluation": {"substeps": substeps, "hold_time": _HOLD_TIME, "hold_steps": 1200},
        "units": {
            "joint_names": list(_JOINTS),
            "residual_sway_deg": "deg (th5, th6)",
            "ratio": "dp / quintic residual sway (th5, th6)",
            "peak_velocity": "rad/s (th1, th2, th3), m/s (d4)",
            "peak_acceleration": "rad/s^2 (th1, th2, th3), m/s^2 (d4)",
            "terminal_joint_error": "rad (th1, th2, th3), m (d4)",
            "terminal_joint_rate": "rad/s (th1, th2, th3), m/s (d4)",
            "limits": "velocity_limit rad/s (th1-th3), m/s (d4); acceleration_limit rad/s^2, "
            "m/s^2; residual_sway_deg, max_sway_deg deg; terminal_tol rad or m",
            "feasibility": "limit_use: peak / limit; peak_sway_deg: max |th5|, |th6| on [0, tf]",
            "maneuver": "q0, qf: rad (th1, th2, th3), m (d4); sway0: rad, rad/s; tf: s",
            "cost": "Gamma of eq. 27 on the nonlinear rollout; terminal_state_error |x_N - x_f|",
            "seconds": "wall time; plan_seconds = second call of the jitted planner",
        },
        "jax_version": jax.__version__,
        "jaxdp_version": __version__,
        "device": dev.platform
        if dev.device_kind == dev.platform
        else f"{dev.platform} ({dev.device_kind})",
        "x64": bool(jax.config.jax_enable_x64),
        "files": {},
    }
    arrays = {
        "us": p.us,
        "xs": p.xs,
        "quintic_us": q_us,
        "quintic_xs": q_xs,
        "eval_t": trd.t,
        "eval_xs": trd.x,
        "quintic_eval_xs": trq.x,
    }
    return summary, {k: np.asarray(v) for k, v in arrays.items()}


def _write_files(outdir: str, m, summary: dict, arrays: dict) -> dict:
    from . import io, plotting

    npz, csv = io.write_plan(
        os.path.join(outdir, "trajectory"),
        arrays["us"],
        arrays["xs"],
        m,
        arrays["quintic_us"],
        arrays["quintic_xs"],
        info={k: v for k, v in summary.items() if k != "files"},
        arrays={k: arrays[k] for k in ("eval_t", "eval_xs", "quintic_eval_xs")},
    )
    tf = summary["tf"]
    r = summary["residual_sway_deg"]
    title = (
        f"Maneuver {summary['maneuver']['name']}: {summary['method']} DP vs quintic "
        f"(N = {summary['steps']}, tf = {tf:g} s)\nresidual sway th5 / th6 after tf: quintic "
        f"{r['quintic'][0]:.3g} / {r['quintic'][1]:.3g} deg, DP {r['dp'][0]:.2g} / "
        f"{r['dp'][1]:.2g} deg"
    )
    png = os.path.join(outdir, "sway_joints.png")
    lines = {
        "quintic (5OP)": arrays["quintic_eval_xs"],
        f"DP ({summary['method']})": arrays["eval_xs"],
    }
    plotting.plot_plan(
        arrays["eval_t"],
        lines,
        tf,
        png,
        sway_t_end=tf + _HOLD_TIME,
        joints_t_end=tf * 1.2,
        title=title,
    )
    return {
        "npz": npz,
        "csv": csv,
        "png": png,
        "summary": os.path.join(outdir, "summary.json"),
    }


# --------------------------------------------------------------------------- output


def _row(label: str, q, d, ratio: bool, fmt="{:>12.4g}", width: int = 33) -> str:
    cells = [fmt.format(q), fmt.format(d)]
    if ratio:
        cells.append(fmt.format(d / q) if q > 0 else f"{'-':>12}")
    else:
        cells.append(f"{'':>12}")
    return f"{label:<{width}}" + " ".join(cells)


def format_table(summary: dict) -> str:
    """The human-readable table of a ``plan`` summary (as returned in the JSON)."""
    s = summary
    r = s["residual_sway_deg"]
    lines = [
        f"jaxdp plan: maneuver {s['maneuver']['name']}"
        + (f" (custom {', '.join(s['maneuver']['custom'])})" if s["maneuver"]["custom"] else "")
        + f", method {s['method']} ({s['discretization']}, {s['effort']} effort), "
        f"N = {s['steps']}, tf = {s['tf']:g} s, penalty {s['penalty']:g}, {s['dtype']} on "
        f"{s['device']}",
        f"{'':<33}{'quintic':>12} {'dp':>12} {'dp/quintic':>12}",
    ]
    for i, name in enumerate(("th5", "th6")):
        lines.append(_row(f"residual sway {name} [deg]", r["quintic"][i], r["dp"][i], True))
    blocks = (
        ("peak velocity", "peak_velocity", ("deg/s", "m/s"), True),
        ("peak acceleration", "peak_acceleration", ("deg/s^2", "m/s^2"), True),
        ("terminal error", "terminal_joint_error", ("deg", "m"), False),
    )
    for title, key, (ang, lin), ratio in blocks:
        for j, name in enumerate(_JOINTS):
            scale, unit = (1.0, lin) if j == 3 else (1 / _DEG, ang)
            q, d = s[key]["quintic"][j] * scale, s[key]["dp"][j] * scale
            lines.append(_row(f"{title} {name} [{unit}]", q, d, ratio))
    n = s["iterations"]
    if s["method"] == "iterated":
        status = "converged" if s["converged"] else "NOT converged (raise --passes)"
        passes = f"{n} iteration{'s' if n != 1 else ''}, {status}"
    else:
        passes = f"{n} {s['method'].upper()} pass{'es' if n != 1 else ''}"
    lines.append(
        f"DP: {passes}; cost {s['cost']:.4g}, terminal state error {s['terminal_state_error']:.3g}"
    )
    if "feasibility" in s:
        lines.extend(_feasibility_lines(s))
    lines.append(
        f"time: plan {s['plan_seconds']:.4f} s (jitted, second call); first call "
        f"{s['first_call_seconds']:.2f} s (compile ~{s['compile_seconds']:.2f} s)"
    )
    files = [v for v in s["files"].values() if v and v != "-"]
    if files:
        lines.append("wrote: " + ", ".join(files))
    return "\n".join(lines)


def _feasibility_lines(s: dict) -> list[str]:
    f, lim = s["feasibility"], s["limits"]
    bound = f"residual sway <= {lim['residual_sway_deg']:g} deg"
    if lim["max_sway_deg"] is not None:
        bound += f", sway <= {lim['max_sway_deg']:g} deg"
    lines = []
    for label in ("dp", "quintic"):
        v = f["violated"][label]
        state = "feasible" if f[label] else "NOT feasible (" + ", ".join(v) + ")"
        vel, acc = f["limit_use"]["velocity"][label], f["limit_use"]["acceleration"][label]
        jv, ja = max(range(4), key=vel.__getitem__), max(range(4), key=acc.__getitem__)
        lines.append(f"limits, {label}: {state}; largest use: velocity {100 * vel[jv]:.0f} % "
                     f"({_JOINTS[jv]}), acceleration {100 * acc[ja]:.0f} % ({_JOINTS[ja]})")
    lines[0] += f" [{bound}]"
    return lines


def _error(message: str) -> None:
    print(f"jaxdp: error: {message}", file=sys.stderr)


def _cmd_plan(args) -> int:
    try:
        name, m, params, config, custom = _setup(args)
        bounds = _bounds(args)
    except ValueError as e:
        _error(str(e))
        return EXIT_USAGE
    try:
        summary, arrays = _run(name, m, params, config, custom, bounds)
    except PlanFailed as e:
        _error(str(e))
        return EXIT_FAILED

    if not args.no_files:
        outdir = args.out or os.path.join("out", f"plan_{name}_{config.method}")
        summary["files"] = _write_files(outdir, m, summary, arrays)
    return _emit(args, summary, format_table)


def _cmd_evaluate(args) -> int:
    try:
        if not (math.isfinite(args.bandwidth) and args.bandwidth > 0):
            raise ValueError(
                f"--bandwidth must be a finite number of Hz > 0, got {args.bandwidth!r}"
            )
        if args.payload is not None and not (math.isfinite(args.payload) and args.payload > 0):
            raise ValueError(f"--payload must be a finite mass in kg > 0, got {args.payload!r}")
        name, m, params, config, custom = _setup(args)
    except ValueError as e:
        _error(str(e))
        return EXIT_USAGE
    try:
        import mujoco  # noqa: F401
    except ImportError:
        _error("jaxdp evaluate needs MuJoCo: pip install 'jaxdp-crane[sim]'")
        return EXIT_FAILED
    import numpy as np

    from .forwarder.evaluate import simulate_plans
    from .forwarder.servo import ServoGains

    plan_params = params._replace(hinge_coupling=1.0 if args.hinge == "physical" else 0.0)
    try:
        summary, arrays = _run(name, m, plan_params, config, custom)
    except PlanFailed as e:
        _error(str(e))
        return EXIT_FAILED
    sim_params = params if args.payload is None else params._replace(m=args.payload)
    gains = ServoGains(bandwidth_hz=(args.bandwidth,) * 4)
    t0 = time.perf_counter()
    run = simulate_plans(
        {"quintic": arrays["quintic_us"], "dp": arrays["us"]},
        m,
        sim_params,
        sim=args.sim,
        command=args.command,
        mode=args.interpolation,
        gains=gains,
        hold=_HOLD_TIME,
    )
    sim_seconds = time.perf_counter() - t0
    equations = {"residual_sway_deg": summary["residual_sway_deg"], "ratio": summary["ratio"]}
    res = np.degrees(run.residual_sway)
    residual = {"quintic": res[0].tolist(), "dp": res[1].tolist()}
    summary.update(
        command="evaluate",
        residual_sway_deg=residual,
        ratio=[_finite_or_none(d / q) if q > 0 else None for d, q in zip(res[1], res[0])],
        equations=equations,
        diverged={"quintic": bool(run.diverged[0]), "dp": bool(run.diverged[1])},
        sim=args.sim,
        command_kind=args.command,
        interpolation=args.interpolation,
        hinge=args.hinge,
        servo={"bandwidth_hz": list(gains.bandwidth_hz), "damping_ratio": list(gains.damping_ratio),
               "timestep": 1e-3, "rate_hz": 60.0},
        payload_mass=float(sim_params.m),
        simulate_seconds=sim_seconds,
    )
    summary["units"]["residual_sway_deg"] = "deg (th5, th6), measured in the simulator"
    if run.diverged.any() or not np.all(np.isfinite(res)):
        _error(f"the simulation diverged (quintic {bool(run.diverged[0])}, dp "
               f"{bool(run.diverged[1])}); try a lower --bandwidth")
        return EXIT_FAILED
    if not args.no_files:
        outdir = args.out or os.path.join("out", f"evaluate_{name}_{config.method}")
        summary["files"] = _write_sim_files(outdir, m, summary, arrays, run)
    return _emit(args, summary, format_evaluate_table)


def _write_sim_files(outdir: str, m, summary: dict, arrays: dict, run) -> dict:
    import numpy as np

    from . import plotting
    from .command import CommandedTrajectory, write_command_csv

    os.makedirs(outdir, exist_ok=True)
    files = {}
    for i, label in enumerate(run.labels):
        path = os.path.join(outdir, "command.csv" if label == "dp" else f"command_{label}.csv")
        write_command_csv(
            path, CommandedTrajectory(run.samples_t, run.samples_q[i], run.samples_qd[i])
        )
        files["command_csv" if label == "dp" else f"command_{label}_csv"] = path
    npz = os.path.join(outdir, "simulation.npz")
    np.savez(
        npz,
        t=run.t,
        x_dp=run.x[1],
        x_quintic=run.x[0],
        samples_t=run.samples_t,
        samples_q_dp=run.samples_q[1],
        samples_q_quintic=run.samples_q[0],
        us=arrays["us"],
        quintic_us=arrays["quintic_us"],
        info=json.dumps({k: v for k, v in summary.items() if k != "files"}),
    )
    csv_path = os.path.join(outdir, "simulation.csv")
    cols = ["t"] + [f"{lab}_{n}" for lab in ("quintic", "dp") for n in _JOINTS + ("th5", "th6")]
    table = np.column_stack(
        [run.t] + [run.x[i][:, [0, 2, 4, 6, 8, 10]] for i in range(2)]
    )
    np.savetxt(csv_path, table, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
    r = summary["residual_sway_deg"]
    png = os.path.join(outdir, "sway_joints.png")
    title = (
        f"Maneuver {summary['maneuver']['name']} in MuJoCo ({summary['sim']}, "
        f"{summary['command_kind']} 60 Hz command, {summary['interpolation']}): "
        f"{summary['method']} DP vs quintic\nresidual sway th5 / th6 after tf: quintic "
        f"{r['quintic'][0]:.3g} / {r['quintic'][1]:.3g} deg, DP {r['dp'][0]:.2g} / "
        f"{r['dp'][1]:.2g} deg"
    )
    tf = summary["tf"]
    plotting.plot_plan(
        run.t,
        {"quintic (5OP)": run.x[0], f"DP ({summary['method']})": run.x[1]},
        tf,
        png,
        sway_t_end=tf + _HOLD_TIME,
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
        f"(N = {s['steps']}, tf = {s['tf']:g} s, planned on the {s['hinge']} hinge), "
        f"{s['sim']} simulator, {s['command_kind']} 60 Hz command ({s['interpolation']}), "
        f"servos {s['servo']['bandwidth_hz'][0]:g} Hz, payload {s['payload_mass']:g} kg",
        f"{'':<40}{'quintic':>12} {'dp':>12} {'dp/quintic':>12}",
    ]
    for i, name in enumerate(("th5", "th6")):
        lines.append(_row(f"simulator: residual sway {name} [deg]", r["quintic"][i], r["dp"][i],
                          True, width=40))
    for i, name in enumerate(("th5", "th6")):
        lines.append(_row(f"equations: residual sway {name} [deg]", e["quintic"][i], e["dp"][i],
                          True, width=40))
    lines.append(
        f"time: plan {s['plan_seconds']:.4f} s (jitted), simulate {s['simulate_seconds']:.2f} s "
        "(both plans, command design included)"
    )
    files = [v for v in s["files"].values() if v and v != "-"]
    if files:
        lines.append("wrote: " + ", ".join(files))
    return "\n".join(lines)


def _emit(args, summary: dict, table) -> int:
    """Write the JSON summary (file, --json) and print the table; returns EXIT_OK."""
    if args.json is not None:
        summary["files"]["json"] = args.json
    text = json.dumps(summary, indent=2)
    if not args.no_files:
        with open(summary["files"]["summary"], "w") as f:
            f.write(text + "\n")
    if args.json is not None and args.json != "-":
        folder = os.path.dirname(args.json)
        if folder:
            os.makedirs(folder, exist_ok=True)
        with open(args.json, "w") as f:
            f.write(text + "\n")
    if not args.quiet:
        stream = sys.stderr if args.json == "-" else sys.stdout
        print(table(summary), file=stream)
    if args.json == "-":
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    return EXIT_OK


def _chunk_size_arg(value: str):
    """--chunk-size: an integer or 'auto' (argparse names the flag on a bad value)."""
    if value == "auto":
        return value
    try:
        return int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 or 'auto', got {value!r}")


def _cmd_sweep(args) -> int:
    from .planner import PlannerConfig
    from .sweep import SweepMismatch, SweepSettings, run_sweep

    try:
        if args.n < 1:
            raise ValueError(f"--n must be an integer >= 1, got {args.n}")
        if args.chunk_size != "auto" and args.chunk_size < 1:
            raise ValueError(f"--chunk-size must be an integer >= 1 or 'auto', got "
                             f"{args.chunk_size}")
        if args.steps < 2:
            raise ValueError(f"--steps must be an integer >= 2, got {args.steps}")
        if args.passes is not None and args.passes < 1:
            raise ValueError(f"--passes must be an integer >= 1, got {args.passes}")
        lo, hi = args.tf_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"--tf-range must be 0 < LO <= HI seconds, got {lo} {hi}")
        lo, hi = args.payload
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"--payload must be 0 < LO <= HI kg, got {lo} {hi}")
        if not (math.isfinite(args.sway_deg) and 0 <= args.sway_deg < 90):
            raise ValueError(f"--sway-deg must lie in [0, 90) deg, got {args.sway_deg}")
        if not (math.isfinite(args.sway_rate) and args.sway_rate >= 0):
            raise ValueError(f"--sway-rate must be >= 0 deg/s, got {args.sway_rate}")
        if not (math.isfinite(args.check_dt) and 0 < args.check_dt <= 0.1):
            raise ValueError(f"--check-dt must be a step in (0, 0.1] s, got {args.check_dt}")
        solver = PlannerConfig(method=args.method, solver=args.solver).validate().solver
        if args.fused and solver != "gramian":
            raise ValueError(f"--fused needs the Gramian solver (--method {args.method} uses "
                             f"{solver}): add --solver gramian, or use --method lnt or lcsi")
        if args.out is not None and os.path.exists(args.out) and not os.path.isdir(args.out):
            raise ValueError(f"--out must be a folder, got the file {args.out!r}")
    except ValueError as e:
        _error(str(e))
        return EXIT_USAGE
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    settings = SweepSettings(
        n=args.n, seed=args.seed, method=args.method, steps=args.steps, dtype=args.dtype,
        chunk_size=args.chunk_size, tf_range=tuple(args.tf_range), sway_deg=args.sway_deg,
        sway_rate_deg_s=args.sway_rate, payload_kg=tuple(args.payload), hinge=args.hinge,
        evaluate=args.evaluate, passes=args.passes, solver=args.solver, check_dt=args.check_dt,
        command=args.command, fused=args.fused,
    )
    out = args.out or os.path.join("out", f"sweep_{args.n}_seed{args.seed}")
    log = (lambda *a: print(*a, file=sys.stderr))
    try:
        summary = run_sweep(settings, out, progress=not args.no_progress, log=log)
    except SweepMismatch as e:
        _error(str(e))
        return EXIT_USAGE
    args.no_files = False
    return _emit(args, summary, format_sweep_table)


def format_sweep_table(s: dict) -> str:
    """The human-readable summary of a ``sweep``."""
    fmt = lambda v, spec: "-" if v is None else format(v, spec)
    reasons = ", ".join(f"{k}: {v}" for k, v in s["failure_reasons"].items() if v) or "none"
    lines = [
        f"jaxdp sweep: {s['n']} maneuvers (seed {s['settings']['seed']}), method "
        f"{s['settings']['method']}, N = {s['settings']['steps']}, {s['settings']['dtype']} on "
        f"{s['device_count']} x {s['device']}",
        f"failures: {s['failures']} ({reasons})",
        f"residual-sway ratio DP / quintic (worse of th5, th6): median "
        f"{fmt(s['ratio_median'], '.3g')}, p95 {fmt(s['ratio_p95'], '.3g')}, max "
        f"{fmt(s['ratio_max'], '.3g')}",
    ]
    if s.get("sim"):
        lines.append(f"in the simulator ({s['sim']}, plain 60 Hz command): median "
                     f"{fmt(s['sim_ratio_median'], '.3g')}, p95 {fmt(s['sim_ratio_p95'], '.3g')}"
                     f", diverged {s['sim_diverged']}")
    lines.append(
        f"throughput: {fmt(s['plans_per_second'], '.4g')} plans/s "
        + ("(one chunk: compilation included), " if s.get("plans_per_second_includes_compile")
           else "(after the first chunk), ")
        + 
        f"{fmt(s['plans_per_second_with_compile'], '.4g')} with compilation; "
        f"{s['planned_this_run']} planned this run"
        + (f", resumed at chunk {s['resumed_from_chunk']}" if s["resumed_from_chunk"] else "")
    )
    files = [v for v in s.get("files", {}).values() if v and v != "-"]
    if files:
        lines.append("wrote: " + ", ".join(files))
    return "\n".join(lines)


def _tf_search_setup(args):
    """Validate tf-search's options; return (names, scenarios, config, settings, outdir)."""
    if args.n is not None and args.n < 1:
        raise ValueError(f"--n must be an integer >= 1, got {args.n}")
    if args.steps < 2:
        raise ValueError(f"--steps must be an integer >= 2, got {args.steps}")
    if args.passes is not None and args.passes < 1:
        raise ValueError(f"--passes must be an integer >= 1, got {args.passes}")
    if args.iterations is not None and args.iterations < 0:
        raise ValueError(f"--iterations must be an integer >= 0, got {args.iterations}")
    if args.chunk_size < 1:
        raise ValueError(f"--chunk-size must be an integer >= 1, got {args.chunk_size}")
    if not (math.isfinite(args.check_dt) and 0 < args.check_dt <= 0.1):
        raise ValueError(f"--check-dt must be a step in (0, 0.1] s, got {args.check_dt}")
    _check_output_paths(args)
    bounds = _bounds(args)

    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from .planner import PlannerConfig
    from .scenarios import Scenarios, random_scenarios, stack_maneuvers
    from .tfsearch import TFSearchSettings

    dtype = jnp.float64 if args.dtype == "float64" else jnp.float32
    config = PlannerConfig(steps=args.steps, method=args.method, passes=args.passes,
                           discretization=args.discretization, solver=args.solver).validate()
    settings = TFSearchSettings(bounds=bounds)
    if args.iterations is not None:
        settings = settings._replace(iterations=args.iterations)
    settings = settings.validate()
    if args.maneuver is not None:
        from .crane.params import CraneParams
        from .maneuvers import maneuver

        names = list(dict.fromkeys(args.maneuver))
        m = stack_maneuvers([maneuver(k, dtype=dtype) for k in names])
        scen = Scenarios(m, jnp.full((len(names),), CraneParams().m, dtype))
        outdir = args.out or os.path.join("out", "tf_search_" + "-".join(names))
    else:
        scen = random_scenarios(args.n, seed=args.seed, dtype=dtype)
        names = [f"{i}" for i in range(args.n)]
        outdir = args.out or os.path.join("out", f"tf_search_{args.n}_seed{args.seed}")
    return names, scen, config, settings, outdir


def _cmd_tf_search(args) -> int:
    try:
        names, scen, config, settings, outdir = _tf_search_setup(args)
    except ValueError as e:
        _error(str(e))
        return EXIT_USAGE
    import jax
    import numpy as np

    from . import __version__, tfsearch
    from .crane.params import CraneParams
    from .limits import CONSTRAINT_NAMES

    hinge = args.hinge or ("physical" if args.evaluate else "paper")
    params = CraneParams(hinge_coupling=1.0 if hinge == "physical" else 0.0)
    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if not args.quiet else None
    if log:
        log(f"jaxdp tf-search: {len(names)} maneuver{'s' if len(names) != 1 else ''}, method "
            f"{config.method}, N = {config.steps} (compiling on the first chunk) ...")
    t0 = time.perf_counter()
    try:
        r = tfsearch.search_tf_batch(scen, config, settings, params, chunk_size=args.chunk_size,
                                     progress=not args.no_progress, check_dt=args.check_dt)
    except ValueError as e:
        _error(str(e))
        return EXIT_USAGE
    seconds = time.perf_counter() - t0
    distance = tfsearch.tip_distance(scen.maneuver, params)
    rep = r.report
    fl = lambda a: [_finite_or_none(float(v)) for v in np.asarray(a, np.float64).reshape(-1)]
    rows = lambda a, scale=1.0: [fl(np.asarray(v, np.float64) * scale) for v in a]
    cons = np.asarray(rep.constraints, np.float64)
    binding = [CONSTRAINT_NAMES[int(np.nanargmax(c))] if np.isfinite(c).any() else None
               for c in cons]
    codes = np.asarray(r.status).astype(int)
    dev = jax.devices()[0]
    summary = {
        "command": "tf-search",
        "n": len(names),
        "names": names,
        "tf_min": fl(r.tf_min),
        "status": [tfsearch.STATUS[int(c)] for c in codes],
        "status_code": codes.tolist(),
        "tf_below": fl(r.tf_below),
        "tf_warm": fl(r.bounds.quintic),
        "tf_lower": fl(r.bounds.lower),
        "tf_upper": fl(r.bounds.upper),
        "residual_sway_deg": rows(rep.residual_sway, 1 / _DEG),
        "peak_velocity": rows(rep.peak_velocity),
        "peak_acceleration": rows(rep.peak_acceleration),
        "limit_use_velocity": rows(cons[:, :4] + 1.0),
        "limit_use_acceleration": rows(cons[:, 4:8] + 1.0),
        "peak_sway_deg": rows(rep.peak_sway, 1 / _DEG),
        "binding": binding,
        "feasible": [bool(v) for v in np.asarray(rep.feasible)],
        "gradient_steps": np.asarray(r.gradient_steps).astype(int).tolist(),
        "probes": np.asarray(r.probes).astype(int).tolist(),
        "distance_m": fl(distance),
        "counts": {v: int(np.sum(codes == k)) for k, v in tfsearch.STATUS.items()},
        "method": config.method,
        "solver": config.solver,
        "discretization": config.discretization,
        "steps": config.steps,
        "passes": config.passes,
        "check_dt": args.check_dt,
        "hinge": hinge,
        "dtype": args.dtype,
        "seed": args.seed if args.n is not None else None,
        "settings": {k: (v._asdict() if hasattr(v, "_asdict") else v)
                     for k, v in settings._asdict().items()},
        "limits": _limits_json(params, settings.bounds),
        "seconds": seconds,
        "units": {"tf": "s", "peak_velocity": "rad/s (th1-th3), m/s (d4)",
                  "peak_acceleration": "rad/s^2 (th1-th3), m/s^2 (d4)",
                  "limit_use": "peak / limit", "distance_m": "boom-tip start-to-goal distance, m",
                  "seconds": "wall time of the search, compilation included"},
        "jax_version": jax.__version__,
        "jaxdp_version": __version__,
        "device": dev.platform if dev.device_kind == dev.platform
        else f"{dev.platform} ({dev.device_kind})",
        "files": {},
    }
    sim = None
    if args.evaluate:
        if log:
            log(f"executing the minimum-time plans and their quintics in {args.evaluate} ...")
        t1 = time.perf_counter()
        sim = tfsearch.simulate_tf_min(scen, r, config, params, sim=args.evaluate,
                                       command=args.command, chunk_size=args.chunk_size,
                                       progress=not args.no_progress)
        summary.update(
            sim=args.evaluate,
            sim_command=args.command,
            sim_residual_sway_deg=rows(sim["sim_residual_sway"], 1 / _DEG),
            sim_quintic_residual_sway_deg=rows(sim["sim_quintic_residual_sway"], 1 / _DEG),
            sim_ratio=rows(sim["sim_ratio"]),
            sim_diverged=[bool(v) for v in sim["sim_diverged"]],
            sim_within_threshold=[
                bool(ok) and bool(np.max(v) <= np.radians(settings.bounds.residual_sway_deg))
                for ok, v in zip(sim["simulated"], sim["sim_residual_sway"])],
            sim_seconds=time.perf_counter() - t1,
        )
    if not args.no_files:
        os.makedirs(outdir, exist_ok=True)
        files = {"summary": os.path.join(outdir, "summary.json"),
                 "npz": os.path.join(outdir, "results.npz"),
                 "progress_png": os.path.join(outdir, "search_progress.png"),
                 "distance_png": os.path.join(outdir, "tf_min_vs_distance.png")}
        m = scen.maneuver
        np.savez(files["npz"], names=np.asarray(names), tf_min=r.tf_min, status=r.status,
                 tf_below=r.tf_below, tf_history=r.tf_history, phase_history=r.phase_history,
                 violation_history=r.violation_history, smooth_history=r.smooth_history,
                 residual_sway=rep.residual_sway, peak_velocity=rep.peak_velocity,
                 peak_acceleration=rep.peak_acceleration, constraints=rep.constraints,
                 tf_warm=r.bounds.quintic, distance=distance, q0=np.asarray(m.q0),
                 qf=np.asarray(m.qf), sway0=np.asarray(m.sway0),
                 payload_mass=np.asarray(scen.payload_mass),
                 **(sim or {}))
        labels = names if len(names) <= 12 else None
        tfsearch.plot_progress(r, files["progress_png"], labels=labels)
        tfsearch.plot_tf_min(r, distance, files["distance_png"], labels=labels)
        summary["files"] = files
    if np.all(codes == 3):
        _error("no finite plan was found for any maneuver; try another --method or --steps")
        args.no_files = True
        _emit(args, summary, format_tf_search_table)
        return EXIT_FAILED
    return _emit(args, summary, format_tf_search_table)


def format_tf_search_table(s: dict) -> str:
    """The human-readable table of a ``tf-search`` summary."""
    lim = s["limits"]
    vl, al = lim["velocity_limit"], lim["acceleration_limit"]
    show = lambda v, a: "/".join(f"{x / _DEG:g}" for x in v[:3]) + f"/{v[3]:g}" + a
    bound = f"residual sway <= {lim['residual_sway_deg']:g} deg"
    if lim["max_sway_deg"] is not None:
        bound += f", sway <= {lim['max_sway_deg']:g} deg"
    lines = [
        f"jaxdp tf-search: {s['n']} maneuver{'s' if s['n'] != 1 else ''}, method {s['method']} "
        f"(N = {s['steps']}, {s.get('hinge', 'paper')} hinge), {bound}; "
        f"limits v {show(vl, ' deg/s, m/s')}, "
        f"a {show(al, ' deg/s^2, m/s^2')} (th1/th2/th3/d4)",
        f"{'case':<6}{'tf_min [s]':>11}{'warm [s]':>10}  {'status':<16}{'binding':<20}"
        f"{'residual th5/th6 [deg]':>24}{'max v use':>11}{'max a use':>11}",
    ]
    fmt = lambda v, spec: "-" if v is None else format(v, spec)
    shown = range(min(s["n"], 50))
    for i in shown:
        res = s["residual_sway_deg"][i]
        vu = [v for v in s["limit_use_velocity"][i] if v is not None]
        au = [v for v in s["limit_use_acceleration"][i] if v is not None]
        lines.append(
            f"{s['names'][i]:<6}{fmt(s['tf_min'][i], '.4f'):>11}{fmt(s['tf_warm'][i], '.3f'):>10}"
            f"  {s['status'][i]:<16}{(s['binding'][i] or '-'):<20}"
            f"{fmt(res[0], '.3g') + ' / ' + fmt(res[1], '.3g'):>24}"
            f"{(f'{100 * max(vu):.1f} %' if vu else '-'):>11}"
            f"{(f'{100 * max(au):.1f} %' if au else '-'):>11}"
        )
    if s["n"] > len(shown):
        lines.append(f"... ({s['n'] - len(shown)} more in the JSON)")
    if s.get("sim"):
        lines.append(f"in the simulator ({s['sim']}, {s['sim_command']} 60 Hz commands), "
                     "residual sway th5/th6 [deg] of the plan at tf_min and of the quintic at "
                     "the same tf:")
        for i in shown:
            res, q = s["sim_residual_sway_deg"][i], s["sim_quintic_residual_sway_deg"][i]
            flag = " DIVERGED" if s["sim_diverged"][i] else (
                "" if s["sim_within_threshold"][i] else "  above the threshold")
            lines.append(f"{s['names'][i]:<6}{fmt(res[0], '.3g') + ' / ' + fmt(res[1], '.3g'):>24}"
                         f"   quintic {fmt(q[0], '.3g')} / {fmt(q[1], '.3g')}{flag}")
        ok = sum(s["sim_within_threshold"])
        lines.append(f"{ok} of {s['n']} within {lim['residual_sway_deg']:g} deg in the "
                     f"simulator ({s['sim_seconds']:.1f} s)")
    counts = ", ".join(f"{k}: {v}" for k, v in s["counts"].items() if v)
    lines.append(f"status: {counts}; {s['seconds']:.2f} s (compilation included) on {s['device']}")
    files = [v for v in s["files"].values() if v and v != "-"]
    if files:
        lines.append("wrote: " + ", ".join(files))
    return "\n".join(lines)


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 plan failed, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: --help, --version (0) or a usage error (2)
        return e.code if isinstance(e.code, int) else EXIT_USAGE
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
