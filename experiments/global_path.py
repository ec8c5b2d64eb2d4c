"""Which global path planner finds collision-free paths fastest and most reliably?

RRT-Connect against the bidirectional lazy A* on a joint-space lattice (jaxdp.cycle.path), on
three sites: the default site, a pile behind the cab (at -x_0 beyond it, so the grapple must
be lifted over the cab and slewed 130-180 deg), and a tall stake row (stakes 3.2 m above the
floor instead of 2.0, drops low in the bunk, so the load space must be entered from above).
Random pick/drop pairs per site (picks hanging just above a pile, drops over the bunk, both
clear by the margin), several seeds each; the lattice is built once per site (its time is
reported apart, not in the per-query times). Per planner and site: success rate, planning
time (median, p95, compile excluded by a warm-up), iterations, path length (time at the
velocity limits), certified minimum clearance; and, for each found path (seed 0), its
shortest timing within the limits (N = 350) run on the nonlinear model from rest: the sway
it causes and the clearance of the swinging bodies, against the margin meant to cover it.

    python experiments/global_path.py [--pairs 20] [--seeds 3]
"""

from __future__ import annotations

import argparse
import time

import _common as C

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

from jaxdp.cycle import path as PP  # noqa: E402
from jaxdp.cycle import site as S  # noqa: E402
from jaxdp.integrate import simulate  # noqa: E402
from jaxdp.validation import SettingError  # noqa: E402

P = jaxdp.CraneParams()
R = S.BodyRadii()
STEPS = 350


def sites():
    """(name, site, indices of the piles to pick from, drop heights above the floor [m])."""
    base = S.default_site()
    behind = base._replace(piles=S.Box(
        np.concatenate([base.piles.center, [[-6.0, 1.2, -1.3]]]),
        np.concatenate([base.piles.half_size, [[2.0, 0.8, 0.4]]]),
        np.concatenate([base.piles.yaw, [0.0]])))
    tall = base._replace(load_space=base.load_space._replace(stake_height=np.float64(3.2)))
    return [("default", base, (0, 1), (0.85, 2.3)),
            ("pile behind the cab", behind, (2,), (0.85, 2.3)),
            ("tall stake row", tall, (0, 1), (0.85, 1.6))]


def pairs(site, pick_piles, drop_heights, count, margin, rng):
    """`count` random (pick, drop) poses, each clear by the margin."""
    out, ls = [], site.load_space
    while len(out) < count:
        i = rng.choice(pick_piles)
        c, h = np.asarray(site.piles.center[i]), np.asarray(site.piles.half_size[i])
        pick = c + np.array([*(rng.uniform(-1, 1, 2) * (h[:2] - 0.3)),
                             h[2] + R.payload + margin + rng.uniform(0.05, 0.4)])
        drop = np.array([rng.uniform(float(ls.x_min) + 1.2, float(ls.x_max) - 0.4),
                         rng.uniform(-0.4, 0.4),
                         float(ls.floor_z) + rng.uniform(*drop_heights)])
        try:
            qs = [PP.check_pose(n, PP.hanging_pose(p, P, site), site, P, R, margin)
                  for n, p in (("pick", pick), ("drop", drop))]
        except SettingError:
            continue
        out.append(qs)
    return out


def run_nominal(traj, site):
    """The timed path run on the nonlinear model from rest: (largest sway angle [rad], least
    clearance of the swinging bodies [m])."""
    x0 = PP.hanging_state(traj.q[0])
    xs = _simulate(x0, jnp.asarray(traj.us), traj.tf / STEPS)
    return _swing(xs, site)


