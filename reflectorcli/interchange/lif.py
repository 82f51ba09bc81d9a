"""VDMA Layout Interchange Format (LIF) 1.0.0: the road graph as a fleet manager imports it.

Written (:func:`lif_document`): one layout whose ``layoutId`` is the map id and
``layoutVersion`` the layout's content version (:attr:`Layout.map_version`); a node per graph
node (``mapId`` = the map id, the name VDA 5050 gives the robot's own map); two directed edges
per road piece, ``<road>:<k>+`` along the road and ``<road>:<k>-`` against it, ``TANGENTIAL``
(the vehicle faces its travel direction), ``maxSpeed`` from the mission's vehicle when one is
given; a station per node tagged ``station`` or ``charger``, and at a charger the VDA 5050
``startCharging``/``stopCharging`` actions. LIF 1.0 has no node tolerance field (LIF 2.0's
``allowedDeviationXY`` is a draft): the openTCS and nav2 exports carry the tolerances.

Read (:func:`read_lif`): nodes, edges, stations, and chargers (a station whose node offers
``startCharging``) into a :class:`ForeignGraph` for :mod:`.graph_import`.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from reflectorcli.errors import InputError, Issue
from reflectorcli.units import json_float

from .. import __version__
from .graph import SiteGraph
from .graph_import import ForeignEdge, ForeignGraph, ForeignNode

__all__ = ["LIF_VERSION", "lif_document", "lif_text", "read_lif", "edge_id", "CHARGING_ACTIONS"]

LIF_VERSION = "1.0.0"
#: VDA 5050's predefined charging actions, offered at a charger node.
CHARGING_ACTIONS = ("startCharging", "stopCharging")
_EDGE_ID = re.compile(r"^(?P<road>.+):(?P<k>\d+)(?P<dir>[+-])$")


def edge_id(road: str, k: int, forward: bool) -> str:
    """``main:0+``: the ``k``-th piece of ``road``, along (``+``) or against (``-``) it.

    >>> edge_id("aisle.1", 3, False)
    'aisle.1:3-'
    """
    return f"{road}:{k}{'+' if forward else '-'}"


def lif_document(g: SiteGraph) -> dict[str, Any]:
    """The LIF 1.0.0 object (see the module notes)."""
    vt = g.vehicle_type
    nodes = []
    for n in g.nodes:
        props: dict[str, Any] = {"vehicleTypeId": vt}
        if "charger" in n.tags:
            props["actions"] = [{"actionType": a, "actionDescription": f"{a} at charger {n.id}",
                                 "blockingType": "HARD", "requirementType": "OPTIONAL"} for a in CHARGING_ACTIONS]
        node: dict[str, Any] = {"nodeId": n.id, "nodeName": n.id}
        if n.tags:
            node["nodeDescription"] = ", ".join(n.tags)
        node["mapId"] = g.map_id
        node["nodePosition"] = {"x": json_float(n.x), "y": json_float(n.y)}
        node["vehicleTypeNodeProperties"] = [props]
        nodes.append(node)
    edges = []
    for p in g.pieces:
        for forward in (True, False):
            ep: dict[str, Any] = {"vehicleTypeId": vt, "vehicleOrientation": 0.0, "orientationType": "TANGENTIAL",
                                  "rotationAllowed": False}
            if g.speed is not None:
                ep["maxSpeed"] = json_float(g.speed)
            edges.append({"edgeId": edge_id(p.road, p.index, forward),
                          "startNodeId": p.a if forward else p.b, "endNodeId": p.b if forward else p.a,
                          "vehicleTypeEdgeProperties": [ep]})
    stations = []
    for n in g.stations:
        kind = "charger" if "charger" in n.tags else "station"
        stations.append({"stationId": n.id, "interactionNodeIds": [n.id], "stationName": n.id,
                         "stationDescription": kind,
                         "stationPosition": {"x": json_float(n.x), "y": json_float(n.y)}})
    return {
        "metaInformation": {"projectIdentification": g.map_id, "creator": f"reflectorcli {__version__}",
                            "exportTimestamp": g.timestamp, "lifVersion": LIF_VERSION},
        "layouts": [{
            "layoutId": g.map_id, "layoutName": g.map_id, "layoutVersion": g.map_version, "layoutLevelId": "0",
            "layoutDescription": (f"reflectorcli map {g.map_id}, layout version {g.map_version}; the reflector map "
                                  "is the layout file and imk sheet of the same id and version"),
            "nodes": nodes, "edges": edges, "stations": stations,
        }],
    }


def lif_text(g: SiteGraph) -> str:
    return json.dumps(lif_document(g), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


class _Lines:
    """Line of the first ``"nodeId": "X"`` / ``"edgeId": "X"`` of each id, found in one pass."""

    _KEY = re.compile(r'"(nodeId|edgeId)"\s*:\s*("(?:[^"\\]|\\.)*")')

    def __init__(self, text: str) -> None:
        self.first: dict[tuple[str, str], int] = {}
        line, pos = 1, 0
        for m in self._KEY.finditer(text):
            line += text.count("\n", pos, m.start())
            pos = m.start()
            try:
                value = json.loads(m.group(2))
            except json.JSONDecodeError:
                continue
            self.first.setdefault((m.group(1), value), line)

    def of(self, key: str, value: Any) -> int:
        return self.first.get((key, value), 1) if isinstance(value, str) else 1


def _list(v: Any) -> list[Any]:
    return v if isinstance(v, list) else []


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def read_lif(text: str, *, file: str) -> ForeignGraph:
    """A LIF 1.0 JSON text as a :class:`ForeignGraph`; located :class:`InputError` when it is not one."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError.single(file, f"not valid JSON: {exc.msg}", line=exc.lineno, path="<file>") from None
    issues: list[Issue] = []
    lines = _Lines(text)

    def bad(path: str, msg: str, line: int = 1, hint: str | None = None) -> None:
        issues.append(Issue(file, line, path, msg, hint))

    if not isinstance(doc, dict) or not isinstance(doc.get("layouts"), list) or not doc["layouts"]:
        raise InputError.single(file, "not a LIF file: no `layouts` list", line=1, path="layouts",
                                hint="give a LIF 1.0 JSON file (metaInformation, layouts) or an openTCS model XML")
    meta = doc.get("metaInformation")
    version = meta.get("lifVersion") if isinstance(meta, dict) else None
    layout = doc["layouts"][0]
    if not isinstance(layout, dict):
        raise InputError.single(file, "layout is not an object", line=1, path="layouts[0]")
    name = str(layout.get("layoutId") or layout.get("layoutName") or "imported")
    nodes: list[ForeignNode] = []
    chargers: set[str] = set()
    for key in ("nodes", "edges", "stations"):
        if key in layout and not isinstance(layout[key], list):
            bad(f"layouts[0].{key}", f"`{key}` must be a list")
    for i, n in enumerate(_list(layout.get("nodes"))):
        where = f"layouts[0].nodes[{i}]"
        pos = n.get("nodePosition") if isinstance(n, dict) else None
        if not isinstance(n, dict) or not isinstance(n.get("nodeId"), str) or not isinstance(pos, dict) \
                or not all(_num(pos.get(k)) for k in "xy"):
            bad(where, "a node needs a string nodeId and nodePosition {x, y} (finite numbers)",
                lines.of("nodeId", n.get("nodeId")) if isinstance(n, dict) else 1)
            continue
        nid = n["nodeId"]
        for props in _list(n.get("vehicleTypeNodeProperties")):
            for a in _list(props.get("actions")) if isinstance(props, dict) else []:
                if isinstance(a, dict) and a.get("actionType") == "startCharging":
                    chargers.add(nid)
        nodes.append(ForeignNode(nid, float(pos["x"]), float(pos["y"]), (), lines.of("nodeId", nid)))
    edges: list[ForeignEdge] = []
    for i, e in enumerate(_list(layout.get("edges"))):
        where = f"layouts[0].edges[{i}]"
        if not isinstance(e, dict) or not all(isinstance(e.get(k), str) for k in ("edgeId", "startNodeId", "endNodeId")):
            bad(where, "an edge needs string edgeId, startNodeId and endNodeId",
                lines.of("edgeId", e.get("edgeId")) if isinstance(e, dict) else 1)
            continue
        m = _EDGE_ID.match(e["edgeId"])
        edges.append(ForeignEdge(e["edgeId"], e["startNodeId"], e["endNodeId"], lines.of("edgeId", e["edgeId"]),
                                 m.group("road") if m else None, int(m.group("k")) if m else None,
                                 (m.group("dir") == "+") if m else None, None,
                                 bool(e.get("trajectory")) or any(isinstance(p, dict) and bool(p.get("trajectory"))
                                                                  for p in _list(e.get("vehicleTypeEdgeProperties")))))
    station_nodes: set[str] = set()
    for s in _list(layout.get("stations")):
        if isinstance(s, dict):
            for nid in _list(s.get("interactionNodeIds")):
                if isinstance(nid, str):
                    station_nodes.add(nid)
                    if str(s.get("stationDescription", "")).lower() == "charger":
                        chargers.add(nid)
    if issues:
        raise InputError(issues)
    tagged = [ForeignNode(n.id, n.x, n.y, ("charger",) if n.id in chargers else
                          ("station",) if n.id in station_nodes else (), n.line) for n in nodes]
    return ForeignGraph("lif", name, tagged, edges, version=str(version) if version is not None else None)
