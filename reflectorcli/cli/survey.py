"""``reflectorcli survey``: installer sheets (csv, html, svg, dxf, imk) and the as-built check."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from reflectorcli.survey.formats import SurveyFormat

from ..errors import UsageError
from .common import (
    EXIT_FAIL,
    app,
    check_writable,
    emit_json,
    err,
    handled,
    out,
    plan_of,
    refuse_clobber,
)
from .progress import Quiet



@app.command("survey")
def survey_cmd(
    map_file: Annotated[Path, typer.Argument(metavar="MAP", help="Map file (YAML), e.g. maps/paper-1m.yaml.")],
    formats: Annotated[Optional[list[str]], typer.Option(
        "--format", "-f", metavar="F",
        help=f"Sheet format: {', '.join(SurveyFormat)}; repeat the option or give a comma list "
             "(csv,dxf).")] = None,
    output_dir: Annotated[Optional[Path], typer.Option(
        "-o", "--output-dir", metavar="DIR", help="Directory the sheets are written into (created if needed).")] = None,
    layout_file: Annotated[Optional[Path], typer.Option(
        "--layout", metavar="L", help="Use this layout file instead of generating the layout from the map.")] = None,
    check: Annotated[Optional[Path], typer.Option(
        "--check", metavar="MEASURED.csv",
        help="Compare as-built positions (columns id,x,y) with the plan instead of writing sheets.")] = None,
    tolerance_m: Annotated[float, typer.Option(
        "--tolerance-m", metavar="T", help="With --check: largest acceptable position error, metres.")] = 0.02,
    write_layout_path: Annotated[Optional[Path], typer.Option(
        "--write-layout", metavar="OUT.yaml",
        help="With --check: write the as-built layout, for `check MAP --layout OUT.yaml`.")] = None,
    zone_m: Annotated[tuple[float, float], typer.Option(
        "--zone-m", metavar="W H", help="Width and height of a sheet zone (html page), metres.")] = (24.0, 16.0),
    imk_layer: Annotated[int, typer.Option("--imk-layer", metavar="N",
                                           help="Layer id written on every imk landmark.")] = 0,
    imk_type: Annotated[Optional[int], typer.Option(
        "--imk-type", metavar="N",
        help="Landmark type code on every imk line (default: 1, reflector, as SOPAS ET exports).")] = None,
    imk_subtype: Annotated[Optional[int], typer.Option(
        "--imk-subtype", metavar="N",
        help="Landmark subtype code on every imk line (default: each reflector's own, 2 cylinder, 1 flat).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
    quiet: Quiet = False,
) -> None:
    """Survey sheets for the people who mount the reflectors, and the as-built check afterwards.

    Sheets list every reflector in walking order along the roads with two tape distances: to the
    nearest reference points on a clear line within survey.max_tie_m, else to reflectors already
    mounted. With --check, measured positions are matched by id; exit 1 when a
    reflector is missing or out of tolerance.

    Examples:

        reflectorcli survey maps/paper-1m.yaml --format csv,html,dxf -o out/survey
        reflectorcli survey maps/paper-1m.yaml --check measured.csv --write-layout out/as-built.yaml
    """
    with handled():
        from reflectorcli.model.topology import load_map

        if check is not None:
            if formats:
                raise UsageError("--check compares measured positions; --format writes sheets: give one of them")
            if output_dir is not None:
                raise UsageError("-o/--output-dir is for sheets; with --check use --write-layout OUT.yaml")
            check_writable(write_layout_path, "as-built layout")
            refuse_clobber([("as-built layout", write_layout_path)], [map_file, layout_file, check])
            if not tolerance_m >= 0:
                raise UsageError(f"--tolerance-m must be zero or more, got {tolerance_m}")
        else:
            if write_layout_path is not None:
                raise UsageError("--write-layout needs --check MEASURED.csv")
        topo = load_map(map_file)
        plan = plan_of(topo, layout_file)
        if check is not None:
            _run_check(topo, plan, check, tolerance_m, write_layout_path, json_out)
        else:
            _write_sheets(topo, plan, formats, output_dir, zone_m, (imk_layer, imk_type, imk_subtype), json_out,
                      inputs=[map_file, layout_file])


def _write_sheets(topo, plan, formats, output_dir, zone_m, imk, json_out, inputs) -> None:  # type: ignore[no-untyped-def]
    from reflectorcli.survey.formats import (
        SURVEY_FORMATS,
        parse_formats,
        survey_file_name,
    )
    from reflectorcli.survey.plan import survey_plan

    wanted = parse_formats(formats)
    if not wanted:
        raise UsageError("no sheet format given", hint=f"add --format with one or more of {', '.join(SURVEY_FORMATS)}, "
                                                       "or --check MEASURED.csv for the as-built check")
    if output_dir is None:
        raise UsageError("no output directory", hint="add -o DIR")
    if output_dir.exists() and not output_dir.is_dir():
        raise UsageError(f"output directory '{output_dir}' is a file")
    check_writable(output_dir, "output directory", folder=True)
    for fmt in wanted:
        check_writable(output_dir / survey_file_name(plan.map_name, fmt), f"{fmt} sheet")
    refuse_clobber([(f"{fmt} sheet", output_dir / survey_file_name(plan.map_name, fmt)) for fmt in wanted], inputs)
    if "imk" in wanted:
        from reflectorcli.survey.imk import imk_refusal

        refusal = imk_refusal(len(plan))
        if refusal is not None:  # a sheet the sensor's driver would refuse is a failed check, not bad input
            import sys

            sys.stderr.write(f"error: {refusal}\n    hint: add reflectors to the map (or check its roads and "
                             "obstacles) before writing an imk sheet\n")
            raise typer.Exit(EXIT_FAIL)
    from .progress import StageProgress

    with StageProgress("survey") as stage:
        stage("the walk, the zones and the ties", 0.0)
        sp = survey_plan(topo, plan, zone_size=(float(zone_m[0]), float(zone_m[1])))
        stage(f"writing {', '.join(wanted)}", 0.5)
        written = _warn_and_write(sp, plan, wanted, output_dir, imk)
    _report_sheets(sp, plan, written, json_out)


def _warn_and_write(sp: Any, plan: Any, wanted: Sequence[str], output_dir: Path,
                    imk: tuple[Any, Any, Any]) -> list[tuple[str, Path, int]]:
    from reflectorcli.survey.formats import write_survey

    if len(sp) and len(sp.refs) < 2:
        err.print(f"[yellow]warning:[/yellow] the map has {len(sp.refs)} reference point(s) (map `references` and "
                  "named nodes): ties fall back to reflectors already mounted (the first reflector has none); "
                  "add surveyed marks under `references:` in the map")
    if len(sp) and sp.untied:
        import numpy as np
        from rich.markup import escape

        rows = np.flatnonzero(np.isnan(sp.tie_dist[:, 0]))
        named = ", ".join(f"{plan.ids[int(sp.order[r])]} (seq {int(r) + 1})" for r in rows[:3])
        named += f" and {len(rows) - 3:,} more" if len(rows) > 3 else ""
        err.print(f"[yellow]warning:[/yellow] {sp.untied:,} of {len(sp):,} reflectors have no tie ({escape(named)}): no reference "
                  f"point, named node or already-mounted reflector within {sp.max_tie:g} m (survey.max_tie_m) on "
                  "a clear line; add surveyed marks (columns, wall marks) under `references:` in the map")
    if len(sp) and sp.reflector_ties:
        err.print(f"note: {sp.reflector_ties:,} of {len(sp):,} reflectors are tied to an already-mounted reflector "
                  f"(fewer than two reference points within {sp.max_tie:g} m on a clear line); the sheets name it "
                  "with its seq. "
                  "Marks under `references:` near them shorten the chain")
    try:
        return write_survey(sp, wanted, output_dir, imk_layer=imk[0], imk_type=imk[1], imk_subtype=imk[2])
    except OSError as exc:
        raise UsageError(f"cannot write the sheets into '{output_dir}': {exc.strerror or exc}") from None


def _report_sheets(sp: Any, plan: Any, written: list[tuple[str, Path, int]], json_out: bool) -> None:
    if json_out:
        import hashlib  # here: loading OpenSSL is a noticeable part of every command's start-up

        emit_json({
            "map": plan.map_name,
            "reflectors": len(sp),
            "zones": [z.name for z in sp.zones],
            "walk_length_m": round(sp.walk_length_m, 3),
            "ties": {"max_tie_m": sp.max_tie, "to_reflectors": sp.reflector_ties, "untied": sp.untied},
            "files": [{"format": fmt, "path": str(path), "bytes": size,
                       "sha256": hashlib.sha256(path.read_bytes()).hexdigest()} for fmt, path, size in written],
        })
        return
    from reflectorcli.report.console import FitTable

    out.print(f"[bold]Survey[/bold] [bold cyan]{plan.map_name}[/bold cyan]  {len(sp):,} reflectors in walking order · "
              f"{len(sp.zones)} zones · walk {sp.walk_length_m:,.0f} m · {len(sp.refs)} reference points")
    table = FitTable(show_edge=False)
    table.add_column("format")
    table.add_column("file")
    table.add_column("bytes", justify="right")
    for fmt, path, size in written:
        table.add_row(fmt, str(path), f"{size:,}")
    out.print(table)


def _run_check(topo, plan, measured_path, tolerance_m, write_layout_path, json_out) -> None:  # type: ignore[no-untyped-def]
    from reflectorcli.io.measured import read_measured
    from reflectorcli.asbuilt import compare_as_built, write_as_built_layout

    measured = read_measured(measured_path)
    result = compare_as_built(plan, measured, tolerance=tolerance_m)
    as_built = None
    if write_layout_path is not None:
        try:
            as_built = write_as_built_layout(topo, result, write_layout_path)
        except OSError as exc:
            raise UsageError(f"cannot write the as-built layout '{write_layout_path}': {exc.strerror or exc}") from None
    if json_out:
        obj = result.to_json_dict()
        if as_built is not None:
            obj["as_built_layout"] = {"path": str(write_layout_path), "reflectors": len(as_built),
                                      "calibration_nodes": len(as_built.calibration_nodes),
                                      "lost_calibration_nodes": [n for n in plan.calibration_nodes
                                                                 if n not in set(as_built.calibration_nodes)]}
        emit_json(obj)
    else:
        from ..report.survey_console import as_built_summary

        out.print(as_built_summary(result, as_built=as_built))
        if write_layout_path is not None:
            out.print(f"wrote as-built layout {write_layout_path}  (re-run coverage: reflectorcli check "
                      f"{topo.source} --layout {write_layout_path})")
    if not result.passed:
        raise typer.Exit(EXIT_FAIL)
