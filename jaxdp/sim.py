"""Fixed-step integration of the nonlinear crane model (eqs. 10-11).

The input is held constant over each planning step (zero-order hold), which is
what a plan u_0 .. u_{N-1} means. Each step is integrated by `substeps` classic
RK4 steps; RK4 integrates the actuated joints (double integrators under a
constant input) exactly and the sway to fourth order.

After tf the crane is held at the pose it reached: joint rates are set to
zero, the joint accelerations are zero, and only the grapple moves
(`simulate_hold`), so residual sway can be measured.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .crane.dynamics import dynamics
from .crane.params import CraneParams

__all__ = ["rk4_step", "euler_step", "simulate", "simulate_hold", "hold_state"]

_JOINT_RATES = np.array([1, 3, 5, 7])


def _repeat(single_step, x, substeps: int):
    """Apply `single_step(x) -> x` `substeps` times (a `lax.scan` unless once)."""
    if substeps == 1:
        return single_step(x)
    return jax.lax.scan(lambda x, _: (single_step(x), None), x, None, length=substeps)[0]


def rk4_step(x, u, h, params: CraneParams, substeps: int = 1):
    """One zero-order-hold step of length h, by `substeps` RK4 steps of h / substeps."""
    dt = h / substeps

    def single_step(x):
        k1 = dynamics(x, u, params)
        k2 = dynamics(x + 0.5 * dt * k1, u, params)
        k3 = dynamics(x + 0.5 * dt * k2, u, params)
        k4 = dynamics(x + dt * k3, u, params)
        return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    return _repeat(single_step, x, substeps)


def euler_step(x, u, h, params: CraneParams, substeps: int = 1):
    """One zero-order-hold step by `substeps` explicit-Euler steps (eq. 31), for comparison."""
    dt = h / substeps
    return _repeat(lambda x: x + dt * dynamics(x, u, params), x, substeps)


def simulate(x0, us, h, params: CraneParams, substeps: int = 1, step=rk4_step):
    """Roll the nonlinear model out under a held input sequence.

    Args:
      x0: initial state, shape (12,).
      us: inputs, shape (N, 4), u_k held over [k h, (k + 1) h).
      h: step [s], scalar, may be traced.
      params: crane parameters.
      substeps: integrator steps per input step (static).
      step: `rk4_step` (default) or `euler_step`.

    Returns:
      States x_0 .. x_N, shape (N + 1, 12).
    """

    def body(x, u):
        x_next = step(x, u, h, params, substeps)
        return x_next, x_next

    _, xs = jax.lax.scan(body, x0, us)
    return jnp.concatenate([x0[None], xs], axis=0)


def hold_state(x):
    """The state with the crane stopped where it is: joint rates set to zero."""
    return x.at[_JOINT_RATES].set(0.0)


def simulate_hold(x_end, duration, params: CraneParams, steps: int = 600, substeps: int = 1):
    """Free sway with the crane held still at the pose of x_end, for `duration` seconds.

    Args:
      x_end: state at tf, shape (12,); its joint rates are zeroed.
      duration: hold time [s] (the paper's residual window is 6 s).
      params: crane parameters.
      steps: number of output samples after tf (static).
      substeps: RK4 steps per sample.

    Returns:
      States at tf + duration * (1 .. steps) / steps, shape (steps, 12).
    """
    us = jnp.zeros((steps, 4), x_end.dtype)
    return simulate(hold_state(x_end), us, duration / steps, params, substeps)[1:]
