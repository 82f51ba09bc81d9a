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

__all__ = ["world_obstacles", "world_issues", "fault_issues", "KIDNAP_NODE_TOL_M"]

#: a kidnap's ``to`` must be this close to a node of the road graph (the AGV goes on from there)
KIDNAP_NODE_TOL_M = 0.1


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


def fault_issues(spec: Any, marked: Any, topo: Any, world_ids: Sequence[str], n_goals: int) -> list[Issue]:
    """Check the faults of a mission (``disturbance.slips``, ``kidnaps``, ``movers``,
    ``world.degraded``, ``world.knocked``): located issues."""
    import math

    issues: list[Issue] = []
    d = spec.disturbance
    for k, s in enumerate(d.slips):
        if (s.at is None) == (s.at_m is None):
            issues.append(marked.issue(("disturbance", "slips", k), "give exactly one of 'at' or 'at_m'",
                                       "at: [x, y] (where the vehicle passes) or at_m: D (after D metres driven)"))
        elif s.dx_m == 0 and s.dy_m == 0 and s.dheading_deg == 0:
            issues.append(marked.issue(("disturbance", "slips", k), "the slip moves nothing",
                                       "set dx_m, dy_m or dheading_deg"))
    for k, kd in enumerate(d.kidnaps):
        if kd.after_goal > n_goals:
            issues.append(marked.issue(("disturbance", "kidnaps", k, "after_goal"),
                                       f"after_goal {kd.after_goal} but the mission has {n_goals} goal(s)",
                                       f"use 1..{n_goals}"))
        x, y = kd.to[0], kd.to[1]
        best = min(topo.nodes, key=lambda n: math.hypot(n.x - x, n.y - y)) if topo.nodes else None
        if best is None or math.hypot(best.x - x, best.y - y) > KIDNAP_NODE_TOL_M:
            hint = (f"the nearest node is '{best.id}' at [{best.x:g}, {best.y:g}]" if best is not None
                    else "the map has no nodes")
            issues.append(marked.issue(("disturbance", "kidnaps", k, "to"),
                                       f"[{x:g}, {y:g}] is not within {KIDNAP_NODE_TOL_M:g} m of a node "
                                       "(the AGV goes on from a node)", hint))
    seen: set[str] = set()
    for k, m in enumerate(d.movers):
        if m.id in seen:
            issues.append(marked.issue(("disturbance", "movers", k, "id"), f"mover '{m.id}' is listed twice"))
        seen.add(m.id)
        if len(m.path) > 1 and m.speed_mps <= 0:
            issues.append(marked.issue(("disturbance", "movers", k, "speed_mps"), "a mover with a path needs a speed",
                                       "set speed_mps > 0, or give one point for a mover that stands"))
    known = list(world_ids)
    known_set = set(known)
    for key in ("degraded", "knocked"):
        twice: set[str] = set()
        for k, e in enumerate(getattr(spec.world, key)):
            if e.id not in known_set:
                guess = did_you_mean(e.id, known)
                issues.append(marked.issue(("world", key, k, "id"), f"unknown reflector '{e.id}' in the world's layout",
                                           f"did you mean '{guess}'?" if guess else "use ids from `reflectorcli layout`"))
            elif e.id in twice:
                issues.append(marked.issue(("world", key, k, "id"), f"reflector '{e.id}' is listed twice"))
            elif e.id in spec.world.missing:
                issues.append(marked.issue(("world", key, k, "id"), f"reflector '{e.id}' is also listed as missing"))
            twice.add(e.id)
    return issues
