"""Batch evaluation: many servo-commanded executions at once, in C MuJoCo or in MJX.

A batch is an `ExecutionCases`: per case the initial state (its sway), the 60 Hz command
samples, the servo gains and the simulated machine's payload mass and hinge damping
(what the robustness study varies). `execute` steps them all:

* ``sim="mujoco"``: C MuJoCo, `mujoco.rollout` over one model per case, threaded; the
  choice on the CPU (tests, CI, single runs, small batches).
* ``sim="mjx"``: MJX, `jax.vmap` over the cases (the model fields body_mass, dof_damping,
  actuator_gainprm/biasprm batched), `lax.scan` over the physics steps, one `jax.jit`; the
  choice on a GPU. It runs on the CPU too (slowly: about 100 times C MuJoCo's time).

Both compute the same controls (`servo_controls`): the samples held or linearly
interpolated (`jaxdp.simulator.command.command_at`) at every physics step, the gravity
feed-forward evaluated at the sample poses on the simulated model and interpolated the
same way (what a 60 Hz controller computes), then ctrl = q + (kv / kp) qd + tau / kp.
They agree to round-off (tested). The result holds the recorded states, the residual
sway max |th5|, |th6| over t >= tf (every physics step, not only the recorded ones) and
a per-case divergence flag (MuJoCo's silent reset, or a non-finite state).
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import batching, validation
from ..model import state
from .command import MODES, CommandedTrajectory, command_at
from .mjx_crane import MjxCrane
from .model import joint_addresses, payload_body
from .servo import gravity_load, rollout_states, servo_ctrl, set_servo_gains

__all__ = ["SIMULATORS", "ExecutionCases", "Execution", "case_model", "servo_controls", "execute"]

#: Simulators `execute` can run.
SIMULATORS = ("mujoco", "mjx")


class ExecutionCases(NamedTuple):
    """A batch of servo executions (leading axis B on every field).

    Attributes:
      x0: initial states (B, 12), eq. 23 (th5 from F_C1).
      q, qd: command samples at the common sample times (B, J, 4).
      kp, kv: servo gains (B, 4) (`jaxdp.simulator.servo.servo_gains`).
      payload_mass: the simulated grapple-and-logs mass m (B,) [kg] (Table I: 495).
      b5, b6: the simulated hinge damping (B,) [N m s/rad].
      tf: the maneuver's duration (B,) [s]; the residual sway is taken over t >= tf.
    """

    x0: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    kp: np.ndarray
    kv: np.ndarray
    payload_mass: np.ndarray
    b5: np.ndarray
    b6: np.ndarray
    tf: np.ndarray


class Execution(NamedTuple):
    """Results of `execute`.

    Attributes:
      t: recorded times (R,) [s], the first 0.
      x: recorded states (B, R, 12).
      residual_sway: max |th5|, |th6| over t >= tf (B, 2) [rad].
      diverged: (B,) bool.
    """

    t: np.ndarray
    x: np.ndarray
    residual_sway: np.ndarray
    diverged: np.ndarray


def _check_cases(cases: ExecutionCases, sample_t):
    c = ExecutionCases(*(np.asarray(v) for v in cases))
    b = c.x0.shape[0] if c.x0.ndim == 2 else -1
    j = np.asarray(sample_t).shape[0]
    want = dict(x0=(b, 12), q=(b, j, 4), qd=(b, j, 4), kp=(b, 4), kv=(b, 4),
                payload_mass=(b,), b5=(b,), b6=(b,), tf=(b,))
    for name, shape in want.items():
        v = getattr(c, name)
        if b < 1 or v.shape != shape:
            raise ValueError(f"cases.{name} must have shape {shape} (B cases, J samples), "
                             f"got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"cases.{name} must be finite")
    for name in ("kp", "payload_mass"):
        if not np.all(getattr(c, name) > 0):
            raise ValueError(f"cases.{name} must be > 0")
    for name in ("kv", "b5", "b6"):
        if not np.all(getattr(c, name) >= 0):
            raise ValueError(f"cases.{name} must be >= 0")
    return c


def case_model(model, payload_mass, b5, b6, kp, kv):
    """A copy of the servo model with one case's payload mass, hinge damping and gains."""
    m = copy.copy(model)
    body = payload_body(m)
    m.body_mass[body] = payload_mass
    adr = joint_addresses(m)
    m.dof_damping[adr["th5"][1]], m.dof_damping[adr["th6"][1]] = b5, b6
    return set_servo_gains(m, kp, kv)


def servo_controls(t, sample_t, q, qd, tau, kp, kv, mode: str):
    """Actuator controls at physics times t (T,) of one case from its samples (jnp, jit-able).

    q, qd, tau: samples (J, 4) of the command and of the gravity feed-forward (held in "hold"
    mode, else linear between its samples); kp, kv (4,).
    """
    kp, kv = jnp.asarray(kp), jnp.asarray(kv)
    cmd = command_at(t, CommandedTrajectory(sample_t, q, qd), mode)
    ff_mode = "hold" if mode == "hold" else "linear"
    ff = command_at(t, CommandedTrajectory(sample_t, tau, jnp.zeros_like(tau)), ff_mode).q
    return servo_ctrl(cmd.q, cmd.qd, ff, kp[None, :], kv[None, :])


def _residual(t, x, tf):
    late = t[None, :] >= tf[:, None] - 1e-9
    sway = np.abs(state.sway_angles(x))
    return np.where(late[:, :, None], sway, 0.0).max(axis=1)


