"""Helpers of the import-dxf tests: build small drawings with ezdxf, run the CLI in-process.

A plain module (not conftest) so each test file imports what it uses by name.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import ezdxf
import shapely
from helpers_cli import ROOT, Result, run_cli
from reflectorcli.model.topology import load_map

MAPS = ROOT / "maps"
EXAMPLE_DXF = MAPS / "small-warehouse.dxf"


#: ``reflectorcli ARGS`` in-process, stdout and stderr apart (the suite's one runner)
run = run_cli


def new_doc(units: int = 6, layers: tuple[str, ...] = ("ROADS", "RACKS", "WALLS", "COLUMNS", "REFERENCES")) -> Any:
    """An empty R2013 drawing in ``units`` ($INSUNITS; 6 metres, 4 millimetres) with the usual layers."""
    doc = ezdxf.new("R2013", setup=False, units=units)
    for name in layers:
        doc.layers.add(name)
    return doc


def with_road(msp: Any, scale: float = 1.0, layer: str = "ROADS") -> Any:
    """One road along x from (0, 0) to (10, 0) (times ``scale`` drawing units per metre)."""
    return msp.add_line((0, 0), (10 * scale, 0), dxfattribs={"layer": layer})


def save(doc: Any, tmp: Path, name: str = "plan.dxf") -> Path:
    path = tmp / name
    doc.saveas(path)
    return path


def import_to(tmp: Path, plan: Path, *extra: str, grid: str = "1") -> tuple[Result, Path]:
    """Run ``import-dxf PLAN -o tmp/map.yaml --grid-m grid EXTRA --json``."""
    out = tmp / "map.yaml"
    res = run("import-dxf", plan, "-o", out, "--grid-m", grid, "--json", *extra)
    return res, out


def obstacles_of(map_path: Path) -> dict[str, tuple[str, shapely.Polygon]]:
    """Obstacle id -> (kind, polygon) of the map as the loader expands it."""
    topo = load_map(map_path)
    return {o.id: (o.kind, o.polygon) for o in topo.obstacles}


def hausdorff_to_circle(poly: shapely.Polygon, cx: float, cy: float, r: float) -> float:
    """Largest distance between the polygon's outline and the circle (dense sampling of both)."""
    circle = shapely.Point(cx, cy).buffer(r, quad_segs=512).exterior
    return float(shapely.hausdorff_distance(poly.exterior, circle, densify=0.01))
