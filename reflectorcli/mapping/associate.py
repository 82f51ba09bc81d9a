"""Association against the plan, from odometry-propagated poses.

Scan by scan, the laser's pose is predicted from the last one by the odometry's increment,
corrected by a fit of the scan's detections to the plan (:func:`refine_pose`: robust, it
drops what does not fit; the plan differs from the site by the very errors being mapped, so a
strict localizer would refuse most scans), and each detection is associated with the nearest planned
reflector within ``gate`` of where it lands in the map. Detections that land on no planned
reflector are kept: where many of them, from many scans, fall together, stands a reflector the
plan does not have (an unexpected one).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["Observations", "compose", "relative", "refine_pose", "track_and_associate", "cluster_unexpected"]


def compose(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poses ``a ⊕ b`` (rows ``x, y, heading``)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack([a[:, 0] + c * b[:, 0] - s * b[:, 1], a[:, 1] + s * b[:, 0] + c * b[:, 1],
                            a[:, 2] + b[:, 2]])


def relative(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a^-1 ⊕ b``: pose ``b`` in the frame of pose ``a``."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    dh = (b[:, 2] - a[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, dh])


@dataclass(frozen=True, eq=False)
class Observations:
    """What the tracking found: laser poses per used scan, and the detections (one row each:
    scan, landmark, range, bearing); landmark -1 is unassociated (``free`` holds its map point)."""

    t: NDArray[np.float64]
    #: the laser's pose in the map per used scan, as tracked
    poses: NDArray[np.float64]
    #: the laser's pose in the odometry frame per used scan
    odom: NDArray[np.float64]
    scan: NDArray[np.int64]
    landmark: NDArray[np.int64]
    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    free: NDArray[np.float64]
    fixed: int
    #: beams of each detection
    hits: NDArray[np.int64]


def track_and_associate(times: NDArray[np.float64],
                        detections: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]],
                        odom_laser: NDArray[np.float64], start: NDArray[np.float64],
                        plan_xy: NDArray[np.float64], *, gate: float = 0.3, min_step: float = 0.15,
                        min_turn: float = math.radians(3.0),
                        progress: Callable[[float], None] | None = None) -> Observations:
    """Track the laser through the scans (``odom_laser[k]``: its odometry pose at scan ``k``;
    ``start``: its map pose at the first scan) and associate the detections. Scans closer than
    ``min_step`` and ``min_turn`` to the last used one are skipped (standing still adds nothing)."""
    tree = cKDTree(plan_xy)
    pose = np.asarray(start, dtype=float)
    last_odom = odom_laser[0]
    t_used: list[float] = []
    poses: list[NDArray[np.float64]] = []
    odoms: list[NDArray[np.float64]] = []
    scan: list[NDArray[np.int64]] = []
    lm: list[NDArray[np.int64]] = []
    rr: list[NDArray[np.float64]] = []
    bb: list[NDArray[np.float64]] = []
    free: list[NDArray[np.float64]] = []
    hh: list[NDArray[np.int64]] = []
    fixed = 0
    n = len(times)
    for k in range(n):
        step = relative(last_odom, odom_laser[k])[0]
        if k and math.hypot(step[0], step[1]) < min_step and abs(step[2]) < min_turn:
            continue
        prior = compose(pose, step)[0] if k else pose
        r, b, hits = detections[k]
        full = hits >= 2  # a single beam on an edge gives a biased centre: associated, not fitted
        pose, n_fit = refine_pose(prior, r[full], b[full], plan_xy, tree, gate)
        fixed += n_fit >= 3
        last_odom = odom_laser[k]
        j = len(t_used)
        t_used.append(float(times[k]))
        poses.append(pose.copy())
        odoms.append(np.asarray(odom_laser[k], dtype=float))
        if len(r):
            px = pose[0] + r * np.cos(pose[2] + b)
            py = pose[1] + r * np.sin(pose[2] + b)
            d, idx = _nearest(tree, np.column_stack([px, py]))
            idx = np.where(d <= gate, idx, -1)
            # one detection per planned reflector and scan: the nearest
            for ref in np.unique(idx[idx >= 0]):
                dup = np.flatnonzero(idx == ref)
                if len(dup) > 1:
                    idx[dup[dup != dup[np.argmin(d[dup])]]] = -2
            keep = idx != -2
            scan.append(np.full(int(keep.sum()), j, dtype=np.int64))
            lm.append(idx[keep].astype(np.int64))
            rr.append(r[keep])
            bb.append(b[keep])
            hh.append(hits[keep].astype(np.int64))
            free.append(np.column_stack([px[keep], py[keep]]))
        if progress is not None and k % 50 == 0:
            progress(k / max(n, 1))
    def cat(parts: list[Any], dt: Any, w: int) -> Any:
        return np.concatenate(parts) if parts else np.zeros((0,) if w == 1 else (0, w), dtype=dt)

    return Observations(np.array(t_used), np.array(poses).reshape(-1, 3), np.array(odoms).reshape(-1, 3),
                        cat(scan, np.int64, 1), cat(lm, np.int64, 1), cat(rr, float, 1), cat(bb, float, 1),
                        cat(free, float, 2), fixed, cat(hh, np.int64, 1))


def _nearest(tree: cKDTree, pts: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distance to and index of each point's nearest tree point, as arrays."""
    d, idx = tree.query(pts)
    return np.asarray(d, dtype=np.float64), np.asarray(idx, dtype=np.int64)


