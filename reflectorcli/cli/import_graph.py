"""``reflectorcli import-graph``: a LIF or openTCS road graph into a map file."""

from __future__ import annotations

from pathlib import Path
import sys
from typing import Annotated, Any, Optional

import typer

from ..errors import InputError, UsageError
from .common import EXIT_FAIL, app, check_writable, emit_json, handled, out, refuse_clobber

__all__ = ["import_graph_cmd"]


def _messages(graph_file: Path, result: Any) -> None:
    """One located line per thing left out (unwrapped, so editors and scripts can jump to it)."""
    for o in result.left_out:
        sys.stderr.write(f"{graph_file}:{o.line}: {o.kind} '{o.id}': {o.message}\n")
    for a, b in result.renamed:
        sys.stderr.write(f"note: node '{a}' is '{b}' in the map (map ids are letters, digits, _ . -)\n")
    sys.stderr.flush()


@app.command("import-graph")
def import_graph_cmd(
    graph_file: Annotated[Path, typer.Argument(metavar="FILE", help="LIF 1.0 JSON or openTCS plant model XML "
                                                                   "(told apart by content).")],
    output: Annotated[Path, typer.Option("-o", "--output", metavar="MAP.yaml", help="Map file to write.")],
    grid_m: Annotated[float, typer.Option("--grid-m", metavar="S", help="Grid spacing of the map's lattice, metres.")],
    road_width_m: Annotated[Optional[float], typer.Option(
        "--road-width-m", metavar="W", help="Road width, metres (default: the file's, else 1).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a summary.")] = False,
) -> None:
    """Read a fleet manager's road graph back as a map: nodes on the lattice, pairs of opposite
    edges as roads, stations and chargers tagged. Edges that are not straight and axis-parallel
    on the lattice (and nodes off it) are left out with a located message: exit 1.

    Example:

        reflectorcli import-graph out/paper-1m.lif.json --grid-m 1 -o out/paper-1m-graph.yaml
    """
    with handled():
        from reflectorcli.interchange.graph_import import GraphTooLarge, detect_format, import_graph, write_imported
        from reflectorcli.io.files import read_text

        if not grid_m > 0 or grid_m != grid_m or grid_m == float("inf"):
            raise UsageError(f"--grid-m must be a positive number of metres, got {grid_m}")
        if road_width_m is not None and not (0 < road_width_m < float("inf")):
            raise UsageError(f"--road-width-m must be a positive number of metres, got {road_width_m}")
        check_writable(output, "map file")
        refuse_clobber([("map file", output)], [graph_file])
        text = read_text(graph_file, "graph file")
        kind = detect_format(text)
        if kind == "lif":
            from reflectorcli.interchange.lif import read_lif

            foreign = read_lif(text, file=str(graph_file))
        elif kind == "opentcs":
            from reflectorcli.interchange.opentcs import read_opentcs

            foreign = read_opentcs(text, file=str(graph_file))
        else:
            raise InputError.single(str(graph_file), "neither LIF JSON nor openTCS XML (it starts with neither "
                                    "'{' nor '<')", hint="give a LIF 1.0 .json file or an openTCS model .xml file")
        if not foreign.nodes:
            raise InputError.single(str(graph_file), "the graph has no nodes",
                                    path="layouts[0].nodes" if kind == "lif" else "model.point")
        try:
            result = import_graph(foreign, grid_m=grid_m, road_width_m=road_width_m)
        except GraphTooLarge as exc:
            raise InputError.single(str(graph_file), str(exc), hint="check --grid-m against the graph's node spacing"
                                    ) from None
        if not result.roads:
            _messages(graph_file, result)
            raise InputError.single(str(graph_file), f"no edge can be a road of the {grid_m:g} m lattice (the "
                                    "messages above say why)", hint="check --grid-m against the graph's node spacing")
        try:
            write_imported(result, output, graph_file.name)
        except OSError as exc:
            raise UsageError(f"cannot write '{output}': {exc.strerror or exc}") from None
        _messages(graph_file, result)
        if json_out:
            obj = result.to_json_dict(str(output))
            obj["format"] = foreign.format
            emit_json(obj)
        else:
            out.print(f"[bold]Imported[/bold] {foreign.format} graph [bold cyan]{result.name}[/bold cyan]: "
                      f"{len(result.roads):,} roads, {len(result.nodes):,} named nodes on a {grid_m:g} m grid"
                      + (f"; {len(result.left_out)} left out (above)" if result.left_out else ""))
            out.print(f"wrote {output}  (next: reflectorcli layout {output})")
        if result.left_out:
            raise typer.Exit(EXIT_FAIL)
