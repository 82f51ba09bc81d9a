"""Each DXF entity type on each kind of layer: what it becomes in the map, or why it is left out."""

from __future__ import annotations

import math

import pytest
import shapely
from helpers_dxf import hausdorff_to_circle, import_to, new_doc, obstacles_of, save, with_road


def _one(tmp_path, build, *extra):
    doc = new_doc()
    msp = doc.modelspace()
    with_road(msp)
    build(doc, msp)
    res, out = import_to(tmp_path, save(doc, tmp_path), *extra)
    return res, out


def test_closed_lwpolyline_rectangle_is_a_rect(tmp_path):
    res, out = _one(tmp_path, lambda d, m: m.add_lwpolyline([(1, 1), (9, 1), (9, 2), (1, 2)], close=True,
                                                             dxfattribs={"layer": "RACKS"}))
    assert res.exit_code == 0, res.stderr
    text = out.read_text()
    assert "{id: shelf-1, kind: shelf, rect: [1, 1, 9, 2]}  # LWPOLYLINE" in text
    (kind, poly), = obstacles_of(out).values()
    assert kind == "shelf" and poly.equals(shapely.box(1, 1, 9, 2))


def test_rotated_closed_lwpolyline_is_a_polygon(tmp_path):
    pts = [(2, 2), (4, 3), (3.5, 4), (1.5, 3)]
    res, out = _one(tmp_path, lambda d, m: m.add_lwpolyline(pts, close=True, dxfattribs={"layer": "WALLS"}))
    assert res.exit_code == 0, res.stderr
    (kind, poly), = obstacles_of(out).values()
    assert kind == "wall" and poly.equals(shapely.Polygon(pts))
    assert "polygon: [" in out.read_text()


def test_open_lwpolyline_on_an_obstacle_layer_is_left_out(tmp_path):
    def build(d, m):
        m.add_lwpolyline([(1, 1), (9, 1), (9, 2)], dxfattribs={"layer": "RACKS"})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 1
    (lo,) = res.json()["left_out"]
    assert lo["layer"] == "RACKS" and lo["type"] == "LWPOLYLINE" and "open polyline" in lo["reason"]
    assert "(1, 1)" in lo["reason"] and "(9, 2)" in lo["reason"]
    assert obstacles_of(out) == {}  # the map is written without it


def test_open_polyline_message_names_handle_and_layer(tmp_path):
    doc = new_doc()
    msp = doc.modelspace()
    with_road(msp)
    pl = msp.add_lwpolyline([(1, 1), (9, 1), (9, 2)], dxfattribs={"layer": "RACKS"})
    from helpers_dxf import run
    res = run("import-dxf", save(doc, tmp_path), "-o", tmp_path / "m.yaml", "--grid-m", "1")
    assert res.exit_code == 1
    assert f"plan.dxf:handle {pl.dxf.handle}: layer RACKS: LWPOLYLINE {pl.dxf.handle}: an open polyline" in res.stderr
    assert "hint: close the outline" in res.stderr
    assert "Traceback" not in res.stderr


def test_closed_polyline_2d(tmp_path):
    res, out = _one(tmp_path, lambda d, m: m.add_polyline2d([(1, 1), (3, 1), (3, 2), (1, 2)], close=True,
                                                             dxfattribs={"layer": "RACKS"}))
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    assert poly.equals(shapely.box(1, 1, 3, 2))


def test_polyline_with_a_bulge_is_within_1cm_of_its_arc(tmp_path):
    # a 2 x 1 rectangle whose top edge bulges into a half circle of radius 1 about (2, 2)
    pts = [(1, 1, 0), (3, 1, 0), (3, 2, 1.0), (1, 2, 0)]
    res, out = _one(tmp_path, lambda d, m: m.add_lwpolyline(pts, format="xyb", close=True,
                                                             dxfattribs={"layer": "RACKS"}))
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    exact = shapely.box(1, 1, 3, 2).union(shapely.Point(2, 2).buffer(1, quad_segs=512))
    assert shapely.hausdorff_distance(poly, exact, densify=0.01) <= 0.01


@pytest.mark.parametrize("r", [0.05, 0.2, 1.5])
def test_circle_becomes_a_polygon_within_1cm(tmp_path, r):
    res, out = _one(tmp_path, lambda d, m: m.add_circle((5, 4), r, dxfattribs={"layer": "COLUMNS"}))
    assert res.exit_code == 0, res.stderr
    (kind, poly), = obstacles_of(out).values()
    assert kind == "column"
    assert hausdorff_to_circle(poly, 5, 4, r) <= 0.01
    assert "(circle)" in out.read_text()


