"""``jaxdp cycle``: one work-cycle move from a pick point to a drop point, clear of a work site.

The move is `jaxdp.cycle.plan_cycle`'s: the poses hanging the payload at the points, the
global path clear of the site, its timing within the limits, and the anti-sway plan along it
under the limits and the site's clearance (`jaxdp.plan_constrained` with ``reference=``),
judged for collisions at the plan's steps and for residual sway with the library's check
(`jaxdp.metrics.resimulate`, RK4 steps of at most 1 ms). The files are the trajectory (npz +
CSV, `jaxdp.io`), a 3-D figure of the move in the site (`jaxdp.plotting.plot_cycle`) and the
JSON summary.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from .. import units
from ..validation import SettingError
from . import args as cli_args
from .report import (
    EXIT_FAILED,
    EXIT_NOT_OK,
    EXIT_USAGE,
    device_name,
    emit,
    error,
    files_line,
    limits_json,
    notice,
)

__all__ = ["add_parser", "run", "cycle_summary", "format_table", "DEFAULT_OUT"]

#: The output folder without --out.
DEFAULT_OUT = os.path.join("out", "cycle")

EPILOG = """\
units: --pick and --drop are x, y, z of the payload's centre in the crane's base
  frame F_0 in metres (z_0 up, x_0 from the crane over the load space; the default
  site's ground is at z = -1.7 m); negative numbers need no quoting:
  --drop -3 2 -0.5. Outputs people read (table, JSON, CSV) use degrees, deg/s, deg/s^2 and m, m/s,
  m/s^2 for d4, each key or column naming its unit; cycle.npz is SI.

output (unless --no-files), in --out DIR (default out/cycle):
  cycle.npz      the plan's held inputs and states, the timed path (the plan's
                 nominal, as quintic_us/quintic_xs), via_points, path_q, the
                 body positions (bodies, (N + 1, 3, 3)), clearance_m per
                 payload and step, payloads_kg, states_by_payload; SI
  cycle.csv      as jaxdp plan's trajectory.csv; the quintic_* columns hold the
                 timed global path
  cycle_3d.png   the site's boxes and stakes, the path's via-points, the boom tip
                 and the swinging grapple and payload
  summary.json   the JSON summary (also written to --json FILE, '-' = stdout)

