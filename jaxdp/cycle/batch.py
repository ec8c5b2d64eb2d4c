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

Chunks and resuming. Both stages run chunk by chunk on the batching engine
(`jaxdp.batching.map_chunks`, host work on each chunk's cases). The paths' stage comes first
for every case, since the check needs the batch's longest tf; it records each case's poses
and path exactly (JSON, floats by repr), so that the plans' stage times the path again
(NumPy) and never plans a path twice. With a folder each finished chunk of each stage is kept
in a `jaxdp.batching.ChunkStore` (``paths/``, ``plans/``) under the run's identity (a hash of
the cases, the site, the crane, the settings and the chunking): a run interrupted anywhere
and started again with the same arguments reads the valid chunks back and computes the rest,
giving the same batch as a run never interrupted, whatever the chunk size.

The execution (``evaluate="mujoco"``). Each finite plan is executed on the site in C MuJoCo,
as `jaxdp.simulator.simulate_on_site` executes one: the 60 Hz command (servo-aware by default)
computed on the machine without the site, the servos, the site's obstacles as collision
geometry and the crane's bodies as spheres of the path's radii, then 6 s of free swing after
the drop. The report's contacts, least clearance over every 1 ms physics step and residual
sway after tf become `CycleSimulation`. Each move runs alone, with its own duration: in MJX
every duration would compile again.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import numpy as np
from jaxtyping import Float

from .. import batching, validation
from ..limits import ACTUATORS, CONSTRAINT_NAMES, RESIDUAL_SWAY, SWAY, TERMINAL, SafetyBounds
from ..metrics import Check
from ..model.params import CraneParams
from ..planning.constrained import ALConfig
from .move import CycleMove, _plan_route, _point, _route, _settings
from .path import NoPathError, Path, PathConfig, time_parameterize
from .site import BodyRadii, Site, validate_site

__all__ = ["PICK_HEIGHT", "DROP_HEIGHT", "LOAD_FILL", "FAILURE_REASONS", "SIMULATORS", "STAGES",
           "CycleCases", "CycleSimulation", "CycleBatch", "random_cycles", "plan_cycles",
           "summarize_cycles"]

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


#: The simulators `plan_cycles` executes its moves in (each move alone, with its own duration).
SIMULATORS = ("mujoco",)

#: The stages of `plan_cycles`, in order, and the folders of their chunks.
STAGES = ("paths", "plans")


class CycleCases(NamedTuple):
    """Pick and drop points of n moves, the payload's centre in F_0 [m].

    Attributes:
      pick: where each move starts, shape (n, 3).
      drop: where each move ends, shape (n, 3).
    """

    pick: Float[np.ndarray, "n 3"]
    drop: Float[np.ndarray, "n 3"]


class CycleSimulation(NamedTuple):
    """Each case's plan executed on the site in C MuJoCo (`plan_cycles` with
    ``evaluate="mujoco"``: `jaxdp.simulator.simulate_on_site` of the plan's held inputs, its
    60 Hz command and the servos, the site as collision geometry), one entry per case. A case
    without a finite plan is not run: False, -1, NaN or "" there.

    Attributes:
      evaluated: the case's plan was executed, shape (n,).
      contact_steps: physics steps with a crane-site contact (`SiteReport.contact_steps`), (n,).
      collision_free: no contact, no overlap, not diverged (`SiteReport.collision_free`), (n,).
      min_clearance_m: the least distance of any crane sphere to any obstacle over every
        physics step, from MuJoCo's geometry [m], (n,).
      nearest: that pair as ``"body/obstacle"``, (n,) of str.
      residual_sway_deg: max |th5|, |th6| over the simulated t >= tf (the 6 s after the drop)
        [deg], (n,).
      diverged: MuJoCo reset the run or a state is not finite, (n,).
      seconds: the execution's wall time, command and replay included [s], (n,).
    """

    evaluated: np.ndarray
    contact_steps: np.ndarray
    collision_free: np.ndarray
    min_clearance_m: np.ndarray
    nearest: np.ndarray
    residual_sway_deg: np.ndarray
    diverged: np.ndarray
    seconds: np.ndarray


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
      simulation: the plans executed in MuJoCo (`CycleSimulation`), None without ``evaluate``.
      path_deviation: the largest distance of the plan's joints from the case's global path's
        polyline over the plan's N + 1 steps (`CycleMove.path_deviation`: Euclidean in joint
        space [rad, m]), measured for every planned case whichever variant planned it (with
        ``path_tol`` or ``waypoint_tol`` or neither), NaN where a case has no plan, shape (n,);
        None only in a batch built without it (`summarize_cycles` then leaves out its
        statistics).
      waypoint_error: with ``waypoint_tol``, the largest joint error at the global path's
        interior via-points (`CycleMove.waypoint_error` [rad, m]), NaN where a case has no
        plan or the batch was planned without ``waypoint_tol``, shape (n,); None only in a
        batch built without it.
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
    simulation: CycleSimulation | None = None
    path_deviation: np.ndarray | None = None
    waypoint_error: np.ndarray | None = None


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


