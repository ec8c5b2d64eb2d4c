"""Closing the execution gap: 60 Hz commands that make the servos execute the plan.

A plan is made on the sway equations (eqs. 10-11) with the crane joints as ideal double
integrators. Sent as 60 Hz position samples to PD servos (`jaxdp.simulator.servo`), the
joints lag the plan by up to a few milliradians (servo lag plus the reaction of the
swinging load), and a plan that leaves 1e-5 degree of sway in the equations leaves
0.1-0.4 degree in the simulator (2-4 % of the quintic's, `experiments/servo_residual.py`).
The sway only sees the joints' motion, so the cure is a command under which the joints
follow the planned trajectory q*(t). Three commands (`COMMANDS`):

* "plain": the planned positions and rates sampled at 60 Hz (the paper's method).
* "servo-aware" (`servo_aware_samples`, the default): plan through the servo and the
  machine's dynamics. Along the plan (joints on q*(t), the grapple swinging as MuJoCo's
  model says under those prescribed joints), inverse dynamics gives the joint forces
  tau*(t) the motion needs; the servo must supply D = tau* - tau_gravity(q*) beyond its
  gravity feed-forward. With q_c = q* + r, the PD law kp (q_c - q*) + kv (q_c' - q*') = D
  gives the first-order filter

      kv r' + kp r = D(t),  r(0) = 0,

  solved exactly for D held over each physics step; the command samples are q* + r and
  q*' + r' at 60 Hz. One prescribed simulation and one inverse-dynamics pass on the
  controller's model (CPU MuJoCo), no trial runs; the 60 Hz linear interpolation of the
  corrected command is the only approximation left.
* "ilc" (`ilc_samples`): iterative learning control on the simulator: run, measure the
  joints' tracking error e = q* - q at the sample times, add it to the position samples,
  repeat. For the linear servo model the error shrinks by |s^2 / (s^2 + 2 zeta w s + w^2)|
  per iteration (w^2 / omega^2 ~ 60 below the 0.5 Hz of these maneuvers at 4 Hz
  bandwidth), so one or two iterations suffice. Each iteration is one simulation of the
  machine it runs on, which a real machine can do only by repeating the maneuver.

Both leave below 0.2 % of the quintic's residual sway for maneuvers A, B and C with the
default servos and linear interpolation (`experiments/README.md`, "Closing the execution
gap"). Both need a plan made with `hinge_coupling=1` (the physical hinge the simulator
has): the command can only execute the plan; the plan must be right for the machine.
"""

from __future__ import annotations

import copy
import math
from typing import NamedTuple

import numpy as np

from ..model import state
from ..model.maneuvers import Maneuver
from .command import MODES, CommandedTrajectory, command_at, joint_trajectory, resample
from .model import crane_addresses, import_mujoco, state_to_qpos_qvel
from .prescribed import _PassiveDynamics, simulate_prescribed
from .servo import ServoGains, gravity_load, servo_gains, simulate_servo

__all__ = ["COMMANDS", "IlcHistory", "physics_times", "servo_aware_samples", "ilc_samples",
           "command_samples"]

#: Ways to turn a plan into 60 Hz servo commands (see the module docstring).
COMMANDS = ("plain", "servo-aware", "ilc")


class IlcHistory(NamedTuple):
    """Per ILC iteration (the first is the starting command): max |q* - q| per joint (I + 1, 4)."""

    tracking_error: np.ndarray


