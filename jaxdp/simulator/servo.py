"""Commanding a plan as on the machine: 60 Hz joint-position samples to position servos.

A plan (held joint accelerations) is resampled at `rate_hz` (60 Hz, the paper's 0.0167 s,
Section IV-B) by `jaxdp.simulator.command.resample`, held or linearly interpolated between samples
(`jaxdp.simulator.command.command_at`) and sent to PD position servos on the four crane joints
of the MuJoCo model, the physics stepping at `timestep` (1 ms by default):

    tau_j = kp_j (q_cmd - q) + kv_j (qd_cmd - qd) + tau_ff_j,

tau_ff the feed-forward force (by default the static gravity load tau_gravity(q_cmd)),

with qd_cmd the command's rate (velocity feed-forward) and tau_gravity the static load of
the crane and the grapple hanging straight at the commanded pose (gravity feed-forward, as a
hydraulic crane holds its load). The servos are MuJoCo actuators of the model
(`servo_model`, one affine "general" actuator per crane joint, `set_servo_gains`): the
force is gain * ctrl + bias, with ctrl = q_cmd + (kv / kp) qd_cmd + tau_ff / kp
(`servo_ctrl`), so a run is an open-loop control sequence that `mujoco.rollout` steps
in C (and MJX on a GPU, `jaxdp.simulator.execute`); the implicitfast integrator treats
the kv term implicitly. The gains come from a bandwidth and a damping ratio per
joint (`ServoGains`): kp = I w^2, kv = 2 zeta I w, with I the joint's diagonal entry of the
mass matrix at the start pose and w = 2 pi bandwidth_hz. The default (4 Hz, zeta = 1,
critically damped) tracks the quintic without overshoot (tested).

The servo evaluation uses the "physical" variant: the paper variant's leveling joint is a
device for matching eqs. 10-11 under prescribed kinematics and has no mass of its own, so it
cannot be stepped freely; the physical hinge is what a machine has. The two differ only in
the damper's reference while the boom pitches (see `jaxdp.simulator.model`).

A MuJoCo simulation that diverges is reset silently and continues from the start: every
step's time is checked and `ServoRollout.diverged` flags it (and `data.warning`).
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np

from .. import validation
from ..model import state
from ..model.params import CraneParams
from .model import (
    build_mjcf,
    crane_addresses,
    full_mass_matrix,
    import_mujoco,
    qpos_qvel_to_state,
    state_to_qpos_qvel,
)

__all__ = [
    "ServoGains",
    "ServoRollout",
    "servo_model",
    "servo_gains",
    "set_servo_gains",
    "gravity_load",
    "servo_ctrl",
    "physics_states",
    "rollout_states",
    "simulate_servo",
]


class ServoGains(NamedTuple):
    """PD position-servo gains from a bandwidth and damping ratio per joint.

    Attributes:
      bandwidth_hz: servo natural frequency per crane joint (th1, th2, th3, d4) [Hz].
      damping_ratio: per joint; 1 is critically damped (no overshoot of a step).
    """

    bandwidth_hz: tuple = (4.0, 4.0, 4.0, 4.0)
    damping_ratio: tuple = (1.0, 1.0, 1.0, 1.0)

    def validate(self) -> ServoGains:
        """Raise `SettingError` unless both fields are 4 finite numbers > 0; return self."""
        for name, unit in (("bandwidth_hz", "Hz"), ("damping_ratio", "")):
            values = tuple(getattr(self, name))
            if len(values) != 4:
                raise validation.SettingError(
                    name, f"{name} must be 4 numbers (th1, th2, th3, d4), got {values!r}")
            for v in values:
                validation.number(name, v, above=0, unit=unit)
        return self


class ServoRollout(NamedTuple):
    """A servo-commanded simulation.

    Attributes:
      t: physics times [s], shape (T,).
      x: states in jaxdp's convention (eq. 23; th5 from F_C1), shape (T, 12).
      q_cmd: commanded joint positions at t, shape (T, 4).
      diverged: MuJoCo reset the simulation (time went backwards) or a state was not finite.
    """

    t: np.ndarray
    x: np.ndarray
    q_cmd: np.ndarray
    diverged: bool


def servo_model(params: CraneParams = CraneParams(), variant: str = "physical",
                timestep: float = 1e-3):
    """The MuJoCo model (physical variant) with a position-servo actuator on each crane joint.

    The integrator is "implicitfast" (joint damping and the servos' kv implicit). The servo
    gains are zero until `set_servo_gains` (which `simulate_servo` calls).
    """
    mujoco = import_mujoco()

    if variant != "physical":
        raise ValueError(
            f"variant must be 'physical' for servo commanding (the paper variant's leveling joint "
            f"cannot be stepped freely), got {variant!r}"
        )
    if not timestep > 0:
        raise ValueError(f"timestep must be > 0 s, got {timestep!r}")
    model = mujoco.MjModel.from_xml_string(build_mjcf(params, variant, timestep, servos=True))
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return model


def _check_servo_model(model):
    if model.nu != 4:
        raise ValueError(
            f"model must come from servo_model (4 servo actuators), got nu = {model.nu}"
        )


def servo_gains(model, x0, gains: ServoGains = ServoGains()):
    """kp, kv (4,) from `gains`: kp = I w^2, kv = 2 zeta I w, I = M_jj at the state x0 (eq. 23)."""
    mujoco = import_mujoco()

    gains = ServoGains(*gains).validate()
    bw, zeta = np.asarray(gains.bandwidth_hz, float), np.asarray(gains.damping_ratio, float)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = state_to_qpos_qvel(model, x0)
    mujoco.mj_forward(model, data)
    M = full_mass_matrix(model, data)
    _, dofs = crane_addresses(model)
    inertia = M[dofs, dofs]
    w = 2 * np.pi * bw
    return inertia * w**2, 2 * zeta * inertia * w


def set_servo_gains(model, kp, kv):
    """Make the servo actuators PD servos, in place: force = kp (ctrl - q) - kv qd.

    With ctrl from `servo_ctrl` this is kp (q_cmd - q) + kv (qd_cmd - qd) + tau_ff.
    """
    _check_servo_model(model)
    kp, kv = np.asarray(kp, float), np.asarray(kv, float)
    if kp.shape != (4,) or kv.shape != (4,) or not (np.all(kp > 0) and np.all(kv >= 0)):
        raise ValueError(f"kp must be 4 numbers > 0 and kv 4 numbers >= 0, got {kp}, {kv}")
    model.actuator_gainprm[:, 0] = kp
    model.actuator_biasprm[:, :3] = np.stack([np.zeros(4), -kp, -kv], axis=1)
    return model


def gravity_load(model, q, data=None):
    """Static generalized force on the crane joints at poses q (n, 4), grapple hanging straight
    (`data`: an `MjData` of the model's size to use as scratch, default a new one)."""
    mujoco = import_mujoco()

    q = np.atleast_2d(np.asarray(q, float))
    data = mujoco.MjData(model) if data is None else data
    _, dofs = crane_addresses(model)
    out = np.empty_like(q)
    zero = np.zeros(4)
    for i, qi in enumerate(q):
        data.qpos[:], data.qvel[:] = state_to_qpos_qvel(model, state.make_state(qi, zero, zero))
        mujoco.mj_forward(model, data)
        out[i] = data.qfrc_bias[dofs]
    return out


def servo_ctrl(q_cmd, qd_cmd, tau_ff, kp, kv):
    """The actuator controls that make the servos apply kp (q_cmd - q) + kv (qd_cmd - qd) + tau_ff.

    Works on NumPy and JAX arrays; broadcasts over leading axes (kp, kv (..., 4)).
    """
    return q_cmd + (kv / kp) * qd_cmd + tau_ff / kp


def physics_states(models, x0s):
    """MuJoCo's full physics states (B, mj_stateSize) at t = 0 of states x0s (B, 12), one model
    per case: what `mujoco.rollout` starts from."""
    mujoco = import_mujoco()

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(models[0])
    out = []
    for m_i, x0 in zip(models, x0s):
        data.qpos[:], data.qvel[:] = state_to_qpos_qvel(m_i, x0)
        data.time = 0.0
        buf = np.empty(mujoco.mj_stateSize(m_i, spec))
        mujoco.mj_getState(m_i, data, buf, spec)
        out.append(buf)
    return np.stack(out)


def rollout_states(models, x0s, ctrls, nthread: int | None = None):
    """Step MuJoCo (C, `mujoco.rollout`, threaded) under open-loop controls; states in jaxdp's form.

    Args:
      models: one servo model per case (the same size), or a single model for all.
      x0s: initial states (B, 12) (eq. 23).
      ctrls: controls (B, T - 1, 4), applied at steps 0 .. T - 2.
      nthread: threads (default: all cores, at most B).

    Returns:
      (t (B, T), x (B, T, 12), diverged (B,)): the initial state first; diverged where
      MuJoCo reset a case (time not increasing by one step) or a state is not finite.
    """
    import os

    mujoco = import_mujoco()
    from mujoco import rollout

    ctrls = np.asarray(ctrls, float)
    x0s = np.atleast_2d(np.asarray(x0s, float))
    if ctrls.ndim != 3 or ctrls.shape[0] != x0s.shape[0] or ctrls.shape[2] != 4:
        raise ValueError(
            f"ctrls must have shape (B, T - 1, 4) with B = x0s.shape[0] = {x0s.shape[0]}, "
            f"got {ctrls.shape}"
        )
    if not np.all(np.isfinite(ctrls)):
        raise ValueError("ctrls must be finite")
    batch = x0s.shape[0]
    models = [models] * batch if not isinstance(models, (list, tuple)) else list(models)
    if len(models) != batch:
        raise ValueError(f"models must be one model or {batch}, got {len(models)}")
    model = models[0]
    states0 = physics_states(models, x0s)
    nthread = nthread or min(batch, os.cpu_count() or 1)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    state, _ = rollout.rollout(models, datas, states0, ctrls)
    # FULLPHYSICS layout: time, qpos, qvel, act, ...
    nq, nv = model.nq, model.nv
    t = np.concatenate([np.zeros((batch, 1)), state[:, :, 0]], axis=1)
    s0 = states0[:, None]
    qpos = np.concatenate([s0[:, :, 1 : 1 + nq], state[:, :, 1 : 1 + nq]], axis=1)
    qvel = np.concatenate([s0[:, :, 1 + nq : 1 + nq + nv], state[:, :, 1 + nq : 1 + nq + nv]],
                          axis=1)
    x = qpos_qvel_to_state(model, qpos, qvel)
    dt = model.opt.timestep
    expected = np.arange(t.shape[1]) * dt
    diverged = np.any(np.abs(t - expected) > 0.5 * dt, axis=1)
    diverged |= ~np.all(np.isfinite(x), axis=(1, 2))
    return t, x, diverged


def simulate_servo(
    model,
    x0,
    t_cmd,
    q_cmd,
    qd_cmd,
    gains: ServoGains = ServoGains(),
    record_every: int = 1,
    tau_ff=None,
) -> ServoRollout:
    """Step MuJoCo with servo forces tracking a joint command given at every physics step.

    Args:
      model: from `servo_model` (not modified: the gains go to a copy).
      x0: initial state (eq. 23), shape (12,); its sway (th5, th5', th6, th6') is set in the
        simulator (Table III for maneuver C).
      t_cmd: physics times, shape (T,), uniformly spaced by model.opt.timestep from 0.
      q_cmd, qd_cmd: commanded joint positions and rates at t_cmd, shape (T, 4)
        (from `jaxdp.simulator.command.command_at`); step i applies the command at t_cmd[i].
      gains: servo gains (`servo_gains` at x0).
      record_every: keep every n-th state.
      tau_ff: feed-forward forces (T, 4); default the gravity load at q_cmd.

    Returns:
      A `ServoRollout` (states after each recorded step, the first at t = 0).
    """
    _check_servo_model(model)
    q_cmd, qd_cmd = np.asarray(q_cmd, float), np.asarray(qd_cmd, float)
    t_cmd = np.asarray(t_cmd, float)
    if q_cmd.shape != qd_cmd.shape or q_cmd.shape != t_cmd.shape + (4,) or t_cmd.shape[0] < 2:
        raise ValueError(
            f"q_cmd and qd_cmd must have shape (T, 4) matching t_cmd (T,), T >= 2, got "
            f"{q_cmd.shape}, {qd_cmd.shape}, {t_cmd.shape}"
        )
    if not (np.all(np.isfinite(q_cmd)) and np.all(np.isfinite(qd_cmd))):
        raise ValueError("q_cmd and qd_cmd must be finite")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ValueError(f"record_every must be an int >= 1, got {record_every!r}")
    x0 = np.asarray(x0, float)
    if x0.shape != (12,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be a finite state of shape (12,), got shape {x0.shape}")
    kp, kv = servo_gains(model, x0, gains)
    model = set_servo_gains(copy.copy(model), kp, kv)
    tau_ff = gravity_load(model, q_cmd) if tau_ff is None else np.asarray(tau_ff, float)
    if tau_ff.shape != q_cmd.shape:
        raise ValueError(f"tau_ff must have shape {q_cmd.shape}, got {tau_ff.shape}")
    ctrl = servo_ctrl(q_cmd, qd_cmd, tau_ff, kp, kv)[:-1]
    t, x, diverged = rollout_states(model, x0[None], ctrl[None], nthread=1)
    keep = slice(None, None, record_every)
    return ServoRollout(t[0][keep], x[0][keep], q_cmd[keep], bool(diverged[0]))
