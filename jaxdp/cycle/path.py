"""A global path: a collision-free path in joint space from a pick pose to a drop pose.

The envelope. The crane's bodies are the spheres of `jaxdp.cycle.site` at the boom tip
(eqs. 1-3) and at the grapple's point masses m0 and m (eqs. 4-9). A pose q = (th1, th2, th3,
d4) is *clear* when, with the grapple hanging still (th5 = th6 = 0, the state of eq. 23 with
every rate zero: `hanging_state`), every body clears every obstacle by `margin` metres. The
margin stands for the sway the motion causes, which the path does not model: a sway angle
theta moves the payload sideways by (l1 + l2) sin(theta) from where it hangs (eqs. 4-6). The
default, `DEFAULT_MARGIN` = 0.2 m, is (l1 + l2) sin(11 deg) with the crane's l1 + l2 = 1.05 m
(Table I): it covers the payload's excursion in moves whose sway stays below 11 deg, which is
what the anti-sway planning along the path (the paper's DP, with the sway bounded) is to
keep; the paper's quintic B at tf = 3.5 s sways 19 deg, at 6 s under 5 deg. The pick and drop
poses themselves must be clear by the margin: a pick pose is the grapple hanging just above
the logs it will take (the last lowering onto them is a move of its own).

Edges. A path is a polyline in joint space, straight between via-points. Along an edge the
bodies move by at most sum_j L_j |dq_j| (`motion_bound`: L_j bounds |d p / d q_j| for every
body, the bodies hanging still being the boom tip shifted along z_0), so `edge_clearances`
samples each edge at body spacing <= `resolution` and, the signed distance being 1-Lipschitz
in the body's position, certifies the edge's clearance by min over neighbouring samples a, b
of (c_a + c_b - delta) / 2, delta their spacing bound: a lower bound of the clearance over the
whole continuous edge, not only at the samples. Every sample is one row of a batched JAX
call (`pose_clearances`, a vmap of `jaxdp.cycle.site.body_distances`).

Planners (`plan_path`, one interface, `PathConfig.method`):

* ``"rrt-connect"``: bidirectional rapidly-exploring random trees (Kuffner and LaValle 2000)
  in joint space scaled by the velocity limits (a unit is a second at full speed), a
  host-side loop; each extension and each connect attempt is one batched edge check.
* ``"lattice"``: a bidirectional lazy A* on a joint-space lattice (`build_lattice`: a grid
  over the joint ranges, every node's clearance in batched calls, once per site), 80
  neighbours per node (every joint -1, 0 or +1 step), edge cost the time at the velocity
  limits max_j |dq_j| / v_j with the same metric to the target as heuristic; an edge is
  checked when a search takes it (lazily), and the searches stop where they meet. The pick
  and drop join the lattice through the nodes of the 4^4 block around them. When one side's
  search runs out of nodes, no path exists on that lattice: the result says so.

Both finish with shortcut smoothing (`shortcut`): greedy (from each via-point, the furthest
later one reachable by a clear edge, all candidates checked in one batch), then random
shortcuts between points on the path (seeded), then greedy again.

Timing. `time_parameterize` turns the via-points into a rest-to-rest trajectory on an N-step
grid: a quintic time scaling s(r) = 10 r^3 - 15 r^4 + 6 r^5 along each straight segment,
stopping at each via-point, so the joints stay on the checked polyline. Each segment spans a
whole number of steps; its velocities on the grid are the quintic's, rescaled so that their
trapezoidal sum covers the segment exactly, and the held input over a step is the step's mean
acceleration (as `jaxdp.planning.nominal.quintic_inputs`), so the double integrator
q'' = u of eq. 24 under the held inputs lands on every via-point and at the drop at rest, and
between grid points stays on the segment. With ``tf=None`` the segments get the shortest
durations within the velocity and acceleration limits of `CraneParams`.

Everything here runs on the host with concrete values (NumPy loops around batched JAX
calls); it is not traced.
"""

from __future__ import annotations

import heapq
import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ..model import state
from ..model.params import CraneParams
from ..validation import SettingError, choice, integer, number, shown
from .site import BODY_NAMES, BodyRadii, Site, body_distances, obstacle_names, validate_site

__all__ = [
    "DEFAULT_MARGIN",
    "PATH_METHODS",
    "PathConfig",
    "Path",
    "Lattice",
    "PathTrajectory",
    "NoPathError",
    "hanging_state",
    "pose_clearance",
    "pose_clearances",
    "motion_bound",
    "edge_clearances",
    "check_pose",
    "hanging_pose",
    "hanging_poses",
    "build_lattice",
    "plan_path",
    "find_path",
    "shortcut",
    "path_length",
    "time_parameterize",
]

#: The default envelope margin [m]: (l1 + l2) sin(11 deg) = 1.05 m x 0.19, the payload's
#: sideways excursion at 11 deg of sway.
DEFAULT_MARGIN = 0.2

#: The planners of `plan_path`.
PATH_METHODS = ("rrt-connect", "lattice")

