"""Invariants of the position fixes (hypothesis): a fix from exact data is exact, false returns
away from every reflector change nothing, detection order does not matter."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reflectorcli.localize.localizer import Localizer, two_reflector_fix, two_reflector_fix_sines

# a 1 m reflector grid around two crossing roads (the paper's layout pattern, 24 x 24 m)
GRID = np.array([(x + 0.5, y + 0.5) for x in range(-12, 12) for y in range(-12, 12)
                 if abs(y + 0.5) <= 0.5 or abs(x + 0.5) <= 0.5 or (x % 3 == 0 and y % 4 == 0)], float)
LOC = Localizer(GRID, range_std_m=0.01, bearing_std_rad=math.radians(0.1))

finite = dict(allow_nan=False, allow_infinity=False)


def measure(xy, pose):
    d = np.atleast_2d(xy) - np.asarray(pose[:2])
    return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0]) - pose[2]


def angle_diff(a, b):
    return abs(math.remainder(a - b, 2 * math.pi))


@settings(max_examples=200, deadline=None)
@given(w=st.floats(0.4, 3.0, **finite), k=st.floats(0.2, 15.0, **finite), lat=st.floats(-0.95, 0.95, **finite),
       line_dir=st.floats(-math.pi, math.pi, **finite), yaw=st.floats(-1.2, 1.2, **finite),
       ox=st.floats(-50, 50, **finite), oy=st.floats(-50, 50, **finite))
def test_two_reflector_fix_exact(w, k, lat, line_dir, yaw, ox, oy):
    c, s = math.cos(line_dir), math.sin(line_dir)
    left = np.array([-s, c])
    fwd = np.array([c, s])
    mid = np.array([ox, oy])
    a, b = mid + left * w / 2, mid - left * w / 2
    lidar = mid - fwd * k + left * lat * w / 2
    pose = (lidar[0], lidar[1], line_dir + yaw)
    (d1, d2), (alpha, beta) = measure(np.array([a, b]), pose)
    for fix in (two_reflector_fix, two_reflector_fix_sines):
        x, y, h = fix(a, b, d1, alpha, d2, beta)
        assert math.hypot(x - pose[0], y - pose[1]) < 1e-6 * (1 + k)
        assert angle_diff(h, pose[2]) < 1e-6


@st.composite
def scenes(draw):
    """A lidar on one of the roads, a prior within the association gates, a detection radius."""
    on_x = draw(st.booleans())
    t = draw(st.floats(-10, 10, **finite))
    lat = draw(st.floats(-0.3, 0.3, **finite))
    pose = (t, lat, 0.0) if on_x else (lat, t, 0.0)
    heading = draw(st.floats(-math.pi, math.pi, **finite))
    pose = (pose[0], pose[1], heading)
    err = (draw(st.floats(-0.15, 0.15, **finite)), draw(st.floats(-0.15, 0.15, **finite)),
           draw(st.floats(-math.radians(2), math.radians(2), **finite)))
    radius = draw(st.floats(1.5, 12.0, **finite))
    return np.array(pose), np.array(pose) + err, radius


@settings(max_examples=150, deadline=None)
@given(scenes())
def test_exact_detections_give_the_exact_pose(scene):
    pose, prior, radius = scene
    d = np.hypot(*(GRID - pose[:2]).T)
    idx = np.flatnonzero(d < radius)
    r, b = measure(GRID[idx], pose)
    f = LOC.locate(prior, r, b)
    assert f.ok, f.reason
    assert math.hypot(f.x - pose[0], f.y - pose[1]) < 1e-8
    assert angle_diff(f.heading, pose[2]) < 1e-9
    assert sorted(f.used.tolist()) == sorted(idx.tolist())


@settings(max_examples=100, deadline=None)
@given(scenes(), st.lists(st.tuples(st.floats(-12, 12, **finite), st.floats(-12, 12, **finite)), min_size=1,
                          max_size=4), st.randoms(use_true_random=False))
def test_false_returns_away_from_reflectors_change_nothing(scene, fakes, rnd):
    pose, prior, radius = scene
    fakes_xy = np.array(fakes)
    # keep fakes more than the coarse gate cap from every reflector, where the localizer sees them
    # (projected with the prior: its heading error moves a far fake sideways), and not on the lidar
    fr0, fb0 = measure(fakes_xy, pose)
    seen = np.stack([prior[0] + fr0 * np.cos(fb0 + prior[2]), prior[1] + fr0 * np.sin(fb0 + prior[2])], axis=1)
    far = np.min(np.hypot(fakes_xy[:, None, 0] - GRID[None, :, 0], fakes_xy[:, None, 1] - GRID[None, :, 1]), 1) > 0.46
    far &= np.min(np.hypot(seen[:, None, 0] - GRID[None, :, 0], seen[:, None, 1] - GRID[None, :, 1]), 1) > 0.46
    far &= np.hypot(*(fakes_xy - pose[:2]).T) > 0.2
    fakes_xy = fakes_xy[far]
    idx = np.flatnonzero(np.hypot(*(GRID - pose[:2]).T) < radius)
    r, b = measure(GRID[idx], pose)
    base = LOC.locate(prior, r, b)
    fr, fb = measure(fakes_xy, pose) if len(fakes_xy) else (np.zeros(0), np.zeros(0))
    rr, bb = np.r_[r, fr], np.r_[b, fb]
    order = list(range(len(rr)))
    rnd.shuffle(order)
    f = LOC.locate(prior, rr[order], bb[order])
    assert f.ok == base.ok
    assert f.rejected == base.rejected + len(fakes_xy)
    assert sorted(f.used.tolist()) == sorted(base.used.tolist())
    assert math.hypot(f.x - base.x, f.y - base.y) < 1e-9
    assert angle_diff(f.heading, base.heading) < 1e-9


values = st.one_of(st.floats(-5, 40, **finite), st.sampled_from([0.0, -1.0, math.nan, math.inf, -math.inf, 1e-12]))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(values, values), max_size=30),
       st.tuples(st.floats(-20, 20, **finite), st.floats(-20, 20, **finite), st.floats(-7, 7, **finite)))
def test_any_input_gives_a_fix_or_a_reason(dets, prior):
    r = np.array([d[0] for d in dets], float)
    b = np.array([d[1] for d in dets], float)
    f = LOC.locate(prior, r, b)
    if f.ok:
        assert np.isfinite([f.x, f.y, f.heading, f.std_m]).all()
        assert len(f.used) >= 2 and len(set(f.used.tolist())) == len(f.used)
        assert -math.pi <= f.heading <= math.pi
    else:
        assert f.reason and np.isnan(f.x)
    assert f.rejected == int(np.isfinite(r).sum()) - len(f.used)
    assert len(f.assoc) == len(r) and sorted(f.assoc[f.assoc >= 0].tolist()) == sorted(f.used.tolist())
