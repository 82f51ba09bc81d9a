"""The mission simulator: vehicle, sensors, the AGV's software, and the tracking summary.

>>> from reflectorcli.sim import load_mission, simulate
>>> result = simulate(load_mission("missions/pick-run.yaml"))
>>> result.summary()["reached_goal"]
True
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from reflectorcli._lazy import lazy_exports

if TYPE_CHECKING:
    from reflectorcli.sim.mission import Leg, Mission, Straight, load_mission, override_paths
    from reflectorcli.sim.result import LegResult, RunResult, Trace, Tracking
    from reflectorcli.sim.runner import SCHEMES, resolve_scheme, simulate, time_limit

__all__ = ["Leg", "LegResult", "Mission", "RunResult", "SCHEMES", "Straight", "Trace", "Tracking",
           "load_mission", "override_paths", "resolve_scheme", "simulate", "time_limit"]

# each submodule is imported on first use of one of its names (see reflectorcli._lazy)
__getattr__, __dir__ = lazy_exports(__name__, {
    "mission": ["Leg", "Mission", "Straight", "load_mission", "override_paths"],
    "result": ["LegResult", "RunResult", "Trace", "Tracking"],
    "runner": ["SCHEMES", "resolve_scheme", "simulate", "time_limit"],
})
