"""``reflectorcli optimize``: the fewest reflectors that still pass the coverage proof."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import UsageError
from .common import EXIT_FAIL, app, check_plot, check_writable, emit_json, err, handled, out, refuse_clobber
from .progress import Quiet, StageProgress

__all__ = ["optimize_cmd"]


@app.command("optimize")
def optimize_cmd(
    map_file: Annotated[Path, typer.Argument(metavar="MAP", help="Map file (YAML), e.g. maps/paper-1m.yaml.")],
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", metavar="OUT.layout.yaml",
        help="Write the optimized layout file (check --layout, survey and a mission's layout: read it).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
    plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE.svg|png",
                                                 help="Draw the optimized layout over the paper rule's spots.")] = None,
    max_std_m: Annotated[float, typer.Option("--max-std-m", metavar="X", min=0.0,
                                             help="Tolerance of the position std (CRLB), as for check.")] = 0.01,
    min_ahead: Annotated[int, typer.Option("--min-ahead", metavar="N", min=1,
                                           help="Reflectors visible ahead everywhere (the paper's fix needs 2).")] = 2,
    min_total: Annotated[int, typer.Option("--min-total", metavar="N", min=1,
                                           help="Reflectors visible in all everywhere (3 for a full-pose fix).")] = 3,
    margin_m: Annotated[float, typer.Option(
        "--margin-m", metavar="M", min=0.0,
        help="Association margin: half the distance of any two reflectors seen together, at least this.")] = 0.15,
    time_limit_s: Annotated[Optional[float], typer.Option(
        "--time-limit-s", metavar="T", min=0.0,
        help="Stop after about T seconds from the command's start (loading the map counts) with the best "
             "layout found so far (marked as such); what still runs after T: the step under way (a set-up "
             "stage, a solve of at least 0.5 s) and the final check of the result.")] = None,
    unique: Annotated[bool, typer.Option(
        "--unique",
        help="Also pass `check --require-unique`: every road pose tells the AGV where it is from one scan "
             "(offset candidates along the road edges break the grid's symmetry). Reports the count without "
             "the requirement too.")] = False,
    unique_step_m: Annotated[float, typer.Option(
        "--unique-step-m", metavar="S", min=0.0, help="As for check: spacing of the proof's road poses.")] = 0.25,
    unique_tol_m: Annotated[float, typer.Option(
        "--unique-tol-m", metavar="T", min=0.0, help="As for check: tolerance of the one-to-one match.")] = 0.05,
    quiet: Quiet = False,
) -> None:
    """Design the sparsest layout that passes `check`: candidates are the paper rule's spots plus
    the map's `mounts:`, `keep:` spots and charger/station corners are always used; a set
    multi-cover integer program (HiGHS) with occlusion repaired lazily and the exact check as
    the verifier. Prints the LP-relaxation lower bound. Exit 1 when no layout from the
    candidates can pass (the uncovered stretches are listed).

    Example:

        reflectorcli optimize maps/paper-1m.yaml -o out/paper-1m.opt.layout.yaml
    """
    started = time.perf_counter()
    with handled():
        from reflectorcli.model.topology import load_map
        from reflectorcli.optimize import Settings, optimize_layout, optimize_unique, write_optimized

        check_writable(output, "layout file")
        check_plot(plot)
        refuse_clobber([("layout file", output), ("plot", plot)], [map_file])
        if min_ahead > min_total:
            raise UsageError(f"--min-ahead {min_ahead} is more than --min-total {min_total}",
                             hint="reflectors ahead count in all, too")
        if unique and not unique_step_m > 0:
            raise UsageError("--unique-step-m must be positive")
        settings = Settings(min_ahead=min_ahead, min_total=min_total, max_std_m=max_std_m, margin_m=margin_m,
                            time_limit_s=time_limit_s, unique=unique, unique_step_m=unique_step_m,
                            unique_tol_m=unique_tol_m)
        progress = StageProgress("optimizing")
        try:
            topo = load_map(map_file)
            from reflectorcli.model.budget import refuse_exact_lidar

            refuse_exact_lidar(topo.lidar, topo.marked, topo.source, "optimize")
            run = optimize_unique if unique else optimize_layout
            res = run(topo, settings, progress=progress, started=started,
                      log=None if json_out else (lambda text: err.print(f"[dim]{text}[/]")))
        finally:
            progress.close()
        if output is not None:
            write_optimized(res, output)
        if plot is not None:
            from ..report.optimize_report import plot_optimized

            plot_optimized(topo, res, plot)
        if json_out:
            emit_json(res.to_json_dict(str(output) if output is not None else None))
        else:
            from ..report.optimize_report import optimize_summary

            out.print(optimize_summary(res))
            for path, what in ((output, "layout"), (plot, "drawing")):
                if path is not None:
                    out.print(f"wrote {what} {path}")
        if res.only_paper_rule:
            typer.echo(f"{topo.source}: time limit: the result is only the paper rule's layout "
                       f"({res.reflectors} reflectors), nothing sparser passed check within --time-limit-s "
                       f"{time_limit_s:g}" + ("" if res.bound_proven else "; no lower bound was proven"), err=True)
        for u in res.uncovered:
            typer.echo(f"{topo.source}: uncovered: {u.explain()}", err=True)
        for u in res.not_unique:
            typer.echo(f"{topo.source}: not unique: {u.explain()}", err=True)
        if unique and res.unique is not None and not res.unique.unique and not res.not_unique:
            typer.echo(f"{topo.source}: not unique: {100 * res.unique.share:.1f} % of road poses still have a "
                       "look-alike (stopped before the cuts broke them all; see --json ambiguous_stretches)", err=True)
        if not res.passed:
            raise typer.Exit(EXIT_FAIL)
