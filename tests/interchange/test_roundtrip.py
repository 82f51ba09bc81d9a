"""Export -> import-graph gives the same roads and nodes on every example map."""

from __future__ import annotations

from pathlib import Path

import pytest

from reflectorcli.interchange.graph import site_graph
from reflectorcli.interchange.graph_import import import_graph
from reflectorcli.interchange.lif import lif_text, read_lif
from reflectorcli.interchange.opentcs import opentcs_xml, read_opentcs
from reflectorcli.io.files import atomic_write
from reflectorcli.model.topology import Topology, load_map
from reflectorcli.planning.placement import generate_layout

MAPS = sorted((Path(__file__).parents[2] / "maps").glob("*.yaml"))


def _unit_edges(topo: Topology) -> dict[str, set[tuple[str, str]]]:
    """Per road, its lattice steps as node-id pairs (the road network, whatever the polyline)."""
    out: dict[str, set[tuple[str, str]]] = {}
    for road in topo.roads:
        steps: set[tuple[str, str]] = set()
        for seg in road.segments:
            steps.update((min(a, b), max(a, b)) for a, b in zip(seg.nodes, seg.nodes[1:]))
        out[road.id] = steps
    return out


def _named(topo: Topology) -> set[tuple[str, float, float, tuple[str, ...]]]:
    return {(n.id, n.x, n.y, n.tags) for n in topo.nodes if n.id != n.lattice_id}


@pytest.mark.parametrize("fmt", ["lif", "opentcs"])
@pytest.mark.parametrize("path", MAPS, ids=[p.stem for p in MAPS])
def test_export_import_round_trip(path: Path, fmt: str, tmp_path: Path) -> None:
    topo = load_map(path)
    g = site_graph(topo, generate_layout(topo))
    if fmt == "lif":
        foreign = read_lif(lif_text(g), file="x.lif.json")
    else:
        foreign = read_opentcs(opentcs_xml(g), file="x.xml")
    res = import_graph(foreign, grid_m=topo.lattice.spacing, road_width_m=topo.road_width)
    assert res.left_out == ()
    out = tmp_path / "back.yaml"
    atomic_write(out, res.to_yaml(f"x.{fmt}"))
    back = load_map(out)
    assert back.name == topo.name
    assert [r.id for r in back.roads] == [r.id for r in topo.roads]
    assert _unit_edges(back) == _unit_edges(topo)
    assert [r.points[0] for r in back.roads] == [r.points[0] for r in topo.roads]  # directions kept
    assert _named(back) == _named(topo)
    assert back.lattice == topo.lattice
    assert {(n.id, n.x, n.y) for n in back.nodes} == {(n.id, n.x, n.y) for n in topo.nodes}


def test_a_lattice_with_an_offset_origin_round_trips(tmp_path: Path) -> None:
    src = tmp_path / "m.yaml"
    src.write_text("name: offset-site\ngrid: {spacing_m: 1.0, origin: [0.5, 0.25]}\n"
                   "nodes:\n  - {id: C, at: [-1.5, 0.25], tags: [charger]}\n"
                   "roads:\n  - {id: r, points: [[-1.5, 0.25], [3.5, 0.25], [3.5, 4.25]]}\n")
    topo = load_map(src)
    res = import_graph(read_lif(lif_text(site_graph(topo, generate_layout(topo))), file="x"), grid_m=1.0)
    assert res.origin == (0.5, 0.25) and res.left_out == ()
    out = tmp_path / "back.yaml"
    atomic_write(out, res.to_yaml("x"))
    back = load_map(out)
    assert _unit_edges(back) == _unit_edges(topo) and _named(back) == _named(topo)


def test_an_edge_off_the_lattice_spacing_is_left_out_and_named(tmp_path: Path) -> None:
    topo = load_map(MAPS[[p.stem for p in MAPS].index("paper-1m")])
    foreign = read_lif(lif_text(site_graph(topo, generate_layout(topo))), file="x")
    res = import_graph(foreign, grid_m=4.0)  # most nodes (multiples of 3) are off a 4 m lattice
    assert res.left_out and all(o.kind == "node" for o in res.left_out if "lattice" in o.message)
    assert {o.id for o in res.left_out if o.kind == "node"} >= {"P1", "n_0_3"}
