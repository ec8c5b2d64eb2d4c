"""Joint commands from a plan: the exact planned trajectory, 60 Hz samples, hold or interpolate.

A plan is a sequence of joint accelerations u_0 .. u_{N-1}, u_k held over
[t_k, t_{k+1}), t_k = k h, h = tf / N, from the start joints q0 at rest. The
planned joint trajectory is therefore exact and closed-form: with

    v_0 = 0,  v_{k+1} = v_k + h u_k,
    p_0 = q0, p_{k+1} = p_k + h v_k + h^2 u_k / 2,

for t = t_k + tau, 0 <= tau <= h,

    q(t) = p_k + v_k tau + u_k tau^2 / 2,   qd(t) = v_k + u_k tau,   qdd(t) = u_k,

piecewise quadratic positions, piecewise linear rates (C1 in q), which is what
`jaxdp.simulate` integrates (RK4 is exact on the double integrators). Before 0
the crane is at q0 at rest; after tf it holds its final position p_N with zero
rate and acceleration (as `jaxdp.integrate.simulate_hold` does).

The paper commands the machine (its simulator) with joint positions sampled at
60 Hz. `resample` takes the samples q(t_j), qd(t_j) at t_j = j / rate,
j = 0 .. J, J = ceil(duration * rate), duration >= tf (default tf), so the last
sample lies at or after tf and carries the plan's final position exactly with
zero rate, whether or not the sample period divides tf (1/60 s divides
3.5 s; the paper's rounded 0.0167 s, rate = 1 / 0.0167, does not).
`command_at` turns the samples into the servo reference at physics times
(e.g. every 1 ms):

* ``mode="hold"``: zero-order hold of the sampled reference state: on
  [t_j, t_{j+1}) the command is (q(t_j), qd(t_j)), the sample's position and
  its *planned* rate, both piecewise constant. The planned rate (rather than
  the staircase's zero derivative) is held so that a servo with velocity
  feed-forward sees the same 60 Hz reference a machine controller would; a
  position-only servo ignores it, and a caller who wants zero can pass
  ``jnp.zeros_like(qd)``.
* ``mode="linear"``: linear interpolation between samples; the rate is the
  segment's slope (q(t_{j+1}) - q(t_j)) / (t_{j+1} - t_j), right-continuous at
  the samples, so the command is continuous and its rate is exactly its
  derivative.
* ``mode="cubic"``: the cubic (Hermite) through both samples' positions and
  rates, so the command is C1: its rate is continuous, and a servo with
  velocity feed-forward sees no step in the rate reference at every sample (the
  linear command's rate jumps from segment to segment, which a servo turns into
  an acceleration spike at each sample, a 60 Hz ripple the sway feels).

Before the first sample every mode gives the first sample at zero rate (it is
q0 at rest anyway); from the last sample on, its position with zero rate.

Error of the linear command against a smooth reference: for the quintic plan
(`jaxdp.plan_quintic`, mean accelerations on the N-grid) against the exact
quintic q*(t), with dt the sample period and h = tf / N,

    |command(t) - q*(t)| <= dt^2/8 max|q*''| + h^2/12 max|q*''|
                            + h^3 (tf max|q*''''| + 3/2 max|q*'''|) / 12,

the first term linear interpolation of a function with bounded second
derivative (the plan's |qdd| = |u_k| <= max|q*''|), the others the plan's own
drift from the quintic: its rate is the linear interpolant of q*' on the grid,
and the trapezoid-rule error summed over the steps gives h^2/12 (q*''(t) -
q*''(0)) plus a Riemann remainder. At 60 Hz and N = 350 the first term dominates.

`write_command_csv` writes the samples in the CSV the MuJoCo evaluation
records (columns time_s, th1_deg, th2_deg, th3_deg, d4_m: seconds, degrees, metres, for a
person to read; `read_command_csv` returns SI arrays).
"""

from __future__ import annotations

import csv
import io as _io
import math
import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import io, units
from ..model.maneuvers import Maneuver

__all__ = [
    "CommandedTrajectory",
    "COMMAND_CSV_COLUMNS",
    "MODES",
    "between_samples",
    "joint_trajectory",
    "resample",
    "command_at",
    "write_command_csv",
    "read_command_csv",
]

#: Interpolation modes of `command_at`.
MODES = ("hold", "linear", "cubic")
#: Header of the commanded-trajectory CSV (each column's unit in its name).
COMMAND_CSV_COLUMNS = ("time_s",) + units.joint_keys("position")

