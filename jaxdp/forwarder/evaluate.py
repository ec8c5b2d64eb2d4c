"""A plan and its quintic baseline executed in the simulator: the paper's Section IV-B/C check.

`simulate_plans` turns each plan into a 60 Hz servo command (`jaxdp.forwarder.feedforward`,
the same command kind for every plan, so a ratio compares plans, not commands), runs them
as one batch (`jaxdp.forwarder.batch.execute`, C MuJoCo or MJX) on the physical variant
with the default servos, and returns the simulated states and the residual sway
max |th5|, |th6| over [tf, tf + hold].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..command import CommandedTrajectory
from ..crane.params import CraneParams
from ..maneuvers import Maneuver, initial_state
from .batch import ExecutionCases, case_model, execute
from .feedforward import COMMANDS, command_samples
from .servo import ServoGains, servo_gains, servo_model

__all__ = ["SimulatedPlans", "simulate_plans", "simulate_batch"]


class SimulatedPlans(NamedTuple):
    """Plans executed in the simulator (one entry per plan, in the order given).

    Attributes:
      labels: the plans' names.
      t: recorded times (R,) [s].
      x: simulated states (P, R, 12), eq. 23 (th5 from F_C1).
      samples_t: the 60 Hz sample times (J,) [s].
      samples_q, samples_qd: the commanded samples (P, J, 4) (what was sent to the servos).
      residual_sway: max |th5|, |th6| over t >= tf (P, 2) [rad].
      diverged: (P,) bool.
    """

    labels: tuple
    t: np.ndarray
    x: np.ndarray
    samples_t: np.ndarray
    samples_q: np.ndarray
    samples_qd: np.ndarray
    residual_sway: np.ndarray
    diverged: np.ndarray


def simulate_plans(
    plans: dict,
    maneuver: Maneuver,
    params: CraneParams = CraneParams(),
    *,
    sim: str = "mujoco",
    command: str = "servo-aware",
    mode: str = "linear",
    gains: ServoGains = ServoGains(),
    hold: float = 6.0,
    timestep: float = 1e-3,
    rate_hz: float = 60.0,
    record_every: int = 10,
    model=None,
) -> SimulatedPlans:
    """Execute plans (held joint accelerations) on the simulated forwarder.

    Args:
      plans: {label: us (N, 4)}, e.g. {"quintic": ..., "dp": ...}.
      maneuver: the maneuver (its q0, tf and sway0; sway0 is set in the simulator).
      params: the simulated machine (its payload m, damping b5, b6; the hinge is physical
        whatever params.hinge_coupling says).
      sim: "mujoco" (C, CPU) or "mjx".
      command: "plain", "servo-aware" (default) or "ilc" (`feedforward.COMMANDS`).
      mode: "linear" (default) or "hold" between the samples.
      gains: servo gains; hold: simulated time after tf [s]; timestep: physics step [s].
      rate_hz: command sample rate; record_every: keep every n-th physics step.
      model: a `servo_model` to use (default built from params and timestep).

    Returns:
      `SimulatedPlans`.
    """
    if not plans:
        raise ValueError("plans must hold at least one plan")
    if not (np.isfinite(hold) and hold > 0):
        raise ValueError(f"hold must be a finite time > 0 s, got {hold}")
    model = servo_model(params, timestep=timestep) if model is None else model
    tf = float(maneuver.tf)
    duration = tf + float(hold)
    x0 = np.asarray(initial_state(maneuver), float)
    kp, kv = servo_gains(model, x0, gains)
    labels = tuple(plans)
    samples = []
    for label in labels:
        us = np.asarray(plans[label], float)
        if not np.all(np.isfinite(us)):
            raise ValueError(f"plan {label!r} is not finite")
        samples.append(command_samples(command, model, us, maneuver, x0, gains, mode, rate_hz,
                                       duration))
    n = len(labels)
    cases = ExecutionCases(
        x0=np.tile(x0, (n, 1)),
        q=np.stack([np.asarray(s.q) for s in samples]),
        qd=np.stack([np.asarray(s.qd) for s in samples]),
        kp=np.tile(kp, (n, 1)),
        kv=np.tile(kv, (n, 1)),
        payload_mass=np.full(n, float(params.m)),
        b5=np.full(n, float(params.b5)),
        b6=np.full(n, float(params.b6)),
        tf=np.full(n, tf),
    )
    st = np.asarray(samples[0].t)
    run = execute(model, cases, st, duration, mode=mode, sim=sim, record_every=record_every)
    return SimulatedPlans(labels, run.t, run.x, st, cases.q, cases.qd, run.residual_sway,
                          run.diverged)


def simulate_batch(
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
    """Execute a batch of plans and their quintics on the servos: one case per maneuver.

    Each plan (and the quintic of the same maneuver and N) becomes a `rate_hz` command, linearly
    interpolated at every 1 ms physics step, and runs on the physical variant with the default
    servos and the case's payload mass (`jaxdp.forwarder.batch.execute`: C MuJoCo threaded,
    or MJX vmapped). What `jaxdp sweep --evaluate` (plain) and `jaxdp tf-search --evaluate`
    (servo-aware) run.

    Args:
      scenarios: `jaxdp.scenarios.Scenarios` (B cases: maneuver with its tf, payload mass).
      us: the plans' held accelerations (B, N, 4); a plan that is not finite (a failed case)
        is not simulated: its rows are NaN and `simulated` is False.
      params: the simulated crane (its m replaced per case).
      sim: "mujoco" (C, CPU) or "mjx"; hold: simulated time after the latest tf [s].
      command: "plain" (default; `jaxdp.command.resample`: the planned positions and rates,
        vectorized), "servo-aware" or "ilc" (`feedforward.COMMANDS`: corrected for the servos'
        lag on the case's own model, about 1 s of host work per plan).
      progress: a progress bar over the plans' commands (not "plain").

    Returns:
      dict of NumPy arrays: sim_residual_sway and sim_quintic_residual_sway (B, 2) [rad]
      (max |th5|, |th6| over t >= tf), sim_ratio (B, 2), sim_diverged (B,) bool, simulated
      (B,) bool.
    """
    import jax

    from ..command import resample
    from ..planner import plan_quintic

    us = np.asarray(us, float)
    tf = np.asarray(scenarios.maneuver.tf, float).reshape(-1)
    if us.ndim != 3 or us.shape[0] != tf.size or us.shape[2] != 4:
        raise ValueError(f"us must have shape (B, N, 4) with B = {tf.size} maneuvers, "
                         f"got {us.shape}")
    if not (np.isfinite(hold) and hold > 0):
        raise ValueError(f"hold must be a finite time > 0 s, got {hold}")
    if command not in COMMANDS:
        raise ValueError(f"command must be one of {COMMANDS}, got {command!r}")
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
        from ..batch import progress_bar

        bar = progress_bar(2 * b, progress, f"{command} commands")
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
