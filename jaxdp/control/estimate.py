"""The payload estimated from the measured sway during a maneuver.

The sway's response to the crane's motion depends on the payload mass m (eqs. 4-11: the
grapple and the payload are two point masses on the passive joints), and the joints' motion
is measured (the encoders). A bank of K candidate payloads m_1 < ... < m_K (geometric over
[low, high]) is run through the model under the measured joint motion from the known initial
state, each with the first and second derivatives s_c, s2_c of its
sway y_c = (th5, th5', th6, th6') with respect to m (nested forward-mode autodiff through the
RK4 step). Against the sensor's samples y_j (noise sigma), with r_c,j = (y_c,j - y_j) / sigma,
the expansion of the residuals about candidate c,

    E_c(d) = sum_j |r_c,j + s_c,j d + s2_c,j d^2 / 2|^2
           = e0 + 2 a1 d + a2 d^2 + a3 d^3 + a4 d^4 / 4,

needs only five running sums per candidate (e0 = sum |r|^2, a1 = sum r.s, a2 = sum s.s + r.s2,
a3 = sum s.s2, a4 = sum s2.s2). The estimate minimises E_c*(d) plus a weak prior
(m - m_0)^2 / sigma_0^2 (m_0, sigma_0 the middle and half-width of the range) about the best
candidate c* (least e0 plus prior): a Gauss-Newton step, then Newton steps on the quartic,
within one candidate spacing, m_hat = m_c* + d clipped to [low, high]. Before the sway says
anything m_hat stays at the prior; on a noiseless run it converges to the true payload up to
the expansion's third-order error (2e-5 relative at 1200 kg with the default 8 candidates over
250-1500 kg; tested). Everything is fixed-shape and traceable: the estimator's update is part of the
controller's jitted tick.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .. import validation
from ..integrate import sway_rk4_step
from ..model import state
from ..model.params import CraneParams
from .loop import LoopGrid, Sensor, measured_forcing

__all__ = ["EstimatorConfig", "PayloadEstimate", "PayloadEstimator", "payload_estimator",
           "estimate_payload"]

_DEG = math.pi / 180.0
_OUTPUTS = state.SWAY  # th5, th5', th6, th6'


class EstimatorConfig(NamedTuple):
    """The estimator's settings (static, hashable).

    Attributes:
      low, high: the payload range the candidates span [kg], 0 < low < high.
      candidates: K, the number of candidate payloads (>= 2).
      noise_floor_deg: the smallest sigma the residuals are weighted with [deg] (a noiseless
        sensor would otherwise weigh the prior as nothing), > 0.
    """

    low: float = 250.0
    high: float = 1500.0
    candidates: int = 8
    noise_floor_deg: float = 0.01

    def validate(self) -> EstimatorConfig:
        """Raise `SettingError` naming the field out of its range; return self."""
        validation.number("low", self.low, above=0, unit="kg")
        validation.number("high", self.high, above=self.low, unit="kg")
        validation.integer("candidates", self.candidates, 2)
        validation.number("noise_floor_deg", self.noise_floor_deg, above=0, unit="deg")
        return self


class PayloadEstimate(NamedTuple):
    """The estimator's state (leading batch axes if vmapped).

    Attributes:
      masses: the candidates m_c [kg], (K,).
      sway: each candidate's (th5, th5', th6, th6') at the last sample's time and its first
        and second derivatives with respect to m, (3, K, 4).
      last: the last sample used, (12,) (its joints start the next interval).
      moments: per candidate sum |r|^2, r.s, s.s + r.s2, s.s2, s2.s2 over the samples so far,
        (5, K) (r the weighted residual, s and s2 its first and second derivatives in m).
      mass: the current estimate m_hat [kg].
    """

    masses: Float[Array, " K"]
    sway: Float[Array, "3 K 4"]
    last: Float[Array, " 12"]
    moments: Float[Array, "5 K"]
    mass: Float[Array, ""]


class PayloadEstimator(NamedTuple):
    """The estimator as two pure functions (`payload_estimator`)."""

    init: Callable[[Array], PayloadEstimate]
    observe: Callable[[PayloadEstimate, Array, Array], PayloadEstimate]


def payload_estimator(params: CraneParams, grid: LoopGrid, sensor: Sensor = Sensor(),
                      config: EstimatorConfig = EstimatorConfig()) -> PayloadEstimator:
    """The estimator's two pure functions on the loop's grid:

    * ``init(x0) -> PayloadEstimate``: the candidates at the known initial state;
    * ``observe(est, sample, i) -> PayloadEstimate``: tick i's delayed sample (taken at
      tick i - L; the repeats of the first sample while i < L are skipped): the candidates
      moved from the last sample's time to this one's, scored against it, the estimate
      updated.

    The candidates are driven by the *measured* joints (the encoders): over each sample
    interval the joints follow the cubic that meets the last sample's and this one's
    positions and rates (`jaxdp.control.loop.measured_forcing`), integrated in
    `grid.substeps` RK4 steps, so
    servo lag and any command the joints did not follow are what the sway is compared with.
    They share the crane's forcing of the sway (`jaxdp.model.dynamics.sway_forcing`); each
    integrates its own sway with its first and second derivatives in m (nested forward-mode
    autodiff through the sway's RK4 step). The estimate minimises the residuals' second-order
    expansion about the best candidate (a quartic in m, a few Newton steps from the
    Gauss-Newton step), which makes it converge on a noiseless run rather than stop at a
    Gauss-Newton step's linearization error. `params` gives every other crane parameter.
    """
    config = config.validate()
    L = grid.latency
    lo, hi = config.low, config.high
    floor = config.noise_floor_deg * _DEG
    sigma = jnp.array([max(sensor.noise_deg * _DEG, floor),
                       max(sensor.noise_rate_deg_s * _DEG, floor)] * 2)
    prior_mean, prior_sd = 0.5 * (lo + hi), 0.5 * (hi - lo)
    reach = (hi / lo) ** (1.0 / (config.candidates - 1)) - 1.0  # one spacing, relative

    def candidate_step(s, ds, dds, forcing, m):  # the sway and its m-derivatives, one step
        step = lambda a, b: sway_rk4_step(a, forcing, grid.dt, params._replace(m=b))
        first = lambda s_, ds_, m_: jax.jvp(step, (s_, m_), (ds_, jnp.ones_like(m_)))
        (s1, ds1), (_, dds1) = jax.jvp(first, (s, ds, m), (ds, dds, jnp.ones_like(m)))
        return s1, ds1, dds1

    def init(x0):
        dtype = x0.dtype
        K = config.candidates
        masses = jnp.asarray(jnp.geomspace(lo, hi, K), dtype)
        sway = jnp.zeros((3, K, 4), dtype).at[0].set(jnp.broadcast_to(x0[_OUTPUTS], (K, 4)))
        return PayloadEstimate(masses, sway, x0, jnp.zeros((5, K), dtype),
                               jnp.asarray(prior_mean, dtype))

    def move(est, sample):  # the candidates from the last sample's time to this one's
        def body(sway, forcing_k):
            return jax.vmap(candidate_step, in_axes=(0, 0, 0, None, 0))(
                *sway, forcing_k, est.masses), None

        forcing = measured_forcing(est.last, sample, grid, params)
        return jnp.stack(jax.lax.scan(body, tuple(est.sway), forcing)[0])

    def observe(est, sample, i):
        use = i >= L
        sway = jnp.where(use & (i > L), move(est, sample), est.sway)
        y, dy, ddy = sway
        r = (y - sample[_OUTPUTS][None]) / sigma[None]  # (K, 4)
        s, s2 = dy / sigma[None], ddy / sigma[None]
        dot = lambda a, b: jnp.sum(a * b, axis=-1)
        moments = est.moments + use.astype(sample.dtype) * jnp.stack(
            [dot(r, r), dot(r, s), dot(s, s) + dot(r, s2), dot(s, s2), dot(s2, s2)])
        e0, a1, a2, a3, a4 = moments
        best = jnp.argmin(e0 + (est.masses - prior_mean) ** 2 / prior_sd**2)
        m_c = est.masses[best]
        a1, a2, a3, a4 = a1[best], a2[best], a3[best], a4[best]
        # E(d) = e0 + 2 a1 d + a2 d^2 + a3 d^3 + a4 d^4 / 4 + prior(m_c + d), minimised by
        # Newton steps from the Gauss-Newton step, within one candidate spacing of m_c.
        g = lambda d: 2 * a1 + 2 * a2 * d + 3 * a3 * d**2 + a4 * d**3 + 2 * (
            m_c + d - prior_mean) / prior_sd**2
        H = lambda d: 2 * a2 + 6 * a3 * d + 3 * a4 * d**2 + 2 / prior_sd**2
        bound = lambda d: jnp.clip(d, -reach * m_c, reach * m_c)
        gn = bound(-g(0.0) / jnp.maximum(H(0.0), 2 / prior_sd**2))

        def newton(d, _):
            curved = H(d) > 0
            return bound(d - jnp.where(curved, g(d) / jnp.where(curved, H(d), 1.0), 0.0)), None

        d = jax.lax.scan(newton, gn, None, length=3)[0]
        return PayloadEstimate(est.masses, sway, jnp.where(use, sample, est.last), moments,
                               jnp.clip(m_c + d, lo, hi))

    return PayloadEstimator(init, observe)


def estimate_payload(
    x0: Float[ArrayLike, " 12"],
    samples: Float[ArrayLike, "ticks 12"],
    params: CraneParams,
    grid: LoopGrid,
    sensor: Sensor = Sensor(),
    config: EstimatorConfig = EstimatorConfig(),
) -> Float[Array, " ticks"]:
    """The estimate after each tick of a logged run (offline identification).

    Args:
      x0: the run's initial state.
      samples: the delayed sample the controller had at each tick (the sensor's sample of tick
        i - L at row i; rows i < L repeat the first and are skipped).
      params, grid, sensor, config: as `payload_estimator`.

    Returns:
      m_hat after each tick [kg].
    """
    est = payload_estimator(params, grid, sensor, config)

    def body(e, row):
        e = est.observe(e, row[1], row[0])
        return e, e.mass

    samples = jnp.asarray(samples)
    ticks = jnp.arange(samples.shape[0])
    return jax.lax.scan(body, est.init(jnp.asarray(x0)), (ticks, samples))[1]