def _execute_mujoco(model, c, sample_t, t, mode, record_every, nthread):
    models, ctrls = [], []
    ctrl_fn = jax.jit(servo_controls, static_argnames="mode")
    for i in range(c.x0.shape[0]):
        m = case_model(model, c.payload_mass[i], c.b5[i], c.b6[i], c.kp[i], c.kv[i])
        tau = gravity_load(m, c.q[i])
        ctrl = ctrl_fn(t[:-1], sample_t, c.q[i], c.qd[i], tau, c.kp[i], c.kv[i], mode=mode)
        models.append(m)
        ctrls.append(np.asarray(ctrl))
    ts, x, diverged = rollout_states(models, c.x0, np.stack(ctrls), nthread=nthread)
    residual = _residual(ts[0], x, c.tf)
    keep = slice(None, None, record_every)
    return Execution(ts[0][keep], x[:, keep], residual, diverged)


def mjx_executor(model, steps: int, mode: str = "linear", record_every: int = 1):
    """A jitted, vmapped MJX function (cases, sample_t) -> Execution fields, for repeated use.

    Args:
      model: from `servo_model` (its timestep is the physics step).
      steps: physics steps per case (static); mode: "hold" or "linear" (static).
      record_every: record every n-th state (static); steps must be a multiple of it.

    Returns:
      fn(cases: ExecutionCases of jnp arrays, sample_t (J,)) -> (x (B, R, 12),
      residual_sway (B, 2), diverged (B,)), R = steps / record_every + 1.
    """
    if steps % record_every:
        raise validation.SettingError(
            "steps", f"steps ({steps}) must be a multiple of record_every ({record_every})")
    crane = MjxCrane(model, jnp.asarray(0.0).dtype)  # float64 under x64, else float32
    dt = crane.timestep
    n_rec = steps // record_every

    def one(case: ExecutionCases, sample_t):
        kp, kv = case.kp, case.kv
        m = crane.with_case(case.payload_mass, case.b5, case.b6, kp, kv)
        to_x = crane.to_x
        tau = jax.vmap(lambda q: crane.gravity_load(m, q))(case.q)
        t = jnp.arange(steps, dtype=crane.dtype) * dt
        ctrl = servo_controls(t, sample_t, case.q, case.qd, tau, kp, kv, mode)
        qpos, qvel = crane.to_mj(case.x0)
        d = crane.data.replace(qpos=qpos, qvel=qvel)
        x0 = to_x(qpos, qvel)

        def step(carry, inp):
            d, peak = carry
            u, i = inp
            d = crane.step(m, d, u)
            x = to_x(d.qpos, d.qvel)
            late = (i + 1) * dt >= case.tf - 1e-9
            peak = jnp.where(late, jnp.maximum(peak, jnp.abs(state.sway_angles(x))), peak)
            return (d, peak), None

        def record(carry, chunk):
            carry, _ = jax.lax.scan(step, carry, chunk)
            return carry, to_x(carry[0].qpos, carry[0].qvel)

        index = jnp.arange(steps)
        chunks = (ctrl.reshape(n_rec, record_every, 4), index.reshape(n_rec, record_every))
        peak0 = jnp.where(case.tf <= 1e-9, jnp.abs(state.sway_angles(x0)), 0.0)
        (_, peak), xs = jax.lax.scan(record, (d, peak0), chunks)
        xs = jnp.concatenate([x0[None], xs])
        return xs, peak, ~jnp.all(jnp.isfinite(xs))

    fn = jax.jit(jax.vmap(one, in_axes=(0, None)))

    def run(cases, sample_t):
        with jax.numpy_rank_promotion("allow"):  # MJX's own code broadcasts implicitly
            return fn(cases, sample_t)

    return run


def execute(
    model,
    cases: ExecutionCases,
    sample_t,
    duration: float,
    mode: str = "linear",
    sim: str = "mujoco",
    record_every: int = 1,
    nthread: int | None = None,
    devices=None,
) -> Execution:
    """Run a batch of servo executions (see the module docstring).

    Args:
      model: from `servo_model` (the timestep is the physics step; the payload mass,
        hinge damping and gains come from the cases).
      cases: `ExecutionCases`; sample_t: the common sample times (J,) [s].
      duration: simulated time [s] (the steps are duration / timestep, rounded up, and,
        in MJX, up to a multiple of record_every).
      mode: "linear", "cubic" or "hold"; sim: "mujoco" or "mjx".
      record_every: keep every n-th state.
      nthread: C MuJoCo threads (default all cores).
      devices: MJX: the devices to spread the cases over along the batch axis (default all
        local devices, as `jaxdp.fleet.plan_batch`; the batch is padded to a multiple of
        their count and cut back).

    Returns:
      `Execution` (NumPy arrays).
    """
    from .feedforward import physics_times

    validation.choice("sim", sim, SIMULATORS)
    validation.choice("mode", mode, MODES)
    validation.integer("record_every", record_every, 1)
    c = _check_cases(cases, sample_t)
    sample_t = np.asarray(sample_t, float)
    t = physics_times(duration, model.opt.timestep)
    if sim == "mujoco":
        return _execute_mujoco(model, c, sample_t, t, mode, record_every, nthread)
    steps = -(-(len(t) - 1) // record_every) * record_every
    fn = mjx_executor(model, steps, mode, record_every)
    dtype = jnp.asarray(0.0).dtype  # float64 under x64, else float32
    st = jnp.asarray(sample_t, dtype)
    # One chunk of every case, padded to a multiple of the devices and spread over them.
    xs, peak, bad = batching.map_chunks(
        lambda chunk: fn(chunk, st), ExecutionCases(*(np.asarray(v, dtype) for v in c)),
        chunk_size=c.x0.shape[0], devices=devices, progress=False)
    t_rec = np.arange(steps // record_every + 1) * record_every * model.opt.timestep
    return Execution(t_rec, xs, peak, bad)
