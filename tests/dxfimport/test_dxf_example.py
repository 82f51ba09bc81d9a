"""The example drawing: written by its script, byte for byte; imports into a map layout and check accept."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import time

from helpers_dxf import EXAMPLE_DXF, MAPS, run

from reflectorcli.model.topology import load_map


def _script():
    spec = importlib.util.spec_from_file_location("make_example_dxf", MAPS / "make_example_dxf.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_script_writes_the_committed_drawing():
    assert _script().dxf_bytes() == EXAMPLE_DXF.read_bytes(), \
        "maps/small-warehouse.dxf is stale: run python maps/make_example_dxf.py"


def test_script_output_does_not_depend_on_string_hashing(tmp_path):
    outs = []
    for seed in ("1", "2"):
        target = tmp_path / f"w{seed}.dxf"
        subprocess.run([sys.executable, str(MAPS / "make_example_dxf.py"), str(target)], check=True,
                       env={"PYTHONHASHSEED": seed, "PATH": ""}, capture_output=True)
        outs.append(target.read_bytes())
    assert outs[0] == outs[1] == EXAMPLE_DXF.read_bytes()


def test_example_imports_with_every_entity_in_the_map(tmp_path):
    out = tmp_path / "small-warehouse.yaml"
    t0 = time.perf_counter()
    res = run("import-dxf", EXAMPLE_DXF, "-o", out, "--grid-m", "1", "--json")
    elapsed = time.perf_counter() - t0
    assert res.exit_code == 0, res.stderr
    obj = res.json()
    assert obj["left_out"] == [] and obj["units"] == "mm" and obj["road_conflicts"] == []
    assert obj["obstacles"]["by_kind"] == {"column": 10, "shelf": 8, "wall": 4}
    assert obj["roads"] == {"entries": 2, "total": 8, "snapped": 1}
    assert obj["references"] == 5
    layers = {lu["layer"]: lu for lu in obj["layers"]}
    for name in ("RACKS", "WALLS", "COLUMNS", "ROADS", "REFERENCES"):
        assert layers[name]["entities"] == layers[name]["imported"] > 0, layers[name]
    assert layers["TEXT"]["role"] == "ignored"
    assert elapsed < 10
    text = out.read_text()
    # readable: grouped by layer, repeats, handles in comments, defaults said to be defaults
    for line in ("  # layer RACKS", "  # layer WALLS", "  # layer COLUMNS",
                 "{id: shelf-1, kind: shelf, rect: [1, 1, 11, 2], repeat: {count: 4, step: [0, 3]}}",
                 "# 4 entities: LWPOLYLINE 4B, 4C, 4D; HATCH 4E",
                 "{id: column-2, kind: column, rect: [3.8, 13, 4.2, 13.4], repeat: {count: 5, step: [4, 0]}}",
                 "in block COLUMN-400 of INSERT", "(wide polyline, 0.2 m)", "SOLID", "(outline of 4 pieces)",
                 "{id: WALL-SW, at: [-2, -2]}  # INSERT", "{id: COL-S1, at: [4, -1.2]}  # POINT",
                 "# Defaults, not from the drawing", "road_width_m: 1  # default"):
        assert line in text, line
    assert len(load_map(out).obstacles) == 22


def test_example_map_passes_layout_and_check(tmp_path):
    out = tmp_path / "small-warehouse.yaml"
    assert run("import-dxf", EXAMPLE_DXF, "-o", out, "--grid-m", "1").exit_code == 0
    lay = run("layout", out, "--json")
    assert lay.exit_code == 0, lay.stderr
    assert len(lay.json()["reflectors"]) > 200
    chk = run("check", out, "--json")
    assert chk.exit_code == 0, chk.stderr
    assert chk.json()["pass"] is True


def test_import_is_deterministic(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert run("import-dxf", EXAMPLE_DXF, "-o", a, "--grid-m", "1").exit_code == 0
    assert run("import-dxf", EXAMPLE_DXF, "-o", b, "--grid-m", "1").exit_code == 0
    assert a.read_bytes() == b.read_bytes()
    # and does not depend on the process either (hash seeds)
    c = tmp_path / "c.yaml"
    subprocess.run([sys.executable, "-c", "from reflectorcli.cli import main; main()", "import-dxf", str(EXAMPLE_DXF), "-o", str(c),
                    "--grid-m", "1"], check=True, capture_output=True, env={"PYTHONHASHSEED": "7", "PATH": ""})
    assert c.read_bytes() == a.read_bytes()


def test_overwrites_atomically_and_keeps_the_old_map_when_the_import_fails(tmp_path):
    out = tmp_path / "m.yaml"
    out.write_text("name: old\n")  # an older map: replaced (a file of another kind would not be)
    bad = tmp_path / "bad.dxf"
    bad.write_text("not a drawing\n")
    assert run("import-dxf", bad, "-o", out, "--grid-m", "1").exit_code == 2
    assert out.read_text() == "name: old\n"
    assert run("import-dxf", EXAMPLE_DXF, "-o", out, "--grid-m", "1").exit_code == 0
    assert out.read_text().startswith("# Map imported from small-warehouse.dxf")
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
