"""Fixed-step integration of the nonlinear crane model (eqs. 10-11): the equations' rollouts.

The input is held constant over each planning step (zero-order hold), which is
what a plan u_0 .. u_{N-1} means. Each step is integrated by `substeps` classic
RK4 steps; RK4 integrates the actuated joints (double integrators under a
constant input) exactly and the sway to fourth order.

After tf the crane is held at the pose it reached: joint rates are set to
zero, the joint accelerations are zero, and only the grapple moves
(`simulate_hold`), so residual sway can be measured (`jaxdp.metrics`).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Real

from .model import state
from .model.dynamics import dynamics, sway_forcing, sway_rhs
from .model.params import CraneParams

__all__ = ["rk4_step", "euler_step", "simulate", "simulate_hold", "joint_stages", "joint_starts",
           "hermite_joint_stages", "sway_rk4_step"]


def _repeat(single_step, x, substeps: int):
    """Apply `single_step(x) -> x` `substeps` times (a `lax.scan` unless once)."""
    if substeps == 1:
        return single_step(x)
    return jax.lax.scan(lambda x, _: (single_step(x), None), x, None, length=substeps)[0]


def rk4_step(
    x: Float[ArrayLike, " 12"], u: Float[ArrayLike, " 4"], h: Float[ArrayLike, ""],
    params: CraneParams, substeps: int = 1,
) -> Float[Array, " 12"]:
    """One zero-order-hold step of length h, by `substeps` RK4 steps of h / substeps."""
    dt = h / substeps

    def single_step(x):
        k1 = dynamics(x, u, params)
        k2 = dynamics(x + 0.5 * dt * k1, u, params)
        k3 = dynamics(x + 0.5 * dt * k2, u, params)
        k4 = dynamics(x + dt * k3, u, params)
        return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    return _repeat(single_step, x, substeps)


def euler_step(
    x: Float[ArrayLike, " 12"], u: Float[ArrayLike, " 4"], h: Float[ArrayLike, ""],
    params: CraneParams, substeps: int = 1,
) -> Float[Array, " 12"]:
    """One zero-order-hold step by `substeps` explicit-Euler steps (eq. 31), for comparison."""
    dt = h / substeps
    return _repeat(lambda x: x + dt * dynamics(x, u, params), x, substeps)


def joint_stages(
    q: Float[ArrayLike, " 4"], qd: Float[ArrayLike, " 4"], u: Float[ArrayLike, " 4"],
    dt: Float[ArrayLike, ""],
) -> tuple[Float[Array, "4 4"], Float[Array, "4 4"]]:
    """Joints and rates at the four RK4 stages of one step, shape (4, 4) each.

    The actuated joints are double integrators under a held input, so these depend on the
    joints alone (not on the sway), and RK4 integrates them exactly.
    """
    qd_mid = qd + 0.5 * dt * u
    qs = jnp.stack([q, q + 0.5 * dt * qd, q + 0.5 * dt * qd_mid, q + dt * qd_mid])
    qds = jnp.stack([qd, qd_mid, qd_mid, qd + dt * u])
    return qs, qds


def hermite_joint_stages(
    q0: Float[ArrayLike, " 4"], qd0: Float[ArrayLike, " 4"], q1: Float[ArrayLike, " 4"],
    qd1: Float[ArrayLike, " 4"], interval: Float[ArrayLike, ""], substeps: int,
) -> tuple[Float[Array, "S 4 4"], Float[Array, "S 4 4"], Float[Array, "S 4 4"]]:
    """Joints, rates and accelerations at the RK4 stages of `substeps` equal steps across an
    interval between two measured joint states (q0, qd0) and (q1, qd1): the cubic that meets
    both ends' positions and rates (cubic Hermite), so the acceleration changes linearly
    over the interval, shape (S, 4, 4) each (step, stage, joint).

    Between two encoder samples this is what the joints most plausibly did; the constant
    acceleration that only meets both rates (`joint_stages` across the whole interval) misses
    the positions, which in MuJoCo under 4 Hz servos at 60 Hz left the sway of maneuver B
    0.066 deg off within 3.5 s, against 0.016 deg with the cubic.
    """
    e1 = q1 - q0 - qd0 * interval
    e2 = qd1 - qd0
    a0 = 6.0 * e1 / interval**2 - 2.0 * e2 / interval
    jerk = 6.0 * e2 / interval**2 - 12.0 * e1 / interval**3
    dt = interval / substeps
    tau = (jnp.arange(substeps)[:, None] + jnp.array([0.0, 0.5, 0.5, 1.0])[None]) * dt
    tau = tau[..., None]  # (S, 4, 1)
    q0, qd0, a0, jerk = (jnp.asarray(v)[None, None] for v in (q0, qd0, a0, jerk))
    q = q0 + qd0 * tau + a0 * tau**2 / 2 + jerk * tau**3 / 6
    qd = qd0 + a0 * tau + jerk * tau**2 / 2
    return q, qd, a0 + jerk * tau


def sway_rk4_step(
    sway: Float[ArrayLike, " 4"], forcing: Float[ArrayLike, "4 8"], dt: Float[ArrayLike, ""],
    params: CraneParams,
) -> Float[Array, " 4"]:
    """One RK4 step of the sway (th5, th5', th6, th6') under the crane's forcing at the
    step's four RK4 stages (`forcing`, shape (4, 8), see `jaxdp.model.dynamics.sway_forcing`)."""

    def rhs(s, f):
        th5dd, th6dd = sway_rhs(s, f, params)
        return jnp.stack([s[1], th5dd, s[3], th6dd])

    k1 = rhs(sway, forcing[0])
    k2 = rhs(sway + 0.5 * dt * k1, forcing[1])
    k3 = rhs(sway + 0.5 * dt * k2, forcing[2])
    k4 = rhs(sway + dt * k3, forcing[3])
    return sway + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def joint_starts(
    q0: Float[ArrayLike, " 4"], qd0: Float[ArrayLike, " 4"], us: Float[ArrayLike, "N 4"],
    h: Float[ArrayLike, ""],
) -> tuple[Float[Array, "N 4"], Float[Array, "N 4"], Float[Array, "N 4"], Float[Array, "N 4"]]:
    """Joints and rates at the start and end of every step under held inputs, each (N, 4):
    (q_start, qd_start, q_next, qd_next), exact for the double integrators."""
    qd_next = qd0[None] + h * jnp.cumsum(us, axis=0)
    qd_start = jnp.concatenate([qd0[None], qd_next[:-1]], axis=0)
    q_next = q0[None] + jnp.cumsum(h * qd_start + 0.5 * h * h * us, axis=0)
    q_start = jnp.concatenate([q0[None], q_next[:-1]], axis=0)
    return q_start, qd_start, q_next, qd_next


