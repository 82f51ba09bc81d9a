"""``export`` and ``import-graph`` on the command line; the map id shared with layout and imk."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers_cli import ROOT, run_cli, write

PAPER = ROOT / "maps" / "paper-1m.yaml"
PICK = ROOT / "missions" / "pick-run.yaml"


@pytest.mark.parametrize("fmt", ["lif", "opentcs", "nav2"])
def test_export_is_byte_stable_and_reports_itself(fmt: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225600")
    a, b = tmp_path / "a", tmp_path / "b"
    r1 = run_cli("export", PAPER, "--format", fmt, "-o", a, "--mission", PICK, "--json")
    r2 = run_cli("export", PAPER, "--format", fmt, "-o", b, "--mission", PICK)
    assert r1.exit_code == 0 and r2.exit_code == 0, r1.stderr + r2.stderr
    assert a.read_bytes() == b.read_bytes()
    obj = r1.json()
    assert obj["map_id"] == "paper-1m" and obj["format"] == fmt and obj["bytes"] == a.stat().st_size
    assert obj["speed_mps"] == 1.0 and obj["nodes"] == 12 and obj["edges"] == 30
    assert 0 < obj["tolerance_m"]["min"] <= obj["tolerance_m"]["max"] < 0.03
    if fmt != "opentcs":
        assert "2026-01-01T00:00:00Z" in a.read_text()


def test_map_id_and_version_agree_across_layout_imk_and_exports(tmp_path: Path) -> None:
    lay = tmp_path / "lay.yaml"
    assert run_cli("layout", PAPER, "-o", lay).exit_code == 0
    version = next(line.split(":", 1)[1].strip().strip('"') for line in lay.read_text().splitlines()
                   if line.startswith("map_version:"))
    assert run_cli("survey", PAPER, "--layout", lay, "--format", "imk", "-o", tmp_path / "s").exit_code == 0
    imk = next((tmp_path / "s").glob("*.imk")).read_text()
    assert f"# map id paper-1m version {version} " in imk
    out = tmp_path / "x.lif.json"
    assert run_cli("export", PAPER, "--layout", lay, "--format", "lif", "-o", out).exit_code == 0
    doc = json.loads(out.read_text())
    assert doc["layouts"][0]["layoutId"] == "paper-1m" and doc["layouts"][0]["layoutVersion"] == version
    # a changed layout is a new version
    edited = lay.read_text().replace('"x": 0.5', '"x": 0.501', 1)
    lay2 = write(tmp_path, "lay2.yaml", edited)
    out2 = tmp_path / "y.lif.json"
    assert run_cli("export", PAPER, "--layout", lay2, "--format", "lif", "-o", out2).exit_code == 0
    assert json.loads(out2.read_text())["layouts"][0]["layoutVersion"] != version


def test_export_refuses_a_mission_of_another_map(tmp_path: Path) -> None:
    r = run_cli("export", ROOT / "maps" / "fine-0.5m.yaml", "--format", "lif", "-o", tmp_path / "x.json",
                "--mission", PICK)
    assert r.exit_code == 2 and "runs on map 'paper-1m'" in r.stderr and "Traceback" not in r.stderr


def test_export_refuses_to_overwrite_its_input(tmp_path: Path) -> None:
    m = write(tmp_path, "m.yaml", PAPER.read_text())
    r = run_cli("export", m, "--format", "nav2", "-o", m)
    assert r.exit_code == 2 and m.read_text() == PAPER.read_text()


def test_import_graph_round_trip_on_the_command_line(tmp_path: Path) -> None:
    g = tmp_path / "g.xml"
    assert run_cli("export", PAPER, "--format", "opentcs", "-o", g).exit_code == 0
    back = tmp_path / "back.yaml"
    r = run_cli("import-graph", g, "--grid-m", "1", "-o", back, "--json")
    assert r.exit_code == 0, r.stderr
    assert r.json()["format"] == "opentcs" and r.json()["roads"] == 7 and r.json()["left_out"] == []
    assert run_cli("check", back).exit_code in (0, 1)  # a map the other commands load


_OFF_GRID = {
    "metaInformation": {"projectIdentification": "p", "creator": "c", "exportTimestamp": "2026-01-01T00:00:00Z",
                        "lifVersion": "1.0.0"},
    "layouts": [{"layoutId": "site", "layoutVersion": "1", "stations": [
        {"stationId": "S", "interactionNodeIds": ["B"]}],
        "nodes": [{"nodeId": k, "nodePosition": {"x": x, "y": y}, "vehicleTypeNodeProperties": [{"vehicleTypeId": "v"}]}
                  for k, x, y in (("A", 0, 0), ("B", 4, 0), ("C", 4, 3), ("D", 2.5, 1))],
        "edges": [{"edgeId": e, "startNodeId": a, "endNodeId": b, "vehicleTypeEdgeProperties": [{"vehicleTypeId": "v"}]}
                  for e, a, b in (("AB", "A", "B"), ("BA", "B", "A"), ("BC", "B", "C"), ("CB", "C", "B"),
                                  ("AC", "A", "C"), ("AD", "A", "D"), ("AX", "A", "X"))]}],
}


def test_import_graph_leaves_out_what_the_lattice_cannot_hold_with_located_messages(tmp_path: Path) -> None:
    src = write(tmp_path, "site.lif.json", json.dumps(_OFF_GRID, indent=2))
    out = tmp_path / "m.yaml"
    r = run_cli("import-graph", src, "--grid-m", "1", "-o", out, "--json")
    assert r.exit_code == 1
    obj = r.json()
    left = {(o["kind"], o["id"]) for o in obj["left_out"]}
    assert left == {("edge", "AC"), ("node", "D"), ("edge", "AX")}
    assert f"{src}:" in r.stderr and "'AC'" in r.stderr and "not axis-parallel" in r.stderr
    assert "not on the 1 m lattice" in r.stderr and "which the file does not have" in r.stderr
    for line in r.stderr.splitlines():  # each message on one line, with its line in the file
        if "'AC'" in line:
            n = int(line.split(":")[1])
            assert '"edgeId": "AC"' in src.read_text().splitlines()[n - 1]
    text = out.read_text()
    assert '{id: "B", at: [4, 0], tags: ["station"]}' in text
    assert obj["roads"] == 1  # A-B and B-C chained into one road with a corner (a foreign file names no roads)
    assert '{id: "road-1", points: [[0, 0], [4, 0], [4, 3]]}' in text


def test_import_graph_refuses_what_is_no_graph(tmp_path: Path) -> None:
    r = run_cli("import-graph", write(tmp_path, "x.txt", "hello"), "--grid-m", "1", "-o", tmp_path / "m.yaml")
    assert r.exit_code == 2 and "x.txt:1: <file>: neither LIF JSON nor openTCS XML" in r.stderr
    r = run_cli("import-graph", write(tmp_path, "x.json", "{\"a\": 1}"), "--grid-m", "1", "-o", tmp_path / "m.yaml")
    assert r.exit_code == 2 and "x.json:1: layouts: not a LIF file" in r.stderr
    r = run_cli("import-graph", write(tmp_path, "x.xml", "<plant/>"), "--grid-m", "1", "-o", tmp_path / "m.yaml")
    assert r.exit_code == 2 and "not an openTCS plant model" in r.stderr
    r = run_cli("import-graph", write(tmp_path, "y.xml", "<model><point"), "--grid-m", "1", "-o", tmp_path / "m.yaml")
    assert r.exit_code == 2 and "not well-formed XML" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("import-graph", write(tmp_path, "z.json", "{\"layouts\": [{}]}"), "--grid-m", "0", "-o",
                tmp_path / "m.yaml")
    assert r.exit_code == 2 and "--grid-m" in r.stderr


def test_imk_refuses_fewer_than_three_reflectors(tmp_path: Path) -> None:
    lay = tmp_path / "lay.yaml"
    assert run_cli("layout", PAPER, "-o", lay).exit_code == 0
    lines = lay.read_text().splitlines()
    first = lines.index("reflectors:")
    end = next(i for i in range(first + 1, len(lines)) if not lines[i].startswith("  - "))
    small = write(tmp_path, "small.yaml", "\n".join(lines[:first + 3] + lines[end:]) + "\n")
    r = run_cli("survey", PAPER, "--layout", small, "--format", "csv,imk", "-o", tmp_path / "s")
    assert r.exit_code == 1
    assert "2 reflectors" in r.stderr and "fewer than 3" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s").exists() or not list((tmp_path / "s").iterdir())  # nothing half-written
    ok = write(tmp_path, "three.yaml", "\n".join(lines[:first + 4] + lines[end:]) + "\n")
    assert run_cli("survey", PAPER, "--layout", ok, "--format", "imk", "-o", tmp_path / "t").exit_code == 0


@pytest.mark.parametrize("cmd", ["export", "import-graph"])
def test_help_has_an_example(cmd: str) -> None:
    r = run_cli(cmd, "--help")
    assert r.exit_code == 0 and "Example" in r.stdout and f"reflectorcli {cmd} " in r.stdout