def test_two_arcs_make_a_closed_outline(tmp_path):
    def build(d, m):
        m.add_arc((5, 4), 0.3, 0, 180, dxfattribs={"layer": "COLUMNS"})
        m.add_arc((5, 4), 0.3, 180, 360, dxfattribs={"layer": "COLUMNS"})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    assert hausdorff_to_circle(poly, 5, 4, 0.3) <= 0.01
    assert "outline of 2 pieces" in out.read_text()


def test_lone_arc_is_left_out(tmp_path):
    res, _out = _one(tmp_path, lambda d, m: m.add_arc((5, 4), 0.3, 0, 90, dxfattribs={"layer": "COLUMNS"}))
    assert res.exit_code == 1
    (lo,) = res.json()["left_out"]
    assert lo["type"] == "ARC" and "lone arc" in lo["reason"]


def test_four_lines_meeting_make_an_outline_and_a_lone_line_is_left_out(tmp_path):
    def build(d, m):
        corners = [(1, 1), (5, 1), (5, 1.2), (1, 1.2)]
        for a, b in zip(corners, corners[1:] + corners[:1]):
            m.add_line(a, b, dxfattribs={"layer": "WALLS"})
        m.add_line((1, 5), (5, 5), dxfattribs={"layer": "WALLS"})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 1
    (_k, poly), = obstacles_of(out).values()
    assert poly.equals(shapely.box(1, 1, 5, 1.2))
    (lo,) = res.json()["left_out"]
    assert lo["type"] == "LINE" and "lone line" in lo["reason"]


def test_wide_open_polyline_is_a_wall_of_its_width(tmp_path):
    def build(d, m):
        pl = m.add_lwpolyline([(0, 5), (10, 5)], dxfattribs={"layer": "WALLS"})
        pl.dxf.const_width = 0.2
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    assert poly.equals(shapely.box(0, 4.9, 10, 5.1))


def test_hatch_outer_boundary_only(tmp_path):
    def build(d, m):
        h = m.add_hatch(dxfattribs={"layer": "RACKS"})
        h.paths.add_polyline_path([(1, 1), (9, 1), (9, 3), (1, 3)], is_closed=True, flags=1)
        h.paths.add_polyline_path([(2, 1.5), (3, 1.5), (3, 2.5), (2, 2.5)], is_closed=True, flags=0)  # a hole
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    assert poly.equals(shapely.box(1, 1, 9, 3))
    assert "HATCH" in out.read_text()


def test_hatch_with_edge_path_arcs(tmp_path):
    def build(d, m):
        h = m.add_hatch(dxfattribs={"layer": "COLUMNS"})
        ep = h.paths.add_edge_path()
        ep.add_arc((5, 4), 0.25, 0, 360)
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    assert hausdorff_to_circle(poly, 5, 4, 0.25) <= 0.01


def test_hatch_with_two_islands_gives_two_obstacles(tmp_path):
    def build(d, m):
        h = m.add_hatch(dxfattribs={"layer": "RACKS"})
        h.paths.add_polyline_path([(1, 1), (4, 1), (4, 2), (1, 2)], is_closed=True)
        h.paths.add_polyline_path([(6, 1), (9, 1), (9, 2), (6, 2)], is_closed=True)
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    assert sorted(p.bounds for _k, p in obstacles_of(out).values()) == [(1, 1, 4, 2), (6, 1, 9, 2)]


def test_outline_and_hatch_of_one_rack_are_one_obstacle(tmp_path):
    def build(d, m):
        m.add_lwpolyline([(1, 1), (9, 1), (9, 2), (1, 2)], close=True, dxfattribs={"layer": "RACKS"})
        h = m.add_hatch(dxfattribs={"layer": "RACKS"})
        h.paths.add_polyline_path([(1, 1), (9, 1), (9, 2), (1, 2)], is_closed=True)
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    assert len(obstacles_of(out)) == 1
    assert "LWPOLYLINE" in out.read_text() and "HATCH" in out.read_text()


def test_solid_vertex_order(tmp_path):
    # SOLID stores its corners zig-zag (0, 1, 3, 2): the outline must still be the rectangle
    res, out = _one(tmp_path, lambda d, m: m.add_solid([(1, 1), (3, 1), (1, 2), (3, 2)],
                                                        dxfattribs={"layer": "WALLS"}))
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    assert poly.equals(shapely.box(1, 1, 3, 2))


