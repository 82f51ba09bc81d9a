"""The uniqueness proof: from which road poses does one scan tell the AGV where it is?

**Poses.** The lidar on every road's centre line (``mount_x`` ahead of the vehicle's reference
point, as everywhere in ``check``), heading along the road in both directions, the reference
point every ``step`` metres of arc length from the road's first point (its last point too).

**Views.** A pose's view is the set of reflectors visible from it under the sensing rule of
``check`` (range, reflector range, full hit, line of sight, rule 5 separation, field of view),
read from the exact visible intervals :func:`~reflectorcli.coverage.intervals.check_coverage`
has already computed (nothing is recomputed), as points in the lidar's frame (x forward, y left).

**Look-alikes.** Two poses are look-alikes when they are more than :data:`APART_M` apart or their
headings differ by more than :data:`APART_DEG`, and their views hold the same number of
reflectors and match one to one with every matched pair within ``tol``. Views are in the lidar
frame, so two views match when the point sets coincide as they are (no transform is searched:
a transform that made them coincide would be the pose difference itself). A pose with a
look-alike is **ambiguous**: one scan there cannot tell the two apart.

**How it stays fast** (the distribution centre: 67,000 poses, 3 million (pose, reflector) rows):

1. *classes*: poses whose views are identical to a micrometre form one class (a periodic layout
   has few classes; every pose of a class is a look-alike of every far pose of it);
2. *candidates*: a view is summarised by its count and three 1-Lipschitz means (the centroid and
   the mean distance to the lidar). When two views match within ``tol`` one
   to one, each mean differs by at most ``tol``, so only class pairs within ``tol`` of each other
   in every coordinate (a Chebyshev ball query on a k-d tree) can match: a necessary condition,
   nothing is lost;
3. *exact match*: every point of one view is looked up in the other's (a k-d tree over all class
   points, classes kept apart on a third axis); when every point has exactly one partner and the
   partners are distinct, the match is proven; a point with two partners within ``tol`` goes to
   an exact bipartite matching (:func:`scipy.sparse.csgraph.maximum_bipartite_matching`);
4. *near poses*: a pose is ambiguous when its class and the classes matched to it hold more
   poses than those near it (within :data:`APART_M` and :data:`APART_DEG`, found with one ball
   query): a count, not a list of pairs, so a class of 7,000 look-alikes costs nothing extra.

Simplifications (README): poses only on centre lines and at the road's headings; every visible
reflector is detected (no missed detections, no false ones).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.units import json_float

if TYPE_CHECKING:  # pragma: no cover
    from reflectorcli.coverage.intervals import CoverageResult, Gap
    from reflectorcli.model.topology import Topology

__all__ = [
    "APART_M",
    "APART_DEG",
    "DEFAULT_STEP_M",
    "DEFAULT_TOL_M",
    "ALIKE_MAX",
    "RoadPoses",
    "Views",
    "Stretch",
    "UniqueResult",
    "road_poses",
    "views_from_coverage",
    "views_from_intervals",
    "ambiguous_poses",
    "check_unique",
    "ambiguous_gaps",
    "with_ambiguous_gaps",
]

#: two poses are distinct when further apart than this (metres) ...
APART_M = 0.25
#: ... or when their headings differ by more than this (degrees)
APART_DEG = 10.0
#: default spacing of the poses along a road (metres) and match tolerance (metres)
DEFAULT_STEP_M = 0.25
DEFAULT_TOL_M = 0.05
#: look-alike poses listed per stretch (the nearest ones)
ALIKE_MAX = 8
#: slack on the "more than" comparisons (samples exactly APART_M apart are not distinct)
_EPS = 1e-9

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class RoadPoses:
    """The sampled poses (struct of arrays), ordered by road, direction ("+" first), arc length."""

    road: I64  # index into the map's roads
    direction: NDArray[np.int8]  # +1 / -1
    s: F64  # arc length of the reference point along the road
    ref: F64  # (P, 2) the reference point
    lidar: F64  # (P, 2) the lidar
    heading: F64  # radians, the travel direction
    seg: I64  # index into the map's segments (road by road)
    tau: F64  # the lidar's parameter along its segment's line

    def __len__(self) -> int:
        return len(self.s)


@dataclass(frozen=True, eq=False)
class Views:
    """Every pose's visible reflectors in the lidar frame, one row per (pose, reflector), in no
    particular order (nothing here needs them grouped; :meth:`of` groups on demand)."""

    n_poses: int
    pose: I64
    refl: I64
    x: F64  # forward
    y: F64  # left

    def count(self) -> I64:
        return np.bincount(self.pose, minlength=self.n_poses).astype(np.int64)

    def of(self, p: int) -> F64:
        """The view of pose ``p`` (rows ordered by reflector index)."""
        k = np.flatnonzero(self.pose == p)
        k = k[np.argsort(self.refl[k], kind="stable")]
        return np.column_stack([self.x[k], self.y[k]])

    def grouped(self, which: I64) -> tuple[I64, F64]:
        """The views of poses ``which`` (sorted, distinct) as CSR: ``start`` (len(which) + 1), points."""
        want = np.zeros(self.n_poses, dtype=bool)
        want[which] = True
        k = np.flatnonzero(want[self.pose])
        k = k[np.argsort(self.pose[k], kind="stable")]
        rank = np.searchsorted(which, self.pose[k])
        start = np.searchsorted(rank, np.arange(len(which) + 1)).astype(np.int64)
        return start, np.column_stack([self.x[k], self.y[k]])


@dataclass(frozen=True)
class Stretch:
    """Consecutive ambiguous poses of one road and travel direction."""

    road: str
    direction: str
    start: tuple[float, float]  # reference point of the first ambiguous pose, in travel order
    end: tuple[float, float]
    s_start: float
    s_end: float
    poses: int
    #: look-alike lidar poses (x, y, heading degrees) of the stretch's middle pose, nearest first
    alike: tuple[tuple[float, float, float], ...]
    alike_count: int

    @property
    def length(self) -> float:
        return abs(self.s_end - self.s_start)

    def to_json(self) -> dict[str, Any]:
        r = json_float
        return {"road": self.road, "direction": self.direction, "from": [r(self.start[0]), r(self.start[1])],
                "to": [r(self.end[0]), r(self.end[1])], "length_m": r(self.length), "poses": self.poses,
                "alike": [[r(x), r(y), r(h)] for x, y, h in self.alike], "alike_count": self.alike_count}


@dataclass(frozen=True, eq=False)
class UniqueResult:
    """The proof's outcome: per pose ambiguous or not, the stretches, per road and direction shares."""

    step: float
    tol: float
    poses: RoadPoses
    ambiguous: NDArray[np.bool_]
    #: per pose, how many poses look alike (0: unique)
    alike_count: I64
    stretches: tuple[Stretch, ...]
    #: per road: share of ambiguous poses per direction ("+", "-")
    road_share: tuple[tuple[float, float], ...]
    road_ids: tuple[str, ...]
    classes: int
    candidate_pairs: int
    #: per pose its view class, and the matched class pairs (both orders)
    pose_class: I64 = field(default_factory=lambda: np.zeros(0, dtype=np.int64), repr=False)
    matched: I64 = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64), repr=False)

    def alike_of(self, p: int, limit: int = ALIKE_MAX) -> I64:
        """The look-alike poses of pose ``p`` (indices), nearest first, at most ``limit``."""
        by_class = np.argsort(self.pose_class, kind="stable")
        class_start = np.searchsorted(self.pose_class[by_class], np.arange(self.classes + 1))
        return _alike_idx(p, self.poses, self.pose_class, self.matched, by_class, class_start, limit)

    def alike_pairs(self, per_pose: int) -> I64:
        """Pairs (p, q), p < q, of look-alikes: every ambiguous pose with its ``per_pose`` nearest."""
        by_class = np.argsort(self.pose_class, kind="stable")
        class_start = np.searchsorted(self.pose_class[by_class], np.arange(self.classes + 1))
        out = []
        for p in np.flatnonzero(self.ambiguous).tolist():
            for q in _alike_idx(p, self.poses, self.pose_class, self.matched, by_class, class_start,
                                per_pose).tolist():
                out.append((min(p, q), max(p, q)))
        arr = np.asarray(sorted(set(out)), dtype=np.int64).reshape(-1, 2)
        return arr

    @property
    def share(self) -> float:
        return float(self.ambiguous.mean()) if len(self.ambiguous) else 0.0

    @property
    def unique(self) -> bool:
        return not bool(self.ambiguous.any())

    def to_json(self) -> dict[str, Any]:
        """The ``unique`` object of ``check --json``."""
        r = json_float
        return {"step_m": r(self.step), "tol_m": r(self.tol), "share": r(self.share), "poses": len(self.poses),
                "ambiguous_poses": int(self.ambiguous.sum()),
                "stretches": [s.to_json() for s in self.stretches]}


