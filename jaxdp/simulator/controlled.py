"""Controllers run against the MuJoCo crane through its servos and 60 Hz command path.

`jaxdp.control` closes the loop on the equations. Here the same controllers (a
`jaxdp.control.ControllerSpec`: open loop, TV-LQR feedback, replanning) drive the MuJoCo model
of `jaxdp.simulator.servo`: a batch of cases, one jitted controller tick vmapped over them, and
between the ticks C MuJoCo stepping each case's servo model (its payload mass, hinge damping
and servo gains) at the physics timestep (``sim="mujoco"``, the CPU); or, with ``sim="mjx"``
(a GPU), the same loop as one `lax.scan` over the ticks in MJX (`jaxdp.simulator.mjx_crane`),
vmapped over the cases and cut into chunks (it agrees with C MuJoCo to round-off, tested). At
tick i (t_i = i / rate):

1. the sensor samples the MuJoCo state at the tick (linear between the two physics steps
   around it): th5, th6 and their rates with Gaussian noise, the joints exactly; the
   controller gets the sample from `latency` ticks before;
2. the controller returns joint accelerations for the tick; integrated exactly (double
   integrators) from the command's own state they give the next 60 Hz command sample
   (q, qd)(t_{i+1}), which a machine controller would send (from tf on: its pose at rest);
3. the servos track the command interpolated from the current sample to the next (`mode`:
   "linear" by default, or "cubic" through both samples' positions and rates, or "hold", as
   `jaxdp.simulator.command` defines them), with gravity feed-forward at the sample poses
   interpolated linearly: tau = kp (q_cmd - q) + kv (qd_cmd - qd) + tau_ff.

With ``command="servo-aware"`` (the default) each sample is corrected online as
`jaxdp.simulator.feedforward` corrects a whole plan offline: the joint forces the intended
motion needs, by inverse dynamics on the controller's model of the machine (the plan's
payload, the controller not being told the load, or the controller's own estimate of it where
it reports one, as replanning with payload estimation does: its per-tick ``info["mass"]``)
with the grapple's sway predicted to the tick's end (the delayed sample carried through
the controller's model under the inputs sent since: `predicted_state`), less the gravity
feed-forward, give D(t) at the tick's ends, and the first-order filter
kv r' + kp r = D (D linear over the tick, integrated exactly per physics step) the offset r
added to the command: q_cmd = q* + r. ``command="plain"`` sends the intended motion as it is.

What the servos do not track (their lag at 2-8 Hz bandwidth, the payload they were not told)
is what the controller has to see in the sway. The residual sway is max |th5|, |th6| over
every physics step from tf on; a case whose MuJoCo time stops advancing (a silent reset) or
whose state is not finite is flagged `diverged`.
"""

from __future__ import annotations

import math
import os
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import batching, validation
from ..control.kinds import ControllerSpec
from ..control.loop import Sensor, grid_of, loop_grid
from ..integrate import rk4_step
from ..metrics import HOLD_TIME
from ..model import state
from ..model.maneuvers import Maneuver, initial_state
from ..model.params import CraneParams
from .command import MODES, between_samples
from .execute import SIMULATORS, case_model
from .feedforward import JointForces
from .mjx_crane import MjxCrane
from .model import import_mujoco, payload_body, qpos_qvel_to_state
from .servo import gravity_load, physics_states, servo_ctrl

__all__ = ["COMMANDS", "ControlCases", "ControlledExecution", "execute_controller"]

#: How a controller's intended joint motion becomes servo commands (the module docstring).
COMMANDS = ("servo-aware", "plain")

# (q, qd, th5, th5', th6, th6') -> the state's order (eq. 23)
_ORDER = np.argsort(np.concatenate([state.JOINTS, state.JOINT_RATES, state.SWAY]))


class ControlCases(NamedTuple):
    """A batch of controlled executions (leading axis B on every array field).

    Attributes:
      maneuver: the maneuvers (a `Maneuver` of (B, ...) leaves; tf may differ).
      plan_us: the plans the controllers execute, (B, N, 4).
      plan_params: the crane the plans assume (one `CraneParams` for all).
      payload_mass: the simulated payload m (B,) [kg], unknown to the plans.
      b5, b6: the simulated hinge damping (B,).
      kp, kv: servo gains (B, 4) (`jaxdp.simulator.servo.servo_gains`).
      key: sensor-noise keys (B,).
    """

    maneuver: Maneuver
    plan_us: Any
    plan_params: CraneParams
    payload_mass: Any
    b5: Any
    b6: Any
    kp: Any
    kv: Any
    key: Any