def test_triangular_solid(tmp_path):
    res, out = _one(tmp_path, lambda d, m: m.add_solid([(1, 1), (3, 1), (2, 2)], dxfattribs={"layer": "WALLS"}))
    assert res.exit_code == 0, res.stderr
    (_k, poly), = obstacles_of(out).values()
    assert math.isclose(poly.area, 1.0)


def test_insert_parts_on_layer_0_take_the_insert_layer(tmp_path):
    def build(d, m):
        blk = d.blocks.new("COL")
        blk.add_circle((0, 0), 0.2, dxfattribs={"layer": "0"})
        blk.add_lwpolyline([(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)], close=True,
                           dxfattribs={"layer": "WALLS"})  # own layer: stays a wall
        m.add_blockref("COL", (5, 4), dxfattribs={"layer": "COLUMNS", "rotation": 90, "xscale": 2, "yscale": 2})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    kinds = sorted(obstacles_of(out).values(), key=lambda kp: kp[0])
    assert [k for k, _p in kinds] == ["column", "wall"]
    assert hausdorff_to_circle(kinds[0][1], 5, 4, 0.4) <= 0.01
    assert kinds[1][1].equals(shapely.box(4, 3, 6, 5))
    assert "in block COL of INSERT" in out.read_text()


def test_nested_blocks_and_minsert(tmp_path):
    def build(d, m):
        inner = d.blocks.new("POST")
        inner.add_lwpolyline([(0, 0), (0.2, 0), (0.2, 0.2), (0, 0.2)], close=True, dxfattribs={"layer": "0"})
        outer = d.blocks.new("PAIR")
        outer.add_blockref("POST", (0, 0), dxfattribs={"layer": "0"})
        outer.add_blockref("POST", (1, 0), dxfattribs={"layer": "0"})
        ref = m.add_blockref("PAIR", (2, 3), dxfattribs={"layer": "COLUMNS"})
        ref.grid(size=(1, 3), spacing=(0, 2))  # MINSERT: 3 columns of pairs, 2 m apart
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    obs = obstacles_of(out)
    assert len(obs) == 6
    assert sorted(p.bounds[:2] for _k, p in obs.values()) == [(2, 3), (3, 3), (4, 3), (5, 3), (6, 3), (7, 3)]


def test_point_marks_a_reference_and_a_text_names_it(tmp_path):
    def build(d, m):
        m.add_point((-1, -1), dxfattribs={"layer": "REFERENCES"})
        m.add_text("COL A1", height=0.2, dxfattribs={"layer": "REFERENCES", "insert": (-0.8, -0.9)})
        m.add_point((11, -1), dxfattribs={"layer": "REFERENCES"})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    text = out.read_text()
    assert "{id: COL-A1, at: [-1, -1]}  # POINT" in text
    assert "{id: ref-1, at: [11, -1]}" in text


def test_insert_on_references_layer_is_one_mark_named_by_its_attribute(tmp_path):
    def build(d, m):
        blk = d.blocks.new("MARK")
        blk.add_line((-0.1, 0), (0.1, 0))
        blk.add_attdef("ID", (0.1, 0.1))
        ref = m.add_blockref("MARK", (3, -2), dxfattribs={"layer": "REFERENCES"})
        ref.add_auto_attribs({"ID": "WALL-7"})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    assert "{id: WALL-7, at: [3, -2]}  # INSERT" in out.read_text()


def test_point_on_an_obstacle_layer_and_a_line_on_references_are_left_out(tmp_path):
    def build(d, m):
        m.add_point((3, 3), dxfattribs={"layer": "COLUMNS"})
        m.add_line((0, 3), (1, 3), dxfattribs={"layer": "REFERENCES"})
    res, _out = _one(tmp_path, build)
    assert res.exit_code == 1
    reasons = {lo["type"]: lo["reason"] for lo in res.json()["left_out"]}
    assert reasons["POINT"] == "a point has no area"
    assert "does not mark a point" in reasons["LINE"]


def test_texts_on_obstacle_layers_are_not_left_out(tmp_path):
    res, _out = _one(tmp_path, lambda d, m: m.add_text("RACK 1", dxfattribs={"layer": "RACKS"}))
    assert res.exit_code == 0, res.stderr
    assert res.json()["ignored"] == {"TEXT": 1}


