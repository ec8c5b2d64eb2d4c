"""One plan for every payload of 250-1500 kg: multi-model and sensitivity plans against the
plan made for 495 kg and input shaping, at the paper's tf and at the shortest robust tf.

For maneuvers A, B and C on jaxdp's nonlinear model (the check with RK4 steps of at most 1 ms
and the 6 s window), judged at 11 payloads from 250 to 1500 kg (between the samples too):

1. at tf = 3.5 s: the iterated DP plan for 495 kg; `plan_robust` in the "samples" form with
   `count` payload samples placed by Gauss-Legendre, Gauss-Lobatto and uniform rules, and in
   the "sensitivity" form; two-mode ZVD and EI shaping of the quintic (3.5 s plus the
   shaper's length, designed for 495 kg). Every residual sway is divided by the residual sway
   of the plain 3.5 s quintic with the same payload. The peak joint accelerations are given
   as a fraction of the crane's limits (above 1: not executable as planned).
2. the shortest feasible maneuver (`jaxdp.search_tf`: joint rates and accelerations within
   the limits, residual sway within 0.5 deg): for 495 kg, and robust (the samples form, each
   placement, feasible at every sample), the robust plan then judged at the 11 payloads.
3. maneuver B only: the samples form with 3, 5 and 7 samples of each placement at 3.5 s.

Writes results/robust_vs_payload.json and .md; about 20 minutes on the 2-core CPU.

    python experiments/robust_vs_payload.py [--steps 350] [--count 5] [--maneuvers ABC]
"""

from __future__ import annotations

import argparse

import _common as C

from jaxdp.limits import check_plan
from jaxdp.planning import robust, shaping

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

PAYLOADS = tuple(float(v) for v in np.linspace(250.0, 1500.0, 11))
RANGE = (250.0, 1500.0)
TF = 3.5