_DEG = math.pi / 180.0
_BUCKETS = (64, 1024, 16384)  # padded batch sizes of the clearance call: three compilations


class PathConfig(NamedTuple):
    """Settings of `plan_path` (hashable).

    Attributes:
      method: ``"rrt-connect"`` or ``"lattice"`` (`PATH_METHODS`).
      seed: seed of the random sampling (RRT-Connect) and the random shortcuts (both).
      max_iterations: RRT-Connect: extensions (each followed by a connect attempt); lattice:
        nodes taken from the two searches' queues. An integer >= 1.
      margin: the envelope's clearance [m], >= 0 (`DEFAULT_MARGIN`, the module's text).
      resolution: largest body motion between two edge samples [m], > 0; the certified
        clearance is at most resolution / 2 below the sampled one.
      step: RRT-Connect's extension length, in seconds at the velocity limits (th1 at 30 deg/s
        moves 22.5 deg in the default 0.75 s), > 0.
      lattice_step: the lattice's spacing (th1, th2, th3 [rad], d4 [m]), each > 0; default 10
        deg in the angles, 0.5 m in d4 (37 x 14 x 23 x 6 = 71,484 nodes over the default joint
        ranges).
      shortcut_iterations: random shortcuts tried after the greedy pass, >= 0.
      radii: the bodies' spheres (`jaxdp.cycle.site.BodyRadii`).
    """

    method: str = "rrt-connect"
    seed: int = 0
    max_iterations: int = 3000
    margin: float = DEFAULT_MARGIN
    resolution: float = 0.05
    step: float = 0.75
    lattice_step: tuple = (10.0 * _DEG, 10.0 * _DEG, 10.0 * _DEG, 0.5)
    shortcut_iterations: int = 40
    radii: BodyRadii = BodyRadii()

    def validate(self) -> PathConfig:
        """Raise `SettingError` naming the field if a setting is out of range; return self."""
        choice("method", self.method, PATH_METHODS)
        integer("seed", self.seed, 0)
        integer("max_iterations", self.max_iterations, 1)
        number("margin", self.margin, at_least=0, unit="m")
        number("resolution", self.resolution, above=0, unit="m")
        number("step", self.step, above=0, unit="s")
        integer("shortcut_iterations", self.shortcut_iterations, 0)
        steps = tuple(self.lattice_step)
        if len(steps) != 4 or not all(np.isfinite(np.asarray(steps, float))) or min(steps) <= 0:
            raise SettingError("lattice_step", "lattice_step must be four finite numbers > 0 "
                               f"(th1, th2, th3 [rad], d4 [m]), got {shown(steps)}")
        for name in BodyRadii._fields:
            number(f"radii.{name}", getattr(self.radii, name), at_least=0, unit="m")
        return self


class Path(NamedTuple):
    """A planned path (NumPy values).

    Attributes:
      via_points: the polyline's corners in joint space, from the pick to the drop, shape
        (K, 4); (0, 4) when no path was found.
      edge_clearances: certified clearance of each edge [m] (`edge_clearances`), (K - 1,).
      min_clearance: their minimum [m] (nan when no path was found).
      found: whether a path was found.
      reason: why not ("" when found).
      iterations: RRT-Connect extensions or lattice nodes taken.
      seconds: planning wall time [s], the shortcuts and a lattice built here included.
      method: the planner (`PATH_METHODS`).
      length: the path's time at the velocity limits, sum over edges of max_j |dq_j| / v_j
        [s] (`path_length`; nan when no path was found).
    """

    via_points: Float[np.ndarray, "K 4"]
    edge_clearances: Float[np.ndarray, " E"]
    min_clearance: float
    found: bool
    reason: str
    iterations: int
    seconds: float
    method: str
    length: float


class Lattice(NamedTuple):
    """A joint-space lattice with each node's clearance (`build_lattice`).

    Attributes:
      axes: each joint's node values, a tuple of four 1-D arrays.
      clearance: every node's clearance (hanging still) [m], shape (n1, n2, n3, n4).
      margin: the margin the lattice is meant for [m] (nodes with clearance >= margin are
        free).
      seconds: the time its node clearances took [s].
    """

    axes: tuple
    clearance: Float[np.ndarray, "n1 n2 n3 n4"]
    margin: float
    seconds: float


class PathTrajectory(NamedTuple):
    """A path timed on an N-step grid t_k = k h, h = tf / N (`time_parameterize`; NumPy).

    Attributes:
      t: grid times [s], shape (N + 1,).
      q, qd: joints and joint rates on the grid, shape (N + 1, 4); the double integrator under
        `us` from (q[0], 0) passes through exactly these.
      qdd: the quintic time scaling's acceleration at the grid times, shape (N + 1, 4).
      us: the held inputs (eq. 24), u_k over [t_k, t_{k+1}), shape (N, 4): the nominal joint
        accelerations for a planner, in place of `jaxdp.planning.nominal.quintic_inputs`.
      tf: the duration [s].
      via_index: the grid index of each via-point, shape (K,), via_index[-1] = N.
      velocity_ratio, acceleration_ratio: the largest |qd| / velocity_limit and
        |us| / acceleration_limit over the grid and the joints (<= 1: within the limits).
    """

    t: Float[np.ndarray, " N1"]
    q: Float[np.ndarray, "N1 4"]
    qd: Float[np.ndarray, "N1 4"]
    qdd: Float[np.ndarray, "N1 4"]
    us: Float[np.ndarray, "N 4"]
    tf: float
    via_index: Int[np.ndarray, " K"]
    velocity_ratio: float
    acceleration_ratio: float


