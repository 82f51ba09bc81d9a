"""``reflectorcli layout``: the reflector layout of a map."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from .common import app, check_plot, check_writable, emit_json, handled, out, refuse_clobber


@app.command("layout")
def layout_cmd(
    map_file: Annotated[Path, typer.Argument(metavar="MAP", help="Map file (YAML), e.g. maps/paper-1m.yaml.")],
    output: Annotated[Optional[Path], typer.Option("-o", "--output", metavar="OUT.yaml",
                                                   help="Write the layout file that later commands load.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
    plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE.svg|png",
                                                 help="Draw roads, obstacles, reflectors, calibration nodes.")] = None,
) -> None:
    """Place reflectors by the method's rule: four corners per node, merged where shared, dropped
    inside roads, obstacles or where the map says omit. Lists calibration nodes and their start
    roles (charger, previous_target, return_path).

    Example:

        reflectorcli layout maps/paper-1m.yaml -o out/paper.layout.yaml --plot out/paper.svg
    """
    with handled():
        from reflectorcli.model.layout import write_layout
        from reflectorcli.model.topology import load_map
        from reflectorcli.planning.placement import generate_layout

        check_writable(output, "layout file")
        check_plot(plot)
        refuse_clobber([("layout file", output), ("plot", plot)], [map_file])
        t0 = time.perf_counter()
        topo = load_map(map_file)
        lay = generate_layout(topo)
        elapsed = time.perf_counter() - t0
        if output is not None:
            write_layout(lay, output)
        if plot is not None:
            from ..report.plots import plot_layout

            plot_layout(topo, lay, plot)
        if json_out:
            emit_json(lay.to_json_dict(topo))
            return
        from ..report.console import layout_summary

        out.print(layout_summary(topo, lay, elapsed_s=elapsed))
        for path, what in ((output, "layout"), (plot, "drawing")):
            if path is not None:
                out.print(f"wrote {what} {path}")
