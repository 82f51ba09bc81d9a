"""The survey plan for installers: walking order, tie distances and zones.

A :class:`SurveyPlan` is the layout arranged for the people who build it: every reflector gets a
sequence number in **walking order**, two **ties** (straight distances an installer measures with
a tape or a laser distance meter) so it can be placed, and the **zone** (map tile) of the printed
sheet it is on. The sheet formats are rendered from the plan,
one module each (:mod:`.csvsheet`, :mod:`.imk`, :mod:`.svg`, :mod:`.html`, :mod:`.dxf`), behind
the registry in :mod:`.formats`; every output is byte-deterministic (no dates, no random ids).

Walking order
    Roads are taken in map order. Each road is walked out and back: out along the side on the
    walker's left, back along the other side, so the installer always has the reflectors on the
    left hand and ends near where the road was entered. A road is entered from whichever end is
    nearer to the last reflector mounted. A reflector belongs to the road the layout credits it
    to (a shared corner goes to the first road in map order); one with no road (extra or
    surveyed reflectors) goes to the nearest road.

Ties
    A tie runs straight from a point the installer can stand at to the reflector. It must be
    measurable: no obstacle crosses the line (the same test as the lidar's line of sight,
    :func:`reflectorcli.geometry.sight.sightline_blocked`: a line touching an obstacle's edge is
    clear, one through a rack is not) and it is at most ``survey.max_tie_m`` long (default
    30 m, a site tape). The two ties of a reflector are taken, nearest first, from the map's
    ``references`` and named nodes that qualify; when fewer than two qualify, the rest come from
    reflectors **already mounted** (earlier in the walking order, kind ``"reflector"``), nearest
    first. The sheets say so (``R_3.5_2.5 (reflector, seq 12)``): such a tie carries that
    reflector's own placement error. A reflector with no qualifying reference nor earlier
    reflector keeps a blank tie.

Zones
    The sheet is cut into tiles of ``zone_size`` metres (default 24 m x 16 m: with its margin a
    zone's drawing is about 26 m wide, 260 mm at 1:100, an A4 landscape page) anchored at the whole-metre corner south-west of the
    reflectors. Tiles are named like a map grid: a column letter from the west (A, B, ...,
    Z, AA, ...) and a row number from the south (1, 2, ...), e.g. ``B3``. Tiles without a
    reflector are left out; zones are listed in the order the walk first enters them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from numpy.typing import NDArray

from reflectorcli.errors import UsageError
from reflectorcli.geometry.sight import convex_parts, sightline_blocked
from reflectorcli.model.layout import Layout
from reflectorcli.model.topology import Road, Topology

__all__ = [
    "DEFAULT_ZONE_SIZE",
    "RefPoint",
    "Zone",
    "SurveyPlan",
    "survey_plan",
]


#: Zone (sheet tile) size in metres, width along x and height along y.
DEFAULT_ZONE_SIZE = (24.0, 16.0)




@dataclass(frozen=True)
class RefPoint:
    """A point an installer measures from: a map reference (column, wall mark) or a named node.

    In a reflector tie (:meth:`SurveyPlan.ties`) it is an already-mounted reflector, kind
    ``"reflector"`` and ``seq`` its sequence number.
    """

    id: str
    x: float
    y: float
    #: ``"reference"`` (the map's ``references``), ``"node"`` (a named topology node) or ``"reflector"``
    kind: str
    seq: int = 0

    @property
    def label(self) -> str:
        """How the sheets name the point: its id, and for a mounted reflector its sequence number."""
        return f"{self.id} (reflector, seq {self.seq})" if self.kind == "reflector" else self.id


@dataclass(frozen=True, eq=False)
class Zone:
    """One tile of the printed sheet and the rows (walking-order positions) on it."""

    name: str
    bounds: tuple[float, float, float, float]
    rows: NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class SurveyPlan:
    """A layout in walking order with tie distances and zones; rows are walking-order positions.

    Row ``k`` is reflector ``order[k]`` of :attr:`layout`; its sequence number is ``k + 1``.
    """

    topo: Topology
    layout: Layout
    #: layout index of each row
    order: NDArray[np.int64]
    #: ``"out"`` or ``"back"``: the leg of the road's walk each row is mounted on
    leg: tuple[str, ...]
    #: index into :attr:`topo.roads` of the road each row is walked with
    walk_road: NDArray[np.int64]
    refs: tuple[RefPoint, ...]
    #: (rows, 2) index into :attr:`refs` of each tie's reference point, -1 for a reflector tie or none
    tie_ref: NDArray[np.int64]
    #: (rows, 2) distances in metres of the ties, NaN if none
    tie_dist: NDArray[np.float64]
    zones: tuple[Zone, ...]
    #: zone index (into :attr:`zones`) of each row
    zone_of_row: NDArray[np.int64]
    zone_size: tuple[float, float]
    #: (rows, 2) the earlier row a tie runs to when it ties to a mounted reflector, else -1
    tie_row: NDArray[np.int64] | None = None
    #: longest tie allowed (``survey.max_tie_m``), metres
    max_tie: float = 30.0

    def __len__(self) -> int:
        return len(self.order)

    @cached_property
    def ids(self) -> tuple[str, ...]:
        return tuple(self.layout.ids[k] for k in self.order)

    @cached_property
    def xy(self) -> NDArray[np.float64]:
        """Reflector positions, (rows, 2), walking order."""
        return np.ascontiguousarray(self.layout.xy[self.order]).reshape(-1, 2)

    @cached_property
    def seq(self) -> NDArray[np.int64]:
        return np.arange(1, len(self.order) + 1, dtype=np.int64)

    def road(self, row: int) -> str | None:
        return self.layout.road[int(self.order[row])]

    def node(self, row: int) -> str | None:
        return self.layout.node[int(self.order[row])]

    def side(self, row: int) -> str:
        return self.layout.side[int(self.order[row])]

    def zone_name(self, row: int) -> str:
        return self.zones[int(self.zone_of_row[row])].name

    def tie_point(self, row: int, j: int) -> RefPoint | None:
        """The point tie ``j`` (0 or 1) of ``row`` runs from, None when the tie is blank."""
        r = int(self.tie_ref[row, j])
        if r >= 0:
            return self.refs[r]
        if self.tie_row is not None:
            e = int(self.tie_row[row, j])
            if e >= 0:
                x, y = self.xy[e]
                return RefPoint(self.ids[e], float(x), float(y), "reflector", e + 1)
        return None

    def ties(self, row: int) -> list[tuple[RefPoint, float]]:
        """The (point, distance) pairs of one row: references nearest first, then mounted reflectors."""
        out = []
        for j in range(2):
            rp = self.tie_point(row, j)
            if rp is not None:
                out.append((rp, float(self.tie_dist[row, j])))
        return out

    @cached_property
    def reflector_ties(self) -> int:
        """Rows with at least one tie to an already-mounted reflector."""
        if self.tie_row is None or not len(self.order):
            return 0
        return int(np.count_nonzero((self.tie_row >= 0).any(axis=1)))

    @cached_property
    def untied(self) -> int:
        """Rows with no tie at all (nothing within reach on a clear line)."""
        if not len(self.order):
            return 0
        return int(np.count_nonzero(np.isnan(self.tie_dist[:, 0])))

    @cached_property
    def walk_length_m(self) -> float:
        """Straight-line length of the walk from reflector to reflector, metres."""
        if len(self.order) < 2:
            return 0.0
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum())

    @cached_property
    def calibration_xy(self) -> NDArray[np.float64]:
        pts = [(self.topo.node(n).x, self.topo.node(n).y) for n in self.layout.calibration_nodes
               if n in self.topo.node_index]
        return np.array(pts, dtype=float).reshape(-1, 2)

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """Bounding box of roads, obstacles, reflectors and reference points."""
        parts = [np.asarray(self.topo.bounds()).reshape(2, 2)]
        if len(self.order):
            parts.append(self.xy)
        if self.refs:
            parts.append(np.array([(r.x, r.y) for r in self.refs], dtype=float))
        pts = np.vstack(parts)
        x0, y0 = pts.min(axis=0)
        x1, y1 = pts.max(axis=0)
        return (float(x0) - margin, float(y0) - margin, float(x1) + margin, float(y1) + margin)


# ----------------------------------------------------------------------------- building the plan


def _project(road: Road, pts: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arc length along ``road`` and signed offset (left of travel positive) of each point."""
    n = len(pts)
    best = np.full(n, np.inf)
    s_out = np.zeros(n)
    d_out = np.zeros(n)
    offset = 0.0
    for seg in road.segments:
        a = np.asarray(seg.a, dtype=float)
        u = np.asarray(seg.direction, dtype=float)
        lft = np.asarray(seg.left, dtype=float)
        rel = pts - a
        t = np.clip(rel @ u, 0.0, seg.length)
        dist = np.hypot(*(rel - t[:, None] * u).T) if n else np.zeros(0)
        better = dist < best - 1e-9  # the first segment wins a tie (a corner point)
        best = np.where(better, dist, best)
        s_out = np.where(better, offset + t, s_out)
        d_out = np.where(better, rel @ lft, d_out)
        offset += seg.length
    return s_out, d_out


