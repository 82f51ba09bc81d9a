"""A fleet manager's road graph (LIF or openTCS) back into a map file.

Nodes become lattice points (``--grid-m`` spacing, the origin taken from the first node), a
pair of opposite edges (or a single one) a road piece, pieces of one road chained back into its
polyline (the road is named by the export's edge ids ``<road>:<k>±`` or the openTCS
``reflectorcli:road`` property; other graphs get ``road-1``, ``road-2``...), stations and
chargers tagged. What the map cannot hold is left out with a message naming it and its line:
a node off the lattice, an edge that is curved or not straight and axis-parallel on the lattice
("Roads off the grid" lifts that), an edge to an unknown node.
"""

from __future__ import annotations

import math
import os
import re
from collections import defaultdict
from dataclasses import dataclass, field

from reflectorcli.io.yamlio import dump_flow_yaml
from reflectorcli.errors import InputError, Issue
from reflectorcli.model.topology import MAX_NODES, Lattice, fmt_num, node_id

__all__ = ["ForeignNode", "ForeignEdge", "ForeignGraph", "GraphImport", "LeftOut", "GraphTooLarge", "import_graph",
           "detect_format", "write_imported"]


class GraphTooLarge(ValueError):
    """The graph's roads need more lattice points than a map may have (a wrong --grid-m, or huge coordinates)."""

_ID_OK = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")


@dataclass(frozen=True)
class ForeignNode:
    id: str
    x: float
    y: float
    tags: tuple[str, ...]
    line: int


@dataclass(frozen=True)
class ForeignEdge:
    id: str
    start: str
    end: str
    line: int
    #: the road it belongs to and its place along it, when the file says (our own exports do)
    road: str | None = None
    index: int | None = None
    forward: bool | None = None
    width: float | None = None
    #: the file gives it a curved trajectory
    curved: bool = False


@dataclass(frozen=True)
class ForeignGraph:
    format: str
    name: str
    nodes: list[ForeignNode]
    edges: list[ForeignEdge]
    version: str | None = None
    road_width: float | None = None


@dataclass(frozen=True)
class LeftOut:
    """Something of the graph the map does not hold, and where it is."""

    kind: str  # "node" | "edge"
    id: str
    line: int
    message: str


@dataclass(frozen=True)
class GraphImport:
    name: str
    spacing: float
    origin: tuple[float, float]
    road_width: float
    #: (id, x, y, tags) of the named nodes
    nodes: tuple[tuple[str, float, float, tuple[str, ...]], ...]
    #: (id, points, width or None) of the roads
    roads: tuple[tuple[str, tuple[tuple[float, float], ...], float | None], ...]
    left_out: tuple[LeftOut, ...]
    renamed: tuple[tuple[str, str], ...] = field(default=())

    def to_yaml(self, source: str) -> str:
        """The map file text: one flow mapping per line, same import, same bytes."""
        lines = [f"# imported by `reflectorcli import-graph` from {source}",
                 "# reflectors, lidar and obstacles are the schema's defaults / none: add them before `layout`",
                 f"name: {dump_flow_yaml(self.name)}",
                 f"grid: {{spacing_m: {fmt_num(self.spacing)}, origin: [{fmt_num(self.origin[0])}, "
                 f"{fmt_num(self.origin[1])}]}}",
                 f"road_width_m: {fmt_num(self.road_width)}",
                 "nodes:" + ("" if self.nodes else " []")]
        for nid, x, y, tags in self.nodes:
            lines.append(f"  - {{id: {dump_flow_yaml(nid)}, at: [{fmt_num(x)}, {fmt_num(y)}], "
                         f"tags: {dump_flow_yaml(list(tags))}}}")
        lines.append("roads:")
        for rid, pts, width in self.roads:
            w = f", width_m: {fmt_num(width)}" if width is not None else ""
            lines.append(f"  - {{id: {dump_flow_yaml(rid)}, points: [{', '.join(f'[{fmt_num(x)}, {fmt_num(y)}]' for x, y in pts)}]{w}}}")
        return "\n".join(lines) + "\n"

    def to_json_dict(self, output: str | None = None) -> dict[str, object]:
        return {"map": self.name, "output": output, "grid_m": self.spacing, "origin": list(self.origin),
                "nodes": len(self.nodes), "roads": len(self.roads),
                "renamed": [{"from": a, "to": b} for a, b in self.renamed],
                "left_out": [{"kind": o.kind, "id": o.id, "line": o.line, "message": o.message}
                             for o in self.left_out]}


def detect_format(text: str) -> str | None:
    """``"lif"`` or ``"opentcs"`` from a file's content (not its name), None for anything else."""
    head = text.lstrip("\ufeff \t\r\n")
    if head.startswith("{"):
        return "lif"
    if head.startswith("<"):
        return "opentcs"
    return None