def physics_times(duration: float, timestep: float) -> np.ndarray:
    """Physics step times 0, dt, .., covering `duration` (the last at or after it)."""
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be finite and > 0 s, got {duration}")
    if not (math.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be finite and > 0 s, got {timestep}")
    return np.arange(math.ceil(duration / timestep - 1e-9) + 1) * timestep


def _plan_inputs(us, maneuver: Maneuver, duration):
    us = np.asarray(us, float)
    tf = float(maneuver.tf)
    if duration is None:
        duration = tf
    if not duration >= tf:
        raise ValueError(f"duration must be >= tf = {tf} s, got {duration}")
    return us, tf, float(duration)


class JointForces:
    """tau*(x, u): the forces on the crane joints that make them move at accelerations u from
    state x, the grapple swinging as MuJoCo's model says under those prescribed joints (its
    accelerations from `_PassiveDynamics`), by inverse dynamics on `model`."""

    def __init__(self, model):
        self.mujoco = import_mujoco()
        self.model = model
        self.passive = _PassiveDynamics(model)
        self.data = self.mujoco.MjData(model)
        self.data.ctrl[:] = 0.0
        self.dofs = crane_addresses(model)[1]

    def __call__(self, x, u):
        f, d = self.passive, self.data
        qpos, qvel = state_to_qpos_qvel(self.model, x)
        sway = np.concatenate([qpos[f.pas_qpos], qvel[f.pas_dof]])
        d.qpos[:], d.qvel[:] = qpos, qvel
        d.qacc[:] = 0.0
        d.qacc[self.dofs] = u
        d.qacc[f.pas_dof] = f(state.joints(x), state.joint_rates(x), u, sway)[2:]
        self.mujoco.mj_inverse(self.model, d)
        return d.qfrc_inverse[self.dofs].copy()


def servo_aware_samples(
    model,
    us,
    maneuver: Maneuver,
    x0,
    gains: ServoGains = ServoGains(),
    rate_hz: float = 60.0,
    duration: float | None = None,
    substeps: int = 10,
    mode: str = "linear",
) -> CommandedTrajectory:
    """60 Hz command samples that make the PD servos track the plan (see the module docstring).

    Args:
      model: the controller's model of the machine, from `servo_model` (its crane inertias,
        payload and damping are what the command compensates).
      us: the plan's held joint accelerations (N, 4); maneuver: its `Maneuver`.
      x0: the initial state (eq. 23) the servos start from (sets the sway and the gains).
      gains: the servo gains the command is computed for.
      rate_hz, duration: as `jaxdp.simulator.command.resample` (duration >= tf covers the hold).
      substeps: RK4 steps per plan step of the prescribed simulation.
      mode: the interpolation the samples will be sent with ("linear", "cubic" or "hold";
        `jaxdp.simulator.command`; a sample carries the corrected rate, which the cubic
        follows between samples). For "hold" each sample is the
        corrected trajectory at the middle of its hold interval, t_j + 1 / (2 rate_hz): a
        zero-order hold delays the command by half a period on average, which matters when
        the grapple already swings at the start (maneuver C), not from rest.

    Returns:
      `CommandedTrajectory` of the corrected samples (positions and rates).
    """
    us, tf, duration = _plan_inputs(us, maneuver, duration)
    x0 = np.asarray(x0, float)
    n = us.shape[0]
    h = tf / n
    hold = max(0, math.ceil((duration - tf) / h - 1e-9)) + 1
    pres = simulate_prescribed(model, x0, us, h, substeps=substeps, hold_steps=hold)
    joint_forces = JointForces(model)
    u_all = np.concatenate([us, np.zeros((hold, 4))])  # u_k over [t_k, t_k+1), k < N + hold

    # tau* jumps with u_k at the grid times: take both ends of each step, linear in between.
    steps = len(u_all)
    start_f = np.array([joint_forces(pres.x[k], u_all[k]) for k in range(steps)])
    end_f = np.array([joint_forces(pres.x[k + 1], u_all[k]) for k in range(steps)])
    gravity = gravity_load(model, state.joints(pres.x))
    kp, kv = servo_gains(model, x0, gains)
    dt = model.opt.timestep
    t = physics_times(duration, dt)
    k = np.clip(np.floor(t / h + 1e-9).astype(int), 0, steps - 1)
    w = np.clip((t - pres.t[k]) / h, 0.0, 1.0)[:, None]
    d_t = (1 - w) * (start_f[k] - gravity[k]) + w * (end_f[k] - gravity[k + 1])
    decay = np.exp(-kp / kv * dt)
    r = np.zeros_like(d_t)
    for i in range(len(t) - 1):  # kv r' + kp r = D, D held over the step
        r[i + 1] = r[i] * decay + d_t[i] / kp * (1.0 - decay)
    rd = (d_t - kp * r) / kv
    samples = resample(us, maneuver, rate_hz, duration=duration)
    ts = np.asarray(samples.t)
    at = _hold_times(ts, mode, rate_hz)
    q_at, qd_at, _ = (np.asarray(v) for v in joint_trajectory(us, maneuver, at))
    r_s = _interp_rows(at, t, r)
    rd_s = _interp_rows(at, t, rd)
    return CommandedTrajectory(ts, q_at + r_s, qd_at + rd_s)


def _interp_rows(at, t, y):
    """Each column of y (len(t), k) linearly interpolated at the times `at`."""
    return np.stack([np.interp(at, t, y[:, j]) for j in range(y.shape[1])], axis=1)


def _hold_times(ts, mode: str, rate_hz: float):
    """Where to read a trajectory for each sample: at t_j (linear, cubic) or mid-interval
    (hold)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if mode != "hold":
        return ts
    at = ts + 0.5 / rate_hz
    at[-1] = ts[-1]  # the last sample is held for ever: the final position
    return at


def ilc_samples(
    model,
    us,
    maneuver: Maneuver,
    x0,
    gains: ServoGains = ServoGains(),
    mode: str = "linear",
    iterations: int = 2,
    rate_hz: float = 60.0,
    duration: float | None = None,
    start: CommandedTrajectory | None = None,
):
    """Iterative learning control on the simulator: samples += tracking error, `iterations` times.

    Args:
      model: the simulated machine (`servo_model`); each iteration is one `simulate_servo`.
      us, maneuver, x0, gains, rate_hz, duration: as `servo_aware_samples`.
      mode: "linear", "cubic" or "hold" interpolation of the samples.
      iterations: learning iterations (>= 0).
      start: the first command (default the plain samples).

    In "hold" mode the error is read at the middle of each hold interval (see
    `servo_aware_samples`).

    Returns:
      (samples, `IlcHistory`).
    """
    if not (isinstance(iterations, int) and iterations >= 0):
        raise ValueError(f"iterations must be an int >= 0, got {iterations!r}")
    us, tf, duration = _plan_inputs(us, maneuver, duration)
    t = physics_times(duration, model.opt.timestep)
    q_star, qd_star, _ = (np.asarray(v) for v in joint_trajectory(us, maneuver, t))
    samples = start if start is not None else resample(us, maneuver, rate_hz, duration=duration)
    ts = np.asarray(samples.t)
    at = _hold_times(ts, mode, rate_hz)
    sq, sqd = np.array(samples.q, float), np.array(samples.qd, float)
    errors = []
    for it in range(iterations + 1):
        cmd = command_at(t, CommandedTrajectory(ts, sq, sqd), mode)
        run = simulate_servo(model, x0, t, np.asarray(cmd.q), np.asarray(cmd.qd), gains)
        if run.diverged:
            raise RuntimeError(f"the servo simulation diverged in ILC iteration {it}")
        e_q, e_qd = q_star - state.joints(run.x), qd_star - state.joint_rates(run.x)
        errors.append(np.abs(e_q).max(axis=0))
        if it == iterations:
            break
        sq = sq + _interp_rows(at, t, e_q)
        sqd = sqd + _interp_rows(at, t, e_qd)
    return CommandedTrajectory(ts, sq, sqd), IlcHistory(np.asarray(errors))


def command_samples(
    kind: str,
    model,
    us,
    maneuver: Maneuver,
    x0,
    gains: ServoGains = ServoGains(),
    mode: str = "linear",
    rate_hz: float = 60.0,
    duration: float | None = None,
    ilc_iterations: int = 2,
) -> CommandedTrajectory:
    """The 60 Hz command of a plan by one of `COMMANDS` ("ilc" starts from "servo-aware")."""
    if kind not in COMMANDS:
        raise ValueError(f"command must be one of {COMMANDS}, got {kind!r}")
    if kind == "plain":
        s = resample(us, maneuver, rate_hz, duration=duration)
        return CommandedTrajectory(*(np.asarray(v) for v in s))
    s = servo_aware_samples(model, us, maneuver, x0, gains, rate_hz, duration, mode=mode)
    if kind == "ilc":
        s, _ = ilc_samples(copy.copy(model), us, maneuver, x0, gains, mode, ilc_iterations,
                           rate_hz, duration, start=s)
    return s