class NoPathError(RuntimeError):
    """`find_path` found no path; `path` holds the result, `path.reason` says why."""

    def __init__(self, path: Path):
        super().__init__(f"no path found by {path.method}: {path.reason}")
        self.path = path


# --- the envelope ----------------------------------------------------------------------------


def hanging_state(q: Float[ArrayLike, " 4"]) -> Float[Array, " 12"]:
    """The state of eq. 23 at joints q with the crane at rest and the grapple hanging still
    (every rate and both sway angles zero), shape (12,)."""
    q = jnp.asarray(q)
    zero = jnp.zeros_like(q)
    return state.make_state(q, zero, zero)


def pose_clearance(
    q: Float[ArrayLike, " 4"], site: Site, params: CraneParams = CraneParams(),
    radii: BodyRadii = BodyRadii(),
) -> Float[Array, ""]:
    """The clearance of pose q with the grapple hanging still [m]: the least of
    `jaxdp.cycle.site.body_distances` of `hanging_state(q)`. jax.numpy, unbatched."""
    return jnp.min(body_distances(hanging_state(q), site, params, radii))


_batched_clearance = jax.jit(jax.vmap(pose_clearance, in_axes=(0, None, None, None)))


def pose_clearances(
    qs: Float[ArrayLike, "n 4"], site: Site, params: CraneParams = CraneParams(),
    radii: BodyRadii = BodyRadii(),
) -> Float[np.ndarray, " n"]:
    """`pose_clearance` of many poses in batched JAX calls (padded to a few fixed sizes, so
    at most three compilations), as a NumPy array, shape (n,)."""
    qs = np.asarray(qs, dtype=float).reshape(-1, 4)
    n = qs.shape[0]
    out = np.empty(n)
    start = 0
    while start < n:
        part = qs[start:start + _BUCKETS[-1]]
        size = next(b for b in _BUCKETS if b >= part.shape[0])
        padded = np.concatenate([part, np.repeat(part[:1], size - part.shape[0], axis=0)])
        out[start:start + part.shape[0]] = np.asarray(
            _batched_clearance(padded, site, params, radii))[:part.shape[0]]
        start += part.shape[0]
    return out


def motion_bound(params: CraneParams = CraneParams()) -> Float[np.ndarray, " 4"]:
    """L_j [m per rad, m per m]: with the grapple hanging still, a body moves by at most
    sum_j L_j |dq_j| along a straight joint-space edge dq (eqs. 1-3: the horizontal reach for
    th1, the tip's distance from the lift and fold axes for th2 and th3, 1 for d4)."""
    p = params
    outer = math.hypot(p.a3, p.d4cte + float(p.joint_upper[3]))  # fold axis to the tip
    return np.array([p.a1 + p.a2 + outer, p.a2 + outer, outer, 1.0])


def _edge_samples(qa, qb, bound, resolution):
    """Sample points of edges qa -> qb (E, 4): (points (S, 4), edge id of each (S,), sample
    spacing bound per edge (E,))."""
    dq = qb - qa
    motion = np.abs(dq) @ bound
    count = np.maximum(2, np.ceil(motion / resolution).astype(int) + 1)
    ids = np.repeat(np.arange(len(qa)), count)
    starts = np.concatenate([[0], np.cumsum(count)[:-1]])
    r = (np.arange(ids.size) - starts[ids]) / (count[ids] - 1)
    return qa[ids] + r[:, None] * dq[ids], ids, motion / (count - 1)


def edge_clearances(
    site: Site, qa: Float[ArrayLike, "E 4"], qb: Float[ArrayLike, "E 4"],
    params: CraneParams = CraneParams(), radii: BodyRadii = BodyRadii(),
    resolution: float = 0.05,
) -> Float[np.ndarray, " E"]:
    """A certified lower bound of each straight edge's clearance [m], shape (E,).

    Each edge qa_e -> qb_e is sampled so that no body moves more than `resolution` between
    samples (`motion_bound`); with c_a, c_b the clearances of neighbouring samples
    (`pose_clearances`, all edges in one batch) and delta their spacing bound, the clearance
    anywhere between them is at least (c_a + c_b - delta) / 2, the signed distance being
    1-Lipschitz in the body's position. The bound is the least of these over the edge.
    """
    qa = np.asarray(qa, dtype=float).reshape(-1, 4)
    qb = np.asarray(qb, dtype=float).reshape(-1, 4)
    if qa.shape[0] == 0:
        return np.zeros(0)
    points, ids, delta = _edge_samples(qa, qb, motion_bound(params), resolution)
    c = pose_clearances(points, site, params, radii)
    pair = 0.5 * (c[:-1] + c[1:] - delta[ids[:-1]])
    pair = np.where(ids[:-1] == ids[1:], pair, np.inf)  # not across two edges
    out = np.full(qa.shape[0], np.inf)
    np.minimum.at(out, ids[:-1], pair)
    return out