class ControlledExecution(NamedTuple):
    """Results of `execute_controller` (NumPy arrays).

    Attributes:
      t: the recorded physics times (R,) [s].
      x: the recorded states (B, R, 12).
      command: the 60 Hz command samples (B, ticks + 1, 8) as (q, qd).
      residual_sway: max |th5|, |th6| over t >= tf, every physics step (B, 2) [rad].
      diverged: (B,) bool.
      info: the controllers' per-tick reports (leaves (B, ticks, ...)).
    """

    t: np.ndarray
    x: np.ndarray
    command: np.ndarray
    residual_sway: np.ndarray
    diverged: np.ndarray
    info: Any


def execute_controller(
    model,
    spec: ControllerSpec,
    cases: ControlCases,
    sensor: Sensor = Sensor(),
    hold_time: float = HOLD_TIME,
    record_every: int = 10,
    command: str = "servo-aware",
    progress=None,
    sim: str = "mujoco",
    chunk_size: int = 1024,
    devices=None,
    mode: str = "linear",
) -> ControlledExecution:
    """Run `spec`'s controller on every case in C MuJoCo or MJX (see the module docstring).

    Args:
      model: from `jaxdp.simulator.servo.servo_model` (its timestep is the physics step; the
        payload, damping and gains come from the cases).
      spec: the controller (`jaxdp.control.controller_spec`).
      cases: `ControlCases`.
      sensor: sampling, noise, latency.
      hold_time: simulated time after the longest tf [s].
      record_every: keep every n-th physics step's state.
      command: "servo-aware" (default) or "plain" (the module docstring).
      progress: C MuJoCo: None, or a callable (ticks done, ticks) called every second of
        simulated time. MJX: a progress bar over the chunks when true.
      sim: "mujoco" (C MuJoCo, the CPU) or "mjx" (one jitted loop, the GPU).
      chunk_size: MJX: cases a chunk (one compiled call each; the batch is cut into chunks,
        each spread over `devices`).
      devices: MJX: the devices (default all local devices, `jaxdp.batching.map_chunks`).
      mode: how the servo command runs between two 60 Hz samples: "linear" (default),
        "cubic" or "hold" (`jaxdp.simulator.command`). Over the closed-loop fleet in MuJoCo
        "cubic" removes the linear command's acceleration spike at every sample
        (experiments/observer_study.py measures both).

    Returns:
      `ControlledExecution`. MJX records the state at every tick's end (`record_every` is C
      MuJoCo's).
    """
    validation.choice("command", command, COMMANDS)
    validation.choice("sim", sim, SIMULATORS)
    validation.choice("mode", mode, MODES)
    validation.integer("record_every", record_every, 1)
    sensor = Sensor(*sensor).validate()
    if sim == "mjx":
        return _execute_mjx(model, spec, cases, sensor, hold_time, command, bool(progress),
                            chunk_size, devices, mode)
    mujoco = import_mujoco()
    from mujoco import rollout

    dtype = jnp.asarray(cases.plan_us).dtype
    B = int(np.shape(cases.payload_mass)[0])
    tf = np.asarray(cases.maneuver.tf, float).reshape(B)
    substeps, ticks = loop_grid(float(tf.max()), sensor, hold_time=hold_time)
    tick_s = 1.0 / sensor.rate_hz
    ts = float(model.opt.timestep)
    L = sensor.latency

    def grid_of_case(m):
        return grid_of(m, sensor, substeps, dtype)

    def prepare(m, us):
        return spec.prepare(m, us, cases.plan_params)

    data = jax.jit(jax.vmap(prepare))(cases.maneuver, jnp.asarray(cases.plan_us))
    x0 = np.asarray(jax.vmap(initial_state)(cases.maneuver), float)
    init = jax.jit(jax.vmap(lambda d, m, x: spec.make(d, grid_of_case(m)).init(x)))
    tick = jax.jit(jax.vmap(lambda d, m, c, s, i: spec.make(d, grid_of_case(m)).tick(c, s, i),
                            in_axes=(0, 0, 0, 0, None)))
    ctrl = init(data, cases.maneuver, jnp.asarray(x0, dtype))

    sigma = np.asarray(sensor.sigma(), float)
    noise = np.asarray(jax.vmap(lambda k: jax.random.normal(k, (ticks, 12)))(cases.key)) * sigma

    models = [case_model(model, cases.payload_mass[b], cases.b5[b], cases.b6[b],
                         np.asarray(cases.kp[b]), np.asarray(cases.kv[b])) for b in range(B)]
    scratch = mujoco.MjData(models[0])
    full = physics_states(models, x0)
    nq, nv = models[0].nq, models[0].nv
    datas = [mujoco.MjData(models[0]) for _ in range(min(B, os.cpu_count() or 1))]

    kp, kv = np.asarray(cases.kp, float), np.asarray(cases.kv, float)
    q_c = x0[:, state.JOINTS].copy()
    qd_c = x0[:, state.JOINT_RATES].copy()
    tau = np.stack([gravity_load(mb, q, scratch)[0] for mb, q in zip(models, q_c)])
    commands = [np.concatenate([q_c, qd_c], axis=1)]
    aware = command == "servo-aware"
    r = np.zeros((B, 4))
    if aware:
        # The controller's model: the plan's payload and damping (the servo gains do not enter
        # inverse dynamics or the gravity load), one per case, its payload the controller's
        # estimate where it reports one.
        own = [case_model(model, float(cases.plan_params.m), float(cases.plan_params.b5),
                          float(cases.plan_params.b6), kp[0], kv[0]) for _ in range(B)]
        needs = [JointForces(m_b) for m_b in own]
        body = payload_body(model)
        demand = np.stack([needs[b](x, np.zeros(4))
                           - gravity_load(own[b], x[state.JOINTS], scratch)[0]
                           for b, x in enumerate(x0)])
    x_now = x_phys = x0.copy()
    samples = [x_now + noise[:, 0]] * (L + 1)
    dt = tick_s / substeps
    sent = np.zeros((B, (L + 1) * substeps, 4))  # the inputs of the last L + 1 ticks
    predict = jax.jit(jax.vmap(
        lambda s, a, n, mass: predicted_state(s, a, n, dt, cases.plan_params._replace(m=mass)),
        in_axes=(0, 0, None, 0)))
    step_count = 0
    recorded, rec_t, infos = [x_now[:, None]], [np.zeros(1)], []
    peak = np.zeros((B, 2))
    diverged = np.zeros(B, bool)
    for i in range(ticks):
        samples = samples[1:] + [x_now + noise[:, i]]
        ctrl, u, info = tick(data, cases.maneuver, ctrl, jnp.asarray(samples[0], dtype), i)
        infos.append(info)
        u = np.asarray(u, float)  # (B, substeps, 4)
        sent = np.concatenate([sent[:, substeps:], u], axis=1)
        # the command's own state through the tick: exact on the double integrators
        q_next, qd_next = q_c.copy(), qd_c.copy()
        for k in range(substeps):
            q_next += dt * qd_next + 0.5 * dt**2 * u[:, k]
            qd_next += dt * u[:, k]
        qd_next[(i + 1) * tick_s >= tf - 1e-9] = 0.0  # from tf on the command holds its pose
        tau_next = np.stack([gravity_load(mb, q, scratch)[0] for mb, q in zip(models, q_next)])
        offset = offset_next = r
        if aware:  # D at the tick's end, with the predicted sway; r through the filter
            mass = np.full(B, float(cases.plan_params.m))
            if "mass" in info:  # the controller's payload estimate
                mass = np.asarray(info["mass"], float)
                for b, m_b in enumerate(mass):
                    own[b].body_mass[body] = m_b
            sway = np.asarray(predict(jnp.asarray(samples[0], dtype), jnp.asarray(sent, dtype),
                                      (min(i, L) + 1) * substeps, jnp.asarray(mass, dtype)))
            demand_next = np.stack([
                needs[b](np.concatenate([q_next[b], qd_next[b], sway[b, 8:]])[_ORDER], u[b, -1])
                - gravity_load(own[b], q_next[b], scratch)[0] for b in range(B)])
            r_next = r.copy()
            n_phys = max(1, round(tick_s / ts))
            decay = np.exp(-kp / kv * tick_s / n_phys)
            for k in range(n_phys):
                d_k = demand + (k + 0.5) / n_phys * (demand_next - demand)
                r_next = r_next * decay + d_k / kp * (1.0 - decay)
            offset_next = r_next
        # the physics steps of this tick, each applying the command at its start time
        t0, t1 = i * tick_s, (i + 1) * tick_s
        steps = math.ceil(t1 / ts - 1e-9) - step_count
        t = (step_count + np.arange(steps)) * ts
        a = ((t - t0) / tick_s)[None, :, None]
        start, end = q_c + offset, q_next + offset_next
        drift = (offset_next - offset) / tick_s  # the offset, linear over the tick
        q_cmd, qd_cmd = between_samples(start[:, None], (qd_c + drift)[:, None], end[:, None],
                                        (qd_next + drift)[:, None], a, tick_s, mode)
        ff = tau[:, None] + a * (tau_next - tau)[:, None]
        ctrls = servo_ctrl(q_cmd, qd_cmd, ff, kp[:, None], kv[:, None])
        out, _ = rollout.rollout(models, datas, full, ctrls)
        full = out[:, -1]
        step_count += steps
        x_steps = qpos_qvel_to_state(models[0], out[:, :, 1:1 + nq], out[:, :, 1 + nq:1 + nq + nv])
        t_steps = t + ts
        late = (t_steps[None, :] >= tf[:, None] - 1e-9)[:, :, None]
        peak = np.maximum(peak, np.where(late, np.abs(state.sway_angles(x_steps)), 0.0).max(1))
        diverged |= np.any(np.abs(out[:, :, 0] - t_steps[None]) > 0.5 * ts, axis=1)
        diverged |= ~np.all(np.isfinite(x_steps), axis=(1, 2))
        keep = (np.round(t_steps / ts).astype(int) % record_every) == 0
        if keep.any():
            recorded.append(x_steps[:, keep])
            rec_t.append(t_steps[keep])
        # the sensor samples at the tick, between the last two physics steps
        before = x_steps[:, -2] if steps >= 2 else x_phys
        x_now = _at_tick(before, x_steps[:, -1], t1, t_steps[-1], ts)
        x_phys = x_steps[:, -1]
        q_c, qd_c, tau = q_next, qd_next, tau_next
        if aware:
            r, demand = offset_next, demand_next
        commands.append(np.concatenate([q_c + offset_next, qd_c], axis=1))
        if progress is not None and (i + 1) % int(sensor.rate_hz) == 0:
            progress(i + 1, ticks)
    info = jax.tree.map(lambda *leaves: np.stack([np.asarray(v) for v in leaves], axis=1),
                        *infos)
    return ControlledExecution(np.concatenate(rec_t), np.concatenate(recorded, axis=1),
                               np.stack(commands, axis=1), peak, diverged, info)


