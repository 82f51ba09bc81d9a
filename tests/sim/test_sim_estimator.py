"""The AGV's estimator: the fast tracking fix against the full localizer, and its fallbacks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers_cli import MISSIONS
from reflectorcli.sim import load_mission
from reflectorcli.sim.estimator import MismatchHandler, TrackingLocalizer
from reflectorcli.sim.runner import sim_parts
from reflectorcli.sim.sensors import Pool


@pytest.fixture(scope="module")
def parts():
    return sim_parts(load_mission(next(p for p in MISSIONS if p.stem == "pick-run")))


def scans(parts, n=60, seed=0):
    noise, uni = Pool(np.random.default_rng(seed)), Pool(np.random.default_rng(seed + 1), "uniform")
    rng = np.random.default_rng(seed + 2)
    out = []
    for _ in range(n):
        x, y, h = rng.uniform(2, 28), 6.0 + rng.normal(0, 0.05), rng.normal(0, 0.01)
        out.append(((x, y, h), parts.lidar.scan(x, y, h, noise, uni)))
    return out


def test_fast_fix_agrees_with_the_full_localizer(parts):
    tracker = TrackingLocalizer(parts.localizer)
    for (x, y, h), sc in scans(parts):
        prior = (x + 0.01, y - 0.01, h + 0.002)
        fast = tracker.locate(prior, sc.ranges, sc.bearings)
        full = parts.localizer.locate(prior, sc.ranges, sc.bearings)
        assert fast.ok and full.ok
        assert math.hypot(fast.x - x, fast.y - y) < 5 * fast.std_m + 1e-3
        assert math.hypot(fast.x - full.x, fast.y - full.y) < 0.01
        assert abs(fast.heading - h) < 0.01
        # the same contract: per-detection association, reflector indices, covariance
        assert len(fast.assoc) == len(sc.ranges) and set(fast.used.tolist()) <= set(sc.truth.tolist())
        assert fast.cov.shape == (3, 3) and fast.std_m > 0
    assert tracker.fast == 60 and tracker.full_calls == 0


def test_doubtful_scans_go_to_the_full_localizer(parts):
    tracker = TrackingLocalizer(parts.localizer)
    (x, y, h), sc = scans(parts, 1, seed=5)[0]
    # a false return 2 cm from a reflector's predicted spot: two detections on one reflector
    i = int(np.argmin(sc.ranges))  # among the nearest detections, which the fast path uses
    r = np.append(sc.ranges, sc.ranges[i] + 0.02)
    b = np.append(sc.bearings, sc.bearings[i])
    fix = tracker.locate((x, y, h), r, b)
    assert tracker.full_calls == 1 and fix.ok  # the full localizer rejects the false one
    # a prior 0.2 m off: nothing inside the tracking gate, the full association copes
    fix = tracker.locate((x + 0.2, y, h), sc.ranges, sc.bearings)
    assert tracker.full_calls == 2 and fix.ok and math.hypot(fix.x - x, fix.y - y) < 0.01


def test_mismatch_handler_slows_then_resets_once_a_low_speed_fix_confirms(parts):
    h = MismatchHandler(threshold=0.05, slow_speed=0.3, max_fix_std=0.05, mount_x=0.3)
    (x, y, hd), sc = scans(parts, 1, seed=9)[0]
    fix = TrackingLocalizer(parts.localizer).locate((x, y, hd), sc.ranges, sc.bearings)
    ref = (fix.x - 0.3 * math.cos(fix.heading), fix.y - 0.3 * math.sin(fix.heading), fix.heading)
    off = (ref[0] - 0.1, ref[1], ref[2])  # dead reckoning 10 cm behind
    assert h.decide(fix, ref, 1.0).action == "blend"
    assert h.decide(fix, off, 1.0).action == "mismatch" and h.slow
    assert h.decide(fix, off, 0.8).action == "wait"  # still too fast to trust a reset
    # the first low-speed fix confirms the last one taken while braking
    assert h.decide(fix, off, 0.3).action == "reset" and not h.slow
    # the handler decides; it keeps no count of its own (the run's counters are in sim.counters)
    assert not hasattr(h, "mismatch_events")