def _simulate_split(x0, us, h, params: CraneParams, substeps: int, unroll: int):
    """RK4 rollout under held inputs, the joints and the sway integrated apart.

    The same arithmetic as `rk4_step` on the full state (up to rounding): the joints are
    advanced in closed form, and at each step the crane's forcing of eqs. 10-11 is computed
    for all substeps and RK4 stages at once (it does not depend on the sway), leaving only
    the 4-state sway on the sequential path.
    """
    dt = h / substeps
    q0, qd0 = state.joints(x0), state.joint_rates(x0)
    q_start, qd_start, q_next, qd_next = joint_starts(q0, qd0, us, h)
    offsets = dt * jnp.arange(substeps, dtype=us.dtype)
    forcing_at = jax.vmap(jax.vmap(sway_forcing, in_axes=(0, 0, None, None)),
                          in_axes=(0, 0, None, None))

    def body(sway, stage):
        q, qd, u = stage
        # Substep starts within the step, then their RK4 stages: (substeps, 4 stages, 4).
        qd_sub = qd[None] + offsets[:, None] * u[None]
        q_sub = q[None] + offsets[:, None] * qd[None] + 0.5 * offsets[:, None] ** 2 * u[None]
        qs, qds = jax.vmap(joint_stages, in_axes=(0, 0, None, None))(q_sub, qd_sub, u, dt)
        forcing = forcing_at(qs, qds, u, params)  # (substeps, 4, 8)
        if substeps == 1:
            sway = sway_rk4_step(sway, forcing[0], dt, params)
        else:
            sub = lambda s, f: (sway_rk4_step(s, f, dt, params), None)
            sway = jax.lax.scan(sub, sway, forcing, unroll=min(unroll, substeps))[0]
        return sway, sway

    sway0 = state.sway(x0)
    _, sways = jax.lax.scan(body, sway0, (q_start, qd_start, us), unroll=unroll)
    sways = jnp.concatenate([sway0[None], sways], axis=0)
    q_all = jnp.concatenate([q0[None], q_next], axis=0)
    qd_all = jnp.concatenate([qd0[None], qd_next], axis=0)
    return state.make_state(q_all, qd_all, sways)


