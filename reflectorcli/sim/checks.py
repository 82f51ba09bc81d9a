"""The checks of a mission file's sections that describe the truth (``world:``, the faults of
``disturbance:``): located issues for bad entries, and the parsed shapes the run needs.

Kept apart from :mod:`reflectorcli.sim.truth` so that loading a mission (which the AGV's software
reads for its route) does not import the truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import shapely
from shapely import affinity

from ..errors import InputError, Issue, did_you_mean

__all__ = ["world_obstacles", "world_issues"]


def world_obstacles(specs: Sequence[Any], marked: Any, issues: list[Issue]) -> tuple[shapely.Polygon, ...]:
    """The ``world.obstacles`` entries as polygons (``repeat`` expanded); bad shapes are added to
    ``issues``, located."""
    out: list[shapely.Polygon] = []
    for oi, os_ in enumerate(specs):
        loc = ("world", "obstacles", oi)
        if os_.rect is not None:
            x0, y0, x1, y1 = os_.rect
            if not (x0 < x1 and y0 < y1):
                issues.append(marked.issue((*loc, "rect"), "rect is empty or inverted",
                                           "write [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax"))
                continue
            base = shapely.box(x0, y0, x1, y1)
        else:
            base = shapely.Polygon([(p[0], p[1]) for p in os_.polygon])
            if not base.is_valid or base.area <= 0:
                issues.append(marked.issue((*loc, "polygon"), "polygon is not valid or has no area",
                                           "list the corners in order around the outline, without crossing edges"))
                continue
        count, step = (os_.repeat.count, os_.repeat.step) if os_.repeat is not None else (1, (0.0, 0.0))
        for k in range(count):
            out.append(affinity.translate(base, k * step[0], k * step[1]) if k else base)
    return tuple(out)


def world_issues(spec: Any, path: Path, marked: Any, topo: Any, plan: Any,
                 load_layout: Any) -> tuple[Any, tuple[shapely.Polygon, ...], list[Issue]]:
    """Check a mission's ``world:`` section: ``(as-built layout or None, obstacles, issues)``."""
    w = spec.world
    issues: list[Issue] = []
    as_built = None
    if w.layout is not None:
        p = Path(w.layout)
        p = p if p.is_absolute() else path.parent / p
        if not p.is_file():
            issues.append(marked.issue(("world", "layout"), f"world layout file '{w.layout}' does not exist "
                                       f"(looked for {p})", "the path is relative to the mission file"))
        else:
            try:
                as_built = load_layout(p)
            except InputError as exc:
                issues.extend(exc.issues)
                as_built = None
            if as_built is not None and as_built.map_name != topo.name:
                issues.append(marked.issue(("world", "layout"), f"world layout is for map '{as_built.map_name}', "
                                           f"the mission's map is '{topo.name}'"))
    known = list(as_built.ids if as_built is not None else plan.ids)
    known_set = set(known)
    seen: set[str] = set()
    for k, rid in enumerate(w.missing):
        if rid not in known_set:
            guess = did_you_mean(rid, known)
            issues.append(marked.issue(("world", "missing", k), f"unknown reflector '{rid}' in the world's layout",
                                       f"did you mean '{guess}'?" if guess else "use ids from `reflectorcli layout`"))
        elif rid in seen:
            issues.append(marked.issue(("world", "missing", k), f"reflector '{rid}' is listed twice"))
        seen.add(rid)
    obstacles = world_obstacles(w.obstacles, marked, issues)
    return as_built, obstacles, issues
