"""``jaxdp plan``: plan one maneuver by DP and compare it with the quintic baseline.

Both plans are judged on the nonlinear model with the library's standard check
(`jaxdp.metrics.resimulate`, RK4 steps of at most 1 ms), so numbers are comparable across N
and discretizations, and their joints against the crane's joint ranges over [0, tf], exactly
(`jaxdp.limits.joint_range_use`: a plan that leaves a range is neither feasible nor ok); the
files are the trajectory (npz + CSV, `jaxdp.io`), a figure of the sway and the joints
(`jaxdp.plotting`) and the JSON summary.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from .. import units
from ..metrics import HOLD_TIME
from ..model.state import JOINT_NAMES, LINEAR_JOINT
from . import args as cli_args
from . import compiled
from .report import (
    EXIT_FAILED,
    EXIT_NOT_OK,
    PlanFailed,
    device_name,
    emit,
    error,
    files_line,
    finite_or_none,
    limits_json,
    notice,
    optimizer_line,
    row,
    verdict_json,
    verdict_line,
)

__all__ = ["add_parser", "run", "plan_summary", "format_table"]

EPILOG = """\
units: --q0/--qf are th1,th2,th3 in degrees and d4 in metres; --sway0 is
  th5,th5_dot,th6,th6_dot in deg and deg/s. Write negative lists with '=':
  --qf=-30,-30,35,1.2. Outputs people read (table, JSON, CSV) use degrees,
  deg/s, deg/s^2 and m, m/s, m/s^2 for d4, each key or column naming its unit
  (th1_deg, th1_dot_deg_s, d4_ddot_m_s2, tf_s); trajectory.npz is SI.

output (unless --no-files), in --out DIR:
  trajectory.npz   arrays (states, held inputs, quintic, evaluation trajectories), SI
  trajectory.csv   t_s, joints, rates, accelerations, th5_deg, th6_deg, then quintic_*
  sway_joints.png  sway angles over [0, tf + 6 s] and joint trajectories, quintic vs DP
  summary.json     the JSON summary (also written to --json FILE, '-' = stdout)