def test_self_crossing_outline_is_left_out(tmp_path):
    res, _out = _one(tmp_path, lambda d, m: m.add_lwpolyline([(1, 1), (3, 2), (3, 1), (1, 2)], close=True,
                                                              dxfattribs={"layer": "RACKS"}))
    assert res.exit_code == 1
    assert "crosses itself" in res.json()["left_out"][0]["reason"]


def test_entities_on_other_layers_are_counted_not_imported(tmp_path):
    def build(d, m):
        d.layers.add("FURNITURE")
        m.add_circle((3, 3), 1, dxfattribs={"layer": "FURNITURE"})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0
    assert obstacles_of(out) == {}
    assert res.json()["ignored"] == {"layer FURNITURE": 1}


def test_circle_centre_marks_a_reference_and_an_mtext_names_it(tmp_path):
    def build(d, m):
        m.add_circle((4, -2), 0.1, dxfattribs={"layer": "REFERENCES"})
        m.add_mtext("PILLAR 4", dxfattribs={"layer": "REFERENCES", "insert": (4.2, -2.1)})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    assert "{id: PILLAR-4, at: [4, -2]}  # CIRCLE" in out.read_text()
    refs = next(lu for lu in res.json()["layers"] if lu["layer"] == "REFERENCES")
    assert refs["entities"] == refs["imported"] == 2


def test_ids_that_yaml_would_misread_are_quoted(tmp_path):
    def build(d, m):
        for k, label in enumerate(["NO", "123", "null"]):
            m.add_point((2 * k, -2), dxfattribs={"layer": "REFERENCES"})
            m.add_text(label, dxfattribs={"layer": "REFERENCES", "insert": (2 * k + 0.1, -2)})
    res, out = _one(tmp_path, build)
    assert res.exit_code == 0, res.stderr
    from reflectorcli.model.topology import load_map
    assert sorted(r.id for r in load_map(out).references) == ["123", "NO", "null"]


def test_obstacle_over_a_road_is_named(tmp_path):
    res, out = _one(tmp_path, lambda d, m: m.add_lwpolyline([(2, -0.3), (4, -0.3), (4, 1), (2, 1)], close=True,
                                                             dxfattribs={"layer": "RACKS"}))
    assert res.exit_code == 0
    assert res.json()["road_conflicts"] == [{"obstacle": "shelf-1", "road": "road-1", "overlap_m2": 1.6,
                                             "contains": False, "layer": "RACKS"}]


def test_every_entity_on_an_imported_layer_is_in_the_map_left_out_or_an_annotation(tmp_path):
    def build(d, m):
        blk = d.blocks.new("COL")
        blk.add_circle((0, 0), 0.2)
        blk.add_text("C")
        m.add_blockref("COL", (3, 3), dxfattribs={"layer": "COLUMNS"})
        m.add_lwpolyline([(1, 1), (9, 1), (9, 2), (1, 2)], close=True, dxfattribs={"layer": "RACKS"})
        h = m.add_hatch(dxfattribs={"layer": "RACKS"})
        h.paths.add_polyline_path([(1, 1), (9, 1), (9, 2), (1, 2)], is_closed=True)
        m.add_lwpolyline([(1, 5), (9, 5)], dxfattribs={"layer": "RACKS"})
        m.add_text("rack row 1", dxfattribs={"layer": "RACKS"})
        for a, b in [((0, 6), (2, 6)), ((2, 6), (2, 7)), ((2, 7), (0, 7)), ((0, 7), (0, 6))]:
            m.add_line(a, b, dxfattribs={"layer": "WALLS"})
        m.add_line((0, 3), (10, 3), dxfattribs={"layer": "ROADS"})
        m.add_line((0, 4.5), (10, 4.5), dxfattribs={"layer": "ROADS"})
        m.add_point((-1, -1), dxfattribs={"layer": "REFERENCES"})
        m.add_text("far from any mark", dxfattribs={"layer": "REFERENCES", "insert": (20, 20)})
    res, _out = _one(tmp_path, build)
    assert res.exit_code == 1
    obj = res.json()
    annotations = sum(v for k, v in obj["ignored"].items() if not k.startswith("layer "))
    roled = [lu for lu in obj["layers"] if lu["role"] != "ignored"]
    assert sum(lu["entities"] for lu in roled) == sum(lu["imported"] + lu["left_out"] for lu in roled) + annotations
    assert annotations == 3  # the block's text, the rack label, the lone text on references
    assert len(obj["left_out"]) == 2  # the open polyline, the road off the lattice
