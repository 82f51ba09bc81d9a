"""Each export checked by its format's rules: LIF through the maintained ``vdma-lif`` models,
openTCS against what ``model-7.0.0.xsd`` requires, nav2 by its GeoJSON loader's rules."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from lxml import etree

from reflectorcli.interchange.graph import site_graph
from reflectorcli.interchange.lif import lif_text
from reflectorcli.interchange.nav2 import nav2_text
from reflectorcli.interchange.opentcs import opentcs_xml
from reflectorcli.model.topology import load_map
from reflectorcli.planning.placement import generate_layout

MAPS = sorted((Path(__file__).parents[2] / "maps").glob("*.yaml"))
IDS = [p.stem for p in MAPS]


def _graph(path: Path, speed: float | None = 1.2):  # type: ignore[no-untyped-def]
    topo = load_map(path)
    lay = generate_layout(topo)
    tol = {n.id: 0.003 for n in topo.nodes}
    return topo, lay, site_graph(topo, lay, tolerances=tol, speed=speed, vehicle_type="agv-1",
                                 timestamp="2026-01-02T03:04:05Z")


@pytest.mark.parametrize("path", MAPS, ids=IDS)
def test_lif_parses_with_vdma_lif_and_has_the_required_fields(path: Path) -> None:
    from vdma_lif.parser import LIFParser

    topo, lay, g = _graph(path)
    text = lif_text(g)
    coll = LIFParser.from_json(text)  # the library's models assert every required field and type
    assert coll is not None
    assert coll.meta_information.lif_version == "1.0.0"
    assert len(coll.layouts) == 1
    layout = coll.layouts[0]
    assert layout.layout_id == topo.name and layout.layout_version == lay.map_version
    ids = [n.node_id for n in layout.nodes]
    assert len(ids) == len(set(ids))
    assert all(n.map_id == topo.name for n in layout.nodes)
    # two directed edges per piece, opposite, unique ids, known nodes
    assert len(layout.edges) == 2 * len(g.pieces)
    assert len({e.edge_id for e in layout.edges}) == len(layout.edges)
    pairs = {(e.start_node_id, e.end_node_id) for e in layout.edges}
    assert all((b, a) in pairs for a, b in pairs)
    assert {e.start_node_id for e in layout.edges} | {e.end_node_id for e in layout.edges} <= set(ids)
    assert all(p.max_speed == 1.2 and p.vehicle_type_id == "agv-1"
               for e in layout.edges for p in e.vehicle_type_edge_properties)
    # every road end, corner and named node is a node
    for road in topo.roads:
        for p in road.points:
            assert topo.node(f"n_{p[0]:g}_{p[1]:g}").id in ids
    named = {n.id for n in topo.nodes if n.id != n.lattice_id}
    assert named <= set(ids)
    tagged = {n.id for n in topo.nodes if {"station", "charger"} & set(n.tags)}
    assert {s.station_id for s in layout.stations} == tagged
    for n in layout.nodes:
        actions = [a.action_type for p in n.vehicle_type_node_properties for a in (p.actions or [])]
        assert (actions == ["startCharging", "stopCharging"]) == ("charger" in topo.node(n.node_id).tags)
    raw = json.loads(text)
    assert raw["metaInformation"]["exportTimestamp"] == "2026-01-02T03:04:05Z"


def test_lif_nodes_are_stop_and_turn_points_only() -> None:
    topo, _lay, g = _graph(MAPS[[p.stem for p in MAPS].index("paper-1m")])
    # 10 crossings and corners of the aisles with the side roads, and the two stations P1, P2
    assert len(g.nodes) == 12
    assert sum(p.length for p in g.pieces) == pytest.approx(topo.road_length)


# what model-7.0.0.xsd requires (element order in <model>, required attributes, their types)
_ORDER = ["point", "path", "vehicle", "locationType", "location", "block", "visualLayout", "property"]
_REQUIRED = {
    "point": {"name", "positionX", "positionY", "positionZ", "type"},
    "maxVehicleBoundingBox": {"length", "width", "height", "referenceOffsetX", "referenceOffsetY"},
    "outgoingPath": {"name"},
    "pointLayout": {"labelOffsetX", "labelOffsetY", "layerId"},
    "path": {"name", "sourcePoint", "destinationPoint", "length", "maxVelocity", "maxReverseVelocity", "locked"},
    "pathLayout": {"connectionType", "layerId"},
    "locationType": {"name"},
    "allowedOperation": {"name"},
    "locationTypeLayout": {"locationRepresentation"},
    "location": {"name", "positionX", "positionY", "positionZ", "type", "locked"},
    "link": {"point"},
    "locationLayout": {"labelOffsetX", "labelOffsetY", "locationRepresentation", "layerId"},
    "visualLayout": {"name", "scaleX", "scaleY"},
    "layer": {"id", "ordinal", "visible", "name", "groupId"},
    "layerGroup": {"id", "name", "visible"},
    "property": {"name", "value"},
}
_LONG = {"positionX", "positionY", "positionZ", "length", "width", "height", "referenceOffsetX", "referenceOffsetY",
         "labelOffsetX", "labelOffsetY", "layerId"}


@pytest.mark.parametrize("path", MAPS, ids=IDS)
def test_opentcs_meets_what_the_model_7_schema_requires(path: Path) -> None:
    topo, lay, g = _graph(path)
    root = etree.fromstring(opentcs_xml(g).encode())
    assert root.tag == "model" and root.get("version") == "7.0.0" and root.get("name") == topo.name
    kinds = [c.tag for c in root]
    assert kinds == sorted(kinds, key=_ORDER.index), "children of <model> out of the schema's sequence"
    for el in root.iter():
        if el.tag in _REQUIRED:
            assert _REQUIRED[el.tag] <= set(el.attrib), (el.tag, el.attrib)
        for k in _LONG & set(el.attrib):
            if el.tag != "property":
                int(el.get(k))  # xsd:long: whole numbers (mm)
    points = {p.get("name"): p for p in root.findall("point")}
    assert all(p.get("type") == "HALT_POSITION" for p in points.values())
    assert [c.tag for c in points[g.nodes[0].id]][0] == "maxVehicleBoundingBox"
    for n in g.nodes:  # metres -> mm
        assert int(points[n.id].get("positionX")) == round(n.x * 1000)
        assert int(points[n.id].get("positionY")) == round(n.y * 1000)
    paths = root.findall("path")
    assert len(paths) == 2 * len(g.pieces)
    for p in paths:
        assert p.get("sourcePoint") in points and p.get("destinationPoint") in points
        assert int(p.get("maxVelocity")) == 1200  # 1.2 m/s in mm/s
        assert p.find("pathLayout").get("connectionType") == "DIRECT"
        assert p.get("name") in {o.get("name") for o in points[p.get("sourcePoint")].findall("outgoingPath")}
    lengths = sorted(int(p.get("length")) for p in paths)
    assert sum(lengths) == round(2 * topo.road_length * 1000)
    locs = root.findall("location")
    assert {lo.find("link").get("point") for lo in locs} == {n.id for n in g.stations}
    types = {t.get("name") for t in root.findall("locationType")}
    assert all(lo.get("type") in types for lo in locs)
    props = {p.get("name"): p.get("value") for p in root.findall("property")}
    assert props["reflectorcli:mapId"] == topo.name and props["reflectorcli:mapVersion"] == lay.map_version
    tol = [p.get("value") for p in root.iter("property") if p.get("name") == "reflectorcli:positionTolerance3Sigma_mm"]
    assert tol and set(tol) == {"3.0"}


@pytest.mark.skipif(not os.environ.get("REFLECTORCLI_OPENTCS_XSD"),
                    reason="set REFLECTORCLI_OPENTCS_XSD to openTCS's model-7.0.0.xsd (opentcs-common, "
                           "org/opentcs/util/persistence) to validate against the schema itself")
@pytest.mark.parametrize("path", MAPS, ids=IDS)
def test_opentcs_validates_against_the_real_xsd(path: Path) -> None:
    import xmlschema

    schema = xmlschema.XMLSchema(os.environ["REFLECTORCLI_OPENTCS_XSD"])
    schema.validate(opentcs_xml(_graph(path)[2]))


@pytest.mark.parametrize("path", MAPS, ids=IDS)
def test_nav2_follows_the_route_graph_loaders_rules(path: Path) -> None:
    topo, lay, g = _graph(path)
    doc = json.loads(nav2_text(g))
    assert doc["type"] == "FeatureCollection"
    feats = doc["features"]
    nodes = [f for f in feats if f["geometry"]["type"] == "Point"]
    edges = [f for f in feats if f["geometry"]["type"] in ("LineString", "MultiLineString")]
    assert nodes and edges and len(nodes) + len(edges) == len(feats)
    ids = [f["properties"]["id"] for f in feats]
    assert all(isinstance(i, int) and i >= 0 for i in ids) and len(set(ids)) == len(ids)
    node_ids = {f["properties"]["id"]: f for f in nodes}
    refl = {tuple(round(v, 6) for v in xy) for xy in lay.xy.tolist()}
    for f in nodes:
        assert f["properties"]["frame"] == "map"
        assert tuple(f["geometry"]["coordinates"]) not in refl  # no reflector as a Point
        assert f["properties"]["metadata"]["position_tolerance_m"] == 0.003
    for f in edges:
        pr = f["properties"]
        assert pr["startid"] in node_ids and pr["endid"] in node_ids and isinstance(pr["cost"], float)
        a = node_ids[pr["startid"]]["geometry"]["coordinates"]
        b = node_ids[pr["endid"]]["geometry"]["coordinates"]
        assert pr["cost"] == pytest.approx(abs(a[0] - b[0]) + abs(a[1] - b[1]))
        assert f["geometry"]["coordinates"] == [a, b]
        assert pr["metadata"]["speed_limit"] == 1.2

    def no_null(v: object) -> bool:
        if isinstance(v, dict):
            return all(no_null(x) for x in v.values())
        if isinstance(v, list):
            return all(no_null(x) for x in v)
        return v is not None

    assert all(no_null(f["properties"]) for f in feats)  # the loader refuses null metadata
    assert len(edges) == 2 * len(g.pieces)
