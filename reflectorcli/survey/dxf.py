"""The survey drawing as DXF (ezdxf) for the CAD tools layout engineers use.

Drawing units are metres (``$INSUNITS`` 6), the map frame as is (x right, y up), DXF R2013.

Layers
    ``ROADS``        corridor outlines (closed polylines) and centre lines of every road
    ``OBSTACLES``    obstacle outlines (closed polylines), kind and id in the entity's XDATA
    ``REFLECTORS``   one CIRCLE per reflector at its true diameter, centre = map position; the
                     reflector id and walking-order seq are in XDATA (application ``REFLECTORCLI``)
    ``IDS``          one TEXT per reflector: its id, beside the circle
    ``CALIBRATION``  a square and a POINT at every calibration node
    ``REFERENCES``   a POINT and a TEXT for every reference point (map references, named nodes)

Deterministic bytes
    ezdxf stamps creation and update dates and random GUIDs into the header on save. The
    writer switches on ezdxf's own ``write_fixed_meta_data_for_testing`` option for the save
    (fixed dates 2000-01-01, constant GUIDs and a constant ``$ezdxf`` marker, see
    ``ezdxf.document.Drawing._update_metadata``) and restores the option afterwards. Handles
    are assigned in creation order, which is the order this module adds entities in.
"""

from __future__ import annotations

import io
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from reflectorcli.survey.plan import SurveyPlan

if TYPE_CHECKING:
    import ezdxf.document

__all__ = ["DXF_LAYERS", "XDATA_APPID", "survey_dxf"]

#: Layer name -> ACI colour.
DXF_LAYERS = {"ROADS": 5, "OBSTACLES": 8, "REFLECTORS": 1, "IDS": 7, "CALIBRATION": 3, "REFERENCES": 4}
#: Registered application id of this tool's XDATA.
XDATA_APPID = "REFLECTORCLI"
_OPTION_LOCK = threading.Lock()


@contextmanager
def _fixed_metadata() -> Iterator[None]:
    """ezdxf's process-wide option for fixed header dates and GUIDs, set for one save only."""
    import ezdxf

    with _OPTION_LOCK:
        before = ezdxf.options.write_fixed_meta_data_for_testing
        ezdxf.options.write_fixed_meta_data_for_testing = True
        try:
            yield
        finally:
            ezdxf.options.write_fixed_meta_data_for_testing = before


def survey_dxf(plan: SurveyPlan) -> bytes:
    """The DXF file as bytes (ASCII DXF, UTF-8)."""

    # the option must be on from the start: ezdxf.new() stamps a creation marker too
    with _fixed_metadata():
        doc = _build(plan)
        _fix_class_order(doc)
        stream = io.StringIO()
        doc.write(stream)
    return stream.getvalue().encode("utf-8")


def _fix_class_order(doc: "ezdxf.document.Drawing") -> None:
    """Register the CLASSES section's entries in a fixed order before saving.

    On save ezdxf adds a class per entity type in use, iterating a ``set`` of type names: the
    order (and so the file's bytes) changed with Python's string hash seed from run to run.
    Registering them here, sorted, first leaves nothing for the save to add.
    """
    from ezdxf.sections.classes import REQ_R2004, REQUIRED_CLASSES

    for name in REQUIRED_CLASSES.get(doc.dxfversion, REQ_R2004):
        doc.classes.add_class(name)
    for dxftype in sorted(doc.entitydb.dxf_types_in_use()):
        doc.classes.add_class(dxftype)


def _build(plan: SurveyPlan) -> "ezdxf.document.Drawing":
    import ezdxf

    topo = plan.topo
    layout = plan.layout
    spacing = topo.lattice.spacing
    doc = ezdxf.new("R2013", setup=False, units=6)
    doc.header["$MEASUREMENT"] = 1
    doc.appids.add(XDATA_APPID)
    for name, colour in DXF_LAYERS.items():
        doc.layers.add(name, color=colour)
    msp = doc.modelspace()

    for seg in topo.segments:
        x0, y0, x1, y1 = seg.corridor().bounds
        msp.add_lwpolyline([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], close=True,
                           dxfattribs={"layer": "ROADS"})
    for road in topo.roads:
        line = msp.add_lwpolyline(list(road.points), dxfattribs={"layer": "ROADS", "linetype": "Continuous"})
        line.set_xdata(XDATA_APPID, [(1000, "road"), (1000, road.id)])
    for ob in topo.obstacles:
        pl = msp.add_lwpolyline(list(ob.polygon.exterior.coords)[:-1], close=True,
                                dxfattribs={"layer": "OBSTACLES"})
        pl.set_xdata(XDATA_APPID, [(1000, ob.kind), (1000, ob.id)])

    radius = layout.diameter / 2
    text_h = 0.1 * spacing
    off = max(0.12 * spacing, 2.5 * radius)
    xy = plan.xy.tolist()
    for row, (x, y) in enumerate(xy):
        k = int(plan.order[row])
        rid = layout.ids[k]
        c = msp.add_circle((x, y), radius, dxfattribs={"layer": "REFLECTORS"})
        c.set_xdata(XDATA_APPID, [(1000, rid), (1071, row + 1)])
        msp.add_text(rid, height=text_h, dxfattribs={"layer": "IDS", "insert": (x + off, y + off)})

    half = 0.15 * spacing
    for nid in layout.calibration_nodes:
        if nid not in topo.node_index:
            continue
        n = topo.node(nid)
        msp.add_lwpolyline([(n.x - half, n.y - half), (n.x + half, n.y - half), (n.x + half, n.y + half),
                            (n.x - half, n.y + half)], close=True, dxfattribs={"layer": "CALIBRATION"})
        p = msp.add_point((n.x, n.y), dxfattribs={"layer": "CALIBRATION"})
        p.set_xdata(XDATA_APPID, [(1000, nid)])
    for rp in plan.refs:
        p = msp.add_point((rp.x, rp.y), dxfattribs={"layer": "REFERENCES"})
        p.set_xdata(XDATA_APPID, [(1000, rp.kind), (1000, rp.id)])
        msp.add_text(rp.id, height=1.5 * text_h,
                     dxfattribs={"layer": "REFERENCES", "insert": (rp.x + 0.25 * spacing, rp.y - 0.1 * spacing)})

    x0, y0, x1, y1 = plan.bounds(margin=1.0)
    doc.header["$EXTMIN"] = (x0, y0, 0.0)
    doc.header["$EXTMAX"] = (x1, y1, 0.0)
    return doc