# Relative slack when counting samples, so that duration * rate = 210 - 1e-13 counts as 210.
_COUNT_RTOL = 1e-9
# Times this fraction of a step (or mean sample period) before a grid time or sample count as at it,
# so that round-off in physics time (t += 1 ms) does not pick the previous step or sample.
_SNAP = 1e-9


class CommandedTrajectory(NamedTuple):
    """Joint-position command samples or reference (a pytree of arrays, SI units).

    Attributes:
      t: times [s], shape (T,).
      q: joint positions (th1, th2, th3 [rad], d4 [m]), shape (T, 4).
      qd: joint rates [rad/s, m/s], shape (T, 4).
    """

    t: jnp.ndarray
    q: jnp.ndarray
    qd: jnp.ndarray


def _check_plan(us, maneuver: Maneuver):
    us = jnp.asarray(us)
    if us.ndim != 2 or us.shape[1] != 4 or us.shape[0] < 1:
        raise ValueError(f"us must have shape (N, 4) with N >= 1, got {us.shape}")
    q0 = jnp.asarray(maneuver.q0)
    if q0.shape != (4,):
        raise ValueError(f"maneuver.q0 must have shape (4,) (vmap for a batch), got {q0.shape}")
    tf = jnp.asarray(maneuver.tf)
    if tf.shape != ():
        raise ValueError(f"maneuver.tf must be a scalar (vmap for a batch), got shape {tf.shape}")
    dtype = jnp.result_type(us, q0, tf)
    return us.astype(dtype), q0.astype(dtype), tf.astype(dtype)


def joint_trajectory(us, maneuver: Maneuver, t):
    """The planned joint trajectory at arbitrary times, exactly (piecewise quadratic).

    Vectorized over t, jit-able, differentiable in us, maneuver.q0, maneuver.tf
    and t. Before 0: q0 at rest. After tf: the final position with zero rate;
    qdd is u_k on [t_k, t_{k+1}) and zero outside [0, tf). At t = tf exactly
    the rate is the plan's final rate v_N (zero for a rest-to-rest plan).

    Args:
      us: held joint accelerations u_0 .. u_{N-1}, shape (N, 4).
      maneuver: a single `Maneuver` (q0 (4,), tf scalar); vmap for a batch.
      t: times [s], any shape S.

    Returns:
      (q, qd, qdd), each shape S + (4,).

    >>> import jax.numpy as jnp, jaxdp
    >>> m = jaxdp.maneuver("A")
    >>> us, _ = jaxdp.plan_quintic(m, steps=35)
    >>> q, qd, qdd = joint_trajectory(us, m, jnp.array([0.0, 3.5, 10.0]))
    >>> bool(jnp.allclose(q[-1], m.qf, atol=1e-5)), q.shape
    (True, (3, 4))
    """
    us, q0, tf = _check_plan(us, maneuver)
    n = us.shape[0]
    t = jnp.asarray(t, us.dtype)
    shape = t.shape
    t = t.reshape(-1)
    h = tf / n
    zero = jnp.zeros((1, 4), us.dtype)
    v = jnp.concatenate([zero, jnp.cumsum(us * h, axis=0)], axis=0)  # v_0 .. v_N
    dp = v[:-1] * h + 0.5 * us * h**2
    p = q0[None, :] + jnp.concatenate([zero, jnp.cumsum(dp, axis=0)], axis=0)  # p_0 .. p_N

    # A time within _SNAP steps below a grid time counts as at it (round-off in t = k h);
    # tau is then a hair negative and the step's quadratic is continued exactly.
    tc = jnp.clip(t, 0.0, tf)
    k = jnp.clip(jnp.floor(tc / h + _SNAP), 0, n - 1).astype(jnp.int32)
    tau = (tc - k.astype(us.dtype) * h)[:, None]
    uk = us[k]
    q = p[k] + v[k] * tau + 0.5 * uk * tau**2
    qd = v[k] + uk * tau
    qd = jnp.where((t <= tf)[:, None], qd, 0.0)
    qdd = jnp.where(((t >= 0.0) & (t < tf))[:, None], uk, 0.0)
    out = shape + (4,)
    return q.reshape(out), qd.reshape(out), qdd.reshape(out)


def _concrete_float(x):
    try:
        return float(np.asarray(x))
    except (jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError, TypeError):
        return None


