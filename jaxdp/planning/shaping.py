"""Input shaping: the industry's robust anti-sway baseline, the quintic convolved with impulses.

A shaper is a sequence of impulses (A_i, t_i), sum_i A_i = 1, t_0 = 0. Convolving a motion
with it (q_shaped(t) = sum_i A_i q(t - t_i)) leaves a damped oscillator of natural frequency
w and damping ratio z, driven by the motion's acceleration, with the residual vibration

    V(w, z) = exp(-z w t_n) sqrt(C^2 + S^2),
    C = sum_i A_i exp(z w t_i) cos(w_d t_i),  S = sum_i A_i exp(z w t_i) sin(w_d t_i),

w_d = w sqrt(1 - z^2), relative to the unshaped motion's (Singer and Seering 1990; Singhose,
Seering and Singer 1994). With K = exp(-z pi / sqrt(1 - z^2)) and T_d = 2 pi / w_d:

* ZV (zero vibration): A = (1, K) / (1 + K) at (0, T_d / 2): V = 0 at the design frequency;
* ZVD (zero vibration and derivative): A = (1, 2K, K^2) / (1 + K)^2 at (0, T_d / 2, T_d): V = 0
  and dV / dw = 0 there, so V stays small over a band of frequencies (robust to the payload);
* EI (extra insensitive, tolerance V_tol): the undamped EI's amplitudes ((1 + V_tol) / 4,
  (1 - V_tol) / 2, (1 + V_tol) / 4) weighted by 1, K, K^2 as ZV's and ZVD's are, at
  (0, T_d / 2, T_d): V = V_tol at the design frequency of an undamped mode (somewhat less for a
  damped one) and at most V_tol over a band about twice as wide as ZVD's.

A multi-mode shaper is the convolution of one shaper per mode (`convolve`). The modes of the
grapple's sway are those of the crane model linearized at rest at the goal pose
(`sway_modes`: the eigenvalues of the sway block of df/dx, eqs. 10-11), for the payload in
`CraneParams.m` (the middle of a range, say).

`shaped_quintic` shapes the quintic of a maneuver and returns its held inputs on an N-step
grid, in one of two timings (`TIMINGS`): "same-tf", the quintic shortened by the shaper's
length so that the shaped motion takes the maneuver's tf, or "extended", the quintic over tf
and the shaped motion over tf plus the shaper's length. Input shaping shapes a motion from
rest: an initial sway is left to the grapple's own damping.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import validation
from ..model import state
from ..model.dynamics import dynamics
from ..model.maneuvers import Maneuver
from ..model.params import CraneParams
from .nominal import quintic

__all__ = ["SHAPERS", "TIMINGS", "Mode", "Shaper", "sway_modes", "zv", "zvd", "ei", "convolve",
           "design", "residual_vibration", "shaped_quintic"]

#: Shaper kinds of `design`.
SHAPERS = ("zv", "zvd", "ei")
#: Timings of `shaped_quintic`.
TIMINGS = ("same-tf", "extended")


class Mode(NamedTuple):
    """A damped oscillation mode.

    Attributes:
      frequency: natural frequency w [rad/s].
      damping: damping ratio z, in [0, 1).
    """

    frequency: float
    damping: float


class Shaper(NamedTuple):
    """An impulse sequence: amplitudes A (M,) summing to 1 and times t (M,) [s], t_0 = 0."""

    amplitudes: np.ndarray
    times: np.ndarray

    @property
    def duration(self) -> float:
        """The shaper's length t_{M-1} [s]: how much longer a shaped motion takes."""
        return float(np.max(self.times))


@jax.jit
def _sway_block(q, params):
    """The sway block of df/dx at rest at joints q (one compiled program for every pose)."""
    zero = jnp.zeros(4, q.dtype)
    fx = jax.jacfwd(dynamics)(state.make_state(q, zero, zero), zero, params)
    return fx[jnp.asarray(state.SWAY)][:, jnp.asarray(state.SWAY)]


def sway_modes(qf, params: CraneParams = CraneParams()) -> tuple[Mode, ...]:
    """The grapple's two sway modes with the crane at rest at joints `qf` (4,), lowest first.

    The eigenvalues of the sway block (th5, th5', th6, th6') of df/dx at x = (qf, at rest, no
    sway), u = 0: lambda = -z w +- i w sqrt(1 - z^2), so w = |lambda| and z = -Re(lambda) / w.
    Concrete values (NumPy); `params.m` is the payload designed for.
    """
    block = np.asarray(_sway_block(jnp.asarray(np.asarray(qf, float)), params))
    eig = np.linalg.eigvals(block)
    upper = sorted((v for v in eig if v.imag > 0), key=abs)
    if len(upper) != 2:
        raise validation.SettingError(
            "qf", f"qf gives no two oscillating sway modes at rest (eigenvalues {eig})")
    return tuple(Mode(float(abs(v)), float(-v.real / abs(v))) for v in upper)


def _check_mode(mode: Mode) -> tuple[float, float, float, float]:
    """(w, z, w_d, K) of a valid mode."""
    w = validation.number("frequency", mode.frequency, above=0, unit="rad/s")
    z = validation.number("damping", mode.damping, at_least=0, below=1)
    wd = w * math.sqrt(1.0 - z * z)
    return w, z, wd, math.exp(-z * math.pi / math.sqrt(1.0 - z * z))


def zv(mode: Mode) -> Shaper:
    """The ZV shaper of `mode` (see the module docstring)."""
    _, _, wd, K = _check_mode(mode)
    return Shaper(np.array([1.0, K]) / (1.0 + K), np.array([0.0, math.pi / wd]))