def _percent(v: float) -> str:
    return f"{100 * v:.2g} %" if v < 0.1 else f"{100 * v:.0f} %"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=350, help="N of every plan (default 350)")
    ap.add_argument("--count", type=int, default=5, help="payload samples (default 5)")
    ap.add_argument("--maneuvers", default="ABC", help="maneuvers (default ABC)")
    args = ap.parse_args()
    N, S = args.steps, args.count
    params = jaxdp.CraneParams()
    masses = jnp.asarray(PAYLOADS)
    config = jaxdp.PlannerConfig(steps=N)

    def judge(us, m, tf):
        """Residual sway (payloads, 2) [rad] over tf, and the peak acceleration's share of
        the limit (4,)."""
        mm = m._replace(tf=jnp.asarray(tf))
        check = jaxdp.Check.with_step(1e-3, tf, N)
        one = lambda w: jaxdp.resimulate(us, mm, params._replace(m=w), check)[0].residual_sway
        report = check_plan(us, mm, params, check=check)
        return np.asarray(jax.vmap(one)(masses)), 1.0 + np.asarray(report.constraints[4:8])

    rows, table, tf_table, count_table = [], [], [], []

    def record(name, label, tf, us, base, seconds=None, extra=None):
        sway, accel = judge(us, jaxdp.maneuver(name), tf)
        worst = (sway / base).max(axis=1)
        row = dict(maneuver=name, method=label, tf_s=float(tf), payload_kg=list(PAYLOADS),
                   ratio=worst.tolist(), worst_ratio=float(worst.max()),
                   worst_residual_deg=float(np.degrees(sway.max())),
                   peak_acceleration_over_limit=accel.tolist(), plan_seconds=seconds,
                   **(extra or {}))
        rows.append(row)
        C.log(name, label, f"tf {tf:.3f} s", f"worst {_percent(worst.max())}",
              f"accel/limit {accel.max():.2f}")
        return row

    for name in args.maneuvers:
        m = jaxdp.maneuver(name)
        base, _ = judge(jaxdp.plan_quintic(m, params, N)[0], m, TF)
        dp = jaxdp.plan(m, params, config)
        cases = [("DP plan (495 kg)", dp.us)]
        for placement in robust.PLACEMENTS:
            s = jaxdp.parameter_range(params, count=S, placement=placement, m=RANGE)
            r = jaxdp.plan_robust(m, s, config)
            cases.append((f"robust, {S} samples ({placement})", r.us))
        s = jaxdp.parameter_range(params, count=S, m=RANGE)
        cases.append(("robust, sensitivity", jaxdp.plan_robust(m, s, config,
                                                               form="sensitivity").us))
        for label, us in cases:
            row = record(name, label, TF, us, base)
            table.append((name, label, TF, row))
        modes = shaping.sway_modes(m.qf, params)
        for kind in ("zvd", "ei"):
            us, tf = shaping.shaped_quintic(m, shaping.design(kind, modes), N, "extended")
            row = record(name, f"{kind.upper()} shaping (extended)", tf, us, base)
            table.append((name, row["method"], tf, row))

        # the shortest feasible maneuvers
        searches = [("DP plan (495 kg)", params)] + [
            (f"robust, {S} samples ({pl})",
             jaxdp.parameter_range(params, count=S, placement=pl, m=RANGE))
            for pl in ("gauss", "lobatto")]
        for label, p in searches:
            found = jax.jit(lambda mm, p=p: jaxdp.search_tf(mm, p, config, check_dt=0.02))(m)
            tf_min = float(found.tf_min)
            if not np.isfinite(tf_min):
                C.log(name, label, "no feasible tf")
                continue
            mm = m._replace(tf=jnp.asarray(tf_min))
            us = (jaxdp.plan(mm, params, config).us if isinstance(p, jaxdp.CraneParams)
                  else jaxdp.plan_robust(mm, p, config).us)
            row = record(name, label + " at tf_min", tf_min, us, base,
                         extra=dict(search_status=int(found.status)))
            tf_table.append((name, label, tf_min, row))

    if "B" in args.maneuvers:  # how many samples
        m = jaxdp.maneuver("B")
        base, _ = judge(jaxdp.plan_quintic(m, params, N)[0], m, TF)
        for placement in robust.PLACEMENTS:
            for count in (3, 5, 7):
                s = jaxdp.parameter_range(params, count=count, placement=placement, m=RANGE)
                r = jaxdp.plan_robust(m, s, config)
                row = record("B", f"robust, {count} samples ({placement})", TF, r.us, base,
                             extra=dict(study="count", iterations=int(r.iterations),
                                        converged=bool(r.converged)))
                count_table.append((placement, count, row))

    def line(name, label, tf, row):
        return (f"| {name} | {label} | {tf:.3f} | " + " | ".join(_percent(v) for v in row["ratio"])
                + f" | **{_percent(row['worst_ratio'])}** | "
                f"{max(row['peak_acceleration_over_limit']):.2f} |")

    cols = " | ".join(f"{w:g}" for w in PAYLOADS)
    rule = "|---|---|---|" + "---|" * (len(PAYLOADS) + 2)
    head = f"| maneuver | plan | tf [s] | {cols} | worst | peak accel / limit |\n{rule}"
    md = (f"Residual sway over the plain quintic's (tf = 3.5 s) with the same payload [kg], the "
          f"worse of th5 and th6, on jaxdp's nonlinear model (RK4 steps <= 1 ms, 6 s window); "
          f"iterated DP, N = {N}; robust plans for m in 250-1500 kg; shapers designed for "
          f"495 kg. Peak accel / limit: the largest joint acceleration over its limit (above 1 "
          f"the plan exceeds the actuators). Measured on {C.machine()['cpu']}.\n\n"
          f"### At tf = 3.5 s\n\n{head}\n" + "\n".join(line(*t) for t in table)
          + f"\n\n### The shortest feasible maneuver (limits met, residual sway <= 0.5 deg at "
          f"495 kg or at every sample)\n\n{head}\n" + "\n".join(line(*t) for t in tf_table))
    if count_table:
        md += ("\n\n### Samples and placement (maneuver B, tf = 3.5 s)\n\n" + head.replace(
            "maneuver", "placement").replace("| plan |", "| samples |") + "\n"
            + "\n".join(line(pl, str(n), TF, row) for pl, n, row in count_table))
    C.write_json("robust_vs_payload.json", dict(steps=N, count=S, payloads_kg=list(PAYLOADS),
                                                rows=rows, machine=C.machine()))
    C.write_text("robust_vs_payload.md", md + "\n")
    print(md)


if __name__ == "__main__":
    main()
