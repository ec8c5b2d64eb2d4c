"""A plan and its quintic baseline executed in the simulator: the paper's Section IV-B/C check.

In jaxdp, to *evaluate* a plan is to execute it in the simulator and measure the residual
sway there (`jaxdp evaluate`, ``jaxdp sweep --evaluate``); the check on the equations is
`jaxdp.metrics`. `evaluate_plans` turns each plan into a 60 Hz servo command
(`jaxdp.simulator.feedforward`, the same command kind for every plan, so a ratio compares plans,
not commands), runs them as one batch (`jaxdp.simulator.execute`, C MuJoCo or MJX) on the
physical variant
with the default servos, and returns the simulated states and the residual sway
max |th5|, |th6| over [tf, tf + hold].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model.maneuvers import Maneuver, initial_state
from ..model.params import CraneParams
from .execute import ExecutionCases, execute
from .feedforward import command_samples
from .servo import ServoGains, servo_gains, servo_model

__all__ = ["SimulatedPlans", "evaluate_plans"]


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


def evaluate_plans(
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
      mode: "linear" (default), "cubic" or "hold" between the samples
        (`jaxdp.simulator.command`).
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
