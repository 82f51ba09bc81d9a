"""The uniqueness proof of ``check`` (issue 25 part B) against a brute-force oracle.

The oracle shares nothing with :mod:`reflectorcli.coverage.unique` but the list of poses: every
pose's view comes from the point rule (:func:`~reflectorcli.geometry.visibility.visibility_reasons`,
shapely line of sight), and every pair of poses is compared directly (distance, heading, count,
and a one-to-one match within the tolerance: a perfect matching on the "within tol" graph,
:func:`scipy.optimize.linear_sum_assignment` on 0/1 costs).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers_cli import ROOT
from helpers_maps import topo_from
from scipy.optimize import linear_sum_assignment

from reflectorcli.coverage.intervals import check_coverage
from reflectorcli.coverage.unique import (
    APART_DEG,
    APART_M,
    ambiguous_gaps,
    check_unique,
    road_poses,
    with_ambiguous_gaps,
)
from reflectorcli.geometry.visibility import LidarRule, shapes_of, visibility_reasons
from reflectorcli.geometry.visibility_brute import _shapely_sight
from reflectorcli.model.layout import Layout
from reflectorcli.model.topology import load_map
from reflectorcli.planning.placement import generate_layout


def custom_layout(topo, xy) -> Layout:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    n = len(xy)
    return Layout(map_name=topo.name, diameter=0.08, height=0.2, ids=tuple(f"T{k}" for k in range(n)), xy=xy,
                  road=(None,) * n, node=(None,) * n, side=("extra",) * n, calibration_nodes=(), start_roles=(),
                  dropped=())


def brute_views(topo, layout, step):
    """Per pose (the proof's own list), the visible reflectors by the point rule, in the lidar frame."""
    poses = road_poses(topo, step)
    refl = shapes_of(topo, layout)
    rule = LidarRule.from_lidar(topo.lidar)
    sight = _shapely_sight([o.polygon for o in topo.obstacles])
    views = []
    for p in range(len(poses)):
        lp = poses.lidar[p]
        psi = float(poses.heading[p])
        seen = np.flatnonzero(visibility_reasons(lp, psi, refl, rule, sight=sight) == 0)
        d = refl.xy[seen] - lp
        c, s = math.cos(psi), math.sin(psi)
        views.append(np.column_stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c]))
    return poses, views


def brute_ambiguous(poses, views, tol):
    """Every pair of poses compared directly: number of look-alikes per pose."""
    n = len(views)
    count = np.array([len(v) for v in views])
    alike = np.zeros(n, dtype=np.int64)
    for i in range(n):
        for j in range(i + 1, n):
            if count[i] != count[j]:
                continue
            far = (math.hypot(*(poses.lidar[i] - poses.lidar[j])) > APART_M + 1e-9
                   or abs(math.remainder(poses.heading[i] - poses.heading[j], 2 * math.pi))
                   > math.radians(APART_DEG) + 1e-9)
            if not far:
                continue
            a, b = views[i], views[j]
            if len(a):
                d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
                cost = (d > tol + 1e-12).astype(float)
                r, c = linear_sum_assignment(cost)
                if cost[r, c].sum() > 0:
                    continue
            alike[i] += 1
            alike[j] += 1
    return alike


def proof(topo, layout, step=0.25, tol=0.05):
    res = check_coverage(topo, layout)
    return check_unique(topo, res, layout.xy, step=step, tol=tol), res


def row_map(length=12.0, max_range=4.0, mount=0.0):
    return topo_from({"roads": [{"id": "r", "points": [[0, 0], [length, 0]]}],
                      "lidar": {"max_range_m": max_range, "mount_x_m": mount}})


def test_periodic_row_is_ambiguous_everywhere():
    topo = row_map()
    xy = [(x + 0.5, 0.7) for x in range(-8, 20)]  # one row, on the left going "+", far past both ends
    u, _ = proof(topo, custom_layout(topo, xy))
    assert u.ambiguous.all()
    assert u.share == 1.0
    assert [(s.road, s.direction) for s in u.stretches] == [("r", "+"), ("r", "-")]
    # the nearest look-alike of the middle pose is one spacing away, same heading
    mid = u.stretches[0]
    x, y, h = mid.alike[0]
    assert abs(h) < 1e-9 and y == 0.0 and abs(abs(x - 6.0) - 1.0) < 1e-6