def check_pose(
    name: str, q, site: Site, params: CraneParams = CraneParams(), radii: BodyRadii = BodyRadii(),
    margin: float = DEFAULT_MARGIN,
) -> Float[np.ndarray, " 4"]:
    """`q` as a float64 array if it is a pose within the joint ranges, clear of the site by
    `margin` with the grapple hanging still; else `SettingError` named `name` saying which
    joint is out of range, or which body hits (or comes within the margin of) which obstacle
    (by `jaxdp.cycle.site.obstacle_names`)."""
    try:
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise SettingError(name, f"{name} must be 4 joint values, got {shown(q)}") from None
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise SettingError(name, f"{name} must be 4 finite joint values (th1, th2, th3 [rad], "
                           f"d4 [m]), got {shown(q)}")
    lo, hi = np.asarray(params.joint_lower, float), np.asarray(params.joint_upper, float)
    for j in range(4):
        if not lo[j] <= q[j] <= hi[j]:
            unit, scale = ("m", 1.0) if j == state.LINEAR_JOINT else ("deg", 1 / _DEG)
            raise SettingError(name, f"{name}[{state.JOINT_NAMES[j]}] = {q[j] * scale:.6g} "
                               f"{unit} is outside the crane's range [{lo[j] * scale:.6g}, "
                               f"{hi[j] * scale:.6g}] {unit}")
    d = np.asarray(body_distances(hanging_state(q), site, params, radii))
    body, obstacle = np.unravel_index(int(np.argmin(d)), d.shape)
    worst = float(d[body, obstacle])
    if worst < margin:
        who = f"the {BODY_NAMES[body]} ({'hanging still' if body else 'sphere'})"
        what = obstacle_names(site)[obstacle]
        if worst < 0:
            text = f"puts {who} {-worst:.3g} m inside {what}"
        else:
            text = f"puts {who} {worst:.3g} m from {what}, within the margin {margin:g} m"
        raise SettingError(name, f"{name} {text}")
    return q


def hanging_poses(
    point: Float[ArrayLike, " 3"], params: CraneParams = CraneParams(), telescope: int = 11,
) -> Float[np.ndarray, "n 4"]:
    """Every pose found that hangs the payload's centre m (eqs. 7-9, the grapple still) at
    `point` in F_0: eqs. 1-3 solved in closed form for the boom tip l1 + l2 above it, at
    `telescope` extensions d4 over its range and both elbows, those within the joint ranges,
    shape (n, 4) (n = 0: out of reach; at most 2 `telescope`)."""
    p = params
    point = np.asarray(point, dtype=float)
    tip = point + np.array([0.0, 0.0, p.l1 + p.l2])
    th1 = math.atan2(tip[1], tip[0])
    r, z = math.hypot(tip[0], tip[1]) + p.a1, tip[2] - p.d1
    lo, hi = np.asarray(p.joint_lower, float), np.asarray(p.joint_upper, float)
    poses = []
    for d4 in np.linspace(lo[3], hi[3], telescope):
        e = d4 + p.d4cte
        link, phi = math.hypot(p.a3, e), math.atan2(p.a3, e)
        c = (r * r + z * z - p.a2**2 - link**2) / (2 * p.a2 * link)
        if abs(c) > 1:
            continue
        for s in (math.sqrt(1 - c * c), -math.sqrt(1 - c * c)):
            th2 = math.atan2(z, r) - math.atan2(link * s, p.a2 + link * c)
            q = np.array([th1, th2, math.atan2(s, c) - phi, d4])
            if np.all(q >= lo) and np.all(q <= hi):
                poses.append(q)
    return np.stack(poses) if poses else np.zeros((0, 4))


def hanging_pose(
    point: Float[ArrayLike, " 3"], params: CraneParams = CraneParams(), site: Site | None = None,
    radii: BodyRadii = BodyRadii(), telescope: int = 11,
) -> Float[np.ndarray, " 4"]:
    """A pose that hangs the payload's centre m (eqs. 7-9, the grapple still) at `point` in
    F_0: of `hanging_poses` (eqs. 1-3 solved in closed form for the boom tip l1 + l2 above it,
    at `telescope` extensions d4 over its range and both elbows, within the joint ranges), the
    one with the largest clearance of `site` (without a site, the one with the least
    telescope).

    Raises:
      SettingError: named ``point``, when no such pose is within the joint ranges.
    """
    poses = hanging_poses(point, params, telescope)
    if not len(poses):
        raise SettingError("point", f"point {shown(np.asarray(point, dtype=float))} is out of "
                           "the crane's reach with the grapple hanging still, within the joint "
                           "ranges")
    if site is None:
        return poses[0]
    return poses[int(np.argmax(pose_clearances(poses, site, params, radii)))]