# ----------------------------------------------------------------------------- poses and views


def road_poses(topo: "Topology", step: float, segs: Any = None) -> RoadPoses:
    """Poses every ``step`` metres along every road (both ends included), both directions."""
    from reflectorcli.coverage.intervals import _segments

    if not step > 0:
        raise ValueError("step must be positive")
    segs = segs if segs is not None else _segments(topo)
    m = float(topo.lidar.mount_x)
    cols: list[list[Any]] = [[] for _ in range(8)]
    for ri, road in enumerate(topo.roads):
        sidx = np.flatnonzero(segs.road == ri)
        if not len(sidx):
            continue
        length = float(road.length)
        n = int(math.floor(length / step + 1e-9)) + 1
        s = np.arange(n, dtype=float) * step
        if length - s[-1] > 1e-9:
            s = np.append(s, length)
        off = segs.offset[sidx]
        k = np.clip(np.searchsorted(off, s, side="right") - 1, 0, len(sidx) - 1)
        sg = sidx[k]
        local = np.minimum(s - off[k], segs.length[sg])
        u = segs.u[sg]
        ref = segs.a[sg] + local[:, None] * u
        for sign in (1, -1):
            tau = local + sign * m
            cols[0].append(np.full(len(s), ri, dtype=np.int64))
            cols[1].append(np.full(len(s), sign, dtype=np.int8))
            cols[2].append(s)
            cols[3].append(ref)
            cols[4].append(segs.a[sg] + tau[:, None] * u)
            cols[5].append(np.arctan2(sign * u[:, 1], sign * u[:, 0]))
            cols[6].append(sg)
            cols[7].append(tau)
    if not cols[0]:
        z = np.zeros(0)
        return RoadPoses(z.astype(np.int64), z.astype(np.int8), z, z.reshape(0, 2), z.reshape(0, 2), z,
                         z.astype(np.int64), z)
    return RoadPoses(*(np.concatenate(c) for c in cols))


