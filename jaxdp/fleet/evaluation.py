"""Batches of plans evaluated in the simulator: one servo execution per maneuver and its quintic.

`evaluate_batch(scenarios, us)` turns each case's plan, and the quintic of the same maneuver
and N, into a 60 Hz servo command (`jaxdp.simulator.feedforward`), executes them all as one
batch on the MuJoCo forwarder (`jaxdp.simulator.execute`: C MuJoCo on the CPU, MJX on a GPU)
with the case's payload, and measures the residual sway there. It is what
``jaxdp sweep --evaluate`` and ``jaxdp tf-search --evaluate`` run.
"""

from __future__ import annotations

import jax
import numpy as np

from .. import batching, validation
from ..model.maneuvers import Maneuver, initial_state
from ..model.params import CraneParams
from ..planning.planner import plan_quintic
from ..simulator.command import CommandedTrajectory, resample
from ..simulator.execute import ExecutionCases, case_model, execute
from ..simulator.feedforward import COMMANDS, command_samples
from ..simulator.servo import ServoGains, servo_gains, servo_model

__all__ = ["evaluate_batch", "evaluate_controlled_batch"]


def evaluate_batch(
    scenarios,
    us,
    params: CraneParams = CraneParams(),
    *,
    sim: str = "mujoco",
    command: str = "plain",
    hold: float = 6.0,
    rate_hz: float = 60.0,
    record_every: int = 100,
    progress: bool = False,
) -> dict:
    """Evaluate a batch of plans and their quintics in the simulator: one case per maneuver.

    Each plan (and the quintic of the same maneuver and N) becomes a `rate_hz` command, linearly
    interpolated at every 1 ms physics step, and runs on the physical variant with the default
    servos and the case's payload mass (`jaxdp.simulator.execute`: C MuJoCo threaded,
    or MJX vmapped). What `jaxdp sweep --evaluate` (plain) and `jaxdp tf-search --evaluate`
    (servo-aware) run.

    Args:
      scenarios: `jaxdp.fleet.Scenarios` (B cases: maneuver with its tf, payload mass).
      us: the plans' held accelerations (B, N, 4); a plan that is not finite (a failed case)
        is not simulated: its rows are NaN and `simulated` is False.
      params: the simulated crane (its m replaced per case).
      sim: "mujoco" (C, CPU) or "mjx"; hold: simulated time after the latest tf [s].
      command: "plain" (default; `jaxdp.simulator.command.resample`: the planned positions and
        rates, vectorized), "servo-aware" or "ilc" (`feedforward.COMMANDS`: corrected for the
        servos' lag on the case's own model, about 1 s of host work per plan).
      progress: a progress bar over the plans' commands (not "plain").

    Returns:
      dict of NumPy arrays: sim_residual_sway and sim_quintic_residual_sway (B, 2) [rad]
      (max |th5|, |th6| over t >= tf), sim_ratio (B, 2), sim_diverged (B,) bool, simulated
      (B,) bool.
    """
    us = np.asarray(us, float)
    tf = np.asarray(scenarios.maneuver.tf, float).reshape(-1)
    if us.ndim != 3 or us.shape[0] != tf.size or us.shape[2] != 4:
        raise ValueError(f"us must have shape (B, N, 4) with B = {tf.size} maneuvers, "
                         f"got {us.shape}")
    if not (np.isfinite(hold) and hold > 0):
        raise ValueError(f"hold must be a finite time > 0 s, got {hold}")
    validation.choice("command", command, COMMANDS)
    finite = np.all(np.isfinite(us), axis=(1, 2))
    out = {k: np.full((tf.size, 2), np.nan) for k in ("sim_residual_sway",
                                                      "sim_quintic_residual_sway", "sim_ratio")}
    out.update(sim_diverged=np.zeros(tf.size, bool), simulated=finite)
    if not finite.any():
        return out
    if not finite.all():
        keep = np.flatnonzero(finite)
        scenarios, us, tf = scenarios.take(keep), us[keep], tf[keep]
    m = scenarios.maneuver
    model = servo_model(params)
    duration = float(np.max(tf)) + float(hold)
    steps = us.shape[1]
    q_us = jax.vmap(lambda mi, wi: plan_quintic(mi, params._replace(m=wi), steps)[0])(
        m, scenarios.payload_mass)
    x0 = np.asarray(initial_state(m), float)
    gains = np.stack([np.stack(servo_gains(model, x)) for x in x0])  # (B, 2, 4)
    b = x0.shape[0]
    mass = np.asarray(scenarios.payload_mass, float)
    if command == "plain":
        sample = jax.vmap(lambda u, mi: resample(u, mi, rate_hz, duration=duration))
        samples = [sample(plans, m) for plans in (us, np.asarray(q_us, float))]
    else:
        bar = batching.progress_bar(2 * b, progress, f"{command} commands", unit="plan")
        samples = []
        for plans in (us, np.asarray(q_us, float)):
            rows = []
            for i in range(b):
                mi = Maneuver(*(np.asarray(v)[i] for v in m))
                cm = case_model(model, mass[i], params.b5, params.b6, *gains[i])
                rows.append(command_samples(command, cm, plans[i], mi, x0[i], ServoGains(),
                                            "linear", rate_hz, duration))
                bar.update(1)
            samples.append(CommandedTrajectory(*(np.stack(v) for v in zip(*rows))))
        bar.close()
    both = lambda f: np.concatenate([f(samples[0]), f(samples[1])])
    cases = ExecutionCases(
        x0=np.concatenate([x0, x0]), q=both(lambda v: np.asarray(v.q, float)),
        qd=both(lambda v: np.asarray(v.qd, float)), kp=np.concatenate([gains[:, 0]] * 2),
        kv=np.concatenate([gains[:, 1]] * 2), payload_mass=np.concatenate([mass, mass]),
        b5=np.full(2 * b, float(params.b5)), b6=np.full(2 * b, float(params.b6)),
        tf=np.concatenate([tf, tf]))
    run = execute(model, cases, np.asarray(samples[0].t[0], float), duration, sim=sim,
                  record_every=record_every)
    dp, q = run.residual_sway[:b], run.residual_sway[b:]
    out["sim_residual_sway"][finite], out["sim_quintic_residual_sway"][finite] = dp, q
    out["sim_ratio"][finite] = dp / q
    out["sim_diverged"][finite] = run.diverged[:b] | run.diverged[b:]
    return out