def failure_reason(move: CycleMove) -> str:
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
    waypoint_tol: float | None = None,
    path_tol: float | None = None,
    evaluate: str | None = None,
    command: str = "servo-aware",
    chunk_size: int | None = None,
    folder: str | os.PathLike | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    progress_bar: bool = False,
) -> CycleBatch:
    """Plan every case of `cases` as `plan_cycle` plans one (the module's text: the host's
    stage for every case, then the constrained plans, one compiled program for the batch),
    chunk by chunk, optionally kept in `folder` and resumed from it, and optionally executed
    in MuJoCo.

    The settings are `plan_cycle`'s, the same for every case, checked before any work. A case
    that fails (a point out of reach or not clear, no path) is recorded with its reason; the
    batch goes on.

    Args:
      cases: the pick and drop points (`CycleCases`, (n, 3) each).
      site, params, payload_range, payload_samples: as `plan_cycle`'s.
      clearance, steps, tf, path_config, al, bounds: as `plan_cycle`'s.
      waypoint_tol: the waypoint-timed variant, as `plan_cycle`'s: every case's plan passes
        its own global path's interior via-points at its timed path's steps, each joint within
        this [rad, m], > 0 (part of the run's identity with `folder`); None (default): the path
        is each plan's reference and first guess only.
      path_tol: the path-following variant, as `plan_cycle`'s: every case's joints keep
        within this of its own global path's polyline at every step [rad, m], > 0 (part of
        the run's identity with `folder`); None (default): free to leave the path. With
        ``waypoint_tol`` as well, both hold.
      evaluate: "mujoco": execute each finite plan on the site in C MuJoCo
        (`jaxdp.simulator.simulate_on_site` on `params`, the path's body radii, a 6 s hold
        after tf; `CycleBatch.simulation`); None (default): not.
      command: with `evaluate`, the 60 Hz command (`jaxdp.simulator.COMMANDS`; default
        "servo-aware").
      chunk_size: cases a chunk, >= 1 (None: the whole batch in one chunk).
      folder: keep each finished chunk in this folder (``paths/`` and ``plans/``, one
        `jaxdp.batching.ChunkStore` a stage, each file written whole or not at all and
        recording the run's identity: the cases, the site, the crane, every setting and the
        chunking); the valid chunks already there are read instead of computed, so that a run
        interrupted at any point and called again with the same arguments resumes and gives
        the same batch. A chunk file that is damaged or another run's is named in a warning
        and computed again. None (default): nothing is written.
      progress: called as progress(done, total, text) after each case computed in each stage
        (total = 2 n: n routes, then n plans; None: silent).
      progress_bar: a progress bar over each stage's chunks on stderr
        (`jaxdp.batching.progress_bar`).

    Returns:
      `CycleBatch`: per-case arrays and the summary (with `folder`, its ``chunks`` entry says
      how many chunks of each stage were read back). Case i equals ``plan_cycle(site,
      cases.pick[i], cases.drop[i], ..., waypoint_tol=waypoint_tol, path_tol=path_tol,
      check=Check.with_step(1e-3, max(tf), steps))``, tf over the cases with a route, whatever
      the chunking (its `path_deviation` too).

    Examples:
      >>> from jaxdp.cycle import default_site, plan_cycles, random_cycles
      >>> site = default_site()
      >>> batch = plan_cycles(random_cycles(2, 0, site), site, steps=60)  # doctest: +SKIP
      >>> batch.summary["n"], batch.ok.shape  # doctest: +SKIP
      (2, (2,))
    """
    cases = _cases(cases)
    s = _settings(site, params, payload_range, payload_samples, clearance, steps, tf,
                  path_config, al, bounds, None, waypoint_tol, path_tol)
    n = len(cases.pick)
    if evaluate is not None:
        from ..simulator.feedforward import COMMANDS

        validation.choice("evaluate", evaluate, SIMULATORS)
        validation.choice("command", command, COMMANDS)
    chunk = n if chunk_size is None else validation.integer("chunk_size", chunk_size, 1)
    if folder is not None:
        folder = os.fspath(folder)
    tell = progress or (lambda done, total, text: None)
    run_id = _fingerprint(_RECORD, cases, site, params, s, evaluate,
                         None if evaluate is None else command, chunk)
    plan = batching.chunking(n, chunk)
    stores = {stage: None if folder is None else batching.ChunkStore(
        os.path.join(folder, stage), run_id=run_id) for stage in STAGES}
    kept = {stage: 0 if store is None else len(store.scan(plan))
            for stage, store in stores.items()}

    def chunked(work, stage):
        return batching.map_chunks(
            lambda index: index, np.arange(n), chunk_size=chunk,
            devices=jax.local_devices()[:1], progress=progress_bar, desc=f"cycles: {stage}",
            finish=lambda lo, hi, _: work(lo, hi), store=stores[stage])

    def route(lo, hi):
        return _routes(cases, range(lo, hi), site, params, s, lambda i, text: tell(
            i + 1, 2 * n, text))

    routes = chunked(route, "paths")
    tfs = routes["tf"][np.isfinite(routes["tf"])]
    check = Check.with_step(1e-3, float(tfs.max()), s.steps) if tfs.size else None
    simulate = None
    if evaluate is not None:
        from ..simulator.servo import servo_model
        from ..simulator.site_geometry import site_model

        simulate = (command, site_model(site, params, s.path_config.radii), servo_model(params))

    def plan_chunk(lo, hi):
        return _plans(cases, routes, range(lo, hi), site, params, s, check, simulate,
                      lambda i, text: tell(n + i + 1, 2 * n, text))

    out = chunked(plan_chunk, "plans")
    simulation = None if evaluate is None else CycleSimulation(
        **{name: out[f"sim_{name}"] for name in CycleSimulation._fields})
    batch = CycleBatch(
        cases=cases, **{name: out[name] for name in _PLANNED}, path_seconds=routes[
            "path_seconds"], summary={}, simulation=simulation)
    summary = summarize_cycles(batch)
    if folder is not None:
        summary["chunks"] = {
            "size": plan.size, "count": plan.count, "kept_paths": kept["paths"],
            "kept_plans": kept["plans"],
            "rejected": [os.path.join(stage, name) for stage, store in stores.items()
                         for name in store.rejected]}
    return batch._replace(summary=summary)


