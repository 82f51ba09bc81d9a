"""nav2 route graph GeoJSON (``nav2_route``'s ``GeoJsonGraphFileLoader``).

The loader's rules, which :func:`nav2_geojson` follows: a ``FeatureCollection`` whose
``Point`` features are nodes and ``LineString``/``MultiLineString`` features edges, both
non-empty; ``properties.id`` an unsigned integer (here unique across nodes and edges: nodes
1..N, edges from N+1); an edge's ``startid``/``endid`` name existing nodes; ``cost`` a number
(the piece's length in metres); ``frame`` the nodes' frame (``map``); ``metadata`` values are
numbers, booleans, strings, arrays or objects, never null. Each node's metadata has its map id,
``position_tolerance_m`` (3-sigma, from ``check``) where a fix is possible, and its tags; each
edge's its road and, with ``--mission``, ``speed_limit`` in m/s. Reflectors are not features.
"""

from __future__ import annotations

import json
from typing import Any

from reflectorcli.units import json_float

from .graph import SiteGraph

__all__ = ["nav2_geojson", "nav2_text"]


def nav2_geojson(g: SiteGraph) -> dict[str, Any]:
    ids = {n.id: k + 1 for k, n in enumerate(g.nodes)}
    features: list[dict[str, Any]] = []
    for n in g.nodes:
        meta: dict[str, Any] = {"name": n.id, "map_id": g.map_id, "map_version": g.map_version}
        if n.tolerance is not None:
            meta["position_tolerance_m"] = json_float(n.tolerance)
        if n.tags:
            meta["tags"] = list(n.tags)
        features.append({"type": "Feature",
                         "properties": {"id": ids[n.id], "frame": "map", "metadata": meta},
                         "geometry": {"type": "Point", "coordinates": [json_float(n.x), json_float(n.y)]}})
    eid = len(g.nodes)
    for p in g.pieces:
        for forward in (True, False):
            eid += 1
            a, b = (p.a, p.b) if forward else (p.b, p.a)
            na, nb = g.node(a), g.node(b)
            meta = {"road": p.road, "piece": f"{p.index}{'+' if forward else '-'}", "width_m": json_float(p.width)}
            if g.speed is not None:
                meta["speed_limit"] = json_float(g.speed)
            features.append({"type": "Feature",
                             "properties": {"id": eid, "startid": ids[a], "endid": ids[b],
                                            "cost": json_float(p.length), "overridable": False, "metadata": meta},
                             "geometry": {"type": "LineString", "coordinates": [[json_float(na.x), json_float(na.y)],
                                                                                 [json_float(nb.x), json_float(nb.y)]]}})
    return {"type": "FeatureCollection", "name": g.map_id,
            "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}},
            "date_generated": g.timestamp, "features": features}


def nav2_text(g: SiteGraph) -> str:
    return json.dumps(nav2_geojson(g), indent=1, ensure_ascii=False, allow_nan=False) + "\n"