def _stab(p_seg: I64, p_tau: F64, i_seg: I64, t0: F64, t1: F64) -> tuple[I64, I64]:
    """(pose, interval) rows where the pose's ``tau`` lies in the closed interval of its segment.
    ``p_*`` must be sorted by (segment, tau)."""
    if not len(p_seg) or not len(i_seg):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    lo_all = float(min(p_tau.min(), t0.min())) - 1.0
    width = 2.0 ** math.ceil(math.log2(float(max(p_tau.max(), t1.max())) - lo_all + 2.0))
    key = p_seg * width + (p_tau - lo_all)
    # a nanometre of slack: an interval's end is exact to far less, and touching counts
    lo = np.searchsorted(key, i_seg * width + (t0 - lo_all) - 1e-9, side="left")
    hi = np.searchsorted(key, i_seg * width + (t1 - lo_all) + 1e-9, side="right")
    cnt = np.maximum(hi - lo, 0)
    rows = np.repeat(np.arange(len(i_seg)), cnt)
    pose = np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    return pose.astype(np.int64), rows.astype(np.int64)


def _merge_touching(seg: I64, refl: I64, t0: F64, t1: F64) -> tuple[I64, I64, F64, F64]:
    """Join pieces of one (segment, reflector) that overlap or touch within the stab's slack, so a
    pose never sees one reflector twice (the pieces are disjoint, but may touch)."""
    if len(seg) < 2:
        return seg, refl, t0, t1
    order = np.lexsort((t0, refl, seg))
    seg, refl, t0, t1 = seg[order], refl[order], t0[order], t1[order]
    same = (seg[1:] == seg[:-1]) & (refl[1:] == refl[:-1])
    # the running end of the run so far (a piece inside an earlier one is joined too)
    reach = t1.copy()
    if (same & (t1[1:] < t1[:-1])).any():  # a piece inside an earlier one: carry the end along
        for k in np.flatnonzero(same).tolist():
            reach[k + 1] = max(reach[k + 1], reach[k])
    new = np.concatenate([[True], ~same | (t0[1:] > reach[:-1] + 4e-9)])
    first = np.flatnonzero(new)
    return seg[first], refl[first], t0[first], np.maximum.reduceat(reach, first)


