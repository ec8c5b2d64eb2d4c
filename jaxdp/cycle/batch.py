"""Many moves of the work cycle: seeded random picks and drops, planned as a batch.

The cases (`random_cycles`). A work cycle carries logs from a pile to the load space. A case's
pick is a point on top of one of the site's log piles: a pile drawn uniformly, a point drawn
uniformly on its top face (inset by the payload's radius from its edges where the face is
large enough, so that the bundle is over the pile), the payload's centre `PICK_HEIGHT` above
the top. Its drop is a slot in the load space: x_0 uniform between the first and the last
stake pair, y_0 uniform across the bunk between the stakes (inset from them by the stake's and
the payload's radii and the path's margin), and the payload's centre `DROP_HEIGHT` above the
load already in the bunk, whose height above the bunk floor is uniform in [0,
`LOAD_FILL` x the stakes' height]. The load is a height only: it is not an obstacle of the
site. Case i is drawn from its own stream, `numpy.random.default_rng((seed, i))`: a seed gives
the same cases on every machine, and the first cases of a longer batch are those of a shorter.

The plans (`plan_cycles`). Each case is `jaxdp.cycle.plan_cycle`'s move in two stages: first,
on the host and for every case, the end poses, the global path and its timing (NumPy); then,
for every case that has a route, the constrained plan and its judgement. The constrained
plan's shapes are those of its N-step grid, not of the path (the timed path enters as held
inputs (N, 4), whatever its number of segments), so every case with the same settings runs
one compiled `jaxdp.plan_constrained`. The judgement's check (`jaxdp.Check`) is static and its
RK4 substeps follow tf / N, so the batch judges every case with the check of its longest tf
(steps of at most 1 ms for every case): one compilation for the batch, where each case's own
tf would compile it again for nearly every case. A case whose pick or drop is out of reach or
not clear of the site, or that has no path, is recorded as failed with its reason; the others
go on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from jaxtyping import Float

from .. import validation
from ..limits import ACTUATORS, CONSTRAINT_NAMES, RESIDUAL_SWAY, SWAY, TERMINAL, SafetyBounds
from ..metrics import Check
from ..model.params import CraneParams
from ..planning.constrained import ALConfig
from .move import CycleMove, _plan_route, _point, _route, _settings
from .path import NoPathError, PathConfig
from .site import BodyRadii, Site, validate_site

__all__ = ["PICK_HEIGHT", "DROP_HEIGHT", "LOAD_FILL", "FAILURE_REASONS", "CycleCases",
           "CycleBatch", "random_cycles", "plan_cycles", "summarize_cycles"]

#: The payload's centre above the top of the pile at a pick [m]: clear of it by the
#: payload's radius (0.45 m) and the path's default margin (0.2 m), with 5 cm to spare.
PICK_HEIGHT = 0.7

#: The payload's centre above the load already in the bunk at a drop [m] (as `PICK_HEIGHT`).
DROP_HEIGHT = 0.7

#: The load already in the bunk is at most this fraction of the stakes' height.
LOAD_FILL = 0.6

#: Why a case is not ok, in the order they are checked (a case counts under its first).
FAILURE_REASONS = (
    "invalid point",          # a pick or drop that is not 3 finite numbers
    "out of reach",           # no pose hangs the payload there within the joint ranges
    "pose not clear",         # every pose that hangs it there is too near the site
    "no path",                # the global path's planner found none
    "not finite",             # the plan or its judgement
    "collision",              # a body inside an obstacle at a step of the plan
    "infeasible",             # the constrained plan missed its constraints
    "limits exceeded",        # the actuator limits
    "residual sway above tolerance",
    "sway above max_sway_deg",
    "goal missed",
)


class CycleCases(NamedTuple):
    """Pick and drop points of n moves, the payload's centre in F_0 [m].

    Attributes:
      pick: where each move starts, shape (n, 3).
      drop: where each move ends, shape (n, 3).
    """

    pick: Float[np.ndarray, "n 3"]
    drop: Float[np.ndarray, "n 3"]


class CycleBatch(NamedTuple):
    """The moves of `plan_cycles`, one entry per case (NumPy; NaN where a case has no plan).

    Attributes:
      cases: the cases planned (`CycleCases`).
      ok: the move is ok (`CycleMove.ok`), shape (n,).
      finite, collision_free, feasible: as `CycleMove`'s, False without a plan, shape (n,).
      min_clearance_m: the least distance of any body to any obstacle over the plan [m], (n,).
      tf: the move's duration [s], (n,).
      residual_sway_deg: the largest residual sway over the payloads judged [deg], (n,).
      plan_seconds: the constrained planning's wall time [s] (compilation in the first), (n,).
      path_seconds: the global path's planning time [s], (n,).
      seconds: the case's wall time, both stages [s], (n,).
      reason: the first of `FAILURE_REASONS` that applies, "" when ok, shape (n,) of str.
      detail: the whole account of why not (the error's message or `CycleMove.reasons`), "" when
        ok, shape (n,) of str.
      summary: `summarize_cycles` of the batch (a dict).
    """

    cases: CycleCases
    ok: np.ndarray
    finite: np.ndarray
    collision_free: np.ndarray
    feasible: np.ndarray
    min_clearance_m: np.ndarray
    tf: np.ndarray
    residual_sway_deg: np.ndarray
    plan_seconds: np.ndarray
    path_seconds: np.ndarray
    seconds: np.ndarray
    reason: np.ndarray
    detail: np.ndarray
    summary: dict


def random_cycles(n: int, seed: int, site: Site, params: CraneParams = CraneParams(),
                  *, margin: float = 0.2, radii: BodyRadii = BodyRadii()) -> CycleCases:
    """`n` seeded random work-cycle moves on `site` (the module's text: a pick on top of a
    pile, a drop in a slot of the load space).

    Args:
      n: number of cases, >= 1.
      seed: the draw's seed, >= 0 (`numpy.random.default_rng`).
      site: one `Site` with at least one pile.
      params: the crane; its geometry is not needed for the draw (the points are checked
        against its reach by `plan_cycles`).
      margin: the path's margin [m] (`PathConfig.margin`) the drop keeps from the stakes.
      radii: the bodies' spheres; the payload's radius insets the points.

    Returns:
      `CycleCases` of float64 points (n, 3).

    Examples:
      >>> from jaxdp.cycle import default_site, random_cycles
      >>> cases = random_cycles(3, seed=0, site=default_site())
      >>> cases.pick.shape, cases.drop.shape
      ((3, 3), (3, 3))
    """
    del params  # the draw is the site's; reach is judged when the cases are planned
    n = validation.integer("n", n, 1)
    seed = validation.integer("seed", seed, 0)
    margin = validation.number("margin", margin, at_least=0, unit="m")
    validate_site(site)
    f = lambda v: np.asarray(v, dtype=np.float64)
    centre, half, yaw = f(site.piles.center), f(site.piles.half_size), f(site.piles.yaw)
    if np.ndim(site.ground_z) or centre.shape[0] == 0:
        raise validation.SettingError("site", "site must be one site with at least one pile "
                                      "(piles.center (p, 3), p >= 1) to draw picks on")
    r = float(radii.payload)
    ls = site.load_space
    x_lo, x_hi = float(np.min(f(ls.stake_x))), float(np.max(f(ls.stake_x)))
    y_half = max(float(ls.half_width) - float(ls.stake_radius) - r - margin, 0.0)
    pick, drop = np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):  # case i from its own stream: the same whatever n
        rng = np.random.default_rng((seed, i))
        k = int(rng.integers(0, centre.shape[0]))
        inset = np.minimum(r, 0.5 * half[k, :2])  # a small pile: its middle half
        u, v = rng.uniform(-1.0, 1.0, size=2) * (half[k, :2] - inset)
        c, s = np.cos(yaw[k]), np.sin(yaw[k])
        pick[i] = (centre[k, 0] + c * u - s * v, centre[k, 1] + s * u + c * v,
                   centre[k, 2] + half[k, 2] + PICK_HEIGHT)
        load = rng.uniform(0.0, LOAD_FILL * float(ls.stake_height))
        drop[i] = (rng.uniform(x_lo, x_hi), rng.uniform(-y_half, y_half),
                   float(ls.floor_z) + load + DROP_HEIGHT)
    return CycleCases(pick, drop)


def _cases(cases) -> CycleCases:
    """`cases` as float64 arrays (n, 3), n >= 1, else `SettingError` named ``cases``."""
    try:
        pick, drop = (np.asarray(v, dtype=np.float64) for v in cases)
    except (TypeError, ValueError):
        raise validation.SettingError("cases", "cases must be a CycleCases of pick and drop "
                                      "points (n, 3)") from None
    if pick.ndim != 2 or pick.shape[1:] != (3,) or pick.shape != drop.shape or not len(pick):
        raise validation.SettingError("cases", f"cases.pick and cases.drop must both have "
                                      f"shape (n, 3), n >= 1, got {pick.shape}, {drop.shape}")
    return CycleCases(pick, drop)


def _first_reason(move: CycleMove) -> str:
    """The first of `FAILURE_REASONS` a planned move has, "" when ok."""
    if move.ok:
        return ""
    if not move.finite:
        return "not finite"
    if not move.collision_free:
        return "collision"
    if not move.feasible:
        return "infeasible"
    missed = [n for n, v in zip(CONSTRAINT_NAMES, move.constraints) if not v <= 0]
    for group, reason in ((ACTUATORS, "limits exceeded"),
                          (RESIDUAL_SWAY, "residual sway above tolerance"),
                          (SWAY, "sway above max_sway_deg"), (TERMINAL, "goal missed")):
        if set(missed) & set(CONSTRAINT_NAMES[group]):
            return reason
    return "not finite"


def plan_cycles(
    cases: CycleCases,
    site: Site,
    params: CraneParams = CraneParams(),
    *,
    payload_range: Sequence[float] | None = None,
    payload_samples: int = 5,
    clearance: float = 0.05,
    steps: int = 350,
    tf: float | None = None,
    path_config: PathConfig = PathConfig(),
    al: ALConfig = ALConfig(),
    bounds: SafetyBounds = SafetyBounds(),
    progress: Callable[[int, int, str], None] | None = None,
) -> CycleBatch:
    """Plan every case of `cases` as `plan_cycle` plans one (the module's text: the host's
    stage for every case, then the constrained plans, one compiled program for the batch).

    The settings are `plan_cycle`'s, the same for every case, checked before any work. A case
    that fails (a point out of reach or not clear, no path) is recorded with its reason; the
    batch goes on.

    Args:
      cases: the pick and drop points (`CycleCases`, (n, 3) each).
      site, params, payload_range, payload_samples: as `plan_cycle`'s.
      clearance, steps, tf, path_config, al, bounds: as `plan_cycle`'s.
      progress: called as progress(done, total, text) after each case of each stage (total =
        2 n: n routes, then n plans; None: silent).

    Returns:
      `CycleBatch`: per-case arrays and the summary. Case i equals ``plan_cycle(site,
      cases.pick[i], cases.drop[i], ..., check=Check.with_step(1e-3, max(tf), steps))``,
      tf over the cases with a route.

    Examples:
      >>> from jaxdp.cycle import default_site, plan_cycles, random_cycles
      >>> site = default_site()
      >>> batch = plan_cycles(random_cycles(2, 0, site), site, steps=60)  # doctest: +SKIP
      >>> batch.summary["n"], batch.ok.shape  # doctest: +SKIP
      (2, (2,))
    """
    cases = _cases(cases)
    s = _settings(site, params, payload_range, payload_samples, clearance, steps, tf,
                  path_config, al, bounds, None)
    tell = progress or (lambda done, total, text: None)
    n = len(cases.pick)
    quiet = lambda text: None
    reason, detail = np.full(n, "", dtype=object), np.full(n, "", dtype=object)
    routes, began = [None] * n, np.zeros(n)
    path_seconds, seconds = np.full(n, math.nan), np.full(n, math.nan)
    for i in range(n):
        began[i] = time.perf_counter()
        try:
            pick, drop = _point("pick", cases.pick[i]), _point("drop", cases.drop[i])
        except validation.SettingError as e:
            reason[i], detail[i] = "invalid point", e.message
        else:
            try:
                routes[i] = (pick, drop, _route(site, pick, drop, params, s, quiet))
                path_seconds[i] = routes[i][2][2].seconds
            except NoPathError as e:
                reason[i], detail[i] = "no path", e.path.reason
                path_seconds[i] = e.path.seconds
            except validation.SettingError as e:
                reason[i] = "out of reach" if "out of the crane's reach" in e.message else (
                    "pose not clear")
                detail[i] = e.message
        seconds[i] = time.perf_counter() - began[i]
        tell(i + 1, 2 * n, f"case {i}: " + ("routed" if routes[i] else reason[i]))
    tfs = [r[2][3].tf for r in routes if r is not None]
    check = Check.with_step(1e-3, max(tfs), s.steps) if tfs else None
    moves = [None] * n
    for i, r in enumerate(routes):
        if r is not None:
            t0 = time.perf_counter()
            moves[i] = _plan_route(site, r[0], r[1], params, s, r[2], check, quiet,
                                   began[i])
            seconds[i] += time.perf_counter() - t0
            reason[i] = _first_reason(moves[i])
            detail[i] = "; ".join(moves[i].reasons)
        tell(n + i + 1, 2 * n, f"case {i}: " + (reason[i] or "ok"))
    field = lambda name, empty: np.array([empty if m is None else getattr(m, name)
                                          for m in moves])
    batch = CycleBatch(
        cases=cases, ok=field("ok", False), finite=field("finite", False),
        collision_free=field("collision_free", False), feasible=field("feasible", False),
        min_clearance_m=field("min_clearance_m", math.nan).astype(float),
        tf=field("tf", math.nan).astype(float),
        residual_sway_deg=field("residual_sway_deg", math.nan).astype(float),
        plan_seconds=field("plan_seconds", math.nan).astype(float), path_seconds=path_seconds,
        seconds=seconds, reason=reason.astype(str), detail=detail.astype(str), summary={})
    return batch._replace(summary=summarize_cycles(batch))


def _stats(values, worst) -> dict:
    """p50, p95 and the worst of `values` (`worst`: np.max where larger is worse, np.min where
    smaller is), p95 from the bad side (95 % of the values are at least as good), None when
    empty."""
    values = np.asarray(values, float)
    if not values.size:
        return {"p50": None, "p95": None, "worst": None}
    tail = 95 if worst is np.max else 5
    return {"p50": float(np.percentile(values, 50)),
            "p95": float(np.percentile(values, tail)), "worst": float(worst(values))}


def summarize_cycles(batch: CycleBatch) -> dict:
    """Counts, failures by reason (`FAILURE_REASONS`) and the first 20 failed cases, and
    p50/p95/worst of tf [s] (worst: the longest), min_clearance_m [m] (worst: the least; p95:
    its 5th percentile, which 95 % of the cases keep) and residual_sway_deg (the largest), over
    the ok cases (``ok_*``) and over every finite case (``all_*``: a failed plan's figures are
    not hidden); seconds per case."""
    ok, finite = np.asarray(batch.ok, bool), np.asarray(batch.finite, bool)
    planned = np.isfinite(batch.plan_seconds)
    out = {
        "n": int(ok.size),
        "ok": int(ok.sum()),
        "failures": int((~ok).sum()),
        "planned": int(planned.sum()),
        "finite": int(finite.sum()),
        "collision_free": int(np.sum(batch.collision_free)),
        "feasible": int(np.sum(batch.feasible)),
        "failure_reasons": {r: int(np.sum(batch.reason == r)) for r in FAILURE_REASONS},
        "failed_cases": [int(i) for i in np.flatnonzero(~ok)[:20]],
    }
    for prefix, keep in (("ok_", ok), ("all_", finite)):
        out[prefix + "tf_s"] = _stats(batch.tf[keep], np.max)
        out[prefix + "min_clearance_m"] = _stats(batch.min_clearance_m[keep], np.min)
        out[prefix + "residual_sway_deg"] = _stats(batch.residual_sway_deg[keep], np.max)
    plan = batch.plan_seconds[planned]
    out["seconds_per_case"] = float(np.mean(batch.seconds)) if ok.size else None
    out["plan_seconds_first"] = float(plan[0]) if plan.size else None
    out["plan_seconds_after_first"] = float(np.mean(plan[1:])) if plan.size > 1 else None
    out["path_seconds_mean"] = (float(np.nanmean(batch.path_seconds))
                                if np.any(np.isfinite(batch.path_seconds)) else None)
    out["seconds"] = float(np.sum(batch.seconds))
    return out
