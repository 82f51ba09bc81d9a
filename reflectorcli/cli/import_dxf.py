"""``reflectorcli import-dxf``: a map file from a DXF floor plan (issue 16)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from ..errors import UsageError
from .common import EXIT_FAIL, app, check_writable, emit_json, err, handled, out, refuse_clobber

__all__ = ["import_dxf_cmd"]


@app.command("import-dxf")
def import_dxf_cmd(
    plan: Annotated[Path, typer.Argument(metavar="PLAN.dxf", help="The floor plan (DXF, ASCII or binary).")],
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", metavar="MAP.yaml", help="Map file to write (required).")] = None,
    grid_m: Annotated[Optional[float], typer.Option(
        "--grid-m", metavar="S", help="Grid spacing in metres: node interval along roads (required).")] = None,
    obstacles: Annotated[Optional[list[str]], typer.Option(
        "--obstacles", metavar="LAYER=kind,…",
        help="Obstacle layers and their kind (shelf, wall, column, other); repeat the option or give a comma "
             "list. A layer without =kind gets the kind its name suggests. Default: every layer whose name "
             "reads as racks, shelves, walls, columns or obstacles (RACKS, A-WALL, S-COLS, OBSTACLES, …).")] = None,
    roads: Annotated[Optional[str], typer.Option(
        "--roads", metavar="LAYER", help="Layer of the road centre lines (LINEs, open polylines). Default: ROADS.")] = None,
    references: Annotated[Optional[str], typer.Option(
        "--references", metavar="LAYER",
        help="Layer of survey marks (POINTs, block references, circles; TEXTs beside them name them). "
             "Default: REFERENCES, when the drawing has it.")] = None,
    units: Annotated[Optional[str], typer.Option(
        "--units", metavar="m|mm|cm|in|ft", help="Drawing units. Default: the drawing's $INSUNITS.")] = None,
    origin: Annotated[Optional[str], typer.Option(
        "--origin", metavar="X,Y", help="Drawing point, in drawing units, that becomes the map's (0, 0).")] = None,
    road_width_m: Annotated[Optional[float], typer.Option(
        "--road-width-m", metavar="W",
        help="Road width in metres. Default: from corridor outlines on the roads layer, else 1.")] = None,
    name: Annotated[Optional[str], typer.Option("--name", metavar="NAME",
                                                help="Map name. Default: the drawing's file name.")] = None,
    no_repeat: Annotated[bool, typer.Option(
        "--no-repeat", help="One entry per obstacle and road; no `repeat` for rows at a constant step.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
) -> None:
    """Start from the drawing: racks, walls and columns of a DXF floor plan become the map's obstacles,
    road centre lines its roads, survey marks its references.

    Closed polylines, circles and arcs (as polygons within 1 cm), hatches (outer boundaries), solids and
    outlines drawn as separate lines become obstacles, rectangles as `rect`; block references are exploded.
    Road corners within 1 cm of the lattice are snapped onto it; a road further off is left out with a
    warning naming the entity's handle and layer. Racks repeated at a constant step are written with
    `repeat`. The map is checked with the map loader before it is written. Exit 1 when entities on the
    imported layers had to be left out (listed; the map is written without them), 2 when the drawing cannot
    be read or gives no map.

    Example:

        reflectorcli import-dxf maps/small-warehouse.dxf -o out/small-warehouse.yaml --grid-m 1
        reflectorcli import-dxf plan.dxf -o site.yaml --grid-m 1 --obstacles RACKS=shelf,WALLS=wall --units mm --origin 12500,4000
    """
    with handled():
        from ..dxfimport import ImportOptions, import_drawing, parse_obstacles, parse_origin, road_conflicts, write_map

        if output is None:
            raise UsageError("no map file to write", hint="add -o MAP.yaml")
        if grid_m is None:
            raise UsageError("no grid spacing", hint="add --grid-m S, the node interval along roads in metres, e.g. 1.0")
        if output.suffix.lower() not in (".yaml", ".yml"):
            raise UsageError(f"map file '{output}' should end in .yaml", hint="e.g. -o maps/site.yaml")
        if output.exists() and plan.exists() and output.resolve() == plan.resolve():
            raise UsageError("the map file would overwrite the drawing", hint="give another -o")
        check_writable(output, "map file")
        refuse_clobber([("map file", output)], [plan])
        opts = ImportOptions(
            grid_m=grid_m, obstacles=parse_obstacles(obstacles) if obstacles else None, roads=roads,
            references=references, units=units.lower() if units else None,
            origin=parse_origin(origin) if origin is not None else (0.0, 0.0), road_width_m=road_width_m,
            name=name, repeat=not no_repeat)
        t0 = time.perf_counter()
        imp = import_drawing(plan, opts)
        try:
            topo = write_map(imp, output)
        except OSError as exc:
            raise UsageError(f"cannot write map file '{output}': {exc.strerror or exc}") from None
        elapsed = time.perf_counter() - t0
        conflicts = road_conflicts(topo, imp)
        contained = [c for c in conflicts if c.contains]
        if json_out:
            from ..dxfimport import import_json

            obj = import_json(imp, output)
            obj["map"] = {"obstacles": len(topo.obstacles), "roads": len(topo.roads), "nodes": len(topo.nodes),
                          "references": len(topo.references)}
            obj["road_conflicts"] = [c.to_json_dict() for c in conflicts]
            obj["wall_time_s"] = round(elapsed, 3)
            emit_json(obj)
        else:
            from ..dxfimport import CONTAINED_HINT, grouped_messages

            for line in grouped_messages(imp):
                err.print(_esc(line), soft_wrap=True)
            partial = [c for c in conflicts if not c.contains]
            for c in partial[:20]:
                err.print(_esc(f"{output}: obstacle {c.obstacle}{_on(c.layer)} reaches into the corridor of road "
                               f"{c.road} ({c.overlap_m2:g} m²): the layout drops the reflectors there; check the "
                               "layer, --origin and --units"), soft_wrap=True)
            if len(partial) > 20:
                err.print(f"{output}: … and {len(partial) - 20} more obstacles in road corridors", soft_wrap=True)
            for c in contained[:20]:
                err.print(_esc(f"error: {output}: obstacle {c.obstacle}{_on(c.layer)} contains the corridor of road "
                               f"{c.road}: no reflector can stand along it\n    hint: {CONTAINED_HINT}"),
                          soft_wrap=True)
            if len(contained) > 20:
                err.print(f"{output}: … and {len(contained) - 20} more roads inside obstacles", soft_wrap=True)
            out.print(_summary(imp, topo, output, elapsed))
        if imp.left_out or contained:
            if not json_out:
                if imp.left_out:
                    err.print(f"{len(imp.left_out)} entities left out (listed above); the map was written without them",
                              soft_wrap=True)
                if contained:
                    inside = sorted({c.road for c in contained})
                    err.print(f"{len(inside)} road(s) lie inside obstacles ({', '.join(inside[:5])}"
                              f"{', …' if len(inside) > 5 else ''}); the map was written, fix the drawing or the "
                              "layers and import again", soft_wrap=True)
            raise typer.Exit(EXIT_FAIL)


def _on(layer: str | None) -> str:
    return f" (layer {layer})" if layer else ""


def _esc(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _summary(imp: Any, topo: Any, output: Path, elapsed: float) -> Any:
    from rich.console import Group
    from reflectorcli.report.console import FitTable
    from rich.text import Text

    head = Text.assemble(
        ("Imported ", "bold"), (imp.file, "bold cyan"), "  ",
        f"{imp.units} drawing · {len(topo.obstacles):,} obstacles ({len(imp.obstacles):,} entries) · "
        f"{len(topo.roads):,} roads · {len(topo.references):,} references · {len(imp.left_out):,} left out · "
        f"{elapsed:.2f} s")
    table = FitTable(show_edge=False)
    notes = any(lu.annotations for lu in imp.layers if lu.role != "ignored")
    for col, just in (("layer", "left"), ("role", "left"), ("kind", "left"), ("entities", "right"),
                      ("imported", "right"), ("left out", "right"), *((("annotations", "right"),) if notes else ())):
        table.add_column(col, justify=just)  # type: ignore[arg-type]
    for lu in imp.layers:
        if lu.role == "ignored" and not lu.entities:
            continue
        table.add_row(_esc(lu.name), lu.role, lu.kind or "", f"{lu.entities:,}",
                      f"{lu.imported:,}" if lu.role != "ignored" else "", f"{lu.left_out:,}" if lu.left_out else "",
                      *((f"{lu.annotations:,}" if lu.annotations and lu.role != "ignored" else "",) if notes else ()))
    tail = Text(f"wrote map {output}  (next: reflectorcli layout {output}; reflectorcli check {output})")
    return Group(head, table, tail)