def _assign_roads(topo: Topology, layout: Layout) -> NDArray[np.int64]:
    """Road index of every reflector: the credited road, else the nearest one (first on ties)."""
    road_index = {r.id: i for i, r in enumerate(topo.roads)}
    out = np.array([road_index.get(r, -1) if r is not None else -1 for r in layout.road], dtype=np.int64)
    lost = np.flatnonzero(out < 0)
    if len(lost):
        lines = np.array([r.line for r in topo.roads], dtype=object)
        pts = np.asarray(shapely.points(layout.xy[lost]))
        for chunk in range(0, len(lost), 4096):
            sl = slice(chunk, chunk + 4096)
            dist = shapely.distance(pts[sl][:, None], lines[None, :])
            out[lost[sl]] = np.argmin(dist, axis=1)
    return out


def _walking_order(topo: Topology, layout: Layout) -> tuple[NDArray[np.int64], list[str], NDArray[np.int64]]:
    n = len(layout)
    if n == 0:
        return np.zeros(0, dtype=np.int64), [], np.zeros(0, dtype=np.int64)
    road_of = _assign_roads(topo, layout)
    by_road: dict[int, NDArray[np.int64]] = {}
    order_roads = np.argsort(road_of, kind="stable")
    splits = np.flatnonzero(np.diff(road_of[order_roads])) + 1
    for grp in np.split(order_roads, splits):
        by_road[int(road_of[grp[0]])] = grp
    order: list[NDArray[np.int64]] = []
    legs: list[str] = []
    roads_of_rows: list[NDArray[np.int64]] = []
    pos = np.asarray(topo.roads[0].points[0], dtype=float)
    for ri, road in enumerate(topo.roads):
        members = by_road.get(ri)
        if members is None:
            continue
        pts = layout.xy[members]
        s, d = _project(road, pts)
        first = np.asarray(road.points[0], dtype=float)
        last = np.asarray(road.points[-1], dtype=float)
        if np.hypot(*(pos - last)) < np.hypot(*(pos - first)) - 1e-9:
            s, d = road.length - s, -d
        s = np.round(s, 6)
        out_mask = d >= 0
        out_idx, back_idx = members[out_mask], members[~out_mask]
        # sort keys: arc length, then layout order (deterministic ties)
        out_sorted = out_idx[np.lexsort((out_idx, s[out_mask]))]
        back_sorted = back_idx[np.lexsort((back_idx, -s[~out_mask]))]
        seq = np.concatenate([out_sorted, back_sorted])
        order.append(seq)
        legs += ["out"] * len(out_sorted) + ["back"] * len(back_sorted)
        roads_of_rows.append(np.full(len(seq), ri, dtype=np.int64))
        pos = layout.xy[seq[-1]]
    return np.concatenate(order), legs, np.concatenate(roads_of_rows)


