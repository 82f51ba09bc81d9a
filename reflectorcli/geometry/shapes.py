"""Reflector shapes and the lidar's sensing parameters, as arrays.

:class:`Reflectors` holds cylinders (diameter) and flat tape (width, facing, acceptance angle)
one entry per reflector; :class:`LidarRule` the range, field of view, resolution and beam
footprint of rule 1-5 (:mod:`reflectorcli.geometry.visibility`); :func:`shapes_of` the shapes
of a map's layout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.angles import TWO_PI

__all__ = ["CYLINDER", "FLAT", "REFLECTOR_TYPES", "Reflectors", "LidarRule", "shapes_of"]


#: reflector kinds (``Reflectors.kind``)
CYLINDER, FLAT = 0, 1


REFLECTOR_TYPES = {"cylinder": CYLINDER, "flat": FLAT}


F = NDArray[np.float64]
#: a point or direction: ``(x, y)`` as a sequence or an array
Vec = Union[Sequence[float], NDArray[np.float64]]


def _columns(n: int, kind: int, size: Any, facing: Any, max_incidence: Any
             ) -> tuple[NDArray[np.int8], F, F, F]:
    """Per-reflector columns from scalars or arrays (broadcast to ``n``)."""
    def col(v: Any) -> F:
        return np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy()

    return np.full(n, kind, dtype=np.int8), col(size), col(facing), col(max_incidence)


@dataclass(frozen=True, eq=False)
class Reflectors:
    """Reflector shapes as arrays (one entry per reflector).

    ``size`` is a cylinder's diameter or a flat reflector's width (metres); ``facing`` a flat
    reflector's normal (radians, map frame; unused for cylinders); ``max_incidence`` the largest
    angle between that normal and the direction to the lidar at which it still returns light.

    >>> r = Reflectors.cylinders([[0, 1], [2, 0]], 0.08)
    >>> len(r), float(r.half[0])
    (2, 0.04)
    """

    xy: F
    kind: NDArray[np.int8]
    size: F
    facing: F
    max_incidence: F

    def __post_init__(self) -> None:
        xy = np.ascontiguousarray(self.xy, dtype=float).reshape(-1, 2)
        n = len(xy)
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "kind", np.broadcast_to(np.asarray(self.kind, dtype=np.int8), (n,)).copy())
        for name in ("size", "facing", "max_incidence"):
            object.__setattr__(self, name, np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy())
        if np.any(self.size <= 0):
            raise ValueError("reflector sizes must be positive")

    @classmethod
    def cylinders(cls, xy: Any, diameter: Any = 0.08) -> "Reflectors":
        """Cylinders of the given diameter(s) at ``xy``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return cls(xy, *_columns(len(xy), CYLINDER, diameter, 0.0, math.radians(60.0)))

    @classmethod
    def flats(cls, xy: Any, width: Any, facing: Any, max_incidence: Any = math.radians(60.0)) -> "Reflectors":
        """Flat reflectors (tape) of width ``width`` facing ``facing`` (radians) at ``xy``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return cls(xy, *_columns(len(xy), FLAT, width, facing, max_incidence))

    def __len__(self) -> int:
        return len(self.xy)

    @property
    def half(self) -> F:
        """Half the size: a cylinder's radius, half a flat reflector's width."""
        return self.size / 2.0

    @property
    def all_cylinders(self) -> bool:
        return not bool(np.any(self.kind == FLAT))

    def take(self, idx: Any) -> "Reflectors":
        return Reflectors(self.xy[idx], self.kind[idx], self.size[idx], self.facing[idx], self.max_incidence[idx])


@dataclass(frozen=True)
class LidarRule:
    """What the visibility rule needs of the lidar (SI units: metres, radians).

    ``reflector_range`` is the datasheet's detection range for the map's reflectors (``None``:
    ``max_range``). The beam footprint at range ``d`` is ``beam_width + d * divergence``.

    >>> rule = LidarRule(beam_width=0.01, divergence=0.002)
    >>> round(float(rule.footprint(10.0)), 6), round(float(rule.footprint_angle(10.0)), 6)
    (0.03, 0.003)
    """

    min_range: float = 0.1
    max_range: float = 30.0
    resolution: float = math.radians(0.25)
    fov: float = TWO_PI
    reflector_range: float | None = None
    beam_width: float = 0.0
    divergence: float = 0.0

    @property
    def reach(self) -> float:
        """The farthest a reflector can be detected at (before the full-hit rule)."""
        rr = self.reflector_range
        return float(self.max_range if rr is None else min(self.max_range, rr))

    @property
    def has_footprint(self) -> bool:
        return self.beam_width > 0 or self.divergence > 0

    @property
    def full_circle(self) -> bool:
        return self.fov >= TWO_PI - 1e-12

    def footprint(self, d: Any) -> Any:
        return self.beam_width + np.asarray(d) * self.divergence

    def footprint_angle(self, d: Any) -> Any:
        """``phi = beam(d) / d``: the footprint as an angle at range ``d``."""
        d = np.asarray(d, dtype=float)
        with np.errstate(divide="ignore"):
            return np.where(d > 0, self.beam_width / np.where(d > 0, d, 1.0), np.inf) + self.divergence

    def max_full_hit(self, size: Any) -> Any:
        """Largest range at which a reflector of (apparent) size ``size`` holds a full beam."""
        size = np.asarray(size, dtype=float)
        lim = size / self.resolution if self.resolution > 0 else np.full(size.shape, np.inf)
        return np.minimum(lim, self.reach)

    @classmethod
    def from_lidar(cls, lidar: Any, **over: Any) -> "LidarRule":
        """From :class:`reflectorcli.topology.LidarParams` (fields it lacks take their defaults)."""
        kw: dict[str, Any] = {}
        for name, attr in (("min_range", "min_range"), ("max_range", "max_range"), ("resolution", "resolution"),
                           ("fov", "fov"), ("reflector_range", "reflector_range"), ("beam_width", "beam_width"),
                           ("divergence", "divergence")):
            if hasattr(lidar, attr):
                kw[name] = getattr(lidar, attr)
        kw.update(over)
        return cls(**kw)


def shapes_of(topo: Any, layout: Any) -> Reflectors:
    """The reflectors of ``layout`` as shapes: the map's default type and size, extras their own.

    A planned flat reflector faces its road (the normal points from its side of the road to the
    centre line); one whose road is unknown (surveyed, an extra without ``facing_deg``) counts
    as a cylinder as wide as the tape (it cannot be turned to the road it serves).
    """
    xy = np.asarray(layout.xy, dtype=float).reshape(-1, 2)
    n = len(xy)
    rp = topo.reflectors
    kind = np.full(n, FLAT if getattr(rp, "type", "cylinder") == "flat" else CYLINDER, dtype=np.int8)
    size = np.full(n, float(layout.diameter))
    facing = np.zeros(n)
    max_inc = np.full(n, float(getattr(rp, "max_incidence", math.radians(60.0))))
    if kind.size and kind[0] == FLAT:
        size[:] = float(rp.width)
        roads = {r.id: r for r in topo.roads}
        for i in range(n):
            road = roads.get(layout.road[i]) if layout.road[i] is not None else None
            side = layout.side[i]
            if road is None or side not in ("left", "right"):
                kind[i] = CYLINDER
                continue
            seg = min(road.segments, key=lambda sg: _dist_to_segment(xy[i], sg.a, sg.direction, sg.length))
            ux, uy = seg.direction
            # a reflector left of the road faces right of the travel direction, and back
            facing[i] = math.atan2(-ux, uy) if side == "left" else math.atan2(ux, -uy)
    shape = getattr(rp, "extra_shape", ())
    if shape:
        index = {rid: k for k, rid in enumerate(layout.ids)}
        for (eid, _, _), (t, sz, f) in zip(rp.extra, shape):
            k = index.get(eid)
            if k is None:
                continue
            kind[k] = FLAT if t == "flat" else CYLINDER
            size[k] = sz
            facing[k] = f
    # mount spots (issue 14, optimize) carry their own shape; matched by id like the extras
    spots = getattr(topo, "mount_spots", ())
    if spots:
        index = {rid: k for k, rid in enumerate(layout.ids)}
        for sp in spots:
            k = index.get(sp.id)
            if k is not None:
                kind[k], size[k], facing[k] = (FLAT if sp.type == "flat" else CYLINDER), sp.size, sp.facing
    return Reflectors(xy, kind, size, facing, max_inc)


def _dist_to_segment(p: NDArray[np.float64], a: Sequence[float], u: Sequence[float], length: float) -> float:
    rx, ry = float(p[0]) - a[0], float(p[1]) - a[1]
    t = min(max(rx * u[0] + ry * u[1], 0.0), length)
    return math.hypot(rx - t * u[0], ry - t * u[1])
