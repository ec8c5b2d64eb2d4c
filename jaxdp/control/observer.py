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

With bias states (`bias_noise` > 0) the filter also carries b = (b5, b6), a slowly wandering
offset of the two sway accelerations (what the model gets wrong systematically: the servos'
lag, the physics' departure from eqs. 4-9), a random walk of density q_b. One tick of it adds
G b to the sway, G = (tick^2 / 2, tick) per pair, so the augmented filter predicts with

    [[F, G], [0, I]],    Q_aug = diag(Q, q_b^2 tick I),

and only the sway is sampled (H = [I 0]): white noise on the sway can then stay small (the
filter trusts the model's dynamics and filters the sensor) while the bias follows the
systematic error.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

__all__ = ["process_noise", "bias_noise", "bias_input", "sensor_noise", "kalman_correct",
           "kalman_predict"]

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


def bias_noise(density_deg: float, tick: Float[ArrayLike, ""],
               dtype=None) -> Float[Array, "2 2"]:
    """The bias states' covariance growth over one tick: a random walk of density
    `density_deg` [deg/s^2/sqrt(s)] on each sway acceleration offset."""
    return (density_deg * _DEG) ** 2 * tick * jnp.eye(2, dtype=dtype)


def bias_input(tick: Float[ArrayLike, ""], dtype=None) -> Float[Array, "4 2"]:
    """G: what a constant sway-acceleration offset (b5, b6) adds over one tick to
    (th5, th5', th6, th6')."""
    pair = jnp.array([tick**2 / 2, tick], dtype)
    return jnp.kron(jnp.eye(2, dtype=dtype), pair[:, None])


def sensor_noise(sigma: Float[Array, " 4"]) -> Float[Array, "4 4"]:
    """R: the samples' covariance from their standard deviations (th5, th5', th6, th6'),
    floored at 1e-6 deg (deg/s)."""
    return jnp.diag(jnp.maximum(sigma, _FLOOR) ** 2)


def kalman_correct(P: Float[Array, "n n"], R: Float[Array, "4 4"]
                   ) -> tuple[Float[Array, "n 4"], Float[Array, "n n"]]:
    """(K, P_after): the gain of a sample of the first four states (the sway; H = [I 0]),
    K = P H^T (H P H^T + R)^-1, and the covariance after it, (I - K H) P (symmetrized)."""
    measured = P[:4]  # H P
    gain = jnp.linalg.solve(measured[:, :4] + R, measured).T  # H P H^T + R symmetric
    after = P - gain @ measured
    return gain, 0.5 * (after + after.T)


def kalman_predict(P: Float[Array, "n n"], F: Float[Array, "n n"],
                   Q: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """The covariance one tick on: F P F^T + Q."""
    return F @ P @ F.T + Q
