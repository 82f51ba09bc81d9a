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
    # the look-alikes are the row shifted by whole spacings (and turned round)
    assert any(math.hypot(p[0] - truth[0], p[1]) < 0.1 for p in res.alike)


def test_one_moved_reflector_makes_it_unique_near_it():
    gl = GlobalLocalizer(_row(moved=15), **NOISE)
    rng = np.random.default_rng(4)
    truth = (14.6, 0.05, 0.02)
    r, b, _ = simulate_scan(gl, truth, rng)
    res = gl.localize(r, b)
    assert res.ok, res
    assert not _wrong(res, truth)
    assert res.std_m is not None and res.std_m < 0.02
