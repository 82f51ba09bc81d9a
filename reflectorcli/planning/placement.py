"""The placement rule: a :class:`~reflectorcli.model.topology.Topology` -> a reflector :class:`Layout`.

For every node on a road of width ``w`` with grid spacing ``s`` a reflector stands at each of
the four corners of the node's cell, ``along ± s/2`` and ``across ± (w/2 + setback)``. Spots
within 1 cm of each other are one reflector. A spot strictly inside a road corridor (closer
than ``w/2`` to the centre line, within the segment's extent), strictly inside an obstacle, or
listed in ``omit`` is dropped with its reason. A node whose every corner spot, on every road
through it, holds a reflector is a calibration node.

The work is vectorised: spots are numpy arrays; merging, the nearest-spot queries, the corridor
and obstacle tests use shapely's STRtree (no scipy on the layout's path: it would cost more to
import than the whole placement takes).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray

from reflectorcli.errors import InputError, Issue
from reflectorcli.model.topology import (
    LidarParams,
    Topology,
    fmt_num,
    lidar_params,
    load_lidar,
    load_map,
)

_EPS = 1e-9
from reflectorcli.model.layout import (
    DROP_REASONS,
    LAYOUT_KIND,
    MERGE_TOL,
    Dropped,
    Layout,
    load_layout,
    reflector_id,
)
from reflectorcli.model.vocab import Side, StartCase

__all__ = [
    "corner_spots",
    "generate_layout",
    "load_reflector_source",
]



# ----------------------------------------------------------------------------- generation


def corner_spots(topo: Topology) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """Every corner spot of the placement rule: positions, segment index, node index, left side flag.

    The one home of the rule ``along ± s/2``, ``across ± (w/2 + setback)``: the layout, the
    calibration check, the as-built check and the simulator's start calibration all use it.
    """
    half_s = topo.lattice.spacing / 2
    setback = topo.reflectors.setback
    xy_parts, seg_parts, node_parts, left_parts = [], [], [], []
    index = topo.node_index
    # corner order per node: left-back, left-front, right-back, right-front
    along_sign = np.array([-1.0, 1.0, -1.0, 1.0])
    across_sign = np.array([1.0, 1.0, -1.0, -1.0])
    for si, seg in enumerate(topo.segments):
        n = len(seg.nodes)
        t = np.arange(n, dtype=float) * topo.lattice.spacing
        d = np.array(seg.direction)
        lft = np.array(seg.left)
        centres = np.asarray(seg.a, dtype=float) + t[:, None] * d
        off = half_s * along_sign[:, None] * d + (seg.width / 2 + setback) * across_sign[:, None] * lft
        xy_parts.append((centres[:, None, :] + off[None, :, :]).reshape(-1, 2))
        seg_parts.append(np.full(4 * n, si, dtype=np.int64))
        node_parts.append(np.repeat(np.array([index[nid] for nid in seg.nodes], dtype=np.int64), 4))
        left_parts.append(np.tile(across_sign > 0, n))
    return (np.round(np.concatenate(xy_parts), 9), np.concatenate(seg_parts),
            np.concatenate(node_parts), np.concatenate(left_parts))


def _merge(xy: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Cluster spots closer than MERGE_TOL. Returns (representative spot of each spot, reps in order).

    The representative is the lowest spot index of its cluster (connected components of the
    pairs at most MERGE_TOL apart).
    """
    n = len(xy)
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    geoms = np.asarray(shapely.points(xy))
    a, b = shapely.STRtree(geoms).query(geoms, predicate="dwithin", distance=MERGE_TOL)
    rep_of_spot = _component_min(n, a.astype(np.int64), b.astype(np.int64))
    reps = np.unique(rep_of_spot)  # sorted: order of first appearance
    return rep_of_spot, reps


def _component_min(n: int, a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.int64]:
    """The lowest index of each node's connected component, for the undirected edges ``(a, b)``:
    minimum-label propagation with pointer jumping.

    >>> _component_min(5, np.array([3, 1]), np.array([1, 4])).tolist()
    [0, 1, 2, 1, 1]
    """
    label = np.arange(n, dtype=np.int64)
    while True:
        new = label.copy()
        np.minimum.at(new, a, label[b])
        np.minimum.at(new, b, label[a])
        new = new[new]
        if np.array_equal(new, label):
            return label
        label = new


