"""``jaxdp tf-search``: the shortest feasible maneuver time of each maneuver (`jaxdp.search`)."""

from __future__ import annotations

import argparse
import os
import sys
import time

from .. import units
from ..model.state import JOINT_NAMES
from . import args as cli_args
from .report import (
    EXIT_FAILED,
    EXIT_NOT_OK,
    device_name,
    emit,
    error,
    files_line,
    finite_or_none,
    limits_json,
    notice,
)

__all__ = ["add_parser", "run", "format_tf_search_table"]

EPILOG = """\
A tf is feasible (its plan ok) when its joint rates and accelerations stay within the crane's
limits (CraneParams.velocity_limit, acceleration_limit; assumed defaults: slew
30 deg/s and 30 deg/s^2, lift 20 and 25, fold 25 and 30, telescope 0.8 m/s and
1 m/s^2), its joints within their ranges over [0, tf] (CraneParams.joint_lower,
joint_upper), its residual sway (max |th5|, |th6| over [tf, tf + 6 s], nonlinear model,
<= 1 ms RK4) is at most --threshold, the sway during the maneuver at most --max-sway
(if given) and the goal is reached (1e-3 rad or m). The search: Adam on log tf over an
augmented Lagrangian of smooth surrogates from the quintic warm start, then a
bracketing bisection on the true metrics (jaxdp.search).

output (unless --no-files), in --out DIR:
  summary.json            the JSON summary (also --json FILE, '-' = stdout)
  results.npz             per-case arrays (tf_min, status, histories, constraints,
                          joint_range, scenarios)
  search_progress.png     tf at each gradient step and polish probe, per maneuver
  tf_min_vs_distance.png  minimum tf against the boom tip's start-to-goal distance

JSON keys: names, tf_min [s] (one per maneuver; null if none), status (converged,
  infeasible, iteration limit, not finite), status_code, tf_below (largest infeasible
  tf found below tf_min), tf_warm (quintic at the limits), tf_lower, tf_upper (search
  interval), residual_sway_deg [[th5, th6]], peak_velocity, peak_acceleration (SI, one
  per joint), limit_use_velocity, limit_use_acceleration (peak / limit),
  joint_range (how far each joint goes past its range over [0, tf], a fraction of
  its half-span, <= 0 within), peak_sway_deg, binding (the constraint closest to
  its bound at tf_min, a joint range included), ok (every maneuver converged),
  ok_each, feasible (the plan at tf_min within the actuator limits and the joint
  ranges), gradient_steps, probes, distance_m, settings, limits, seconds, device,
  files.

With --payload-range LO HI the plan at each tf is the robust plan for payloads in
[LO, HI] kg (jaxdp.plan_robust, --samples, --placement, --robust-form) and it is
feasible only if it is on every payload sample: the shortest robust maneuver. The
JSON then has robust {payload_range_kg, samples, placement, form,
sample_payloads_kg}, and its residual sway and limit use are the worst sample's.

exit codes: 0 every maneuver's search converged (ok: a verified tf_min with an
  infeasible tf within 0.1 % below it, or tf_min at the lower bound); 3 some did
  not (infeasible, iteration limit or not finite: see status; ok_each says
  which); 1 no finite plan at all; 2 bad input.

examples: jaxdp tf-search --maneuver A B C --json -
          jaxdp tf-search --n 20 --seed 1 --method lnt --steps 100
          jaxdp tf-search --maneuver B --payload-range 250 1500 --check-dt 0.02
"""



