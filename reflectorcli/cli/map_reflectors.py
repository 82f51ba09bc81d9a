"""``reflectorcli map-reflectors``: as-built reflector positions from a recorded drive."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from .common import EXIT_FAIL, app, check_plot, check_writable, emit_json, handled, out, refuse_clobber
from .progress import Quiet


@app.command("map-reflectors")
def map_reflectors_cmd(
    bag: Annotated[Path, typer.Argument(metavar="BAG", help="The drive: ROS 2 bag directory (.db3/.mcap) or ROS 1 "
                                                           ".bag, with /scan, /odom and /tf.")],
    map_file: Annotated[Path, typer.Option("--map", metavar="MAP", help="Map file (lidar, obstacles; the plan "
                                                                        "unless --plan).")],
    plan_file: Annotated[Optional[Path], typer.Option("--plan", metavar="LAYOUT",
                                                      help="The planned layout (default: the map's).")] = None,
    output: Annotated[Optional[Path], typer.Option("-o", "--output", metavar="ASBUILT.layout.yaml",
                                                   help="Write the as-built layout (loads in check --layout and as "
                                                        "a mission's world: {layout: ...}).")] = None,
    tolerance_m: Annotated[float, typer.Option("--tolerance-m", min=0.0,
                                               help="Largest deviation from the plan that passes (m).")] = 0.02,
    start: Annotated[Optional[str], typer.Option("--start", metavar="X,Y,HEADING_DEG",
                                                 help="The vehicle's map pose at the first scan, when the bag has "
                                                      "no map -> odom transform.")] = None,
    topic: Annotated[Optional[str], typer.Option("--topic", help="LaserScan topic of a bag with several.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
    plot: Annotated[Optional[Path], typer.Option("--plot", metavar="F.svg|png",
                                                 help="Plan against estimate, deviation arrows magnified.")] = None,
    quiet: Quiet = False,
) -> None:
    """Map the reflectors of a site from one drive: detections associated with the plan from the
    odometry, then one joint least-squares adjustment of the poses and the reflector positions
    (robust), the gauge fixed by the plan as a whole. Reports each reflector's estimate, std and
    deviation, the missing and the unexpected ones; exit 1 when anything is missing, unexpected
    or beyond --tolerance-m.

    Example:

        reflectorcli map-reflectors out/drive --map maps/paper-1m.yaml -o out/asbuilt.layout.yaml --tolerance-m 0.05
    """
    with handled():
        from reflectorcli.mapping import map_reflectors
        from reflectorcli.model.layout import load_layout, write_layout
        from reflectorcli.model.topology import load_map
        from reflectorcli.planning.placement import generate_layout

        from ..errors import UsageError
        from .progress import StageProgress

        check_writable(output, "as-built layout")
        check_plot(plot)
        refuse_clobber([("as-built layout", output), ("plot", plot)], [bag, map_file, plan_file])
        pose0 = None
        if start is not None:
            try:
                vals = [float(v) for v in start.split(",")]
            except ValueError:
                vals = []
            if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
                raise UsageError(f"--start must be x,y,heading_deg (three numbers), got {start!r}",
                                 hint="e.g. --start 0,0,90")
            pose0 = (vals[0], vals[1], math.radians(vals[2]))
        topo = load_map(map_file)
        plan = load_layout(plan_file) if plan_file is not None else generate_layout(topo)
        if plan.map_name != topo.name:
            raise UsageError(f"--plan is for map '{plan.map_name}', --map is '{topo.name}'")
        stage = StageProgress("map-reflectors")
        try:
            res = map_reflectors(bag, plan, topo.lidar, obstacles=[o.polygon for o in topo.obstacles],
                                 tolerance=tolerance_m, start=pose0, topic=topic, progress=stage)
        finally:
            stage.close()
        if output is not None:
            built = res.as_built(topo)
            write_layout(built, output, origin=f"as built, mapped by `reflectorcli map-reflectors` from {bag.name}")
        if plot is not None:
            from ..report.mapping_plot import plot_mapping

            plot_mapping(res, topo, plot)
        if json_out:
            emit_json(res.to_json_dict())
        else:
            import numpy as np

            e = res.estimated
            dev = np.hypot(*res.deviation[e].T) if e.any() else np.zeros(0)
            out.print(f"[bold]{bag}[/]  {int(e.sum())} reflectors estimated from {res.stats['poses']} scans "
                      f"({res.stats['observations']:,} detections), {len(res.not_covered)} not covered by the drive")
            if len(dev):
                out.print(f"deviation from the plan: RMS {1000 * math.sqrt(float(np.mean(dev ** 2))):.1f} mm, "
                          f"max {1000 * float(dev.max()):.1f} mm; median std {1000 * float(np.median(res.std[e])):.1f} mm")
            for rid in res.out_of_tolerance:
                k = plan.ids.index(rid)
                dx, dy = res.deviation[k]
                out.print(f"  beyond {tolerance_m * 1000:g} mm: {rid}  dx {dx * 1000:+.1f} mm  dy {dy * 1000:+.1f} mm")
            for rid in res.missing:
                out.print(f"  missing: {rid}")
            for (x, y), s in zip(res.unexpected_xy.tolist(), res.unexpected_std.tolist()):
                out.print(f"  unexpected: ({x:.3f}, {y:.3f}) ± {s * 1000:.1f} mm")
            for path, what in ((output, "as-built layout"), (plot, "drawing")):
                if path is not None:
                    out.print(f"wrote {what} {path}")
        if not res.ok:
            raise typer.Exit(EXIT_FAIL)
