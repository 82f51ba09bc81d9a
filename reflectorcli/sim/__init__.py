"""The mission simulator: vehicle, sensors, the AGV's software, and the tracking summary.

>>> from reflectorcli.sim import load_mission, simulate
>>> result = simulate(load_mission("missions/pick-run.yaml"))
>>> result.summary()["reached_goal"]
True
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import ModuleType
from typing import TYPE_CHECKING, Any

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


#: the modules' places before the split into truth and the AGV's software (issue 20): imports of
#: the old names keep working and give the same module object (monkeypatching included)
MOVED = {
    "vehicle": "truth.vehicle", "sensors": "truth.sensors", "lidar_kernel": "truth.lidar_kernel",
    "world": "truth.world", "estimator": "agv.estimator", "ekf": "agv.ekf", "scan": "agv.scan",
    "control": "agv.control", "drive": "agv.drive",
}


class _MovedLoader(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(self.target)
        self.spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        module.__spec__ = self.spec  # the import machinery set the alias's; the module keeps its own


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        head, _, tail = fullname.rpartition(".")
        if head != __name__ or tail not in MOVED:
            return None
        new = f"{__name__}.{MOVED[tail]}"
        return importlib.machinery.ModuleSpec(fullname, _MovedLoader(new), is_package=False)


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.insert(0, _MovedFinder())