#: The version of what a chunk of `plan_cycles` holds (part of the run's identity): cycles-2
#: adds each plan's path_deviation, cycles-3 its waypoint_error, so older chunks are another
#: run's and planned again.
_RECORD = "cycles-3"

#: The per-case arrays of the plans' stage, with their value where a case has no plan.
_PLANNED = {"ok": False, "finite": False, "collision_free": False, "feasible": False,
            "min_clearance_m": math.nan, "tf": math.nan, "residual_sway_deg": math.nan,
            "path_deviation": math.nan, "waypoint_error": math.nan, "plan_seconds": math.nan,
            "seconds": math.nan, "reason": "", "detail": ""}

#: The per-case arrays of the execution in MuJoCo, with their value where a case is not run.
_SIMULATED = {"sim_evaluated": False, "sim_contact_steps": -1, "sim_collision_free": False,
              "sim_min_clearance_m": math.nan, "sim_nearest": "",
              "sim_residual_sway_deg": math.nan, "sim_diverged": False,
              "sim_seconds": math.nan}

#: The per-case arrays of the paths' stage (``route``: the poses and the path as JSON).
_ROUTED = {"route": "", "tf": math.nan, "path_seconds": math.nan, "route_seconds": math.nan,
           "reason": "", "detail": ""}