def zvd(mode: Mode) -> Shaper:
    """The ZVD shaper of `mode` (see the module docstring)."""
    _, _, wd, K = _check_mode(mode)
    return Shaper(np.array([1.0, 2.0 * K, K * K]) / (1.0 + K) ** 2,
                  np.array([0.0, math.pi / wd, 2.0 * math.pi / wd]))


def ei(mode: Mode, tolerance: float = 0.05) -> Shaper:
    """The EI shaper of `mode` for a vibration tolerance `tolerance` in (0, 1) (see the module
    docstring)."""
    _, _, wd, K = _check_mode(mode)
    v = validation.number("tolerance", tolerance, above=0, below=1)
    a = np.array([(1.0 + v) / 4.0, (1.0 - v) / 2.0 * K, (1.0 + v) / 4.0 * K * K])
    return Shaper(a / a.sum(), np.array([0.0, math.pi / wd, 2.0 * math.pi / wd]))


def convolve(a: Shaper, b: Shaper) -> Shaper:
    """The shaper that applies `a` then `b` (times add, amplitudes multiply)."""
    amps = np.outer(a.amplitudes, b.amplitudes).reshape(-1)
    times = np.add.outer(a.times, b.times).reshape(-1)
    order = np.argsort(times, kind="stable")
    return Shaper(amps[order], times[order])


def design(kind: str, modes, tolerance: float = 0.05) -> Shaper:
    """A shaper of `kind` ("zv", "zvd", "ei") for one `Mode` or the convolution of one per
    mode of a sequence of modes (multi-mode)."""
    validation.choice("shaper", kind, SHAPERS)
    modes = [modes] if isinstance(modes, Mode) else list(modes)
    if not modes:
        raise validation.SettingError("modes", "modes must hold at least one Mode")
    one = {"zv": zv, "zvd": zvd, "ei": lambda m: ei(m, tolerance)}[kind]
    out = one(modes[0])
    for m in modes[1:]:
        out = convolve(out, one(m))
    return out


def residual_vibration(shaper: Shaper, frequency, damping):
    """V(w, z) of the module docstring: the residual vibration a shaped motion leaves in an
    oscillator of natural frequency `frequency` [rad/s] and damping ratio `damping`, relative
    to an impulse's; broadcasts over `frequency` (jnp, differentiable in it)."""
    w = jnp.expand_dims(jnp.asarray(frequency), -1)
    z = jnp.asarray(damping)
    A, t = jnp.asarray(shaper.amplitudes), jnp.asarray(shaper.times)
    A, t = A.reshape((1,) * (w.ndim - 1) + A.shape), t.reshape((1,) * (w.ndim - 1) + t.shape)
    wd = w * jnp.sqrt(1.0 - z * z)
    grow = A * jnp.exp(z * w * t)
    C = jnp.sum(grow * jnp.cos(wd * t), axis=-1)
    S = jnp.sum(grow * jnp.sin(wd * t), axis=-1)
    r2 = C * C + S * S
    # sqrt's derivative is infinite at 0, where a shaper cancels the mode exactly: V's own
    # slope there is 0 for ZVD and EI's double zeros (a one-sided limit for ZV's simple zero)
    norm = jnp.where(r2 > 0, jnp.sqrt(jnp.where(r2 > 0, r2, 1.0)), 0.0)
    return jnp.exp(-z * w[..., 0] * t[..., -1]) * norm


def shaped_quintic(maneuver: Maneuver, shaper: Shaper, steps: int, timing: str = "same-tf"):
    """The maneuver's quintic convolved with `shaper`, as held inputs on an N-step grid.

    Args:
      maneuver: one maneuver (q0, qf (4,), tf); its sway0 is not used.
      shaper: the impulse sequence (`design`).
      steps: N, the steps of the grid over the shaped motion's duration.
      timing: "same-tf" (the shaped motion takes tf: the quintic lasts tf minus the shaper's
        length, which must leave it positive) or "extended" (the quintic lasts tf, the shaped
        motion tf plus the shaper's length).

    Returns:
      (us (N, 4), tf_shaped): held joint accelerations u_k = (qd(t_{k+1}) - qd(t_k)) / h, the
      mean acceleration of the shaped motion over each step (so the held input reproduces its
      velocity at every grid point and ends at rest, as `quintic_inputs` does for the quintic),
      and the shaped motion's duration [s] (h = tf_shaped / N).
    """
    validation.choice("timing", timing, TIMINGS)
    validation.integer("steps", steps, 2)
    tf = float(np.asarray(maneuver.tf))
    length = shaper.duration
    if timing == "same-tf":
        tq, total = tf - length, tf
        if not tq > 0:
            raise validation.SettingError(
                "timing", f"timing 'same-tf' needs tf ({tf:g} s) longer than the shaper "
                f"({length:.4g} s); use timing 'extended' or a longer tf")
    else:
        tq, total = tf, tf + length
    q0, qf = jnp.asarray(maneuver.q0), jnp.asarray(maneuver.qf)
    grid = jnp.linspace(0.0, total, steps + 1, dtype=q0.dtype)
    # the quintic started at each t_i (its time clipped to [0, tq]: at rest before and after)
    qd = sum(a * quintic(q0, qf, tq, grid - ti)[1]
             for a, ti in zip(shaper.amplitudes, shaper.times))
    return (qd[1:] - qd[:-1]) / (total / steps), total
