"""The work site (jaxdp.cycle.site): signed distances against brute-force geometry and known
cases, gradients against float64 finite differences, vmap against loops, the JSON form and its
errors, and the default site against the crane's reach and the paper's maneuvers."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxdp
from jaxdp.cycle import site as S
from jaxdp.model.maneuvers import goal_state, initial_state
from jaxdp.model.state import JOINTS, make_state
from jaxdp.validation import SettingError

P = jaxdp.CraneParams()
R = S.BodyRadii()
SITE = S.default_site()
RNG = np.random.default_rng(7)

_boxes = jax.jit(jax.vmap(S.box_distance, in_axes=(0, None)))
_capsules = jax.jit(jax.vmap(S.capsule_distance, in_axes=(0, None)))
_distances = jax.jit(S.body_distances)  # one state, one site
_clearance = jax.jit(S.clearance)


# --- primitives -----------------------------------------------------------------------------


def _box_surface(box, n=41):
    """Points on the surface of a box: an n x n grid on each face, in F_0."""
    h = np.asarray(box.half_size)
    u = np.linspace(-1.0, 1.0, n)
    a, b = (g.ravel() for g in np.meshgrid(u, u))
    faces = []
    for axis in range(3):
        i, j = [k for k in range(3) if k != axis]
        for sign in (-1.0, 1.0):
            f = np.zeros((a.size, 3))
            f[:, axis], f[:, i], f[:, j] = sign, a, b
            faces.append(f * h)
    local = np.concatenate(faces)
    c, s = math.cos(float(box.yaw)), math.sin(float(box.yaw))
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ turn.T + np.asarray(box.center), 2.0 * h.max() / (n - 1)


def _brute(points, surface):
    """Distance of each point to the nearest sampled surface point."""
    d2 = ((points[:, None, :] - surface[None, :, :]) ** 2).sum(-1)
    return np.sqrt(d2.min(axis=1))


def test_box_distance_against_sampled_surface():
    box = S.Box(np.array([0.5, -1.0, 0.2]), np.array([1.0, 0.6, 0.4]), np.array(0.7))
    surface, spacing = _box_surface(box)
    points = np.asarray(box.center) + RNG.uniform(-1.5, 1.5, (300, 3)) * np.array([1.0, 1.0, 0.5])
    d = np.asarray(_boxes(points, box))
    c, s = math.cos(0.7), math.sin(0.7)
    rel = points - np.asarray(box.center)
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)
    inside = np.all(np.abs(local) < np.asarray(box.half_size), axis=1)
    assert 20 < inside.sum() < 280  # both kinds of point are tested
    np.testing.assert_array_equal(d < 0, inside)
    brute = _brute(points, surface)
    # the samples are a subset of the surface: never nearer, at most half a cell's diagonal off
    assert np.all(brute >= np.abs(d) - 1e-12)
    assert np.all(brute - np.abs(d) <= spacing / math.sqrt(2) + 1e-12)


def test_box_distance_known_cases():
    unit = S.Box(np.zeros(3), np.ones(3), np.array(0.0))
    cases = [([2.0, 2.0, 2.0], math.sqrt(3.0)),  # corner
             ([3.0, 0.0, 0.0], 2.0),  # face
             ([2.0, 2.0, 0.0], math.sqrt(2.0)),  # edge
             ([0.0, 0.0, 0.0], -1.0),  # centre
             ([0.9, 0.2, -0.5], -0.1),  # inside, nearest the +x face
             ([1.0, 0.3, 0.3], 0.0)]  # on the surface
    d = _boxes(np.array([p for p, _ in cases]), unit)
    np.testing.assert_allclose(d, [v for _, v in cases], atol=1e-14)
    # a quarter turn swaps the box's length and width
    long = S.Box(np.zeros(3), np.array([2.0, 0.5, 0.5]), np.array(math.pi / 2))
    d = _boxes(np.array([[0.0, 3.0, 0.0], [3.0, 0.0, 0.0]]), long)
    np.testing.assert_allclose(d, [1.0, 2.5], atol=1e-12)


def test_capsule_distance_against_sampled_surface():
    a, b, r = np.array([0.2, -0.3, 0.0]), np.array([1.0, 0.5, 1.5]), 0.3
    cap = S.Capsule(a, b, np.array(r))
    axis = (b - a) / np.linalg.norm(b - a)
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = np.linspace(0.0, 2 * np.pi, 120, endpoint=False)
    ring = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    t = np.linspace(0.0, 1.0, 80)
    side = (a + t[:, None, None] * (b - a) + r * ring[None]).reshape(-1, 3)
    sphere = RNG.normal(size=(20000, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    caps = np.concatenate([a + r * sphere[sphere @ axis <= 0], b + r * sphere[sphere @ axis >= 0]])
    surface = np.concatenate([side, caps])
    t = RNG.uniform(-0.4, 1.4, (300, 1))
    points = a + t * (b - a) + RNG.uniform(-0.7, 0.7, (300, 3))
    d = np.asarray(_capsules(points, cap))
    seg = a + np.linspace(0.0, 1.0, 4001)[:, None] * (b - a)
    inside = _brute(points, seg) < r
    assert 10 < inside.sum() < 290
    np.testing.assert_array_equal(d < 0, inside)
    brute = _brute(points, surface)
    assert np.all(brute >= np.abs(d) - 1e-12)
    assert np.all(brute - np.abs(d) <= 0.03)


def test_capsule_and_half_space_known_cases():
    stake = S.Capsule(np.zeros(3), np.array([0.0, 0.0, 2.0]), np.array(0.1))
    points = np.array([[1.0, 0.0, 1.0], [0.0, 0.0, 3.0], [0.0, 0.6, -0.8], [0.0, 0.0, 1.0],
                       [0.05, 0.0, 0.5]])
    np.testing.assert_allclose(_capsules(points, stake), [0.9, 0.9, 0.9, -0.1, -0.05],
                               atol=1e-14)
    assert float(S.half_space_distance(np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 2.0]),
                                       np.array(1.0))) == 2.0
    n = np.array([1.0, 1.0, 0.0])
    np.testing.assert_allclose(S.half_space_distance(np.array([1.0, 1.0, 5.0]), n, 0.0),
                               math.sqrt(2.0), atol=1e-14)


def test_site_primitives_and_names():
    names = S.obstacle_names(SITE)
    k, p = len(SITE.load_space.stake_x), len(SITE.piles.center)
    assert len(names) == 1 + 3 + p + 2 * k == len(set(names))
    point = np.array([3.0, 0.5, 1.0])  # over the bunk floor, between the stake rows
    d = dict(zip(names, np.asarray(S.obstacle_distances(SITE, point))))
    assert d["ground"] == pytest.approx(1.0 - SITE.ground_z, abs=1e-14)
    assert d["bunk_floor"] == pytest.approx(1.0 - SITE.load_space.floor_z, abs=1e-14)
    # the stakes of the +y_0 row nearest x = 3 (at 2.75): horizontal distance less the radius
    want = math.hypot(3.0 - 2.75, 1.35 - 0.5) - 0.1
    assert d["stake_+y_1"] == pytest.approx(want, abs=1e-12)
    # a stake's rounded top is stake_height above the floor
    top = np.array([2.75, 1.35, float(SITE.load_space.floor_z + SITE.load_space.stake_height)])
    assert dict(zip(names, np.asarray(S.obstacle_distances(SITE, top))))["stake_+y_1"] == (
        pytest.approx(0.0, abs=1e-14))
    # a sphere's distance is its centre's less its radius
    np.testing.assert_allclose(S.sphere_distances(SITE, point, 0.25),
                               S.obstacle_distances(SITE, point) - 0.25, atol=0)


def test_a_site_without_piles_or_stakes():
    bare = SITE._replace(piles=S.Box(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)),
                         load_space=SITE.load_space._replace(stake_x=np.zeros(0)))
    S.validate_site(bare)
    assert S.obstacle_names(bare) == ("ground", "bunk_floor", "headboard", "cab")
    assert S.obstacle_distances(bare, np.array([3.0, 0.0, 1.0])).shape == (4,)
    assert S.site_from_json(S.site_to_json(bare)).piles.center.shape == (0, 3)


# --- bodies, gradients, batches ---------------------------------------------------------------


def _states(n, seed=0):
    """Random states within the joint ranges, sway angles within +-0.4 rad, random rates."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(P.joint_lower, P.joint_upper, (n, 4))
    sway = rng.uniform(-0.4, 0.4, (n, 4))
    return make_state(q, rng.normal(size=(n, 4)), sway)