# --- the lattice -----------------------------------------------------------------------------


def build_lattice(site: Site, params: CraneParams = CraneParams(),
                  config: PathConfig = PathConfig()) -> Lattice:
    """The joint-space lattice of `config.lattice_step` over the joint ranges (each axis from
    the lower to the upper limit, its spacing at most the step) with every node's clearance,
    in batched calls; reusable for every query on this site, crane, radii and margin."""
    config = config.validate()
    t0 = time.perf_counter()
    lo, hi = np.asarray(params.joint_lower, float), np.asarray(params.joint_upper, float)
    axes = tuple(np.linspace(lo[j], hi[j], int(math.ceil((hi[j] - lo[j]) / config.lattice_step[j]
                                                          - 1e-9)) + 1) for j in range(4))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)
    c = pose_clearances(grid, site, params, config.radii).reshape([len(a) for a in axes])
    return Lattice(axes, c, float(config.margin), time.perf_counter() - t0)


_OFFSETS = np.array([o for o in np.ndindex(3, 3, 3, 3) if o != (1, 1, 1)]) - 1  # (80, 4)


def _lattice_search(site, q0, qf, params, config, lattice, checker):
    """Bidirectional lazy A* on the lattice: (via-points or None, iterations, reason)."""
    axes, free = lattice.axes, lattice.clearance >= config.margin
    shape = np.array(free.shape)
    strides = np.array([int(np.prod(shape[j + 1:])) for j in range(4)])
    n = int(np.prod(shape))
    lo = np.array([a[0] for a in axes])
    spacing = np.array([a[1] - a[0] if len(a) > 1 else 1.0 for a in axes])
    vmax = np.asarray(params.velocity_limit, float)
    START, GOAL = n, n + 1
    ends = {START: q0, GOAL: qf}

    def coords(u):
        return ends[u] if u >= n else np.array([a[i] for a, i in
                                                zip(axes, np.unravel_index(u, free.shape))])

    def block(q):
        f = np.floor((q - lo) / spacing).astype(int)
        ranges = [np.arange(max(0, f[j] - 1), min(shape[j], f[j] + 3)) for j in range(4)]
        idx = np.stack(np.meshgrid(*ranges, indexing="ij"), -1).reshape(-1, 4)
        ids = idx @ strides
        return set(ids[free.reshape(-1)[ids]].tolist())

    blocks = {START: block(q0), GOAL: block(qf)}
    cost = lambda a, b: float(np.max(np.abs(b - a) / vmax))

    def neighbours(u, other_end):
        if u >= n:
            out = list(blocks[u])
        else:
            idx = np.array(np.unravel_index(u, free.shape)) + _OFFSETS
            ok = np.all((idx >= 0) & (idx < shape), axis=1)
            ids = idx[ok] @ strides
            out = ids[free.reshape(-1)[ids]].tolist()
            if u in blocks[other_end]:
                out.append(other_end)
        return out

    sides = []
    for root, target in ((START, GOAL), (GOAL, START)):
        sides.append(dict(root=root, target=target, heap=[(cost(ends[root], ends[target]), 0.0,
                                                           root, -1)], parent={}, g={}))
    taken = 0
    while taken < config.max_iterations:
        for s, side in enumerate(sides):
            other = sides[1 - s]
            heap = side["heap"]
            while heap:
                _, g, u, par = heapq.heappop(heap)
                if u in side["parent"]:
                    continue
                taken += 1
                qu = coords(u)
                if par >= 0 and checker(coords(par)[None], qu[None])[0] < config.margin:
                    continue  # the edge is blocked: u may still be reached another way
                side["parent"][u], side["g"][u] = par, g
                if u == side["target"] or u in other["parent"]:
                    return _join(sides, s, u, coords), taken, ""
                qt = ends[side["target"]]
                for v in neighbours(u, side["target"]):
                    if v not in side["parent"]:
                        qv = coords(v)
                        gv = g + cost(qu, qv)
                        heapq.heappush(heap, (gv + cost(qv, qt), gv, v, u))
                break
            if not heap:
                end = "pick" if side["root"] == START else "drop"
                return None, taken, (
                    f"no path on the lattice: the {end}'s search took every free node it "
                    f"could reach ({len(side['parent'])} nodes) without meeting the other; "
                    "a finer lattice_step or a smaller margin may find one")
    return None, taken, f"no path within max_iterations = {config.max_iterations} lattice nodes"


def _join(sides, s, u, coords):
    """The via-points from the pick to the drop through the node u where the searches met."""
    chains = []
    for side in sides:
        chain, v = [], u if u in side["parent"] else None
        while v is not None and v >= 0:
            chain.append(v)
            v = side["parent"][v]
        chains.append(chain)
    forward, backward = chains  # root START ... u, and root GOAL ... u
    ids = list(reversed(forward)) + backward[1:]
    return np.stack([coords(v) for v in ids])


# --- RRT-Connect -----------------------------------------------------------------------------


