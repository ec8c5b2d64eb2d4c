"""Point-to-point maneuvers: the paper's A, B, C (Table II, Table III) and custom ones.

A `Maneuver` is a NamedTuple of arrays (a pytree), so a batch of maneuvers is a
`Maneuver` whose leaves carry a leading batch axis, made with `jax.vmap` or
`jax.tree.map(jnp.stack, ...)`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Real

from ..validation import SettingError, shown
from . import state
from .params import CraneParams

__all__ = ["Maneuver", "maneuver", "MANEUVERS", "initial_state", "goal_state",
           "maneuver_violations", "validate_maneuver"]

_DEG = math.pi / 180.0


class Maneuver(NamedTuple):
    """A rest-to-rest crane maneuver, possibly starting with grapple sway.

    Attributes:
      q0: start joints (th1, th2, th3 [rad], d4 [m]), shape (4,).
      qf: goal joints, shape (4,).
      tf: maneuver time [s], scalar.
      sway0: initial sway (th5 [rad], th5' [rad/s], th6 [rad], th6' [rad/s]),
        shape (4,); zeros for a maneuver from rest.
    """

    q0: Float[ArrayLike, "*batch 4"]
    qf: Float[ArrayLike, "*batch 4"]
    tf: Real[ArrayLike, "*batch"]
    sway0: Float[ArrayLike, "*batch 4"]


def _joints(th1_deg, th2_deg, th3_deg, d4_m):
    return (th1_deg * _DEG, th2_deg * _DEG, th3_deg * _DEG, d4_m)


# Table II (angles in degrees there, radians here) and Table III.
_TABLE = {
    "A": (_joints(0, 0, 0, 0.0), _joints(-30, -30, 35, 1.2), (0.0, 0.0, 0.0, 0.0)),
    "B": (_joints(0, 55, -113, 0.5), _joints(45, 35, -93, 1.5), (0.0, 0.0, 0.0, 0.0)),
    "C": (
        _joints(45, 35, -93, 1.5),
        _joints(0, 55, -113, 0.5),
        (15.5 * _DEG, 18.5 * _DEG, -11.5 * _DEG, 21.0 * _DEG),
    ),
}

#: Descriptions of the named scenarios.
MANEUVERS = {
    "A": "Table II A: from the zero pose, slew -30 deg, lift -30 deg, fold +35 deg, "
    "telescope +1.2 m, from rest, tf = 3.5 s (paper Section IV-A, Figs. 4-5).",
    "B": "Table II B: boom tip from above the load basket to a log pile beside the machine, "
    "from rest, tf = 3.5 s (paper Section IV-B, Figs. 6-7).",
    "C": "Table II C: B reversed, starting with the initial sway of Table III "
    "(th5 = 15.5 deg, th5' = 18.5 deg/s, th6 = -11.5 deg, th6' = 21 deg/s), tf = 3.5 s "
    "(paper Section IV-C, Figs. 8-9).",
}


def maneuver(name: str, tf: Real[ArrayLike, ""] | None = None, dtype=None) -> Maneuver:
    """The paper's maneuver "A", "B" or "C" (Table II; C with Table III's sway).

    Args:
      name: "A", "B" or "C" (case-insensitive).
      tf: maneuver time [s]; default 3.5 s as in Table II.
      dtype: array dtype; default JAX's default float.

    Examples:
      >>> import jaxdp
      >>> m = jaxdp.maneuver("B")
      >>> float(m.tf)
      3.5
    """
    key = str(name).upper()
    if key not in _TABLE:
        raise SettingError("maneuver", f"maneuver must be one of {sorted(_TABLE)}, got {name!r}")
    q0, qf, sway0 = _TABLE[key]
    tf = 3.5 if tf is None else tf
    arr = lambda v: jnp.asarray(v, dtype=dtype)
    return Maneuver(arr(q0), arr(qf), arr(tf), arr(sway0))


def initial_state(m: Maneuver) -> Float[Array, "*batch 12"]:
    """The state x_i of eq. 26: start joints at rest plus the initial sway, shape (..., 12).

    Examples:
      >>> import jax.numpy as jnp, jaxdp
      >>> from jaxdp.model.maneuvers import initial_state
      >>> [round(float(v), 1) for v in jnp.degrees(initial_state(jaxdp.maneuver("C"))[8:])]
      [15.5, 18.5, -11.5, 21.0]
    """
    return state.make_state(m.q0, jnp.zeros_like(m.q0), m.sway0)


def goal_state(m: Maneuver) -> Float[Array, "*batch 12"]:
    """The desired final state x_f of eq. 25: goal joints, all rates and sway zero, (..., 12)."""
    zero = jnp.zeros_like(m.qf)
    return state.make_state(m.qf, zero, zero)


def _first_bad(bad):
    """(case, component) of the first True in `bad` (..., k), case None for a single one."""
    flat = bad.reshape(-1, bad.shape[-1])
    case, j = (int(v[0]) for v in np.nonzero(flat))
    return (case if bad.ndim > 1 else None), j


def maneuver_violations(m: Maneuver, params: CraneParams = CraneParams(), xp=jnp) -> dict:
    """The rules of a physical maneuver, each as a mask, True where broken (non-finite values
    included): ``tf`` (> 0, shape the batch), ``q0`` and ``qf`` (within
    params.joint_lower .. joint_upper, one entry a joint: (..., 4)), ``sway0`` (th5, th6 within
    (-90, 90) deg and finite rates: (..., 2)). `xp`: jax.numpy (traced: jit, vmap; what
    `jaxdp.model.validity` uses) or numpy (`validate_maneuver`)."""
    q0, qf, tf, sway0 = (xp.asarray(v) for v in m)
    lo, hi = xp.asarray(params.joint_lower), xp.asarray(params.joint_upper)
    outside = lambda q: ~(xp.isfinite(q) & (q >= lo) & (q <= hi))
    angles, rates = sway0[..., [0, 2]], sway0[..., [1, 3]]
    return {
        "tf": ~(xp.isfinite(tf) & (tf > 0)),
        "q0": outside(q0),
        "qf": outside(qf),
        "sway0": ~(xp.isfinite(angles) & (xp.abs(angles) < math.pi / 2) & xp.isfinite(rates)),
    }


def validate_maneuver(m: Maneuver, params: CraneParams = CraneParams()) -> None:
    """Raise `SettingError` (a ValueError) naming the field if a concrete maneuver is invalid.

    Checks shapes (q0, qf, sway0 (..., 4) and tf (...) with the same leading axes), finiteness,
    tf > 0, start and goal joints within params.joint_lower .. params.joint_upper, and initial
    sway angles within (-90, 90) deg (the rules of `maneuver_violations`). Works on a single
    maneuver or a batch; for a batch the message names the first bad case.
    """
    q0, qf, tf, sway0 = (np.asarray(v, dtype=float) for v in m)
    for name, v in (("q0", q0), ("qf", qf), ("sway0", sway0)):
        if v.ndim < 1 or v.shape[-1] != 4:
            raise SettingError(name, f"{name} must have shape (..., 4), got {v.shape}")
    lead = q0.shape[:-1]
    for name, v, shape in (("qf", qf, lead + (4,)), ("sway0", sway0, lead + (4,)),
                           ("tf", tf, lead)):
        if v.shape != shape:
            raise SettingError(name, f"{name} must have shape {shape} (as q0 {q0.shape}), got "
                               f"{v.shape}")
    for name, v in (("q0", q0), ("qf", qf), ("tf", tf), ("sway0", sway0)):
        if not np.all(np.isfinite(v)):
            bad = ~np.isfinite(v if name != "tf" else v[..., None])
            case, _ = _first_bad(bad)
            if case is None:
                raise SettingError(name, f"{name} must be finite, got {shown(v)}")
            one = v.reshape(-1, *v.shape[len(lead):])[case]
            raise SettingError(name, f"{name} must be finite, got {shown(one)} (case {case})")
    # every value finite: the rules' masks now mark only what is out of range
    broken = maneuver_violations(Maneuver(q0, qf, tf, sway0), params, np)
    if np.any(broken["tf"]):
        bad = np.flatnonzero(broken["tf"].reshape(-1))[0]
        where = f" (case {int(bad)})" if tf.ndim else ""
        raise SettingError("tf", f"tf must be > 0 s, got {float(tf.reshape(-1)[bad])!r}{where}")
    lo, hi = np.asarray(params.joint_lower, float), np.asarray(params.joint_upper, float)
    for name, v in (("q0", q0), ("qf", qf)):
        bad = broken[name]
        if np.any(bad):
            case, j = _first_bad(bad)
            unit, scale = ("m", 1.0) if j == state.LINEAR_JOINT else ("deg", 1 / _DEG)
            value = v.reshape(-1, 4)[case or 0, j] * scale
            where = "" if case is None else f" (case {case})"
            raise SettingError(
                name, f"{name}[{state.JOINT_NAMES[j]}] = {value:.6g} {unit}{where} is outside the "
                f"crane's range [{lo[j] * scale:.6g}, {hi[j] * scale:.6g}] {unit}")
    angles = sway0[..., [0, 2]]
    bad = broken["sway0"]
    if np.any(bad):
        case, j = _first_bad(bad)
        where = "" if case is None else f" (case {case})"
        value = angles.reshape(-1, 2)[case or 0, j] / _DEG
        raise SettingError("sway0", f"sway0[{state.SWAY_NAMES[j]}] = {value:.6g} deg{where} must "
                           "lie within (-90, 90) deg")
