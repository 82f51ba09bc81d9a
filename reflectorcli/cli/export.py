"""``reflectorcli export``: the road graph for a fleet manager (LIF, openTCS) or nav2."""

from __future__ import annotations

import enum
import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import UsageError
from .common import app, check_writable, emit_json, handled, out, plan_of, refuse_clobber

__all__ = ["export_cmd"]


class ExportFormat(str, enum.Enum):
    lif = "lif"
    opentcs = "opentcs"
    nav2 = "nav2"


def _timestamp(map_file: Path) -> str:
    """The export's time: ``SOURCE_DATE_EPOCH`` when set (reproducible builds), else the map
    file's modification time, so the same inputs give the same bytes."""
    import datetime as dt

    raw = os.environ.get("SOURCE_DATE_EPOCH")
    if raw is not None:
        try:
            epoch = int(raw)
        except ValueError:
            raise UsageError(f"SOURCE_DATE_EPOCH '{raw}' is not a whole number of seconds") from None
    else:
        epoch = int(map_file.stat().st_mtime)
    return dt.datetime.fromtimestamp(epoch, tz=dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


@app.command("export")
def export_cmd(
    map_file: Annotated[Path, typer.Argument(metavar="MAP", help="Map file (YAML), e.g. maps/paper-1m.yaml.")],
    fmt: Annotated[ExportFormat, typer.Option("--format", "-f", help="lif (VDMA LIF 1.0.0 JSON), opentcs (plant "
                                              "model 7.0.0 XML) or nav2 (route graph GeoJSON).")],
    output: Annotated[Path, typer.Option("-o", "--output", metavar="OUT", help="File to write.")],
    layout_file: Annotated[Optional[Path], typer.Option(
        "--layout", metavar="L.yaml", help="The layout (its version is the map id's version; tolerances come from "
                                           "it); default: generated from the map.")] = None,
    mission_file: Annotated[Optional[Path], typer.Option(
        "--mission", metavar="M.yaml", help="Take edge speeds from this mission's vehicle (speed_mps).")] = None,
    vehicle_type: Annotated[Optional[str], typer.Option(
        "--vehicle-type", metavar="ID", help="Vehicle type id for LIF's vehicleTypeId (default reflector-agv).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a summary.")] = False,
) -> None:
    """Write the road graph for a fleet manager or nav2, under the map id and layout version the
    layout file and the imk sheet carry (the reflector map goes beside it).

    Nodes are every road end, corner, crossing and named node; two directed edges per straight
    piece between them; stations and chargers from node tags. Node tolerances (openTCS point
    properties, nav2 node metadata) are 3x the position std `check` predicts there.

    Examples:

        reflectorcli export maps/paper-1m.yaml --format lif -o out/paper-1m.lif.json
        reflectorcli export maps/distribution-centre.yaml --format opentcs --mission missions/dc-dock-to-pick.yaml -o out/dc.xml
    """
    with handled():
        from reflectorcli.interchange.graph import DEFAULT_VEHICLE_TYPE, node_tolerances, site_graph
        from reflectorcli.io.files import atomic_write
        from reflectorcli.model.topology import load_map
        from reflectorcli.units import json_float

        check_writable(output, f"{fmt.value} export")
        refuse_clobber([(f"{fmt.value} export", output)], [map_file, layout_file, mission_file])
        if vehicle_type is not None and not vehicle_type.strip():
            raise UsageError("--vehicle-type is empty")
        topo = load_map(map_file)
        lay = plan_of(topo, layout_file)
        speed = None
        if mission_file is not None:
            from reflectorcli.sim.mission import load_mission

            mission = load_mission(mission_file)
            if mission.topo.name != topo.name:
                raise UsageError(f"mission '{mission_file}' runs on map '{mission.topo.name}', not '{topo.name}'",
                                 hint="give the mission's own map")
            speed = float(mission.spec.vehicle.speed_mps)
        g = site_graph(topo, lay, tolerances=node_tolerances(topo, lay), vehicle_type=vehicle_type or DEFAULT_VEHICLE_TYPE,
                       speed=speed, timestamp=_timestamp(map_file))
        if fmt is ExportFormat.lif:
            from reflectorcli.interchange.lif import lif_text as render
        elif fmt is ExportFormat.opentcs:
            from reflectorcli.interchange.opentcs import opentcs_xml as render
        else:
            from reflectorcli.interchange.nav2 import nav2_text as render
        text = render(g)
        try:
            atomic_write(output, text)
        except OSError as exc:
            raise UsageError(f"cannot write '{output}': {exc.strerror or exc}") from None
        tols = [n.tolerance for n in g.nodes if n.tolerance is not None]
        if json_out:
            emit_json({"map_id": g.map_id, "map_version": g.map_version, "format": fmt.value, "output": str(output),
                       "bytes": len(text.encode("utf-8")), "nodes": len(g.nodes), "edges": 2 * len(g.pieces),
                       "stations": len(g.stations), "speed_mps": speed,
                       "tolerance_m": {"min": json_float(min(tols)), "max": json_float(max(tols))} if tols else None,
                       "nodes_without_fix": sum(1 for n in g.nodes if n.tolerance is None)})
        else:
            out.print(f"[bold]Export[/bold] [bold cyan]{g.map_id}[/bold cyan] version {g.map_version} as {fmt.value}: "
                      f"{len(g.nodes):,} nodes, {2 * len(g.pieces):,} edges, {len(g.stations)} stations/chargers"
                      + (f", tolerances {min(tols) * 1000:.1f}-{max(tols) * 1000:.1f} mm (3 sigma)" if tols else ""))
            out.print(f"wrote {output}  (the reflector map beside it: `reflectorcli layout {map_file} -o LAYOUT.yaml`"
                      f" and `survey --format imk`, both carry version {g.map_version})")
