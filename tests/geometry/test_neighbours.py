"""PointTree (the scipy-free neighbour queries of layout and check) against scipy's cKDTree."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from reflectorcli.geometry.neighbours import PointTree


def _cases(seed: int, trials: int):
    rng = np.random.default_rng(seed)
    for _ in range(trials):
        # rounded coordinates: many equal distances, and distances exactly at a bound
        xy = np.unique(np.round(rng.uniform(0, 20, (int(rng.integers(1, 200)), 2)), int(rng.integers(0, 3))), axis=0)
        q = np.round(rng.uniform(-2, 22, (30, 2)), int(rng.integers(0, 3)))
        yield xy, q


@pytest.mark.parametrize("k", [1, 2, 16])
@pytest.mark.parametrize("bound", [np.inf, 0.5, 1.0, 2.5])
def test_query_gives_the_kdtrees_distances(k, bound):
    for xy, q in _cases(k, 40):
        d1, i1 = cKDTree(xy).query(q, k=k, distance_upper_bound=bound)
        d2, i2 = PointTree(xy).query(q, k=k, distance_upper_bound=bound)
        assert np.array_equal(d1, d2)
        # indices agree except between points at exactly the same distance
        differ = i1 != i2
        assert np.array_equal(d1[differ], d2[differ])
        assert np.all((i2 == len(xy)) == np.isinf(d2))


def test_pairs_and_balls_are_the_kdtrees():
    for xy, q in _cases(7, 60):
        a, b = cKDTree(xy), PointTree(xy)
        for r in (0.5, 1.0, 2.5, 3.0):
            p = a.query_pairs(r, output_type="ndarray")
            assert np.array_equal(p[np.lexsort((p[:, 1], p[:, 0]))], b.query_pairs(r))
            for point in q[:4]:
                assert sorted(a.query_ball_point(point, r)) == b.query_ball_point(point, r)


def test_bounds_at_exact_distances():
    t = PointTree(np.array([[0.0, 0.0], [1.5, 2.0], [3.0, 4.0]]))
    # a radius holds a point at exactly its distance, an upper bound does not (as cKDTree)
    assert t.query_pairs(2.5).tolist() == [[0, 1], [1, 2]]
    assert t.query_ball_point((0.0, 0.0), 2.5) == [0, 1]
    d, i = t.query(np.array([[0.0, 0.0]]), k=3, distance_upper_bound=2.5)
    assert d.tolist() == [[0.0, np.inf, np.inf]] and i.tolist() == [[0, 3, 3]]


def test_single_point_and_empty_shapes():
    t = PointTree(np.array([[0.0, 0.0], [2.0, 0.0]]))
    d, i = t.query((1.5, 0.0))
    assert (d, i) == (0.5, 1)
    d, i = t.query((1.5, 0.0), k=2)
    assert d.tolist() == [0.5, 1.5] and i.tolist() == [1, 0]
    e = PointTree(np.zeros((0, 2)))
    d, i = e.query(np.array([[0.0, 0.0]]), k=2)
    assert np.isinf(d).all() and (i == 0).all()
