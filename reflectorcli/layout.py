"""The placement rule: a :class:`~reflectorcli.topology.Topology` -> a reflector :class:`Layout`.

For every node on a road of width ``w`` with grid spacing ``s`` a reflector stands at each of
the four corners of the node's cell, ``along ± s/2`` and ``across ± (w/2 + setback)``. Spots
within 1 cm of each other are one reflector. A spot strictly inside a road corridor (closer
than ``w/2`` to the centre line, within the segment's extent), strictly inside an obstacle, or
listed in ``omit`` is dropped with its reason. A node whose every corner spot, on every road
through it, holds a reflector is a calibration node.

The work is vectorised: spots are numpy arrays, merging uses a KD-tree, the corridor and
obstacle tests use shapely's STRtree.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .errors import InputError, Issue
from .schema import LayoutFile, validate
from .topology import LidarParams, Topology, fmt_num, lidar_params, load_map
from .yamlio import atomic_write, dump_flow_yaml, load_marked

__all__ = [
    "load_reflector_source",
    "MERGE_TOL",
    "DROP_REASONS",
    "START_CASES",
    "Dropped",
    "Layout",
    "generate_layout",
    "reflector_id",
    "layout_to_yaml",
    "write_layout",
    "load_layout",
]

#: Spots closer than this are one reflector (metres).
MERGE_TOL = 0.01
#: Why a planned spot holds no reflector, in the order they are tested.
DROP_REASONS = ("corridor", "obstacle", "omit")
#: Start cases of a mission (CONTRACT.md) and the node tag that makes a node eligible for each.
START_CASES = ("charger", "previous_target", "return_path")
_EPS = 1e-9
LAYOUT_KIND = "reflectorcli/layout"
LAYOUT_VERSION = 1


def reflector_id(x: float, y: float) -> str:
    """Stable id of the planned reflector at ``(x, y)``.

    >>> reflector_id(12.5, -0.5)
    'R_12.5_-0.5'
    """
    return f"R_{fmt_num(x)}_{fmt_num(y)}"


@dataclass(frozen=True)
class Dropped:
    """A planned spot that holds no reflector, and why."""

    x: float
    y: float
    reason: str
    road: str
    node: str
    #: the road or obstacle id that caused a ``corridor`` or ``obstacle`` drop
    by: str | None = None


@dataclass(frozen=True, eq=False)
class Layout:
    """Reflector positions (struct of arrays) with their provenance and the calibration nodes."""

    map_name: str
    diameter: float
    height: float
    ids: tuple[str, ...]
    xy: NDArray[np.float64]
    road: tuple[str | None, ...]
    node: tuple[str | None, ...]
    side: tuple[str, ...]
    calibration_nodes: tuple[str, ...]
    #: node id -> start cases it may serve (``charger``, ``previous_target``, ``return_path``)
    start_roles: tuple[tuple[str, tuple[str, ...]], ...]
    dropped: tuple[Dropped, ...]
    #: things a planner should know that do not make the map wrong
    warnings: tuple[str, ...] = ()
    #: the map file this layout was generated from, when known
    map_path: str | None = None

    def __len__(self) -> int:
        return len(self.ids)

    @cached_property
    def index(self) -> dict[str, int]:
        return {rid: k for k, rid in enumerate(self.ids)}

    @cached_property
    def tree(self) -> cKDTree:
        """KD-tree over reflector positions, for association and neighbour queries."""
        return cKDTree(self.xy)

    def counts_per_road(self) -> dict[str, int]:
        """Reflectors credited to each road (a shared reflector counts for the first road)."""
        return dict(Counter(r if r is not None else "(extra)" for r in self.road))

    def dropped_by_reason(self) -> dict[str, int]:
        c = Counter(d.reason for d in self.dropped)
        return {r: c.get(r, 0) for r in DROP_REASONS}

    def roles_of(self, node: str) -> tuple[str, ...]:
        return dict(self.start_roles).get(node, ())

    def to_json_dict(self, topo: Topology | None = None) -> dict[str, Any]:
        """The ``layout --json`` object of CONTRACT.md (plus ``start_nodes`` and ``warnings``)."""
        out: dict[str, Any] = {
            "map": self.map_name,
            "reflectors": [
                {"id": rid, "x": _r(x), "y": _r(y), "road": road, "node": node, "side": side}
                for rid, (x, y), road, node, side in zip(self.ids, self.xy.tolist(), self.road, self.node, self.side)
            ],
            "calibration_nodes": list(self.calibration_nodes),
            "start_nodes": [{"node": n, "roles": list(r)} for n, r in self.start_roles],
            "dropped": [
                {"x": _r(d.x), "y": _r(d.y), "reason": d.reason, "road": d.road, "node": d.node, "by": d.by}
                for d in self.dropped
            ],
            "warnings": list(self.warnings),
        }
        if topo is not None:
            out["nodes"] = [{"id": n.id, "x": _r(n.x), "y": _r(n.y), "tags": list(n.tags)} for n in topo.nodes]
        return out


def _r(v: float) -> float:
    return round(float(v), 6) + 0.0  # + 0.0 turns -0.0 into 0.0


# ----------------------------------------------------------------------------- generation


def _spots(topo: Topology) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """Every planned corner spot: positions, segment index, node index, left side flag."""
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
    """Cluster spots closer than MERGE_TOL. Returns (representative spot of each spot, reps in order)."""
    n = len(xy)
    pairs = cKDTree(xy).query_pairs(MERGE_TOL, output_type="ndarray")
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components  # lazy: 70 ms of import

    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    first = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, label, np.arange(n))
    rep_of_spot = first[label]
    reps = np.unique(rep_of_spot)  # sorted: order of first appearance
    return rep_of_spot, reps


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
    spot_xy, spot_seg, spot_node, spot_left = _spots(topo)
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
    tree = cKDTree(pts)
    for oi, (ox, oy) in enumerate(topo.reflectors.omit):
        dist, k = tree.query((ox, oy))
        if dist > MERGE_TOL:
            near = pts[k]
            issues.append(_issue(topo, ("reflectors", "omit", oi),
                                 f"[{fmt_num(ox)}, {fmt_num(oy)}] is not a planned reflector spot",
                                 f"nearest planned spot is [{fmt_num(near[0])}, {fmt_num(near[1])}]"))
        elif reason[k] < 0:
            reason[k] = 2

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
    side = ["left" if spot_left[reps[k]] else "right" for k in keep]

    # extra reflectors: must not duplicate a planned one, or stand in a road or an obstacle
    if topo.reflectors.extra:
        ex_xy = np.array([(x, y) for _, x, y in topo.reflectors.extra], dtype=float)
        ex_corr = _corridor_hits(topo, ex_xy)
        ex_obs = _obstacle_hits(topo, ex_xy)
        placed_tree = cKDTree(xy) if len(xy) else None
        taken = set(ids)
        for ei, (eid, ex, ey) in enumerate(topo.reflectors.extra):
            loc = ("reflectors", "extra", ei)
            if placed_tree is not None:
                dist, k = placed_tree.query((ex, ey))
                if dist <= MERGE_TOL:
                    issues.append(_issue(topo, (*loc, "at"), f"extra reflector '{eid}' is on planned reflector {ids[k]}",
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
    roles: list[tuple[str, tuple[str, ...]]] = []
    warnings: list[str] = []
    for k in np.flatnonzero(node_ok):
        tags = topo.nodes[k].tags
        r = []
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
    from .errors import format_path

    if topo.marked is not None:
        return topo.marked.issue(loc, message, hint)
    return Issue(topo.source, 1, format_path(loc), message, hint)


# ----------------------------------------------------------------------------- layout files


def layout_to_yaml(layout: Layout, *, map_ref: str | None = None,
                   origin: str = "generated by `reflectorcli layout`; edit the map, not this file") -> str:
    """The layout file text: a YAML mapping, one reflector per line, byte-stable.

    ``origin`` is the comment on the first line saying where the file came from.
    """
    lines = [
        f"# reflectorcli layout: {origin}",
        f"kind: {LAYOUT_KIND}",
        f"version: {LAYOUT_VERSION}",
        f"map_name: {dump_flow_yaml(layout.map_name)}",
    ]
    if map_ref is not None:
        lines.append(f"map: {dump_flow_yaml(map_ref)}")
    lines += [
        f"diameter_m: {dump_flow_yaml(_r(layout.diameter))}",
        f"height_m: {dump_flow_yaml(_r(layout.height))}",
        f"calibration_nodes: {dump_flow_yaml(list(layout.calibration_nodes))}",
        "start_nodes:" + ("" if layout.start_roles else " []"),
    ]
    lines += [f"  - {dump_flow_yaml({'node': n, 'roles': list(r)})}" for n, r in layout.start_roles]
    lines.append("reflectors:" + ("" if len(layout) else " []"))
    for rid, (x, y), road, node, side in zip(layout.ids, layout.xy.tolist(), layout.road, layout.node, layout.side):
        lines.append("  - " + dump_flow_yaml({"id": rid, "x": _r(x), "y": _r(y), "road": road, "node": node,
                                              "side": side}))
    lines.append("dropped:" + ("" if layout.dropped else " []"))
    for d in layout.dropped:
        lines.append("  - " + dump_flow_yaml({"x": _r(d.x), "y": _r(d.y), "reason": d.reason, "road": d.road,
                                              "node": d.node, "by": d.by}))
    return "\n".join(lines) + "\n"


def write_layout(layout: Layout, path: str | os.PathLike[str], *, origin: str | None = None) -> None:
    """Write the layout file atomically; the map is referenced relative to the file.

    ``origin`` replaces the first-line comment (e.g. for an as-built layout from a survey).
    """
    map_ref = None
    if layout.map_path is not None:
        map_ref = os.path.relpath(Path(layout.map_path).resolve(), Path(path).resolve().parent)
    text = layout_to_yaml(layout, map_ref=map_ref) if origin is None else layout_to_yaml(
        layout, map_ref=map_ref, origin=origin)
    atomic_write(path, text)


def _fast_parse(text: str) -> dict[str, Any] | None:
    """Parse the exact form :func:`layout_to_yaml` writes (values and list items as JSON).

    A general YAML parser needs over a second for a 15,000-reflector layout; this reads it in
    milliseconds. Anything else (hand edits, other YAML styles) returns None and goes the slow,
    fully located way.
    """
    import json

    data: dict[str, Any] = {}
    current: list[Any] | None = None
    try:
        for line in text.splitlines():
            if not line or line.startswith("#"):
                continue
            if line.startswith("  - "):
                if current is None:
                    return None
                current.append(json.loads(line[4:]))
                continue
            key, sep, rest = line.partition(":")
            if not sep or key.startswith(" ") or key in data:
                return None
            rest = rest.strip()
            if not rest:
                current = data[key] = []
                continue
            current = None
            try:
                data[key] = json.loads(rest)
            except ValueError:
                if key != "kind":  # the one plain (unquoted) scalar the writer emits
                    return None
                data[key] = rest
    except ValueError:
        return None
    return data


def load_layout(path: str | os.PathLike[str]) -> Layout:
    """Read a layout file written by :func:`write_layout`; located errors as :class:`InputError`."""
    from pydantic import ValidationError

    spec: LayoutFile | None = None
    file = str(path)
    try:
        fast = _fast_parse(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        fast = None  # the slow path reports it with its location
    if fast is not None:
        try:
            spec = LayoutFile.model_validate(fast)
        except ValidationError:
            spec = None
    if spec is None:
        marked = load_marked(path, what="layout file", example_key="kind")
        if marked.data.get("kind") != LAYOUT_KIND:
            if "roads" in marked.data and "grid" in marked.data:
                raise InputError.single(marked.file, "this is a map file, not a layout file", line=1, path="kind",
                                        hint="make a layout with `reflectorcli layout MAP -o LAYOUT.yaml`")
        spec = validate(LayoutFile, marked)
        file = marked.file
    return _layout_from_spec(spec, file)


def _layout_from_spec(spec: LayoutFile, file: str) -> Layout:
    seen: dict[str, int] = {}
    dups = []
    for k, r in enumerate(spec.reflectors):
        if r.id in seen:
            dups.append((k, r.id))
        seen.setdefault(r.id, k)
    if dups:
        marked = load_marked(file, what="layout file", example_key="kind")
        raise InputError(marked.issue(("reflectors", k, "id"), f"duplicate reflector id '{rid}'",
                                      f"already used by reflectors[{seen[rid]}]") for k, rid in dups)
    map_path = None
    if spec.map is not None:
        map_path = str(Path(file).parent / spec.map)
    return Layout(
        map_name=spec.map_name,
        diameter=spec.diameter_m,
        height=spec.height_m,
        ids=tuple(r.id for r in spec.reflectors),
        xy=np.array([(r.x, r.y) for r in spec.reflectors], dtype=float).reshape(-1, 2),
        road=tuple(r.road for r in spec.reflectors),
        node=tuple(r.node for r in spec.reflectors),
        side=tuple(r.side for r in spec.reflectors),
        calibration_nodes=tuple(spec.calibration_nodes),
        start_roles=tuple((s.node, tuple(s.roles)) for s in spec.start_nodes),
        dropped=tuple(Dropped(d.x, d.y, d.reason, d.road, d.node, d.by) for d in spec.dropped),
        map_path=map_path,
    )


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
        return lay, load_map(lay.map_path).lidar, None
    except InputError:
        return lay, lidar_params(), (f"warning: cannot read the layout's map {lay.map_path}; using the default "
                                     "lidar noise (give --range-noise-m / --bearing-noise-deg)")
