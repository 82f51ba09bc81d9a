"""Small maps and missions written to a temporary folder, for the simulator tests (no tests here)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

#: A 20 m road along x with a charger at its west end and a goal at its east end, no obstacles.
LINE_MAP: dict[str, Any] = {
    "name": "line",
    "grid": {"spacing_m": 1.0},
    "road_width_m": 1.0,
    "nodes": [{"id": "CHG1", "at": [0, 0], "tags": ["charger"]}, {"id": "G", "at": [20, 0], "tags": ["station"]}],
    "roads": [{"id": "r", "points": [[0, 0], [20, 0]]}],
    "lidar": {"max_range_m": 30, "range_noise_m": 0.0, "bearing_noise_deg": 0.0, "rate_hz": 10, "mount_x_m": 0.3},
}

#: Perfect vehicle and sensors: every error and noise off.
PERFECT: dict[str, Any] = {
    "vehicle": {"speed_mps": 1.0, "slow_speed_mps": 0.3, "wheel_radius_mismatch": 0.0,
                "heading_bias_deg_per_m": 0.0, "steering_lag_s": 0.2},
    "sensors": {"compass_noise_deg": 0.0, "gyro_noise_deg_s": 0.0, "odometer_noise": 0.0, "miss_prob": 0.0},
}


def deep_merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = json.loads(json.dumps(a))
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def write_case(tmp_path: Path, mission: dict[str, Any], map_data: dict[str, Any] | None = None,
               name: str = "m.yaml") -> Path:
    """Write ``map.yaml`` (JSON is YAML) and a mission file referring to it; the mission's path."""
    (tmp_path / "map.yaml").write_text(json.dumps(map_data if map_data is not None else LINE_MAP), encoding="utf-8")
    base = {"name": "case", "map": "map.yaml", "seed": 1, "start": {"case": "charger", "node": "CHG1"},
            "goals": ["G"]}
    path = tmp_path / name
    path.write_text(json.dumps(deep_merge(base, mission)), encoding="utf-8")
    return path


#: A small mission on LINE_MAP whose lines the mission-error tests replace by number.
MISSION_LINES = [
    "name: bad",                                # 1
    "map: map.yaml",                            # 2
    "start: {case: charger, node: CHG1}",       # 3
    "goals: [G]",                               # 4
    "vehicle:",                                 # 5
    "  speed_mps: 1.0",                         # 6
    "sensors:",                                 # 7
    "  miss_prob: 0.0",                         # 8
]