def _rrt_connect(site, q0, qf, params, config, checker):
    """RRT-Connect in joint space scaled by the velocity limits: (via-points or None,
    iterations, reason)."""
    rng = np.random.default_rng(config.seed)
    scale = np.asarray(params.velocity_limit, float)
    lo, hi = np.asarray(params.joint_lower, float), np.asarray(params.joint_upper, float)
    trees = []
    for root in (q0, qf):
        nodes = np.empty((256, 4))
        nodes[0] = root
        trees.append(dict(nodes=nodes, parent=np.full(256, -1), size=1))

    def nearest(tree, q):
        z = (tree["nodes"][:tree["size"]] - q) / scale
        return int(np.argmin(np.einsum("ij,ij->i", z, z)))

    def add(tree, q, par):
        i = tree["size"]
        if i == len(tree["parent"]):  # full: double the storage
            tree["nodes"] = np.concatenate([tree["nodes"], np.empty_like(tree["nodes"])])
            tree["parent"] = np.concatenate([tree["parent"], np.full(i, -1)])
        tree["nodes"][i], tree["parent"][i] = q, par
        tree["size"] = i + 1
        return i

    def chain(tree, i):
        out = []
        while i >= 0:
            out.append(tree["nodes"][i])
            i = tree["parent"][i]
        return out

    a, b = 0, 1
    for it in range(1, config.max_iterations + 1):
        target = lo + rng.random(4) * (hi - lo)
        ta, tb = trees[a], trees[b]
        i = nearest(ta, target)
        qi = ta["nodes"][i]
        dist = float(np.linalg.norm((target - qi) / scale))
        qnew = qi + (target - qi) * min(1.0, config.step / max(dist, 1e-12))
        if checker(qi[None], qnew[None])[0] >= config.margin:
            k = add(ta, qnew, i)
            # connect: tree b straight towards qnew in steps, every step checked in one batch
            j = nearest(tb, qnew)
            qj = tb["nodes"][j]
            dist = float(np.linalg.norm((qnew - qj) / scale))
            pieces = max(1, int(math.ceil(dist / config.step)))
            ts = np.linspace(0.0, 1.0, pieces + 1)[:, None]
            line = qj + ts * (qnew - qj)
            ok = checker(line[:-1], line[1:]) >= config.margin
            reach = int(np.argmin(ok)) if not ok.all() else pieces
            last = j
            for p in range(1, reach + 1):
                if p == pieces:
                    break
                last = add(tb, line[p], last)
            if reach == pieces:
                ends = [chain(ta, k), chain(tb, last)]  # qnew ... root a, qj... root b
                from_a = list(reversed(ends[0])) + ends[1]
                path = np.stack(from_a if a == 0 else list(reversed(from_a)))
                return path, it, ""
        a, b = b, a
    return None, config.max_iterations, (
        f"no path within max_iterations = {config.max_iterations} extensions (RRT-Connect is "
        "probabilistically complete only: more iterations, another seed or the lattice may "
        "find one)")


# --- smoothing, length -----------------------------------------------------------------------


def shortcut(
    via_points: Float[ArrayLike, "K 4"], site: Site, params: CraneParams = CraneParams(),
    config: PathConfig = PathConfig(),
) -> Float[np.ndarray, "K2 4"]:
    """Shortcut smoothing of a clear path (the ends kept): greedy, from each via-point to the
    furthest later one joined by a clear edge (all candidates in one batched check), then
    `config.shortcut_iterations` random shortcuts between two points on the path (seeded by
    `config.seed`), then greedy again. Every edge of the result clears by `config.margin`."""
    rng = np.random.default_rng(config.seed + 1)
    checker = _checker(site, params, config)
    path = _greedy(np.asarray(via_points, dtype=float), checker, config.margin)
    for _ in range(config.shortcut_iterations):
        if len(path) < 3:
            break
        cum = np.concatenate([[0.0], np.cumsum(_edge_times(path, params))])
        s1, s2 = np.sort(rng.random(2) * cum[-1])
        i, j = np.searchsorted(cum, [s1, s2], side="right") - 1
        i, j = min(i, len(path) - 2), min(j, len(path) - 2)
        if i == j:
            continue
        at = lambda s, k: path[k] + (path[k + 1] - path[k]) * (
            (s - cum[k]) / max(cum[k + 1] - cum[k], 1e-12))
        pa, pb = at(s1, i), at(s2, j)
        if checker(pa[None], pb[None])[0] >= config.margin:
            path = np.concatenate([path[:i + 1], pa[None], pb[None], path[j + 1:]])
    path = _greedy(path, checker, config.margin)
    keep = np.concatenate([[True], np.any(np.abs(np.diff(path, axis=0)) > 1e-12, axis=1)])
    return path[keep]


def _greedy(path, checker, margin):
    out, i = [path[0]], 0
    while i < len(path) - 1:
        later = np.arange(len(path) - 1, i, -1)
        ok = checker(np.repeat(path[i][None], len(later), 0), path[later]) >= margin
        i = int(later[np.argmax(ok)]) if ok.any() else i + 1
        out.append(path[i])
    return np.stack(out)


