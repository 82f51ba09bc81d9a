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
import re
import tempfile
from dataclasses import dataclass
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
    "RoadConflict",
    "grouped_messages",
    "CONTAINED_HINT",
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


#: what to do about an obstacle that swallows a road (a building outline on an obstacle layer)
CONTAINED_HINT = ("a building outline belongs on a wall layer as lines (or a wide polyline), not as a closed "
                  "outline on an obstacle layer; or leave that layer out with --obstacles naming only the rack, "
                  "wall and column layers")


@dataclass(frozen=True)
class RoadConflict:
    """An obstacle reaching into a road's corridor (``contains``: over a whole corridor piece)."""

    obstacle: str
    road: str
    overlap_m2: float
    contains: bool
    #: the obstacle's drawing layer, when known
    layer: str | None = None

    def to_json_dict(self) -> dict[str, Any]:
        return {"obstacle": self.obstacle, "road": self.road, "overlap_m2": self.overlap_m2,
                "contains": self.contains, "layer": self.layer}


def road_conflicts(topo: Any, imp: DxfImport | None = None) -> list[RoadConflict]:
    """Every obstacle that reaches into a road's corridor, with the overlap (m²) and whether it
    contains a whole corridor piece (a closed building outline on an obstacle layer does).

    Reaching in may be right (a rack over a road is a road that cannot be driven), but more often a
    layer, --origin or --units is wrong; either way the layout drops the reflectors there. An
    obstacle containing a corridor is an error: nothing can be placed along that road.
    """
    import shapely

    segs = list(topo.segments)
    if not segs or not topo.obstacles:
        return []
    layer_of: dict[str, str] = {}
    if imp is not None:
        for o in imp.obstacles:
            if o.id:
                layer_of[o.id] = o.layer
    tree = shapely.STRtree(list(topo.corridors))
    out: list[RoadConflict] = []
    for ob in topo.obstacles:
        hit: dict[str, list[float]] = {}
        for k in tree.query(ob.polygon, predicate="intersects"):
            corridor = topo.corridors[int(k)]
            area = float(ob.polygon.intersection(corridor).area)
            if area > 1e-9:
                road = segs[int(k)].road
                acc = hit.setdefault(road, [0.0, 0.0])
                acc[0] += area
                acc[1] = max(acc[1], 1.0 if ob.polygon.covers(corridor) else 0.0)
        base = ob.id if ob.id in layer_of else ob.id.rsplit(".", 1)[0]
        out += [RoadConflict(ob.id, road, round(a, 6), bool(c), layer_of.get(base)) for road, (a, c) in hit.items()]
    return out


def _kind_of(message: str) -> str:
    """A message with its particulars (numbers, quoted names) blanked: messages of one kind agree."""
    return re.sub(r"'[^']*'|\([^)]*\)|-?\d+(?:\.\d+)?", "#", message)


def grouped_messages(imp: DxfImport, *, first: int = 5, suffix: str = "; left out") -> list[str]:
    """The located lines for ``imp``'s notes and left-out entities, messages of one kind about one
    layer grouped: the first ``first`` of each group, then one line with how many more."""
    groups: dict[tuple[str, str, str], list[str]] = {}
    order: list[tuple[str, str, str]] = []
    items: list[tuple[str, str, str]] = []
    for n in imp.notes:
        items.append(("note", n.source.layer if n.source else "", n.located(imp.file) + "\0" + n.message))
    for lo in imp.left_out:
        items.append(("left", lo.source.layer, lo.located(imp.file, suffix) + "\0" + lo.reason))
    for what, layer, text in items:
        line, message = text.split("\0", 1)
        key = (what, layer.upper(), _kind_of(message))
        if key not in groups:
            groups[key] = []
            order.append(key)
        groups[key].append(line)
    out: list[str] = []
    for key in order:
        lines = groups[key]
        out += lines[:first]
        if len(lines) > first:
            what = "notes" if key[0] == "note" else "entities left out"
            out.append(f"{imp.file}: … and {len(lines) - first:,} more {what} like these on layer "
                       f"{key[1] or '(none)'} ({len(lines):,} in all; --json lists every one)")
    return out


def import_json(imp: DxfImport, output: str | os.PathLike[str] | None) -> dict[str, Any]:
    """The ``import-dxf --json`` object."""
    per_layer = [{"layer": lu.name, "role": lu.role, "kind": lu.kind, "entities": lu.entities,
                  "imported": lu.imported, "left_out": lu.left_out, "annotations": lu.annotations}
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
