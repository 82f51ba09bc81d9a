"""Tracking through a drive (scan --map): odometry between frames, anchoring by a globally
unique fix, global fallback; never a wrong kept pose, with a right, a missing or a wrong prior."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reflectorcli.localize.globalloc import GlobalLocalizer, simulate_scan
from reflectorcli.localize.localizer import Localizer
from reflectorcli.localize.track import _compose, _inverse, track

NOISE = dict(range_std_m=0.005, bearing_std_rad=math.radians(0.05), max_range_m=12.0)
MOUNT = (0.3, 0.0, 0.0)


def _drive(rng: np.random.Generator, jitter: float):
    """Poles along a lane (x from 0 to 30, 1 m apart, each moved along the lane by up to
    ``jitter``); the base drives along y = 0 from x = 1 to 27 at 0.1 m per frame; odometry with a
    small drift and a different origin (odom = base pose relative to its start)."""
    xy = np.array([[x + rng.uniform(-jitter, jitter), s * 0.6] for x in range(31) for s in (1, -1)])
    base = [(1.0 + 0.1 * k, 0.02 * math.sin(0.05 * k), 0.01 * math.cos(0.07 * k)) for k in range(261)]
    start = base[0]
    odom = []
    for b in base:
        rel = _compose(_inverse(start), b)
        odom.append((rel[0] * 1.002, rel[1], rel[2]))  # 0.2 % odometer scale error
    lidar = [_compose(b, MOUNT) for b in base]
    return xy, lidar, np.array(odom)


def _run(xy, lidar, odom, rng, prior):
    gl = GlobalLocalizer(xy, **NOISE)
    loc = Localizer(xy, **NOISE)
    scans = [simulate_scan(gl, p, rng, miss_prob=0.03, n_false=1)[:2] for p in lidar]
    times = np.arange(len(lidar)) * 0.1
    return track(loc, gl, scans, times, odom=odom, mount=MOUNT, prior=prior, miss_prob=0.03)


def _errors(poses, lidar):
    wrong = 0
    for fp, truth in zip(poses, lidar):
        if fp.ok:
            assert fp.pose is not None
            e = math.hypot(fp.pose[0] - truth[0], fp.pose[1] - truth[1])
            eh = abs(math.remainder(fp.pose[2] - truth[2], 2 * math.pi))
            wrong += e > 0.1 or eh > math.radians(2)
    return wrong


@pytest.mark.parametrize("prior_kind", ["right", "none", "turned", "one_spacing_off"])
def test_drive_tracked_start_to_end_no_wrong_fix(prior_kind):
    rng = np.random.default_rng(11)
    xy, lidar, odom = _drive(rng, jitter=0.2)
    p0 = lidar[0]
    prior = {"right": p0, "none": None, "turned": (p0[0], p0[1], p0[2] + math.pi / 2),
             "one_spacing_off": (p0[0] + 1.0, p0[1], p0[2])}[prior_kind]
    poses = _run(xy, lidar, odom, rng, prior)
    assert _errors(poses, lidar) == 0
    ok = [fp.ok for fp in poses]
    # anchored early (the jittered lane is unique nearly everywhere) and tracked to the end
    assert all(ok[:5])  # the backward pass locates the start too
    assert all(ok[-50:])
    assert sum(ok) >= 0.97 * len(ok)
    assert {fp.mode for fp in poses if fp.ok} <= {"tracking", "global"}
    assert all(fp.reason for fp in poses if not fp.ok)


def test_periodic_lane_never_keeps_a_wrong_fix_from_a_wrong_prior():
    rng = np.random.default_rng(12)
    xy, lidar, odom = _drive(rng, jitter=0.0)
    lidar, odom = lidar[:50], odom[:50]  # every frame needs a global check here: a short drive
    p0 = lidar[0]
    poses = _run(xy, lidar, odom, rng, (p0[0] + 1.0, p0[1], p0[2]))
    assert _errors(poses, lidar) == 0
    # a periodic lane cannot be told apart from itself one spacing on: refused, ambiguous
    assert any(not fp.ok and fp.reason == "ambiguous" for fp in poses)