def refine_pose(prior: NDArray[np.float64], r: NDArray[np.float64], b: NDArray[np.float64],
                plan_xy: NDArray[np.float64], tree: cKDTree, gate: float,
                iterations: int = 4) -> tuple[NDArray[np.float64], int]:
    """The laser pose that puts the scan's detections on their planned reflectors: associate
    within ``gate`` of the prior, then Gauss-Newton on the point residuals, dropping those
    beyond three times their median after each step. ``(pose, detections used)``; the prior
    when fewer than three associate."""
    pose = np.asarray(prior, dtype=float).copy()
    if len(r) < 3:
        return pose, 0
    for it in range(iterations):
        a = pose[2] + b
        px, py = pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)
        d, idx = _nearest(tree, np.column_stack([px, py]))
        ok = d <= (gate if it == 0 else max(0.05, 4 * float(np.median(d[d <= gate])) if (d <= gate).any() else gate))
        if np.count_nonzero(ok) < 3:
            return np.asarray(prior, dtype=float), 0
        q = plan_xy[idx[ok]]
        ex, ey = px[ok] - q[:, 0], py[ok] - q[:, 1]
        J = np.zeros((2 * len(ex), 3))
        J[0::2, 0] = 1.0
        J[1::2, 1] = 1.0
        J[0::2, 2] = -r[ok] * np.sin(a[ok])
        J[1::2, 2] = r[ok] * np.cos(a[ok])
        e = np.empty(2 * len(ex))
        e[0::2], e[1::2] = ex, ey
        step = np.linalg.lstsq(J, -e, rcond=None)[0]
        pose += step
        if abs(step[0]) + abs(step[1]) < 1e-5 and abs(step[2]) < 1e-6:
            break
    return pose, int(np.count_nonzero(ok))


def cluster_unexpected(points: NDArray[np.float64], scans: NDArray[np.int64], *, radius: float = 0.1,
                       min_scans: int = 5) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Where unassociated detections fall together: cluster centres seen from at least
    ``min_scans`` scans, and each point's cluster (-1 for none)."""
    label = np.full(len(points), -1, dtype=np.int64)
    if not len(points):
        return np.zeros((0, 2)), label
    tree = cKDTree(points)
    counts = np.array([len(x) for x in np.asarray(tree.query_ball_point(points, radius), dtype=object)])
    centres: list[NDArray[np.float64]] = []
    for i in np.argsort(-counts, kind="stable"):
        if label[i] >= 0:
            continue
        members = np.array([m for m in tree.query_ball_point(points[i], radius) if label[m] < 0], dtype=np.int64)
        if len(np.unique(scans[members])) < min_scans:
            continue
        c = np.median(points[members], axis=0)
        members = np.array([m for m in tree.query_ball_point(c, radius) if label[m] < 0], dtype=np.int64)
        if len(np.unique(scans[members])) < min_scans:
            continue
        label[members] = len(centres)
        centres.append(np.median(points[members], axis=0))
    return (np.array(centres).reshape(-1, 2), label)
