"""The road graph a fleet manager plans on: nodes where a vehicle stops or turns, straight pieces.

A map's lattice has a node every grid step along each road; a fleet manager wants the points a
vehicle must stop or turn at. :func:`site_graph` keeps every road end, corner, crossing or
junction (a lattice point whose road edges are not exactly one straight line through it) and
every named node, and cuts each road into straight pieces between them. Each node carries the
3-sigma position tolerance ``check`` predicts there (:func:`node_tolerances`), each piece its
road, so the exports can write tolerances where the format has them and the import can give the
roads their ids back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from reflectorcli.model.layout import Layout
from reflectorcli.model.topology import Topology, node_id

__all__ = ["GraphNode", "Piece", "SiteGraph", "site_graph", "node_tolerances", "TOLERANCE_SIGMAS",
           "DEFAULT_VEHICLE_TYPE"]

#: Node tolerances are this many standard deviations of the predicted position error.
TOLERANCE_SIGMAS = 3.0
#: The vehicle type id written when ``--vehicle-type`` is not given.
DEFAULT_VEHICLE_TYPE = "reflector-agv"


@dataclass(frozen=True)
class GraphNode:
    id: str
    x: float
    y: float
    tags: tuple[str, ...]
    #: the map names this node (an id of its own or tags)
    named: bool
    #: 3-sigma position tolerance (metres) from ``check``; None where no fix is possible
    tolerance: float | None


@dataclass(frozen=True)
class Piece:
    """A straight stretch of one road between two graph nodes, in the road's direction."""

    road: str
    #: position along its road (0, 1, ...)
    index: int
    a: str
    b: str
    length: float
    width: float


@dataclass(frozen=True)
class SiteGraph:
    """What every export writes: map id and version, nodes, pieces, speeds."""

    map_id: str
    map_version: str
    nodes: tuple[GraphNode, ...]
    pieces: tuple[Piece, ...]
    road_width: float
    spacing: float
    origin: tuple[float, float]
    vehicle_type: str = DEFAULT_VEHICLE_TYPE
    #: the vehicle's cruise speed (m/s) when a mission gives it
    speed: float | None = None
    #: ISO 8601 UTC time of the export (a fixed input, so the same inputs give the same bytes)
    timestamp: str = "1970-01-01T00:00:00Z"

    def node(self, ident: str) -> GraphNode:
        return self._index[ident]

    @cached_property
    def _index(self) -> dict[str, GraphNode]:
        return {n.id: n for n in self.nodes}

    @property
    def stations(self) -> tuple[GraphNode, ...]:
        """Nodes tagged ``station`` or ``charger``, in map order."""
        return tuple(n for n in self.nodes if "station" in n.tags or "charger" in n.tags)


def _road_sequence(topo: Topology, road_index: int) -> list[str]:
    """Lattice ids along one road from its first point to its last, each once per visit."""
    seq: list[str] = []
    for seg in topo.roads[road_index].segments:
        ids = list(seg.nodes)
        if seq and ids and seq[-1] == ids[0]:
            ids = ids[1:]
        seq.extend(ids)
    return seq


def _key_nodes(topo: Topology) -> set[int]:
    """Indices of the nodes a vehicle must stop or turn at, or that the map names."""
    n = len(topo.nodes)
    xy = topo.node_xy
    e = topo.edges
    deg = np.bincount(e[:, 0], minlength=n) + np.bincount(e[:, 1], minlength=n) if len(e) else np.zeros(n, int)
    # sum of unit vectors to the neighbours: zero for a straight pass-through of degree 2
    d = np.zeros((n, 2))
    if len(e):
        v = xy[e[:, 1]] - xy[e[:, 0]]
        v = v / np.linalg.norm(v, axis=1, keepdims=True)
        np.add.at(d, e[:, 0], v)
        np.add.at(d, e[:, 1], -v)
    straight = (deg == 2) & (np.abs(d).max(axis=1) < 1e-9)
    keep = set(np.flatnonzero(~straight).tolist())
    index = topo.node_index
    for road in topo.roads:  # every road end and corner, also where two roads meet end to end
        for p in road.points:
            keep.add(index[node_id(*p)])
    for k, node in enumerate(topo.nodes):
        if node.id != node.lattice_id or node.tags:
            keep.add(k)
    return keep


def node_tolerances(topo: Topology, layout: Layout, *, sigmas: float = TOLERANCE_SIGMAS) -> dict[str, float | None]:
    """``sigmas`` x the worst position std ``check`` predicts at each node (metres), keyed by
    node id (named or lattice id); None where no fix is possible.

    The std is sampled by ``check``'s geometry grading (every road through the node, both
    directions): the samples within half a sample step of the node count.
    """
    from scipy.spatial import cKDTree

    from reflectorcli.coverage.intervals import check_coverage

    res = check_coverage(topo, layout)
    prof = res.profile
    out: dict[str, float | None] = {}
    if not len(prof):
        return {n.id: None for n in topo.nodes}
    tree = cKDTree(prof.xy)
    hits = tree.query_ball_point(topo.node_xy, r=res.step / 2 + 1e-9, p=np.inf)
    std = prof.std
    for node, rows in zip(topo.nodes, hits):
        vals = std[rows] if rows else np.zeros(0)
        if len(vals) == 0 or not np.all(np.isfinite(vals)):
            out[node.id] = None
        else:
            out[node.id] = float(sigmas * vals.max())
    return out


def site_graph(topo: Topology, layout: Layout, *, tolerances: Mapping[str, float | None] | None = None,
               vehicle_type: str = DEFAULT_VEHICLE_TYPE, speed: float | None = None,
               timestamp: str = "1970-01-01T00:00:00Z") -> SiteGraph:
    """The stop-and-turn graph of ``topo`` (see the module notes), with ``layout``'s version."""
    keep = _key_nodes(topo)
    index = topo.node_index
    tol = tolerances or {}
    nodes = tuple(
        GraphNode(n.id, n.x, n.y, tuple(n.tags), n.id != n.lattice_id or bool(n.tags), tol.get(n.id))
        for k, n in enumerate(topo.nodes) if k in keep)
    pieces: list[Piece] = []
    for ri, road in enumerate(topo.roads):
        seq = _road_sequence(topo, ri)
        start = 0
        k = 0
        for j in range(1, len(seq)):
            if index[seq[j]] in keep:
                a, b = topo.nodes[index[seq[start]]], topo.nodes[index[seq[j]]]
                pieces.append(Piece(road.id, k, a.id, b.id, math.hypot(b.x - a.x, b.y - a.y), road.width))
                k += 1
                start = j
    return SiteGraph(topo.name, layout.map_version, nodes, tuple(pieces), topo.road_width, topo.lattice.spacing,
                     topo.lattice.origin, vehicle_type, speed, timestamp)
