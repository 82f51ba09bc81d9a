"""The interval sweep against a brute force over a fine grid, and the visibility module's
names (re-exported from the modules it was split into)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reflectorcli.geometry.sweep import sort_by_key, subtract_intervals

intervals = st.lists(st.tuples(st.integers(0, 3), st.integers(0, 40), st.integers(0, 40)), max_size=12)


def _arrays(rows):
    key = np.array([r[0] for r in rows], dtype=np.int64)
    lo = np.array([min(r[1], r[2]) / 4 for r in rows], dtype=float)
    hi = np.array([max(r[1], r[2]) / 4 for r in rows], dtype=float)
    return key, lo, hi


def _cover(key, lo, hi, k, grid):
    sel = key == k
    return np.any((grid[:, None] > lo[sel]) & (grid[:, None] < hi[sel]), axis=1)


@settings(max_examples=200, deadline=None)
@given(intervals, intervals)
def test_subtract_is_set_difference(a_rows, b_rows):
    a, b = _arrays(a_rows), _arrays(b_rows)
    key, lo, hi = subtract_intervals(*a, *b)
    grid = np.arange(0, 10.0, 0.125) + 0.0625  # between all end points (multiples of 0.25)
    for k in range(4):
        want = _cover(*a, k, grid) & ~_cover(*b, k, grid)
        got = _cover(key, lo, hi, k, grid)
        assert np.array_equal(got, want), k
    # disjoint, sorted, non-empty pieces per key
    for k in np.unique(key):
        s = key == k
        assert np.all(hi[s] > lo[s]) and np.all(lo[s][1:] > hi[s][:-1])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(-5, 5), st.integers(-10**6, 10**6)), max_size=30))
def test_sort_by_key_is_the_lexsort(rows):
    """Positions a millimetre apart or more (the sort resolves them to a nanometre; nearer ones
    may keep their given order)."""
    key = np.array([r[0] for r in rows], dtype=np.int64)
    pos = np.array([r[1] / 1000 for r in rows], dtype=float)
    order = sort_by_key(key, pos)
    assert sorted(order.tolist()) == list(range(len(rows)))
    pairs = list(zip(key[order].tolist(), pos[order].tolist()))
    assert pairs == sorted(pairs)


def test_every_name_stays_importable_from_visibility():
    from reflectorcli.geometry import visibility

    names = ["CYLINDER", "FLAT", "REFLECTOR_TYPES", "NEARER_TOL", "T_TOL", "REASONS", "Reflectors", "LidarRule",
             "angular_spans", "hidden_mask", "visible", "visibility_reasons", "Stretches", "candidate_stretches",
             "hidden_pieces", "subtract_stretches", "visible_stretches", "occlude", "Echoes", "scan_echoes",
             "cylinder_echoes", "resolve_echoes", "pairs_near", "shapes_of", "sight_shadows",
             # private helpers that code outside may have reached for
             "_wrap", "_TWO_PI", "_sort_by_key", "_frame", "_quad_ge0", "_hidden_raw", "_largest_free",
             "_incidence_cos", "_apparent_ok", "_dist_to_segment", "F", "SightArg"]
    missing = [n for n in names if not hasattr(visibility, n)]
    assert not missing
    for n in visibility.__all__:
        assert getattr(visibility, n) is not None


def test_echo_grouping_is_one_function():
    """A merged pair seen by the general model and by the simulator's cylinder path: the same
    returns (both group through echoes._merge_groups)."""
    from reflectorcli.geometry.echoes import cylinder_echoes, scan_echoes
    from reflectorcli.geometry.shapes import LidarRule

    rule = LidarRule(beam_width=0.02)
    b = np.array([0.0, 0.03, 1.0])
    d = np.array([3.0, 3.0, 5.0])
    det = np.ones(3, bool)
    e = scan_echoes(d * np.cos(b), d * np.sin(b), np.zeros(3, np.int8), np.full(3, 0.04), np.zeros(3), det, rule)
    c = cylinder_echoes(b, d, 0.04, det, rule)
    assert c is not None
    src, bearing, rng, clean = c
    assert src.tolist() == e.source.tolist() and clean.tolist() == e.clean.tolist()
    np.testing.assert_allclose(bearing, e.bearing, atol=1e-12)
    np.testing.assert_allclose(rng, e.range, atol=1e-12)
    assert e.merged.tolist() == [True, False]