def predicted_state(sample, applied, valid, dt, params: CraneParams):
    """The delayed sample carried to the tick's end through the controller's model: the RK4
    fine steps of `applied` ((L + 1) substeps, 4), the inputs sent since the sample was taken;
    only the last `valid` of them (those after t = 0: before the first ticks the sample is
    the initial state) are taken, the others are steps of zero length."""
    n = applied.shape[0]
    steps = jnp.where(jnp.arange(n) >= n - valid, dt, 0.0)
    return jax.lax.scan(lambda z, u_h: (rk4_step(z, u_h[0], u_h[1], params), None), sample,
                        (applied, steps))[0]


def _at_tick(before, after, t_tick, t_after, ts):
    """The state at the tick time t_tick, linear between the physics steps' states `before`
    (at t_after - ts) and `after` (at t_after >= t_tick): what a sensor sampling at the tick
    reads (a step's end falls up to a physics step after the tick unless the step divides it;
    the encoder-driven observer and the payload estimator take the samples to be a tick
    apart)."""
    w = 1.0 - (t_after - t_tick) / ts
    return before + w * (after - before)


def _key_data(keys):
    """The raw data of typed or raw PRNG keys (what crosses to the devices as an array)."""
    keys = jnp.asarray(keys)
    return jax.random.key_data(keys) if jnp.issubdtype(keys.dtype, jax.dtypes.prng_key) else keys


