"""Properties: a rectangle drawn anywhere, in any unit, with any origin, comes back as that rectangle."""

from __future__ import annotations

import tempfile
from pathlib import Path

import shapely
from helpers_dxf import import_to, new_doc, obstacles_of, save
from hypothesis import given, settings
from hypothesis import strategies as st

from reflectorcli.model.topology import load_map

UNITS = {4: 1000.0, 5: 100.0, 6: 1.0}  # $INSUNITS -> drawing units per metre
mm = st.integers(min_value=-50_000, max_value=50_000).map(lambda v: v / 1000)  # metres, to the millimetre


@settings(max_examples=25, deadline=None)
@given(units=st.sampled_from(sorted(UNITS)), x0=mm, y0=mm, w=st.integers(10, 20_000), h=st.integers(10, 5_000),
       ox=st.integers(-1_000, 1_000), oy=st.integers(-1_000, 1_000), reverse=st.booleans())
def test_rectangle_comes_back(units, x0, y0, w, h, ox, oy, reverse):
    k = UNITS[units]
    x1, y1 = x0 + w / 1000, y0 + h / 1000
    doc = new_doc(units=units)
    msp = doc.modelspace()
    # the road from the origin point: (ox, oy) metres in the drawing, (0, 0) in the map
    msp.add_line((ox * k, oy * k), ((ox + 10) * k, oy * k), dxfattribs={"layer": "ROADS"})
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    if reverse:
        corners.reverse()
    msp.add_lwpolyline([(x * k, y * k) for x, y in corners], close=True, dxfattribs={"layer": "RACKS"})
    with tempfile.TemporaryDirectory() as tmp:
        res, out = import_to(Path(tmp), save(doc, Path(tmp)), "--origin", f"{ox * k:g},{oy * k:g}")
        assert res.exit_code == 0, res.stderr
        (kind, poly), = obstacles_of(out).values()
        assert kind == "shelf"
        expected = shapely.box(x0 - ox, y0 - oy, x1 - ox, y1 - oy)
        assert shapely.hausdorff_distance(poly, expected) < 1e-6
        assert load_map(out).roads[0].points == ((0, 0), (10, 0))