def test_row_with_one_reflector_moved_is_unique_near_it():
    topo = row_map()
    xy = [(x + 0.5, 0.7) for x in range(-8, 20)]
    moved = xy.index((6.5, 0.7))
    xy[moved] = (6.5, 1.1)
    lay = custom_layout(topo, xy)
    u, res = proof(topo, lay)
    _, views = brute_views(topo, lay, 0.25)
    sees = np.array([np.any(np.hypot(v[:, 0], v[:, 1]) >= 0) and len(v) > 0 for v in views])
    # poses that see the moved reflector (by the point rule) are unique; the others are not
    seen_moved = []
    refl = shapes_of(topo, lay)
    rule = LidarRule.from_lidar(topo.lidar)
    for p in range(len(u.poses)):
        seen_moved.append(bool(visibility_reasons(u.poses.lidar[p], float(u.poses.heading[p]), refl, rule)[moved] == 0))
    seen_moved = np.array(seen_moved)
    assert sees.all()
    assert seen_moved.any() and (~seen_moved).any()
    assert not u.ambiguous[seen_moved].any()
    # far from it, a pose one spacing further away looks the same: still ambiguous
    far = (u.poses.lidar[:, 0] <= 1.0) | (u.poses.lidar[:, 0] >= 11.0)
    assert u.ambiguous[far].all()
    assert 0 < u.share < 1


def test_symmetric_crossing_pairs_each_pose_with_its_half_turn():
    rng = np.random.default_rng(5)
    topo = topo_from({"roads": [{"id": "ew", "points": [[-6, 0], [6, 0]]}, {"id": "ns", "points": [[0, -6], [0, 6]]}],
                      "lidar": {"max_range_m": 30.0, "mount_x_m": 0.3}})
    half = rng.uniform(-7, 7, size=(14, 2))
    half = half[(np.abs(half[:, 0]) > 0.8) & (np.abs(half[:, 1]) > 0.8)]  # off the corridors
    xy = np.concatenate([half, -half])  # 180 degree symmetric about the crossing
    lay = custom_layout(topo, xy)
    u, _ = proof(topo, lay)
    assert u.ambiguous.all()
    # every pose's look-alikes are exactly its half-turn (the layout has no other symmetry)
    assert (u.alike_count == 1).all()
    # the half turn of a lidar pose (x, y, psi) is (-x, -y, psi + 180): the stretch's middle pose's
    # one look-alike is that
    for st in u.stretches:
        assert len(st.alike) == 1
        x, y, h = st.alike[0]
        road = st.road
        sign = 1 if st.direction == "+" else -1
        # the middle pose of a whole-road stretch sits at the crossing, the lidar 0.3 m ahead
        u_dir = (1.0, 0.0) if road == "ew" else (0.0, 1.0)
        mx, my = 0.3 * sign * u_dir[0], 0.3 * sign * u_dir[1]
        assert (x, y) == pytest.approx((-mx, -my), abs=1e-6)
        want = math.degrees(math.atan2(sign * u_dir[1], sign * u_dir[0])) + 180.0
        assert math.remainder(h - want, 360.0) == pytest.approx(0.0, abs=1e-6)


def _oracle_case(topo, layout, step=0.25, tol=0.05):
    u, _ = proof(topo, layout, step, tol)
    poses, views = brute_views(topo, layout, step)
    want = brute_ambiguous(poses, views, tol)
    np.testing.assert_array_equal(u.alike_count, want)
    np.testing.assert_array_equal(u.ambiguous, want > 0)
    return u