def _reference_points(topo: Topology) -> tuple[RefPoint, ...]:
    refs = [RefPoint(r.id, float(r.x), float(r.y), "reference") for r in topo.references]
    refs += [RefPoint(n.id, float(n.x), float(n.y), "node") for n in topo.nodes if n.id != n.lattice_id]
    return tuple(refs)


def _col_name(i: int) -> str:
    """Spreadsheet-style column letters: 0 -> A, 25 -> Z, 26 -> AA."""
    name = ""
    i += 1
    while i:
        i, rem = divmod(i - 1, 26)
        name = chr(ord("A") + rem) + name
    return name


def _zones(xy: NDArray[np.float64], size: tuple[float, float]) -> tuple[tuple[Zone, ...], NDArray[np.int64]]:
    if not len(xy):
        return (), np.zeros(0, dtype=np.int64)
    zw, zh = size
    x0 = math.floor(float(xy[:, 0].min()))
    y0 = math.floor(float(xy[:, 1].min()))
    col = np.floor((xy[:, 0] - x0) / zw + 1e-9).astype(np.int64)
    row = np.floor((xy[:, 1] - y0) / zh + 1e-9).astype(np.int64)
    key = col * (int(row.max()) + 1) + row
    # zones in the order the walk first enters them
    _, first = np.unique(key, return_index=True)
    zones: list[Zone] = []
    zone_of_row = np.zeros(len(xy), dtype=np.int64)
    for zi, k in enumerate(sorted(first.tolist())):
        c, r = int(col[k]), int(row[k])
        rows = np.flatnonzero(key == key[k])
        zone_of_row[rows] = zi
        bx, by = x0 + c * zw, y0 + r * zh
        zones.append(Zone(f"{_col_name(c)}{r + 1}", (bx, by, bx + zw, by + zh), rows))
    return tuple(zones), zone_of_row


