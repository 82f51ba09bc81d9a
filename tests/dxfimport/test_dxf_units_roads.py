"""Units ($INSUNITS, --units), --origin, road snapping, off-lattice warnings, corridor widths, repeats."""

from __future__ import annotations

import shapely
from helpers_dxf import import_to, new_doc, obstacles_of, run, save, with_road

from reflectorcli.model.topology import load_map


def _mm_plan(tmp_path):
    doc = new_doc(units=4)
    msp = doc.modelspace()
    with_road(msp, scale=1000)
    msp.add_lwpolyline([(1000, 1000), (9000, 1000), (9000, 2000), (1000, 2000)], close=True,
                       dxfattribs={"layer": "RACKS"})
    msp.add_circle((5000, -1200), 200, dxfattribs={"layer": "COLUMNS"})
    return save(doc, tmp_path)


def test_mm_drawing_is_scaled_to_metres(tmp_path):
    res, out = import_to(tmp_path, _mm_plan(tmp_path))
    assert res.exit_code == 0, res.stderr
    assert res.json()["units"] == "mm" and res.json()["scale_m"] == 0.001
    obs = obstacles_of(out)
    assert obs["shelf-1"][1].equals(shapely.box(1, 1, 9, 2))
    from helpers_dxf import hausdorff_to_circle
    assert hausdorff_to_circle(obs["column-1"][1], 5, -1.2, 0.2) <= 0.01
    assert load_map(out).roads[0].points == ((0, 0), (10, 0))
    assert "Drawing units: mm (1 unit = 0.001 m)" in out.read_text()


def test_units_option_overrides_insunits(tmp_path):
    doc = new_doc(units=6)  # says metres, drawn in centimetres
    msp = doc.modelspace()
    with_road(msp, scale=100)
    msp.add_lwpolyline([(100, 100), (900, 100), (900, 200), (100, 200)], close=True, dxfattribs={"layer": "RACKS"})
    res, out = import_to(tmp_path, save(doc, tmp_path), "--units", "cm")
    assert res.exit_code == 0, res.stderr
    assert obstacles_of(out)["shelf-1"][1].equals(shapely.box(1, 1, 9, 2))


def test_unitless_drawing_is_read_as_metres_with_a_note(tmp_path):
    doc = new_doc(units=0)
    with_road(doc.modelspace())
    res, _out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 0
    assert any("$INSUNITS 0" in n["message"] and n["handle"] is None for n in res.json()["notes"])


def test_inches(tmp_path):
    doc = new_doc(units=1)
    msp = doc.modelspace()
    msp.add_line((0, 0), (10 / 0.0254, 0), dxfattribs={"layer": "ROADS"})
    res, out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 0, res.stderr
    assert load_map(out).roads[0].points == ((0, 0), (10, 0))


def test_origin_shifts_the_drawing(tmp_path):
    doc = new_doc(units=4)
    msp = doc.modelspace()
    msp.add_line((512000, 84000), (522000, 84000), dxfattribs={"layer": "ROADS"})
    msp.add_lwpolyline([(513000, 85000), (521000, 85000), (521000, 86000), (513000, 86000)], close=True,
                       dxfattribs={"layer": "RACKS"})
    res, out = import_to(tmp_path, save(doc, tmp_path), "--origin", "512000,84000")
    assert res.exit_code == 0, res.stderr
    assert load_map(out).roads[0].points == ((0, 0), (10, 0))
    assert obstacles_of(out)["shelf-1"][1].equals(shapely.box(1, 1, 9, 2))
    assert "drawing point (512000, 84000) is the map's (0, 0)" in out.read_text()


def test_bad_origin_and_units_are_usage_errors(tmp_path):
    plan = _mm_plan(tmp_path)
    for extra, words in ((("--origin", "12,x"), "--origin must be X,Y"), (("--units", "km"), "--units must be one of"),
                         (("--grid-m", "0"), "--grid-m must be a positive")):
        res = run("import-dxf", plan, "-o", tmp_path / "m.yaml", "--grid-m", "1", *extra)
        assert res.exit_code == 2 and words in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_road_within_1cm_is_snapped_with_a_note(tmp_path):
    doc = new_doc(units=4)
    msp = doc.modelspace()
    line = msp.add_line((0, 3004), (29998, 3004), dxfattribs={"layer": "ROADS"})
    res, out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 0, res.stderr
    assert load_map(out).roads[0].points == ((0, 3), (30, 3))
    assert res.json()["roads"]["snapped"] == 1
    (note,) = [n for n in res.json()["notes"] if n["handle"] is not None]
    assert note["handle"] == line.dxf.handle and note["layer"] == "ROADS" and "4.5 mm" in note["message"]
    assert "snapped to the lattice by up to 4.5 mm" in out.read_text()


def test_road_off_the_lattice_is_left_out_with_a_located_warning(tmp_path):
    doc = new_doc(units=4)
    msp = doc.modelspace()
    with_road(msp, scale=1000)
    off = msp.add_line((0, 3200), (30000, 3200), dxfattribs={"layer": "ROADS"})
    plan = save(doc, tmp_path)
    res = run("import-dxf", plan, "-o", tmp_path / "m.yaml", "--grid-m", "1")
    assert res.exit_code == 1
    h = off.dxf.handle
    assert (f"plan.dxf:handle {h}: layer ROADS: LINE {h}: corner (0, 3.2) is 20 cm off the lattice (grid 1 m), "
            "more than the 1 cm a road is snapped by; left out") in res.stderr
    assert "hint: nearest lattice point is (0, 3)" in res.stderr
    assert len(load_map(tmp_path / "m.yaml").roads) == 1
    res, _out = import_to(tmp_path, plan)
    (lo,) = res.json()["left_out"]
    assert lo["handle"] == h and lo["layer"] == "ROADS" and "off the lattice" in lo["reason"]


