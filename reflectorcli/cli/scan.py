"""``reflectorcli scan``: reflectors in a real lidar log (ROS 1/2 bag, CSV), optionally located on a map."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from reflectorcli.units import json_float

from ..errors import UsageError
from .common import app, emit_json, err, handled, out
from .progress import Quiet

__all__ = ["scan_cmd", "parse_prior"]

#: Reflector radius when neither --radius-m nor a map/layout gives one (the map default, 80 mm diameter).
DEFAULT_RADIUS_M = 0.04


def parse_prior(text: str) -> tuple[float, float, float]:
    """``"x,y,heading_deg"`` -> ``(x, y, heading rad)``; :class:`UsageError` when malformed."""
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise UsageError(f"--prior must be x,y,heading_deg (three numbers), got {text!r}", hint="e.g. --prior 1.5,0,90")
    return vals[0], vals[1], math.radians(vals[2])


_r6 = json_float


@app.command("scan")
def scan_cmd(
    log: Annotated[Path, typer.Argument(metavar="LOG", help="ROS 1 .bag, ROS 2 bag directory (.db3/.mcap) or CSV "
                                                           "(angle_deg,range_m,intensity[,frame][,t_s]).")],
    radius_m: Annotated[Optional[float], typer.Option(
        "--radius-m", min=0.0, help="Reflector cylinder radius (m); default: half the map's reflector diameter, "
                                    "else 0.04.")] = None,
    threshold: Annotated[Optional[float], typer.Option(
        "--threshold", help="Intensity threshold of reflector beams; default: chosen from the log.")] = None,
    topic: Annotated[Optional[str], typer.Option("--topic", help="LaserScan topic of a bag with several.")] = None,
    map_file: Annotated[Optional[Path], typer.Option("--map", help="Map file: locate every frame against its layout.")] = None,
    layout_file: Annotated[Optional[Path], typer.Option("--layout", help="Layout file to locate against (instead of --map).")] = None,
    prior: Annotated[Optional[str], typer.Option(
        "--prior", metavar="X,Y,HEADING_DEG", help="Lidar pose before the first frame (with --map/--layout); "
                                                   "without it the track starts from the bag's first map -> odom, "
                                                   "else globally.")] = None,
    miss_prob: Annotated[float, typer.Option(
        "--miss-prob", min=0.0, max=0.5, help="Share of visible reflectors the lidar misses, for the global "
                                              "check (a miss then costs less than a look-alike's doubt).")] = 0.05,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
    max_rows: Annotated[int, typer.Option("--rows", min=1, help="Rows of the table (without --json).")] = 30,
    quiet: Quiet = False,
) -> None:
    """Find reflectors in a real lidar log: intensity threshold (given or chosen from the data),
    clusters of neighbouring beams, centre of a cylinder of known radius (range to the centre,
    not the surface). With --map or --layout, also track the lidar's pose through the log as
    an AGV would: odometry (/odom, /tf) between frames when the bag has it, a start from --prior,
    the first map -> odom or a global localization, global localization whenever tracking is
    refused, and no fix kept that the global check finds ambiguous (poses in --json, a summary
    table). With --prior, --json also keeps "fixes": each frame fixed from the previous fix.

    Example:

        reflectorcli scan recording.bag --radius-m 0.045 --json
    """
    with handled():
        import numpy as np

        from reflectorcli.io.lidarlog import read_log
        from reflectorcli.localize.extract import scan_log

        if map_file is not None and layout_file is not None:
            raise UsageError("give --map or --layout, not both")
        locate_against = map_file or layout_file
        if prior is not None and locate_against is None:
            raise UsageError("--prior needs --map or --layout to locate against")
        pose0 = parse_prior(prior) if prior is not None else None
        loc = tloc = gl = lay = None
        if locate_against is not None:
            from reflectorcli.localize.localizer import Localizer
            from reflectorcli.planning.placement import load_reflector_source

            from reflectorcli.localize.globalloc import GlobalLocalizer, topology_of

            lay, lidar, warning = load_reflector_source(locate_against)
            if warning:
                err.print(warning, markup=False)
            loc = Localizer.from_layout(lay, lidar)
            # the tracker's own localizers: with the edge filter (beams extracted from a real sweep
            # return biased centres for poles partly behind nearer ones)
            tloc = Localizer.from_layout(lay, lidar, edge_filter=True)
            gl = GlobalLocalizer.from_layout(lay, lidar, topo=topology_of(locate_against, lay))
        radius = radius_m if radius_m is not None else (lay.diameter / 2 if lay is not None else DEFAULT_RADIUS_M)
        frames = read_log(log, topic=topic)
        from .progress import progress_bar

        with progress_bar(len(frames), f"scan: reflectors in {len(frames):,} frames") as advance:
            res = scan_log(frames, radius=radius, threshold=threshold, progress=lambda k, n: advance())
        from ..errors import group_lines

        for w in group_lines([f"warning: {w}" for w in res.warnings]):
            err.print(w, markup=False)
        fixes: list[dict[str, Any]] = []
        poses: list[Any] = []
        if loc is not None and tloc is not None and gl is not None:
            from reflectorcli.io.lidarlog import read_motion
            from reflectorcli.localize.track import track

            motion = read_motion(log)
            odom = mo0 = None
            mount = (0.0, 0.0, 0.0)
            times = np.array([fr.t for fr in frames], float)
            if motion is not None:
                if len(motion.odom_t):
                    odom = motion.odom_at(times)
                if len(motion.map_odom_t):
                    mo0 = tuple(float(v) for v in motion.map_odom[0])
                if motion.mount is not None:
                    mount = motion.mount
            poses = track(tloc, gl, [(d.ranges, d.bearings) for d in res.detections], times, odom=odom,
                          mount=mount, prior=pose0, map_odom=mo0, miss_prob=miss_prob)  # type: ignore[arg-type]
        if loc is not None and pose0 is not None:
            from reflectorcli.localize.output import fix_json

            p = pose0
            for k, d in enumerate(res.detections):
                f = loc.locate(p, d.ranges, d.bearings)
                if f.ok:
                    p = (f.x, f.y, f.heading)
                fixes.append({"frame": k, "t": _r6(frames[k].t), **fix_json(f, loc.ids_of)})
        if json_out:
            obj: dict[str, Any] = {
                "frames": len(frames),
                "detections": [
                    {"frame": k, "t": _r6(frames[k].t), "range_m": _r6(r), "bearing_deg": _r6(math.degrees(b)),
                     "hits": int(h), "intensity": float(i), "surface_range_m": _r6(s)}
                    for k, d in enumerate(res.detections)
                    for r, b, h, i, s in zip(d.ranges.tolist(), d.bearings.tolist(), d.hits.tolist(),
                                             d.intensity.tolist(), d.surface.tolist())
                ],
                "radius_m": radius,
                "threshold": float(res.threshold) if math.isfinite(res.threshold) else None,
                "threshold_method": res.threshold_method,
                "rejected_clusters": int(sum(d.rejected for d in res.detections)),
                "warnings": list(res.warnings),
            }
            if fixes:
                obj["fixes"] = fixes
            if loc is not None:
                obj["poses"] = [
                    {"frame": p.frame, "t": _r6(p.t), "ok": p.ok,
                     "x": _r6(p.pose[0]) if p.pose else None, "y": _r6(p.pose[1]) if p.pose else None,
                     "heading_deg": _r6(math.degrees(p.pose[2])) if p.pose else None,
                     "std_m": float(f"{p.std_m:.6g}") if p.std_m is not None and math.isfinite(p.std_m) else None,
                     "mode": p.mode, "reason": p.reason}
                    for p in poses]
            emit_json(obj)
            return
        from reflectorcli.report.console import FitTable

        n_det = np.array([len(d) for d in res.detections], int)
        thr = f"{res.threshold:g}" if math.isfinite(res.threshold) else "none"
        out.print(f"[bold]{log}[/]  {len(frames):,} frames · {int(n_det.sum()):,} reflector detections · "
                  f"threshold {thr} ({res.threshold_method}) · radius {radius * 1e3:g} mm")
        tab = FitTable(show_edge=False)
        for col in ("frame", "t s", "range m", "bearing °", "hits", "intensity", "surface m"):
            tab.add_column(col, justify="right")
        shown = 0
        for k, d in enumerate(res.detections):
            for r, b, h, i, s in zip(d.ranges, d.bearings, d.hits, d.intensity, d.surface):
                if shown < max_rows:
                    tab.add_row(str(k), f"{frames[k].t:.3f}", f"{r:.4f}", f"{math.degrees(b):.3f}", str(h),
                                f"{i:g}", f"{s:.4f}")
                shown += 1
        out.print(tab)
        if shown > max_rows:
            out.print(f"… {shown - max_rows:,} more detections (see --json or --rows)")
        if len(frames) and n_det.sum():
            # a steady reflector in a static recording: the spread over frames is the noise
            one = [d.ranges[int(np.argmax(d.hits))] for d in res.detections if len(d)]
            out.print(f"strongest reflector per frame: median range {np.median(one):.4f} m, "
                      f"spread (IQR) {np.subtract(*np.percentile(one, [75, 25])) * 1e3:.1f} mm")
        if loc is not None:
            from collections import Counter

            n_track = sum(1 for p in poses if p.ok and p.mode == "tracking")
            n_glob = sum(1 for p in poses if p.ok and p.mode == "global")
            why = Counter(p.reason or "" for p in poses if not p.ok)
            summary = FitTable(title=f"tracked against {locate_against}: {n_track + n_glob:,} of {len(poses):,} frames "
                                  f"located", title_justify="left", show_edge=False)
            summary.add_column("frames", justify="right")
            summary.add_column("how")
            summary.add_row(f"{n_track:,}", "tracking (odometry + association)" if odom is not None
                            else "tracking (from the previous fix)")
            summary.add_row(f"{n_glob:,}", "global localization")
            for r_, n_ in sorted(why.items(), key=lambda kv: (-kv[1], kv[0])):
                summary.add_row(f"{n_:,}", f"refused: {r_}")
            out.print(summary)