def test_bodies_are_the_tip_and_the_point_masses():
    x = _states(1, seed=3)[0]
    q, th5, th6 = x[JOINTS], x[8], x[10]
    centers = S.body_positions(x, P)
    m0, m = jaxdp.model.grapple_positions(q, th5, th6, P)
    np.testing.assert_allclose(centers, np.stack([jaxdp.model.boom_tip_position(q, P), m0, m]),
                               atol=0)
    d = _distances(x, SITE, P, R)
    for i, r in enumerate(R):
        np.testing.assert_allclose(d[i], S.obstacle_distances(SITE, centers[i]) - r, atol=1e-14)
    assert float(_clearance(x, SITE, P, R)) == float(d.min())


def test_gradients_against_finite_differences():
    xs = _states(6, seed=1)
    eps = 1e-6

    def central(f, x):
        """d f / d x by central differences, one column per component of x."""
        steps = eps * np.eye(x.size)
        return np.stack([(f(x + s) - f(x - s)) / (2 * eps) for s in steps], axis=-1)

    jac = jax.jit(jax.jacfwd(S.body_distances))
    f = lambda x: np.asarray(_distances(x, SITE, P, R))
    for x in xs:
        np.testing.assert_allclose(jac(x, SITE, P, R), central(f, x), atol=2e-7)
    # the smooth minimum: reverse mode, vs differences; a lower bound of the minimum
    soft = jax.jit(jax.value_and_grad(S.soft_clearance))
    for x in xs[:3]:
        value, grad = soft(x, SITE, P, R, 0.05)
        fd = central(lambda y: np.asarray(soft(y, SITE, P, R, 0.05)[0]), x)
        np.testing.assert_allclose(grad, fd, atol=2e-7)
        hard = float(_clearance(x, SITE, P, R))
        n = 3 * len(S.obstacle_names(SITE))
        assert hard - 0.05 * math.log(n) - 1e-12 <= float(value) <= hard + 1e-12
    # with respect to the site itself (every leaf: stake heights, pile positions, ...)
    x = goal_state(jaxdp.maneuver("B"))
    flat, unravel = ravel_pytree(jax.tree.map(jnp.asarray, SITE))
    g = jax.jit(jax.grad(lambda v: S.soft_clearance(x, unravel(v), P, R, 0.05)))
    value = jax.jit(jax.vmap(lambda v: S.soft_clearance(x, unravel(v), P, R, 0.05)))
    steps = eps * np.eye(flat.size)
    flat = np.asarray(flat)
    fd = (value(flat[None] + steps) - value(flat[None] - steps)) / (2 * eps)
    np.testing.assert_allclose(g(flat), fd, atol=2e-7)
    assert np.abs(fd).max() > 0.5  # the pile under the goal of B matters


