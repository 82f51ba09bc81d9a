"""Built-in robustness studies (``batch --study NAME``): one disturbance swept over levels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from reflectorcli.errors import UsageError

__all__ = [
    "STUDIES",
    "Study",
    "StudyName",
    "study_levels",
    "STUDY_SUNLIGHT_ZONE",
    "study_level_sets",
    "GRID_SCHEMES",
    "grid_study_map",
    "grid_level_sets",
]


# ================================================================================ built-in studies


@dataclass(frozen=True)
class Study:
    """A sweep of one disturbance: the mission path it sets and the default levels."""

    name: str
    path: str
    levels: tuple[float, ...]
    label: str


class StudyName(StrEnum):
    """The built-in studies' names (``batch --study NAME``), in the order they are listed."""

    SUNLIGHT = "sunlight"
    MECHANICAL = "mechanical"
    GRID = "grid"
    FAULTS = "faults"


#: Built-in robustness studies (``batch --study NAME``), by name.
STUDIES: dict[str, Study] = {s.name: s for s in (
    Study(StudyName.SUNLIGHT.value, "disturbance.sunlight_scale", (0.0, 1.0, 2.0, 4.0, 8.0),
          "sunlight scale (x the map's false returns per scan)"),
    Study(StudyName.MECHANICAL.value, "vehicle.wheel_radius_mismatch", (0.0, 0.005, 0.01, 0.02, 0.04),
          "wheel-radius mismatch (right wheel, relative)"),
)}


def study_levels(name: str, levels: Sequence[float] | None = None) -> tuple[Study, tuple[float, ...]]:
    """The study called ``name`` and its levels (``levels`` replaces the defaults)."""
    if name not in STUDIES:
        from reflectorcli.errors import did_you_mean

        guess = did_you_mean(name, STUDIES)
        raise UsageError(f"unknown study '{name}'",
                         hint=f"did you mean '{guess}'?" if guess else f"use one of {', '.join(STUDIES)}")
    study = STUDIES[name]
    chosen = tuple(float(v) for v in levels) if levels else study.levels
    if name == "grid":  # each spacing with both schemes: the levels repeat, limit first
        chosen = tuple(v for v in chosen for _ in GRID_SCHEMES)
    if not chosen:
        raise UsageError("a study needs at least one level")
    for v in chosen:
        if not math.isfinite(v):
            raise UsageError(f"study level {v} is not a finite number")
    return study, chosen


#: Id of the interference zone the sunlight study adds when the mission has none.
STUDY_SUNLIGHT_ZONE = "study-sunlight"


def study_level_sets(mission: Any, study: Study, levels: Sequence[float]) -> tuple[list[dict[str, Any]], str | None]:
    """The fixed overrides of each level of ``study`` and a note on what the study added.

    Sunlight scales the false returns of the map's (and the mission's) interference zones; a
    mission with no zone at all would sweep nothing, so the study then adds one zone over the
    whole map with one false return per scan at level 1.
    """
    if study.name == "grid":
        return grid_level_sets(mission, levels)
    if study.name == "faults":
        from .faults import fault_level_sets

        sets, _draws, note_f = fault_level_sets(mission, levels)
        return sets, note_f
    base: dict[str, Any] = {}
    note = None
    if study.name == "sunlight":
        extra = list(mission.spec.disturbance.interference)
        if not mission.topo.interference and not extra:
            x0, y0, x1, y1 = mission.topo.bounds(margin=1.0)
            zone = {"id": STUDY_SUNLIGHT_ZONE, "rect": [float(x0), float(y0), float(x1), float(y1)],
                    "false_per_scan": 1.0}
            base = {"disturbance.interference": [zone]}
            note = ("the mission's map has no interference zone: the study adds one over the whole map, "
                    "one false return per scan at level 1")
    return [{**base, study.path: float(v)} for v in levels], note


