"""The mission simulator: vehicle, sensors, the AGV's software, and the tracking summary.

>>> from reflectorcli.sim import load_mission, simulate          # doctest: +SKIP
>>> result = simulate(load_mission("missions/pick-run.yaml"))    # doctest: +SKIP
>>> result.summary()["reached_goal"]                             # doctest: +SKIP
True
"""

from __future__ import annotations

from .mission import Leg, Mission, Straight, load_mission, override_paths
from .result import LegResult, RunResult, Trace, Tracking
from .runner import SCHEMES, resolve_scheme, simulate, time_limit

__all__ = [
    "Leg",
    "LegResult",
    "Mission",
    "RunResult",
    "SCHEMES",
    "Straight",
    "Trace",
    "Tracking",
    "load_mission",
    "override_paths",
    "resolve_scheme",
    "simulate",
    "time_limit",
]