def _nearest(pts: NDArray[np.float64], query: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distance to and index of the nearest of ``pts`` for every row of ``query`` (``inf`` and 0
    when ``pts`` is empty)."""
    if not len(pts) or not len(query):
        return np.full(len(query), np.inf), np.zeros(len(query), dtype=np.int64)
    tree = shapely.STRtree(np.asarray(shapely.points(pts)))
    (qi, k), dist = tree.query_nearest(shapely.points(query), return_distance=True, all_matches=False)
    out_d = np.full(len(query), np.inf)
    out_k = np.zeros(len(query), dtype=np.int64)
    out_d[qi], out_k[qi] = dist, k
    return out_d, out_k


def _corridor_hits(topo: Topology, pts: NDArray[np.float64]) -> NDArray[np.int64]:
    """Index of a segment whose corridor strictly contains each point, or -1."""
    segs = list(topo.segments)
    out = np.full(len(pts), -1, dtype=np.int64)
    if not segs or not len(pts):
        return out
    tree = shapely.STRtree(list(topo.corridors))
    pi, gi = tree.query(shapely.points(pts), predicate="intersects")
    if not len(pi):
        return out
    axis = np.array([s.axis for s in segs])[gi]
    centre = np.array([s.a[1 - s.axis] for s in segs])[gi]
    lo = np.array([min(s.a[s.axis], s.b[s.axis]) for s in segs])[gi]
    hi = np.array([max(s.a[s.axis], s.b[s.axis]) for s in segs])[gi]
    half_w = np.array([s.width / 2 for s in segs])[gi]
    p = pts[pi]
    along = np.where(axis == 0, p[:, 0], p[:, 1])
    across = np.where(axis == 0, p[:, 1], p[:, 0])
    inside = (np.abs(across - centre) < half_w - _EPS) & (along >= lo - _EPS) & (along <= hi + _EPS)
    # the first segment in map order wins, so the reported 'by' road is deterministic
    for k in np.flatnonzero(inside)[::-1]:
        out[pi[k]] = gi[k] if out[pi[k]] < 0 else min(out[pi[k]], gi[k])
    return out


def _obstacle_hits(topo: Topology, pts: NDArray[np.float64]) -> NDArray[np.int64]:
    """Index of an obstacle that strictly contains each point, or -1."""
    out = np.full(len(pts), -1, dtype=np.int64)
    if not topo.obstacles or not len(pts):
        return out
    tree = shapely.STRtree([o.polygon for o in topo.obstacles])
    pi, gi = tree.query(shapely.points(pts), predicate="within")
    order = np.lexsort((-gi, pi))  # smallest obstacle index last per point -> wins on assignment
    out[pi[order]] = gi[order]
    return out


def generate_layout(topo: Topology) -> Layout:
    """Apply the placement rule of CONTRACT.md to ``topo``.

    Raises :class:`InputError` when the map's ``reflectors.omit`` or ``reflectors.extra`` entries
    do not fit the plan (an omitted spot that is not planned, an extra reflector on top of a
    planned one, inside an obstacle or inside a road).
    """
    marked = topo.marked
    segs = list(topo.segments)
    spot_xy, spot_seg, spot_node, spot_left = corner_spots(topo)
    rep_of_spot, reps = _merge(spot_xy)
    pts = spot_xy[reps]

    reason = np.full(len(reps), -1, dtype=np.int64)
    by: list[str | None] = [None] * len(reps)
    corr = _corridor_hits(topo, pts)
    for k in np.flatnonzero(corr >= 0):
        reason[k] = 0
        by[k] = segs[corr[k]].road
    obs = _obstacle_hits(topo, pts)
    for k in np.flatnonzero((obs >= 0) & (reason < 0)):
        reason[k] = 1
        by[k] = topo.obstacles[obs[k]].id

    issues: list[Issue] = []
    omit = list(topo.reflectors.omit)
    omit_d, omit_k = _nearest(pts, np.array(omit, dtype=float).reshape(-1, 2))
    for oi, (ox, oy) in enumerate(omit):
        dist, ko = float(omit_d[oi]), int(omit_k[oi])
        if dist > MERGE_TOL:
            near = pts[ko] if len(pts) else None
            issues.append(_issue(topo, ("reflectors", "omit", oi),
                                 f"[{fmt_num(ox)}, {fmt_num(oy)}] is not a planned reflector spot",
                                 f"nearest planned spot is [{fmt_num(near[0])}, {fmt_num(near[1])}]"
                                 if near is not None else "the map plans no reflector spot"))
        elif reason[ko] < 0:
            reason[ko] = 2

    placed = reason < 0
    rep_pos = np.full(len(spot_xy), -1, dtype=np.int64)
    rep_pos[reps] = np.arange(len(reps))
    spot_placed = placed[rep_pos[rep_of_spot]]

    node_ids = [n.id for n in topo.nodes]
    keep = np.flatnonzero(placed)
    ids = [reflector_id(*pts[k]) for k in keep]
    xy = pts[keep]
    road = [segs[spot_seg[reps[k]]].road for k in keep]
    node = [node_ids[spot_node[reps[k]]] for k in keep]
    side: list[Side] = ["left" if spot_left[reps[k]] else "right" for k in keep]

    # extra reflectors: must not duplicate a planned one, or stand in a road or an obstacle
    if topo.reflectors.extra:
        ex_xy = np.array([(x, y) for _, x, y in topo.reflectors.extra], dtype=float)
        ex_corr = _corridor_hits(topo, ex_xy)
        ex_obs = _obstacle_hits(topo, ex_xy)
        ex_d, ex_k = _nearest(xy, ex_xy)
        taken = set(ids)
        for ei, (eid, ex, ey) in enumerate(topo.reflectors.extra):
            loc = ("reflectors", "extra", ei)
            if ex_d[ei] <= MERGE_TOL:
                issues.append(_issue(topo, (*loc, "at"), f"extra reflector '{eid}' is on planned reflector "
                                     f"{ids[int(ex_k[ei])]}",
                                     "remove it, or list the planned spot in 'omit' and move this one"))
                continue
            if ex_corr[ei] >= 0:
                issues.append(_issue(topo, (*loc, "at"), f"extra reflector '{eid}' stands inside road "
                                     f"'{segs[ex_corr[ei]].road}'", "reflectors stand beside roads"))
                continue
            if ex_obs[ei] >= 0:
                issues.append(_issue(topo, (*loc, "at"), f"extra reflector '{eid}' is inside obstacle "
                                     f"'{topo.obstacles[ex_obs[ei]].id}'"))
                continue
            if eid in taken:
                issues.append(_issue(topo, (*loc, "id"), f"id '{eid}' is already a planned reflector's id"))
                continue
            taken.add(eid)
            ids.append(eid)
            xy = np.vstack([xy, [[ex, ey]]])
            road.append(None)
            node.append(None)
            side.append("extra")
    if issues:
        raise InputError(issues)

    # calibration nodes: every corner spot of every road through the node holds a reflector
    node_ok = np.ones(len(topo.nodes), dtype=bool)
    np.logical_and.at(node_ok, spot_node, spot_placed)
    calib = tuple(node_ids[k] for k in np.flatnonzero(node_ok))
    roles: list[tuple[str, tuple[StartCase, ...]]] = []
    warnings: list[str] = []
    for k in np.flatnonzero(node_ok):
        tags = topo.nodes[k].tags
        r: list[StartCase] = []
        if "charger" in tags:
            r.append("charger")
        if "station" in tags:
            r.append("previous_target")
        r.append("return_path")
        roles.append((node_ids[k], tuple(r)))
    for n, ok in zip(topo.nodes, node_ok):
        if not ok and ({"charger", "station"} & set(n.tags)):
            warnings.append(f"{', '.join(sorted({'charger', 'station'} & set(n.tags)))} node '{n.id}' is not a "
                            "calibration node: a corner reflector is missing, so a task cannot start there")

    dropped = tuple(
        Dropped(float(pts[k][0]), float(pts[k][1]), DROP_REASONS[reason[k]],
                segs[spot_seg[reps[k]]].road, node_ids[spot_node[reps[k]]], by[k])
        for k in np.flatnonzero(~placed)
    )
    return Layout(
        map_name=topo.name,
        diameter=topo.reflectors.diameter,
        height=topo.reflectors.height,
        ids=tuple(ids),
        xy=np.ascontiguousarray(xy, dtype=float).reshape(-1, 2),
        road=tuple(road),
        node=tuple(node),
        side=tuple(side),
        calibration_nodes=calib,
        start_roles=tuple(roles),
        dropped=dropped,
        warnings=tuple(warnings),
        map_path=topo.source,
    )


def _issue(topo: Topology, loc: tuple[str | int, ...], message: str, hint: str | None = None) -> Issue:
    from reflectorcli.errors import format_path

    if topo.marked is not None:
        return topo.marked.issue(loc, message, hint)
    return Issue(topo.source, 1, format_path(loc), message, hint)


# ----------------------------------------------------------------------------- reflector sources


def load_reflector_source(path: str | os.PathLike[str]) -> tuple[Layout, LidarParams, str | None]:
    """``(layout, lidar, warning)`` from a layout file or a map file.

    A map file is laid out on the fly. A layout file takes its lidar from the map it references;
    when that map cannot be read (or none is named) the lidar has the map schema's defaults and
    ``warning`` says so.
    """
    try:
        head = Path(path).read_text(encoding="utf-8", errors="replace")[:4096]
    except OSError:
        head = ""
    if f"kind: {LAYOUT_KIND}" not in head and "roads" in head:
        topo = load_map(path)
        return generate_layout(topo), topo.lidar, None
    lay = load_layout(path)
    if lay.map_path is None:
        return lay, lidar_params(), "warning: the layout names no map; using the default lidar noise"
    try:
        return lay, load_lidar(lay.map_path), None  # the lidar only: not the whole map's topology
    except InputError:
        return lay, lidar_params(), (f"warning: cannot read the layout's map {lay.map_path}; using the default "
                                     "lidar noise (give --range-noise-m / --bearing-noise-deg)")