JSON keys: residual_sway_deg {quintic: [th5, th6], dp: [th5, th6]}, ratio
  (dp / quintic), peak_velocity {quintic, dp: {th1_deg_s, th2_deg_s, th3_deg_s,
  d4_m_s}}, peak_acceleration {.._deg_s2, d4_m_s2}, terminal_joint_error
  {.._deg, d4_m}, terminal_joint_rate {.._deg_s, d4_m_s}, ok (the verdict: the DP
  plan finite, within the actuator limits and the joint ranges, residual sway <=
  --threshold, sway <= --max-sway if given, goal reached within the terminal
  tolerance), verdict {ok, finite, valid, converged, feasible,
  within_joint_ranges, residual_sway_ok, sway_ok, terminal_error_ok, reasons (the
  bounds missed; a joint past its range as "joint range d4 exceeded by 0.0101
  m")}, feasible (the DP plan within the actuator limits and the joint ranges),
  feasibility {quintic, dp, ok {quintic, dp}, violated {quintic, dp},
  limit_use {velocity, acceleration} {quintic, dp: {th1, .., d4}} (peak / limit),
  joint_range {quintic, dp: {th1, .., d4}} (how far each joint goes past its range
  over [0, tf], a fraction of the range's half-span, <= 0 within),
  peak_sway_deg}, limits {velocity_limit, acceleration_limit, terminal_tol
  (per joint, units in the keys), residual_sway_deg, max_sway_deg}, iterations,
  converged, cost, terminal_state_error, plan_seconds (second call of the jitted
  planner), compile_seconds, first_call_seconds, method, solver, discretization,
  effort, steps, tf_s, penalty, passes, substeps, dtype, maneuver {name,
  description, custom, q0, qf {th1_deg, .., d4_m}, tf_s, sway0 {th5_deg,
  th5_dot_deg_s, th6_deg, th6_dot_deg_s}}, evaluation, units, jax_version,
  jaxdp_version, device, x64, files; with --within-limits also within_limits
  {feasible, max_violation, multiplier_updates, balance_rounds, sample_weights}; with
  --payload-range also robust
  {payload_range_kg, samples, placement, form, sample_payloads_kg,
  sample_weights, payloads_kg (the payloads judged: 11 across the range and the
  samples), residual_sway_deg {quintic, dp: [[th5, th6] per payload]}, ratio,
  worst_ratio, worst_payload_kg, worst_residual_sway_deg}; the other keys then
  judge the robust plan with the model's 495 kg, and terminal_state_error is the
  largest over the samples. With --shaper also shaper {kind, timing,
  design_payload_kg, tf_s, shaper_s, residual_sway_deg, ratio (to the quintic of
  tf), feasible (within the actuator limits and the joint ranges), limit_use
  {velocity, acceleration}, joint_range {th1, .., d4}; with --payload-range
  residual_sway_deg_by_payload, ratio_by_payload, worst_ratio}.

exit codes: 0 the plan is ok; 3 it is finite and its files are written, but not
  ok (see verdict.reasons); 1 the plan or its simulation is not finite; 2 bad
  input. converged says whether the optimizer met --tol; a plan whose loop
  stopped early but that meets the tolerances is ok.

examples: jaxdp plan --maneuver B --steps 350 --json -
          jaxdp plan --maneuver B --payload-range 250 1500
          jaxdp plan --maneuver B --shaper zvd   # beside input shaping
"""



def add_parser(sub) -> None:
    p = sub.add_parser(
        "plan",
        help="plan one maneuver by DP and compare it with the quintic baseline",
        description="Plan one maneuver (Table II A, B or C, optionally with custom start, "
        "goal or initial sway) by dynamic programming; compare its residual sway, peak "
        "joint rates and accelerations with the quintic (5OP) baseline; write the "
        "trajectory, a plot and a JSON summary.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cli_args.add_maneuver_arguments(p)
    cli_args.add_planner_arguments(p)
    cli_args.add_output_arguments(p, "out/plan_<MANEUVER>_<METHOD>")
    cli_args.add_dtype_argument(p)
    cli_args.add_bounds_arguments(p)
    cli_args.add_robust_arguments(p)
    cli_args.add_limits_arguments(p)
    cli_args.add_shaper_arguments(p)
    p.set_defaults(func=run)


def setup(args, command: str = "plan"):
    """The validated (name, maneuver, params, config, custom) of plan's and evaluate's options
    (`command`), the output paths and the memory a plan needs checked first."""
    from ..model.params import CraneParams

    controller = getattr(args, "controller", None)
    cli_args.check_outputs(args, command, args.out or os.path.join(
        "out", f"{command}_{args.maneuver}_{args.method}" + (f"_{controller}" if controller
                                                              else "")))
    dtype = cli_args.set_precision(args.dtype)
    params = CraneParams()
    config = cli_args.planner_config(args)
    cli_args.check_memory(config, args.dtype)
    name, m, custom = cli_args.maneuver_from_args(args, params, dtype)
    return name, m, params, config, custom


def run(args) -> int:
    name, m, params, config, custom = setup(args)
    bounds = cli_args.safety_bounds(args)
    samples = cli_args.robust_samples(args, params)
    within = cli_args.check_limits_arguments(args)
    shaped = None
    if args.shaper is not None:  # before planning: a shaper longer than tf is an input error
        shaped = shaped_baseline(m, params, config.steps, args.shaper, args.shaper_timing,
                                 args.payload_range)
    kind = "" if samples is None else (f" robust for {args.payload_range[0]:g}-"
                                      f"{args.payload_range[1]:g} kg")
    kind += " within the limits" if args.within_limits else ""
    notice(args, f"jaxdp plan: maneuver {name}, {config.method}{kind}, N = {config.steps}: "
           "compiling the planner and the check on first use")
    try:
        summary, arrays = plan_summary(name, m, params, config, custom, bounds,
                                       args.compile_cache, samples, args.robust_form,
                                       args.payload_range, shaped, within)
    except PlanFailed as e:
        error(str(e))
        return EXIT_FAILED
    if samples is not None:
        summary["robust"].update(samples=samples.count, placement=args.placement)
    if not args.no_files:
        outdir = args.out or os.path.join("out", f"plan_{name}_{config.method}")
        summary["files"] = write_files(outdir, m, summary, arrays)
    code = emit(args, summary, format_table)
    return code if summary["ok"] else EXIT_NOT_OK


def _timed(fn, *a):
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*a))
    return out, time.perf_counter() - t0


def _flat(tuples) -> tuple:
    """The leaves of a tuple of NamedTuples of arrays, in order."""
    return tuple(v for t in tuples for v in t)


@functools.partial(jax.jit, static_argnames=("check", "steps", "bounds"))
def _judge_both(us, quintic_us, m, params, check, steps, bounds):
    """The plan and its quintic re-simulated with the check, and their `LimitReport`s (one
    compiled call: index 0 the quintic, 1 the plan)."""
    from ..limits import limit_report
    from ..metrics import resimulate

    both = jnp.stack([quintic_us, us])
    metrics, trajectory = jax.vmap(lambda u: resimulate(u, m, params, check))(both)
    reports = jax.vmap(lambda mm, tt, u: limit_report(mm, tt, steps, params, bounds, us=u))(
        metrics, trajectory, both)
    return metrics, trajectory, reports


@functools.partial(jax.jit, static_argnames=("check",))
def _judge_payloads(us, quintic_us, m, params, masses, check):
    """Residual sway (2, M, 2) [rad] of the quintic (0) and the plan (1) with each payload
    mass, and whether each simulation stayed finite (2, M)."""
    from ..metrics import resimulate

    one = lambda u, w: resimulate(u, m, params._replace(m=w), check)[0]
    metrics = jax.vmap(lambda u: jax.vmap(lambda w: one(u, w))(masses))(
        jnp.stack([quintic_us, us]))
    return metrics.residual_sway, metrics.finite


#: Payloads across a --payload-range at which the plans are judged.
RANGE_POINTS = 11


def _payload_block(p, m, params, samples, form, check, cache, payload_range) -> dict:
    """The "robust" summary block: the plan and the quintic judged across the range."""
    masses_np = np.asarray(samples.params.m, float)
    lo, hi = (float(v) for v in payload_range)
    grid = np.unique(np.concatenate([np.linspace(lo, hi, RANGE_POINTS), masses_np]))
    masses = jnp.asarray(grid, p.us.dtype)
    sway, finite = (np.asarray(v) for v in compiled.call(
        "judge-payloads", lambda *a: _judge_payloads(*a, check),
        (p.us, p.nominal_us, m, params, masses), (check,), cache))
    if not finite.all():
        bad = grid[~finite.all(axis=0)]
        raise PlanFailed(f"the simulation is not finite with payloads {bad.tolist()} kg")
    deg = sway * units.DEG_PER_RAD
    ratio = sway[1] / np.where(sway[0] > 0, sway[0], np.nan)
    worst = int(np.nanargmax(ratio.max(axis=1)))
    return {
        "payload_range_kg": [lo, hi],
        "form": form,
        "sample_payloads_kg": masses_np.tolist(),
        "sample_weights": np.asarray(samples.weights, float).tolist(),
        "payloads_kg": grid.tolist(),
        "residual_sway_deg": {"quintic": deg[0].tolist(), "dp": deg[1].tolist()},
        "ratio": [[finite_or_none(v) for v in r] for r in ratio],
        "worst_ratio": finite_or_none(float(np.nanmax(ratio))),
        "worst_payload_kg": float(grid[worst]),
        "worst_residual_sway_deg": float(deg[1].max()),
    }


def shaped_baseline(m, params, steps, kind, timing, payload_range=None) -> dict:
    """The input-shaping baseline: the quintic shaped by a two-mode `kind` shaper designed on
    the sway modes at the goal for params.m (the middle of `payload_range` if given), in
    `timing` (`jaxdp.planning.shaping`). Raises `SettingError` if it does not fit."""
    from ..planning import shaping

    design_mass = float(params.m) if payload_range is None else 0.5 * sum(payload_range)
    shaper = shaping.design(kind, shaping.sway_modes(m.qf, params._replace(m=design_mass)))
    us, tf = shaping.shaped_quintic(m, shaper, steps, timing)
    return dict(kind=kind, timing=timing, design_payload_kg=design_mass, us=us, tf=tf,
                shaper_seconds=float(shaper.duration))


@functools.partial(jax.jit, static_argnames=("check", "steps", "bounds"))
def _judge_shaped(us, m, params, masses, check, steps, bounds):
    """The shaped quintic's residual sway, finite flag, constraints, feasible (the actuator
    limits and the joint ranges) and joint ranges (`LimitReport`) on `params`, and its
    residual sway with each of `masses` (M, 2)."""
    from ..limits import limit_report
    from ..metrics import resimulate

    metrics, trajectory = resimulate(us, m, params, check)
    report = limit_report(metrics, trajectory, steps, params, bounds, us=us)
    by_mass = jax.vmap(lambda w: resimulate(us, m, params._replace(m=w), check)[0]
                       .residual_sway)(masses)
    return (metrics.residual_sway, metrics.finite, report.constraints, report.feasible,
            report.joint_range, by_mass)


def _shaper_block(shaped, m, params, config, bounds, quintic_deg, robust, cache) -> dict:
    """The "shaper" summary block: the shaped quintic judged as the plan is."""
    from ..metrics import Check

    tf = shaped["tf"]
    ms = m._replace(tf=jnp.asarray(tf, m.q0.dtype))
    check = Check.with_step(1e-3, tf, config.steps)
    masses = np.asarray(robust["payloads_kg"] if robust else [float(params.m)], float)
    residual, finite, constraints, feasible, ranges, by_mass = (
        np.asarray(v) for v in compiled.call(
        "judge-shaped", lambda *a: _judge_shaped(*a, check, config.steps, bounds),
        (jnp.asarray(shaped["us"]), ms, params, jnp.asarray(masses, m.q0.dtype)),
        (check, config.steps, bounds), cache))
    if not bool(finite):
        raise PlanFailed("the simulation of the shaped quintic is not finite")
    deg = (residual * units.DEG_PER_RAD).tolist()
    block = {
        "kind": shaped["kind"], "timing": shaped["timing"],
        "design_payload_kg": shaped["design_payload_kg"], "tf_s": float(tf),
        "shaper_s": shaped["shaper_seconds"], "residual_sway_deg": deg,
        "ratio": [finite_or_none(d / q) if q > 0 else None for d, q in zip(deg, quintic_deg)],
        "feasible": bool(feasible),
        "limit_use": {kind: dict(zip(JOINT_NAMES, (constraints[sl] + 1.0).tolist()))
                      for kind, sl in (("velocity", slice(0, 4)),
                                       ("acceleration", slice(4, 8)))},
        "joint_range": dict(zip(JOINT_NAMES, ranges.tolist())),
    }
    if robust:
        q = np.asarray(robust["residual_sway_deg"]["quintic"], float)
        d = by_mass * units.DEG_PER_RAD
        ratio = d / np.where(q > 0, q, np.nan)
        block.update(residual_sway_deg_by_payload=d.tolist(),
                     ratio_by_payload=[[finite_or_none(v) for v in r] for r in ratio],
                     worst_ratio=finite_or_none(float(np.nanmax(ratio))))
    return block


def plan_summary(name, m, params, config, custom, bounds=None, cache=None, samples=None,
                 form="samples", payload_range=None, shaped=None, within=None):
    """Plan, judge the plan and its quintic; return (summary dict, arrays dict). Raises
    PlanFailed. The summary's keys carry their units (`jaxdp.units`); the arrays are SI.
    `cache`: the compilation cache's folder, where the planner and the check are kept as
    exported programs (`jaxdp.cli.compiled`), or None. `samples`: `ParameterSamples` for a
    robust plan (`jaxdp.plan_robust` in `form`), judged on `params` as any plan and across
    `payload_range` (lo, hi) kg, default the samples' (the summary's "robust" block).
    `shaped`: the input-shaping baseline (`shaped_baseline`), judged beside the quintic (the
    "shaper" block). `within`: None, or the rounds of balancing for a plan within the
    actuator limits and joint ranges (`jaxdp.planning.constrained.plan_constrained`, with
    `samples` balanced by `jaxdp.search.balance.plan_balanced`; the "within_limits" block)."""
    from .._version import __version__
    from ..limits import CONSTRAINT_NAMES, LimitReport, SafetyBounds, joint_range_reasons
    from ..metrics import Check, Metrics, Trajectory
    from ..model.maneuvers import MANEUVERS
    from ..planning import planner

    bounds = SafetyBounds() if bounds is None else bounds
    constrained = {}
    if within is not None:
        from ..planning.constrained import plan_constrained
        from ..search.balance import BALANCED_AL as al
        from ..search.balance import plan_balanced

        def plan():
            make = lambda s: plan_constrained(m, params, config, al=al, samples=s)
            if samples is None:
                c, used = make(None), None
            else:
                c, used = plan_balanced(make, m, samples, rounds=within)
            constrained.update(
                feasible=bool(c.feasible), max_violation=float(c.max_violation),
                multiplier_updates=al.outer,
                balance_rounds=None if samples is None else within,
                sample_weights=None if used is None else np.asarray(used.weights).tolist())
            return c.plan
    elif samples is None:
        plan = lambda: planner.Plan(*compiled.call(
            "plan", lambda m_, p_: planner.plan(m_, p_, config), (m, params), config, cache))
    else:
        from ..planning.robust import robust_plan_on

        on = jax.jit(lambda m_, s_, p_: tuple(robust_plan_on(m_, s_, p_, config, form)))
        plan = lambda: planner.Plan(*compiled.call(
            "plan-robust", on,
            (m, samples, params), (config, form), cache))
    p, first = _timed(plan)
    p, second = _timed(plan)
    where = (
        f"maneuver {name}, method {config.method} ({config.discretization}), "
        f"steps {config.steps}, tf {float(m.tf):g} s, penalty {config.penalty:g}"
    )
    if not bool(p.finite):
        raise PlanFailed(
            f"the DP plan is not finite (NaN or inf) for {where}; try --method iterated, "
            "a larger --tf or --steps, or another --penalty"
        )
    q_us, q_xs = p.nominal_us, p.nominal_xs  # the quintic on the same grid, the plan's nominal
    check = Check.with_step(1e-3, float(m.tf), config.steps)
    sizes = (len(Metrics._fields), len(Trajectory._fields))
    flat = compiled.call(
        "judge", lambda *a: _flat(_judge_both(*a, check, config.steps, bounds)),
        (p.us, q_us, m, params), (check, config.steps, bounds), cache)
    metrics = Metrics(*flat[: sizes[0]])
    trajectory = Trajectory(*flat[sizes[0]: sum(sizes)])
    reports = LimitReport(*flat[sum(sizes):])
    metrics, reports = jax.tree.map(np.asarray, (metrics, reports))
    labels = ("quintic", "dp")
    for i, label in ((1, "DP plan"), (0, "quintic")):
        if not bool(metrics.finite[i]):
            raise PlanFailed(f"the simulation of the {label} is not finite for {where}")
    ranges = reports.joint_range  # the joints against their ranges over [0, tf], exactly

    def pair(field, order):
        v = getattr(metrics, field)
        return {label: units.joint_dict(v[i], order) for i, label in enumerate(labels)}

    residual = {label: (metrics.residual_sway[i] * units.DEG_PER_RAD).tolist()
                for i, label in enumerate(labels)}
    ratio = [finite_or_none(d / q) if q > 0 else None
             for d, q in zip(residual["dp"], residual["quintic"])]
    use = {kind: {label: dict(zip(JOINT_NAMES, (reports.constraints[i][sl] + 1.0).tolist()))
                  for i, label in enumerate(labels)}
           for kind, sl in (("velocity", slice(0, 4)), ("acceleration", slice(4, 8)))}
    feasibility = {
        "quintic": bool(reports.feasible[0]),
        "dp": bool(reports.feasible[1]),
        "ok": {label: bool(reports.ok[i]) for i, label in enumerate(labels)},
        "violated": {label: [n for n, g in zip(CONSTRAINT_NAMES, reports.constraints[i])
                             if not g <= 0] + list(joint_range_reasons(ranges[i], params))
                     for i, label in enumerate(labels)},
        "limit_use": use,
        "joint_range": {label: dict(zip(JOINT_NAMES, ranges[i].tolist()))
                        for i, label in enumerate(labels)},
        "peak_sway_deg": {label: (reports.peak_sway[i] * units.DEG_PER_RAD).tolist()
                          for i, label in enumerate(labels)},
    }
    verdict = verdict_json(p, reports.constraints[1], bool(reports.ok[1]), ranges[1], params)
    summary = {
        "command": "plan",
        "maneuver": {
            "name": name,
            "description": MANEUVERS[name],
            "custom": custom,
            "q0": units.joint_dict(m.q0),
            "qf": units.joint_dict(m.qf),
            "tf_s": float(m.tf),
            "sway0": units.sway0_dict(m.sway0),
        },
        "method": config.method,
        "solver": config.solver,
        "discretization": config.discretization,
        "effort": config.effort,
        "steps": config.steps,
        "tf_s": float(m.tf),
        "penalty": config.penalty,
        "passes": config.passes,
        "substeps": config.substeps,
        "dtype": str(np.asarray(p.us).dtype),
        "residual_sway_deg": residual,
        "ratio": ratio,
        "peak_velocity": pair("peak_velocity", "rate"),
        "peak_acceleration": pair("peak_acceleration", "acceleration"),
        "terminal_joint_error": pair("terminal_joint_error", "position"),
        "terminal_joint_rate": pair("terminal_joint_rate", "rate"),
        "ok": verdict["ok"],
        "verdict": verdict,
        "feasible": feasibility["dp"],
        "feasibility": feasibility,
        "limits": limits_json(params, bounds),
        "iterations": int(p.iterations),
        "converged": bool(p.converged),
        "cost": float(np.asarray(p.cost)[-1]),
        "terminal_state_error": float(np.asarray(p.terminal_error)[-1]),
        "plan_seconds": second,
        "compile_seconds": max(first - second, 0.0),
        "first_call_seconds": first,
        "evaluation": {"substeps": check.substeps, "hold_time_s": check.hold_time,
                       "hold_steps": check.hold_steps},
        "units": dict(UNITS),
        "jax_version": jax.__version__,
        "jaxdp_version": __version__,
        "device": device_name(),
        "x64": bool(jax.config.jax_enable_x64),
        "files": {},
    }
    if constrained:
        summary["within_limits"] = constrained
    if samples is not None:
        if payload_range is None:
            payload_range = (np.min(samples.params.m), np.max(samples.params.m))
        summary["robust"] = _payload_block(p, m, params, samples, form, check, cache,
                                           payload_range)
    if shaped is not None:
        summary["shaper"] = _shaper_block(shaped, m, params, config, bounds, residual["quintic"],
                                          summary.get("robust"), cache)
    arrays = {
        "us": p.us,
        "xs": p.xs,
        "quintic_us": q_us,
        "quintic_xs": q_xs,
        "eval_t": trajectory.t[1],
        "eval_xs": trajectory.x[1],
        "quintic_eval_xs": trajectory.x[0],
    }
    return summary, {k: np.asarray(v) for k, v in arrays.items()}


#: What the plan summary's numbers mean (the units are in the keys).
UNITS = {
    "keys": "a key's suffix is its unit: _deg degrees, _deg_s deg/s, _deg_s2 deg/s^2, _m "
            "metres, _m_s m/s, _m_s2 m/s^2, _s seconds, _kg kilograms; per-joint values are "
            "objects keyed th1.., d4..",
    "residual_sway_deg": "max |th5|, max |th6| over [tf, tf + 6 s], crane held still after tf",
    "ratio": "dp / quintic residual sway (th5, th6)",
    "feasibility": "limit_use: peak / limit per joint; peak_sway_deg: max |th5|, |th6| on "
                   "[0, tf]",
    "cost": "Gamma of eq. 27 on the nonlinear rollout (SI); terminal_state_error |x_N - x_f| "
            "(SI state of eq. 23)",
    "seconds": "wall time; plan_seconds = second call of the jitted planner",
}


def write_files(outdir: str, m, summary: dict, arrays: dict) -> dict:
    from .. import io, plotting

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
    tf = summary["tf_s"]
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
        sway_t_end=tf + HOLD_TIME,
        joints_t_end=tf * 1.2,
        title=title,
    )
    return {
        "npz": npz,
        "csv": csv,
        "png": png,
        "summary": os.path.join(outdir, "summary.json"),
    }


def format_table(summary: dict) -> str:
    """The human-readable table of a ``plan`` summary (as returned in the JSON)."""
    s = summary
    r = s["residual_sway_deg"]
    lines = [
        f"jaxdp plan: maneuver {s['maneuver']['name']}"
        + (f" (custom {', '.join(s['maneuver']['custom'])})" if s["maneuver"]["custom"] else "")
        + f", method {s['method']} ({s['discretization']}, {s['effort']} effort), "
        f"N = {s['steps']}, tf = {s['tf_s']:g} s, penalty {s['penalty']:g}, {s['dtype']} on "
        f"{s['device']}",
        f"{'':<33}{'quintic':>12} {'dp':>12} {'dp/quintic':>12}",
    ]
    for i, name in enumerate(("th5", "th6")):
        lines.append(row(f"residual sway {name} [deg]", r["quintic"][i], r["dp"][i], True))
    blocks = (
        ("peak velocity", "peak_velocity", ("deg/s", "m/s"), True),
        ("peak acceleration", "peak_acceleration", ("deg/s^2", "m/s^2"), True),
        ("terminal error", "terminal_joint_error", ("deg", "m"), False),
    )
    for title, key, (ang, lin), ratio in blocks:
        for j, (name, k) in enumerate(zip(JOINT_NAMES, s[key]["quintic"])):
            unit = lin if j == LINEAR_JOINT else ang
            lines.append(row(f"{title} {name} [{unit}]", s[key]["quintic"][k], s[key]["dp"][k],
                             ratio))
    lines.append(f"DP: {optimizer_line(s)}; cost {s['cost']:.4g}, terminal state error "
                 f"{s['terminal_state_error']:.3g}")
    if "feasibility" in s:
        lines.extend(_feasibility_lines(s))
    lines.append(verdict_line(s["verdict"]))
    if "within_limits" in s:
        w = s["within_limits"]
        line = (f"planned within the limits (augmented Lagrangian, {w['multiplier_updates']} "
                f"multiplier updates): {'met' if w['feasible'] else 'NOT met'}, largest "
                f"violation {w['max_violation']:.3g} of a limit")
        if w["sample_weights"] is not None:
            line += (f"; samples balanced in {w['balance_rounds']} round(s), weights "
                     + ", ".join(f"{v:.3f}" for v in w["sample_weights"]))
        lines.append(line)
    if "robust" in s:
        lines.extend(_robust_lines(s["robust"]))
    if "shaper" in s:
        lines.extend(_shaper_lines(s["shaper"]))
    lines.append(
        f"time: plan {s['plan_seconds']:.4f} s (jitted, second call); first call "
        f"{s['first_call_seconds']:.2f} s (compile ~{s['compile_seconds']:.2f} s)"
    )
    return "\n".join(lines + files_line(s))


def _shaper_lines(b: dict) -> list[str]:
    r, ratio = b["residual_sway_deg"], b["ratio"]
    acc = b["limit_use"]["acceleration"]
    shown = lambda v: "-" if v is None else f"{v:.3g}"
    lines = [f"input shaping: {b['kind'].upper()} ({b['timing']}, designed for "
             f"{b['design_payload_kg']:g} kg), tf {b['tf_s']:.4g} s: residual sway th5 / th6 "
             f"{r[0]:.3g} / {r[1]:.3g} deg ({shown(ratio[0])} / {shown(ratio[1])} of the "
             f"quintic), {'feasible' if b['feasible'] else 'NOT feasible'}, acceleration use "
             f"{100 * max(acc.values()):.0f} %"]
    if "worst_ratio" in b:
        lines.append(f"  across the payload range: worst {100 * b['worst_ratio']:.3g} % of the "
                     "quintic")
    return lines


def _robust_lines(r: dict) -> list[str]:
    lo, hi = r["payload_range_kg"]
    head = (f"robust plan for {lo:g}-{hi:g} kg ({r['samples']} {r['placement']} samples, "
            f"form {r['form']}), judged at {len(r['payloads_kg'])} payloads:")
    lines = [head, f"  {'payload [kg]':<14}{'quintic [deg]':>14}{'dp [deg]':>12}{'dp/quintic':>12}"]
    for w, q, d, ratio in zip(r["payloads_kg"], r["residual_sway_deg"]["quintic"],
                              r["residual_sway_deg"]["dp"], r["ratio"]):
        worst = max((v for v in ratio if v is not None), default=float("nan"))
        lines.append(f"  {w:<14g}{max(q):>14.4g}{max(d):>12.4g}{worst:>12.3g}")
    lines.append(f"  worst: {r['worst_residual_sway_deg']:.3g} deg, "
                 f"{100 * r['worst_ratio']:.3g} % of the quintic (at {r['worst_payload_kg']:g} "
                 "kg); a robust plan accelerates harder: jaxdp tf-search --payload-range finds "
                 "its shortest feasible tf")
    return lines


def _feasibility_lines(s: dict) -> list[str]:
    from ..limits import ACTUATORS, CONSTRAINT_NAMES, JOINT_RANGE_NAMES

    f, lim = s["feasibility"], s["limits"]
    bound = f"residual sway <= {lim['residual_sway_deg']:g} deg"
    if lim["max_sway_deg"] is not None:
        bound += f", sway <= {lim['max_sway_deg']:g} deg"
    lines = []
    for label in ("dp", "quintic"):
        v = [n for n in f["violated"][label] if n in CONSTRAINT_NAMES[ACTUATORS]
             or n.startswith(JOINT_RANGE_NAMES)]
        state = "feasible" if f[label] else "NOT feasible (" + ", ".join(v) + ")"
        vel, acc = f["limit_use"]["velocity"][label], f["limit_use"]["acceleration"][label]
        jv, ja = max(vel, key=vel.__getitem__), max(acc, key=acc.__getitem__)
        lines.append(f"limits, {label}: {state}; largest use: velocity {100 * vel[jv]:.0f} % "
                     f"({jv}), acceleration {100 * acc[ja]:.0f} % ({ja})")
    lines[0] += f" [{bound}]"
    return lines
