"""How do random work-cycle moves fare on the default site and on a harder one?

How many are ok and collision-free, how clear, how much residual sway, how long against the
shortest ok move of the same path, and how long to plan.


Random moves of the work cycle (`jaxdp.cycle.random_cycles`: a pick on top of a log pile, a
drop in a slot of the load space) on two sites: the default site, and a tall stake row (the
default site with the stakes 3.2 m above the bunk floor instead of 2.0, as in
`global_path.py`: the drops are lower among the stakes, which the grapple must enter from
above). Each case is one `jaxdp.plan_cycle` (the global path, RRT-Connect seed 0, its shortest
timing within the limits, the constrained anti-sway plan with 5 cm of clearance, the
judgement), every case with the same check (RK4 steps of at most 1 ms up to `--tf-cap`), so
that one compiled plan and one compiled judgement serve every case of both sites (the two
sites have the same shapes).

Per site: ok and collision-free counts and the failures by reason; the least clearance
(p50, worst); the residual sway at the drop (p50, p95, worst) and as a percentage of the
residual sway of the same path timed by quintics alone (`CycleMove.timed`: each segment a
quintic, the planner's nominal; run on the nonlinear model with the same check); the cycle
time tf (the path's timing); and the planning time per case, the global path and the
constrained plan apart, with the compilation excluded (a warm-up move planned twice first;
its compilation is reported apart). For the first `--brute-force-n` cases of each site that
have a path: a brute-force minimum over tf for the same path (a geometric grid of `--grid`
tf from just above the straight move's bang-bang bound to the path's timing, each a whole
`plan_cycle` with `tf=`, planned and judged; the shortest ok), against the path's timing
and against `jaxdp.cycle.shortest_cycle` (the library's bisection for the shortest ok move).
With `--evaluate mujoco` each finite plan is also executed on the site in C MuJoCo
(`jaxdp.simulator.simulate_on_site`, servo-aware 60 Hz command): contacts, least clearance,
residual sway.

    python experiments/cycle_study.py [--n 6] [--seed 0] [--steps 150] [--brute-force-n 2]
        [--grid 8] [--evaluate mujoco] [--clearance 0.05] [--tag TAG]

Writes results/cycle_study.json and results/cycle_study.md (with `--tag`,
cycle_study_TAG.*). About 10 minutes at the sizes
above on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import math
import time

import _common as C

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

from jaxdp.cycle import (  # noqa: E402
    FAILURE_REASONS,
    CycleBatch,
    CycleSimulation,
    NoPathError,
    PathConfig,
    random_cycles,
    shortest_cycle,
    summarize_cycles,
)
from jaxdp.cycle.batch import failure_reason  # noqa: E402
from jaxdp.metrics import Check, resimulate  # noqa: E402
from jaxdp.search import time_bounds  # noqa: E402
from jaxdp.validation import SettingError  # noqa: E402

P = jaxdp.CraneParams()
RADII = PathConfig().radii
CLEARANCE = 0.05
B_PICK, B_DROP = [4.24, 0.0, 1.72], [4.13, 4.13, -0.2]  # the documented example (warm-up)


def sites():
    """(name, site): the default site and the tall stake row (same shapes: one compilation)."""
    base = jaxdp.default_site()
    tall = base._replace(load_space=base.load_space._replace(stake_height=np.float64(3.2)))
    return [("default", base), ("tall stake row", tall)]


def plan_case(site, pick, drop, steps, check, tf=None, clearance=CLEARANCE):
    """(move or None, reason, detail, path seconds): one `plan_cycle`, failures recorded."""
    try:
        move = jaxdp.plan_cycle(site, pick, drop, P, clearance=clearance, steps=steps, tf=tf,
                                check=check)
    except NoPathError as e:
        return None, "no path", e.path.reason, float(e.path.seconds)
    except SettingError as e:
        reason = "out of reach" if "out of the crane's reach" in e.message else "pose not clear"
        return None, reason, e.message, math.nan
    return move, failure_reason(move), "; ".join(move.reasons), move.path_seconds


def quintic_reference_deg(move, check) -> float:
    """The residual sway of the same path timed by quintics alone (the plan's nominal) [deg]."""
    metrics, _ = resimulate(jnp.asarray(move.timed.us), move.maneuver, P, check)
    return float(np.degrees(np.max(np.asarray(metrics.residual_sway))))


def simulate(move, site, model, controller_model) -> dict:
    from jaxdp.simulator import simulate_on_site

    t0 = time.perf_counter()
    r = simulate_on_site(np.asarray(move.constrained.plan.us), move.maneuver, site, P,
                         radii=RADII, model=model, controller_model=controller_model).report
    return dict(sim_evaluated=True, sim_contact_steps=int(r.contact_steps),
                sim_collision_free=bool(r.collision_free),
                sim_min_clearance_m=float(r.min_clearance_m), sim_nearest="/".join(r.nearest),
                sim_residual_sway_deg=float(np.degrees(np.max(r.residual_sway))),
                sim_diverged=bool(r.diverged), sim_seconds=time.perf_counter() - t0)


SIM_EMPTY = dict(sim_evaluated=False, sim_contact_steps=-1, sim_collision_free=False,
                 sim_min_clearance_m=math.nan, sim_nearest="", sim_residual_sway_deg=math.nan,
                 sim_diverged=False, sim_seconds=math.nan)


def brute_force(site, row, steps, check, points, clearance) -> dict:
    """The shortest ok tf of a geometric grid over tf for the case's path (each a whole
    `plan_cycle` with `tf=`: the same path from the same seed, planned and judged)."""
    m = jaxdp.Maneuver(jnp.asarray(row["q_pick"]), jnp.asarray(row["q_drop"]),
                       jnp.asarray(row["tf_s"]), jnp.zeros(4))
    bang = float(time_bounds(m, P).bang_bang)
    grid = np.geomspace(1.02 * bang, row["tf_s"], points)
    tried = []
    for tf in grid:
        move, reason, _, _ = plan_case(site, row["pick"], row["drop"], steps, check, tf=float(tf),
                                       clearance=clearance)
        tried.append(dict(tf_s=float(tf), ok=bool(move is not None and move.ok), reason=reason,
                          residual_sway_deg=None if move is None else move.residual_sway_deg,
                          min_clearance_m=None if move is None else move.min_clearance_m,
                          plan_seconds=None if move is None else move.plan_seconds))
        C.log(f"    tf {tf:.3f} s: {reason or 'ok'}")
    ok = [t["tf_s"] for t in tried if t["ok"]]
    best = min(ok) if ok else math.nan
    # an ok tf below one not ok: the verdict is not monotone in tf on this grid
    monotone = all(t["ok"] for t in tried if ok and t["tf_s"] >= best)
    # the library's own search for the shortest ok move (bisection from the path's timing)
    t0 = time.perf_counter()
    short = shortest_cycle(site, row["pick"], row["drop"], P, clearance=clearance,
                                       steps=steps)
    shortest = dict(found=bool(short.found), tf_min_s=float(short.tf_min),
                    tf_below_s=float(short.tf_below), plans=len(short.tried_tf),
                    seconds=time.perf_counter() - t0)
    C.log(f"    shortest_cycle: tf_min {short.tf_min:.3f} s ({len(short.tried_tf)} plans)")
    return dict(case=row["case"], path_tf_s=row["tf_s"], path_ok=row["ok"], bang_bang_s=bang,
                grid_points=points, grid_min_ok_tf_s=best,
                path_tf_over_grid_min=row["tf_s"] / best if ok else math.nan,
                grid_step_ratio=float(grid[1] / grid[0]) if points > 1 else math.nan,
                ok_above_min_all=monotone, tried=tried, shortest_cycle=shortest,
                shortest_over_grid_min=shortest["tf_min_s"] / best if ok else math.nan)


def run_site(name, site, args, check, sim_models):
    cases = random_cycles(args.n, args.seed, site, P)
    rows = []
    for i in range(args.n):
        pick, drop = cases.pick[i], cases.drop[i]
        t0 = time.perf_counter()
        move, reason, detail, path_s = plan_case(site, pick, drop, args.steps, check,
                                                 clearance=args.clearance)
        seconds = time.perf_counter() - t0  # the whole plan_cycle: poses, path, plan, judgement
        row = dict(case=i, pick=pick.tolist(), drop=drop.tolist(), reason=reason, detail=detail,
                   path_seconds=path_s, ok=False, finite=False, collision_free=False,
                   feasible=False, tf_s=math.nan, min_clearance_m=math.nan,
                   min_clearance_check_m=math.nan, nearest="", residual_sway_deg=math.nan,
                   quintic_residual_sway_deg=math.nan, residual_pct_of_quintic=math.nan,
                   plan_seconds=math.nan, via_points=0, **(SIM_EMPTY if sim_models else {}))
        if move is not None:
            quintic = quintic_reference_deg(move, check)
            row.update(ok=move.ok, finite=move.finite, collision_free=move.collision_free,
                       feasible=move.feasible, tf_s=move.tf, min_clearance_m=move.min_clearance_m,
                       min_clearance_check_m=move.min_clearance_check_m,
                       nearest=f"{move.nearest.body}/{move.nearest.obstacle}",
                       residual_sway_deg=move.residual_sway_deg,
                       quintic_residual_sway_deg=quintic,
                       residual_pct_of_quintic=100 * move.residual_sway_deg / quintic,
                       plan_seconds=move.plan_seconds, via_points=len(move.path.via_points),
                       q_pick=move.q_pick.tolist(), q_drop=move.q_drop.tolist())
            if sim_models and move.finite:
                row.update(simulate(move, site, *sim_models))
        row["seconds"] = seconds
        rows.append(row)
        C.log(f"  {name} case {i}: {reason or 'ok'}, tf {row['tf_s']:.2f} s, clearance "
              f"{row['min_clearance_m']:.4f} m, residual {row['residual_sway_deg']:.2g} deg "
              f"({row['residual_pct_of_quintic']:.2g} % of the timed path), plan "
              f"{row['plan_seconds']:.1f} s" + (f", MuJoCo clearance "
                                              f"{row['sim_min_clearance_m']:.4f} m, residual "
                                              f"{row['sim_residual_sway_deg']:.3f} deg"
                                              if sim_models else ""))
    summary = summarize_cycles(batch_of(cases, rows, bool(sim_models)))
    pct = np.array([r["residual_pct_of_quintic"] for r in rows if r["ok"]])
    summary["ok_residual_pct_of_quintic"] = stats(pct, np.max)
    summary["all_residual_pct_of_quintic"] = stats(
        np.array([r["residual_pct_of_quintic"] for r in rows if r["finite"]]), np.max)
    summary["quintic_residual_sway_deg"] = stats(
        np.array([r["quintic_residual_sway_deg"] for r in rows if r["finite"]]), np.max)
    brute = []
    for row in [r for r in rows if np.isfinite(r["tf_s"])][:args.brute_force_n]:
        C.log(f"  {name} case {row['case']}: brute force over tf ({args.grid} points)")
        brute.append(brute_force(site, row, args.steps, check, args.grid, args.clearance))
    return dict(site=name, stake_height_m=float(site.load_space.stake_height), summary=summary,
                rows=rows, brute_force=brute)


def batch_of(cases, rows, simulated) -> CycleBatch:
    """The rows as a `CycleBatch`, to be summarized as `plan_cycles` summarizes its own."""
    col = lambda k, dtype=float: np.asarray([r[k] for r in rows], dtype=dtype)
    sim = None
    if simulated:
        sim = CycleSimulation(**{f: col(f"sim_{f}", type(SIM_EMPTY[f"sim_{f}"]) if f != "nearest"
                                        else str) for f in CycleSimulation._fields})
    return CycleBatch(
        cases=cases, ok=col("ok", bool), finite=col("finite", bool),
        collision_free=col("collision_free", bool), feasible=col("feasible", bool),
        min_clearance_m=col("min_clearance_m"), tf=col("tf_s"),
        residual_sway_deg=col("residual_sway_deg"), plan_seconds=col("plan_seconds"),
        path_seconds=col("path_seconds"), seconds=col("seconds"), reason=col("reason", str),
        detail=col("detail", str), summary={}, simulation=sim)


def stats(values, worst) -> dict:
    """p50, p95 (from the bad side) and the worst, as `summarize_cycles` gives them."""
    v = np.asarray(values, float)
    if not v.size:
        return {"p50": None, "p95": None, "worst": None}
    bad = 95 if worst is np.max else 5
    return {"p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, bad)),
            "worst": float(worst(v))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=6, help="random cases per site")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=150, help="the plan's grid N")
    ap.add_argument("--brute-force-n", type=int, default=2,
                    help="cases per site with the brute-force minimum over tf")
    ap.add_argument("--grid", type=int, default=8, help="tf points of the brute-force grid")
    ap.add_argument("--tf-cap", type=float, default=20.0,
                    help="the check's RK4 steps are at most 1 ms for moves up to this tf [s]")
    ap.add_argument("--evaluate", choices=["mujoco"], default=None)
    ap.add_argument("--clearance", type=float, default=CLEARANCE,
                    help=f"the clearance every body keeps [m] (default {CLEARANCE})")
    ap.add_argument("--tag", default="",
                    help="output name suffix: results/cycle_study_TAG.json and .md")
    args = ap.parse_args()
    if not args.clearance >= 0:
        ap.error(f"--clearance must be >= 0 m, got {args.clearance}")
    machine = C.machine()
    C.log("machine:", machine["cpu"], "| jax", machine["jax"], machine["backend"])
    check = Check.with_step(1e-3, args.tf_cap, args.steps)  # one judgement for every case

    # warm-up: the documented example planned twice compiles the plan and the judgement
    base = jaxdp.default_site()
    t0 = time.perf_counter()
    first, *_ = plan_case(base, B_PICK, B_DROP, args.steps, check, clearance=args.clearance)
    quintic_reference_deg(first, check)
    warm_first = time.perf_counter() - t0
    second, *_ = plan_case(base, B_PICK, B_DROP, args.steps, check, clearance=args.clearance)
    compile_seconds = dict(first_move_seconds=warm_first, first_plan_seconds=first.plan_seconds,
                           second_plan_seconds=second.plan_seconds,
                           compile_seconds=first.plan_seconds - second.plan_seconds)
    C.log(f"warm-up: plan {first.plan_seconds:.1f} s with compilation, {second.plan_seconds:.1f}"
          f" s after (the example: ok {second.ok}, tf {second.tf:.2f} s)")
    sim_models = {}
    t_start = time.perf_counter()
    results = []
    for name, site in sites():
        models = None
        if args.evaluate == "mujoco":
            from jaxdp.simulator.servo import servo_model
            from jaxdp.simulator.site_geometry import site_model

            models = (site_model(site, P, RADII), servo_model(P))
            if not sim_models:  # the first execution's set-up, apart from the cases'
                t1 = time.perf_counter()
                simulate(second, base, *models)
                sim_models["warm_up_seconds"] = time.perf_counter() - t1
        C.log(f"{name}: {args.n} cases")
        results.append(run_site(name, site, args, check, models))
    total = time.perf_counter() - t_start
    table = _table(results, machine, args, compile_seconds, total)
    print(table)
    name = "cycle_study" + (f"_{args.tag}" if args.tag else "")
    C.write_json(f"{name}.json", dict(
        question=__doc__.splitlines()[0], machine=machine, n=args.n, seed=args.seed,
        steps=args.steps, brute_force_n=args.brute_force_n, grid=args.grid,
        tf_cap_s=args.tf_cap, clearance_m=args.clearance, evaluate=args.evaluate,
        check=check._asdict(), failure_reasons=list(FAILURE_REASONS),
        warm_up=compile_seconds, sim_warm_up=sim_models, total_seconds=total, sites=results))
    C.write_text(f"{name}.md", table)