def simulate(
    x0: Float[ArrayLike, " 12"],
    us: Float[ArrayLike, "N 4"],
    h: Float[ArrayLike, ""],
    params: CraneParams,
    substeps: int = 1,
    step: Callable | None = None,
    unroll: int = 1,
) -> Float[Array, "N+1 12"]:
    """Roll the nonlinear model out under a held input sequence.

    Args:
      x0: initial state, shape (12,).
      us: inputs, shape (N, 4), u_k held over [k h, (k + 1) h).
      h: step [s], scalar, may be traced.
      params: crane parameters.
      substeps: integrator steps per input step (static).
      step: None (default): RK4, the joints and the sway integrated apart (the same
        numbers as a `lax.scan` of `rk4_step`, up to rounding, with only the sway on the
        sequential path); or a step function such as `rk4_step` or `euler_step`.
      unroll: `lax.scan` unrolling (static); fewer loop trips, larger program.

    Returns:
      States x_0 .. x_N, shape (N + 1, 12).

    Examples:
      >>> import jax.numpy as jnp, jaxdp
      >>> x0 = jnp.zeros(12).at[8].set(0.1)  # the grapple displaced by 0.1 rad in th5, at rest
      >>> xs = jaxdp.simulate(x0, jnp.zeros((50, 4)), 0.02, jaxdp.CraneParams())  # 1 s, no input
      >>> xs.shape, round(float(xs[-1, 8]), 4)  # half a swing later, damped by b5
      ((51, 12), -0.0827)
    """
    if step is None:
        return _simulate_split(x0, us, h, params, substeps, unroll)

    def body(x, u):
        x_next = step(x, u, h, params, substeps)
        return x_next, x_next

    _, xs = jax.lax.scan(body, x0, us, unroll=unroll)
    return jnp.concatenate([x0[None], xs], axis=0)


def simulate_hold(
    x_end: Float[ArrayLike, " 12"],
    duration: Real[ArrayLike, ""],
    params: CraneParams,
    steps: int = 600,
    substeps: int = 1,
    unroll: int = 1,
) -> Float[Array, "{steps} 12"]:
    """Free sway with the crane held still at the pose of x_end, for `duration` seconds.

    Args:
      x_end: state at tf, shape (12,); its joint rates are zeroed.
      duration: hold time [s] (the paper's residual window is 6 s).
      params: crane parameters.
      steps: number of output samples after tf (static).
      substeps: RK4 steps per sample.
      unroll: `lax.scan` unrolling (static).

    Returns:
      States at tf + duration * (1 .. steps) / steps, shape (steps, 12).
    """
    us = jnp.zeros((steps, 4), x_end.dtype)
    x_stopped = state.stop_joints(x_end)
    return simulate(x_stopped, us, duration / steps, params, substeps, unroll=unroll)[1:]
