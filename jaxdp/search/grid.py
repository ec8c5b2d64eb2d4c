"""Brute force: the minimum tf by planning and judging every case at every point of a grid.

`tf_grid` plans and judges every case at every point of a grid (per-case geometric grids
over the search interval, `default_grid`, spacing 0.25 % by default) with the same true
metrics as the search (`jaxdp.search.tf.tf_constraints`); the grid's minimum is its smallest
feasible point, and `tf_min_connected` the smallest point from which every larger one is
feasible (`grid_minimum`). Feasibility in tf can be non-monotone (LNT's residual sway
oscillates with tf); the search finds a boundary (feasible tf_min with an infeasible tf just
below), which is the grid's minimum unless a feasible island lies below it. It verifies the
search (`experiments/tf_search_vs_grid.py`); on a GPU, where a grid call plans every point at
the depth of one plan, it can also be the faster of the two.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float, Int

from .. import batching, validation
from ..fleet.scenarios import Scenarios, validate_scenarios
from ..limits import SafetyBounds, validate_limits
from ..model.params import CraneParams
from ..planning.planner import PlannerConfig
from ..validation import SettingError
from .tf import TFSearchSettings, search_check, tf_constraints, time_bounds

__all__ = ["GridResult", "tf_grid", "default_grid", "grid_minimum"]


class GridResult(NamedTuple):
    """A brute-force sweep over tf (NumPy arrays, leading axis B).

    Attributes:
      tf: the grid, shape (B, G) [s].
      violation: max normalized constraint of the plan at each point, the joint ranges'
        included (`LimitReport.violation`; inf if not finite),
        shape (B, G); feasible: violation <= 0, shape (B, G).
      constraints: every normalized constraint, shape (B, G, 13) (`CONSTRAINT_NAMES`).
      tf_min: the smallest feasible grid point (NaN if none), shape (B,).
      tf_min_connected: the smallest grid point from which every larger grid point is
        feasible (NaN if the last one is not), shape (B,).
      index: grid index of tf_min (-1 if none), shape (B,).
    """

    tf: Float[np.ndarray, "B G"]
    violation: Float[np.ndarray, "B G"]
    feasible: Bool[np.ndarray, "B G"]
    constraints: Float[np.ndarray, "B G 13"]
    tf_min: Float[np.ndarray, " B"]
    tf_min_connected: Float[np.ndarray, " B"]
    index: Int[np.ndarray, " B"]




@functools.partial(jax.jit, static_argnames=("config", "bounds", "check"))
def _grid_chunk(m, mass, tfs, params, config, bounds, check):
    def point(mi, wi, tf):
        rep, _ = tf_constraints(tf, mi, params._replace(m=wi), config, bounds, check)
        return rep.violation, rep.constraints

    per_case = lambda mi, wi, ti: jax.vmap(lambda t: point(mi, wi, t))(ti)
    return jax.vmap(per_case)(m, mass, tfs)


def default_grid(
    scenarios: Scenarios,
    params: CraneParams = CraneParams(),
    settings: TFSearchSettings = TFSearchSettings(),
    spacing: float = 0.0025,
) -> Float[np.ndarray, "B G"]:
    """Per-case geometric grids over each case's search interval, shape (B, G).

    Each row runs from `TimeBounds.lower` to `TimeBounds.upper` with G points, G the
    smallest count that keeps every row's ratio of neighbours at most 1 + spacing.
    """
    validation.number("spacing", spacing, above=0)
    tb = time_bounds(scenarios.maneuver, params, settings)
    lo, hi = np.asarray(tb.lower, float), np.asarray(tb.upper, float)
    g = int(np.ceil(np.max(np.log(hi / lo)) / math.log1p(spacing))) + 1
    r = np.linspace(0.0, 1.0, g)
    return np.exp(np.log(lo)[:, None] + np.log(hi / lo)[:, None] * r[None, :])


def grid_minimum(tf, feasible):
    """The grid's minimum feasible tf per case (see `GridResult`).

    Args:
      tf: grid, shape (B, G), increasing along G; feasible: shape (B, G) bool.

    Returns:
      (tf_min, tf_min_connected, index): the smallest feasible point, the smallest point
      from which all larger points are feasible, and the index of tf_min; shape (B,) each.
    """
    tf, feasible = np.asarray(tf, float), np.asarray(feasible, bool)
    any_ = feasible.any(axis=1)
    index = np.where(any_, np.argmax(feasible, axis=1), -1)
    tf_min = np.where(any_, np.take_along_axis(tf, np.maximum(index, 0)[:, None], 1)[:, 0], np.nan)
    # connected: after the last infeasible point
    g = tf.shape[1]
    last_bad = np.where((~feasible).any(axis=1), g - 1 - np.argmax((~feasible)[:, ::-1], axis=1),
                        -1)
    conn_idx = last_bad + 1
    ok = conn_idx < g
    tf_conn = np.where(ok, np.take_along_axis(tf, np.minimum(conn_idx, g - 1)[:, None], 1)[:, 0],
                       np.nan)
    return tf_min, tf_conn, index


def tf_grid(
    scenarios: Scenarios,
    tfs,
    config: PlannerConfig = PlannerConfig(),
    bounds: SafetyBounds = SafetyBounds(),
    params: CraneParams = CraneParams(),
    *,
    chunk_size: int = 8,
    progress: bool = True,
    check_dt: float = 1e-3,
    devices=None,
) -> GridResult:
    """Brute force: plan and judge every case at every grid tf (batched, in chunks of cases).

    Args:
      scenarios: the batch (B cases; each case's tf is ignored).
      tfs: the grid, shape (G,) (the same for every case) or (B, G), increasing [s].
      config: planner settings (static); bounds: sway and goal bounds (static).
      params: the crane (limits; m replaced per case).
      chunk_size: cases per compiled call (each call plans chunk_size * G maneuvers).
      progress: a tqdm progress bar over chunks on stderr.
      check_dt: the true-metric check's step bound [s], as for `search_tf_batch`.
      devices: devices to spread each chunk over (default all local devices).

    Returns:
      `GridResult` (NumPy arrays).
    """
    config = PlannerConfig(*config).validate()
    bounds = SafetyBounds(*bounds).validate()
    validate_scenarios(scenarios, params, with_tf=False)
    validate_limits(params)
    b = scenarios.size
    tfs = np.asarray(tfs, float)
    if tfs.ndim == 1:
        tfs = np.broadcast_to(tfs, (b, tfs.shape[0]))
    if tfs.ndim != 2 or tfs.shape[0] != b or tfs.shape[1] < 1:
        raise SettingError("tfs", f"tfs must have shape (G,) or ({b}, G), got {np.shape(tfs)}")
    if not (np.all(np.isfinite(tfs)) and np.all(tfs > 0)):
        raise SettingError("tfs", "tfs must be finite and > 0 s")
    if np.any(np.diff(tfs, axis=1) <= 0):
        raise SettingError("tfs", "tfs must increase along each row")
    check = search_check(config, float(tfs.max()), check_dt)
    dtype = np.asarray(scenarios.maneuver.q0).dtype
    cases = Scenarios(scenarios.maneuver._replace(tf=jnp.asarray(tfs, dtype)),
                      scenarios.payload_mass)
    fn = lambda sc: _grid_chunk(sc.maneuver._replace(tf=None), sc.payload_mass, sc.maneuver.tf,
                                params, config, bounds, check)
    viol, cons = batching.map_chunks(fn, cases, chunk_size=chunk_size, devices=devices,
                                     progress=progress, desc=f"tf grid ({tfs.shape[1]} points)")
    feasible = viol <= 0
    tf_min, tf_conn, index = grid_minimum(tfs, feasible)
    return GridResult(tfs, viol, feasible, cons, tf_min, tf_conn, index)


