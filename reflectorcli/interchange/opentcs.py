"""openTCS plant model 7.0.0 XML: the road graph as the openTCS kernel and Model Editor load it.

Written (:func:`opentcs_xml`), in the element order ``model-7.0.0.xsd`` prescribes (point, path,
locationType, location, visualLayout, property):

- a ``point`` per graph node, ``HALT_POSITION``, position in mm (``positionZ`` 0), the openTCS
  default ``maxVehicleBoundingBox`` (1000 mm cube, no offset), its ``outgoingPath`` names and
  the properties ``reflectorcli:positionTolerance3Sigma_mm`` (``check``'s predicted std at the
  node, x3) and ``reflectorcli:tags``;
- two ``path`` elements per road piece (``<a> --- <b>``, openTCS's own naming), ``length`` in
  mm, ``maxVelocity`` in mm/s from the mission's vehicle (without ``--mission`` openTCS's default
  for a new path, 1000 mm/s), ``maxReverseVelocity`` 0 (each direction is its own path),
  ``DIRECT`` layout, and the properties ``reflectorcli:road``, ``reflectorcli:piece``,
  ``reflectorcli:width_mm`` (so ``import-graph`` gives the roads back);
- location types ``Charging`` (operation ``CHARGE``, openTCS's default recharge operation) and
  ``Station`` (operation ``NOP``) and a ``location`` per tagged node, linked to its point;
- one visual layout with one layer; model properties ``reflectorcli:mapId``,
  ``reflectorcli:mapVersion``, ``reflectorcli:roadWidth_mm``, ``reflectorcli:gridSpacing_mm``.

Read (:func:`read_opentcs`): points, paths (control points or a non-``DIRECT`` connection mark a
path as curved), and locations whose type allows ``CHARGE`` (chargers) or anything else (stations).
"""

from __future__ import annotations

from typing import Any
from xml.sax.saxutils import quoteattr

from reflectorcli.errors import InputError, Issue

from .graph import SiteGraph
from .graph_import import ForeignEdge, ForeignGraph, ForeignNode

__all__ = ["MODEL_VERSION", "DEFAULT_SPEED_MM_S", "opentcs_xml", "read_opentcs", "path_name"]

MODEL_VERSION = "7.0.0"
#: openTCS's default maximum velocity of a new path (mm/s), used without ``--mission``.
DEFAULT_SPEED_MM_S = 1000
_P = "reflectorcli:"


def _mm(v: float) -> int:
    return int(round(v * 1000.0))


def path_name(a: str, b: str) -> str:
    """openTCS's name of the path from point ``a`` to ``b``.

    >>> path_name("CHG1", "n_3_0")
    'CHG1 --- n_3_0'
    """
    return f"{a} --- {b}"


def _attrs(**kw: Any) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items())


def _prop(name: str, value: Any, indent: str) -> str:
    return f"{indent}<property{_attrs(name=name, value=value)}/>"


def opentcs_xml(g: SiteGraph) -> str:
    """The plant model text (see the module notes)."""
    speed = DEFAULT_SPEED_MM_S if g.speed is None else _mm(g.speed)
    paths: list[tuple[str, str, str, Any, int]] = []  # name, source, destination, piece, forward
    for p in g.pieces:
        paths.append((path_name(p.a, p.b), p.a, p.b, p, 1))
        paths.append((path_name(p.b, p.a), p.b, p.a, p, 0))
    outgoing: dict[str, list[str]] = {n.id: [] for n in g.nodes}
    for name, src, _dst, _p, _f in paths:
        outgoing[src].append(name)
    out = ['<?xml version="1.0" encoding="UTF-8" standalone="yes"?>',
           f"<model{_attrs(version=MODEL_VERSION, name=g.map_id)}>"]
    for n in g.nodes:
        out.append(f"  <point{_attrs(name=n.id, positionX=_mm(n.x), positionY=_mm(n.y), positionZ=0, type='HALT_POSITION')}>")
        out.append('    <maxVehicleBoundingBox length="1000" width="1000" height="1000" referenceOffsetX="0" '
                   'referenceOffsetY="0"/>')
        for name in sorted(outgoing[n.id]):
            out.append(f"    <outgoingPath{_attrs(name=name)}/>")
        if n.tolerance is not None:
            out.append(_prop(_P + "positionTolerance3Sigma_mm", f"{n.tolerance * 1000:.1f}", "    "))
        if n.tags:
            out.append(_prop(_P + "tags", ",".join(n.tags), "    "))
        out.append('    <pointLayout labelOffsetX="-10" labelOffsetY="-20" layerId="0"/>')
        out.append("  </point>")
    for name, src, dst, p, fwd in paths:
        out.append(f"  <path{_attrs(name=name, sourcePoint=src, destinationPoint=dst, length=_mm(p.length), maxVelocity=speed, maxReverseVelocity=0, locked='false')}>")
        out.append(_prop(_P + "road", p.road, "    "))
        out.append(_prop(_P + "piece", f"{p.index}{'+' if fwd else '-'}", "    "))
        out.append(_prop(_P + "width_mm", _mm(p.width), "    "))
        out.append('    <pathLayout connectionType="DIRECT" layerId="0"/>')
        out.append("  </path>")
    stations = g.stations
    if stations:
        out += ['  <locationType name="Charging">', '    <allowedOperation name="CHARGE"/>',
                '    <locationTypeLayout locationRepresentation="RECHARGE_GENERIC"/>', "  </locationType>",
                '  <locationType name="Station">', '    <allowedOperation name="NOP"/>',
                '    <locationTypeLayout locationRepresentation="WORKING_GENERIC"/>', "  </locationType>"]
    for n in stations:
        charger = "charger" in n.tags
        out.append(f"  <location{_attrs(name='Location-' + n.id, positionX=_mm(n.x), positionY=_mm(n.y), positionZ=0, type='Charging' if charger else 'Station', locked='false')}>")
        out.append(f"    <link{_attrs(point=n.id)}/>")
        out.append('    <locationLayout labelOffsetX="-10" labelOffsetY="-20" locationRepresentation="DEFAULT" '
                   'layerId="0"/>')
        out.append("  </location>")
    out += ['  <visualLayout name="VLayout-01" scaleX="50.0" scaleY="50.0">',
            '    <layer id="0" ordinal="0" visible="true" name="Default layer" groupId="0"/>',
            '    <layerGroup id="0" name="Default layer group" visible="true"/>',
            "  </visualLayout>",
            _prop(_P + "mapId", g.map_id, "  "),
            _prop(_P + "mapVersion", g.map_version, "  "),
            _prop(_P + "roadWidth_mm", _mm(g.road_width), "  "),
            _prop(_P + "gridSpacing_mm", _mm(g.spacing), "  "),
            "</model>"]
    return "\n".join(out) + "\n"