def test_vmap_over_states_and_sites_equals_a_loop():
    xs = _states(5, seed=2)
    over_states = jax.jit(jax.vmap(S.body_distances, in_axes=(0, None, None, None)))
    np.testing.assert_allclose(over_states(xs, SITE, P, R),
                               np.stack([_distances(x, SITE, P, R) for x in xs]), atol=0)
    sites = [SITE,
             SITE._replace(ground_z=np.asarray(-2.0)),
             SITE._replace(load_space=SITE.load_space._replace(
                 stake_height=np.asarray(2.5), stake_x=np.array([1.1, 2.5, 3.9, 5.3]))),
             SITE._replace(piles=SITE.piles._replace(yaw=np.array([0.3, -1.0]),
                                                     center=SITE.piles.center + 0.5))]
    batch = S.stack_sites(sites)
    assert batch.piles.center.shape == (4, 2, 3) and batch.ground_z.shape == (4,)
    S.validate_site(batch)
    over_sites = jax.jit(jax.vmap(S.clearance, in_axes=(None, 0, None, None)))
    both = jax.jit(jax.vmap(jax.vmap(S.clearance, in_axes=(0, None, None, None)),
                            in_axes=(None, 0, None, None)))
    loop = np.array([[float(_clearance(x, s, P, R)) for x in xs] for s in sites])
    np.testing.assert_allclose(both(xs, batch, P, R), loop, atol=0)
    np.testing.assert_allclose(over_sites(xs[0], batch, P, R), loop[:, 0], atol=0)
    with pytest.raises(SettingError, match="piles.center of site 1"):
        S.stack_sites([SITE, SITE._replace(piles=S.Box(*(v[:1] for v in SITE.piles)))])


