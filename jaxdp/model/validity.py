"""Which inputs are physical: one set of rules, checked two ways.

A crane (`CraneParams`) is physical when its masses m, m0, its lengths l0, l1, l2, a2, a3 and g
are finite and > 0, its dampers b5, b6 finite and >= 0, and hinge_coupling in [0, 1]. A maneuver
is physical when q0, qf, tf and sway0 are finite, tf > 0, q0 and qf lie within the crane's joint
ranges (`CraneParams.joint_lower` .. `joint_upper`) and the initial sway angles th5, th6 within
(-90, 90) deg (eqs. 4-9 have the grapple below the tip).

* `violations(maneuver, params)` gives each rule's mask (traced: works under `jax.vmap` and
  `jax.jit`); `physically_valid` is their conjunction, one bool per case, which the planners
  return as `Plan.valid` and the batch path turns into a per-case status, leaving the other
  cases untouched.
* `validate_params` raises a `SettingError` naming the field and its allowed range, for
  concrete values (the public entry points call it before any work; `validate_maneuver` does
  the same for a maneuver).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ..validation import SettingError
from . import state
from .maneuvers import Maneuver, maneuver_violations
from .params import CraneParams

__all__ = ["POSITIVE", "NONNEGATIVE", "PER_JOINT", "violations", "physically_valid",
           "validate_params", "joint_range_values", "joint_extremes"]

#: CraneParams fields that must be finite and > 0 (masses [kg], lengths [m], g [m/s^2]).
POSITIVE = ("m", "m0", "l0", "l1", "l2", "a2", "a3", "g")
#: CraneParams fields that must be finite and >= 0 (the dampers [N m s/rad]).
NONNEGATIVE = ("b5", "b6")
#: CraneParams fields with one entry per joint (th1, th2, th3, d4).
PER_JOINT = ("joint_lower", "joint_upper", "velocity_limit", "acceleration_limit")


def _param_masks(params: CraneParams, xp):
    out = {}
    for name in POSITIVE:
        v = xp.asarray(getattr(params, name))
        out[name] = ~(xp.isfinite(v) & (v > 0))
    for name in NONNEGATIVE:
        v = xp.asarray(getattr(params, name))
        out[name] = ~(xp.isfinite(v) & (v >= 0))
    c = xp.asarray(params.hinge_coupling)
    out["hinge_coupling"] = ~((c >= 0) & (c <= 1))
    return out


def violations(maneuver: Maneuver, params: CraneParams = CraneParams()) -> dict[str, Array]:
    """Each rule's mask, True where it is broken: the maneuver's fields (tf, q0, qf, sway0;
    shape the maneuver's batch) and the crane's (`POSITIVE`, `NONNEGATIVE`, hinge_coupling;
    shape the field's). Traced (jit, vmap)."""
    per_case = {k: v if k == "tf" else v.any(axis=-1)
                for k, v in maneuver_violations(maneuver, params).items()}
    return {**per_case, **_param_masks(params, jnp)}


def physically_valid(maneuver: Maneuver, params: CraneParams = CraneParams()) -> Bool[Array, ""]:
    """Whether a maneuver and its crane are physical (the module docstring's rules), shape ().
    Traced: vmap it over a batch for one bool per case."""
    ok = jnp.array(True)
    for mask in violations(maneuver, params).values():
        ok = ok & ~jnp.any(mask)
    return ok


def validate_params(params: CraneParams, scalar: bool = False) -> None:
    """Raise `SettingError` naming the first malformed or unphysical field of concrete
    `params` (and, for a field with a batch axis, its first bad case): the per-joint fields
    (`PER_JOINT`) must have 4 entries, and with `scalar` (one crane, as `jaxdp.plan` takes it)
    every other field must be a single number."""
    for name in PER_JOINT:
        shape = np.shape(getattr(params, name))
        if shape[:1] != (4,):
            raise SettingError(f"params.{name}", f"params.{name} must have 4 entries (th1, th2, "
                               f"th3, d4), got shape {shape}")
    if scalar:
        for name in params._fields:
            shape = np.shape(getattr(params, name))
            if name not in PER_JOINT and shape != ():
                raise SettingError(f"params.{name}", f"params.{name} must be a single number "
                                   f"for one plan (vmap over a batch of cranes), got shape "
                                   f"{shape}")
            if name in PER_JOINT and shape != (4,):
                raise SettingError(f"params.{name}", f"params.{name} must have shape (4,) for "
                                   f"one plan, got {shape}")
    for name, mask in _param_masks(params, np).items():
        mask = np.asarray(mask)
        if not mask.any():
            continue
        value = np.asarray(getattr(params, name), float)
        case = int(np.flatnonzero(mask.reshape(-1))[0])
        where = f" (case {case})" if value.ndim else ""
        allowed = ("finite and > 0" if name in POSITIVE else
                   "finite and >= 0" if name in NONNEGATIVE else "within [0, 1]")
        raise SettingError(f"params.{name}", f"params.{name} must be {allowed}, got "
                           f"{float(value.reshape(-1)[case])!r}{where}")


def joint_range_values(
    q: Float[ArrayLike, "*batch 4"],
    params: CraneParams,
    fraction: float = 1.0,
    ends: Float[ArrayLike, "n 4"] | None = None,
) -> Float[Array, "*batch 8"]:
    """The joint ranges as normalized constraints of poses q: (q - upper) / r, then
    (lower - q) / r, r = (joint_upper - joint_lower) / 2 each joint's half-span (met where
    <= 0; 1e-3 is a thousandth of the half-span: 1.1 mrad of the lift, 1.25 mm of the
    telescope).

    Args:
      q: poses (th1, th2, th3 [rad], d4 [m]), shape (..., 4).
      params: the crane (`CraneParams.joint_lower`, `joint_upper`).
      fraction: the share of each half-span the poses may use about its centre, in (0, 1]
        (the headroom of `jaxdp.Constraints.fraction`).
      ends: poses the shrunk range still holds, shape (n, 4) (a maneuver's start and goal,
        within the full range: a start on a range's end is not a violation at any fraction);
        None: none.

    Returns:
      g, shape (..., 8): the upper ends of th1, th2, th3, d4, then their lower ends.
    """
    q = jnp.asarray(q)
    lo = jnp.stack([jnp.asarray(v, q.dtype) for v in params.joint_lower])
    hi = jnp.stack([jnp.asarray(v, q.dtype) for v in params.joint_upper])
    centre, r = (hi + lo) / 2, (hi - lo) / 2
    upper, lower = centre + fraction * r, centre - fraction * r
    if ends is not None:
        ends = jnp.asarray(ends, q.dtype).reshape(-1, 4)
        upper = jnp.maximum(upper, ends.max(axis=0))
        lower = jnp.minimum(lower, ends.min(axis=0))
    upper, lower, r = (v.reshape((1,) * (q.ndim - 1) + (4,)) for v in (upper, lower, r))
    return jnp.concatenate([(q - upper) / r, (lower - q) / r], axis=-1)


def joint_extremes(
    xs: Float[ArrayLike, "T 12"], us: Float[ArrayLike, "T-1 4"], h: Float[ArrayLike, ""]
) -> tuple[Float[Array, " 4"], Float[Array, " 4"]]:
    """The least and the largest value of each joint over [0, tf] under held inputs, exactly.

    Within step k the joints are q_k + qd_k t + u_k t^2 / 2, t in [0, h] (eq. 24's double
    integrator), so besides the grid points an extreme can only lie at t* = -qd_k / u_k where
    that is inside the step.

    Args:
      xs: rollout (`Plan.xs`), shape (N + 1, 12); us: held accelerations, shape (N, 4);
      h: the step tf / N [s].

    Returns:
      (q_min, q_max), each shape (4,).
    """
    xs, us = jnp.asarray(xs), jnp.asarray(us)
    q, qd = state.joints(xs), state.joint_rates(xs)
    safe = jnp.where(us == 0, 1.0, us)
    t = jnp.where(us == 0, 0.0, jnp.clip(-qd[:-1] / safe, 0.0, h))
    inner = q[:-1] + qd[:-1] * t + 0.5 * us * t**2
    every = jnp.concatenate([q, inner])
    return every.min(axis=0), every.max(axis=0)
