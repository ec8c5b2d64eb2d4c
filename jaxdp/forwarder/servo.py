"""Commanding a plan as on the machine: 60 Hz joint-position samples to position servos.

A plan (held joint accelerations) is resampled at `rate_hz` (60 Hz, the paper's 0.0167 s,
Section IV-B) by `jaxdp.command.resample`, held or linearly interpolated between samples
(`jaxdp.command.command_at`) and sent to PD position servos on the four crane joints of the
MuJoCo model, the physics stepping at `timestep` (1 ms by default):

    tau_j = kp_j (q_cmd - q) + kv_j (qd_cmd - qd) + tau_gravity_j(q_cmd)

with qd_cmd the command's rate (velocity feed-forward) and tau_gravity the static load of
the crane and the grapple hanging straight at the commanded pose (gravity feed-forward, as a
hydraulic crane holds its load). The gains come from a bandwidth and a damping ratio per
joint (`ServoGains`): kp = I w^2, kv = 2 zeta I w, with I the joint's diagonal entry of the
mass matrix at the start pose and w = 2 pi bandwidth_hz. The default (4 Hz, zeta = 1,
critically damped) tracks the quintic without overshoot (tested).

The servo evaluation uses the "physical" variant: the paper variant's leveling joint is a
device for matching eqs. 10-11 under prescribed kinematics and has no mass of its own, so it
cannot be stepped freely; the physical hinge is what a machine has. The two differ only in
the damper's reference while the boom pitches (see `jaxdp.forwarder.model`).

A MuJoCo simulation that diverges is reset silently and continues from the start: every
step's time is checked and `ServoRollout.diverged` flags it (and `data.warning`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..crane.params import CraneParams
from .model import (
    crane_addresses,
    full_mass_matrix,
    load_model,
    qpos_qvel_to_state,
    state_to_qpos_qvel,
)

__all__ = ["ServoGains", "ServoRollout", "servo_model", "simulate_servo"]


class ServoGains(NamedTuple):
    """PD position-servo gains from a bandwidth and damping ratio per joint.

    Attributes:
      bandwidth_hz: servo natural frequency per crane joint (th1, th2, th3, d4) [Hz].
      damping_ratio: per joint; 1 is critically damped (no overshoot of a step).
    """

    bandwidth_hz: tuple = (4.0, 4.0, 4.0, 4.0)
    damping_ratio: tuple = (1.0, 1.0, 1.0, 1.0)


class ServoRollout(NamedTuple):
    """A servo-commanded simulation.

    Attributes:
      t: physics times [s], shape (T,).
      x: states in jaxdp's convention (eq. 23; th5 from F_C1), shape (T, 12).
      q_cmd: commanded joint positions at t, shape (T, 4).
      diverged: MuJoCo reset the simulation (time went backwards) or raised a warning.
    """

    t: np.ndarray
    x: np.ndarray
    q_cmd: np.ndarray
    diverged: bool


def servo_model(params: CraneParams = CraneParams(), variant: str = "physical", timestep: float = 1e-3):
    """The MuJoCo model with the crane joints left to `simulate_servo`'s control forces.

    The integrator is "implicitfast" (joint damping implicit); the servo force is applied as a
    generalized force held over each physics step, i.e. a servo loop at 1 / timestep.
    """
    import mujoco

    if variant != "physical":
        raise ValueError(
            f"variant must be 'physical' for servo commanding (the paper variant's leveling joint "
            f"cannot be stepped freely), got {variant!r}"
        )
    if not timestep > 0:
        raise ValueError(f"timestep must be > 0 s, got {timestep!r}")
    model = load_model(variant, params, timestep)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return model


def _gains(model, x0, gains: ServoGains):
    import mujoco

    bw, zeta = np.asarray(gains.bandwidth_hz, float), np.asarray(gains.damping_ratio, float)
    if bw.shape != (4,) or zeta.shape != (4,) or np.any(bw <= 0) or np.any(zeta <= 0):
        raise ValueError(
            f"gains.bandwidth_hz and gains.damping_ratio must be 4 positive numbers, got {gains}"
        )
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = state_to_qpos_qvel(model, x0)
    mujoco.mj_forward(model, data)
    M = full_mass_matrix(model, data)
    _, dofs = crane_addresses(model)
    inertia = M[dofs, dofs]
    w = 2 * np.pi * bw
    return inertia * w**2, 2 * zeta * inertia * w


def _gravity_load(model, q_cmd):
    """Static generalized force on the crane joints at each commanded pose, grapple hanging straight."""
    import mujoco

    data = mujoco.MjData(model)
    _, dofs = crane_addresses(model)
    out = np.empty_like(q_cmd)
    x = np.zeros(12)
    for i, q in enumerate(q_cmd):
        x[0:8:2] = q
        data.qpos[:], data.qvel[:] = state_to_qpos_qvel(model, x)
        mujoco.mj_forward(model, data)
        out[i] = data.qfrc_bias[dofs]
    return out


def simulate_servo(
    model,
    x0,
    t_cmd,
    q_cmd,
    qd_cmd,
    gains: ServoGains = ServoGains(),
    record_every: int = 1,
) -> ServoRollout:
    """Step MuJoCo with servo forces tracking a joint command given at every physics step.

    Args:
      model: from `servo_model`.
      x0: initial state (eq. 23), shape (12,); its sway (th5, th5', th6, th6') is set in the
        simulator (Table III for maneuver C).
      t_cmd: physics times, shape (T,), uniformly spaced by model.opt.timestep from 0.
      q_cmd, qd_cmd: commanded joint positions and rates at t_cmd, shape (T, 4)
        (from `jaxdp.command.command_at`).
      gains: servo gains.
      record_every: keep every n-th state.

    Returns:
      A `ServoRollout` (states after each recorded step, the first at t = 0).
    """
    import mujoco

    q_cmd, qd_cmd = np.asarray(q_cmd, float), np.asarray(qd_cmd, float)
    t_cmd = np.asarray(t_cmd, float)
    if q_cmd.shape != qd_cmd.shape or q_cmd.shape != t_cmd.shape + (4,):
        raise ValueError(
            f"q_cmd and qd_cmd must have shape (T, 4) matching t_cmd (T,), got "
            f"{q_cmd.shape}, {qd_cmd.shape}, {t_cmd.shape}"
        )
    if not (np.all(np.isfinite(q_cmd)) and np.all(np.isfinite(qd_cmd))):
        raise ValueError("q_cmd and qd_cmd must be finite")
    kp, kv = _gains(model, np.asarray(x0, float), gains)
    tau_g = _gravity_load(model, q_cmd)
    qadr, dofs = crane_addresses(model)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = state_to_qpos_qvel(model, x0)
    mujoco.mj_forward(model, data)
    ts, xs, qc = [0.0], [qpos_qvel_to_state(model, data.qpos, data.qvel)], [q_cmd[0]]
    diverged = False
    for i in range(len(t_cmd) - 1):
        err = q_cmd[i] - data.qpos[qadr]
        derr = qd_cmd[i] - data.qvel[dofs]
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[dofs] = kp * err + kv * derr + tau_g[i]
        before = data.time
        mujoco.mj_step(model, data)
        if data.time < before or not np.isfinite(data.qpos).all():
            diverged = True
            break
        if (i + 1) % record_every == 0:
            ts.append(data.time)
            xs.append(qpos_qvel_to_state(model, data.qpos, data.qvel))
            qc.append(q_cmd[i + 1])
    diverged = diverged or any(int(w.number) > 0 for w in data.warning)
    return ServoRollout(np.asarray(ts), np.asarray(xs), np.asarray(qc), diverged)