def _columns(rows: list[dict], schema: dict) -> dict[str, np.ndarray]:
    """Rows of values as arrays, one a key of `schema`, each of its default's type."""
    kind = lambda v: str if isinstance(v, str) else type(v)
    return {k: np.asarray([r[k] for r in rows], dtype=kind(v)) for k, v in schema.items()}


def _fingerprint(*values) -> str:
    """A hash of NamedTuples, tuples, arrays, numbers, strings and None, nested: the identity of
    what they determine (`jaxdp.batching.array_checksum` of their leaves, each named by its
    path through the fields), 16 hex digits."""

    def leaves(value, name):
        if hasattr(value, "_asdict"):
            items = value._asdict().items()
        elif isinstance(value, (tuple, list)):
            items = ((str(i), v) for i, v in enumerate(value))
        else:
            return {name: np.asarray("None" if value is None else value)}
        out = {}
        for key, v in items:
            out.update(leaves(v, f"{name}/{key}"))
        return out

    return batching.array_checksum(leaves(values, ""))[:16]


def _route_json(route) -> str:
    """The poses and the path of a route (`_route`) as JSON, exactly (floats by repr)."""
    q_pick, q_drop, path, _ = route
    plain = lambda v: np.asarray(v).tolist()
    return json.dumps({"q_pick": plain(q_pick), "q_drop": plain(q_drop),
                       "path": {k: plain(v) for k, v in path._asdict().items()}})


def _route_from_json(text: str, params: CraneParams, s) -> tuple:
    """The route of `_route_json`, timed again on the grid (the timing is NumPy, exact)."""
    d = json.loads(text)
    p = d["path"]
    path = Path(**{**p, "via_points": np.asarray(p["via_points"], float).reshape(-1, 4),
                   "edge_clearances": np.asarray(p["edge_clearances"], float)})
    return (np.asarray(d["q_pick"], float), np.asarray(d["q_drop"], float), path,
            time_parameterize(path, params, s.tf, s.steps))


def _routes(cases, index, site, params, s, tell) -> dict:
    """The host's stage (end poses, global path, timing) of the cases `index`: per-case arrays
    of `_ROUTED`."""
    rows = []
    for i in index:
        began = time.perf_counter()
        row = dict(_ROUTED)
        try:
            pick, drop = _point("pick", cases.pick[i]), _point("drop", cases.drop[i])
        except validation.SettingError as e:
            row.update(reason="invalid point", detail=e.message)
        else:
            try:
                r = _route(site, pick, drop, params, s, _quiet)
                row.update(route=_route_json(r), tf=float(r[3].tf),
                           path_seconds=float(r[2].seconds))
            except NoPathError as e:
                row.update(reason="no path", detail=e.path.reason,
                           path_seconds=float(e.path.seconds))
            except validation.SettingError as e:
                row.update(reason="out of reach" if "out of the crane's reach" in e.message
                           else "pose not clear", detail=e.message)
        row["route_seconds"] = time.perf_counter() - began
        rows.append(row)
        tell(i, f"case {i}: " + ("routed" if row["route"] else row["reason"]))
    return _columns(rows, _ROUTED)


def _plans(cases, routes, index, site, params, s, check, simulate, tell) -> dict:
    """The device's stage (the constrained plan, its judgement, with `simulate` its execution
    in MuJoCo) of the cases `index` along their `routes`: per-case arrays of `_PLANNED` (and
    `_SIMULATED`)."""
    rows = []
    for i in index:
        row = {**_PLANNED, **(_SIMULATED if simulate else {}),
               "reason": str(routes["reason"][i]), "detail": str(routes["detail"][i]),
               "seconds": float(routes["route_seconds"][i])}
        if routes["route"][i]:
            route = _route_from_json(str(routes["route"][i]), params, s)
            t0 = time.perf_counter()
            move = _plan_route(site, np.asarray(cases.pick[i]), np.asarray(cases.drop[i]),
                               params, s, route, check, _quiet, t0)
            row.update({k: getattr(move, k) for k in (
                "ok", "finite", "collision_free", "feasible", "min_clearance_m", "tf",
                "residual_sway_deg", "path_deviation", "waypoint_error", "plan_seconds")})
            row.update(seconds=row["seconds"] + time.perf_counter() - t0,
                       reason=failure_reason(move), detail="; ".join(move.reasons))
            if simulate and move.finite:
                row.update(_simulated(move, site, params, s, *simulate))
        rows.append(row)
        tell(i, f"case {i}: " + (row["reason"] or "ok"))
    return _columns(rows, {**_PLANNED, **(_SIMULATED if simulate else {})})