def evaluate_controlled_batch(
    scenarios,
    us,
    params: CraneParams,
    plan_params: CraneParams,
    controller,
    *,
    case_index=None,
    seed: int = 0,
    sim: str = "mujoco",
    command: str = "servo-aware",
    shaper: str | None = None,
    shaper_timing: str = "extended",
    design_mass: float | None = None,
    hold: float = 6.0,
) -> dict:
    """A batch of plans run through a controller on the simulator's sensed sway, each against
    its case's payload (which the plans and the controller were not told), beside the quintic
    (and a shaped quintic) run open loop through the same command path
    (`jaxdp.simulator.controlled.execute_controller`). What ``jaxdp sweep --controller`` runs.

    Args:
      scenarios: `jaxdp.fleet.Scenarios` (B cases: maneuver, actual payload mass).
      us: the plans (B, N, 4); a case whose plan is not finite is not run (NaN rows).
      params: the simulated crane (its m replaced per case by the actual payload).
      plan_params: the crane the plans and controllers assume (one for all cases).
      controller: (kind, sensor, replan config): `jaxdp.control.controller_spec`'s arguments.
      case_index: the cases' indices in the sweep (B,), which seed their sensor noise (so a
        case's noise does not depend on how the sweep is chunked); default 0..B-1.
      seed: the sensor-noise seed.
      sim: "mujoco" (C, the CPU) or "mjx" (a GPU); command: "servo-aware" or "plain".
      shaper: None, or a shaper kind (`jaxdp.planning.shaping.SHAPERS`) whose shaped quintic
        (designed for `design_mass`, default plan_params.m, in `shaper_timing`) also runs; a
        case it does not fit (same-tf timing longer than tf) has NaN rows.
      hold: simulated time after the latest tf [s].

    Returns:
      dict of NumPy arrays: sim_residual_sway, sim_quintic_residual_sway, sim_ratio (B, 2)
      [rad, rad, -], sim_diverged (B,), simulated (B,); with a shaper also
      sim_shaped_residual_sway and sim_shaped_ratio (B, 2); for a controller that estimates
      the payload, sim_payload_estimate (B,) [kg] at the end of the run.
    """
    from ..control import controller_spec
    from ..planning import shaping
    from ..simulator.controlled import ControlCases, execute_controller

    kind, sensor, replan = controller
    us = np.asarray(us, float)
    B = us.shape[0]
    index = np.arange(B) if case_index is None else np.asarray(case_index)
    finite = np.all(np.isfinite(us), axis=(1, 2))
    nan2 = lambda: np.full((B, 2), np.nan)
    out = dict(sim_residual_sway=nan2(), sim_quintic_residual_sway=nan2(), sim_ratio=nan2(),
               sim_diverged=np.zeros(B, bool), simulated=finite)
    if shaper is not None:
        out.update(sim_shaped_residual_sway=nan2(), sim_shaped_ratio=nan2())
    if kind == "mpc":
        out["sim_payload_estimate"] = np.full(B, np.nan)
    if not finite.any():
        return out
    keep = np.flatnonzero(finite)
    sc = scenarios.take(keep)
    m = sc.maneuver
    dtype = np.asarray(m.q0).dtype
    model = servo_model(params)
    x0 = np.asarray(initial_state(m), float)
    gains = np.stack([np.stack(servo_gains(model, x)) for x in x0])  # (b, 2, 4)
    mass = np.asarray(sc.payload_mass, float)
    base = jax.random.key(seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(jax.numpy.asarray(index[keep]))
    steps = us.shape[1]
    q_us = jax.vmap(lambda mi: plan_quintic(mi, plan_params, steps)[0])(m)
    runs = {"dp": (kind, us[keep], m), "quintic": ("open-loop", np.asarray(q_us), m)}
    fits = None
    if shaper is not None:
        design = plan_params._replace(m=float(plan_params.m if design_mass is None
                                              else design_mass))
        rows, tfs, fits = [], [], []
        for i in range(keep.size):
            mi = Maneuver(*(np.asarray(v)[i] for v in m))
            try:
                u, tf = shaping.shaped_quintic(
                    mi, shaping.design(shaper, shaping.sway_modes(mi.qf, design)), steps,
                    shaper_timing)
                rows.append(np.asarray(u)), tfs.append(float(tf)), fits.append(True)
            except validation.SettingError:  # same-tf timing: the shaper is longer than tf
                rows.append(np.zeros((steps, 4))), tfs.append(float(mi.tf)), fits.append(False)
        fits = np.asarray(fits)
        runs["shaped"] = ("open-loop", np.stack(rows),
                          m._replace(tf=jax.numpy.asarray(np.asarray(tfs, dtype))))
    res = {}
    for label, (k, plans, mans) in runs.items():
        spec = controller_spec(k, sensor, replan=replan)
        cases = ControlCases(mans, jax.numpy.asarray(plans, dtype), plan_params, mass,
                             np.full(keep.size, float(params.b5)),
                             np.full(keep.size, float(params.b6)), gains[:, 0], gains[:, 1],
                             keys)
        res[label] = execute_controller(model, spec, cases, sensor, hold, command=command,
                                        sim=sim)
    q = res["quintic"].residual_sway
    out["sim_residual_sway"][keep] = res["dp"].residual_sway
    out["sim_quintic_residual_sway"][keep] = q
    out["sim_ratio"][keep] = res["dp"].residual_sway / q
    out["sim_diverged"][keep] = res["dp"].diverged | res["quintic"].diverged
    if shaper is not None:
        shaped = np.where(fits[:, None], res["shaped"].residual_sway, np.nan)
        out["sim_shaped_residual_sway"][keep] = shaped
        out["sim_shaped_ratio"][keep] = shaped / q
        out["sim_diverged"][keep] |= res["shaped"].diverged & fits
    if kind == "mpc":
        out["sim_payload_estimate"][keep] = np.asarray(res["dp"].info["mass"])[:, -1]
    return out