def _clean_id(raw: str, used: set[str], fallback: str) -> str:
    cand = raw if _ID_OK.match(raw) and len(raw) <= 64 else re.sub(r"[^A-Za-z0-9_.\-]", "_", raw)[:64]
    if not cand or not _ID_OK.match(cand):
        cand = fallback
    base, k = cand, 2
    while cand in used:
        cand = f"{base}-{k}"
        k += 1
    used.add(cand)
    return cand


def _simplify(pts: list[tuple[float, float]]) -> tuple[tuple[float, float], ...]:
    """Drop points in the middle of a straight run (the lattice points stay implicit)."""
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        a, b, c = out[-1], pts[k], pts[k + 1]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])
        if abs(cross) > 1e-9 or dot < 0:
            out.append(b)
    out.append(pts[-1])
    return tuple(out)


def _chains(pieces: list[tuple[str, str, int | None]]) -> list[list[str]]:
    """Node sequences covering every piece once: in the file's own order when it chains,
    else walked from the ends (nodes of odd degree) first."""
    if pieces and all(k is not None for _a, _b, k in pieces):
        ordered = sorted(pieces, key=lambda p: p[2])  # type: ignore[arg-type, return-value]
        if all(ordered[i][1] == ordered[i + 1][0] for i in range(len(ordered) - 1)):
            return [[ordered[0][0], *(p[1] for p in ordered)]]
    adj: dict[str, list[int]] = defaultdict(list)
    order: list[str] = []
    for i, (a, b, _k) in enumerate(pieces):
        for n in (a, b):
            if n not in adj:
                order.append(n)
            adj[n].append(i)
    unused = set(range(len(pieces)))

    def walk(start: str) -> list[str]:
        path, cur = [start], start
        while True:
            nxt = next((i for i in adj[cur] if i in unused), None)
            if nxt is None:
                return path
            unused.discard(nxt)
            a, b, _k = pieces[nxt]
            cur = b if a == cur else a
            path.append(cur)

    out: list[list[str]] = []
    for n in order:
        if len(adj[n]) % 2 == 1:
            while any(i in unused for i in adj[n]):
                out.append(walk(n))
    for i in range(len(pieces)):
        if i in unused:
            out.append(walk(pieces[i][0]))
    return out


def _offset(v: float, s: float) -> float:
    """``v`` modulo ``s`` in [0, s) (the lattice origin the first node gives).

    >>> _offset(-1.5, 1.0), _offset(7.0, 2.0), _offset(8.0, 2.0), _offset(-0.25, 0.5)
    (0.5, 1.0, 0.0, 0.25)
    """
    r = round(v - s * math.floor(v / s), 9)
    return 0.0 if abs(r - s) < 1e-9 or r == 0 else r