# --- the file form ------------------------------------------------------------------------------


def _random_site(seed):
    rng = np.random.default_rng(seed)
    s = SITE
    jitter = lambda v: np.asarray(v) + rng.uniform(0.0, 0.01, np.shape(v))
    return S.Site(jitter(s.ground_z), S.LoadSpace(*(jitter(v) for v in s.load_space)),
                  S.Box(*(jitter(v) for v in s.headboard)), S.Box(*(jitter(v) for v in s.cab)),
                  S.Box(*(jitter(v) for v in s.piles)))


def test_json_round_trip_is_exact(tmp_path):
    for site in (SITE, _random_site(0), _random_site(1)):
        text = S.site_to_json(site)
        back = S.site_from_json(text)
        for a, b in zip(jax.tree.leaves(site), jax.tree.leaves(back)):
            assert np.asarray(a).shape == b.shape and b.dtype == np.float64
            np.testing.assert_array_equal(a, b)
        assert S.site_to_json(back) == text
        assert json.loads(text) == S.site_to_dict(site)
        path = S.save_site(tmp_path / "site.json", site)
        assert open(path).read() == text
        for a, b in zip(jax.tree.leaves(site), jax.tree.leaves(S.load_site(path))):
            np.testing.assert_array_equal(a, b)


def test_the_shipped_default_site_file_is_default_site():
    with open(S.default_site_path()) as f:
        assert f.read() == S.site_to_json(SITE)


def _mutated(path, value):
    d = S.site_to_dict(SITE)
    *parents, key = path.split(".")
    target = d
    for p in parents:
        target = target[p]
    if value is KeyError:
        del target[key]
    else:
        target[key] = value
    return d


MALFORMED = [
    ("load_space.stake_height", KeyError, "load_space.stake_height is missing"),
    ("piles", KeyError, "piles is missing"),
    ("headboard.center", [1.0, 2.0], r"headboard.center must have shape \(3,\), got \(2,\)"),
    ("piles.yaw", [0.0, 0.0, 0.0], r"piles.yaw must have shape \(2,\) \(one per pile, as "
     r"piles.center has 2\)"),
    ("piles.center", [[1.0, 2.0, 3.0], [1.0, 2.0]], "rectangular list of numbers"),
    ("piles.half_size", [[2.0, 0.8, 0.4], [-0.5, 0.8, 0.4]],
     r"piles.half_size must be > 0 m, got -0.5 \(entry \[1, 0\]\)"),
    ("load_space.stake_radius", -0.1, "load_space.stake_radius must be > 0 m, got -0.1"),
    ("ground_z", float("nan"), "ground_z must be finite, got nan"),
    ("load_space.stake_x", [1.3, float("inf")], "load_space.stake_x must be finite, got inf"),
    ("cab.yaw", "zero", "cab.yaw must be a number or a list of numbers, got 'zero'"),
    ("cab.yaw", True, "cab.yaw must be a number"),
    ("cab.colour", 1.0, "cab.colour is not a field of the site"),
    ("load_space.x_max", 0.5, "load_space.x_max must be > load_space.x_min, got 0.5"),
    ("load_space.stake_x", [1.3, 9.0], r"load_space.stake_x must lie within "
     r"\[load_space.x_min, load_space.x_max\], got 9.0 \(entry \[1\]\)"),
    ("load_space.stake_radius", 3.0, "load_space.stake_radius must be < load_space.stake_height"),
    ("load_space", 1.0, "load_space must be a JSON object"),
    ("version", 2, "version must be 1, got 2"),
]