def _props(el: Any) -> dict[str, str]:
    return {p.get("name"): p.get("value") for p in el.findall("property") if p.get("name") is not None}


def read_opentcs(text: str, *, file: str) -> ForeignGraph:
    """An openTCS plant model XML as a :class:`ForeignGraph`; located :class:`InputError` when it is not one."""
    from lxml import etree  # type: ignore[import-untyped]

    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False, remove_comments=True)
    try:
        root = etree.fromstring(text.encode("utf-8"), parser)
    except etree.XMLSyntaxError as exc:
        line = exc.position[0] if getattr(exc, "position", None) else 1
        raise InputError.single(file, f"not well-formed XML: {exc.msg}", line=line, path="<file>") from None
    if root.tag != "model":
        raise InputError.single(file, f"not an openTCS plant model: the root element is <{root.tag}>, not <model>",
                                line=root.sourceline or 1, path=str(root.tag),
                                hint="give an openTCS model XML (<model version=...>) or a LIF 1.0 JSON file")
    issues: list[Issue] = []
    nodes: list[ForeignNode] = []
    for k, pt in enumerate(root.findall("point")):
        try:
            if pt.get("name") is None:
                raise ValueError
            nodes.append(ForeignNode(str(pt.get("name")), int(pt.get("positionX")) / 1000.0,
                                     int(pt.get("positionY")) / 1000.0, (), pt.sourceline or 1))
        except (TypeError, ValueError):
            issues.append(Issue(file, pt.sourceline or 1, f"model.point[{k}]",
                                "a point needs name, positionX and positionY (whole mm)"))
    edges: list[ForeignEdge] = []
    for k, path in enumerate(root.findall("path")):
        src, dst, name = path.get("sourcePoint"), path.get("destinationPoint"), path.get("name")
        if src is None or dst is None or name is None:
            issues.append(Issue(file, path.sourceline or 1, f"model.path[{k}]",
                                "a path needs name, sourcePoint and destinationPoint"))
            continue
        props = _props(path)
        layout = path.find("pathLayout")
        curved = layout is not None and (layout.get("connectionType", "DIRECT") not in ("DIRECT", "SLANTED")
                                         or layout.find("controlPoint") is not None)
        piece = props.get(_P + "piece", "")
        index = int(piece[:-1]) if piece[:-1].isdigit() and piece[-1:] in "+-" else None
        try:
            width = int(props[_P + "width_mm"]) / 1000.0 if _P + "width_mm" in props else None
        except ValueError:
            width = None
        edges.append(ForeignEdge(name, src, dst, path.sourceline or 1, props.get(_P + "road"), index,
                                 (piece.endswith("+")) if index is not None else None, width, curved))
    types = {lt.get("name"): {op.get("name") for op in lt.findall("allowedOperation")}
             for lt in root.findall("locationType")}
    tag: dict[str, str] = {}
    for loc in root.findall("location"):
        ops = types.get(loc.get("type"), set())
        for link in loc.findall("link"):
            point = link.get("point")
            if point is not None:
                kind = "charger" if "CHARGE" in ops or "CHARGE" in {o.get("name") for o in link.findall("allowedOperation")} \
                    else "station"
                if tag.get(point) != "charger":
                    tag[point] = kind
    if issues:
        raise InputError(issues)
    model_props = _props(root)
    try:
        road_width = int(model_props[_P + "roadWidth_mm"]) / 1000.0 if _P + "roadWidth_mm" in model_props else None
    except ValueError:
        road_width = None
    nodes = [ForeignNode(n.id, n.x, n.y, (tag[n.id],) if n.id in tag else (), n.line) for n in nodes]
    return ForeignGraph("opentcs", str(root.get("name") or "imported"), nodes, edges, version=root.get("version"),
                        road_width=road_width)
