"""The joint adjustment's calibration logic on small synthetic problems (no bag, no simulator):
noise classes, class spreads, the range offset, and stated deviations that match the errors."""

from __future__ import annotations

import math

import numpy as np

from reflectorcli.mapping.adjust import adjust, class_spread, noise_classes
from reflectorcli.mapping.associate import relative


def test_noise_classes_and_spreads():
    assert noise_classes(np.array([2, 3, 4, 5, 6, 9, 10, 99])).tolist() == [0, 1, 2, 2, 3, 3, 4, 4]
    rng = np.random.default_rng(1)
    res = np.concatenate([rng.normal(0, 0.5, 4000), rng.normal(0, 2.0, 4000), rng.normal(0, 9.0, 5)])
    cls = np.repeat([0, 1, 2], [4000, 4000, 5])
    k = class_spread(res, cls, 3)
    assert abs(k[0] - 0.5) < 0.03 and abs(k[1] - 2.0) < 0.1
    # a class too small for its own estimate takes the pooled one
    assert abs(k[2] - 1.4826 * np.median(np.abs(res))) < 1e-12


def _drive(seed: int, *, offset: float, bearing_noise: float):
    """A laser passing a double row of reflectors; detections with range noise, an offset, and a
    bearing noise worse than stated for the two-beam class."""
    rng = np.random.default_rng(seed)
    truth_lm = np.array([[x, y] for x in np.arange(0.0, 12.0, 1.0) for y in (-1.5, 1.5)])
    plan = truth_lm + rng.normal(0, 0.01, truth_lm.shape)  # the plan: the truth with installation scatter
    t = np.arange(0.0, 11.0, 0.15)
    poses = np.column_stack([t, 0.05 * np.sin(t), 0.02 * np.cos(t)])
    scan, lm, r, b, hits = [], [], [], [], []
    for i, p in enumerate(poses):
        d = truth_lm - p[:2]
        rng_ = np.hypot(d[:, 0], d[:, 1])
        for j in np.flatnonzero(rng_ < 6.0):
            h = 2 if rng_[j] > 3.0 else 8
            sb = bearing_noise * (3.0 if h == 2 else 1.0)
            scan.append(i)
            lm.append(j)
            r.append(rng_[j] - offset + rng.normal(0, 0.005))
            b.append(math.atan2(d[j, 1], d[j, 0]) - p[2] + rng.normal(0, sb))
            hits.append(h)
    odo = poses.copy()
    inc = relative(poses[:-1], poses[1:])
    noisy = [odo[0]]
    for k in range(len(inc)):  # odometry: increments with a little noise, integrated
        x, y, h = noisy[-1]
        dx, dy, dh = inc[k] + rng.normal(0, [0.002, 0.002, 0.001])
        noisy.append(np.array([x + dx * math.cos(h) - dy * math.sin(h), y + dx * math.sin(h) + dy * math.cos(h), h + dh]))
    start = poses + rng.normal(0, [0.02, 0.02, 0.005], poses.shape)
    return (start, np.array(noisy), plan.copy(), np.ones(len(plan), bool), plan, np.array(scan), np.array(lm),
            np.array(r), np.array(b), np.array(hits)), truth_lm


def test_recovers_the_range_offset_and_states_honest_deviations():
    z2, z2_flat, offsets = [], [], []
    for seed in range(4):
        (p0, odo, lm0, planned, plan, scan, lm, r, b, hits), truth = _drive(seed, offset=0.002, bearing_noise=0.001)
        adj = adjust(p0, odo, lm0, planned, plan, scan, lm, r, b, range_std=0.01, bearing_std=0.001, hits=hits)
        assert adj.status == "converged"
        offsets.append(adj.range_offset_m)
        e = adj.landmarks - truth
        std = np.sqrt(np.linalg.eigvalsh(adj.cov)[:, -1])
        z2.extend(((e[:, 0] ** 2 + e[:, 1] ** 2) / std**2).tolist())
        flat = adjust(p0, odo, lm0, planned, plan, scan, lm, r, b, range_std=0.01, bearing_std=0.001, hits=hits,
                      reweight=False, offset=False)
        s_flat = np.sqrt(np.linalg.eigvalsh(flat.cov)[:, -1])
        e_flat = flat.landmarks - truth
        z2_flat.extend(((e_flat[:, 0] ** 2 + e_flat[:, 1] ** 2) / s_flat**2).tolist())
    # the offset: the detections read 2 mm short
    assert abs(np.mean(offsets) + 0.002) < 0.0007
    # RMS of error over std (the major axis: between 1 and 1.41 when the deviations are right)
    rms = math.sqrt(float(np.mean(z2)))
    assert 0.7 <= rms <= 1.5, rms
    # without the classes and the offset, the stated deviations are too small for the errors
    assert math.sqrt(float(np.mean(z2_flat))) > 1.5 > rms