@pytest.mark.parametrize("path, value, message", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_site_names_the_field(path, value, message, tmp_path):
    text = json.dumps(_mutated(path, value))  # NaN and Infinity as Python's json writes them
    name = path
    with pytest.raises(SettingError, match=message) as e:
        S.site_from_json(text)
    assert e.value.name == name and str(e.value).startswith(name)
    file = tmp_path / "bad.json"
    file.write_text(text)
    with pytest.raises(SettingError, match=message) as e:
        S.load_site(file)
    assert e.value.name == name and str(e.value).endswith(f"(in {file})")


def test_not_json_and_not_an_object():
    with pytest.raises(SettingError, match="site is not valid JSON"):
        S.site_from_json('{"ground_z": -1.7,')
    with pytest.raises(SettingError, match="site must be a JSON object, got list"):
        S.site_from_json("[1, 2]")
    with pytest.raises(SettingError, match=r"piles.yaw must have shape \(4, 2\)"):
        S.validate_site(S.stack_sites([SITE] * 4)._replace(
            piles=S.stack_sites([SITE] * 4).piles._replace(yaw=np.zeros((4, 3)))))
    with pytest.raises(SettingError, match=r"ground_z must be finite, got nan \(site 2\)"):
        S.validate_site(S.stack_sites([SITE] * 3)._replace(ground_z=np.array([0, 0, np.nan])))


# --- the default site -------------------------------------------------------------------------


def _ik(tip, d4, params=P):
    """Joint solutions (both elbows) putting the boom tip at `tip` with telescope d4 (eqs. 1-3
    solved in closed form), each a (4,) array, possibly outside the joint ranges."""
    p = params
    th1 = math.atan2(tip[1], tip[0])
    r = math.hypot(tip[0], tip[1]) + p.a1
    z = tip[2] - p.d1
    e = d4 + p.d4cte
    L, phi = math.hypot(p.a3, e), math.atan2(p.a3, e)  # the outer link: length, offset
    c = (r * r + z * z - p.a2**2 - L**2) / (2 * p.a2 * L)
    if abs(c) > 1:
        return []
    out = []
    for s in (math.sqrt(1 - c * c), -math.sqrt(1 - c * c)):
        beta = math.atan2(s, c)  # = th3 + phi
        th2 = math.atan2(z, r) - math.atan2(L * s, p.a2 + L * c)
        out.append(np.array([th1, th2, beta - phi, d4]))
    return out


POSES = [(name, which) for name in "ABC" for which in ("start", "goal")]


def test_maneuver_poses_are_clear_of_the_default_site():
    # every start and goal of the paper's A, B and C: bodies clear by >= 0.15 m; the nearest
    # obstacle of each (A's goal lowers the grapple close to the ground, B's goal is above the
    # +y_0 pile)
    nearest = {("A", "start"): "bunk_floor", ("A", "goal"): "ground",
               ("B", "start"): "stake_+y_2", ("B", "goal"): "pile_0",
               ("C", "start"): "pile_0", ("C", "goal"): "stake_+y_2"}
    names = S.obstacle_names(SITE)
    reach = _max_reach()
    for name, which in POSES:
        m = jaxdp.maneuver(name)
        x = initial_state(m) if which == "start" else goal_state(m)
        d = np.asarray(_distances(x, SITE, P, R))
        body, obstacle = np.unravel_index(d.argmin(), d.shape)
        assert d.min() >= 0.15, (name, which, d.min())
        assert (names[obstacle], S.BODY_NAMES[body]) == (nearest[name, which], "payload")
        tip = np.asarray(jaxdp.model.boom_tip_position(x[JOINTS], P))
        assert math.hypot(tip[0], tip[1]) <= reach
        assert SITE.ground_z < tip[2]
    # B's goal is above the +y_0 pile's footprint, B's start above the bunk between the stakes
    m = np.asarray(S.body_positions(goal_state(jaxdp.maneuver("B")), P))[2]
    lo = SITE.piles.center[0] - SITE.piles.half_size[0]
    hi = SITE.piles.center[0] + SITE.piles.half_size[0]
    assert np.all(m[:2] > lo[:2]) and np.all(m[:2] < hi[:2])
    m = np.asarray(S.body_positions(initial_state(jaxdp.maneuver("B")), P))[2]
    ls = SITE.load_space
    assert ls.x_min < m[0] < ls.x_max and abs(m[1]) < ls.half_width
    assert abs(m[2] - (ls.floor_z + ls.stake_height)) < 0.05  # at the stakes' top


def _max_reach():
    """The boom tip's largest horizontal distance from the column over the joint ranges (lift
    and fold on a fine grid, the telescope out)."""
    th2, th3 = np.meshgrid(np.linspace(P.joint_lower[1], P.joint_upper[1], 400),
                           np.linspace(P.joint_lower[2], P.joint_upper[2], 400))
    e = P.joint_upper[3] + P.d4cte
    r = -P.a1 + P.a2 * np.cos(th2) - P.a3 * np.sin(th2 + th3) + e * np.cos(th2 + th3)
    return float(r.max())


def test_piles_and_load_space_are_within_reach():
    # the grapple, hanging still, can reach the top of every pile and the bunk floor with its
    # payload 0.2 m clear, in a pose within the crane's joint ranges and clear of the site;
    # at that height the crane reaches no nearer than 1.77 m from its column, so the floor's
    # first 0.8 m behind the headboard is out of reach
    assert 9.0 < _max_reach() < 9.2
    lift = P.l1 + P.l2  # the boom tip is this far above m when the grapple hangs still
    ls = SITE.load_space
    targets = {f"pile_{i}": c + np.array([0.0, 0.0, h[2] + R.payload + 0.2])
               for i, (c, h) in enumerate(zip(SITE.piles.center, SITE.piles.half_size))}
    for x in (ls.x_min + 0.8, (ls.x_min + ls.x_max) / 2, ls.x_max - 0.5):
        targets[f"floor at x = {x:.2f}"] = np.array([x, 0.0, ls.floor_z + R.payload + 0.2])
    lo, hi = np.asarray(P.joint_lower), np.asarray(P.joint_upper)
    candidates, owners = [], []
    for name, m in targets.items():
        tip = m + np.array([0.0, 0.0, lift])
        for d4 in np.linspace(0.0, P.joint_upper[3], 11):
            for q in _ik(tip, d4):
                np.testing.assert_allclose(jaxdp.model.boom_tip_position(q, P), tip, atol=1e-9)
                if np.all(q >= lo) and np.all(q <= hi):
                    candidates.append(q)
                    owners.append(name)
    xs = make_state(np.array(candidates), np.zeros((len(candidates), 4)),
                    np.zeros((len(candidates), 4)))
    clear = np.asarray(jax.jit(jax.vmap(S.clearance, in_axes=(0, None, None, None)))(
        xs, SITE, P, R))
    for name in targets:
        mine = clear[[o == name for o in owners]]
        assert mine.size and mine.max() >= 0.15, (name, mine)