def add_parser(sub) -> None:
    from ..model.maneuvers import MANEUVERS
    from ..planning.linearize import DISCRETIZATIONS
    from ..planning.planner import METHODS, SOLVERS, PlannerConfig
    from ..simulator.execute import SIMULATORS
    from ..simulator.feedforward import COMMANDS

    defaults = PlannerConfig()
    t = sub.add_parser(
        "tf-search",
        help="find the shortest feasible maneuver time tf (actuator limits, joint ranges, "
             "residual sway)",
        description="Minimum-time search: for each maneuver, the smallest tf whose DP plan "
        "stays within the actuator limits and leaves at most --threshold deg of residual sway "
        "(gradient-based, batched over maneuvers).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    which = t.add_mutually_exclusive_group(required=True)
    which.add_argument("--maneuver", nargs="+", type=str.upper, choices=tuple(MANEUVERS),
                       help="the paper's maneuvers (one or more of A B C)")
    which.add_argument("--n", type=int, help="number of seeded random maneuvers, >= 1 "
                       "(jaxdp.fleet.random_scenarios: random initial sway and payload)")
    t.add_argument("--seed", type=int, default=0, help="scenario seed for --n (default 0)")
    cli_args.add_bounds_arguments(t)
    t.add_argument("--method", default=defaults.method, choices=METHODS,
                   help="planner method (default %(default)s)")
    t.add_argument("--discretization", default=defaults.discretization,
                   choices=DISCRETIZATIONS,
                   help="linearized step model: RK4-step Jacobian (default) or Euler, eq. 35")
    t.add_argument("--steps", type=int, default=defaults.steps,
                   help="DP steps N (fixed; h = tf / N), >= 2 (default %(default)s)")
    t.add_argument("--passes", type=int, default=None,
                   help="LCSI passes or iterated's maximum iterations, >= 1 (default 4 / 8)")
    t.add_argument("--solver", default=None, choices=SOLVERS, help=cli_args.SOLVER_HELP)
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
    cli_args.add_force_argument(t)
    t.add_argument("--json", metavar="FILE", default=None,
                   help="also write the JSON summary to FILE; '-' writes it to stdout (the "
                   "table then goes to stderr)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--quiet", action="store_true", help="print no table")
    cli_args.add_robust_arguments(t)
    t.set_defaults(func=run)


def setup(args):
    """The validated (names, scenarios, config, settings, check_dt, outdir) of the options."""
    from ..fleet.scenarios import RandomScenarios, Scenarios, stack_maneuvers
    from ..metrics import validate_check_dt
    from ..model.maneuvers import maneuver
    from ..model.params import CraneParams
    from ..search.tf import TFSearchSettings
    from ..validation import integer

    random = RandomScenarios(n=args.n, seed=args.seed).validate() if args.n is not None else None
    config = cli_args.planner_config(args)
    settings = TFSearchSettings(bounds=cli_args.safety_bounds(args))
    if args.iterations is not None:
        settings = settings._replace(iterations=args.iterations)
    settings = settings.validate()
    integer("chunk_size", args.chunk_size, 1)
    check_dt = validate_check_dt(args.check_dt)
    default = ("tf_search_" + "-".join(dict.fromkeys(args.maneuver)) if random is None
               else f"tf_search_{args.n}_seed{args.seed}")
    cli_args.check_outputs(args, "tf-search", args.out or os.path.join("out", default))
    dtype = cli_args.set_precision(args.dtype)
    cli_args.check_memory(config, args.dtype, cases=args.n or len(args.maneuver),
                          chunk=args.chunk_size)
    import jax.numpy as jnp

    if random is None:
        names = list(dict.fromkeys(args.maneuver))
        m = stack_maneuvers([maneuver(k, dtype=dtype) for k in names])
        scen = Scenarios(m, jnp.full((len(names),), CraneParams().m, dtype))
        outdir = args.out or os.path.join("out", "tf_search_" + "-".join(names))
    else:
        scen = random.draw(dtype=dtype)
        names = [f"{i}" for i in range(args.n)]
        outdir = args.out or os.path.join("out", f"tf_search_{args.n}_seed{args.seed}")
    return names, scen, config, settings, check_dt, outdir


def run(args) -> int:
    names, scen, config, settings, check_dt, outdir = setup(args)
    import jax
    import numpy as np

    from .. import io
    from .._version import __version__
    from ..limits import CONSTRAINT_NAMES, JOINT_RANGE_NAMES
    from ..model.kinematics import tip_distance
    from ..model.params import CraneParams
    from ..search import plots, tf

    hinge = args.hinge or ("physical" if args.evaluate else "paper")
    params = CraneParams().with_hinge(hinge)
    samples = cli_args.robust_samples(args, params)
    if samples is not None and args.evaluate:
        from ..validation import SettingError

        raise SettingError("--evaluate", "--evaluate executes single-payload plans; it cannot "
                           "be combined with --payload-range")
    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if not args.quiet else None
    notice(args, f"jaxdp tf-search: {len(names)} maneuver{'s' if len(names) != 1 else ''}, "
           f"method {config.method}, N = {config.steps}: compiling the search on the first chunk")
    t0 = time.perf_counter()
    r = tf.search_tf_batch(scen, config, settings, params if samples is None else samples,
                           chunk_size=args.chunk_size, progress=not args.no_progress,
                           check_dt=check_dt, form=args.robust_form)
    seconds = time.perf_counter() - t0
    distance = np.asarray(tip_distance(scen.maneuver, params))
    rep = r.report
    fl = lambda a: [finite_or_none(float(v)) for v in np.asarray(a, np.float64).reshape(-1)]
    rows = lambda a, scale=1.0: [fl(np.asarray(v, np.float64) * scale) for v in a]
    joints = lambda a, order: [units.joint_dict(v, order) for v in np.asarray(a)]
    use = lambda a: [dict(zip(JOINT_NAMES, fl(v))) for v in a]
    cons = np.asarray(rep.constraints, np.float64)
    ranges = np.asarray(rep.joint_range, np.float64)
    names_all = CONSTRAINT_NAMES + JOINT_RANGE_NAMES
    binding = [names_all[int(np.nanargmax(c))] if np.isfinite(c).any() else None
               for c in np.concatenate([cons, ranges], axis=1)]
    codes = np.asarray(r.status).astype(int)
    summary = {
        "command": "tf-search",
        "n": len(names),
        "names": names,
        "tf_min_s": fl(r.tf_min),
        "status": [tf.STATUS[int(c)] for c in codes],
        "status_code": codes.tolist(),
        "tf_below_s": fl(r.tf_below),
        "tf_warm_s": fl(r.bounds.quintic),
        "tf_lower_s": fl(r.bounds.lower),
        "tf_upper_s": fl(r.bounds.upper),
        "residual_sway_deg": rows(rep.residual_sway, units.DEG_PER_RAD),
        "peak_velocity": joints(rep.peak_velocity, "rate"),
        "peak_acceleration": joints(rep.peak_acceleration, "acceleration"),
        "limit_use_velocity": use(cons[:, :4] + 1.0),
        "limit_use_acceleration": use(cons[:, 4:8] + 1.0),
        "joint_range": use(ranges),
        "peak_sway_deg": rows(rep.peak_sway, units.DEG_PER_RAD),
        "binding": binding,
        "ok": bool(np.all(codes == 0)),
        "ok_each": [bool(v) for v in codes == 0],
        "feasible": [bool(v) for v in np.asarray(rep.feasible)],
        "gradient_steps": np.asarray(r.gradient_steps).astype(int).tolist(),
        "probes": np.asarray(r.probes).astype(int).tolist(),
        "distance_m": fl(distance),
        "counts": {v: int(np.sum(codes == k)) for k, v in tf.STATUS.items()},
        "method": config.method,
        "solver": config.solver,
        "discretization": config.discretization,
        "steps": config.steps,
        "passes": config.passes,
        "check_dt_s": check_dt,
        "hinge": hinge,
        "dtype": args.dtype,
        "seed": args.seed if args.n is not None else None,
        "settings": settings.to_json(),
        "limits": limits_json(params, settings.bounds),
        "seconds": seconds,
        "units": {"keys": "a key's suffix is its unit (_s, _deg, _deg_s, _m, ...); per-joint "
                          "values are objects keyed th1.., d4..",
                  "limit_use": "peak / limit", "distance_m": "boom-tip start-to-goal distance",
                  "seconds": "wall time of the search, compilation included"},
        "jax_version": jax.__version__,
        "jaxdp_version": __version__,
        "device": device_name(),
        "files": {},
    }
    if samples is not None:
        summary["robust"] = {
            "payload_range_kg": [float(v) for v in args.payload_range],
            "samples": samples.count, "placement": args.placement, "form": args.robust_form,
            "sample_payloads_kg": [float(v) for v in np.asarray(samples.params.m)],
            "judged": "every value is the worst sample's; a plan is feasible on every sample"}
    sim = None
    if args.evaluate:
        if log:
            log(f"executing the minimum-time plans and their quintics in {args.evaluate} ...")
        t1 = time.perf_counter()
        from ..search.evaluate import evaluate_tf_min

        sim = evaluate_tf_min(scen, r, config, params, sim=args.evaluate, command=args.command,
                              chunk_size=args.chunk_size, progress=not args.no_progress)
        summary.update(
            sim=args.evaluate,
            sim_command=args.command,
            sim_residual_sway_deg=rows(sim["sim_residual_sway"], units.DEG_PER_RAD),
            sim_quintic_residual_sway_deg=rows(sim["sim_quintic_residual_sway"],
                                               units.DEG_PER_RAD),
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
        io.write_npz_atomic(
            files["npz"], names=np.asarray(names), tf_min=r.tf_min, status=r.status,
            tf_below=r.tf_below, tf_history=r.tf_history, phase_history=r.phase_history,
            violation_history=r.violation_history, smooth_history=r.smooth_history,
            residual_sway=rep.residual_sway, peak_velocity=rep.peak_velocity,
            peak_acceleration=rep.peak_acceleration, constraints=rep.constraints,
            joint_range=rep.joint_range, tf_warm=r.bounds.quintic, distance=distance,
            q0=np.asarray(m.q0), qf=np.asarray(m.qf), sway0=np.asarray(m.sway0),
            payload_mass=np.asarray(scen.payload_mass), **(sim or {}))
        labels = names if len(names) <= 12 else None
        plots.plot_search_progress(r, files["progress_png"], labels=labels)
        plots.plot_tf_min(r, distance, files["distance_png"], labels=labels)
        summary["files"] = files
    if np.all(codes == 3):
        error("no finite plan was found for any maneuver; try another --method or --steps")
        emit(args, summary, format_tf_search_table, write_summary_file=False)
        return EXIT_FAILED
    code = emit(args, summary, format_tf_search_table)
    return code if summary["ok"] else EXIT_NOT_OK


def format_tf_search_table(s: dict) -> str:
    """The human-readable table of a ``tf-search`` summary."""
    lim = s["limits"]
    vl, al = lim["velocity_limit"], lim["acceleration_limit"]
    show = lambda v, a: "/".join(f"{x:g}" for x in v.values()) + a
    bound = f"residual sway <= {lim['residual_sway_deg']:g} deg"
    if lim["max_sway_deg"] is not None:
        bound += f", sway <= {lim['max_sway_deg']:g} deg"
    lines = [
        f"jaxdp tf-search: {s['n']} maneuver{'s' if s['n'] != 1 else ''}, method {s['method']} "
        f"(N = {s['steps']}, {s.get('hinge', 'paper')} hinge), {bound}; "
        f"limits v {show(vl, ' deg/s, m/s')}, "
        f"a {show(al, ' deg/s^2, m/s^2')} (th1/th2/th3/d4)",
        *([] if "robust" not in s else [
            f"robust for {s['robust']['payload_range_kg'][0]:g}-"
            f"{s['robust']['payload_range_kg'][1]:g} kg ({s['robust']['samples']} "
            f"{s['robust']['placement']} samples, form {s['robust']['form']}): feasible on "
            "every sample, the worst sample's values"]),
        f"{'case':<6}{'tf_min [s]':>11}{'warm [s]':>10}  {'status':<16}{'binding':<20}"
        f"{'residual th5/th6 [deg]':>24}{'max v use':>11}{'max a use':>11}",
    ]
    fmt = lambda v, spec: "-" if v is None else format(v, spec)
    shown = range(min(s["n"], 50))
    for i in shown:
        res = s["residual_sway_deg"][i]
        vu = [v for v in s["limit_use_velocity"][i].values() if v is not None]
        au = [v for v in s["limit_use_acceleration"][i].values() if v is not None]
        lines.append(
            f"{s['names'][i]:<6}{fmt(s['tf_min_s'][i], '.4f'):>11}"
            f"{fmt(s['tf_warm_s'][i], '.3f'):>10}"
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
    return "\n".join(lines + files_line(s))
