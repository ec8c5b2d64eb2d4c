"""Quintic (5OP) rest-to-rest joint trajectories, the paper's nominal (Section IV).

q(t) = q0 + (qf - q0) s(t/tf), with s(r) = 10 r^3 - 15 r^4 + 6 r^5, has zero
velocity and acceleration at both ends. On the planning grid t_k = k h,
h = tf / N, the nominal input (eq. 24) is held constant over each step (zero-
order hold) at the step's mean acceleration u_k = (qd(t_{k+1}) - qd(t_k)) / h,
so the held input reproduces the quintic's velocity exactly at every grid point
and ends the maneuver at rest.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Real

__all__ = ["quintic", "quintic_inputs", "quintic_peaks"]


def quintic(
    q0: Float[ArrayLike, " J"], qf: Float[ArrayLike, " J"], tf: Real[ArrayLike, ""],
    t: Real[ArrayLike, " T"],
) -> tuple[Float[Array, "T J"], Float[Array, "T J"], Float[Array, "T J"]]:
    """Quintic rest-to-rest trajectory and its derivatives at times t.

    Args:
      q0, qf: start and goal joints, shape (4,) (or any shape, broadcast).
      tf: maneuver time [s], scalar, may be traced.
      t: times, shape (T,); clipped to [0, tf].

    Returns:
      (q, qd, qdd), each shape (T, 4).

    Examples:
      >>> import jax.numpy as jnp, jaxdp
      >>> q, qd, qdd = jaxdp.quintic(jnp.zeros(4), jnp.ones(4), 2.0, jnp.linspace(0.0, 2.0, 5))
      >>> q[:, 0].tolist()
      [0.0, 0.103515625, 0.5, 0.896484375, 1.0]
      >>> float(qd[2, 0])  # the peak velocity, 1.875 |qf - q0| / tf at tf / 2
      0.9375
      >>> bool(jnp.all(qd[jnp.array([0, -1])] == 0) & jnp.all(qdd[jnp.array([0, -1])] == 0))
      True
    """
    r = jnp.clip(t / tf, 0.0, 1.0)[:, None]
    dq = (qf - q0)[None, :]
    s = r**3 * (10.0 - 15.0 * r + 6.0 * r**2)
    ds = 30.0 * r**2 * (1.0 - r) ** 2 / tf
    dds = 60.0 * r * (1.0 - r) * (1.0 - 2.0 * r) / tf**2
    return q0[None, :] + dq * s, dq * ds, dq * dds


def quintic_inputs(
    q0: Float[ArrayLike, " J"], qf: Float[ArrayLike, " J"], tf: Real[ArrayLike, ""], steps: int,
    start: Real[ArrayLike, ""] = 0.0,
) -> Float[Array, "{steps} J"]:
    """Zero-order-hold joint accelerations of the quintic on an N-step grid over [start, tf]
    (the whole maneuver by default; a later `start` gives the rest of it, as replanning
    uses), shape (N, 4)."""
    h = (tf - start) / steps
    t = start + jnp.linspace(0.0, 1.0, steps + 1) * (tf - start)
    _, qd, _ = quintic(q0, qf, tf, t)
    return (qd[1:] - qd[:-1]) / h


def quintic_peaks(
    q0: Float[ArrayLike, "*batch J"], qf: Float[ArrayLike, "*batch J"], tf: Real[ArrayLike, ""]
) -> tuple[Float[Array, "*batch J"], Float[Array, "*batch J"]]:
    """Peak |velocity| 1.875 |dq|/tf and peak |acceleration| (10/sqrt(3)) |dq|/tf^2, shape
    (4,) each."""
    dq = jnp.abs(qf - q0)
    return 1.875 * dq / tf, 10.0 / jnp.sqrt(3.0) * dq / tf**2
