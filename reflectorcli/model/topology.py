"""The warehouse as a topology: lattice, nodes, roads, obstacles, as a graph and as geometry.

:func:`load_map` reads a map file, validates it against :mod:`reflectorcli.model.schema`, expands
``repeat``, checks what a schema cannot (lattice points, axis-parallel roads, duplicate ids,
named nodes on roads, valid obstacle shapes) and returns a frozen :class:`Topology` in SI units.
Every problem in the file is reported at once with its line.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely import affinity

from reflectorcli.errors import InputError, Issue
from reflectorcli.io.yamlio import Marked, load_marked
from reflectorcli.model import budget
from reflectorcli.model.mounts import MountSpot, expand_mounts
from reflectorcli.model.schema import LidarSpec, MapFile, MapLidarPart, RoadSpec, validate

__all__ = [
    "LATTICE_TOL",
    "MAX_NODES",
    "Lattice",
    "Segment",
    "Road",
    "Node",
    "Obstacle",
    "Reference",
    "InterferenceZone",
    "LidarParams",
    "lidar_params",
    "ReflectorParams",
    "Topology",
    "fmt_num",
    "node_id",
    "load_lidar",
    "load_map",
    "build_topology",
]

#: A coordinate is on the lattice when within this many metres of a lattice point.
LATTICE_TOL = 1e-6
#: Maps larger than this are refused (a typo such as spacing 0.0001 would otherwise hang).
MAX_NODES = budget.CAPS["lattice nodes"].cap


def fmt_num(v: float) -> str:
    """Shortest text of a coordinate, as used in ids.

    >>> fmt_num(20.0), fmt_num(12.5), fmt_num(-3.0), fmt_num(-0.0), fmt_num(0.1 + 0.2)
    ('20', '12.5', '-3', '0', '0.3')
    """
    r = round(float(v), 6)
    if r == 0:
        return "0"
    if r == int(r):
        return str(int(r))
    return repr(r)


def node_id(x: float, y: float) -> str:
    """Id of the unnamed node at ``(x, y)``.

    >>> node_id(12.5, -3)
    'n_12.5_-3'
    """
    return f"n_{fmt_num(x)}_{fmt_num(y)}"


@dataclass(frozen=True)
class Lattice:
    """Points ``origin + (i, j) * spacing`` for integer i, j."""

    spacing: float
    origin: tuple[float, float] = (0.0, 0.0)

    def index(self, x: float, y: float) -> tuple[int, int] | None:
        """Integer lattice index of ``(x, y)``, or None when it is not a lattice point."""
        fi = (x - self.origin[0]) / self.spacing
        fj = (y - self.origin[1]) / self.spacing
        i, j = round(fi), round(fj)
        if abs(fi - i) * self.spacing > LATTICE_TOL or abs(fj - j) * self.spacing > LATTICE_TOL:
            return None
        return int(i), int(j)

    def point(self, i: int, j: int) -> tuple[float, float]:
        return (
            round(self.origin[0] + i * self.spacing, 9),
            round(self.origin[1] + j * self.spacing, 9),
        )

    def nearest(self, x: float, y: float) -> tuple[float, float]:
        i = round((x - self.origin[0]) / self.spacing)
        j = round((y - self.origin[1]) / self.spacing)
        return self.point(int(i), int(j))


@dataclass(frozen=True)
class Segment:
    """One axis-parallel straight piece of a road, from lattice index ``a`` to ``b``."""

    road: str
    index: int
    a: tuple[float, float]
    b: tuple[float, float]
    width: float
    #: 0 when the segment runs along x, 1 along y
    axis: int
    #: +1 when it runs towards increasing coordinate, -1 otherwise
    sense: int
    #: node ids from a to b, one per lattice point
    nodes: tuple[str, ...]

    @property
    def length(self) -> float:
        return abs(self.b[self.axis] - self.a[self.axis])

    @property
    def direction(self) -> tuple[float, float]:
        """Unit vector from a to b."""
        return (float(self.sense), 0.0) if self.axis == 0 else (0.0, float(self.sense))

    @property
    def left(self) -> tuple[float, float]:
        """Unit normal pointing to the left of the travel direction a -> b."""
        dx, dy = self.direction
        return (-dy, dx)

    def corridor(self) -> shapely.Polygon:
        """The road's corridor along this segment: the centre line widened to ``width``."""
        h = self.width / 2
        if self.axis == 0:
            x0, x1 = sorted((self.a[0], self.b[0]))
            return shapely.box(x0, self.a[1] - h, x1, self.a[1] + h)
        y0, y1 = sorted((self.a[1], self.b[1]))
        return shapely.box(self.a[0] - h, y0, self.a[0] + h, y1)


