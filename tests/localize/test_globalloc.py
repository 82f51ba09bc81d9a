"""Global localization: hand-built layouts (periodic, broken symmetry, 180 deg symmetric) and
scans from every sampled road pose of small maps: correct or refusing, never wrong."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reflectorcli.localize.globalloc import GlobalLocalizer, simulate_scan

NOISE = dict(range_std_m=0.005, bearing_std_rad=math.radians(0.05), max_range_m=12.0)


def _row(n: int = 30, moved: int | None = None) -> np.ndarray:
    """Poles on both sides of a straight road along x, 1 m apart (0.5 m off the centre)."""
    xy = np.array([[x, s * 0.5] for x in range(n) for s in (1, -1)], float)
    if moved is not None:
        xy[2 * moved] += (0.35, 0.0)
    return xy


def _wrong(res, truth) -> bool:
    return res.ok and (math.hypot(res.pose[0] - truth[0], res.pose[1] - truth[1]) > 0.1
                       or abs(math.remainder(res.pose[2] - truth[2], 2 * math.pi)) > math.radians(2))


def test_periodic_row_is_ambiguous():
    gl = GlobalLocalizer(_row(), **NOISE)
    rng = np.random.default_rng(3)
    truth = (14.3, 0.0, 0.0)
    r, b, _ = simulate_scan(gl, truth, rng)
    res = gl.localize(r, b)
    assert not res.ok and res.reason == "ambiguous"
    assert len(res.alike) >= 2
    # the look-alikes are the scene shifted by whole spacings (or turned round about a pole pair)
    for x, y, h in res.alike:
        assert abs(y) < 0.05
        turned = abs(math.remainder(h - math.pi, 2 * math.pi)) < 0.05
        assert turned or abs(math.remainder(h, 2 * math.pi)) < 0.05
        assert abs(math.remainder((x if not turned else -x) - truth[0], 1.0)) < 0.05


def test_one_moved_reflector_makes_it_unique_near_it():
    gl = GlobalLocalizer(_row(moved=15), **NOISE)
    rng = np.random.default_rng(4)
    truth = (14.6, 0.05, 0.02)
    r, b, _ = simulate_scan(gl, truth, rng)
    res = gl.localize(r, b)
    assert res.ok, res
    assert not _wrong(res, truth)
    assert res.std_m is not None and res.std_m < 0.02


def _lane(rng: np.random.Generator, n: int = 24, jitter: float = 0.2) -> tuple[np.ndarray, list[tuple[float, float, float]]]:
    """An L of two roads (x from 0 to n along y = 0, then y up to n/2 along x = n) with poles
    1 m apart on both sides, each moved along its road by up to ``jitter``; the lidar poses every
    0.5 m of both roads in both directions."""
    xy = [[x + rng.uniform(-jitter, jitter), s * 0.6] for x in range(n) for s in (1, -1)]
    xy += [[n + s * 0.6, y + rng.uniform(-jitter, jitter)] for y in range(2, n // 2) for s in (1, -1)]
    poses = [(x, 0.0, h) for x in np.arange(0.5, n - 0.5, 0.5) for h in (0.0, math.pi)]
    poses += [(float(n), y, h) for y in np.arange(1.5, n // 2 - 1, 0.5) for h in (math.pi / 2, -math.pi / 2)]
    return np.array(xy), poses


def test_crossing_symmetric_under_180_degrees_is_ambiguous():
    # a + crossing with the same poles on all four arms, symmetric under a half turn about the
    # centre: a pose and its half-turned image see the same scan
    arm = [(d + rng_off, s * 0.6) for d, rng_off in zip(range(1, 9), (0.0, 0.1, -0.15, 0.2, 0.0, -0.1, 0.15, 0.05))
           for s in (1, -1)]
    pts = []
    for a in (0.0, math.pi / 2, math.pi, -math.pi / 2):
        c, s_ = math.cos(a), math.sin(a)
        pts += [(c * x - s_ * y, s_ * x + c * y) for x, y in arm]
    # break the quarter-turn symmetry (keep the half turn): the x arms get one pole more
    pts += [(9.5, 0.6), (-9.5, -0.6)]
    gl = GlobalLocalizer(np.array(pts), **NOISE)
    truth = (3.3, 0.05, 0.1)
    r, b, _ = simulate_scan(gl, truth, np.random.default_rng(6))
    res = gl.localize(r, b)
    assert not res.ok and res.reason == "ambiguous"
    turned = (-truth[0], -truth[1], truth[2] + math.pi)
    for want in (truth, turned):
        assert any(math.hypot(p[0] - want[0], p[1] - want[1]) < 0.05
                   and abs(math.remainder(p[2] - want[2], 2 * math.pi)) < 0.01 for p in res.alike)


def test_near_region_answers_within_it_on_a_periodic_row():
    gl = GlobalLocalizer(_row(), **NOISE)
    truth = (14.3, 0.0, 0.0)
    r, b, _ = simulate_scan(gl, truth, np.random.default_rng(7))
    res = gl.localize(r, b, near=(14.2, 0.1, 0.05), radius_m=0.4, heading_tol_rad=math.radians(10))
    assert res.ok and not _wrong(res, truth)
    far = gl.localize(r, b, near=(40.0, 5.0, 0.0), radius_m=0.4)
    assert not far.ok and far.reason == "no_match"


def test_too_few_and_no_match():
    rng = np.random.default_rng(8)
    xy, _ = _lane(rng)
    gl = GlobalLocalizer(xy, **NOISE)
    assert gl.localize([2.0, 3.0], [0.1, 1.0]).reason == "too_few"
    # detections of a layout that is not this one: a triangle of 0.3 m sides nowhere in the lane
    r = np.array([1.0, 1.2, 1.1, 5.0])
    b = np.array([0.0, 0.25, -0.2, 2.0])
    res = gl.localize(r, b)
    assert not res.ok and res.reason in ("no_match", "ambiguous")


@pytest.mark.parametrize("miss, n_false", [(0.0, 0), (0.05, 1), (0.1, 2)])
def test_every_road_pose_of_a_lane_never_wrong(miss, n_false):
    rng = np.random.default_rng(9)
    xy, poses = _lane(rng)
    gl = GlobalLocalizer(xy, **NOISE)
    ok = wrong = 0
    for p in poses:
        r, b, _ = simulate_scan(gl, p, rng, miss_prob=miss, n_false=n_false)
        res = gl.localize(r, b, miss_prob=miss)
        wrong += _wrong(res, p)
        ok += res.ok
    assert wrong == 0
    # the jittered lane is mostly unique: the localizer must answer, not only refuse
    assert ok >= 0.5 * len(poses), (ok, len(poses))


def test_every_road_pose_of_a_periodic_lane_refuses():
    rng = np.random.default_rng(10)
    xy, poses = _lane(rng, jitter=0.0)
    gl = GlobalLocalizer(xy, **NOISE)
    for p in poses[::3]:
        r, b, _ = simulate_scan(gl, p, rng, miss_prob=0.05, n_false=1)
        res = gl.localize(r, b, miss_prob=0.05)
        assert not _wrong(res, p)
