"""The simulator's compiled per-scan rule (sim/lidar_kernel) against the rule's numpy model
(geometry/visibility.scan_echoes) on random scenes: same returns, same sources, same clean flags."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reflectorcli.geometry.visibility import NEARER_TOL, LidarRule, scan_echoes
from reflectorcli.sim.lidar_kernel import returns, scan_rule

NO_I = np.zeros(0, dtype=np.int64)
NO_PLANES = np.zeros((0, 4, 3))


def _scene(seed: int, n: int, spread: float):
    rng = np.random.default_rng(seed)
    # rows of poles (the hard case: in line, overlapping in angle) plus scattered ones
    k = n // 2
    row = np.stack([np.arange(k) * rng.uniform(0.6, 1.2) + 1.0, np.full(k, rng.uniform(0.3, 0.8))], axis=1)
    free = rng.uniform(-spread, spread, size=(n - k, 2))
    return np.ascontiguousarray(np.concatenate([row, free]))


def _all_pairs(n: int):
    j, k = np.nonzero(~np.eye(n, dtype=bool))  # sorted by j, then k
    return np.ascontiguousarray(j.astype(np.int64)), np.ascontiguousarray(k.astype(np.int64))


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("footprint", [(0.0, 0.0), (0.02, 0.005)])
def test_kernel_returns_what_scan_echoes_returns(seed, footprint):
    xy = _scene(seed, 24, 8.0)
    radius = 0.04 if seed % 2 else 0.1
    heading = 0.3 * seed
    fov = 2 * math.pi if seed % 3 else math.radians(270.0)
    rule = LidarRule(min_range=0.2, max_range=12.0, resolution=math.radians(0.25), fov=fov,
                     beam_width=footprint[0], divergence=footprint[1])
    reach = min(rule.reach, 2 * radius / rule.resolution)
    x, y = 0.1, -0.2
    pj, pk = _all_pairs(len(xy))
    src, rng_, brg, cln, _edges = returns(xy[:, 0].copy(), xy[:, 1].copy(), x, y, heading, reach * reach,
                                          rule.min_range**2, NO_I, NO_PLANES, pj, pk, radius,
                                          math.pi if rule.full_circle else rule.fov / 2, rule.beam_width,
                                          rule.divergence, rule.resolution, NEARER_TOL)
    dx, dy = xy[:, 0] - x, xy[:, 1] - y
    d = np.hypot(dx, dy)
    rel = np.abs((np.arctan2(dy, dx) - heading + math.pi) % (2 * math.pi) - math.pi)
    detectable = (d <= reach) & (d >= rule.min_range) & (rel <= rule.fov / 2 if not rule.full_circle else True)
    e = scan_echoes(dx, dy, np.zeros(len(xy), np.int8), np.full(len(xy), radius), np.zeros(len(xy)), detectable,
                    rule)
    assert src.tolist() == e.source.tolist()
    assert cln.tolist() == e.clean.tolist()
    np.testing.assert_allclose(rng_, e.range, rtol=0, atol=1e-12)
    lidar_frame = (e.bearing - heading + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(brg, lidar_frame, rtol=0, atol=1e-12)


def test_two_poles_in_line_the_farther_returns_its_visible_part():
    # a pole 2 m ahead covers part of one 4 m ahead and 0.1 m aside (scan_echoes' doctest)
    xs, ys = np.array([2.0, 4.0]), np.array([0.0, 0.1])
    pj, pk = _all_pairs(2)
    src, rng_, brg, cln, edges = returns(xs, ys, 0.0, 0.0, 0.0, 100.0, 0.0, NO_I, NO_PLANES, pj, pk, 0.04, math.pi,
                                         0.0, 0.0, math.radians(0.25), NEARER_TOL)
    assert edges and src.tolist() == [0, 1] and cln.tolist() == [True, False]
    assert [round(float(b), 4) for b in brg] == [0.0, 0.0275]


NO_ZONES = np.zeros((0, 5))
_SRC = np.empty(1024, dtype=np.int64)
_CLEAN = np.empty(1024, dtype=np.bool_)


def _bufs():
    return _SRC, _CLEAN


def test_misses_and_noise_are_applied_to_the_returns_in_order():
    xs, ys = np.array([2.0, 0.0, -3.0]), np.array([0.0, 2.5, 0.0])
    pj, pk = _all_pairs(3)
    e = np.array([9.0, 1.0, 2.0, -1.0, -2.0, 9.0])
    args = (xs, ys, 0.0, 0.0, 0.0, 100.0, 0.0, NO_I, NO_PLANES, pj, pk, 0.04, math.pi, 0.0, 0.0, math.radians(0.25),
            NEARER_TOL)
    u = np.array([7.0, 0.9, 0.01, 0.9])
    rb, _edges, n_vis, used = scan_rule(*args, u, 1, 0.05, NO_ZONES, 0.0, 100.0, 30.0, e, 1, 0.01, 0.001, *_bufs())
    src, r, b = _SRC[:rb.shape[1]], rb[0], rb[1]
    assert n_vis == 3 and used == 3 and src.tolist() == [0, 2]  # the second is missed (its draw 0.01 < 0.05)
    np.testing.assert_allclose(r, [2.0 + 0.01, 3.0 + 0.02])
    np.testing.assert_allclose(b, [0.0 - 0.001, -math.pi - 0.002])


def test_false_returns_come_last_from_their_zone_by_its_poisson_count():
    # no reflector; one zone 2..3 x 0..1 with rate 1: u = 0.9 gives k = 2 (cdf 0.368, 0.736, 0.920)
    u = np.array([0.9, 0.5, 0.5, 0.0, 0.0])
    e = np.zeros(4)
    zones = np.array([[2.0, 0.0, 3.0, 1.0, 1.0]])
    rb, _edges, n_vis, used = scan_rule(
        np.zeros(0), np.zeros(0), 0.0, 0.0, 0.0, 100.0, 0.0, NO_I, NO_PLANES, NO_I, NO_I, 0.04, math.pi, 0.0, 0.0,
        math.radians(0.25), NEARER_TOL, u, 0, 0.0, zones, 0.0, 100.0, 30.0, e, 0, 0.01, 0.001, *_bufs())
    m = rb.shape[1]
    src, r, b, cl = _SRC[:m], rb[0], rb[1], _CLEAN[:m]
    assert n_vis == 0 and used == 5 and src.tolist() == [-1, -1] and cl.all()
    np.testing.assert_allclose(r, [math.hypot(2.5, 0.5), 2.0])
    np.testing.assert_allclose(b, [math.atan2(0.5, 2.5), 0.0])
    # beyond max_range of the zone: not drawn at all
    rb, *_rest, used = scan_rule(
        np.zeros(0), np.zeros(0), -40.0, 0.0, 0.0, 100.0, 0.0, NO_I, NO_PLANES, NO_I, NO_I, 0.04, math.pi, 0.0, 0.0,
        math.radians(0.25), NEARER_TOL, u, 0, 0.0, zones, 0.0, 100.0, 30.0, e, 0, 0.01, 0.001, *_bufs())
    assert rb.shape[1] == 0 and used == 0