@dataclass(frozen=True)
class Road:
    id: str
    points: tuple[tuple[float, float], ...]
    width: float
    segments: tuple[Segment, ...]

    @property
    def length(self) -> float:
        return sum(s.length for s in self.segments)

    @property
    def line(self) -> shapely.LineString:
        return shapely.LineString(self.points)


@dataclass(frozen=True)
class Node:
    id: str
    x: float
    y: float
    tags: tuple[str, ...]
    #: ids of the roads through this node, in map order
    roads: tuple[str, ...]
    #: the unnamed id ``n_<x>_<y>``; equals ``id`` unless the map names the node
    lattice_id: str


@dataclass(frozen=True)
class Obstacle:
    id: str
    kind: str
    polygon: shapely.Polygon


@dataclass(frozen=True)
class Reference:
    id: str
    x: float
    y: float


@dataclass(frozen=True)
class InterferenceZone:
    id: str
    rect: tuple[float, float, float, float]
    false_per_scan: float


@dataclass(frozen=True)
class LidarParams:
    """The lidar in SI units (radians)."""

    max_range: float
    min_range: float
    resolution: float
    range_noise: float
    bearing_noise: float
    rate_hz: float
    mount_x: float
    #: field of view (radians), centred on the forward axis
    fov: float = 2 * math.pi
    #: beam footprint at range d: beam_width + d * divergence (metres, radians)
    beam_width: float = 0.0
    divergence: float = 0.0
    #: detection range of the map's reflectors (None: max_range)
    reflector_range: float | None = None


@dataclass(frozen=True)
class ReflectorParams:
    diameter: float
    height: float
    setback: float
    omit: tuple[tuple[float, float], ...]
    #: (id, x, y) of reflectors the map adds by hand
    extra: tuple[tuple[str, float, float], ...]
    #: the default shape: "cylinder" (diameter) or "flat" (width, facing its road)
    type: str = "cylinder"
    width: float | None = None
    max_incidence: float = math.radians(60.0)
    #: per extra reflector, its own (type, size, facing radians) where the map sets them
    extra_shape: tuple[tuple[str, float, float], ...] = ()


