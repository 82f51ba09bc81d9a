"""``optimize --unique``: candidates that can break a grid's symmetry, and the cuts that do.

A layout on the paper rule's spots alone is periodic wherever the rule is, so no subset of them
can tell two poses one spacing apart (apart from the ends of the lidar's reach). Two things are
added to the cover of :mod:`.solver`:

1. **Offset candidates**: along both edge lines of every road (where the rule's spots stand,
   ``w/2 + setback`` from the centre line), a spot every quarter of the grid spacing between the
   rule's spots; like mounts, none inside a road's corridor or an obstacle. A reflector a quarter
   spacing off the lattice is what makes one stretch look unlike its neighbour.
2. **Cuts**: after a layout passes ``check``, the uniqueness proof
   (:mod:`reflectorcli.coverage.unique`) lists the look-alike pairs. A pair ``(p, q)`` is broken
   by building any candidate that ``p`` could see (rules 1-4, exact intervals) at a place in its
   lidar frame where ``q`` has no candidate within the tolerance (or the other way round): then
   one view holds a reflector the other cannot match. Candidates that do have a counterpart
   ``c'`` at the same place in the other frame break the pair when exactly one of ``c, c'`` is
   built. So every pair gives a row ``sum(x_c for c in D) + sum(z_cc' for (c, c') in M) >= 1``
   with ``z_cc' <= x_c + x_c'`` and ``z_cc' <= 2 - x_c - x_c'`` (``z`` continuous in [0, 1], one
   per candidate pair, shared by all rows) and the cover is solved again, until the proof finds
   no look-alike (rule 5 may hide the breaker: a pair that comes back with its row met has the
   built breakers struck from its row). A pair with an empty row (``D`` and ``M`` empty) cannot
   be told apart by any layout from the candidates: it is reported as not made unique, like an
   uncovered stretch.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from reflectorcli.model.layout import MERGE_TOL

if TYPE_CHECKING:  # pragma: no cover
    from reflectorcli.coverage.unique import RoadPoses, Views
    from reflectorcli.model.topology import Topology

__all__ = ["offset_spots", "candidate_views", "cut_rows"]

F = NDArray[np.float64]
I64 = NDArray[np.int64]

#: offset candidates per grid spacing along each edge line (4: a quarter spacing apart)
OFFSETS_PER_SPACING = 4


def offset_spots(topo: "Topology", existing: F) -> tuple[F, tuple[str, ...], tuple[str, ...]]:
    """Spots along both edge lines of every road segment, every ``spacing / 4``, that are not an
    existing candidate, not strictly inside a road's corridor and not strictly inside an obstacle:
    positions, the road each lies beside, and the side ("left" / "right" of the road's "+")."""
    s = float(topo.lattice.spacing)
    pitch = s / OFFSETS_PER_SPACING
    setback = float(topo.reflectors.setback)
    pts: list[F] = []
    road_l: list[str] = []
    side_l: list[str] = []
    for road in topo.roads:
        for sg in road.segments:
            a = np.asarray(sg.a, dtype=float)
            u = np.asarray(sg.direction, dtype=float)
            n = np.array([-u[1], u[0]])
            half = float(sg.width) / 2.0 + setback
            k = np.arange(int(math.floor(-s / 2 / pitch)), int(math.ceil((sg.length + s / 2) / pitch)) + 1)
            along = k * pitch
            for sign, name in ((1.0, "left"), (-1.0, "right")):
                pts.append(a + along[:, None] * u + sign * half * n)
                road_l += [road.id] * len(along)
                side_l += [name] * len(along)
    if not pts:
        return np.zeros((0, 2)), (), ()
    xy = np.round(np.concatenate(pts), 9) + 0.0
    _, first = np.unique(np.rint(xy * 1e6).astype(np.int64), axis=0, return_index=True)
    first = np.sort(first)
    xy = xy[first]
    keep = np.ones(len(xy), dtype=bool)
    if len(existing):
        d, _ = cKDTree(existing).query(xy)
        keep &= d > MERGE_TOL
    pt = shapely.points(xy)
    if topo.roads:
        corr = shapely.union_all(list(topo.corridors))
        keep &= ~(shapely.contains(corr, pt) & ~shapely.intersects(corr.boundary, pt))
    if topo.obstacles:
        obst: Any = topo.obstacle_union
        keep &= ~(shapely.contains(obst, pt) & ~shapely.intersects(obst.boundary, pt))
    idx = first[keep]
    out: F = np.asarray(xy[keep], dtype=np.float64)
    return out, tuple(road_l[i] for i in idx.tolist()), tuple(side_l[i] for i in idx.tolist())


def candidate_views(topo: "Topology", shapes: Any, poses: "RoadPoses") -> "Views":
    """What every pose could see of the candidates under rules 1-4 (range, full hit, field of
    view, line of sight; no rule 5: which reflectors hide which depends on what is built)."""
    from reflectorcli.coverage.intervals import _flat_cut, _segments, _visibility, convex_parts
    from reflectorcli.coverage.unique import views_from_intervals
    from reflectorcli.geometry.visibility import LidarRule

    lidar = topo.lidar
    rule = LidarRule.from_lidar(lidar)
    xy = np.asarray(shapes.xy, dtype=float).reshape(-1, 2)
    r_each = np.minimum(float(lidar.max_range), rule.max_full_hit(shapes.size)) if len(shapes) else np.zeros(0)
    segs = _segments(topo)
    parts = convex_parts([o.polygon for o in topo.obstacles])
    vis = _visibility(xy, segs, parts, float(lidar.mount_x), float(lidar.min_range), r_each, lambda s, f: None)
    if not shapes.all_cylinders:
        vis = _flat_cut(vis, segs, shapes, rule)
    return views_from_intervals(topo, (segs, vis), poses, xy)


def cut_rows(cviews: "Views", pairs: I64, tol: float) -> list[tuple[I64, I64]]:
    """Per look-alike pair ``(p, q)``: the candidates that break it when built alone (``D``, sorted),
    and the counterpart pairs ``(c, c')`` (``M``, rows ``c < c'``) standing at the same place in the
    two lidar frames, of which building exactly one breaks it. Both empty: no layout from the
    candidates tells ``p`` from ``q``."""
    if not len(pairs):
        return []
    poses = np.unique(pairs)
    start, pts = cviews.grouped(poses)
    # the candidate index of every grouped row, in the same order
    want = np.zeros(cviews.n_poses, dtype=bool)
    want[poses] = True
    k = np.flatnonzero(want[cviews.pose])
    k = k[np.argsort(cviews.pose[k], kind="stable")]
    cand = cviews.refl[k]
    cnt = np.diff(start)
    owner = np.repeat(np.arange(len(poses)), cnt)
    gap = 4.0 * float(np.abs(pts).max(initial=0.0)) + 10.0 * tol + 1.0
    tree = cKDTree(np.column_stack([pts, owner * gap]))
    a = np.searchsorted(poses, pairs[:, 0])
    b = np.searchsorted(poses, pairs[:, 1])
    lim = tol * (1.0 + 1e-9) + 1e-12
    lone_rows: list[list[I64]] = [[] for _ in range(len(pairs))]
    twin_rows: list[list[I64]] = [[] for _ in range(len(pairs))]
    for src, dst in ((a, b), (b, a)):
        n_src = cnt[src]
        pr = np.repeat(np.arange(len(pairs)), n_src)
        rows = np.repeat(start[src], n_src) + (np.arange(int(n_src.sum())) - np.repeat(np.cumsum(n_src) - n_src, n_src))
        q = np.column_stack([pts[rows], np.repeat(dst, n_src) * gap])
        d, nb = tree.query(q, k=1, distance_upper_bound=lim)
        lone = ~np.isfinite(d)
        pr_l, c_l = pr[lone], cand[rows[lone]]
        bounds = np.searchsorted(pr_l, np.arange(len(pairs) + 1))
        hit = ~lone
        pr_t = pr[hit]
        c1 = cand[rows[hit]]
        c2 = cand[np.asarray(nb, dtype=np.int64)[hit]]
        tw = np.stack([np.minimum(c1, c2), np.maximum(c1, c2)], axis=1)
        keep = tw[:, 0] != tw[:, 1]
        pr_t, tw = pr_t[keep], tw[keep]
        tb = np.searchsorted(pr_t, np.arange(len(pairs) + 1))
        for i in range(len(pairs)):
            lone_rows[i].append(c_l[bounds[i]:bounds[i + 1]])
            twin_rows[i].append(tw[tb[i]:tb[i + 1]])
    out = []
    for lr, tr in zip(lone_rows, twin_rows):
        d_row = np.unique(np.concatenate(lr)).astype(np.int64)
        m_row = np.concatenate(tr).reshape(-1, 2)
        m_row = np.unique(m_row, axis=0).astype(np.int64) if len(m_row) else np.zeros((0, 2), dtype=np.int64)
        out.append((d_row, m_row))
    return out
