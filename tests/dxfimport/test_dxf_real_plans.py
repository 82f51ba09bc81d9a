"""import-dxf on real floor plans (issue 21): a building outline swallowing the roads is an error,
messages of one kind are grouped, texts are annotations, German layer names are read."""

from __future__ import annotations

from helpers_dxf import import_to, new_doc, run, save, with_road


def _plan(tmp_path, build, layers=("ROADS", "RACKS", "WALLS", "COLUMNS", "REFERENCES"), json_out=True):
    doc = new_doc(layers=layers)
    msp = doc.modelspace()
    with_road(msp)
    build(doc, msp)
    path = save(doc, tmp_path)
    if json_out:
        return import_to(tmp_path, path)
    out = tmp_path / "plan.yaml"
    return run("import-dxf", path, "-o", out, "--grid-m", "1"), out


def _building(d, m):
    m.add_lwpolyline([(-5, -5), (15, -5), (15, 5), (-5, 5)], close=True, dxfattribs={"layer": "WALLS"})


def test_an_obstacle_containing_a_road_is_an_error_naming_both(tmp_path):
    res, out = _plan(tmp_path, _building)
    assert res.exit_code == 1
    obj = res.json()
    (c,) = obj["road_conflicts"]
    assert c["contains"] is True and c["road"] == "road-1" and c["layer"] == "WALLS"
    assert c["obstacle"].startswith("wall") and c["overlap_m2"] > 0
    assert obj["left_out"] == []  # nothing left out: the exit 1 is the conflict
    res, _ = _plan(tmp_path, _building, json_out=False)
    assert res.exit_code == 1
    assert f"obstacle {c['obstacle']} (layer WALLS) contains the corridor of road road-1" in res.stderr
    assert "building outline belongs on a wall layer as lines" in res.stderr and "--obstacles" in res.stderr


def test_an_obstacle_reaching_into_a_corridor_is_a_warning_only(tmp_path):
    res, _ = _plan(tmp_path, lambda d, m: m.add_lwpolyline([(2, -0.3), (4, -0.3), (4, 1), (2, 1)], close=True,
                                                            dxfattribs={"layer": "RACKS"}), json_out=False)
    assert res.exit_code == 0
    assert "reaches into the corridor of road road-1" in res.stderr and "contains" not in res.stderr


def _open_chain(d, m, n=40):
    for k in range(n):  # an open zig-zag wall of n pieces that never closes
        m.add_line((k, 3 + (k % 2)), (k + 1, 3 + ((k + 1) % 2)), dxfattribs={"layer": "WALLS"})


def test_messages_of_one_kind_about_one_layer_are_grouped(tmp_path):
    res, _ = _plan(tmp_path, _open_chain, json_out=False)
    assert res.exit_code == 1
    lines = [ln for ln in res.stderr.splitlines() if "layer WALLS" in ln]
    located = [ln for ln in lines if ":handle " in ln]
    assert len(located) == 5
    assert any("… and 35 more entities left out like these on layer WALLS (40 in all" in ln for ln in lines)
    assert len(res.stderr.splitlines()) < 30
    res, _ = _plan(tmp_path, _open_chain)
    assert len(res.json()["left_out"]) == 40  # --json still lists every one


def test_texts_on_obstacle_layers_are_counted_as_annotations(tmp_path):
    def build(d, m):
        m.add_lwpolyline([(1, 1), (9, 1), (9, 2), (1, 2)], close=True, dxfattribs={"layer": "RACKS"})
        m.add_text("Regal 1", dxfattribs={"layer": "RACKS", "insert": (2, 1.5)})
        m.add_mtext("Gang A\\Pzweite Zeile", dxfattribs={"layer": "RACKS", "insert": (2, 1.2)})
    res, _ = _plan(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    obj = res.json()
    racks = next(lu for lu in obj["layers"] if lu["layer"] == "RACKS")
    assert racks["entities"] == 3 and racks["imported"] == 1 and racks["left_out"] == 0
    assert racks["annotations"] == 2
    assert racks["entities"] == racks["imported"] + racks["left_out"] + racks["annotations"]
    assert obj["ignored"].get("TEXT") == 1 and obj["ignored"].get("MTEXT") == 1
    assert any("layer RACKS: 2 annotation(s)" in n["message"] for n in obj["notes"])
    res, _ = _plan(tmp_path, build, json_out=False)
    assert "annotations" in res.stdout  # the table's column


def test_german_layer_names_are_recognised(tmp_path):
    def build(d, m):
        m.add_lwpolyline([(1, 1), (9, 1), (9, 2), (1, 2)], close=True, dxfattribs={"layer": "Regal"})
        m.add_lwpolyline([(-3, -3), (13, -3), (13, -2.8), (-3, -2.8)], close=True, dxfattribs={"layer": "Wände"})
        m.add_lwpolyline([(5, -2), (5.3, -2), (5.3, -1.7), (5, -1.7)], close=True, dxfattribs={"layer": "Stütze"})
        m.add_lwpolyline([(11, 1), (12, 1), (12, 2), (11, 2)], close=True, dxfattribs={"layer": "A-Säulen"})
        m.add_lwpolyline([(-3, 3), (13, 3), (13, 3.2), (-3, 3.2)], close=True, dxfattribs={"layer": "WAENDE"})
    res, _ = _plan(tmp_path, build, layers=("ROADS", "Regal", "Wände", "Stütze", "A-Säulen", "WAENDE"))
    assert res.exit_code == 0, res.stderr
    kinds = {lu["layer"]: lu["kind"] for lu in res.json()["layers"] if lu["role"] == "obstacles"}
    assert kinds == {"Regal": "shelf", "Wände": "wall", "Stütze": "column", "A-Säulen": "column", "WAENDE": "wall"}
    assert res.json()["obstacles"]["by_kind"] == {"shelf": 1, "wall": 2, "column": 2}
