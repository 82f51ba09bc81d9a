"""The placement's spot merging without scipy: clusters and their lowest index."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from reflectorcli.model.layout import MERGE_TOL
from reflectorcli.planning.placement import _component_min, _merge


def test_component_min_is_the_lowest_index_of_each_component():
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(1, 80))
        m = int(rng.integers(0, 2 * n))
        a, b = rng.integers(0, n, m), rng.integers(0, n, m)
        _, label = connected_components(coo_matrix((np.ones(m), (a, b)), shape=(n, n)), directed=False)
        want = np.array([np.flatnonzero(label == label[i]).min() for i in range(n)])
        assert np.array_equal(_component_min(n, a.astype(np.int64), b.astype(np.int64)), want)


def test_merge_joins_spots_within_the_tolerance_in_chains():
    xy = np.array([[0.0, 0.0], [5.0, 5.0], [0.006, 0.0], [0.012, 0.0], [5.0, 5.0 + MERGE_TOL * 1.5]])
    rep, reps = _merge(xy)
    # 0-2-3 is one chain (each step under the tolerance, the ends beyond it); 1 and 4 stay apart
    assert rep.tolist() == [0, 1, 0, 0, 4]
    assert reps.tolist() == [0, 1, 4]
    rep, reps = _merge(np.zeros((0, 2)))
    assert len(rep) == 0 and len(reps) == 0
