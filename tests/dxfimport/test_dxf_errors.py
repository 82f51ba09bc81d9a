"""Files that are not DXF, layers that do not exist, drawings with nothing usable: exit 2, clear words."""

from __future__ import annotations

import pytest
from helpers_dxf import EXAMPLE_DXF, new_doc, run, save, with_road


def _expect_2(res, *words):
    assert res.exit_code == 2, (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr, res.stderr
    for w in words:
        assert w in res.stderr, (w, res.stderr)
    assert res.stdout == ""


@pytest.mark.parametrize("content, words", [
    (None, ["DXF file not found", "hint: check the path"]),
    (b"", ["file is empty"]),
    (b"hello, this is not a drawing\n" * 20, ["cannot read as DXF", "hint:"]),
    (b"AC1032\x00\x00\x00\x00\x00\x00\x03\x00" + bytes(range(256)) * 4, ["a DWG file (AC1032), not DXF"]),
    (bytes(range(256)) * 8, ["cannot read as DXF"]),
])
def test_unreadable_files(tmp_path, content, words):
    plan = tmp_path / "plan.dxf"
    if content is not None:
        plan.write_bytes(content)
    res = run("import-dxf", plan, "-o", tmp_path / "m.yaml", "--grid-m", "1")
    _expect_2(res, f"{plan}:1: <file>: ", *words)
    assert not (tmp_path / "m.yaml").exists()


def test_truncated_dxf(tmp_path):
    plan = tmp_path / "cut.dxf"
    data = EXAMPLE_DXF.read_bytes()
    plan.write_bytes(data[: len(data) // 2])
    res = run("import-dxf", plan, "-o", tmp_path / "m.yaml", "--grid-m", "1")
    assert res.exit_code == 2 and "Traceback" not in res.stderr


def test_directory_is_not_a_drawing(tmp_path):
    _expect_2(run("import-dxf", tmp_path, "-o", tmp_path / "m.yaml", "--grid-m", "1"), "is a directory")


def test_missing_layers_list_those_that_exist(tmp_path):
    res = run("import-dxf", EXAMPLE_DXF, "-o", tmp_path / "m.yaml", "--grid-m", "1", "--obstacles", "RACK=shelf")
    _expect_2(res, "--obstacles RACK: the drawing has no layer 'RACK' (did you mean 'RACKS'?)",
              "hint: its layers are: 0, COLUMNS, RACKS, REFERENCES, ROADS, TEXT, WALLS")
    res = run("import-dxf", EXAMPLE_DXF, "-o", tmp_path / "m.yaml", "--grid-m", "1", "--roads", "AGV-PATHS")
    _expect_2(res, "--roads AGV-PATHS: the drawing has no layer 'AGV-PATHS'", "its layers are: 0, COLUMNS")
    res = run("import-dxf", EXAMPLE_DXF, "-o", tmp_path / "m.yaml", "--grid-m", "1", "--references", "MARKS")
    _expect_2(res, "--references MARKS: the drawing has no layer 'MARKS'")


def test_layer_names_are_case_insensitive(tmp_path):
    res = run("import-dxf", EXAMPLE_DXF, "-o", tmp_path / "m.yaml", "--grid-m", "1", "--roads", "roads",
              "--obstacles", "racks=shelf,walls,columns")
    assert res.exit_code == 0, res.stderr


def test_wrong_kind_and_double_role(tmp_path):
    res = run("import-dxf", EXAMPLE_DXF, "-o", tmp_path / "m.yaml", "--grid-m", "1", "--obstacles", "RACKS=shelves")
    _expect_2(res, "the kind must be one of shelf, wall, column, other (did you mean 'shelf'?)")
    res = run("import-dxf", EXAMPLE_DXF, "-o", tmp_path / "m.yaml", "--grid-m", "1", "--obstacles", "ROADS=wall")
    _expect_2(res, "layer ROADS is given to both --roads and --obstacles")


def test_no_roads_layer(tmp_path):
    doc = new_doc(layers=("RACKS", "TEXT"))
    doc.modelspace().add_lwpolyline([(1, 1), (2, 1), (2, 2), (1, 2)], close=True, dxfattribs={"layer": "RACKS"})
    _expect_2(run("import-dxf", save(doc, tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1"),
              "the drawing has no roads layer (looked for 'ROADS')", "--roads LAYER", "its layers are: 0, RACKS, TEXT")


def test_empty_drawing(tmp_path):
    _expect_2(run("import-dxf", save(new_doc(), tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1"),
              "nothing to import: the drawing's modelspace has no entities")


def test_nothing_on_the_imported_layers(tmp_path):
    doc = new_doc(layers=("ROADS", "FURNITURE"))
    doc.modelspace().add_circle((1, 1), 1, dxfattribs={"layer": "FURNITURE"})
    doc.modelspace().add_text("hello", dxfattribs={"layer": "0"})
    _expect_2(run("import-dxf", save(doc, tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1"),
              "nothing to import: no entities on the roads, obstacle or references layers (ROADS)",
              "entities per layer: 0 (1), FURNITURE (1)")
    assert not (tmp_path / "m.yaml").exists()


def test_no_usable_road_lists_what_was_left_out(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    line = msp.add_line((0, 0.4), (10, 0.4), dxfattribs={"layer": "ROADS"})
    msp.add_lwpolyline([(1, 1), (2, 1), (2, 2), (1, 2)], close=True, dxfattribs={"layer": "RACKS"})
    res = run("import-dxf", save(doc, tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1")
    _expect_2(res, "no usable road centre line on layer ROADS: a map needs at least one road",
              f"plan.dxf:handle {line.dxf.handle}: layer ROADS: LINE {line.dxf.handle}: corner (0, 0.4) is 40 cm off")
    assert not (tmp_path / "m.yaml").exists()


def test_output_problems_fail_before_any_work(tmp_path):
    doc = new_doc()
    with_road(doc.modelspace())
    plan = save(doc, tmp_path)
    _expect_2(run("import-dxf", plan, "--grid-m", "1"), "no map file to write", "hint: add -o MAP.yaml")
    _expect_2(run("import-dxf", plan, "-o", tmp_path / "m.yaml"), "no grid spacing", "--grid-m S")
    _expect_2(run("import-dxf", plan, "-o", tmp_path, "--grid-m", "1"), "should end in .yaml")
    (tmp_path / "d.yaml").mkdir()
    _expect_2(run("import-dxf", plan, "-o", tmp_path / "d.yaml", "--grid-m", "1"), "is a directory")


def test_json_prints_only_json_even_on_exit_1(tmp_path):
    import json

    doc = new_doc()
    msp = doc.modelspace()
    with_road(msp)
    msp.add_line((1, 1), (3, 1), dxfattribs={"layer": "WALLS"})
    res = run("import-dxf", save(doc, tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1", "--json")
    assert res.exit_code == 1
    obj = json.loads(res.stdout)
    assert obj["output"] == str(tmp_path / "m.yaml") and len(obj["left_out"]) == 1
    assert set(obj["left_out"][0]) == {"handle", "layer", "type", "block", "reason", "hint"}


def test_help_has_an_example():
    res = run("import-dxf", "--help")
    assert res.exit_code == 0
    assert "Example" in res.stdout and "reflectorcli import-dxf maps/small-warehouse.dxf" in res.stdout
    assert " import-dxf " in run("--help").stdout


def test_no_obstacle_layer_by_name_is_said(tmp_path):
    doc = new_doc(layers=("ROADS", "FURNITURE"))
    with_road(doc.modelspace())
    res = run("import-dxf", save(doc, tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1", "--json")
    assert res.exit_code == 0
    (note,) = [n["message"] for n in res.json()["notes"]]
    assert "the map has no obstacles" in note and "FURNITURE" in note and "--obstacles LAYER=kind" in note


def test_roads_layer_with_only_texts(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    msp.add_text("aisle 1", dxfattribs={"layer": "ROADS"})
    msp.add_lwpolyline([(1, 1), (2, 1), (2, 2), (1, 2)], close=True, dxfattribs={"layer": "RACKS"})
    res = run("import-dxf", save(doc, tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1")
    _expect_2(res, "no usable road centre line on layer ROADS")
    assert "left out" not in res.stderr