def views_from_coverage(topo: "Topology", res: "CoverageResult", poses: RoadPoses, xy: F64) -> Views:
    """Every pose's view, read from the visible intervals of ``res`` (``check_coverage``'s)."""
    if res.visibility is None:
        raise ValueError("the coverage result carries no visibility intervals")
    return views_from_intervals(topo, res.visibility, poses, xy)


def views_from_intervals(topo: "Topology", visibility: Any, poses: RoadPoses, xy: F64) -> Views:
    """Every pose's view from exact visible intervals ``(segments, intervals)`` of
    :mod:`reflectorcli.coverage.intervals` (the field of view is applied here, per direction)."""
    from reflectorcli.coverage.intervals import _fov_clip
    from reflectorcli.geometry.visibility import LidarRule

    _segs, vis = visibility
    rule = LidarRule.from_lidar(topo.lidar)
    pose_l, refl_l, x_l, y_l = [], [], [], []
    for sign, dirn in ((1, 0), (-1, 1)):
        v = vis if rule.full_circle else _fov_clip(vis, rule.fov, dirn)
        i_seg, i_refl, t0, t1 = _merge_touching(v.seg, v.refl, v.t0, v.t1)
        idx = np.flatnonzero(poses.direction == sign)
        order = idx[np.lexsort((poses.tau[idx], poses.seg[idx]))]
        p, r = _stab(poses.seg[order], poses.tau[order], i_seg, t0, t1)
        # in the segment's frame the reflector sits at (t_r, h): the lidar frame is that frame
        # shifted to tau (and turned half round going "-")
        rel = xy[i_refl] - _segs.a[i_seg]
        u = _segs.u[i_seg]
        t_r = rel[:, 0] * u[:, 0] + rel[:, 1] * u[:, 1]
        h = -rel[:, 0] * u[:, 1] + rel[:, 1] * u[:, 0]
        pose = order[p]
        pose_l.append(pose)
        refl_l.append(i_refl[r])
        x_l.append(sign * (t_r[r] - poses.tau[pose]))
        y_l.append(sign * h[r])
    return Views(len(poses), np.concatenate(pose_l).astype(np.int64), np.concatenate(refl_l).astype(np.int64),
                 np.concatenate(x_l), np.concatenate(y_l))


# ----------------------------------------------------------------------------- look-alikes

#: a row's 64-bit hash is cut into three pieces of 21 bits: their sums per pose stay exact in
#: float64 (bincount) up to 2**32 rows, and together make a 63-bit, order-free fingerprint
_HASH_BITS = 21