#: candidates tested per round (nearest first) before looking further out
_TIE_BATCH = 4
#: nearest reflectors looked at for a tie to a mounted one, per round
_REFLECTOR_K = (16, 64, 256)


def _ties(topo: Topology, xy: NDArray[np.float64], refs: tuple[RefPoint, ...],
          max_tie: float) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Two measurable ties per row (walking order): clear line, at most ``max_tie`` long.

    References and named nodes first, nearest first (equal distances to the nanometre: the
    earlier reference); then reflectors of earlier rows, nearest first (equal: the earlier row).
    """
    from scipy.spatial import cKDTree

    n = len(xy)
    tie_ref = np.full((n, 2), -1, dtype=np.int64)
    tie_row = np.full((n, 2), -1, dtype=np.int64)
    tie_dist = np.full((n, 2), np.nan)
    if n == 0:
        return tie_ref, tie_row, tie_dist
    parts = convex_parts([o.polygon for o in topo.obstacles])
    filled = np.zeros(n, dtype=np.int64)
    reach = max_tie * (1 + 1e-12)

    def take(rows: NDArray[np.int64], src: NDArray[np.float64], dist: NDArray[np.float64],
             ident: NDArray[np.int64], into: NDArray[np.int64]) -> None:
        # candidates come sorted by row, then distance: the first clear ones fill the free slots
        clear = ~sightline_blocked(src, xy[rows], parts) if len(rows) else np.zeros(0, dtype=bool)
        for r, d, i in zip(rows[clear].tolist(), dist[clear].tolist(), ident[clear].tolist()):
            f = filled[r]
            if f < 2:
                into[r, f] = i
                tie_dist[r, f] = d
                filled[r] = f + 1

    if refs:
        ref_xy = np.array([(r.x, r.y) for r in refs], dtype=float)
        pairs = cKDTree(xy).sparse_distance_matrix(cKDTree(ref_xy), reach, output_type="ndarray")
        row, ref = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
        dist = np.hypot(xy[row, 0] - ref_xy[ref, 0], xy[row, 1] - ref_xy[ref, 1])
        keep = dist <= reach
        row, ref, dist = row[keep], ref[keep], dist[keep]
        srt = np.lexsort((ref, np.round(dist, 9), row))
        row, ref, dist = row[srt], ref[srt], dist[srt]
        first = np.searchsorted(row, row, side="left")
        rank = np.arange(len(row)) - first
        top = int(rank.max()) + 1 if len(rank) else 0
        for lo in range(0, top, _TIE_BATCH):
            sel = (rank >= lo) & (rank < lo + _TIE_BATCH) & (filled[row] < 2)
            if not sel.any():
                if not (filled[row] < 2).any():
                    break
                continue
            take(row[sel], ref_xy[ref[sel]], dist[sel], ref[sel], tie_ref)
    tree = None
    for k in _REFLECTOR_K:
        need = np.flatnonzero(filled < 2)
        need = need[need > 0]  # the first reflector has nothing mounted before it
        if not len(need):
            break
        if tree is None:
            tree = cKDTree(xy)
        kk = min(k, n)
        d, e = tree.query(xy[need], k=kk, distance_upper_bound=reach)
        d, e = np.asarray(d).reshape(len(need), kk), np.asarray(e).reshape(len(need), kk)
        rows = np.repeat(need, kk)
        d, e = d.ravel(), e.ravel()
        ok = (e < n) & (e < rows)
        rows, d, e = rows[ok], d[ok], e[ok]
        # a tie already taken to this reflector is not taken twice
        ok = (tie_row[rows, 0] != e)
        rows, d, e = rows[ok], d[ok], e[ok]
        srt = np.lexsort((e, np.round(d, 9), rows))
        rows, d, e = rows[srt], d[srt], e[srt]
        take(rows, xy[e], np.hypot(*(xy[e] - xy[rows]).T), e, tie_row)
        if kk == n:
            break
    return tie_ref, tie_row, tie_dist


def survey_plan(topo: Topology, layout: Layout, *,
                zone_size: tuple[float, float] = DEFAULT_ZONE_SIZE) -> SurveyPlan:
    """Arrange ``layout`` for installers: walking order, tie distances and zones.

    Parameters
    ----------
    topo
        The map the layout belongs to (roads for the walk, references and named nodes for ties).
    layout
        The reflectors to survey, generated (:func:`~reflectorcli.planning.placement.generate_layout`) or
        loaded from a layout file.
    zone_size
        Width and height in metres of the sheet tiles used for the html page breaks.

    Examples
    --------
    >>> from reflectorcli.model.topology import load_map
    >>> from reflectorcli.planning.placement import generate_layout
    >>> topo = load_map("maps/paper-1m.yaml")
    >>> plan = survey_plan(topo, generate_layout(topo))
    >>> plan.ids[:2], plan.leg[:1]
    (('R_-0.5_0.5', 'R_0.5_0.5'), ('out',))
    >>> [(r.id, round(d, 3)) for r, d in plan.ties(0)]
    [('CHG1', 0.707), ('COL-A1', 2.236)]
    """
    if not (zone_size[0] > 0 and zone_size[1] > 0 and all(map(math.isfinite, zone_size))):
        raise UsageError(f"zone size must be two positive numbers of metres, got {zone_size}")
    order, legs, walk_road = _walking_order(topo, layout)
    refs = _reference_points(topo)
    xy = layout.xy[order].reshape(-1, 2)
    max_tie = float(getattr(topo, "survey_max_tie", 30.0))
    tie_ref, tie_row, tie_dist = _ties(topo, xy, refs, max_tie)
    zones, zone_of_row = _zones(xy, zone_size)
    return SurveyPlan(topo=topo, layout=layout, order=order, leg=tuple(legs), walk_road=walk_road,
                      refs=refs, tie_ref=tie_ref, tie_dist=tie_dist, zones=zones,
                      zone_of_row=zone_of_row, zone_size=(float(zone_size[0]), float(zone_size[1])),
                      tie_row=tie_row, max_tie=max_tie)