def _f(v, fmt):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def _cm(v):
    return _f(None if v is None else 100 * v, ".2f")


def _table(results, machine, args, warm, total) -> str:
    lines = [
        "# Random work-cycle moves on two sites",
        "",
        f"`python experiments/cycle_study.py --n {args.n} --seed {args.seed} --steps "
        f"{args.steps} --brute-force-n {args.brute_force_n} --grid {args.grid}"
        + (f" --evaluate {args.evaluate}" if args.evaluate else "")
        + (f" --clearance {args.clearance:g}" if args.clearance != CLEARANCE else "")
        + (f" --tag {args.tag}" if args.tag else "") + "`: "
        f"{args.n} random cases a site (`random_cycles`, seed {args.seed}), N = {args.steps}, "
        f"{args.clearance * 100:g} cm clearance, 495 kg, float64; the brute-force grid on the "
        f"first {args.brute_force_n} cases with a path of each site, {args.grid} tf each. "
        f"Machine: {machine['cpu']} (jax {machine['jax']}, {machine['backend']}). "
        f"{total:.0f} s in all after the warm-up.",
        "",
        "| site | ok / n | collision-free | least clearance p50 / worst [cm] | residual sway p50 "
        "/ p95 / worst [deg] | % of the quintic-timed path p50 / p95 / worst | tf p50 / worst "
        "[s] | path [s] a case | plan [s] a case | whole case [s] | failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        s = r["summary"]
        c, w, p = s["all_min_clearance_m"], s["all_residual_sway_deg"], s[
            "all_residual_pct_of_quintic"]
        tf = s["all_tf_s"]
        plans = [x["plan_seconds"] for x in r["rows"] if math.isfinite(x["plan_seconds"])]
        fails = ", ".join(f"{k} {v}" for k, v in s["failure_reasons"].items() if v) or "none"
        lines.append(
            f"| {r['site']} | {s['ok']} / {s['n']} | {s['collision_free']} | "
            f"{_cm(c['p50'])} / {_cm(c['worst'])} | "
            f"{_f(w['p50'], '.2g')} / {_f(w['p95'], '.2g')} / {_f(w['worst'], '.2g')} | "
            f"{_f(p['p50'], '.2g')} / {_f(p['p95'], '.2g')} / {_f(p['worst'], '.2g')} | "
            f"{_f(tf['p50'], '.2f')} / {_f(tf['worst'], '.2f')} | "
            f"{_f(s['path_seconds_mean'], '.2f')} | "
            f"{_f(float(np.mean(plans)) if plans else None, '.2f')} | "
            f"{_f(s['seconds_per_case'], '.2f')} | {fails} |")
    lines += [
        "",
        "Over every finite case (the ok cases' figures are in the JSON, `ok_*`). The "
        "percentage is of the residual sway the same path leaves timed by quintics alone "
        "(each segment a quintic, stopping at the via-points: the plan's nominal), on the "
        "nonlinear model with the same check (RK4 steps of at most 1 ms, 6 s after tf with the "
        "crane held still). The path and plan seconds are the global path's and the "
        "constrained plan's; a whole case is the whole `plan_cycle` (poses, path, timing, plan "
        "and judgement). They exclude the compilation: the warm-up (the documented "
        f"example, B's start and goal, planned first) took {warm['first_move_seconds']:.1f} s "
        "in all with every compilation (the plan, the judgement, the quintic-timed path's "
        f"check), its plan {warm['first_plan_seconds']:.1f} s of it; planned again, "
        f"{warm['second_plan_seconds']:.1f} s.",
        "",
        "| site | case | the path's tf [s] | ok at it | shortest ok on the grid [s] | path tf "
        "/ grid minimum | bang-bang bound [s] | grid step | ok at every tf above the "
        "minimum | `shortest_cycle` tf [s] (plans) | `shortest_cycle` / grid minimum |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        for b in r["brute_force"]:
            lines.append(
                f"| {r['site']} | {b['case']} | {b['path_tf_s']:.2f} | "
                f"{'yes' if b['path_ok'] else 'no'} | {_f(b['grid_min_ok_tf_s'], '.2f')} | "
                f"{_f(b['path_tf_over_grid_min'], '.2f')} | {b['bang_bang_s']:.2f} | "
                f"× {_f(b['grid_step_ratio'], '.3f')} | "
                f"{'yes' if b['ok_above_min_all'] else 'no'} | "
                f"{_f(b['shortest_cycle']['tf_min_s'], '.2f')} "
                f"({b['shortest_cycle']['plans']}) | {_f(b['shortest_over_grid_min'], '.2f')} |")
    if args.evaluate:
        lines += ["", "| site | executed | collision-free in MuJoCo | contact cases | least "
                  "clearance p50 / worst [cm] | residual sway p50 / p95 / worst [deg] | "
                  "seconds a case |", "|---|---|---|---|---|---|---|"]
        for r in results:
            s = r["summary"]
            c, w = s["sim_min_clearance_m"], s["sim_residual_sway_deg"]
            lines.append(
                f"| {r['site']} | {s['sim_evaluated']} | {s['sim_collision_free']} | "
                f"{s['sim_contact_cases']} | {_cm(c['p50'])} / {_cm(c['worst'])} | "
                f"{_f(w['p50'], '.3f')} / "
                f"{_f(w['p95'], '.3f')} / {_f(w['worst'], '.3f')} | "
                f"{_f(s['sim_seconds_per_case'], '.1f')} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
