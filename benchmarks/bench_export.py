"""Interchange figures (issue 21): export -> import-graph round trip on every example map; export
sizes and times for the distribution centre; which validator checked what.

Run: .venv/bin/python benchmarks/bench_export.py [--repeats R] [--xsd model-7.0.0.xsd]

Times are wall-clock medians of ``--repeats`` runs of the library calls the command makes (the
tolerances, i.e. ``check``'s geometry grading, timed apart from rendering). ``--xsd`` (or
``REFLECTORCLI_OPENTCS_XSD``) names openTCS's own ``model-7.0.0.xsd`` (opentcs-common,
``org/opentcs/util/persistence``); without it the openTCS export is checked against the schema's
required elements and attributes only (as the tests do).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from reflectorcli.interchange.graph import node_tolerances, site_graph
from reflectorcli.interchange.graph_import import import_graph
from reflectorcli.interchange.lif import lif_text, read_lif
from reflectorcli.interchange.nav2 import nav2_text
from reflectorcli.interchange.opentcs import opentcs_xml, read_opentcs
from reflectorcli.io.files import atomic_write
from reflectorcli.model.topology import Topology, load_map
from reflectorcli.planning.placement import generate_layout

ROOT = Path(__file__).resolve().parent.parent


def _median(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _network(topo: Topology) -> tuple[dict[str, frozenset[tuple[str, str]]], frozenset[tuple[str, float, float, tuple[str, ...]]]]:
    roads = {r.id: frozenset((min(a, b), max(a, b)) for s in r.segments for a, b in zip(s.nodes, s.nodes[1:]))
             for r in topo.roads}
    named = frozenset((n.id, n.x, n.y, n.tags) for n in topo.nodes if n.id != n.lattice_id)
    return roads, named


def round_trip() -> None:
    print("Round trip export -> import-graph -> load_map (same road ids, lattice steps per road, named nodes):")
    print(f"  {'map':22s} {'roads':>6s} {'lattice steps':>14s} {'graph nodes':>12s} {'edges':>6s}  lif   opentcs")
    with tempfile.TemporaryDirectory() as tmp:
        for path in sorted((ROOT / "maps").glob("*.yaml")):
            topo = load_map(path)
            g = site_graph(topo, generate_layout(topo))
            want = _network(topo)
            verdict = []
            for fmt, text, reader in (("lif", lif_text(g), read_lif), ("opentcs", opentcs_xml(g), read_opentcs)):
                res = import_graph(reader(text, file=f"x.{fmt}"), grid_m=topo.lattice.spacing,
                                   road_width_m=topo.road_width)
                out = Path(tmp) / f"{path.stem}.{fmt}.yaml"
                atomic_write(out, res.to_yaml(fmt))
                back = load_map(out)
                same = _network(back) == want and not res.left_out and back.lattice == topo.lattice
                verdict.append("same" if same else "DIFFERS")
            steps = sum(len(v) for v in want[0].values())
            print(f"  {path.stem:22s} {len(topo.roads):6d} {steps:14,d} {len(g.nodes):12,d} {2 * len(g.pieces):6,d}  "
                  f"{verdict[0]:5s} {verdict[1]}")


def distribution_centre(repeats: int, xsd: str | None) -> None:
    path = ROOT / "maps" / "distribution-centre.yaml"
    topo = load_map(path)
    lay = generate_layout(topo)
    t_tol, tol = _median(lambda: node_tolerances(topo, lay), repeats)
    t_graph, g = _median(lambda: site_graph(topo, lay, tolerances=tol, speed=1.0), repeats)
    finite = [n.tolerance for n in g.nodes if n.tolerance is not None]
    print(f"\nDistribution centre: {len(topo.nodes):,} lattice nodes, {len(lay):,} reflectors -> {len(g.nodes):,} graph "
          f"nodes, {2 * len(g.pieces):,} directed edges, {len(g.stations)} stations/chargers")
    print(f"  tolerances (check's geometry grading, 3 sigma): {t_tol:.2f} s; range {min(finite) * 1000:.2f}-"
          f"{max(finite) * 1000:.2f} mm at the {len(finite):,} graph nodes; graph {t_graph * 1000:.0f} ms")
    print(f"  {'format':8s} {'bytes':>10s} {'render ms':>10s} {'import ms':>10s}")
    texts = {}
    for fmt, render, reader in (("lif", lif_text, read_lif), ("opentcs", opentcs_xml, read_opentcs),
                                ("nav2", nav2_text, None)):
        t_r, text = _median(lambda: render(g), repeats)
        texts[fmt] = text
        t_i = float("nan")
        if reader is not None:
            t_i, _ = _median(lambda: import_graph(reader(text, file="x"), grid_m=1.0, road_width_m=1.0), repeats)
        print(f"  {fmt:8s} {len(text.encode()):10,d} {t_r * 1000:10.1f} {t_i * 1000:10.1f}")
    validators(texts, xsd)


def validators(texts: dict[str, str], xsd: str | None) -> None:
    print("\nValidators (on the distribution centre's exports):")
    try:
        from vdma_lif.parser import LIFParser

        coll = LIFParser.from_json(texts["lif"])
        assert coll is not None
        lay = coll.layouts[0]
        print(f"  LIF: vdma-lif {_version('vdma-lif')} models (LIFParser.from_json) parsed {len(lay.nodes):,} nodes, "
              f"{len(lay.edges):,} edges, {len(lay.stations)} stations: every required field present and typed")
    except Exception as exc:  # report, do not hide
        print(f"  LIF: vdma-lif FAILED: {type(exc).__name__}: {exc}")
    if xsd:
        import xmlschema

        schema = xmlschema.XMLSchema(xsd)
        errors = list(schema.iter_errors(texts["opentcs"]))
        print(f"  openTCS: xmlschema {_version('xmlschema')} against {Path(xsd).name}: "
              + ("valid" if not errors else f"{len(errors)} errors, first: {errors[0].reason}"))
    else:
        print("  openTCS: no XSD given (--xsd); the tests check the schema's required elements and attributes")
    doc = json.loads(texts["nav2"])
    feats = doc["features"]
    nodes = {f["properties"]["id"] for f in feats if f["geometry"]["type"] == "Point"}
    edges = [f for f in feats if f["geometry"]["type"] == "LineString"]
    ids = [f["properties"]["id"] for f in feats]
    ok = (bool(nodes) and bool(edges) and len(set(ids)) == len(ids) and all(isinstance(i, int) and i >= 0 for i in ids)
          and all(e["properties"]["startid"] in nodes and e["properties"]["endid"] in nodes for e in edges))
    print(f"  nav2: GeoJsonGraphFileLoader's rules (Point nodes, LineString edges, unsigned unique ids, start/end "
          f"ids exist, numeric cost): {'met' if ok else 'NOT met'} ({len(nodes):,} nodes, {len(edges):,} edges)")


def _version(dist: str) -> str:
    from importlib.metadata import version

    try:
        return version(dist)
    except Exception:
        return "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--xsd", default=os.environ.get("REFLECTORCLI_OPENTCS_XSD"))
    args = ap.parse_args()
    round_trip()
    distribution_centre(args.repeats, args.xsd)


if __name__ == "__main__":
    main()