@dataclass(frozen=True)
class Topology:
    """A loaded map: road graph, geometry and sensor settings, all in SI units."""

    name: str
    source: str
    lattice: Lattice
    road_width: float
    roads: tuple[Road, ...]
    nodes: tuple[Node, ...]
    obstacles: tuple[Obstacle, ...]
    references: tuple[Reference, ...]
    interference: tuple[InterferenceZone, ...]
    lidar: LidarParams
    reflectors: ReflectorParams
    #: node index pairs (i < j), one per road edge between neighbouring lattice points
    edges: NDArray[np.int64]
    edge_length: NDArray[np.float64]
    marked: Marked | None = field(default=None, compare=False, repr=False)
    #: longest survey tie an installer is asked to measure (``survey.max_tie_m``), metres
    survey_max_tie: float = 30.0
    #: candidate spots of the map's ``mounts:`` (for ``optimize``) and the ``keep:`` spots
    mount_spots: tuple[MountSpot, ...] = ()
    keep: tuple[tuple[float, float], ...] = ()
    #: ``localization.require_unique``: ``check`` fails on ambiguous road poses
    require_unique: bool = False

    @cached_property
    def node_index(self) -> dict[str, int]:
        """Node id (named or ``n_<x>_<y>``) -> index into :attr:`nodes`."""
        out: dict[str, int] = {}
        for k, n in enumerate(self.nodes):
            out[n.lattice_id] = k
            out[n.id] = k
        return out

    @cached_property
    def node_xy(self) -> NDArray[np.float64]:
        return np.array([(n.x, n.y) for n in self.nodes], dtype=float).reshape(-1, 2)

    @property
    def segments(self) -> Iterator[Segment]:
        for road in self.roads:
            yield from road.segments

    @cached_property
    def road_length(self) -> float:
        return float(sum(r.length for r in self.roads))

    @cached_property
    def corridors(self) -> tuple[shapely.Polygon, ...]:
        return tuple(s.corridor() for s in self.segments)

    @cached_property
    def obstacle_union(self) -> shapely.Geometry:
        return shapely.union_all([o.polygon for o in self.obstacles])

    def node(self, ident: str) -> Node:
        return self.nodes[self.node_index[ident]]

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        geoms = [*self.corridors, *(o.polygon for o in self.obstacles)]
        x0, y0, x1, y1 = shapely.total_bounds(geoms)
        return (x0 - margin, y0 - margin, x1 + margin, y1 + margin)

    def route(self, start: str, goal: str) -> list[str]:
        """Node ids of a shortest path along roads from ``start`` to ``goal`` (both included).

        Raises ``KeyError`` for an unknown node and ``ValueError`` when no road connects them.
        """
        from scipy.sparse import coo_array
        from scipy.sparse.csgraph import dijkstra

        a, b = self.node_index[start], self.node_index[goal]
        if a == b:
            return [self.nodes[a].id]
        n = len(self.nodes)
        e = self.edges
        graph = coo_array(
            (np.concatenate([self.edge_length, self.edge_length]),
             (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
            shape=(n, n),
        ).tocsr()
        dists, preds = dijkstra(graph, directed=True, indices=[a], return_predecessors=True)
        dist, pred = dists[0], preds[0]
        if not np.isfinite(dist[b]):
            raise ValueError(f"no road connects {start} and {goal}")
        path = [b]
        while path[-1] != a:
            path.append(int(pred[path[-1]]))
        return [self.nodes[k].id for k in reversed(path)]


# ----------------------------------------------------------------------------- loading


def _extra_shape(rf: Any, e: Any) -> tuple[str, float, float]:
    """An extra reflector's (type, size, facing): its own keys, else the map's defaults."""
    kind = e.type or rf.type
    if kind == "flat":
        return kind, float(e.width_m if e.width_m is not None else rf.width_m), math.radians(float(e.facing_deg))
    return kind, float(e.diameter_m if e.diameter_m is not None else rf.diameter_m), 0.0


def lidar_params(spec: LidarSpec | None = None) -> LidarParams:
    """The map file's lidar section in SI units; without one, the schema's defaults."""
    li = spec if spec is not None else LidarSpec()
    return LidarParams(li.max_range_m, li.min_range_m, math.radians(li.resolution_deg),
                       li.range_noise_m, math.radians(li.bearing_noise_deg), li.rate_hz, li.mount_x_m,
                       math.radians(li.fov_deg), li.beam_width_m, li.divergence_mrad / 1000.0, li.reflector_range_m)


def load_lidar(path: str | os.PathLike[str]) -> LidarParams:
    """The lidar section of the map at ``path`` in SI units, without building the map.

    For a layout file's map, of which ``locate`` and ``scan`` need the lidar only: the file must
    be a map (name, grid, roads) with a valid lidar section; the rest of it is not validated.
    Raises :class:`InputError` (located) when the file cannot be read or that part is invalid.
    """
    marked = load_marked(path, what="map file", example_key="name")
    return lidar_params(validate(MapLidarPart, marked).lidar)


def load_map(path: str | os.PathLike[str]) -> Topology:
    """Read, validate and build the map at ``path``; raises :class:`InputError` on any problem."""
    marked = load_marked(path, what="map file", example_key="name")
    _refuse_other_kinds(marked)
    try:
        spec = validate(MapFile, marked)
    except InputError as schema_error:
        # Report what the checks below find in the parts that are valid, too: all problems at once.
        partial = _partial_spec(marked)
        if partial is None:
            raise
        try:
            build_topology(partial, marked, partial=True)
        except InputError as more:
            raise InputError([*schema_error.issues, *more.issues]) from None
        except Exception:  # the valid parts may not be enough to go on; the schema errors stand
            raise schema_error from None
        raise
    return build_topology(spec, marked)


def _refuse_other_kinds(marked: Marked) -> None:
    """A mission or a layout file given where a map is expected: say which file it is, once,
    instead of a dozen unknown keys."""
    data = marked.data
    if "grid" in data or "roads" in data:
        return
    if "map" in data and ("goals" in data or "jobs" in data or "start" in data):
        raise InputError([marked.issue(("map",), "this is a mission file, not a map (it names its map here)",
                                       f"give the map it names ({data.get('map')!s}), or run the mission with "
                                       "`reflectorcli run`")])
    if str(data.get("kind", "")).endswith("/layout"):
        raise InputError([marked.issue(("kind",), "this is a layout file, not a map",
                                       "give the map it was made from, and this file with --layout")])


def _partial_spec(marked: Marked) -> MapFile | None:
    """The valid parts of an invalid map (invalid list items become None), or None."""
    from pydantic import BaseModel, ValidationError

    from reflectorcli.model.schema import (
        ExtraReflectorSpec,
        GridSpec,
        InterferenceSpec,
        MountSpec,
        NodeSpec,
        ObstacleSpec,
        ReferenceSpec,
        ReflectorSpec,
    )

    data = marked.data

    def one(model: type[BaseModel], value: Any) -> Any:
        try:
            return model.model_validate(value)
        except ValidationError:
            return None

    def many(model: type[BaseModel], value: Any) -> list[Any]:
        return [one(model, v) for v in value] if isinstance(value, list) else []

    raw_grid = data.get("grid")
    grid = one(GridSpec, raw_grid)
    if grid is None and isinstance(raw_grid, dict):  # e.g. only an unknown key beside valid ones
        grid = one(GridSpec, {k: v for k, v in raw_grid.items() if k in GridSpec.model_fields})
    if grid is None:
        return None
    width = data.get("road_width_m", 1.0)
    if isinstance(width, bool) or not isinstance(width, (int, float)) or not width > 0 or not math.isfinite(width):
        width = 1.0
    refl = data.get("reflectors")
    rspec = ReflectorSpec()
    if isinstance(refl, dict):
        rspec = ReflectorSpec.model_construct(
            omit=[], extra=many(ExtraReflectorSpec, refl.get("extra")))
    return MapFile.model_construct(
        name=str(data.get("name", "")), grid=grid, road_width_m=float(width),
        nodes=many(NodeSpec, data.get("nodes")), roads=many(RoadSpec, data.get("roads")),
        obstacles=many(ObstacleSpec, data.get("obstacles")),
        references=many(ReferenceSpec, data.get("references")), reflectors=rspec,
        interference=many(InterferenceSpec, data.get("interference")),
        mounts=many(MountSpec, data.get("mounts")), keep=[],
    )


def _shifted(points: Sequence[Sequence[float]], dx: float, dy: float) -> list[tuple[float, float]]:
    return [(float(p[0]) + dx, float(p[1]) + dy) for p in points]


def _copies(ident: str, repeat: Any) -> Iterator[tuple[str, float, float, int]]:
    """(id, dx, dy, k) of each copy; the first keeps the id, later ones get ``.k``."""
    count = repeat.count if repeat is not None else 1
    sx, sy = (repeat.step if repeat is not None else (0.0, 0.0))
    for k in range(count):
        yield (ident if k == 0 else f"{ident}.{k}"), k * sx, k * sy, k


def _fmt_pt(p: Sequence[float]) -> str:
    return f"[{fmt_num(p[0])}, {fmt_num(p[1])}]"


def build_topology(spec: MapFile, marked: Marked, *, partial: bool = False) -> Topology:
    """Turn a validated map file into a :class:`Topology`; semantic errors as one InputError.

    With ``partial`` the spec holds only the valid parts of an invalid file (invalid list items
    are None): the checks run on what is there, and checks that need the whole file are skipped.
    """
    issues: list[Issue] = []
    lattice = Lattice(spec.grid.spacing_m, (spec.grid.origin[0], spec.grid.origin[1]))
    s = lattice.spacing

    # --- roads: lattice points, axis-parallel segments, size bound
    roads: list[Road] = []
    road_src: dict[str, tuple[str | int, ...]] = {}
    node_roads: dict[tuple[int, int], list[str]] = {}
    node_order: list[tuple[int, int]] = []
    edges: set[tuple[tuple[int, int], tuple[int, int]]] = set()
    edge_list: list[tuple[tuple[int, int], tuple[int, int]]] = []
    budget.refuse_roads(spec.roads, s, marked)
    budget.refuse_obstacles(spec.obstacles, marked, ("obstacles",))
    budget.refuse(marked, ("reflectors", "extra"), "extra reflectors", len(spec.reflectors.extra))
    for ri, rs in enumerate(spec.roads):
        if rs is None:
            continue
        loc_r: tuple[str | int, ...] = ("roads", ri)
        for ident, _dx, _dy, _k in _copies(rs.id, rs.repeat):
            if ident in road_src:
                issues.append(marked.issue(
                    (*loc_r, "id"), f"duplicate road id '{ident}'",
                    f"already used by {_where(marked, road_src[ident])}",
                ))
                break
            road_src[ident] = (*loc_r, "id")
        width = rs.width_m if rs.width_m is not None else spec.road_width_m
        if rs.repeat is not None and lattice.index(
            lattice.origin[0] + rs.repeat.step[0], lattice.origin[1] + rs.repeat.step[1]
        ) is None:
            issues.append(marked.issue(
                (*loc_r, "repeat", "step"),
                f"step {_fmt_pt(rs.repeat.step)} is not a whole number of grid steps ({fmt_num(s)} m)",
                "copies of a road must land on the lattice too",
            ))
            continue
        bad = _check_road_points(rs, loc_r, lattice, marked, issues)
        if bad:
            continue
        for ident, dx, dy, _k in _copies(rs.id, rs.repeat):
            pts = _shifted(rs.points, dx, dy)
            segments: list[Segment] = []
            for si, (p, q) in enumerate(zip(pts, pts[1:])):
                ia = lattice.index(*p)
                ib = lattice.index(*q)
                assert ia is not None and ib is not None
                axis = 0 if ia[1] == ib[1] else 1
                sense = 1 if ib[axis] > ia[axis] else -1
                n = abs(ib[axis] - ia[axis])
                ijs: list[tuple[int, int]] = []
                for t in range(n + 1):
                    ij = (ia[0] + sense * t, ia[1]) if axis == 0 else (ia[0], ia[1] + sense * t)
                    ijs.append(ij)
                    rl = node_roads.get(ij)
                    if rl is None:
                        node_roads[ij] = [ident]
                        node_order.append(ij)
                    elif rl[-1] != ident:
                        rl.append(ident)
                for u, v in zip(ijs, ijs[1:]):
                    key = (min(u, v), max(u, v))
                    if key not in edges:
                        edges.add(key)
                        edge_list.append(key)
                segments.append(Segment(
                    road=ident, index=si, a=lattice.point(*ia), b=lattice.point(*ib), width=width,
                    axis=axis, sense=sense, nodes=tuple(node_id(*lattice.point(*ij)) for ij in ijs),
                ))
            roads.append(Road(ident, tuple(lattice.point(*lattice.index(*p)) for p in pts),  # type: ignore[misc]
                              width, tuple(segments)))
            # distinct nodes (crossings once), counted as they are made: the first road past the cap
            # stops the build, with no follow-up errors about nodes it did not get to
            budget.refuse(marked, loc_r, "lattice nodes", len(node_roads))

    # --- named nodes
    names: dict[tuple[int, int], tuple[str, tuple[str, ...]]] = {}
    seen_node_ids: dict[str, tuple[str | int, ...]] = {}
    roads_complete = not partial or all(r is not None for r in spec.roads)
    for ni, ns in enumerate(spec.nodes):
        if ns is None:
            continue
        loc_n: tuple[str | int, ...] = ("nodes", ni)
        if ns.id in seen_node_ids:
            issues.append(marked.issue((*loc_n, "id"), f"duplicate node id '{ns.id}'",
                                       f"already used by {_where(marked, seen_node_ids[ns.id])}"))
            continue
        seen_node_ids[ns.id] = (*loc_n, "id")
        at_ij = lattice.index(*ns.at)
        if at_ij is None:
            issues.append(marked.issue((*loc_n, "at"),
                                       f"node '{ns.id}' at {_fmt_pt(ns.at)} is not on the lattice",
                                       f"nearest lattice point is {_fmt_pt(lattice.nearest(*ns.at))}"))
            continue
        if at_ij not in node_roads:
            if not roads_complete:
                continue  # the road it is on may be one of the invalid ones
            near = _nearest_road_node(node_order, lattice, ns.at)
            issues.append(marked.issue((*loc_n, "at"),
                                       f"node '{ns.id}' at {_fmt_pt(ns.at)} is not on any road",
                                       f"nearest road node is {_fmt_pt(near)}" if near else None))
            continue
        if at_ij in names:
            issues.append(marked.issue((*loc_n, "at"),
                                       f"node '{ns.id}' is at the same point as node '{names[at_ij][0]}'",
                                       "a lattice point has one name"))
            continue
        auto = node_id(*lattice.point(*at_ij))
        if ns.id.startswith("n_") and ns.id != auto:
            issues.append(marked.issue((*loc_n, "id"),
                                       f"'{ns.id}' looks like the id of another lattice point",
                                       "names starting with 'n_' are reserved for unnamed nodes"))
            continue
        names[at_ij] = (ns.id, tuple(ns.tags))

    # --- obstacles
    obstacles: list[Obstacle] = []
    obst_src: dict[str, tuple[str | int, ...]] = {}
    for oi, os_ in enumerate(spec.obstacles):
        if os_ is None:
            continue
        loc_o: tuple[str | int, ...] = ("obstacles", oi)
        if os_.rect is not None:
            x0, y0, x1, y1 = os_.rect
            if not (x0 < x1 and y0 < y1):
                issues.append(marked.issue((*loc_o, "rect"),
                                           f"rect [{', '.join(fmt_num(v) for v in os_.rect)}] is empty or inverted",
                                           "write [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax"))
                continue
            base = shapely.box(x0, y0, x1, y1)
        else:
            assert os_.polygon is not None
            base = shapely.Polygon([(p[0], p[1]) for p in os_.polygon])
            corners = np.asarray(os_.polygon, dtype=float)
            if np.linalg.matrix_rank(corners - corners[0], tol=1e-9) < 2:
                issues.append(marked.issue((*loc_o, "polygon"), "polygon has no area (its corners lie on one line)",
                                           "a polygon needs at least three corners not on one line"))
                continue
            if not base.is_valid:
                reason = shapely.is_valid_reason(base)
                issues.append(marked.issue((*loc_o, "polygon"), f"polygon is not valid: {reason}",
                                           "list the corners in order around the outline, without crossing edges"))
                continue
        for ident, dx, dy, _k in _copies(os_.id, os_.repeat):
            if ident in obst_src:
                issues.append(marked.issue((*loc_o, "id"), f"duplicate obstacle id '{ident}'",
                                           f"already used by {_where(marked, obst_src[ident])}"))
                continue
            obst_src[ident] = (*loc_o, "id")
            obstacles.append(Obstacle(ident, os_.kind, affinity.translate(base, dx, dy)
                                      if (dx or dy) else base))

    # --- references, interference, extra reflector ids
    references: list[Reference] = []
    ref_src: dict[str, tuple[str | int, ...]] = {}
    for ri, r in enumerate(spec.references):
        if r is None:
            continue
        for ident, dx, dy, _k in _copies(r.id, r.repeat):
            if ident in ref_src:
                issues.append(marked.issue(("references", ri, "id"), f"duplicate reference id '{ident}'",
                                           f"already used by {_where(marked, ref_src[ident])}"))
                continue
            ref_src[ident] = ("references", ri, "id")
            references.append(Reference(ident, r.at[0] + dx, r.at[1] + dy))
    zones: list[InterferenceZone] = []
    _unique_ids(spec.interference, "interference", "interference zone", marked, issues)
    for zi, z in enumerate(spec.interference):
        if z is None:
            continue
        x0, y0, x1, y1 = z.rect
        if not (x0 < x1 and y0 < y1):
            issues.append(marked.issue(("interference", zi, "rect"), "rect is empty or inverted",
                                       "write [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax"))
            continue
        zones.append(InterferenceZone(z.id, (x0, y0, x1, y1), z.false_per_scan))
    _unique_ids(spec.reflectors.extra, ("reflectors", "extra"), "extra reflector", marked, issues)
    _unique_ids(spec.mounts, "mounts", "mount", marked, issues)
    mount_spots = expand_mounts(spec.mounts, obstacles, [r.line for r in roads], spec.reflectors, marked, issues)

    if issues:
        raise InputError(issues)
    if partial:
        raise InputError([])

    index_of = {ij: k for k, ij in enumerate(node_order)}
    nodes = []
    for ij in node_order:
        x, y = lattice.point(*ij)
        auto = node_id(x, y)
        named = names.get(ij)
        nodes.append(Node(named[0] if named else auto, x, y, named[1] if named else (),
                          tuple(node_roads[ij]), auto))
    edge_arr = np.array([(index_of[u], index_of[v]) for u, v in edge_list], dtype=np.int64).reshape(-1, 2)
    edge_len = np.array([abs(u[0] - v[0]) + abs(u[1] - v[1]) for u, v in edge_list], dtype=float) * s

    li = spec.lidar
    rf = spec.reflectors
    return Topology(
        name=spec.name,
        source=marked.file,
        lattice=lattice,
        road_width=spec.road_width_m,
        roads=tuple(roads),
        nodes=tuple(nodes),
        obstacles=tuple(obstacles),
        references=tuple(references),
        interference=tuple(zones),
        lidar=lidar_params(li),
        reflectors=ReflectorParams(rf.diameter_m, rf.height_m, rf.setback_m,
                                   tuple((p[0], p[1]) for p in rf.omit),
                                   tuple((e.id, e.at[0], e.at[1]) for e in rf.extra),
                                   rf.type, rf.width_m, math.radians(rf.max_incidence_deg),
                                   tuple(_extra_shape(rf, e) for e in rf.extra)),
        edges=edge_arr,
        edge_length=edge_len,
        marked=marked,
        survey_max_tie=float(spec.survey.max_tie_m),
        mount_spots=mount_spots,
        keep=tuple((float(p[0]), float(p[1])) for p in spec.keep),
        require_unique=bool(spec.localization.require_unique),
    )


def _check_road_points(rs: RoadSpec, loc: tuple[str | int, ...], lattice: Lattice, marked: Marked,
                       issues: list[Issue]) -> bool:
    """Append issues for off-lattice points and diagonal or empty segments; True if any."""
    bad = False
    idx: list[tuple[int, int] | None] = []
    for pi, p in enumerate(rs.points):
        ij = lattice.index(*p)
        idx.append(ij)
        if ij is None:
            bad = True
            issues.append(marked.issue((*loc, "points", pi),
                                       f"point {_fmt_pt(p)} is not on the lattice "
                                       f"(origin {_fmt_pt(lattice.origin)}, spacing {fmt_num(lattice.spacing)} m)",
                                       f"nearest lattice point is {_fmt_pt(lattice.nearest(*p))}"))
    for pi in range(1, len(rs.points)):
        a, b = idx[pi - 1], idx[pi]
        if a is None or b is None:
            continue
        if a == b:
            bad = True
            issues.append(marked.issue((*loc, "points", pi), "point repeats the previous one",
                                       "remove the duplicate point"))
        elif a[0] != b[0] and a[1] != b[1]:
            bad = True
            p, q = rs.points[pi - 1], rs.points[pi]
            issues.append(marked.issue((*loc, "points", pi),
                                       f"segment {_fmt_pt(p)} -> {_fmt_pt(q)} is diagonal; roads run along x or y",
                                       f"insert a corner point, e.g. {_fmt_pt((q[0], p[1]))}"))
    return bad


def _unique_ids(items: Sequence[Any], where: str | tuple[str, ...], what: str, marked: Marked,
                issues: list[Issue]) -> None:
    base: tuple[str | int, ...] = (where,) if isinstance(where, str) else where
    seen: dict[str, int] = {}
    for k, item in enumerate(items):
        if item is None:
            continue
        if item.id in seen:
            first = (*base, seen[item.id], "id")
            issues.append(marked.issue((*base, k, "id"), f"duplicate {what} id '{item.id}'",
                                       f"already used by {_where(marked, first)}"))
        else:
            seen[item.id] = k


def _where(marked: Marked, loc: tuple[str | int, ...]) -> str:
    from reflectorcli.errors import format_path

    return f"{format_path(loc[:-1] if loc and loc[-1] == 'id' else loc)} (line {marked.line(loc)})"


def _nearest_road_node(order: list[tuple[int, int]], lattice: Lattice, at: Sequence[float]) -> tuple[float, float] | None:
    if not order:
        return None
    ij = np.array(order, dtype=float)
    xy = np.asarray(lattice.origin) + ij * lattice.spacing
    k = int(np.argmin(np.hypot(xy[:, 0] - at[0], xy[:, 1] - at[1])))
    return lattice.point(*order[k])
