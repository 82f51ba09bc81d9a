"""Missions on maps/paper-1m.yaml written to a temporary folder (a helper module, no tests)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
PAPER_MAP = ROOT / "maps" / "paper-1m.yaml"

#: the mechanical errors of issue 13
ERRORS: dict[str, Any] = {"vehicle": {"wheel_radius_mismatch": 0.02, "heading_bias_deg_per_m": 0.3},
                          "sensors": {"compass_bias_deg": 0.5}}


def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = json.loads(json.dumps(a))
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def write(tmp_path: Path, extra: dict[str, Any], name: str = "m.yaml") -> Path:
    base = {"name": "paper-case", "map": str(PAPER_MAP), "seed": 7, "start": {"case": "charger", "node": "CHG1"},
            "goals": ["P1", "CHG1"], "sensors": {"miss_prob": 0.05}}
    data = {k: v for k, v in merge(base, extra).items() if v is not None}  # None drops a key (goals for jobs)
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")
    return path