def _simulated(move: CycleMove, site, params, s, command, model, controller_model) -> dict:
    """`move`'s plan on the site in C MuJoCo (`simulate_on_site`): the `_SIMULATED` values."""
    from ..simulator.site_geometry import simulate_on_site

    t0 = time.perf_counter()
    r = simulate_on_site(np.asarray(move.constrained.plan.us), move.maneuver, site, params,
                         radii=s.path_config.radii, command=command, model=model,
                         controller_model=controller_model).report
    return {"sim_evaluated": True, "sim_contact_steps": int(r.contact_steps),
            "sim_collision_free": bool(r.collision_free),
            "sim_min_clearance_m": float(r.min_clearance_m),
            "sim_nearest": "/".join(r.nearest),
            "sim_residual_sway_deg": float(np.degrees(np.max(r.residual_sway))),
            "sim_diverged": bool(r.diverged), "sim_seconds": time.perf_counter() - t0}


def _quiet(text: str) -> None:
    pass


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
    its 5th percentile, which 95 % of the cases keep), residual_sway_deg (the largest) and
    path_deviation [rad, m] (the largest; left out where the batch has none) and, planned with
    waypoint_tol, waypoint_error [rad, m] (the largest), over the ok cases
    (``ok_*``) and over every finite case (``all_*``: a failed plan's figures are not hidden);
    seconds per case. With a `CycleSimulation`, the execution in MuJoCo over the
    cases run (``sim_*``): how many, how many collision-free, with a contact, diverged, ok and
    collision-free in MuJoCo too, the most contact steps of a case, p50/p95/worst of the least
    clearance and of the residual sway (as above), and seconds per case."""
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
        if batch.path_deviation is not None:
            out[prefix + "path_deviation"] = _stats(
                np.asarray(batch.path_deviation)[keep], np.max)
        errors = None if batch.waypoint_error is None else np.asarray(batch.waypoint_error)
        if errors is not None and np.any(np.isfinite(errors)):  # planned with waypoint_tol
            out[prefix + "waypoint_error"] = _stats(errors[keep], np.max)
    plan = batch.plan_seconds[planned]
    out["seconds_per_case"] = float(np.mean(batch.seconds)) if ok.size else None
    out["plan_seconds_first"] = float(plan[0]) if plan.size else None
    out["plan_seconds_after_first"] = float(np.mean(plan[1:])) if plan.size > 1 else None
    out["path_seconds_mean"] = (float(np.nanmean(batch.path_seconds))
                                if np.any(np.isfinite(batch.path_seconds)) else None)
    out["seconds"] = float(np.sum(batch.seconds))
    sim = batch.simulation
    if sim is not None:
        ran = np.asarray(sim.evaluated, bool)
        free = np.asarray(sim.collision_free, bool) & ran
        clearance, sway = np.asarray(sim.min_clearance_m), np.asarray(sim.residual_sway_deg)
        out.update({
            "sim_evaluated": int(ran.sum()),
            "sim_collision_free": int(free.sum()),
            "sim_contact_cases": int(np.sum(ran & (np.asarray(sim.contact_steps) > 0))),
            "sim_diverged": int(np.sum(ran & np.asarray(sim.diverged, bool))),
            "sim_ok_and_collision_free": int(np.sum(ok & free)),
            "sim_contact_steps_worst": int(np.max(sim.contact_steps[ran])) if ran.any() else None,
            "sim_min_clearance_m": _stats(clearance[ran & np.isfinite(clearance)], np.min),
            "sim_residual_sway_deg": _stats(sway[ran & np.isfinite(sway)], np.max),
            "sim_seconds_per_case": float(np.mean(sim.seconds[ran])) if ran.any() else None,
        })
    return out
