"""The global path (jaxdp.cycle.path): certified edge clearances against dense point checks,
paths on the default site that keep the margin along their timed trajectory (re-sampled
densely and checked with body_distances), a caged drop reported as blocked, the time
parameterization against its limits and the double integrator, pose errors, and seeds."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.cycle import path as PP
from jaxdp.cycle import site as S
from jaxdp.integrate import simulate
from jaxdp.model.state import JOINTS, make_state
from jaxdp.validation import SettingError

P = jaxdp.CraneParams()
SITE = S.default_site()
B = jaxdp.maneuver("B")
Q_PICK, Q_DROP = np.asarray(B.q0, float), np.asarray(B.qf, float)
CONFIG = PP.PathConfig()


@jax.jit
def _dense_clearance(qs, site):
    """Clearance of many hanging poses, written apart from the module: body_distances of the
    state with zero rates and sway, minimum over bodies and obstacles."""
    zero = jnp.zeros_like(qs)
    xs = make_state(qs, zero, zero)
    return jax.vmap(lambda x: jnp.min(S.body_distances(x, site, P, S.BodyRadii())))(xs)


@pytest.fixture(scope="module")
def paths():
    """B's start to B's goal on the default site by each planner (seed 0)."""
    return {m: PP.plan_path(SITE, Q_PICK, Q_DROP, P, CONFIG._replace(method=m))
            for m in PP.PATH_METHODS}


def test_edge_clearance_is_a_tight_lower_bound_of_dense_point_checks():
    rng = np.random.default_rng(3)
    lo, hi = np.asarray(P.joint_lower), np.asarray(P.joint_upper)
    # short and long edges around B's poses and anywhere in the joint ranges
    qa = np.concatenate([Q_PICK + rng.normal(0, 0.1, (6, 4)), lo + rng.random((6, 4)) * (hi - lo)])
    qb = qa + rng.normal(0, 0.4, qa.shape) * np.array([1.0, 0.5, 0.5, 1.0])
    qb = np.clip(qb, lo, hi)
    res = 0.05
    certified = PP.edge_clearances(SITE, qa, qb, P, resolution=res)
    r = np.linspace(0.0, 1.0, 1500)
    dense = np.asarray(_dense_clearance(
        jnp.asarray((qa[:, None] + r[None, :, None] * (qb - qa)[:, None]).reshape(-1, 4)), SITE)
    ).reshape(len(qa), -1).min(axis=1)
    assert np.all(certified <= dense + 1e-12)          # a lower bound of the continuous edge
    assert np.all(certified >= dense - res)            # and a tight one
    assert np.any(dense < 0) and np.any(dense > 0.2)   # colliding and clear edges both tested
    # a point edge is the pose's own clearance
    same = PP.edge_clearances(SITE, Q_PICK[None], Q_PICK[None], P)
    assert same[0] == pytest.approx(float(_dense_clearance(jnp.asarray(Q_PICK[None]), SITE)[0]),
                                    abs=1e-12)


@pytest.mark.parametrize("method", PP.PATH_METHODS)
def test_a_path_on_the_default_site_keeps_the_margin_along_its_timed_trajectory(paths, method):
    path = paths[method]
    assert path.found and path.reason == "" and path.method == method
    np.testing.assert_array_equal(path.via_points[0], Q_PICK)
    np.testing.assert_array_equal(path.via_points[-1], Q_DROP)
    assert path.min_clearance >= CONFIG.margin
    assert path.min_clearance == pytest.approx(path.edge_clearances.min())
    assert len(path.edge_clearances) == len(path.via_points) - 1
    assert path.length == pytest.approx(PP.path_length(path.via_points, P))
    # the straight move (what the paper's B does) is blocked by the +y stakes
    assert PP.edge_clearances(SITE, Q_PICK[None], Q_DROP[None], P)[0] < CONFIG.margin
    traj = PP.time_parameterize(path, P, steps=300)
    # the held inputs' double-integrator motion, 10 samples a step
    h = traj.tf / 300
    tau = np.linspace(0.0, h, 10, endpoint=False)
    q = (traj.q[:-1, None] + traj.qd[:-1, None] * tau[None, :, None]
         + 0.5 * traj.us[:, None] * tau[None, :, None] ** 2).reshape(-1, 4)
    q = np.concatenate([q, traj.q[-1:]])
    c = np.asarray(_dense_clearance(jnp.asarray(q), SITE))
    assert c.min() >= CONFIG.margin - 1e-9


def test_time_parameterization_lands_on_the_via_points_within_the_limits(paths):
    vias = paths["lattice"].via_points
    N = 240
    traj = PP.time_parameterize(vias, P, steps=N)
    assert traj.q.shape == (N + 1, 4) and traj.us.shape == (N, 4) and traj.t.shape == (N + 1,)
    assert traj.via_index[0] == 0 and traj.via_index[-1] == N
    np.testing.assert_array_equal(traj.q[traj.via_index], vias)  # exactly, the drop included
    np.testing.assert_array_equal(traj.qd[traj.via_index], 0.0)  # at rest at each via-point
    # within the limits, and the shortest: a limit is met with little to spare
    vmax, amax = np.asarray(P.velocity_limit), np.asarray(P.acceleration_limit)
    assert np.max(np.abs(traj.qd) / vmax) == pytest.approx(traj.velocity_ratio)
    assert np.max(np.abs(traj.us) / amax) == pytest.approx(traj.acceleration_ratio)
    assert traj.velocity_ratio <= 1 + 1e-12 and traj.acceleration_ratio <= 1 + 1e-12
    assert max(traj.velocity_ratio, traj.acceleration_ratio) > 0.9
    # the held inputs integrate (double integrator) to the sampled q and qd
    h = traj.tf / N
    q, qd = traj.q[0].copy(), np.zeros(4)
    for k in range(N):
        q, qd = q + h * qd + 0.5 * h * h * traj.us[k], qd + h * traj.us[k]
        np.testing.assert_allclose(q, traj.q[k + 1], atol=1e-10)
        np.testing.assert_allclose(qd, traj.qd[k + 1], atol=1e-10)
    # and the crane model's joints follow them as a planner's nominal (eq. 24)
    xs = np.asarray(simulate(jnp.asarray(np.asarray(PP.hanging_state(traj.q[0]))),
                             jnp.asarray(traj.us), h, P))
    np.testing.assert_allclose(xs[:, JOINTS], traj.q, atol=1e-9)
    # a given tf, twice the shortest: the same poses, half the rates
    slow = PP.time_parameterize(vias, P, tf=2 * traj.tf, steps=N)
    assert slow.tf == pytest.approx(2 * traj.tf)
    np.testing.assert_array_equal(slow.q[slow.via_index], vias)
    assert slow.velocity_ratio < 0.6 * traj.velocity_ratio + 1e-9
    assert slow.acceleration_ratio < 0.35 * traj.acceleration_ratio + 1e-9
    # too short a tf is timed as asked, and the ratios say it breaks the limits
    fast = PP.time_parameterize(vias, P, tf=0.5 * traj.tf, steps=N)
    assert fast.acceleration_ratio > 1.0


def _caged(site, q):
    """`site` with a closed box of six walls (as piles) around the hanging bodies at pose q."""
    bodies = np.asarray(S.body_positions(PP.hanging_state(q), P))
    lo = bodies.min(axis=0) - 0.95
    hi = bodies.max(axis=0) + 0.95
    c, half = (lo + hi) / 2, (hi - lo) / 2
    t = 0.15  # wall half thickness
    centers, sizes = [], []
    for axis in range(3):
        for sign in (-1, 1):
            ce = c.copy()
            ce[axis] += sign * (half[axis] + t)
            hs = half + 2 * t
            hs[axis] = t
            centers.append(ce)
            sizes.append(hs)
    piles = S.Box(np.concatenate([site.piles.center, centers]),
                  np.concatenate([site.piles.half_size, sizes]),
                  np.concatenate([site.piles.yaw, np.zeros(6)]))
    return site._replace(piles=piles)


def test_a_caged_drop_is_reported_blocked():
    site = _caged(SITE, Q_PICK)  # B's start, above the bunk, in a closed box
    assert PP.pose_clearances(Q_PICK[None], site, P)[0] >= CONFIG.margin  # free inside
    lattice = PP.plan_path(site, Q_DROP, Q_PICK, P, CONFIG._replace(method="lattice"))
    assert not lattice.found and "no path on the lattice" in lattice.reason
    assert "drop" in lattice.reason and lattice.via_points.shape == (0, 4)
    assert math.isnan(lattice.min_clearance)
    rrt = CONFIG._replace(max_iterations=60)
    with pytest.raises(PP.NoPathError, match="max_iterations = 60") as e:
        PP.find_path(site, Q_DROP, Q_PICK, P, rrt)
    assert not e.value.path.found and e.value.path.iterations == 60
    with pytest.raises(SettingError, match="path was not found"):
        PP.time_parameterize(lattice, P)


def test_bad_poses_and_settings_name_what_is_wrong():
    high = Q_PICK.copy()
    high[1] = math.radians(90.0)
    with pytest.raises(SettingError, match=r"q_pick\[th2\] = 90 deg is outside the crane's "
                                           r"range \[-45, 85\] deg"):
        PP.plan_path(SITE, high, Q_DROP, P)
    pile = np.asarray(SITE.piles.center[0]) + np.array([0.0, 0.0, 0.3])  # the payload in pile 0
    inside = PP.hanging_pose(pile, P)
    with pytest.raises(SettingError, match=r"q_drop puts the payload \(hanging still\) .* m "
                                           "inside pile_0"):
        PP.plan_path(SITE, Q_PICK, inside, P)
    near = PP.hanging_pose(pile + np.array([0.0, 0.0, 0.4 + 0.45 + 0.1 - 0.3]), P)
    with pytest.raises(SettingError, match="within the margin 0.2 m"):
        PP.plan_path(SITE, near, Q_DROP, P)
    for field, value, message in (("margin", -0.1, "margin must be"),
                                  ("method", "rrt*", "method must be one of"),
                                  ("max_iterations", 0, "max_iterations must be an integer"),
                                  ("lattice_step", (0.1, 0.1, 0.1), "lattice_step must be")):
        with pytest.raises(SettingError, match=message):
            PP.plan_path(SITE, Q_PICK, Q_DROP, P, CONFIG._replace(**{field: value}))
    with pytest.raises(SettingError, match="point .* out of the crane's reach"):
        PP.hanging_pose(np.array([20.0, 0.0, 0.0]), P)
    # hanging_pose puts the payload where asked
    m = np.asarray(S.body_positions(PP.hanging_state(inside), P))[2]
    np.testing.assert_allclose(m, pile, atol=1e-9)


def test_a_seed_gives_the_same_path_and_another_seed_another(paths):
    again = PP.plan_path(SITE, Q_PICK, Q_DROP, P, CONFIG)
    np.testing.assert_array_equal(again.via_points, paths["rrt-connect"].via_points)
    assert again.iterations == paths["rrt-connect"].iterations
    other = PP.plan_path(SITE, Q_PICK, Q_DROP, P, CONFIG._replace(seed=1))
    assert other.found
    assert (other.via_points.shape != again.via_points.shape
            or not np.array_equal(other.via_points, again.via_points))