def _edge_times(path, params):
    return np.max(np.abs(np.diff(path, axis=0)) / np.asarray(params.velocity_limit, float),
                  axis=1)


def path_length(via_points: Float[ArrayLike, "K 4"], params: CraneParams = CraneParams()) -> float:
    """The polyline's time at the velocity limits [s]: sum over edges of max_j |dq_j| / v_j,
    the least time of any motion along it (the joints at full speed, no acceleration)."""
    via_points = np.asarray(via_points, dtype=float)
    return float(np.sum(_edge_times(via_points, params))) if len(via_points) > 1 else 0.0


# --- the interface ---------------------------------------------------------------------------


def _checker(site, params, config):
    return lambda qa, qb: edge_clearances(site, qa, qb, params, config.radii, config.resolution)


def plan_path(
    site: Site, q_pick: Float[ArrayLike, " 4"], q_drop: Float[ArrayLike, " 4"],
    params: CraneParams = CraneParams(), config: PathConfig = PathConfig(),
    lattice: Lattice | None = None,
) -> Path:
    """A path in joint space from `q_pick` to `q_drop` whose every edge clears the site by
    `config.margin` with the grapple hanging still (the module's text: the envelope, the
    planners).

    Args:
      site: one `Site`.
      q_pick, q_drop: the end poses (th1, th2, th3 [rad], d4 [m]), shape (4,).
      params: the crane (geometry, joint ranges, velocity limits for the metric).
      config: `PathConfig` (the planner, its seed and budget, the margin).
      lattice: for ``"lattice"``, a `build_lattice` of this site, crane and config to reuse;
        built here (and counted in `Path.seconds`) when None.

    Returns:
      A `Path`. When no path is found within the budget, or the lattice proves there is none
      on it, `Path.found` is False and `Path.reason` says which (`find_path` raises instead).

    Raises:
      SettingError: a setting out of range (`PathConfig.validate`), the site malformed, or a
        pose outside the joint ranges or not clear by the margin (the message names the pose,
        the joint, or the body and the obstacle: `check_pose`).

    Examples:
      Maneuver B's start and goal over the default site, then timed within the limits:

      >>> import jaxdp
      >>> from jaxdp.cycle.path import plan_path, time_parameterize
      >>> from jaxdp.cycle.site import default_site
      >>> b = jaxdp.maneuver("B")
      >>> path = plan_path(default_site(), b.q0, b.qf)
      >>> bool(path.found), bool(path.min_clearance >= 0.2), path.via_points.shape[1]
      (True, True, 4)
      >>> timed = time_parameterize(path, steps=100)
      >>> timed.us.shape, bool(timed.acceleration_ratio <= 1 and timed.velocity_ratio <= 1)
      ((100, 4), True)
    """
    config = config.validate()
    validate_site(site)
    q0 = check_pose("q_pick", q_pick, site, params, config.radii, config.margin)
    qf = check_pose("q_drop", q_drop, site, params, config.radii, config.margin)
    t0 = time.perf_counter()
    checker = _checker(site, params, config)
    if config.method == "lattice":
        if lattice is None:
            lattice = build_lattice(site, params, config)
        elif lattice.margin != config.margin:
            raise SettingError("lattice", f"lattice was built for margin {lattice.margin:g} m, "
                               f"config.margin is {config.margin:g} m")
        path, iterations, reason = _lattice_search(site, q0, qf, params, config, lattice, checker)
    else:
        path, iterations, reason = _rrt_connect(site, q0, qf, params, config, checker)
    if path is None:
        return Path(np.zeros((0, 4)), np.zeros(0), math.nan, False, reason, iterations,
                    time.perf_counter() - t0, config.method, math.nan)
    path = shortcut(path, site, params, config)
    path[0], path[-1] = q0, qf
    edges = checker(path[:-1], path[1:])
    return Path(path, edges, float(edges.min()), True, "", iterations, time.perf_counter() - t0,
                config.method, path_length(path, params))


def find_path(
    site: Site, q_pick: Float[ArrayLike, " 4"], q_drop: Float[ArrayLike, " 4"],
    params: CraneParams = CraneParams(), config: PathConfig = PathConfig(),
    lattice: Lattice | None = None,
) -> Path:
    """`plan_path`, raising `NoPathError` (with the result and its reason) when no path is
    found."""
    path = plan_path(site, q_pick, q_drop, params, config, lattice)
    if not path.found:
        raise NoPathError(path)
    return path


# --- timing ----------------------------------------------------------------------------------

_PEAK_V, _PEAK_A = 1.875, 10.0 / math.sqrt(3.0)  # the quintic's peak rate and acceleration


def _segment_profile(dq, n, h):
    """One segment's grid profile: positions along it (n + 1,), rates, smooth accelerations and
    held inputs of the scalar s in [0, 1], scaled so the trapezoidal sum of the rates is 1."""
    T = n * h
    r = np.arange(n + 1) / n
    w = 30.0 * r**2 * (1.0 - r) ** 2 / T
    a = 60.0 * r * (1.0 - r) * (1.0 - 2.0 * r) / T**2
    scale = 1.0 / (h * np.sum(0.5 * (w[:-1] + w[1:])))
    w, a = w * scale, a * scale
    s = np.concatenate([[0.0], np.cumsum(0.5 * h * (w[:-1] + w[1:]))])
    s[-1] = 1.0
    return s, w, a, np.diff(w) / h


