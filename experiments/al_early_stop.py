"""What does stopping the augmented Lagrangian at convergence save, and what does it change?

The constrained planner (`jaxdp.planning.constrained`, AL-iLQR) runs `ALConfig.outer`
multiplier updates of `inner` Gauss-Newton passes each. Two skips: a pass after one whose line
search found no descent (it would repeat it exactly: always on), and with
`ALConfig(early_stop=True)` (the default) every update after the first that converged (its
eq. 27 cost within the planner's tol of the update before, every constraint within the AL's
tol). This script plans the same random work-cycle moves (`jaxdp.cycle.random_cycles`, the
default site and the tall stake row of cycle_study.py) with `early_stop` on and off, in one
process, one after the other, each mode warmed up on the documented example first, and
reports per mode: the constrained plan's seconds and the whole `plan_cycle`'s (p50, worst), the
Gauss-Newton passes computed, and per case the differences of the verdict, residual sway,
least clearance and largest violation between the modes.

    python experiments/al_early_stop.py [--n 10] [--seed 0] [--steps 150]

Writes results/al_early_stop.json and results/al_early_stop.md (about 3 minutes on a 2-core
CPU at the defaults).
"""

from __future__ import annotations

import argparse
import time

import _common as C

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

from cycle_study import B_DROP, B_PICK, CLEARANCE, sites  # noqa: E402  (its sites, warm-up)

from jaxdp.cycle import NoPathError, random_cycles  # noqa: E402
from jaxdp.metrics import Check  # noqa: E402
from jaxdp.planning.constrained import ALConfig  # noqa: E402
from jaxdp.validation import SettingError  # noqa: E402


def run(mode_al, site, cases, steps, check):
    """Per case with a path: a dict of the move's figures (None where no path or pose)."""
    rows = []
    for pick, drop in zip(cases.pick, cases.drop):
        try:
            move = jaxdp.plan_cycle(site, pick, drop, clearance=CLEARANCE, steps=steps,
                                    al=mode_al, check=check)
        except (NoPathError, SettingError):
            rows.append(None)
            continue
        rows.append({
            "ok": bool(move.ok), "plan_seconds": move.plan_seconds, "seconds": move.seconds,
            "passes": int(move.constrained.plan.iterations),
            "residual_sway_deg": move.residual_sway_deg,
            "min_clearance_m": move.min_clearance_m,
            "max_violation": float(move.constrained.max_violation),
            "converged": bool(move.constrained.plan.converged),
        })
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10, help="random cases a site (default 10)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=150, help="the plan's N (default 150)")
    ap.add_argument("--tf-cap", type=float, default=14.0,
                    help="the check's longest tf [s] (one compiled judgement; default 14)")
    args = ap.parse_args()
    check = Check.with_step(1e-3, args.tf_cap, args.steps)
    modes = {"early stop": ALConfig(), "every update": ALConfig(early_stop=False)}
    out = {"settings": vars(args) | {"clearance_m": CLEARANCE}, "machine": C.machine(),
           "sites": {}}
    for name, al in modes.items():  # warm-up: compile each mode's programs
        t0 = time.perf_counter()
        for _ in range(2):
            jaxdp.plan_cycle(jaxdp.default_site(), B_PICK, B_DROP, clearance=CLEARANCE,
                             steps=args.steps, al=al, check=check)
        C.log(f"warm-up {name}: {time.perf_counter() - t0:.1f} s")
    for site_name, site in sites():
        cases = random_cycles(args.n, args.seed, site)
        by_mode = {}
        for name, al in modes.items():
            by_mode[name] = run(al, site, cases, args.steps, check)
            C.log(f"{site_name}, {name}: {sum(r is not None for r in by_mode[name])} planned")
        out["sites"][site_name] = by_mode
    lines = [
        "# The augmented Lagrangian stopped at convergence, against every update",
        "",
        f"`python experiments/al_early_stop.py --n {args.n} --seed {args.seed} --steps "
        f"{args.steps}`: random work-cycle moves (`random_cycles`), N = {args.steps}, "
        f"{CLEARANCE * 100:.0f} cm clearance, 495 kg, float64, both modes in one process "
        f"(each warmed up first; times exclude compilation). Machine: {C.machine()['cpu']}.",
        "",
        "| site | mode | planned | ok | passes p50 / worst | plan [s] p50 / worst | whole "
        "case [s] p50 / worst |",
        "|---|---|---|---|---|---|---|",
    ]
    for site_name, by_mode in out["sites"].items():
        for name, rows in by_mode.items():
            r = [x for x in rows if x is not None]
            col = lambda k: np.array([x[k] for x in r], float)
            lines.append(
                f"| {site_name} | {name} | {len(r)} | {sum(x['ok'] for x in r)} | "
                f"{np.median(col('passes')):.0f} / {col('passes').max():.0f} | "
                f"{np.median(col('plan_seconds')):.3f} / {col('plan_seconds').max():.3f} | "
                f"{np.median(col('seconds')):.3f} / {col('seconds').max():.3f} |")
    lines += ["", "Largest differences between the modes over the cases planned by both:", "",
              "| site | verdicts differing | residual sway [deg] | least clearance [m] |",
              "|---|---|---|---|"]
    for site_name, by_mode in out["sites"].items():
        a, b = by_mode["early stop"], by_mode["every update"]
        pairs = [(x, y) for x, y in zip(a, b) if x is not None and y is not None]
        diff = lambda k: max((abs(x[k] - y[k]) for x, y in pairs), default=float("nan"))
        lines.append(f"| {site_name} | {sum(x['ok'] != y['ok'] for x, y in pairs)} of "
                     f"{len(pairs)} | {diff('residual_sway_deg'):.2g} | "
                     f"{diff('min_clearance_m'):.2g} |")
    C.write_json("al_early_stop.json", out)
    C.write_text("al_early_stop.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