def test_oracle_on_random_small_maps():
    rng = np.random.default_rng(11)
    for trial in range(4):
        topo = topo_from({
            "roads": [{"id": "a", "points": [[0, 0], [8, 0], [8, 5]]}, {"id": "b", "points": [[0, 4], [6, 4]]}],
            "obstacles": [{"id": "box", "kind": "shelf", "rect": [2, 1.5, 5, 2.5]}],
            "lidar": {"max_range_m": float(rng.choice([4.0, 6.0, 30.0])), "mount_x_m": 0.3,
                      "fov_deg": float(rng.choice([360.0, 270.0]))}})
        # a lattice with a few reflectors moved: look-alikes of both kinds
        xy = np.array([(x + 0.5, y) for x in range(-1, 9) for y in (-0.6, 0.6, 3.4, 4.6)], dtype=float)
        jiggle = rng.choice(len(xy), size=trial, replace=False)
        xy[jiggle] += rng.uniform(-0.3, 0.3, size=(trial, 2))
        _oracle_case(topo, custom_layout(topo, xy))


# front-270 at 0.25 m puts some lidar poses exactly where a sight line grazes a rack's corner,
# and floating point decides those both ways (the oracle's shapely test, the exact shadows): a step
# off the lattice keeps every sample off such boundaries
@pytest.mark.parametrize(("name", "step"), [("fine-0.5m", 0.25), ("front-270", 0.2371)])
def test_oracle_on_example_maps(name, step):
    topo = load_map(ROOT / "maps" / f"{name}.yaml")
    u = _oracle_case(topo, generate_layout(topo), step=step)
    assert len(u.poses) > 100


def test_tolerance_decides_a_near_match():
    topo = row_map(length=3.0, max_range=30.0)
    xy = [(0.5, 0.7), (1.5, 0.7), (2.5, -0.7), (-5.0, 3.0), (8.0, 3.0)]
    lay = custom_layout(topo, xy)
    strict, _ = proof(topo, lay, tol=0.0)
    loose, _ = proof(topo, lay, tol=1.0)
    assert strict.share <= loose.share
    assert loose.share > 0


def test_ambiguity_grows_with_the_tolerance():
    """Views that match within a tolerance match within any larger one: the ambiguous set and
    every pose's look-alike count can only grow."""
    rng = np.random.default_rng(21)
    topo = topo_from({"roads": [{"id": "a", "points": [[0, 0], [10, 0]]}, {"id": "b", "points": [[5, -4], [5, 4]]}],
                      "lidar": {"max_range_m": 5.0, "mount_x_m": 0.2}})
    xy = np.array([(x + 0.5, y) for x in range(-2, 12) for y in (-0.6, 0.6)]
                  + [(x, y + 0.5) for x in (4.4, 5.6) for y in range(-5, 5)], dtype=float)
    xy += rng.normal(0.0, 0.03, size=xy.shape)
    lay = custom_layout(topo, xy)
    prev = None
    for tol in (0.0, 0.02, 0.05, 0.1, 0.2):
        u, _ = proof(topo, lay, tol=tol)
        if prev is not None:
            assert (u.ambiguous | ~prev.ambiguous).all()
            assert (u.alike_count >= prev.alike_count).all()
        prev = u
    assert prev is not None and prev.share > 0


def test_require_unique_turns_stretches_into_gaps():
    topo = row_map()
    lay = custom_layout(topo, [(x + 0.5, 0.7) for x in range(-8, 20)] + [(x + 0.5, -0.7) for x in range(-8, 20)])
    u, res = proof(topo, lay)
    gaps = ambiguous_gaps(u)
    assert gaps and all(g.reason == "ambiguous" for g in gaps)
    assert res.passed
    failed = with_ambiguous_gaps(topo, res, u)
    assert not failed.passed
    assert {g.reason for g in failed.gaps} == {"ambiguous"}
    assert failed.gaps[0].direction == "+" and failed.gaps[-1].direction == "-"


def test_unique_layout_has_no_stretch():
    rng = np.random.default_rng(3)
    topo = row_map(length=6.0, max_range=30.0)
    xy = np.column_stack([rng.uniform(-3, 9, 12), rng.choice([-1.0, 1.0], 12) * rng.uniform(0.6, 2.0, 12)])
    u, _ = proof(topo, custom_layout(topo, xy))
    assert u.unique and not u.stretches and u.share == 0.0
