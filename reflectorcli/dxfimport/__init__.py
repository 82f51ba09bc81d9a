"""A map from a DXF floor plan (issue 16): ``reflectorcli import-dxf``.

The pieces, in the order an import runs them:

``reader``    open the file (every failure one located error), walk modelspace, blocks exploded
``options``   layers and their roles, units, origin
``shapes``    entities to closed outlines: rectangles, polygons, curves within 1 cm, hatches,
              solids, outlines drawn as separate lines and arcs
``roads``     centre lines snapped onto the lattice (within 1 cm), corridor widths
``repeats``   racks (and roads) repeated at a constant step -> ``repeat: {count, step}``
``importer``  all of the above -> :class:`DxfImport`; nothing on an imported layer is lost
              silently: it is in the map or in ``left_out`` with handle, layer and reason
``mapyaml``   the YAML text, commented with DXF handles

:func:`write_map` checks the text with the project's own loader
(:func:`reflectorcli.topology.load_map`) before it writes the file atomically.

Example
-------
>>> from reflectorcli.dxfimport import ImportOptions, import_drawing, render_map
>>> imp = import_drawing("maps/small-warehouse.dxf", ImportOptions(grid_m=1.0))
>>> print(render_map(imp).splitlines()[4])
name: small-warehouse
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from ..errors import InputError, Issue
from .importer import DxfInputError, import_drawing
from .mapyaml import render_map
from .model import DxfImport, LayerUse, LeftOut, Note, Outline, RefMark, RoadLine, Source
from .options import KINDS, UNITS, ImportOptions, parse_obstacles, parse_origin

__all__ = [
    "KINDS",
    "UNITS",
    "ImportOptions",
    "parse_obstacles",
    "parse_origin",
    "import_drawing",
    "render_map",
    "check_map_text",
    "write_map",
    "import_json",
    "road_conflicts",
    "DxfImport",
    "DxfInputError",
    "LayerUse",
    "LeftOut",
    "Note",
    "Outline",
    "RefMark",
    "RoadLine",
    "Source",
]


def check_map_text(text: str, target: str | os.PathLike[str]) -> Any:
    """Load ``text`` with the map loader; the :class:`~reflectorcli.topology.Topology`, or InputError.

    Problems are reported against ``target`` (the file about to be written) with the line in ``text``.
    """
    from reflectorcli.model.topology import load_map

    with tempfile.TemporaryDirectory(prefix="reflectorcli-import-") as tmp:
        probe = Path(tmp) / Path(target).name
        probe.write_text(text, encoding="utf-8")
        try:
            return load_map(probe)
        except InputError as exc:
            raise InputError([Issue(str(target), i.line, i.path,
                                    f"the imported map does not load: {i.message} (the file was not written)",
                                    i.hint) for i in exc.issues]) from None


def write_map(imp: DxfImport, path: str | os.PathLike[str]) -> Any:
    """Render ``imp``, check it loads, write it atomically; returns the loaded topology."""
    from reflectorcli.io.files import atomic_write

    text = render_map(imp)
    topo = check_map_text(text, path)
    atomic_write(path, text)
    return topo


def road_conflicts(topo: Any) -> list[tuple[str, str, float]]:
    """(obstacle id, road id, overlap m²) for every obstacle that reaches into a road's corridor.

    The drawing may be right (a rack over a road is a road that cannot be driven), but more often a
    layer, --origin or --units is wrong; either way the layout drops the reflectors there.
    """
    import shapely

    segs = list(topo.segments)
    if not segs or not topo.obstacles:
        return []
    tree = shapely.STRtree(list(topo.corridors))
    out: list[tuple[str, str, float]] = []
    for ob in topo.obstacles:
        hit: dict[str, float] = {}
        for k in tree.query(ob.polygon, predicate="intersects"):
            area = float(ob.polygon.intersection(topo.corridors[int(k)]).area)
            if area > 1e-9:
                road = segs[int(k)].road
                hit[road] = hit.get(road, 0.0) + area
        out += [(ob.id, road, round(a, 6)) for road, a in hit.items()]
    return out


def import_json(imp: DxfImport, output: str | os.PathLike[str] | None) -> dict[str, Any]:
    """The ``import-dxf --json`` object."""
    per_layer = [{"layer": lu.name, "role": lu.role, "kind": lu.kind, "entities": lu.entities,
                  "imported": lu.imported, "left_out": lu.left_out}
                 for lu in imp.layers if lu.role != "ignored" or lu.entities]
    kinds: dict[str, int] = {}
    for o in imp.obstacles:
        kinds[o.kind] = kinds.get(o.kind, 0) + o.count
    return {
        "file": imp.file,
        "output": None if output is None else str(output),
        "name": imp.name,
        "units": imp.units,
        "scale_m": imp.scale,
        "origin": list(imp.origin),
        "grid_m": imp.spacing,
        "road_width_m": imp.road_width,
        "layers": per_layer,
        "obstacles": {"entries": len(imp.obstacles), "total": sum(o.count for o in imp.obstacles), "by_kind": kinds,
                      "repeats": sum(1 for o in imp.obstacles if o.count > 1)},
        "roads": {"entries": len(imp.roads), "total": sum(r.count for r in imp.roads),
                  "snapped": sum(1 for r in imp.roads if r.snapped_m > 1e-6)},
        "references": sum(r.count for r in imp.references if not r.node),
        "nodes": sum(1 for r in imp.references if r.node),
        "left_out": [lo.to_json_dict() for lo in imp.left_out],
        "notes": [{"handle": n.source.handle if n.source else None, "layer": n.source.layer if n.source else None,
                   "message": n.message} for n in imp.notes],
        "ignored": dict(imp.ignored),
    }
