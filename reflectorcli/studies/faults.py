"""``batch --study faults``: slips of growing magnitude at random places along the route.

Each level is a slip of that many metres, forward in the vehicle frame (the wheels slip on a wet
floor, or a forklift pushes it along), at a distance along the route drawn per run from the
run's seed (uniform over the route, one metre clear of each end): the level set fixes
``disturbance.slips`` and each run draws ``disturbance.slips.0.at_m``. Per level the study reports
the four outcomes of the issue "Faults that lose the pose": goal reached, safe stop, wrong reset
(a reset or relocalization more than 0.1 m from the truth), off road.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["SLIP_AT_PATH", "fault_level_sets", "fault_rates"]

#: the per-run draw of the study: where along the route the slip happens
SLIP_AT_PATH = "disturbance.slips.0.at_m"


def fault_level_sets(mission: Any, levels: Sequence[float]) -> tuple[list[dict[str, Any]], dict[str, tuple[float, float]],
                                                                     str]:
    """The level sets (one slip of each magnitude), the per-run draw range of its place, and a
    note."""
    route = float(mission.route_length)
    lo, hi = (1.0, route - 1.0) if route > 2.0 else (0.0, route)
    sets = [{"disturbance.slips": [{"at_m": lo, "dx_m": float(v), "dy_m": 0.0, "dheading_deg": 0.0,
                                    "at": None}]} for v in levels]
    note = (f"one forward slip of the level's size per run, at a random place along the route "
            f"({lo:g}-{hi:g} m of {route:g} m)")
    return sets, {SLIP_AT_PATH: (lo, hi)}, note


def fault_rates(records: Sequence[Any]) -> dict[str, Any]:
    """The outcomes of a level's runs, as counts and shares of the runs with a summary."""
    sums = [r.summary for r in records if r.summary is not None]
    n = len(sums)

    def share(k: int) -> float | None:
        return round(k / n, 6) if n else None

    reached = sum(bool(s.get("reached_goal")) and bool(s.get("on_road", True)) for s in sums)
    stopped = sum(s.get("stopped") is not None for s in sums)
    wrong = sum((s.get("localization", {}).get("wrong_resets") or 0) > 0 for s in sums)
    off = sum(not s.get("on_road", True) for s in sums)
    lost = sum(s.get("localization", {}).get("lost_events") or 0 for s in sums)
    reloc = sum((s.get("localization", {}).get("relocalizations") or {}).get("ok", 0) for s in sums)
    return {"runs": n, "reached": reached, "safe_stop": stopped, "wrong_reset": wrong, "off_road": off,
            "rates": {"reached": share(reached), "safe_stop": share(stopped), "wrong_reset": share(wrong),
                      "off_road": share(off)},
            "lost_events": lost, "relocalizations_ok": reloc}