def test_diagonal_road_and_arc_on_roads_are_left_out(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    with_road(msp)
    msp.add_lwpolyline([(0, 0), (5, 5)], dxfattribs={"layer": "ROADS"})
    msp.add_arc((0, 0), 5, 0, 90, dxfattribs={"layer": "ROADS"})
    res, _out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 1
    reasons = sorted(lo["reason"] for lo in res.json()["left_out"])
    assert "ARC is not a road centre line" in reasons[0]
    assert "diagonal" in reasons[1]


def test_l_shaped_polyline_road(tmp_path):
    doc = new_doc()
    doc.modelspace().add_lwpolyline([(0, 0), (10, 0), (10, 6)], dxfattribs={"layer": "ROADS"})
    res, out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 0, res.stderr
    assert load_map(out).roads[0].points == ((0, 0), (10, 0), (10, 6))


def test_half_metre_grid(tmp_path):
    doc = new_doc()
    doc.modelspace().add_line((0, 2.5), (7.5, 2.5), dxfattribs={"layer": "ROADS"})
    res, out = import_to(tmp_path, save(doc, tmp_path), grid="0.5")
    assert res.exit_code == 0, res.stderr
    assert len(load_map(out).nodes) == 16


def test_corridor_outlines_give_the_road_width(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    msp.add_line((0, 0), (10, 0), dxfattribs={"layer": "ROADS"})
    msp.add_lwpolyline([(0, -0.6), (10, -0.6), (10, 0.6), (0, 0.6)], close=True, dxfattribs={"layer": "ROADS"})
    msp.add_line((0, 0), (0, 6), dxfattribs={"layer": "ROADS"})
    msp.add_lwpolyline([(-0.5, 0), (0.5, 0), (0.5, 6), (-0.5, 6)], close=True, dxfattribs={"layer": "ROADS"})
    msp.add_lwpolyline([(3, 3), (4, 3), (4, 4), (3, 4)], close=True, dxfattribs={"layer": "ROADS"})  # no road
    res, out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 1
    topo = load_map(out)
    widths = {r.id: r.width for r in topo.roads}
    assert sorted(widths.values()) == [1.0, 1.2]
    (lo,) = res.json()["left_out"]
    assert "not centred on a road centre line" in lo["reason"]
    res, out = import_to(tmp_path, save(doc, tmp_path), "--road-width-m", "0.8")
    assert load_map(out).road_width == 0.8


def test_racks_at_a_constant_step_become_one_repeat(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    with_road(msp)
    for k in range(6):
        msp.add_lwpolyline([(1, 1 + 3 * k), (9, 1 + 3 * k), (9, 2 + 3 * k), (1, 2 + 3 * k)], close=True,
                           dxfattribs={"layer": "RACKS"})
    msp.add_lwpolyline([(1, 30), (9, 30), (9, 31), (1, 31)], close=True, dxfattribs={"layer": "RACKS"})  # off step
    res, out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 0, res.stderr
    text = out.read_text()
    assert "{id: shelf-1, kind: shelf, rect: [1, 1, 9, 2], repeat: {count: 6, step: [0, 3]}}" in text
    assert "6 entities: LWPOLYLINE" in text
    obs = obstacles_of(out)
    assert len(obs) == 7 and obs["shelf-1.5"][1].equals(shapely.box(1, 16, 9, 17))
    res, out = import_to(tmp_path, save(doc, tmp_path), "--no-repeat")
    assert "repeat" not in out.read_text().split("obstacles:")[1] and len(obstacles_of(out)) == 7


def test_columns_repeated_as_circles_keep_their_shape(tmp_path):
    doc = new_doc(units=4)
    msp = doc.modelspace()
    with_road(msp, scale=1000)
    for k in range(5):
        msp.add_circle((2000 + 1700 * k, -1300), 250, dxfattribs={"layer": "COLUMNS"})
    res, out = import_to(tmp_path, save(doc, tmp_path))
    assert res.exit_code == 0, res.stderr
    assert "repeat: {count: 5, step: [1.7, 0]}" in out.read_text()
    from helpers_dxf import hausdorff_to_circle
    for k in range(5):
        poly = obstacles_of(out)["column-1" + (f".{k}" if k else "")][1]
        assert hausdorff_to_circle(poly, 2 + 1.7 * k, -1.3, 0.25) <= 0.01


def test_binary_dxf(tmp_path):
    doc = new_doc(units=4)
    msp = doc.modelspace()
    with_road(msp, scale=1000)
    msp.add_lwpolyline([(1000, 1000), (9000, 1000), (9000, 2000), (1000, 2000)], close=True,
                       dxfattribs={"layer": "RACKS"})
    plan = tmp_path / "plan.dxf"
    doc.saveas(plan, fmt="bin")
    assert plan.read_bytes().startswith(b"AutoCAD Binary DXF")
    res, out = import_to(tmp_path, plan)
    assert res.exit_code == 0, res.stderr
    assert obstacles_of(out)["shelf-1"][1].equals(shapely.box(1, 1, 9, 2))