def _classes(views: Views) -> tuple[I64, I64]:
    """Poses with identical views (to a micrometre, as multisets of points): class per pose and the
    first pose of each class. The fingerprint is a sum of per-point hashes, so no sort of the rows
    is needed; equal views always share it, and two different views of the same count share all
    63 bits with probability about 2**-63."""
    qx = np.rint(views.x * 1e6).astype(np.int64).view(np.uint64)
    qy = np.rint(views.y * 1e6).astype(np.int64).view(np.uint64)
    cols: list[F64] = [views.count().astype(np.float64)]
    with np.errstate(over="ignore"):
        z = qx * np.uint64(0x9E3779B97F4A7C15) ^ (qy * np.uint64(0xC2B2AE3D27D4EB4F) + np.uint64(0x632BE59BD9B4E019))
        z ^= z >> np.uint64(31)
        z *= np.uint64(0xBF58476D1CE4E5B9)
        z ^= z >> np.uint64(29)
        mask = np.uint64((1 << _HASH_BITS) - 1)
        for shift in (0, _HASH_BITS, 2 * _HASH_BITS):
            piece = ((z >> np.uint64(shift)) & mask).astype(np.float64)
            cols.append(np.asarray(np.bincount(views.pose, piece, views.n_poses), dtype=np.float64))
    order = np.lexsort(cols[::-1])
    keys = np.stack([c[order] for c in cols], axis=1)
    new = np.concatenate([[True], (keys[1:] != keys[:-1]).any(axis=1)]) if len(order) else np.zeros(0, dtype=bool)
    group = np.cumsum(new) - 1
    # number the classes by their first pose, so the numbering follows the poses' order
    first = np.full(int(group[-1]) + 1 if len(group) else 0, views.n_poses, dtype=np.int64)
    np.minimum.at(first, group, order)
    rank = np.empty(len(first), dtype=np.int64)
    by_first = np.argsort(first, kind="stable")
    rank[by_first] = np.arange(len(first))
    cls = np.empty(views.n_poses, dtype=np.int64)
    cls[order] = rank[group]
    return cls, first[by_first]


def _descriptors(views: Views, rep: I64, tol: float) -> F64:
    """Per class (its first pose): its count (scaled apart) and three 1-Lipschitz means of its points (centroid, mean range)."""
    cnt = views.count()
    x, y = views.x, views.y
    feats = [x, y, np.hypot(x, y)]
    safe = np.maximum(cnt, 1).astype(float)
    out = [cnt.astype(float) * (10.0 * tol + 1.0)]
    out += [np.bincount(views.pose, f, views.n_poses) / safe for f in feats]
    return np.stack(out, axis=1)[rep]


