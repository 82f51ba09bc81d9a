"""``reflectorcli locate``: pose fixes from reflector detections, many scans per call."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from ..errors import UsageError
from .common import EXIT_FAIL, EXIT_OK, app, err, handled, out

__all__ = ["locate_cmd"]

@app.command("locate")
def locate_cmd(
    layout_file: Annotated[Path, typer.Argument(metavar="LAYOUT",
                                                help="Layout file from `layout -o`, or a map file (laid out on the fly).")],
    scans_file: Annotated[Path, typer.Argument(metavar="SCANS.json",
                                               help='{"scans": [{"prior": [x_m, y_m, heading_deg], '
                                                    '"detections": [[range_m, bearing_deg], ...]}]}')],
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
    range_noise_m: Annotated[Optional[float], typer.Option(
        "--range-noise-m", min=0.0, help="Lidar range noise (1 sigma, m); default from the map's lidar section.")] = None,
    bearing_noise_deg: Annotated[Optional[float], typer.Option(
        "--bearing-noise-deg", min=0.0, help="Lidar bearing noise (1 sigma, degrees); default from the map.")] = None,
    max_range_m: Annotated[Optional[float], typer.Option(
        "--max-range-m", min=0.0, help="Ignore detections farther than this; default the map's max_range_m.")] = None,
    gate_m: Annotated[Optional[float], typer.Option(
        "--gate-m", min=0.0, help="Largest position error of the priors that association tolerates "
                                  "(default 0.3 x reflector spacing).")] = None,
    heading_gate_deg: Annotated[float, typer.Option(
        "--heading-gate-deg", min=0.0, help="Largest heading error of the priors that association tolerates.")] = 3.0,
    edge_filter: Annotated[bool, typer.Option(
        "--edge-filter", help="Leave out detections within one beam footprint (+2 cm) in angle of a nearer "
                              "detection: a reflector partly behind another returns a biased centre (rule 5). "
                              "Helps along rows of poles; costs fixes where placement error dominates.")] = False,
    max_rows: Annotated[int, typer.Option("--rows", min=1, help="Rows of the table (without --json).")] = 30,
) -> None:
    """Fix the lidar's pose from reflector detections: association with the prior through a
    KD-tree (near reflectors first), weighted least squares on ranges and bearings, and refusal
    with a reason when fewer than two reflectors associate, the association is ambiguous, the
    residuals do not fit the lidar's noise or the fix contradicts the prior. A scan without a
    prior (absent or null) is localized globally against the whole layout: an answer only when
    one pose explains it clearly better than every other, else "ambiguous" (with the look-alike
    poses) or "no_match". Exit 0 when every scan is fixed, 1 when some are refused.

    Example:

        reflectorcli locate out/paper.layout.yaml scans.json --json
    """
    with handled():
        import numpy as np

        from reflectorcli.io.scans import load_scans
        from reflectorcli.localize.localizer import Localizer
        from reflectorcli.localize.output import locate_json, locate_scan_set
        from reflectorcli.planning.placement import load_reflector_source

        from reflectorcli.io.kinds import refuse_other_kind, sniff

        if sniff(layout_file) == "scans" and sniff(scans_file) in ("layout", "map"):
            raise UsageError(f"the two files are swapped: '{layout_file}' is the scans file and '{scans_file}' "
                             "the layout", hint=f"reflectorcli locate {scans_file} {layout_file}")
        refuse_other_kind(layout_file, ("layout", "map"), takes="locate takes LAYOUT SCANS.json")
        t0 = time.perf_counter()
        lay, lidar, warning = load_reflector_source(layout_file)
        if warning and range_noise_m is None and bearing_noise_deg is None:
            err.print(warning, markup=False)
        if range_noise_m is not None:
            lidar = replace(lidar, range_noise=range_noise_m)
        if bearing_noise_deg is not None:
            lidar = replace(lidar, bearing_noise=math.radians(bearing_noise_deg))
        if max_range_m is not None:
            lidar = replace(lidar, max_range=max_range_m)
        scans = load_scans(scans_file)
        loc = Localizer.from_layout(lay, lidar, prior_position_gate_m=gate_m,
                                    prior_heading_gate_rad=math.radians(heading_gate_deg), edge_filter=edge_filter)
        glob = np.flatnonzero(~scans.has_prior)
        gres: dict[int, Any] = {}
        gjson: dict[int, dict[str, Any]] = {}
        if len(glob):
            from reflectorcli.localize.globalloc import GlobalLocalizer, topology_of
            from reflectorcli.localize.output import global_fix_json

            gl = GlobalLocalizer.from_layout(lay, lidar, topo=topology_of(layout_file, lay))
        t1 = time.perf_counter()
        batches = locate_scan_set(loc, scans)
        for k in glob.tolist():
            n = int(scans.counts[k])
            gres[k] = gl.localize(scans.ranges[k, :n], scans.bearings[k, :n])
            gjson[k] = global_fix_json(gres[k], n, gl.ids_of)
        t2 = time.perf_counter()
        n_ok = sum(int(fb.ok.sum()) for fb in batches)  # a scan without a prior is never fixed by tracking
        n_ok += sum(1 for g in gres.values() if g.ok)
        code = EXIT_OK if n_ok == len(scans) else EXIT_FAIL
        if json_out:
            sys.stdout.write(locate_json(batches, loc.ids_of, gjson))  # emit_json's bytes, encoded by msgspec
            sys.stdout.flush()
            raise typer.Exit(code)
        from reflectorcli.report.console import FitTable

        from reflectorcli.localize.localizer import REASONS

        S = len(scans)
        ok_all = np.concatenate([fb.ok for fb in batches]) if batches else np.zeros(0, bool)
        code_all = np.concatenate([fb.code for fb in batches]) if batches else np.zeros(0, np.int64)
        std_all = np.concatenate([fb.std_m for fb in batches]) if batches else np.zeros(0)
        if len(glob):  # the global scans: their own answers, counted apart below
            ok_all = ok_all.copy()
            std_all = std_all.copy()
            ok_all[glob] = [gres[k].ok for k in glob.tolist()]
            std_all[glob] = [gres[k].std_m if gres[k].std_m is not None else np.nan for k in glob.tolist()]
            code_all = np.where(~scans.has_prior, 0, code_all)
        shown = [fb.fix(i) for fb in batches for i in range(min(len(fb), max_rows))][:max_rows]
        tab = FitTable(title=f"{S:,} scans · {n_ok:,} fixed · {S - n_ok:,} refused · "
                          f"{len(lay):,} reflectors · {(t2 - t1) * 1e3:.1f} ms to fix (load {(t1 - t0) * 1e3:.0f} ms)",
                    title_justify="left", show_edge=False)
        cols: tuple[str, ...] = ("scan", "ok", "x m", "y m", "heading °", "std mm", "used", "rejected", "reason")
        if len(glob):
            cols = (*cols, "mode")
        for col in cols:
            tab.add_column(col, justify="left" if col in ("ok", "reason", "mode") else "right")
        for k, f in enumerate(shown):
            if k in gres:
                g = gjson[k]
                more = f" ({len(g['alike'])} alike)" if "alike" in g else ""
                if g["ok"]:
                    tab.add_row(str(k), "[green]yes[/]", f"{g['x']:.4f}", f"{g['y']:.4f}", f"{g['heading_deg']:.3f}",
                                f"{g['std_m'] * 1e3:.2f}", str(len(g["used"])), str(g["rejected"]), "", "global")
                else:
                    tab.add_row(str(k), "[red]no[/]", "", "", "", "", str(len(g["used"])), str(g["rejected"]),
                                g["reason"] + more, "global")
            elif f.ok:
                tab.add_row(str(k), "[green]yes[/]", f"{f.x:.4f}", f"{f.y:.4f}", f"{math.degrees(f.heading):.3f}",
                            f"{f.std_m * 1e3:.2f}", str(len(f.used)), str(f.rejected), "",
                            *(("tracking",) if len(glob) else ()))
            else:
                tab.add_row(str(k), "[red]no[/]", "", "", "", "", str(len(f.used)), str(f.rejected), f.reason,
                            *(("tracking",) if len(glob) else ()))
        out.print(tab)
        if S > max_rows:
            out.print(f"… {S - max_rows:,} more scans (see --json or --rows)")
        if S:
            n_code = np.bincount(code_all[~ok_all & scans.has_prior], minlength=len(REASONS))
            # most frequent first; ties in order of first occurrence, as the per-fix count did
            refused = [c for c in range(len(REASONS)) if n_code[c]]
            for c in sorted(refused, key=lambda c: (-n_code[c], int(np.argmax(code_all == c)))):
                out.print(f"refused {int(n_code[c]):,}: {REASONS[c]}", markup=False)
            if len(glob):
                from collections import Counter

                by = Counter(g.reason for g in gres.values() if not g.ok)
                out.print(f"global: {len(glob):,} scans without a prior · {len(glob) - sum(by.values()):,} located"
                          + "".join(f" · {v:,} {r}" for r, v in sorted(by.items(), key=lambda kv: (-kv[1], kv[0]))),
                          markup=False)
            std = std_all[ok_all]
            if len(std):
                out.print(f"position std: median {np.median(std) * 1e3:.2f} mm, max {std.max() * 1e3:.2f} mm")
        raise typer.Exit(code)
