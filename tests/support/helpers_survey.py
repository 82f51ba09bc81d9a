"""Test helpers moved out of test_survey_readback.py (a plain module, imported by tests)."""

from __future__ import annotations
import csv
import io
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import shapely


SVG_NS = "{http://www.w3.org/2000/svg}"


XHTML_NS = "{http://www.w3.org/1999/xhtml}"


def read_csv_sheet(data: bytes) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(data.decode("utf-8"), newline="")))


def read_imk_sheet(data: bytes) -> list[tuple[int, ...]]:
    """The way SICK's sick_scan_xd reads an imk file: skip '#' and 'globID' lines, >= 7 ints."""
    out = []
    for line in data.decode("ascii").splitlines():
        if not line.strip() or line.startswith("#") or line.startswith("globID"):
            continue
        fields = line.split()
        assert len(fields) >= 7, line
        out.append(tuple(int(f) for f in fields))
    return out


def read_svg_sheet(data: bytes) -> dict[str, Any]:
    """Reflector circles (id -> (x, y, r) in map metres), id labels, and the furniture present."""
    root = ET.fromstring(data)
    geometry = next(g for g in root.iter(f"{SVG_NS}g") if g.get("id", "").endswith("geometry"))
    m = [float(v) for v in geometry.get("transform", "")[len("matrix("):-1].split()]
    assert m[0] == -m[3] and m[1] == m[2] == 0, "geometry group must be a pure scale with y flipped"
    circles = {}
    for c in geometry.iter(f"{SVG_NS}circle"):
        if "refl" in (c.get("class") or "").split():
            rid = c.get("data-id")
            assert rid not in circles, f"reflector {rid} drawn twice"
            circles[rid] = (float(c.get("cx")), float(c.get("cy")), float(c.get("r")))
    labels = [t.text for g in root.iter(f"{SVG_NS}g") if g.get("id") == "ids"
              for t in g.iter(f"{SVG_NS}text")]
    dims = [ln for g in root.iter(f"{SVG_NS}g") if g.get("id") == "dimensions"
            for ln in g.iter(f"{SVG_NS}line")]
    ids = {g.get("id") for g in root.iter(f"{SVG_NS}g")}
    return {"root": root, "circles": circles, "labels": labels, "dimensions": dims, "group_ids": ids}


def read_html_sheet(data: bytes) -> dict[str, Any]:
    """Zone sections and their table rows (id -> cells), parsed strictly as XML."""
    text = data.decode("utf-8")
    assert text.startswith("<!DOCTYPE html>")
    root = ET.fromstring(data)
    sections = [s for s in root.iter(f"{XHTML_NS}section") if s.get("class") == "zone"]
    zones = []
    for s in sections:
        table = next(t for t in s.iter(f"{XHTML_NS}table") if t.get("class") == "reflectors")
        header = [th.text for th in table.iter(f"{XHTML_NS}th")]
        rows = {}
        for tr in table.find(f"{XHTML_NS}tbody"):
            cells = ["".join(td.itertext()) for td in tr]
            rows[tr.get("data-id")] = dict(zip(header, cells))
        svgs = list(s.iter(f"{SVG_NS}svg"))
        zones.append({"name": s.get("data-zone"), "rows": rows, "svgs": svgs})
    return {"root": root, "zones": zones, "text": text}


def read_dxf_sheet(path: Path) -> dict[str, Any]:
    import ezdxf

    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    circles = {}
    for c in msp.query('CIRCLE[layer=="REFLECTORS"]'):
        tags = c.get_xdata("REFLECTORCLI")
        rid, seq = tags[0].value, tags[1].value
        assert rid not in circles
        circles[rid] = (c.dxf.center.x, c.dxf.center.y, c.dxf.radius, seq)
    return {
        "doc": doc,
        "layers": {layer.dxf.name for layer in doc.layers},
        "circles": circles,
        "ids": [t.dxf.text for t in msp.query('TEXT[layer=="IDS"]')],
        "calibration": [p.get_xdata("REFLECTORCLI")[0].value for p in msp.query('POINT[layer=="CALIBRATION"]')],
        "roads": len(msp.query('LWPOLYLINE[layer=="ROADS"]')),
        "obstacles": len(msp.query('LWPOLYLINE[layer=="OBSTACLES"]')),
        "units": doc.header["$INSUNITS"],
    }


def dxf_entity_dump(path: Path) -> str:
    """A stable text listing of a DXF's model space (for golden files that do not depend on the
    exact bytes ezdxf writes for its header and tables)."""
    import ezdxf

    doc = ezdxf.readfile(path)
    lines = [f"layers {sorted(layer.dxf.name for layer in doc.layers)}", f"units {doc.header['$INSUNITS']}"]

    def r(v: float) -> str:
        return f"{v:.6f}"

    for e in doc.modelspace():
        kind, layer = e.dxftype(), e.dxf.layer
        xd = ""
        if e.has_xdata("REFLECTORCLI"):
            xd = " xdata=" + "|".join(str(t.value) for t in e.get_xdata("REFLECTORCLI"))
        if kind == "CIRCLE":
            geo = f"{r(e.dxf.center.x)},{r(e.dxf.center.y)} r={r(e.dxf.radius)}"
        elif kind == "TEXT":
            geo = f"{r(e.dxf.insert.x)},{r(e.dxf.insert.y)} h={r(e.dxf.height)} {e.dxf.text!r}"
        elif kind == "POINT":
            geo = f"{r(e.dxf.location.x)},{r(e.dxf.location.y)}"
        elif kind == "LWPOLYLINE":
            geo = ("closed " if e.closed else "") + " ".join(f"{r(x)},{r(y)}" for x, y in e.get_points("xy"))
        else:
            geo = "?"
        lines.append(f"{kind} {layer} {geo}{xd}")
    return "\n".join(lines) + "\n"


def crosses(lines, obstacles) -> np.ndarray:
    """Whether each line meets the interior of an obstacle (touching an edge does not count)."""
    if not obstacles:
        return np.zeros(len(lines), dtype=bool)
    tree = shapely.STRtree(obstacles)
    li, oi = tree.query(lines, predicate="intersects")
    hit = shapely.relate_pattern(lines[li], np.asarray(obstacles, dtype=object)[oi], "T********")
    out = np.zeros(len(lines), dtype=bool)
    out[li[hit]] = True
    return out


def assert_ties_measurable(topo, plan) -> None:
    """No tie crosses an obstacle, none is longer than max_tie, each distance is its length."""
    segs, dist = [], []
    for row in range(len(plan)):
        x, y = plan.xy[row]
        for rp, d in plan.ties(row):
            segs.append(((rp.x, rp.y), (x, y)))
            dist.append(d)
            if rp.kind == "reflector":
                assert rp.seq - 1 < row, "a reflector tie goes to one mounted earlier"
    if not segs:
        return
    lines = shapely.linestrings(np.array(segs, dtype=float))
    length = shapely.length(lines)
    np.testing.assert_allclose(length, dist, atol=1e-9)
    assert (length <= plan.max_tie + 1e-9).all(), f"a tie of {length.max():.3f} m > {plan.max_tie} m"
    bad = np.flatnonzero(crosses(lines, [o.polygon for o in topo.obstacles]))
    assert not len(bad), f"{len(bad)} ties cross an obstacle, e.g. {segs[bad[0]]}"