JSON keys: ok (the verdict: finite, collision-free, the constrained plan
  feasible, within the actuator limits and the joint ranges, residual sway <=
  --threshold at every payload judged, sway <= --max-sway if given, the goal
  reached), verdict {ok, finite, collision_free, feasible, within_limits,
  within_joint_ranges, residual_sway_ok, sway_ok, terminal_error_ok, reasons},
  collision_free (every body clear of every obstacle at every step of the plan,
  between its steps at 1 ms and while the grapple swings out after tf),
  min_clearance_m (at the plan's steps), min_clearance_check_m (over the 1 ms
  check), clearance_m (asked), nearest {body, obstacle, step, t_s, payload_kg},
  tf_s, residual_sway_deg (the worst over th5, th6 and the payloads judged),
  residual_sway_by_payload_deg ([th5, th6] per payload), payloads_kg, feasible,
  max_violation, limit_use {velocity, acceleration} (peak / limit per joint),
  joint_range {th1 .. d4} (how far each joint goes past its range over [0, tf],
  a fraction of the range's half-span, <= 0 within), path_deviation (the plan's
  largest distance from the global path's polyline in joint space [rad, m], at
  its steps), pick, drop {x_m, y_m, z_m}, pick_pose, drop_pose {th1_deg, ..,
  d4_m}, path {method, seed, margin_m, via_points, certified_clearance_m,
  length_s, iterations}, timed_path {tf_s, velocity_ratio, acceleration_ratio},
  steps, payload_range_kg, sample_payloads_kg, site, limits, plan_seconds (the
  constrained planning, compilation included on a first run), path_seconds,
  seconds, dtype, jax_version, jaxdp_version, device, x64, files; with
  --shortest: shortest {found, tf_min_s, tf_below_s (the longest tf found not ok
  below it), bang_bang_s (no move within the limits is shorter), path_tf_s,
  rel_tol, tried [{tf_s, ok, reasons}]}, the rest describing the move at
  tf_min_s; waypoints {tol, max_error (the largest joint error at the
  via-points' steps [rad, m]), steps} with --waypoint-tol, else null;
  path_following {tol, max_deviation} with --path-tol, else null.

exit codes: 0 the move is ok; 3 it is finite and its files are written, but not
  ok (see verdict.reasons); 1 the plan or its simulation is not finite; 2 bad
  input: a flag out of range, a site file that cannot be read or is malformed, a
  pick or drop out of reach or not clear of the site, or no path between them.

examples: jaxdp cycle --pick 4.24 0 1.72 --drop 4.13 4.13 -0.2
          jaxdp cycle --pick 4.24 0 1.72 --drop 4.13 4.13 -0.2 --path-tol 0.03
          jaxdp cycle --pick 4.24 0 1.72 --drop 4.13 4.13 -0.2 --payload-range 250 1500
          jaxdp cycle --site my_site.json --pick 4.24 0 1.72 --drop 4.13 4.13 -0.2 --json -
"""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "cycle",
        help="plan one work-cycle move from a pick point to a drop point, clear of a work site",
        description="Plan one move of the forwarder's work cycle: the payload from a pick "
        "point to a drop point (in the crane's base frame), along a global path clear of the "
        "work site, planned against sway under the actuator limits and a clearance from every "
        "obstacle; judge its clearance and residual sway; write the trajectory, a 3-D figure "
        "and a JSON summary.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    point = "x, y, z of the payload's centre in F_0 [m], the grapple hanging still"
    p.add_argument("--pick", nargs=3, type=float, metavar=("X", "Y", "Z"), required=True,
                   help=f"where the move starts: {point}")
    p.add_argument("--drop", nargs=3, type=float, metavar=("X", "Y", "Z"), required=True,
                   help=f"where the move ends: {point}")
    p.add_argument("--site", metavar="FILE", default=None,
                   help="the work site as JSON (jaxdp.cycle.save_site's form; default: "
                   "jaxdp.cycle.default_site(), a mid-size forwarder's)")
    p.add_argument("--payload-range", nargs=2, type=float, metavar=("LO", "HI"), default=None,
                   help="plan one move for every payload mass in [LO, HI] kg (0 < LO < HI; "
                   "5 Gauss-Lobatto samples) instead of the model's 495 kg, and judge it across "
                   "the range")
    p.add_argument("--clearance", type=float, default=0.05, metavar="M",
                   help="distance every body (boom tip, grapple, payload) keeps from every "
                   "obstacle at every step [m], >= 0 (default 0.05)")
    p.add_argument("--steps", type=int, default=350,
                   help="plan steps N (h = tf / N), >= 2 (default %(default)s)")
    p.add_argument("--tf", type=float, default=None, metavar="S",
                   help="the move's duration [s], > 0 (default: the global path's shortest "
                   "timing within the actuator limits)")
    p.add_argument("--waypoint-tol", type=float, default=None, metavar="TOL",
                   help="the waypoint-timed variant: the plan passes the global path's "
                   "via-points at the timed path's own times, each joint within TOL [rad, m], "
                   "> 0 (default: the path is the plan's reference and first guess only)")
    p.add_argument("--path-tol", type=float, default=None, metavar="M",
                   help="the path-following variant: at every step the joints keep within M "
                   "of the global path's polyline (Euclidean in joint space [rad, m]), at "
                   "whatever time, > 0 (default: free to leave the path wherever the "
                   "clearance allows)")
    p.add_argument("--shortest", action="store_true",
                   help="find the shortest ok move instead (jaxdp.cycle.shortest_cycle: from "
                   "the path's timing, bisected down to within --shortest-tol of the longest "
                   "tf found not ok); not with --tf")
    p.add_argument("--shortest-tol", type=float, default=0.02, metavar="REL",
                   help="--shortest stops when the shortest tf found ok is within this "
                   "fraction of the longest found not ok, in (0, 1) (default 0.02)")
    p.add_argument("--seed", type=int, default=0, metavar="K",
                   help="seed of the global path's planner (RRT-Connect), >= 0 (default 0)")
    cli_args.add_bounds_arguments(p)
    cli_args.add_output_arguments(p, DEFAULT_OUT)
    p.set_defaults(func=run)


def _site(path):
    """The site of --site (the default site without it) and its name for the summary."""
    from ..cycle.site import default_site, load_site

    if path is None:
        return default_site(), "default"
    try:
        return load_site(path), path
    except OSError as e:
        raise SettingError("--site", f"--site {path} cannot be read: {e.strerror or e}") from None
    except SettingError as e:
        raise SettingError("--site", f"--site: {e.message}") from None  # names the file


def run(args) -> int:
    from ..cycle.move import _tolerance, plan_cycle
    from ..cycle.path import NoPathError, PathConfig
    from ..cycle.shortest import shortest_cycle
    from ..planning.planner import PlannerConfig
    from ..validation import integer

    if args.shortest and args.tf is not None:
        error("--tf and --shortest exclude each other: --shortest chooses tf")
        return EXIT_USAGE
    _tolerance("waypoint_tol", args.waypoint_tol)  # named by its flag, before any work
    _tolerance("path_tol", args.path_tol)
    if not 0 < args.shortest_tol < 1:
        error(f"--shortest-tol must be in (0, 1), got {args.shortest_tol:g}")
        return EXIT_USAGE
    outdir = cli_args.check_outputs(args, "cycle", args.out or DEFAULT_OUT)
    cli_args.set_precision("float64")
    bounds = cli_args.safety_bounds(args)
    path_config = PathConfig(seed=args.seed).validate()
    cli_args.check_memory(PlannerConfig(steps=integer("steps", args.steps, 2)), "float64")
    site, site_name = _site(args.site)
    first = [True]

    def say(text: str) -> None:  # the first line says where compiled programs are kept
        if first[0]:
            notice(args, f"jaxdp cycle: {text}")
            first[0] = False
        elif not args.quiet:
            print(f"jaxdp cycle: {text} ...", file=sys.stderr, flush=True)

    options = dict(payload_range=args.payload_range, clearance=args.clearance,
                   steps=args.steps, path_config=path_config, bounds=bounds, progress=say,
                   waypoint_tol=args.waypoint_tol, path_tol=args.path_tol)
    shortest = None
    try:
        if args.shortest:
            shortest = shortest_cycle(site, args.pick, args.drop, rel_tol=args.shortest_tol,
                                      **options)
            move = shortest.move
        else:
            move = plan_cycle(site, args.pick, args.drop, tf=args.tf, **options)
    except NoPathError as e:
        error(f"no path from --pick to --drop clear of the site: {e.path.reason}; try another "
              "--seed, or a pick or drop further from the obstacles")
        return EXIT_USAGE
    if not move.finite:
        error(f"the move's plan or its simulation is not finite (N = {args.steps}, tf "
              f"{move.tf:g} s); try more --steps or a longer --tf")
        return EXIT_FAILED
    summary = cycle_summary(move, site_name, bounds, path_config)
    summary["waypoints"] = (None if args.waypoint_tol is None else
                            {"tol": args.waypoint_tol, "max_error": move.waypoint_error,
                             "steps": [int(k) for k in move.timed.via_index[1:-1]]})
    summary["path_following"] = (None if args.path_tol is None else
                                 {"tol": args.path_tol, "max_deviation": move.path_deviation})
    if shortest is not None:
        summary["shortest"] = {
            "found": shortest.found, "tf_min_s": shortest.tf_min if shortest.found else None,
            "tf_below_s": shortest.tf_below, "bang_bang_s": shortest.bang_bang,
            "path_tf_s": shortest.path_tf, "rel_tol": args.shortest_tol,
            "tried": [{"tf_s": t, "ok": ok, "reasons": list(r)} for t, ok, r in zip(
                shortest.tried_tf, shortest.tried_ok, shortest.tried_reasons)]}
    if outdir is not None:
        summary["files"] = write_files(outdir, move, site, summary)
    code = emit(args, summary, format_table)
    return code if summary["ok"] else EXIT_NOT_OK


def _xyz(p) -> dict:
    return {k: float(v) for k, v in zip(("x_m", "y_m", "z_m"), np.asarray(p, float))}


def cycle_summary(move, site_name: str, bounds, path_config) -> dict:
    """The JSON summary of a `jaxdp.cycle.CycleMove` planned with the verdict's `bounds`
    (`jaxdp.limits.SafetyBounds`) and the path's `path_config` (units in the keys)."""
    import jax

    from .._version import __version__
    from ..limits import ACTUATORS, CONSTRAINT_NAMES, RESIDUAL_SWAY, SWAY, TERMINAL
    from ..model.params import CraneParams
    from ..model.state import JOINT_NAMES

    g = np.asarray(move.constraints, float)
    met = lambda group: bool(np.all(g[group] <= 0))
    path = move.path
    samples = move.samples
    lo_hi = None if samples is None else [float(np.min(samples.params.m)),
                                         float(np.max(samples.params.m))]
    return {
        "command": "cycle",
        "ok": bool(move.ok),
        "verdict": {
            "ok": bool(move.ok),
            "finite": bool(move.finite),
            "collision_free": bool(move.collision_free),
            "feasible": bool(move.feasible),
            "within_limits": met(ACTUATORS),
            "within_joint_ranges": bool(np.all(np.asarray(move.joint_range) <= 0)),
            "residual_sway_ok": met(RESIDUAL_SWAY),
            "sway_ok": met(SWAY),
            "terminal_error_ok": met(TERMINAL),
            "reasons": list(move.reasons),
        },
        "collision_free": bool(move.collision_free),
        "min_clearance_m": float(move.min_clearance_m),
        "min_clearance_check_m": float(move.min_clearance_check_m),
        "clearance_m": float(move.clearance),
        "nearest": {"body": move.nearest.body, "obstacle": move.nearest.obstacle,
                    "step": move.nearest.step, "t_s": move.nearest.t,
                    "payload_kg": move.nearest.payload_kg},
        "tf_s": float(move.tf),
        "residual_sway_deg": float(move.residual_sway_deg),
        "residual_sway_by_payload_deg": np.asarray(move.residual_sway_by_payload_deg,
                                                   float).tolist(),
        "payloads_kg": np.asarray(move.payloads_kg, float).tolist(),
        "feasible": bool(move.feasible),
        "max_violation": float(move.constrained.max_violation),
        "limit_use": {kind: dict(zip(JOINT_NAMES, (g[sl] + 1.0).tolist()))
                      for kind, sl in (("velocity", slice(0, 4)),
                                       ("acceleration", slice(4, 8)))},
        "constraints": dict(zip(CONSTRAINT_NAMES, g.tolist())),
        "joint_range": dict(zip(JOINT_NAMES, np.asarray(move.joint_range, float).tolist())),
        "path_deviation": float(move.path_deviation),
        "pick": _xyz(move.pick),
        "drop": _xyz(move.drop),
        "pick_pose": units.joint_dict(move.q_pick),
        "drop_pose": units.joint_dict(move.q_drop),
        "path": {
            "method": path.method,
            "seed": int(path_config.seed),
            "margin_m": float(path_config.margin),
            "via_points": [units.joint_dict(q) for q in path.via_points],
            "certified_clearance_m": float(path.min_clearance),
            "length_s": float(path.length),
            "iterations": int(path.iterations),
        },
        "timed_path": {"tf_s": float(move.timed.tf),
                       "velocity_ratio": float(move.timed.velocity_ratio),
                       "acceleration_ratio": float(move.timed.acceleration_ratio)},
        "steps": int(move.constrained.plan.us.shape[0]),
        "payload_range_kg": lo_hi,
        "sample_payloads_kg": (None if samples is None else
                               np.asarray(samples.params.m, float).tolist()),
        "site": site_name,
        "limits": limits_json(CraneParams(), bounds),
        "plan_seconds": float(move.plan_seconds),
        "path_seconds": float(move.path_seconds),
        "seconds": float(move.seconds),
        "dtype": str(np.asarray(move.constrained.plan.us).dtype),
        "jax_version": jax.__version__,
        "jaxdp_version": __version__,
        "device": device_name(),
        "x64": bool(jax.config.jax_enable_x64),
        "files": {},
    }


def _positions(xs):
    """Body positions (..., 3, 3) of states (..., 12) (`jaxdp.cycle.site.body_positions`)."""
    import jax

    from ..cycle.site import body_positions
    from ..model.params import CraneParams

    xs = np.asarray(xs)
    flat = xs.reshape(-1, 12)
    out = jax.vmap(lambda x: body_positions(x, CraneParams()))(flat)
    return np.asarray(out).reshape(xs.shape[:-1] + (3, 3))


def write_files(outdir: str, move, site, summary: dict) -> dict:
    """cycle.npz and cycle.csv (`jaxdp.io.write_plan`: the plan, and the timed path as its
    nominal), cycle_3d.png (`jaxdp.plotting.plot_cycle`); the paths by kind."""
    from .. import io, plotting
    from ..cycle.path import hanging_state

    plan = move.constrained.plan
    bodies = _positions(plan.xs)
    by_payload = _positions(move.states_by_payload)
    via = np.asarray(_positions(np.stack([np.asarray(hanging_state(q))
                                          for q in move.path.via_points])))[:, 2]
    npz, csv = io.write_plan(
        os.path.join(outdir, "cycle"), plan.us, plan.xs, move.maneuver, plan.nominal_us,
        plan.nominal_xs, info={k: v for k, v in summary.items() if k != "files"},
        arrays={"via_points": move.path.via_points, "path_q": move.timed.q, "bodies": bodies,
                "clearance_m": move.clearance_m, "payloads_kg": move.payloads_kg,
                "states_by_payload": move.states_by_payload})
    s = summary
    title = (f"jaxdp cycle: tf {s['tf_s']:.3g} s, min clearance {s['min_clearance_m']:.3f} m "
             f"({s['nearest']['body']} - {s['nearest']['obstacle']}), residual sway "
             f"{s['residual_sway_deg']:.2g} deg, {'ok' if s['ok'] else 'NOT ok'}")
    if move.samples is None:
        lines = {"": bodies}
    else:
        lines = {f"{w:.0f} kg": b for w, b in zip(move.payloads_kg, by_payload)}
    png = os.path.join(outdir, "cycle_3d.png")
    plotting.plot_cycle(site, lines, via, png, title=title)
    return {"npz": npz, "csv": csv, "png": png, "summary": os.path.join(outdir, "summary.json")}


def format_table(summary: dict) -> str:
    """The human-readable account of a ``cycle`` summary (as returned in the JSON)."""
    s = summary
    xyz = lambda p: f"({p['x_m']:g}, {p['y_m']:g}, {p['z_m']:g}) m"
    pose = lambda q: ", ".join(f"{k.rsplit('_', 1)[0]} {v:.4g} {k.rsplit('_', 1)[1]}"
                               for k, v in q.items())
    path, near, v = s["path"], s["nearest"], s["verdict"]
    vel, acc = s["limit_use"]["velocity"], s["limit_use"]["acceleration"]
    jv, ja = max(vel, key=vel.__getitem__), max(acc, key=acc.__getitem__)
    lines = [
        f"jaxdp cycle: pick {xyz(s['pick'])} -> drop {xyz(s['drop'])}, site {s['site']}, "
        f"N = {s['steps']}, {s['dtype']} on {s['device']}",
        f"poses: pick {pose(s['pick_pose'])}; drop {pose(s['drop_pose'])}",
        f"global path: {path['method']} (seed {path['seed']}), {len(path['via_points'])} "
        f"via-points, certified clearance {path['certified_clearance_m']:.3f} m hanging still "
        f"(margin {path['margin_m']:g} m), {path['length_s']:.3g} s at the velocity limits",
        f"move: tf {s['tf_s']:.4g} s (the timed path alone: velocity use "
        f"{100 * s['timed_path']['velocity_ratio']:.0f} %, acceleration use "
        f"{100 * s['timed_path']['acceleration_ratio']:.0f} %)",
        f"clearance: min {s['min_clearance_m']:.4f} m (asked {s['clearance_m']:g} m), the "
        f"{near['body']} nearest {near['obstacle']} at t = {near['t_s']:.3g} s"
        + (f" with {near['payload_kg']:g} kg" if s["payload_range_kg"] else "")
        + ("; collision-free" if s["collision_free"] else "; NOT collision-free"),
    ]
    if s["payload_range_kg"]:
        lo, hi = s["payload_range_kg"]
        lines.append(f"payload range {lo:g}-{hi:g} kg ({len(s['sample_payloads_kg'])} "
                     f"Gauss-Lobatto samples), judged at {len(s['payloads_kg'])} payloads:")
        lines.append(f"  {'payload [kg]':<14}{'th5 [deg]':>12}{'th6 [deg]':>12}")
        for w, (a, b) in zip(s["payloads_kg"], s["residual_sway_by_payload_deg"]):
            lines.append(f"  {w:<14g}{a:>12.3g}{b:>12.3g}")
    lines += [
        f"residual sway: {s['residual_sway_deg']:.3g} deg (max |th5|, |th6| over the 6 s "
        f"after tf{', worst payload' if s['payload_range_kg'] else ''}; threshold "
        f"{s['limits']['residual_sway_deg']:g} deg)",
        f"constrained plan: {'feasible' if s['feasible'] else 'NOT feasible'} (largest "
        f"violation {s['max_violation']:.3g}); largest use: velocity {100 * vel[jv]:.1f} % "
        f"({jv}), acceleration {100 * acc[ja]:.1f} % ({ja}); joint ranges "
        + ("kept" if v["within_joint_ranges"] else "NOT kept"),
        f"path: the plan's largest distance from the global path {s['path_deviation']:.3g} "
        "[rad, m]" + (f" (--path-tol {s['path_following']['tol']:g})"
                      if s.get("path_following") else ""),
        "verdict: ok (collision-free, feasible, within the limits and the tolerances)"
        if v["ok"] else "verdict: NOT ok (" + ", ".join(v["reasons"]) + ")",
        f"time: path {s['path_seconds']:.2f} s, plan {s['plan_seconds']:.2f} s (compilation "
        f"included on a first run), {s['seconds']:.2f} s in all",
    ]
    return "\n".join(lines + files_line(s))
