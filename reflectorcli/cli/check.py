"""``reflectorcli check``: coverage and geometry of every road, both directions."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from ..errors import UsageError
from .common import (
    EXIT_FAIL,
    app,
    check_plot,
    emit_json,
    err,
    handled,
    out,
    refuse_clobber,
)
from .progress import Quiet, StageProgress

__all__ = ["check_cmd"]


def _check_layout_nodes(path: Path, lay: Any, topo: Any) -> None:
    """A layout's calibration nodes must be nodes of the map (else it belongs to another map)."""
    from reflectorcli.io.yamlio import load_marked

    from ..errors import InputError

    index = topo.node_index
    unknown = [(k, n) for k, n in enumerate(lay.calibration_nodes) if n not in index]
    if unknown:
        marked = load_marked(path, what="layout file", example_key="kind")
        raise InputError(marked.issue(("calibration_nodes", k), f"calibration node '{n}' is not a node of map "
                                      f"'{topo.name}'", "was this layout made for another map? regenerate it with "
                                      "`reflectorcli layout MAP -o LAYOUT.yaml`") for k, n in unknown[:20])


@app.command("check")
def check_cmd(
    map_file: Annotated[Path, typer.Argument(metavar="MAP", help="Map file (YAML), e.g. maps/paper-1m.yaml.")],
    layout_file: Annotated[Optional[Path], typer.Option(
        "--layout", metavar="L.yaml",
        help="Check this layout file (from `layout -o`, or an as-built one) instead of generating the layout.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", metavar="FILE.svg|png",
        help="Draw the map: roads coloured by the reflectors visible ahead (exact counts, each direction on its "
             "right-hand side), gaps beside them.")] = None,
    max_std_m: Annotated[float, typer.Option(
        "--max-std-m", metavar="X", min=0.0,
        help="Tolerance of the position std (Cramér-Rao bound) of a fix; above it a stretch is a "
             "'geometry' gap.")] = 0.01,
    step_m: Annotated[Optional[float], typer.Option(
        "--step-m", metavar="S", min=0.0,
        help="Sample spacing of the geometry grading (default: a tenth of the grid spacing, at most 0.1 m). "
             "Visibility gaps are exact whatever the step.")] = None,
    unique_step_m: Annotated[float, typer.Option(
        "--unique-step-m", metavar="S", min=0.0,
        help="Spacing of the poses of the uniqueness proof along every road (both headings).")] = 0.25,
    unique_tol_m: Annotated[float, typer.Option(
        "--unique-tol-m", metavar="T", min=0.0,
        help="Two views match when their reflectors pair up one to one within this distance.")] = 0.05,
    require_unique: Annotated[bool, typer.Option(
        "--require-unique",
        help="Make every ambiguous stretch (a road pose with a look-alike elsewhere) a gap with reason "
             "'ambiguous' (the map key localization: {require_unique: true} does the same).")] = False,
    quiet: Quiet = False,
) -> None:
    """Prove every road is covered: from every point of every road, in both directions, at least
    two reflectors ahead and three in all must be visible (range, full hit, line of sight), the
    fix's position std must stay within --max-std-m, and calibration nodes must see all their
    corner reflectors. Exit 1 on any gap.

    It also proves where one scan tells the AGV where it is: from every --unique-step-m of every road,
    both headings, the reflectors the lidar sees are compared with those seen from every other road
    pose; where another pose (over 0.25 m or 10 degrees away) sees the same within --unique-tol-m, both
    are ambiguous (reported always; gaps with --require-unique).

    Example:

        reflectorcli check maps/paper-1m.yaml --plot out/paper-coverage.svg
    """
    with handled():
        from reflectorcli.coverage.intervals import check_coverage
        from reflectorcli.coverage.unique import check_unique, with_ambiguous_gaps
        from reflectorcli.model.layout import load_layout
        from reflectorcli.model.topology import load_map
        from reflectorcli.planning.placement import generate_layout

        if plot is not None:
            check_plot(plot)
            refuse_clobber([("plot", plot)], [map_file, layout_file])
        if step_m is not None and not step_m > 0:
            raise UsageError("--step-m must be positive")
        if not unique_step_m > 0:
            raise UsageError("--unique-step-m must be positive")
        t0 = time.perf_counter()
        progress = StageProgress("checking coverage")  # the clock runs from here: loading counts too
        try:
            topo = load_map(map_file)
            from reflectorcli.model.budget import refuse_exact_lidar, refuse_samples

            refuse_exact_lidar(topo.lidar, topo.marked, topo.source, "check")
            refuse_samples(topo, step_m if step_m is not None else min(0.1, topo.lattice.spacing / 10.0),
                           "--step-m" if step_m is not None else None)
            progress("layout", 0.0)
            if layout_file is not None:
                lay = load_layout(layout_file)
                _check_layout_nodes(layout_file, lay, topo)
                if lay.map_name != topo.name:
                    err.print(f"[yellow]warning:[/] layout '{layout_file}' was made for map '{lay.map_name}', "
                              f"not '{topo.name}'")
            else:
                lay = generate_layout(topo)
            res = check_coverage(topo, lay, max_std_m=max_std_m, step_m=step_m, progress=progress)
            progress("uniqueness", 0.98)
            uniq = check_unique(topo, res, lay.xy, step=unique_step_m, tol=unique_tol_m)
            if require_unique or topo.require_unique:
                res = with_ambiguous_gaps(topo, res, uniq)
        finally:
            progress.close()
        elapsed = time.perf_counter() - t0
        if plot is not None:
            from ..report.coverage_report import plot_coverage

            plot_coverage(topo, lay, res, plot, unique=uniq)
        if json_out:
            from ..report.coverage_report import check_json

            emit_json(check_json(res, uniq))
        else:
            from ..report.coverage_report import coverage_summary

            out.print(coverage_summary(res, elapsed_s=elapsed, unique=uniq))
            if plot is not None:
                out.print(f"wrote drawing {plot}")
        if not res.passed:
            raise typer.Exit(EXIT_FAIL)
