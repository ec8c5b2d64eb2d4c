"""The sway's Kalman filter: what the replanner knows of th5, th5', th6, th6' between samples.

The four sway states are carried through the model between samples (the prediction, its
Jacobian F over one tick from forward-mode autodiff), their covariance with them,

    P <- F P F^T + Q,    Q = q^2 [[tick^3 / 3, tick^2 / 2], [tick^2 / 2, tick]] per pair,

Q the covariance one tick of white sway-acceleration noise of density q adds (the model's
errors: a servo's lag, the payload's error); each sample's innovation e corrects them by
K e with the Kalman gain K = P (P + R)^-1 (all four states are sampled, so H = I), and
P <- (I - K) P. R is the sensor's noise. The angles are sampled ten times coarser than their
rates relative to the sway's motion (0.1 deg against 0.1 deg/s at about 3 rad/s), and the
gain's cross terms let the rates steady the angles through the dynamics, which a gain on each
component alone cannot.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

__all__ = ["process_noise", "sensor_noise", "kalman_correct", "kalman_predict"]

_DEG = math.pi / 180.0
# the sensor's smallest standard deviation [rad]: a noiseless sensor's samples taken as they are
_FLOOR = 1e-6 * _DEG


def process_noise(density_deg: float, tick: Float[ArrayLike, ""],
                  dtype=None) -> Float[Array, "4 4"]:
    """Q of one tick [rad, rad/s]: white sway-acceleration noise of density `density_deg`
    [deg/s^2/sqrt(Hz)] integrated over `tick` [s] on each (angle, rate) pair."""
    q2 = (density_deg * _DEG) ** 2
    pair = q2 * jnp.array([[tick**3 / 3, tick**2 / 2], [tick**2 / 2, tick]], dtype)
    return jnp.kron(jnp.eye(2, dtype=dtype), pair)


def sensor_noise(sigma: Float[Array, " 4"]) -> Float[Array, "4 4"]:
    """R: the samples' covariance from their standard deviations (th5, th5', th6, th6'),
    floored at 1e-6 deg (deg/s)."""
    return jnp.diag(jnp.maximum(sigma, _FLOOR) ** 2)


def kalman_correct(P: Float[Array, "4 4"], R: Float[Array, "4 4"]
                   ) -> tuple[Float[Array, "4 4"], Float[Array, "4 4"]]:
    """(K, P_after): the gain P (P + R)^-1 of a sample of all four states and the covariance
    after it, (I - K) P (symmetrized)."""
    gain = jnp.linalg.solve(P + R, P).T  # P and P + R symmetric
    after = P - gain @ P
    return gain, 0.5 * (after + after.T)


def kalman_predict(P: Float[Array, "4 4"], F: Float[Array, "4 4"],
                   Q: Float[Array, "4 4"]) -> Float[Array, "4 4"]:
    """The covariance one tick on: F P F^T + Q."""
    return F @ P @ F.T + Q