def import_graph(g: ForeignGraph, *, grid_m: float, road_width_m: float | None = None) -> GraphImport:
    """The map of ``g`` on a lattice of spacing ``grid_m`` (see the module notes)."""
    if not grid_m > 0 or not math.isfinite(grid_m):
        raise ValueError("grid_m must be a positive number")
    left: list[LeftOut] = []
    first = g.nodes[0] if g.nodes else None
    lattice = Lattice(grid_m, (_offset(first.x, grid_m), _offset(first.y, grid_m)) if first else (0.0, 0.0))
    pos: dict[str, tuple[float, float]] = {}
    fnode: dict[str, ForeignNode] = {}
    for n in g.nodes:
        if n.id in fnode:
            left.append(LeftOut("node", n.id, n.line, f"node '{n.id}' is given twice; the first is kept"))
            continue
        fnode[n.id] = n
        ij = lattice.index(n.x, n.y)
        if ij is None:
            nx, ny = lattice.nearest(n.x, n.y)
            left.append(LeftOut("node", n.id, n.line, f"node '{n.id}' at ({fmt_num(n.x)}, {fmt_num(n.y)}) is not on "
                                f"the {fmt_num(grid_m)} m lattice (nearest point ({fmt_num(nx)}, {fmt_num(ny)})); "
                                "left out with its edges"))
            continue
        pos[n.id] = lattice.point(*ij)
    # undirected pieces, grouped by road
    seen: dict[tuple[str, str, str], ForeignEdge] = {}
    groups: dict[str, list[tuple[str, str, int | None]]] = defaultdict(list)
    widths: dict[str, float | None] = {}
    for e in g.edges:
        if e.start not in fnode or e.end not in fnode:
            missing = e.start if e.start not in fnode else e.end
            left.append(LeftOut("edge", e.id, e.line, f"edge '{e.id}' names node '{missing}', which the file does "
                                "not have"))
            continue
        if e.start not in pos or e.end not in pos:
            continue  # its node was left out, with a message
        (x0, y0), (x1, y1) = pos[e.start], pos[e.end]
        if e.curved:
            left.append(LeftOut("edge", e.id, e.line, f"edge '{e.id}' ({e.start} -> {e.end}) has a curved trajectory; "
                                "map roads are straight and axis-parallel"))
            continue
        if e.start == e.end or (abs(x1 - x0) > 1e-9 and abs(y1 - y0) > 1e-9):
            what = "has no length" if e.start == e.end else "is not axis-parallel"
            left.append(LeftOut("edge", e.id, e.line, f"edge '{e.id}' ({e.start} -> {e.end}) {what} on the lattice; "
                                "map roads are straight and axis-parallel"))
            continue
        label = e.road or ""
        a, b = (e.start, e.end) if e.forward is not False else (e.end, e.start)
        key = (label, min(a, b), max(a, b))
        if key in seen:
            continue  # the opposite edge of a pair already taken (or a duplicate)
        seen[key] = e
        groups[label].append((a, b, e.index))
        if e.width is not None:
            widths[label] = e.width
    used: set[str] = set()
    named: list[tuple[str, float, float, tuple[str, ...]]] = []
    renamed: list[tuple[str, str]] = []
    node_used: set[str] = set()
    for n in g.nodes:
        if n.id not in pos or fnode[n.id] is not n:
            continue
        x, y = pos[n.id]
        if n.id == node_id(x, y) and not n.tags:
            continue  # an unnamed lattice point: implicit in the map
        clean = n.id if _ID_OK.match(n.id) and len(n.id) <= 64 and not (n.id.startswith("n_") and n.id != node_id(x, y)) \
            else _clean_id(("N" + n.id) if n.id.startswith("n_") else n.id, set(node_used), f"N{len(named) + 1}")
        if clean != n.id:
            renamed.append((n.id, clean))
        node_used.add(clean)
        named.append((clean, x, y, n.tags))
    width = road_width_m if road_width_m is not None else g.road_width if g.road_width is not None else 1.0
    roads: list[tuple[str, tuple[tuple[float, float], ...], float | None]] = []
    counter = 1
    for label in [lb for lb in groups if lb] + ([""] if "" in groups else []):
        w = widths.get(label)
        own = w if w is not None and abs(w - width) > 1e-9 else None
        for chain in _chains(groups[label]):
            if label:
                rid = _clean_id(label, used, f"road-{counter}")
            else:
                while f"road-{counter}" in used:
                    counter += 1
                rid = _clean_id(f"road-{counter}", used, f"road-{counter}")
                counter += 1
            roads.append((rid, _simplify([pos[n] for n in chain]), own))
    steps = sum(abs(round((b[0] - a[0]) / grid_m)) + abs(round((b[1] - a[1]) / grid_m))
                for _rid, pts, _w in roads for a, b in zip(pts, pts[1:]))
    if steps > MAX_NODES:
        raise GraphTooLarge(f"the graph's roads make {steps:,} lattice steps of {fmt_num(grid_m)} m, more than a map "
                            f"holds ({MAX_NODES:,})")
    on_road: set[tuple[int, int]] = set()
    for _rid, pts, _w in roads:
        for (xa, ya), (xb, yb) in zip(pts, pts[1:]):
            ia, ib = lattice.index(xa, ya), lattice.index(xb, yb)
            assert ia is not None and ib is not None
            for i in range(min(ia[0], ib[0]), max(ia[0], ib[0]) + 1):
                for j in range(min(ia[1], ib[1]), max(ia[1], ib[1]) + 1):
                    on_road.add((i, j))
    kept = []
    for entry in named:
        ij = lattice.index(entry[1], entry[2])
        if ij in on_road:
            kept.append(entry)
        else:
            src = next(n for n in g.nodes if n.id == entry[0] or (entry[0], n.id) in {(b, a) for a, b in renamed})
            left.append(LeftOut("node", src.id, src.line, f"node '{src.id}' is on no road the map keeps "
                                "(its edges were left out); left out"))
    named = kept
    name = g.name or "imported"
    return GraphImport(name, grid_m, (lattice.origin[0], lattice.origin[1]), width, tuple(named), tuple(roads),
                       tuple(sorted(left, key=lambda o: (o.line, o.id))), tuple(renamed))


def write_imported(result: GraphImport, output: str | os.PathLike[str], source: str) -> None:
    """Write the map text atomically after the map loader has read it (a map that is written loads);
    the loader's problems as :class:`InputError` against ``output``, nothing written."""
    import tempfile
    from pathlib import Path

    from reflectorcli.io.files import atomic_write
    from reflectorcli.model.topology import load_map

    text = result.to_yaml(source)
    with tempfile.TemporaryDirectory(prefix="reflectorcli-graph-") as tmp:
        probe = Path(tmp) / Path(output).name
        probe.write_text(text, encoding="utf-8")
        try:
            load_map(probe)
        except InputError as exc:
            raise InputError([Issue(str(output), i.line, i.path, f"the imported map does not load: {i.message} "
                                    "(the file was not written)", i.hint) for i in exc.issues]) from None
    atomic_write(output, text)