def time_parameterize(
    path, params: CraneParams = CraneParams(), tf: float | None = None, steps: int = 350,
) -> PathTrajectory:
    """A rest-to-rest trajectory along the path on an N-step grid (the module's text: Timing).

    Each straight segment i is timed by the quintic s(r) = 10 r^3 - 15 r^4 + 6 r^5 over
    n_i steps of h = tf / N (n_i >= 2, sum n_i = N), stopping at each via-point. Without `tf`
    the durations are the shortest that keep the quintic's peaks 1.875 |dq_j| / T and
    (10 / sqrt(3)) |dq_j| / T^2 (`jaxdp.planning.nominal.quintic_peaks`) within the velocity
    and acceleration limits for every joint, at a common h; with `tf`, the steps are shared in
    proportion to those durations, and the ratios in the result say whether the limits hold.

    Args:
      path: a found `Path`, or via-points of shape (K, 4), K >= 2.
      params: the crane (velocity_limit, acceleration_limit).
      tf: the duration [s], > 0, or None for the shortest within the limits.
      steps: N, at least 2 (K - 1).

    Returns:
      A `PathTrajectory`; its `us` are held inputs for a planner on the same grid, from the
      pick at rest (`hanging_state(q[0])`) to the drop at rest.
    """
    if isinstance(path, Path):
        if not path.found:
            raise SettingError("path", f"path was not found ({path.reason}): nothing to time")
        path = path.via_points
    vias = np.asarray(path, dtype=float)
    if vias.ndim != 2 or vias.shape[1] != 4 or len(vias) < 2 or not np.all(np.isfinite(vias)):
        raise SettingError("path", "path must be a found Path or finite via-points of shape "
                           f"(K, 4) with K >= 2, got shape {vias.shape}")
    keep = np.concatenate([[True], np.any(np.abs(np.diff(vias, axis=0)) > 0, axis=1)])
    vias = vias[keep]
    if len(vias) < 2:
        raise SettingError("path", "path must move: its via-points are all the same pose")
    K = len(vias)
    steps = integer("steps", steps, 2 * (K - 1))
    dq = np.diff(vias, axis=0)
    vmax = np.asarray(params.velocity_limit, float)
    amax = np.asarray(params.acceleration_limit, float)
    need = np.max(np.maximum(_PEAK_V * np.abs(dq) / vmax,
                             np.sqrt(_PEAK_A * np.abs(dq) / amax)), axis=1)  # (K - 1,)
    if tf is None:
        counts = lambda h: np.maximum(2, np.ceil(need / h - 1e-12).astype(int))
        lo_h, hi_h = need.sum() / steps, need.max()
        for _ in range(200):
            mid = 0.5 * (lo_h + hi_h)
            lo_h, hi_h = (lo_h, mid) if counts(mid).sum() <= steps else (mid, hi_h)
        h = hi_h
        n = counts(h)
        for i in np.argsort(-need)[np.arange(steps - n.sum()) % len(n)]:
            n[i] += 1  # the steps left over lengthen the longest segments
    else:
        tf = number("tf", tf, above=0, unit="s")
        h = tf / steps
        share = need / need.sum() * (steps - 2 * (K - 1))
        n = 2 + np.floor(share).astype(int)
        for i in np.argsort(-(share - np.floor(share)))[:steps - n.sum()]:
            n[i] += 1
    while True:
        traj = _assemble(vias, dq, n, h, vmax, amax)
        worst = max(traj.velocity_ratio, math.sqrt(traj.acceleration_ratio))
        if tf is not None or worst <= 1.0:
            return traj
        h *= worst * (1.0 + 1e-12)  # the trapezoid's rescaling went a hair over a limit


def _assemble(vias, dq, n, h, vmax, amax):
    N = int(n.sum())
    q, qd, qdd = np.empty((N + 1, 4)), np.zeros((N + 1, 4)), np.zeros((N + 1, 4))
    us = np.empty((N, 4))
    index = np.concatenate([[0], np.cumsum(n)])
    for i, (k0, k1) in enumerate(zip(index[:-1], index[1:])):
        s, w, a, u = _segment_profile(dq[i], int(n[i]), h)
        q[k0:k1 + 1] = vias[i] + s[:, None] * dq[i]
        qd[k0:k1 + 1] = w[:, None] * dq[i]
        qdd[k0:k1 + 1] = a[:, None] * dq[i]
        us[k0:k1] = u[:, None] * dq[i]
    q[index] = vias
    return PathTrajectory(np.arange(N + 1) * h, q, qd, qdd, us, float(N * h), index,
                          float(np.max(np.abs(qd) / vmax)), float(np.max(np.abs(us) / amax)))