def resample(us, maneuver: Maneuver, rate_hz: float = 60.0, duration: float | None = None):
    """Sample the planned joint trajectory at a fixed rate, as the paper commands the machine.

    Samples at t_j = j / rate_hz, j = 0 .. J, J = ceil(duration * rate_hz)
    (with a 1e-9 relative slack for round-off), so the last sample is at or
    after both duration and tf and holds the plan's final position with zero
    rate exactly. The number of samples must be static: `rate_hz` and
    `duration` are Python numbers, and when maneuver.tf is traced (under jit
    or vmap) `duration` must be given, >= every tf in the batch (not checked
    then: a shorter duration truncates the command before the final position).

    Args:
      us: held joint accelerations, shape (N, 4).
      maneuver: a single `Maneuver`; vmap for a batch.
      rate_hz: sample rate [Hz] > 0, default 60 (the paper's 0.0167 s period
        is rate_hz = 1 / 0.0167).
      duration: length [s] the samples cover, >= tf; default tf.

    Returns:
      `CommandedTrajectory` with t (J + 1,), q and qd (J + 1, 4) (planned
      positions and rates at the sample times).

    >>> import jaxdp
    >>> m = jaxdp.maneuver("B")
    >>> s = resample(jaxdp.plan_quintic(m, steps=35)[0], m)
    >>> s.t.shape, round(float(s.t[-1]), 6)
    ((211,), 3.5)
    """
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.number)):
        raise ValueError(f"rate_hz must be a Python number (static), got {type(rate_hz).__name__}")
    rate_hz = float(rate_hz)
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be finite and > 0 Hz, got {rate_hz}")
    us, _, tf = _check_plan(us, maneuver)
    tf_value = _concrete_float(maneuver.tf)  # before any jnp op, which would stage it under jit
    if duration is None:
        if tf_value is None:
            raise ValueError(
                "duration must be given (a Python float >= tf) when maneuver.tf is traced "
                "(under jit or vmap), since it fixes the number of samples"
            )
        duration = tf_value
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.number)):
        kind = type(duration).__name__
        raise ValueError(f"duration must be a Python number (static), got {kind}")
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be finite and > 0 s, got {duration}")
    if tf_value is not None and duration < tf_value * (1 - _COUNT_RTOL):
        raise ValueError(f"duration must be >= tf = {tf_value} s, got {duration}")
    count = math.ceil(duration * rate_hz * (1 - _COUNT_RTOL))
    t = jnp.arange(count + 1, dtype=us.dtype) / rate_hz
    # The last sample is the final position at rest even if round-off (float32) puts t_J a hair
    # before tf: evaluate it at max(t_J, tf).
    q, qd, _ = joint_trajectory(us, maneuver, t.at[-1].max(tf))
    return CommandedTrajectory(t, q, qd)


def _check_samples(samples: CommandedTrajectory, mode: str):
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    ts, q, qd = (jnp.asarray(v) for v in samples[:3])
    if ts.ndim != 1 or ts.shape[0] < 2:
        raise ValueError(
            f"samples.t must have shape (J + 1,) with J >= 1 (vmap for a batch), got {ts.shape}"
        )
    for name, v in (("samples.q", q), ("samples.qd", qd)):
        if v.shape != (ts.shape[0], 4):
            raise ValueError(f"{name} must have shape ({ts.shape[0]}, 4), got {v.shape}")
    dtype = jnp.result_type(ts, q, qd)
    return ts.astype(dtype), q.astype(dtype), qd.astype(dtype)


def between_samples(q0, qd0, q1, qd1, w, dt, mode: str):
    """The command a fraction w in [0, 1] of the way from sample (q0, qd0) to the next,
    (q1, qd1), dt apart (the module docstring's modes): (q, qd). Plain arithmetic, so NumPy
    and JAX arrays alike (broadcasting); the one rule `command_at` and the closed loop's
    command path (`jaxdp.simulator.controlled`) share."""
    if mode == "hold":
        return q0 + 0.0 * w, qd0 + 0.0 * w
    if mode == "linear":
        return q0 + w * (q1 - q0), (q1 - q0) / dt + 0.0 * w
    # Hermite basis on [0, 1] and its derivative
    h10, h01, h11 = w**3 - 2 * w**2 + w, 3 * w**2 - 2 * w**3, w**3 - w**2
    d10, d01, d11 = 3 * w**2 - 4 * w + 1, 6 * w - 6 * w**2, 3 * w**2 - 2 * w
    q = q0 + dt * h10 * qd0 + h01 * (q1 - q0) + dt * h11 * qd1
    return q, d10 * qd0 + d01 * (q1 - q0) / dt + d11 * qd1


