"""The path-following variant's geometry (`jaxdp.planning.constrained.path_distance`,
`Corridor`): the distance to a joint-space polyline against a NumPy brute force (each segment
sampled finely), its gradient against central differences in float64 (and 0, not NaN, on the
path), its row of the constraint vector, and bad corridors named. The planned moves are in
tests/test_cycle_move.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.planning.constrained import (
    Constraints,
    Corridor,
    constraint_values,
    corridor_along,
    path_distance,
    plan_constrained,
)

P = jaxdp.CraneParams()
# a global path's shape: five vertices in (th1, th2, th3 [rad], d4 [m]), one zero-length
# segment (a repeated vertex)
VERTICES = np.array([[0.0, 0.96, -1.97, 0.5], [0.3, 0.9, -1.8, 0.9], [0.3, 0.9, -1.8, 0.9],
                     [0.6, 0.7, -1.7, 1.2], [0.79, 0.61, -1.62, 1.5]])


def _brute_force(q, vertices, samples=200_001):
    """min over every segment sampled at `samples` points of the distance to q, (n,)."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    best = np.full(len(q), np.inf)
    for a, b in zip(vertices[:-1], vertices[1:]):
        points = a + t * (b - a)  # (S, 4)
        d2 = ((q[:, None, :] - points[None]) ** 2).sum(-1)
        best = np.minimum(best, d2.min(axis=1))
    return np.sqrt(best)


def _queries(n=60, seed=7):
    """Poses near the path (off its segments, beyond its ends, by its corners) and on it."""
    rng = np.random.default_rng(seed)
    k = rng.integers(0, len(VERTICES) - 1, n)
    t = rng.uniform(-0.3, 1.3, n)[:, None]  # some past a segment's ends
    on = VERTICES[k] + t * (VERTICES[k + 1] - VERTICES[k])
    q = on + rng.normal(0.0, 0.08, (n, 4))
    return np.concatenate([q, VERTICES, VERTICES[:2].mean(0, keepdims=True)])


def test_the_distance_to_the_polyline_is_the_brute_forces():
    q = _queries()
    d = np.asarray(jax.vmap(lambda p: path_distance(p, jnp.asarray(VERTICES)))(jnp.asarray(q)))
    np.testing.assert_allclose(d, _brute_force(q, VERTICES), atol=1e-9)
    assert np.all(d[-len(VERTICES) - 1:] <= 1e-15)  # on the path: its vertices, a midpoint
    # a polyline of one segment: the distance to a segment; of two equal vertices: to a point
    a, b = VERTICES[0], VERTICES[1]
    np.testing.assert_allclose(path_distance(q[0], jnp.stack([a, b])),
                               _brute_force(q[:1], np.stack([a, b]))[0], atol=1e-9)
    np.testing.assert_allclose(path_distance(q[0], jnp.stack([a, a])),
                               np.linalg.norm(q[0] - a), atol=1e-14)


def test_its_gradient_is_the_central_differences_and_zero_on_the_path():
    vertices = jnp.asarray(VERTICES)
    grad = jax.grad(path_distance)
    eps = 1e-6
    for q in _queries(20, seed=8)[:20]:
        g = np.asarray(grad(jnp.asarray(q), vertices))
        fd = np.array([(path_distance(q + eps * e, vertices) - path_distance(q - eps * e, vertices))
                       / (2 * eps) for e in np.eye(4)])
        np.testing.assert_allclose(g, fd, atol=1e-7)
        assert abs(np.linalg.norm(g) - 1.0) < 1e-9  # a unit vector off the path
    # on the path finite, not NaN (the augmented Lagrangian's Jacobians): 0 at a vertex
    assert np.all(np.asarray(grad(vertices[1], vertices)) == 0.0)
    for q in VERTICES[1], VERTICES[:2].mean(0):
        assert np.all(np.isfinite(np.asarray(jax.jacfwd(path_distance)(jnp.asarray(q),
                                                                          vertices))))


def test_the_corridors_row_of_the_constraint_vector():
    corridor = corridor_along(VERTICES, 0.02)
    q = _queries(5, seed=9)[0]
    x = jnp.zeros(12).at[0:8:2].set(q)
    g = constraint_values(x, jnp.zeros(4), P, Constraints(), corridor=corridor)
    d = _brute_force(q[None], VERTICES)[0]
    assert g.shape == (25,)  # 8 + 8 + 8 limits and ranges, then the corridor's one
    np.testing.assert_allclose(g[-1], d / 0.02 - 1.0, atol=1e-6)


@pytest.mark.parametrize("vertices, tol, name, words", [
    (VERTICES[:1], 0.02, "corridor", "at least 2 poses"),
    (VERTICES[:, :3], 0.02, "corridor", "at least 2 poses"),
    (np.where(np.eye(5, 4) > 0, np.nan, VERTICES), 0.02, "corridor", "finite"),
    (VERTICES, 0.0, "tol", "> 0"),
    (VERTICES, float("nan"), "tol", "finite number"),
])
def test_bad_corridors_are_named(vertices, tol, name, words):
    with pytest.raises(jaxdp.SettingError) as e:
        corridor_along(vertices, tol)
    assert e.value.name == name and words in str(e.value)


def test_a_corridor_of_the_wrong_shape_is_refused_before_planning():
    bad = Corridor(jnp.asarray(VERTICES[:1]), jnp.asarray(0.02))
    with pytest.raises(jaxdp.SettingError) as e:
        plan_constrained(jaxdp.maneuver("B"), P, jaxdp.PlannerConfig(steps=40), corridor=bad)
    assert e.value.name == "corridor" and "K >= 2" in str(e.value)
