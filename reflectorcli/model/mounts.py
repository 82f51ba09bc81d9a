"""Mounting places a map declares (``mounts:``, issue 14), expanded to candidate spots.

A polyline mount gives a candidate every ``pitch_m`` of arc length from its first point (the
last point only when the length is a whole number of pitches, within 1 µm); an ``at`` mount
gives one. A flat reflector faces away from the surface it is on: along a polyline, the normal
of its piece on the side that is not inside an obstacle (the side towards the nearest road
centre line when neither or both are); at a spot, away from the obstacle whose boundary it
touches (else towards the nearest road centre line). ``facing_deg`` overrides either.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import shapely
from shapely.ops import nearest_points

from reflectorcli.errors import Issue
from reflectorcli.io.yamlio import Marked

__all__ = ["MountSpot", "expand_mounts"]

_PROBE = 0.02  # metres off the surface to tell its sides apart
_PITCH_TOL = 1e-6


@dataclass(frozen=True)
class MountSpot:
    """One candidate spot of a mount: its id (``<mount>.<k>`` on a polyline), shape and place."""

    id: str
    mount: str
    kind: str  # wall | column | upright | other
    x: float
    y: float
    type: str  # cylinder | flat
    size: float  # diameter (cylinder) or width (flat), metres
    facing: float  # radians, the flat reflector's normal (0 for a cylinder)


def _polyline_spots(points: Sequence[Sequence[float]], pitch: float) -> list[tuple[float, float, float, float]]:
    """(x, y, ux, uy) every ``pitch`` along the polyline (u the direction of the piece it is on)."""
    out: list[tuple[float, float, float, float]] = []
    pieces = []
    acc = 0.0
    for a, b in zip(points[:-1], points[1:]):
        ln = math.hypot(b[0] - a[0], b[1] - a[1])
        if ln > 0:
            pieces.append((acc, ln, a, b))
            acc += ln
    total = acc
    k = 0
    while k * pitch <= total + _PITCH_TOL:
        s = min(k * pitch, total)
        for s0, ln, a, b in pieces:
            if s <= s0 + ln + 1e-12 or (s0, ln, a, b) == pieces[-1]:
                f = min(max((s - s0) / ln, 0.0), 1.0)
                ux, uy = (b[0] - a[0]) / ln, (b[1] - a[1]) / ln
                out.append((a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), ux, uy))
                break
        k += 1
    return out


def expand_mounts(mounts: Sequence[Any], obstacles: Sequence[Any], road_lines: Sequence[Any], defaults: Any,
                  marked: Marked, issues: list[Issue]) -> tuple[MountSpot, ...]:
    """Candidate spots of every mount; problems (a flat mount with no width) appended to ``issues``."""
    polys = [o.polygon for o in obstacles]
    tree = shapely.STRtree(polys) if polys else None
    roads = shapely.union_all(list(road_lines)) if road_lines else None

    def inside(x: float, y: float) -> bool:
        if tree is None:
            return False
        return len(tree.query(shapely.Point(x, y), predicate="within")) > 0

    def road_dist(x: float, y: float) -> float:
        return float(shapely.distance(roads, shapely.Point(x, y))) if roads is not None else 0.0

    def towards_road(x: float, y: float) -> float:
        if roads is None:
            return 0.0
        _, q = nearest_points(shapely.Point(x, y), roads)
        return math.atan2(q.y - y, q.x - x)

    from reflectorcli.model import budget

    total = 0.0
    for mi, m in enumerate(mounts):  # counted before any is expanded
        if m is not None:
            total += 1.0 if m.at is not None else budget.count_polyline(m.points, float(m.pitch_m))
            budget.refuse(marked, ("mounts", mi, "pitch_m") if m.at is None else ("mounts", mi),
                          "mount candidates", total)
    out: list[MountSpot] = []
    for mi, m in enumerate(mounts):
        if m is None:
            continue
        kind = m.type or defaults.type
        if kind == "flat":
            size = m.width_m if m.width_m is not None else defaults.width_m
            if size is None:
                issues.append(marked.issue(("mounts", mi), f"mount '{m.id}' holds flat reflectors but no width_m "
                                           "is given", "set width_m here or in the reflectors: section"))
                continue
        else:
            if m.width_m is not None:
                issues.append(marked.issue(("mounts", mi, "width_m"), "width_m is for flat reflectors",
                                           "use diameter_m for a cylinder, or set type: flat"))
                continue
            size = m.diameter_m if m.diameter_m is not None else defaults.diameter_m
        given = math.radians(float(m.facing_deg)) if m.facing_deg is not None else None
        if m.at is not None:
            x, y = float(m.at[0]), float(m.at[1])
            facing = 0.0
            if kind == "flat":
                facing = given if given is not None else _away_from_surface(x, y, polys, towards_road)
            out.append(MountSpot(m.id, m.id, m.kind, x, y, kind, float(size), facing))
            continue
        spots = _polyline_spots(m.points, float(m.pitch_m))
        for k, (x, y, ux, uy) in enumerate(spots):
            facing = 0.0
            if kind == "flat":
                if given is not None:
                    facing = given
                else:
                    lx, ly = -uy, ux  # left normal of the piece
                    left_in = inside(x + _PROBE * lx, y + _PROBE * ly)
                    right_in = inside(x - _PROBE * lx, y - _PROBE * ly)
                    if left_in != right_in:
                        nx, ny = (-lx, -ly) if left_in else (lx, ly)
                    elif road_dist(x + _PROBE * lx, y + _PROBE * ly) <= road_dist(x - _PROBE * lx, y - _PROBE * ly):
                        nx, ny = lx, ly
                    else:
                        nx, ny = -lx, -ly
                    facing = math.atan2(ny, nx)
            out.append(MountSpot(f"{m.id}.{k}", m.id, m.kind, x, y, kind, float(size), facing))
    return tuple(out)


def _away_from_surface(x: float, y: float, polys: Sequence[Any], towards_road: Any) -> float:
    p = shapely.Point(x, y)
    for poly in polys:
        if poly.boundary.distance(p) <= 1e-6:
            c = poly.centroid
            if math.hypot(x - c.x, y - c.y) > 1e-9:
                return math.atan2(y - c.y, x - c.x)
    return float(towards_road(x, y))