# ================================================================================ the grid study (issue 13)
#: ``batch --study grid``: the paper's claim "the limit scheme suffices on grids of 1 m and more,
#: the optimised (PID) scheme is needed on fine ones", one mission on each spacing with both schemes.
GRID_SCHEMES = ("limit", "pid")
STUDIES[StudyName.GRID.value] = Study(StudyName.GRID.value, "grid.spacing_m", (0.5, 1.0, 2.0),
                                      "grid spacing (m) of a study map, each with both schemes")
_GRID_DIRS: list[Any] = []
#: ``batch --study faults`` (issue 20): a forward slip of the level's size at a random place
STUDIES[StudyName.FAULTS.value] = Study(StudyName.FAULTS.value, "disturbance.slips", (0.1, 0.3, 0.6, 1.0),
                                        "slip (m, forward) at a random place along the route")


def grid_study_map(spacing: float, template: Any) -> dict[str, Any]:
    """The study's map on a grid of ``spacing``: a 24 x 8 m loop with a middle cross road, 1 m
    roads, shelves inside the loop clear of the reflector rows, every coordinate a multiple of
    2 m (a lattice point of every studied spacing); lidar and reflectors as in ``template``."""
    lid = template.topo.lidar
    refl = template.topo.reflectors
    return {
        "name": f"grid-study-{spacing:g}m",
        "grid": {"spacing_m": float(spacing), "origin": [0, 0]},
        "road_width_m": 1.0,
        "nodes": [{"id": "CHG1", "at": [4, 0], "tags": ["charger"]}, {"id": "G1", "at": [20, 8], "tags": ["station"]},
                  {"id": "G2", "at": [12, 4], "tags": ["station"]}],
        "roads": [{"id": "south", "points": [[0, 0], [24, 0]]}, {"id": "north", "points": [[0, 8], [24, 8]]},
                  {"id": "west", "points": [[0, 0], [0, 8]]}, {"id": "east", "points": [[24, 0], [24, 8]]},
                  {"id": "middle", "points": [[12, 0], [12, 8]]}],
        "obstacles": [{"id": "rack-w", "kind": "shelf", "rect": [1, 1, 11, 7]},
                      {"id": "rack-e", "kind": "shelf", "rect": [13, 1, 23, 7]}],
        "reflectors": {"diameter_m": float(refl.diameter), "height_m": float(refl.height)},
        "lidar": {"max_range_m": float(lid.max_range), "min_range_m": float(lid.min_range),
                  "resolution_deg": math.degrees(lid.resolution), "range_noise_m": float(lid.range_noise),
                  "bearing_noise_deg": math.degrees(lid.bearing_noise), "rate_hz": float(lid.rate_hz),
                  "mount_x_m": float(lid.mount_x)},
    }


def grid_level_sets(mission: Any, spacings: Sequence[float]) -> tuple[list[dict[str, Any]], str | None]:
    """Level sets of the grid study: the mission's vehicle, sensors and control on the study map of
    each spacing (written to a temporary folder kept until the process ends), start at its
    charger, goals along the loop and the cross road, each with ``control.scheme`` limit and pid (``spacings`` holds
    each spacing once per scheme, as :func:`study_levels` expands it)."""
    import atexit
    import json
    import tempfile

    if not _GRID_DIRS:
        tmp = tempfile.TemporaryDirectory(prefix="reflectorcli-grid-")
        _GRID_DIRS.append(tmp)
        atexit.register(tmp.cleanup)
    folder = Path(_GRID_DIRS[0].name)
    sets: list[dict[str, Any]] = []
    for k, spacing in enumerate(spacings):
        path = folder / f"grid-{spacing:g}.yaml"
        path.write_text(json.dumps(grid_study_map(spacing, mission)), encoding="utf-8")  # JSON is YAML
        sets.append({"map": str(path), "layout": None, "start": {"case": "charger", "node": "CHG1"},
                     "goals": ["G1", "G2", "CHG1"], "jobs": None,
                     "control.scheme": GRID_SCHEMES[k % len(GRID_SCHEMES)]})
    note = ("the study drives the mission's vehicle, sensors and control on a 24 x 8 m loop map at each "
            "spacing (the mission's own map need not fit every grid); the map files live in a temporary "
            "folder of this process, so a remote --scheduler cannot read them")
    return sets, note
