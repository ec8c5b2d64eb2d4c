"""Closing the execution gap: each approach's residual sway in MuJoCo and cost.

For maneuvers A, B, C, the iterated LNT plan (N = 350) executed on the MuJoCo servos
(physical hinge, 4 Hz critically damped servos, 1 ms physics) through 60 Hz samples,
linear or cubic interpolation and zero-order hold, with:

* plain: the planned positions (the paper's pipeline), plan on eq. 10's damping form;
* plain, plan on the physical hinge (hinge_coupling = 1, the simulator's damping);
* servo-aware: the command corrected through the machine's inverse dynamics and the servo's
  inverse (`jaxdp.simulator.feedforward.servo_aware_samples`), plan on the physical hinge;
* ILC 1, 2, 3: learning iterations on the simulator from the plain command
  (`ilc_samples`), plan on the physical hinge.

Ratios are against the quintic sent plainly (the paper's baseline). Cost: wall seconds to
make the command (C MuJoCo, this machine), besides planning.

Outputs: results/execution_gap.{json,md}.

    python experiments/execution_gap.py        # ~2 min on 2 cores
"""

from __future__ import annotations

import argparse
import time

import _common as C
from _common import jaxdp, log, np

from jaxdp.model.maneuvers import initial_state
from jaxdp.simulator.command import command_at, resample
from jaxdp.simulator.feedforward import ilc_samples, physics_times, servo_aware_samples
from jaxdp.simulator.servo import servo_model, simulate_servo

TF, HOLD = 3.5, 6.0


def main():
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # --help only
    P = jaxdp.CraneParams()
    P_hinge = P._replace(hinge_coupling=1.0)
    model = servo_model(P)
    t = physics_times(TF + HOLD, model.opt.timestep)
    rows = []

    def residual(m, samples, mode):
        cmd = command_at(t, samples, mode)
        run = simulate_servo(model, np.asarray(initial_state(m)), t, np.asarray(cmd.q),
                             np.asarray(cmd.qd))
        assert not run.diverged
        return np.abs(run.x[run.t >= TF][:, [8, 10]]).max(axis=0)

    for name in "ABC":
        m = jaxdp.maneuver(name)
        x0 = np.asarray(initial_state(m))
        cfg = jaxdp.PlannerConfig(steps=350)
        us_paper = np.asarray(jaxdp.plan(m, P, cfg).us)
        us_hinge = np.asarray(jaxdp.plan(m, P_hinge, cfg).us)
        quintic = resample(jaxdp.plan_quintic(m, P, 350)[0], m, 60.0, duration=TF + HOLD)
        base = {mode: residual(m, quintic, mode) for mode in ("linear", "cubic", "hold")}
        for mode in ("linear", "cubic", "hold"):
            approaches = {
                "plain (plan on eq. 10)": lambda: resample(us_paper, m, 60.0, duration=TF + HOLD),
                "plain (plan on the physical hinge)":
                    lambda: resample(us_hinge, m, 60.0, duration=TF + HOLD),
                "servo-aware": lambda: servo_aware_samples(model, us_hinge, m, x0,
                                                           duration=TF + HOLD, mode=mode),
            }
            for k in (1, 2, 3):
                approaches[f"ILC, {k} iteration{'s' if k > 1 else ''}"] = (
                    lambda k=k: ilc_samples(model, us_hinge, m, x0, mode=mode, iterations=k,
                                            duration=TF + HOLD)[0])
            for label, make in approaches.items():
                t0 = time.perf_counter()
                samples = make()
                cost = time.perf_counter() - t0
                res = residual(m, samples, mode)
                rows.append(dict(maneuver=name, mode=mode, approach=label,
                                 residual_deg=(res * C.DEG).tolist(),
                                 ratio=(res / base[mode]).tolist(), command_seconds=cost,
                                 quintic_deg=(base[mode] * C.DEG).tolist()))
                log(name, mode, label, np.round(res / base[mode], 5), f"{cost:.2f} s")
    C.write_json("execution_gap.json", dict(rows=rows, machine=C.machine()))
    lines = ["| maneuver | interpolation | approach | residual th5 / th6 [deg] | ratio th5 / th6 "
             "| command cost [s] |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['maneuver']} | {r['mode']} | {r['approach']} | "
                     f"{r['residual_deg'][0]:.3g} / {r['residual_deg'][1]:.3g} | "
                     f"{r['ratio'][0]:.2%} / {r['ratio'][1]:.2%} | {r['command_seconds']:.2f} |")
    table = "\n".join(lines)
    (C.RESULTS / "execution_gap.md").write_text(table + "\n")
    print(table)


if __name__ == "__main__":
    main()
