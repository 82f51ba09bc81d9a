"""import-graph fed mutated LIF and openTCS exports: exit 0, 1 or 2, never a traceback; exit 2
starts with a located ``file:line: path: message`` naming the graph file (or the map it would write)."""

from __future__ import annotations

import os
import re
import zlib
from pathlib import Path

import pytest
from fuzz_mutations import mutations
from helpers_cli import ROOT, run_cli

from reflectorcli.interchange.graph import site_graph
from reflectorcli.interchange.lif import lif_text
from reflectorcli.interchange.opentcs import opentcs_xml
from reflectorcli.model.topology import load_map
from reflectorcli.planning.placement import generate_layout

LOCATED = re.compile(r"^\S.*:\d+: \S.*: .+")
CASES = max(1, int(60 * float(os.environ.get("FUZZ_CASES", "500")) / 500))


@pytest.mark.parametrize("fmt", ["lif", "opentcs"])
def test_fuzz_import_graph(tmp_path: Path, fmt: str) -> None:
    topo = load_map(ROOT / "maps" / "paper-1m.yaml")
    g = site_graph(topo, generate_layout(topo))
    text = lif_text(g) if fmt == "lif" else opentcs_xml(g)
    src = tmp_path / f"g.{fmt}"
    out = tmp_path / "m.yaml"
    for k, mutated in enumerate(mutations(text, CASES, seed=zlib.crc32(fmt.encode()))):
        src.write_text(mutated)
        res = run_cli("import-graph", src, "--grid-m", "1", "-o", out)
        try:
            assert res.exit_code in (0, 1, 2), res.exit_code
            assert "Traceback" not in res.stderr and "internal error" not in res.stderr
            if res.exit_code == 2:
                first = res.stderr.splitlines()[0]
                assert LOCATED.match(first) and first.startswith((str(src), str(out))), first
        except AssertionError:
            print(f"--- {fmt} case {k}:\n{mutated}\n--- stderr:\n{res.stderr[-2000:]}")
            raise


_NODE = '{"nodeId": "A", "nodePosition": {"x": 0, "y": 0}, "vehicleTypeNodeProperties": []}'
_NASTY = [
    '{"layouts": [{"nodes": 5}]}',
    '{"layouts": [{"nodes": [{"nodeId": "A", "nodePosition": {"x": NaN, "y": 0}}]}]}',
    '{"layouts": [{"nodes": [' + _NODE + '], "edges": {"a": 1}, "stations": 3}]}',
    '{"layouts": [{"nodes": [' + _NODE + ', {"nodeId": "B", "nodePosition": {"x": 1e300, "y": 0}}], '
    '"edges": [{"edgeId": "e", "startNodeId": "A", "endNodeId": "B"}]}]}',
    '{"layouts": [{"nodes": [' + _NODE + ', {"nodeId": "B", "nodePosition": {"x": 1e7, "y": 0}}], '
    '"edges": [{"edgeId": "e", "startNodeId": "A", "endNodeId": "B"}]}]}',
    '{"metaInformation": 7, "layouts": [7]}',
    '{"layouts": [{"nodes": [{"nodeId": "A", "nodePosition": {"x": 0, "y": 0}, '
    '"vehicleTypeNodeProperties": [3, {"actions": 4}]}]}]}',
]


@pytest.mark.parametrize("doc", _NASTY, ids=range(len(_NASTY)))
def test_odd_lif_documents_are_located_errors(tmp_path: Path, doc: str) -> None:
    src = tmp_path / "g.json"
    src.write_text(doc)
    res = run_cli("import-graph", src, "--grid-m", "1", "-o", tmp_path / "m.yaml")
    assert res.exit_code == 2, (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr
    first = res.stderr.splitlines()[0]
    assert LOCATED.match(first) and first.startswith((str(src), str(tmp_path / "m.yaml"))), first
    assert not (tmp_path / "m.yaml").exists()