def _tick_steps(ticks: int, tick_s: float, ts: float) -> np.ndarray:
    """The physics steps that start in each tick: tick i runs steps [b[i], b[i + 1]) (the C
    loop's rule: a step belongs to the tick its start time falls in)."""
    return np.array([math.ceil(i * tick_s / ts - 1e-9) for i in range(ticks + 1)])


def _execute_mjx(model, spec, cases, sensor, hold_time, command, progress, chunk_size,
                 devices, mode) -> ControlledExecution:
    """`execute_controller` in MJX: the same loop as the C one, every case's whole run (the
    controller's ticks, the command, the physics steps of each tick) one `lax.scan`, vmapped."""
    dtype = jnp.asarray(cases.plan_us).dtype
    crane = MjxCrane(model, dtype)
    B = int(np.shape(cases.payload_mass)[0])
    tf_max = float(np.max(np.asarray(cases.maneuver.tf, float)))
    substeps, ticks = loop_grid(tf_max, sensor, hold_time=hold_time)
    tick_s, ts, L = 1.0 / sensor.rate_hz, crane.timestep, sensor.latency
    bounds = _tick_steps(ticks, tick_s, ts)
    per_tick = int(np.max(np.diff(bounds)))
    n_phys = max(1, round(tick_s / ts))
    sigma = jnp.asarray(sensor.sigma(), dtype)
    aware = command == "servo-aware"
    plan_params = cases.plan_params
    own_fields = tuple(jnp.asarray(float(v), dtype) for v in
                       (plan_params.m, plan_params.b5, plan_params.b6))

    def one(case):
        m_case, us, mass, b5, b6, kp, kv, key = case
        tf = jnp.asarray(m_case.tf, dtype)
        m = crane.with_case(mass, b5, b6, kp, kv)
        # the controller's model: the plan's damping, the plan's payload or the estimate
        own_mass = own_fields[0]
        controller = spec.make(spec.prepare(m_case, us, plan_params),
                               grid_of(m_case, sensor, substeps, dtype))
        x0 = initial_state(m_case).astype(dtype)
        noise = jax.random.normal(jax.random.wrap_key_data(key), (ticks, 12)).astype(dtype)
        noise = noise * sigma
        qpos, qvel = crane.to_mj(x0)
        d0 = crane.data.replace(qpos=qpos, qvel=qvel)
        q0, qd0 = state.joints(x0), state.joint_rates(x0)
        zero4 = jnp.zeros(4, dtype)
        own_damping = jnp.stack(own_fields[1:])
        decay = jnp.exp(-kp / kv * tick_s / n_phys)
        dt = tick_s / substeps

        def tick(carry, inp):
            # Tick -1 is a prelude that only computes the first sample's loads (so that the
            # dynamics are traced once): the controller, the sensor and the physics wait.
            (d, x_now, ctrl, buf, sent, q_c, qd_c, tau, r, demand, peak, bad) = carry
            i, noise_i, first, last = inp
            prelude = i < 0
            buf = jnp.where(prelude, buf, jnp.concatenate([buf[1:], (x_now + noise_i)[None]]))
            sample = buf[0]  # what the controller has: the sample from L ticks before
            ctrl_next, u, info = controller.tick(ctrl, sample, jnp.maximum(i, 0))
            ctrl = jax.tree_util.tree_map(lambda a, b: jnp.where(prelude, a, b), ctrl, ctrl_next)
            u = jnp.where(prelude, 0.0, u)

            def integrate(c, u_k):  # the command's own state: exact on double integrators
                q, qd = c
                return (q + dt * qd + 0.5 * dt**2 * u_k, qd + dt * u_k), None

            (q_next, qd_next), _ = jax.lax.scan(integrate, (q_c, qd_c), u)
            q_next = jnp.where(prelude, q_c, q_next)
            qd_next = jnp.where(prelude | ((i + 1) * tick_s >= tf - 1e-9), 0.0, qd_next)
            qd_next = jnp.where(prelude, qd_c, qd_next)
            # the gravity feed-forward at the next sample; for the servo-aware command, D at
            # the tick's end with the sway predicted there (then r through the filter)
            estimate = info["mass"].astype(dtype) if "mass" in info else own_mass
            estimate = jnp.where(prelude, own_mass, estimate)
            sent = jnp.concatenate([sent[substeps:], u], axis=0)
            if aware:  # only the servo-aware command's joint forces read the sway
                valid = (jnp.minimum(jnp.maximum(i, 0), L) + 1) * substeps
                sway = state.sway(predicted_state(sample, sent, valid, dt,
                                                  plan_params._replace(m=estimate)))
            else:
                sway = state.sway(sample)
            x_int = jnp.where(prelude, x0, state.make_state(q_next, qd_next, sway))
            tau_next, forces, own_gravity = crane.command_loads(m, mass, estimate, own_damping,
                                                                q_next, x_int, u[-1])
            if aware:
                demand_next = forces - own_gravity
                k = jnp.arange(n_phys, dtype=dtype)
                d_k = demand[None] + ((k + 0.5) / n_phys)[:, None] * (demand_next - demand)[None]
                weights = decay[None] ** (n_phys - 1 - k)[:, None]
                r_next = r * decay**n_phys + jnp.sum(weights * d_k, axis=0) / kp * (1.0 - decay)
                r_next = jnp.where(prelude, 0.0, r_next)
            else:
                demand_next, r_next = demand, r
            t0 = i * tick_s
            start, end = q_c + r, q_next + r_next
            drift = (r_next - r) / tick_s  # the offset, linear over the tick

            def physics(c, k):
                d, before, peak, bad = c
                step = first + k
                a = (step * ts - t0) / tick_s
                q_cmd, qd_cmd = between_samples(start, qd_c + drift, end, qd_next + drift, a,
                                                tick_s, mode)
                ff = tau + a * (tau_next - tau)
                u_servo = servo_ctrl(q_cmd, qd_cmd, ff, kp, kv)
                d1 = crane.step(m, d, u_servo)
                valid = step < last
                before = jnp.where(valid, crane.to_x(d.qpos, d.qvel), before)
                d = jax.tree_util.tree_map(lambda new, old: jnp.where(valid, new, old), d1, d)
                x = crane.to_x(d.qpos, d.qvel)
                late = valid & ((step + 1) * ts >= tf - 1e-9)
                peak = jnp.where(late, jnp.maximum(peak, jnp.abs(state.sway_angles(x))), peak)
                return (d, before, peak, bad | (valid & ~jnp.all(jnp.isfinite(x)))), None

            (d, before, peak, bad), _ = jax.lax.scan(physics, (d, x_now, peak, bad),
                                                     jnp.arange(per_tick, dtype=jnp.int32))
            x_end = crane.to_x(d.qpos, d.qvel)
            # the sensor samples at the tick, between the last two physics steps
            x_tick = jnp.where(prelude, x_end, _at_tick(before, x_end, (i + 1) * tick_s,
                                                         last * ts, ts))
            carry = (d, x_tick, ctrl, buf, sent, q_next, qd_next, tau_next, r_next, demand_next,
                     peak, bad)
            return carry, (x_end, jnp.concatenate([q_next + r_next, qd_next]), info)

        carry0 = (d0, x0, controller.init(x0), jnp.broadcast_to(x0 + noise[0], (L + 1, 12)),
                  jnp.zeros(((L + 1) * substeps, 4), dtype), q0, qd0, zero4, zero4, zero4,
                  jnp.zeros(2, dtype), jnp.array(False))
        inputs = (jnp.arange(-1, ticks, dtype=jnp.int32),
                  jnp.concatenate([noise[:1], noise]),
                  jnp.asarray(np.concatenate([[0], bounds[:-1]]), jnp.int32),
                  jnp.asarray(np.concatenate([[0], bounds[1:]]), jnp.int32))
        carry, (xs, cmds, info) = jax.lax.scan(tick, carry0, inputs)
        xs, cmds, info = jax.tree_util.tree_map(lambda a: a[1:], (xs, cmds, info))
        peak, bad = carry[10], carry[11]
        xs = jnp.concatenate([x0[None], xs])
        cmds = jnp.concatenate([jnp.concatenate([q0, qd0])[None], cmds])
        return xs, cmds, peak, bad | ~jnp.all(jnp.isfinite(xs)), info

    fn = jax.jit(jax.vmap(one))

    def run(chunk):
        with jax.numpy_rank_promotion("allow"):  # MJX's own code broadcasts implicitly
            return fn(chunk)

    batch = (cases.maneuver, jnp.asarray(cases.plan_us),
             *(jnp.asarray(np.asarray(v, float), dtype) for v in
               (cases.payload_mass, cases.b5, cases.b6, cases.kp, cases.kv)),
             _key_data(cases.key))
    xs, cmds, peak, bad, info = batching.map_chunks(
        run, batch, chunk_size=min(int(chunk_size), B), devices=devices, progress=progress,
        desc="controlled MJX")
    t = np.concatenate([[0.0], bounds[1:] * ts])
    return ControlledExecution(t, xs, cmds, peak, bad, info)
