"""Simulated drives written as bags, shared by tests/io and tests/mapping (a plain module)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from helpers_sim import LINE_MAP, PERFECT, deep_merge, write_case

#: the line map with a real lidar's noise, a shelf north of the road and a wall south of it
BAG_MAP: dict[str, Any] = deep_merge(LINE_MAP, {
    "lidar": {"range_noise_m": 0.01, "bearing_noise_deg": 0.1, "max_range_m": 30},
    "obstacles": [{"id": "rack", "kind": "shelf", "rect": [1, 1, 19, 2]},
                  {"id": "wall", "kind": "wall", "rect": [-2, -2.2, 22, -2]}],
})


def bag_mission(tmp_path: Path, world: dict[str, Any] | None = None, map_data: dict[str, Any] | None = None,
                **more: Any) -> Path:
    """A mission on :data:`BAG_MAP` (or ``map_data``), perfect vehicle, optional ``world``."""
    m = deep_merge(PERFECT, {"sensors": {"odometer_noise": 0.001, "gyro_noise_deg_s": 0.05,
                                         "compass_noise_deg": 0.5}})
    if world is not None:
        m["world"] = world
    return write_case(tmp_path, deep_merge(m, more), map_data if map_data is not None else BAG_MAP)


#: the mapping scenario of issue 15 on pick-run (paper-1m): three moved by 10 cm, one missing, one unexpected
#: (on the route: west road, aisle y = 6 to P1, east road, aisle y = 12 to P2, west road home)
MOVED = {"R_10.5_5.5": (0.1, 0.0), "R_25.5_6.5": (0.0, -0.1), "R_5.5_12.5": (0.07, 0.07)}
MISSING = "R_15.5_5.5"
UNEXPECTED = (14.0, 6.5)


def perturbed_pick_run(tmp_path: Path, install_error_m: float = 0.01) -> Path:
    """pick-run with a world: an as-built layout (moved reflectors, one unexpected), a placement
    error of ``install_error_m``, one reflector missing. Returns the mission's path."""
    import numpy as np

    from helpers_cli import ROOT
    from reflectorcli.model.layout import write_layout
    from reflectorcli.model.topology import load_map
    from reflectorcli.planning.placement import generate_layout
    from dataclasses import replace

    map_path = ROOT / "maps" / "paper-1m.yaml"
    plan = generate_layout(load_map(map_path))
    xy = plan.xy.copy()
    for rid, (dx, dy) in MOVED.items():
        xy[plan.ids.index(rid)] += (dx, dy)
    built = replace(plan, ids=plan.ids + ("NEW1",), xy=np.vstack([xy, UNEXPECTED]), road=plan.road + (None,),
                    node=plan.node + (None,), side=plan.side + ("surveyed",))
    write_layout(built, tmp_path / "built.layout.yaml")
    text = (ROOT / "missions" / "pick-run.yaml").read_text().replace("../maps/paper-1m.yaml", str(map_path))
    # the placement error fails the corner calibration at the charger: since issue 23 that ends the
    # run unless the mission goes on from the node's pose
    text = text.replace("start: {case: charger, node: CHG1}", "start: {case: charger, node: CHG1, assume_pose: true}")
    text += (f"world:\n  layout: built.layout.yaml\n  install_error_m: {install_error_m}\n"
             f"  missing: [{MISSING}]\n")
    path = tmp_path / "pick-world.yaml"
    path.write_text(text)
    return path