def _match_pairs(views: Views, rep: I64, pairs: I64, tol: float) -> NDArray[np.bool_]:
    """For candidate class pairs ``(a, b)`` of equal count: do their views match one to one within ``tol``?"""
    from scipy.spatial import cKDTree

    if not len(pairs):
        return np.zeros(0, dtype=bool)
    used = np.unique(pairs)
    start, pts = views.grouped(rep[used])
    cnt = np.diff(start)
    owner = np.repeat(np.arange(len(used)), cnt)
    gap = 4.0 * float(np.abs(pts).max(initial=0.0)) + 10.0 * tol + 1.0
    tree = cKDTree(np.column_stack([pts, owner * gap]))
    a = np.searchsorted(used, pairs[:, 0])
    b = np.searchsorted(used, pairs[:, 1])
    na = cnt[a]
    pr = np.repeat(np.arange(len(pairs)), na)
    qa = np.repeat(start[a], na) + (np.arange(int(na.sum())) - np.repeat(np.cumsum(na) - na, na))
    q = np.column_stack([pts[qa], np.repeat(b, na) * gap])
    lim = tol * (1.0 + 1e-9) + 1e-12
    dist, nb_any = tree.query(q, k=2, distance_upper_bound=lim)
    nb = np.asarray(nb_any, dtype=np.int64).reshape(-1, 2)
    within = np.isfinite(dist)
    n_in = within.sum(axis=1)
    bad_pair = np.zeros(len(pairs), dtype=bool)
    bad_pair[pr[n_in == 0]] = True
    multi = np.zeros(len(pairs), dtype=bool)
    multi[pr[n_in >= 2]] = True
    # one partner each: a match when the partners are distinct
    one = ~bad_pair[pr] & ~multi[pr]
    key = pr[one] * (len(pts) + 1) + nb[one, 0]
    uk = np.unique(key)
    distinct = np.bincount(uk // (len(pts) + 1), minlength=len(pairs))
    ok: NDArray[np.bool_] = ~bad_pair & ~multi & (distinct == na)
    for k in np.flatnonzero(multi & ~bad_pair).tolist():
        ok[k] = _bipartite(pts[start[a[k]]:start[a[k] + 1]], pts[start[b[k]]:start[b[k] + 1]], lim)
    return ok


def _bipartite(pa: F64, pb: F64, lim: float) -> bool:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
    g = csr_matrix(d <= lim)
    match = maximum_bipartite_matching(g, perm_type="column")
    return bool((match >= 0).all())


def _near_pairs(poses: RoadPoses) -> I64:
    """Pairs (i < j) of poses that are not distinct: within APART_M and APART_DEG."""
    from scipy.spatial import cKDTree

    if len(poses) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    pr = cKDTree(poses.lidar).query_pairs(APART_M + _EPS, output_type="ndarray").astype(np.int64)
    if not len(pr):
        return pr.reshape(0, 2)
    dh = np.abs(np.angle(np.exp(1j * (poses.heading[pr[:, 0]] - poses.heading[pr[:, 1]]))))
    out: I64 = pr[dh <= math.radians(APART_DEG) + _EPS]
    return out


def ambiguous_poses(poses: RoadPoses, views: Views, tol: float) -> tuple[NDArray[np.bool_], I64, I64, I64, int]:
    """Per pose: ambiguous, and its number of look-alikes; also the class of every pose, the
    matched class pairs (both orders) and the number of candidate pairs examined."""
    from scipy.spatial import cKDTree

    n = len(poses)
    if n == 0:
        z = np.zeros(0, dtype=np.int64)
        return np.zeros(0, dtype=bool), z, z, z.reshape(0, 2), 0
    cls, rep = _classes(views)
    n_cls = len(rep)
    size = np.bincount(cls, minlength=n_cls)
    desc = _descriptors(views, rep, tol)
    cand = cKDTree(desc).query_pairs(tol * (1.0 + 1e-9) + 1e-12, p=np.inf, output_type="ndarray").astype(np.int64)
    cand = cand.reshape(-1, 2)
    cnt = views.count()[rep]
    cand = cand[cnt[cand[:, 0]] == cnt[cand[:, 1]]]
    ok = _match_pairs(views, rep, cand, tol)
    matched = cand[ok]
    both = np.concatenate([matched, matched[:, ::-1]]) if len(matched) else np.zeros((0, 2), dtype=np.int64)
    total = size.copy()
    if len(both):
        np.add.at(total, both[:, 0], size[both[:, 1]])
    # poses near p whose class is p's or matched to it are not look-alikes of p
    near = _near_pairs(poses)
    keys = np.sort(both[:, 0] * n_cls + both[:, 1]) if len(both) else np.zeros(0, dtype=np.int64)
    ci, cj = cls[near[:, 0]], cls[near[:, 1]]
    kij = ci * n_cls + cj
    pos = np.searchsorted(keys, kij)
    hit = (ci == cj)
    if len(keys):
        hit |= (pos < len(keys)) & (keys[np.minimum(pos, len(keys) - 1)] == kij)
    near_cnt = np.ones(n, dtype=np.int64)
    np.add.at(near_cnt, near[hit, 0], 1)
    np.add.at(near_cnt, near[hit, 1], 1)
    alike = total[cls] - near_cnt
    return alike > 0, alike.astype(np.int64), cls, both, len(cand)


def _alike_list(p: int, poses: RoadPoses, cls: I64, both: I64, by_class: I64, class_start: I64
                ) -> tuple[tuple[float, float, float], ...]:
    """The look-alike lidar poses of pose ``p``, nearest first, at most ALIKE_MAX."""
    pick = _alike_idx(p, poses, cls, both, by_class, class_start, ALIKE_MAX)
    return tuple((round(float(poses.lidar[q, 0]), 6) + 0.0, round(float(poses.lidar[q, 1]), 6) + 0.0,
                  round(math.degrees(float(poses.heading[q])), 6) + 0.0) for q in pick.tolist())


def _alike_idx(p: int, poses: RoadPoses, cls: I64, both: I64, by_class: I64, class_start: I64, limit: int) -> I64:
    c = int(cls[p])
    group = [c] + (both[both[:, 0] == c, 1].tolist() if len(both) else [])
    members = np.concatenate([by_class[class_start[g]:class_start[g + 1]] for g in group])
    d = np.hypot(*(poses.lidar[members] - poses.lidar[p]).T)
    dh = np.abs(np.angle(np.exp(1j * (poses.heading[members] - poses.heading[p]))))
    far = (d > APART_M + _EPS) | (dh > math.radians(APART_DEG) + _EPS)
    members, d = members[far], d[far]
    out: I64 = members[np.lexsort((members, np.round(d, 9)))[:limit]]
    return out


def check_unique(topo: "Topology", res: "CoverageResult", layout_xy: Any, *, step: float = DEFAULT_STEP_M,
                 tol: float = DEFAULT_TOL_M) -> UniqueResult:
    """The uniqueness proof for the layout whose coverage ``res`` is (``check_coverage``'s result)."""
    if not step > 0:
        raise ValueError("step must be positive")
    if not tol >= 0:
        raise ValueError("tol must not be negative")
    xy = np.asarray(layout_xy, dtype=float).reshape(-1, 2)
    segs = res.visibility[0] if res.visibility is not None else None
    poses = road_poses(topo, step, segs)
    views = views_from_coverage(topo, res, poses, xy)
    amb, alike, cls, both, n_cand = ambiguous_poses(poses, views, tol)
    by_class = np.argsort(cls, kind="stable")
    class_start = np.searchsorted(cls[by_class], np.arange(int(cls.max(initial=-1)) + 2))
    stretches: list[Stretch] = []
    shares: list[tuple[float, float]] = []
    # poses are grouped by (road, direction) in order of s
    grp = poses.road * 2 + (poses.direction < 0)
    bounds = np.flatnonzero(np.concatenate([[True], grp[1:] != grp[:-1], [True]]))
    share_of: dict[tuple[int, int], float] = {}
    for g0, g1 in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        ri, sign = int(poses.road[g0]), int(poses.direction[g0])
        a = amb[g0:g1]
        share_of[(ri, sign)] = float(a.mean()) if len(a) else 0.0
        if not a.any():
            continue
        edge = np.diff(np.concatenate([[0], a.astype(np.int8), [0]]))
        for r0, r1 in zip(np.flatnonzero(edge == 1).tolist(), (np.flatnonzero(edge == -1) - 1).tolist()):
            i0, i1 = g0 + r0, g0 + r1
            if sign < 0:
                i0, i1 = i1, i0
            mid = g0 + (r0 + r1) // 2
            stretches.append(Stretch(
                topo.roads[ri].id, "+" if sign > 0 else "-",
                (round(float(poses.ref[i0, 0]), 9) + 0.0, round(float(poses.ref[i0, 1]), 9) + 0.0),
                (round(float(poses.ref[i1, 0]), 9) + 0.0, round(float(poses.ref[i1, 1]), 9) + 0.0),
                float(poses.s[i0]), float(poses.s[i1]), r1 - r0 + 1,
                _alike_list(mid, poses, cls, both, by_class, class_start), int(alike[mid])))
    for ri in range(len(topo.roads)):
        shares.append((share_of.get((ri, 1), 0.0), share_of.get((ri, -1), 0.0)))
    return UniqueResult(float(step), float(tol), poses, amb, alike, tuple(stretches), tuple(shares),
                        tuple(r.id for r in topo.roads), int(cls.max(initial=-1)) + 1, int(n_cand), cls, both)


def ambiguous_gaps(uniq: UniqueResult) -> tuple["Gap", ...]:
    """Every ambiguous stretch as a coverage gap with reason ``"ambiguous"`` (``--require-unique``)."""
    from reflectorcli.coverage.intervals import Gap

    return tuple(Gap(s.road, s.direction, s.start, s.end, s.length, "ambiguous", s.s_start, s.s_end)
                 for s in uniq.stretches)


def with_ambiguous_gaps(topo: "Topology", res: "CoverageResult", uniq: UniqueResult) -> "CoverageResult":
    """``res`` with the ambiguous stretches added to its gaps (so it fails when there are any),
    in the gaps' order: road, direction, reason ("ambiguous" last), position."""
    from dataclasses import replace

    from reflectorcli.coverage.intervals import GAP_REASONS

    order = {r.id: k for k, r in enumerate(topo.roads)}
    reasons = (*GAP_REASONS, "ambiguous")
    gaps = sorted((*res.gaps, *ambiguous_gaps(uniq)),
                  key=lambda g: (order[g.road], g.direction != "+", reasons.index(g.reason),
                                 min(g.s_start, g.s_end)))
    return replace(res, gaps=tuple(gaps))