def command_at(t, samples: CommandedTrajectory, mode: str = "hold") -> CommandedTrajectory:
    """The commanded joint positions and rates at physics times t from the samples.

    Samples need not be uniform, only increasing. Vectorized over t,
    jit-able (mode static), differentiable in the sample values. A time less
    than 1e-9 of the mean sample period before a sample counts as at it, so
    that round-off in accumulated physics time (t += 1 ms) does not select the
    previous sample.

    Args:
      t: physics times [s], any shape S (e.g. every 1 ms).
      samples: `CommandedTrajectory` from `resample` (unbatched; vmap for a batch).
      mode: "hold" (zero-order hold of the sample's position and planned rate),
        "linear" (interpolated positions, the segment's slope as rate) or "cubic" (the
        Hermite cubic through both samples' positions and rates).

    Returns:
      `CommandedTrajectory` (t, q, qd) with q and qd of shape S + (4,).
      Before the first sample: the first sample's position at zero rate;
      from the last sample on: its position at zero rate.

    >>> import jax.numpy as jnp, jaxdp
    >>> m = jaxdp.maneuver("A")
    >>> s = resample(jaxdp.plan_quintic(m, steps=35)[0], m)
    >>> c = command_at(jnp.arange(0.0, 4.0, 1e-3), s, mode="linear")
    >>> c.q.shape
    (4000, 4)
    """
    ts, qs, qds = _check_samples(samples, mode)
    t = jnp.asarray(t, ts.dtype)
    shape = t.shape
    t = t.reshape(-1)
    last = ts.shape[0] - 1
    ts_snap = ts - _SNAP * (ts[last] - ts[0]) / last
    before = (t < ts_snap[0])[:, None]
    after = (t >= ts_snap[last])[:, None]
    found = jnp.searchsorted(ts_snap, t, side="right") - 1
    if mode == "hold":
        j = jnp.clip(found, 0, last)
        q = qs[j]
        qd = jnp.where(before | after, 0.0, qds[j])
    else:
        j = jnp.clip(found, 0, last - 1)
        dt = ts[j + 1] - ts[j]
        w = jnp.clip((t - ts[j]) / dt, 0.0, 1.0)[:, None]
        q, qd = between_samples(qs[j], qds[j], qs[j + 1], qds[j + 1], w, dt[:, None], mode)
        qd = jnp.where(before | after, 0.0, qd)
    out = shape + (4,)
    return CommandedTrajectory(t.reshape(shape), q.reshape(out), qd.reshape(out))


def write_command_csv(path, samples: CommandedTrajectory) -> None:
    """Write command samples as CSV, one row per sample: time_s, th1_deg, th2_deg, th3_deg,
    d4_m (seconds, degrees, metres; `COMMAND_CSV_COLUMNS`), atomically (`jaxdp.io`).

    Values are written with 17 significant digits (float64 round-trips to about 1e-16).

    Args:
      path: file path (its folder must exist).
      samples: `CommandedTrajectory` (unbatched, SI units), or any (t, q, ...) tuple.
    """
    t = np.asarray(samples[0], dtype=float)
    q = np.asarray(samples[1], dtype=float)
    if t.ndim != 1:
        raise ValueError(f"samples.t must have shape (J + 1,), got {t.shape}")
    if q.shape != (t.shape[0], 4):
        raise ValueError(f"samples.q must have shape ({t.shape[0]}, 4), got {q.shape}")
    text = _io.StringIO()
    w = csv.writer(text)
    w.writerow(COMMAND_CSV_COLUMNS)
    for tj, qj in zip(t, q * units.joint_scale()):
        w.writerow([f"{tj:.17g}"] + [f"{v:.17g}" for v in qj])
    io.write_text_atomic(os.fspath(path), text.getvalue())


def read_command_csv(path) -> CommandedTrajectory:
    """Read a CSV written by `write_command_csv` (NumPy arrays in SI units: s, rad, m).

    The file holds positions only; the rates returned are the linear
    interpolant's slopes (zero from the last sample on), as `command_at`
    in "linear" mode gives them.
    """
    with open(os.fspath(path), newline="") as f:
        rows = list(csv.reader(f))
    if not rows or tuple(rows[0]) != COMMAND_CSV_COLUMNS:
        raise ValueError(f"path {path!s} is not a command CSV (header {COMMAND_CSV_COLUMNS})")
    data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=float).reshape(-1, 5)
    t, q = data[:, 0], data[:, 1:] / units.joint_scale()
    qd = np.zeros_like(q)
    if t.shape[0] > 1:
        qd[:-1] = np.diff(q, axis=0) / np.diff(t)[:, None]
    return CommandedTrajectory(t, q, qd)
