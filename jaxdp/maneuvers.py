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

from .crane.params import JOINT_NAMES, CraneParams

__all__ = ["Maneuver", "maneuver", "MANEUVERS", "initial_state", "goal_state", "validate_maneuver"]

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

    q0: jnp.ndarray
    qf: jnp.ndarray
    tf: jnp.ndarray
    sway0: jnp.ndarray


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


def maneuver(name: str, tf: float | None = None, dtype=None) -> Maneuver:
    """The paper's maneuver "A", "B" or "C" (Table II; C with Table III's sway).

    Args:
      name: "A", "B" or "C" (case-insensitive).
      tf: maneuver time [s]; default 3.5 s as in Table II.
      dtype: array dtype; default JAX's default float.

    >>> import jaxdp
    >>> m = jaxdp.maneuver("B")
    >>> float(m.tf)
    3.5
    """
    key = str(name).upper()
    if key not in _TABLE:
        raise ValueError(f"maneuver must be one of {sorted(_TABLE)}, got {name!r}")
    q0, qf, sway0 = _TABLE[key]
    tf = 3.5 if tf is None else tf
    arr = lambda v: jnp.asarray(v, dtype=dtype)
    return Maneuver(arr(q0), arr(qf), arr(tf), arr(sway0))


def initial_state(m: Maneuver):
    """The state x_i of eq. 26: start joints at rest plus the initial sway, shape (12,)."""
    q0, s = m.q0, m.sway0
    zero = jnp.zeros_like(q0)
    joints = jnp.stack([q0, zero], axis=-1).reshape(q0.shape[:-1] + (8,))
    return jnp.concatenate([joints, s], axis=-1)


def goal_state(m: Maneuver):
    """The desired final state x_f of eq. 25: goal joints, all rates and sway zero, shape (12,)."""
    qf = m.qf
    zero = jnp.zeros_like(qf)
    joints = jnp.stack([qf, zero], axis=-1).reshape(qf.shape[:-1] + (8,))
    return jnp.concatenate([joints, jnp.zeros(qf.shape[:-1] + (4,), qf.dtype)], axis=-1)


def validate_maneuver(m: Maneuver, params: CraneParams = CraneParams()) -> None:
    """Raise ValueError naming the parameter if a (concrete) maneuver is out of range.

    Checks shapes, finiteness, tf > 0, and that start and goal joints lie within
    params.joint_lower .. params.joint_upper. Works on a single maneuver or a batch.
    """
    q0, qf, tf, sway0 = (np.asarray(v, dtype=float) for v in m)
    for name, v, n in (("q0", q0, 4), ("qf", qf, 4), ("sway0", sway0, 4)):
        if v.shape[-1:] != (n,):
            raise ValueError(f"{name} must have shape (..., {n}), got {v.shape}")
    for name, v in (("q0", q0), ("qf", qf), ("tf", tf), ("sway0", sway0)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite, got {v}")
    if np.any(tf <= 0):
        raise ValueError(f"tf must be > 0 s, got {tf}")
    lo, hi = np.asarray(params.joint_lower, float), np.asarray(params.joint_upper, float)
    for name, v in (("q0", q0), ("qf", qf)):
        bad = (v < lo) | (v > hi)
        if np.any(bad):
            j = int(np.nonzero(bad.reshape(-1, 4).any(axis=0))[0][0])
            unit, scale = ("m", 1.0) if j == 3 else ("deg", 1 / _DEG)
            vals = v.reshape(-1, 4)[:, j] * scale
            raise ValueError(
                f"{name}[{JOINT_NAMES[j]}] = {vals.tolist()} {unit} is outside the crane's range "
                f"[{lo[j] * scale:.4g}, {hi[j] * scale:.4g}] {unit}"
            )