_simulate = jax.jit(lambda x0, us, h: simulate(x0, us, h, P))
_swing = jax.jit(lambda xs, site: (
    jnp.max(jnp.abs(xs[:, jnp.array([8, 10])])),
    jnp.min(jax.vmap(lambda x: jnp.min(S.body_distances(x, site, P, R)))(xs))))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--rrt-iterations", type=int, default=3000)
    ap.add_argument("--lattice-iterations", type=int, default=20000)
    args = ap.parse_args()
    machine = C.machine()
    C.log("machine:", machine["cpu"], "| jax", machine["jax"], machine["backend"])
    config = PP.PathConfig()
    methods = {"rrt-connect": config._replace(method="rrt-connect",
                                              max_iterations=args.rrt_iterations),
               "lattice": config._replace(method="lattice",
                                          max_iterations=args.lattice_iterations)}
    rng = np.random.default_rng(2024)
    # warm-up: every compilation (clearance buckets, the nonlinear rollout) before timing
    base = S.default_site()
    warm = PP.plan_path(base, np.asarray(jaxdp.maneuver("B").q0), np.asarray(
        jaxdp.maneuver("B").qf), P, methods["rrt-connect"])
    run_nominal(PP.time_parameterize(warm, P, steps=STEPS), base)
    PP.build_lattice(base, P, methods["lattice"])
    rows, summary = [], []
    t_start = time.perf_counter()
    for site_name, site, pick_piles, drop_heights in sites():
        cases = pairs(site, pick_piles, drop_heights, args.pairs, config.margin, rng)
        lattice = PP.build_lattice(site, P, methods["lattice"])
        C.log(f"{site_name}: {len(cases)} pairs, lattice {lattice.clearance.size} nodes "
              f"({np.mean(lattice.clearance >= config.margin):.0%} free) in "
              f"{lattice.seconds:.2f} s")
        for method, cfg in methods.items():
            for k, (q0, qf) in enumerate(cases):
                for seed in range(args.seeds):
                    path = PP.plan_path(site, q0, qf, P, cfg._replace(seed=seed),
                                        lattice if method == "lattice" else None)
                    row = dict(site=site_name, method=method, pair=k, seed=seed,
                               found=bool(path.found), reason=path.reason,
                               seconds=path.seconds, iterations=path.iterations,
                               via_points=len(path.via_points), length_s=path.length,
                               min_clearance_m=path.min_clearance)
                    if path.found and seed == 0:
                        traj = PP.time_parameterize(path, P, steps=STEPS)
                        sway, swing_clear = (float(v) for v in run_nominal(traj, site))
                        row.update(tf_s=traj.tf, sway_max_deg=sway * C.DEG,
                                   swinging_clearance_m=swing_clear)
                    rows.append(row)
            got = [r for r in rows if r["site"] == site_name and r["method"] == method]
            summary.append(_summarize(site_name, method, got, lattice.seconds))
            s = summary[-1]
            C.log(f"  {method}: {s['success_rate']:.0%} found, median {s['seconds_median']:.3f}"
                  f" s, p95 {s['seconds_p95']:.3f} s")
    total = time.perf_counter() - t_start
    table = _table(summary, machine, args, total)
    print(table)
    C.write_json("global_path.json", dict(
        question=__doc__.splitlines()[0], machine=machine, pairs=args.pairs, seeds=args.seeds,
        config=dict(config._asdict(), radii=config.radii._asdict()),
        rrt_iterations=args.rrt_iterations, lattice_iterations=args.lattice_iterations,
        steps=STEPS, total_seconds=total, summary=summary, rows=rows))
    C.write_text("global_path.md", table)


def _summarize(site, method, rows, build_seconds):
    found = [r for r in rows if r["found"]]
    t = np.array([r["seconds"] for r in rows])
    pick = lambda key: np.array([r[key] for r in found if key in r], dtype=float)
    med = lambda v: float(np.median(v)) if v.size else float("nan")
    pairs_found = {r["pair"] for r in found}
    return dict(
        site=site, method=method, attempts=len(rows), found=len(found),
        success_rate=len(found) / len(rows),
        pairs=len({r["pair"] for r in rows}), pairs_with_a_path=len(pairs_found),
        seconds_median=med(t), seconds_p95=float(np.percentile(t, 95)),
        seconds_found_median=med(np.array([r["seconds"] for r in found])),
        iterations_median=med(np.array([r["iterations"] for r in rows], float)),
        length_s_median=med(pick("length_s")), min_clearance_m_min=float(np.min(
            pick("min_clearance_m"))) if found else float("nan"),
        tf_s_median=med(pick("tf_s")), sway_max_deg_median=med(pick("sway_max_deg")),
        sway_max_deg_max=float(np.max(pick("sway_max_deg"))) if pick("sway_max_deg").size
        else float("nan"),
        swinging_clearance_m_min=float(np.min(pick("swinging_clearance_m")))
        if pick("swinging_clearance_m").size else float("nan"),
        swinging_collisions=int(np.sum(pick("swinging_clearance_m") < 0)),
        lattice_build_seconds=build_seconds if method == "lattice" else None,
        reasons=sorted({r["reason"].split(":")[0] for r in rows if not r["found"]}))


def _table(summary, machine, args, total):
    lines = [
        f"Global path planners, {args.pairs} random pick/drop pairs x {args.seeds} seeds per "
        f"site, margin {PP.DEFAULT_MARGIN} m; {machine['cpu']}, jax {machine['jax']} "
        f"({machine['backend']}, float64), {total:.0f} s in all.",
        "",
        "| site | planner | found | pairs with a path | time median / p95 [s] | iterations "
        "(median) | length [s at v_max] | min clearance [m] | tf [s] | sway max median / "
        "max [deg] | swinging clearance min [m] (collisions) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        build = (f" (+ lattice {s['lattice_build_seconds']:.2f} s once)"
                 if s["lattice_build_seconds"] is not None else "")
        lines.append(
            f"| {s['site']} | {s['method']} | {s['found']}/{s['attempts']} "
            f"({s['success_rate']:.0%}) | {s['pairs_with_a_path']}/{s['pairs']} | "
            f"{s['seconds_median']:.3f} / {s['seconds_p95']:.3f}{build} | "
            f"{s['iterations_median']:.0f} | {s['length_s_median']:.2f} | "
            f"{s['min_clearance_m_min']:.3f} | {s['tf_s_median']:.2f} | "
            f"{s['sway_max_deg_median']:.1f} / {s['sway_max_deg_max']:.1f} | "
            f"{s['swinging_clearance_m_min']:.3f} ({s['swinging_collisions']}) |")
    failed = "; ".join(f"{s['site']} {s['method']}: {', '.join(s['reasons'])}"
                       for s in summary if s["reasons"])
    lines += ["", f"Not found, by reason: {failed}." if failed else "Every attempt found a path."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
