"""Budgets: what an input asks of a command, counted before the work, against documented caps.

Every expansion an input can ask for (mount candidates, lattice nodes, road samples, obstacle
parts, expanded DXF entities, simulated steps, shiny spots, extra reflectors) is counted from the
file's numbers *before* anything is expanded, and refused with a located message naming the key,
the count it would make and the cap (exit 2). The caps are the distribution-centre example's
figures (``maps/distribution-centre.yaml``, ``missions/dc-dock-to-pick.yaml``) times ten or more,
rounded up: a real site never reaches them, a typo (``pitch_m: 1e-9``, ``count: 100000``) always
does. :data:`CAPS` is the table the README lists.

>>> count_polyline([[0, 0], [2000, 0]], 0.001) > CAPS["mount candidates"].cap
True
>>> CAPS["lattice nodes"].cap
100000
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from reflectorcli.errors import InputError, Issue
from reflectorcli.io.yamlio import Marked

__all__ = ["Cap", "CAPS", "count_polyline", "over", "refuse", "BudgetError"]


@dataclass(frozen=True)
class Cap:
    """One budget: its cap, what it counts, and the distribution centre's figure beside it."""

    key: str
    cap: int
    counts: str
    dc: int


#: The budgets (README "Limits"). ``dc``: the distribution-centre example's figure.
CAPS: dict[str, Cap] = {c.key: c for c in (
    Cap("lattice nodes", 100_000, "nodes on the roads of a map (crossings once)", 8_249),
    Cap("mount candidates", 200_000, "candidate spots of a map's `mounts:` (polyline length / pitch_m + 1)", 0),
    Cap("extra reflectors", 10_000, "`reflectors.extra` entries of a map", 0),
    Cap("obstacle parts", 20_000, "obstacles of a map, or of a mission's `world:`, once `repeat` is expanded", 142),
    Cap("obstacle vertices", 1_000_000, "corners of all obstacles of a map or a mission's `world:`", 568),
    Cap("road samples", 2_000_000, "positions `check`/`optimize` sample (road length x 2 directions / step)",
        167_656),
    Cap("sight pairs", 30_000_000, "(sample, candidate in sight) pairs `optimize` builds its program from",
        2_555_680),
    Cap("simulated steps", 2_000_000, "steps of one simulated run (time limit / sim.dt_s)", 60_192),
    Cap("shiny spots", 1_000, "`world.shiny` entries of a mission", 0),
    Cap("movers", 1_000, "`disturbance.movers` entries of a mission (each one tested against every beam of a scan)", 0),
    Cap("DXF entities", 100_000, "records of a drawing as written, and its entities once blocks (INSERT, "
        "MINSERT) are expanded", 0),
)}


class BudgetError(InputError):
    """An input asks for more than a cap (:data:`CAPS`)."""


def message(key: str, count: float) -> str:
    cap = CAPS[key]
    shown = f"{count:,.0f}" if count < 1e15 else f"{count:.3g}"
    return f"would make {shown} {key}, more than the {cap.cap:,} reflectorcli allows"


def over(key: str, count: float) -> bool:
    """``count`` (a float: it may be astronomically large, or NaN) exceeds the cap of ``key``."""
    return not count <= CAPS[key].cap


def issue(marked: Marked, loc: Sequence[str | int], key: str, count: float, hint: str | None = None) -> Issue:
    """The located issue for ``count`` over the cap of ``key`` at ``loc`` of ``marked``."""
    return marked.issue(loc, message(key, count), hint or _HINTS.get(key))


def refuse(marked: Marked, loc: Sequence[str | int], key: str, count: float, hint: str | None = None) -> None:
    """Raise :class:`BudgetError` when ``count`` exceeds the cap of ``key``."""
    if over(key, count):
        raise BudgetError([issue(marked, loc, key, count, hint)])


def refuse_at(file: str, line: int, path: str, key: str, count: float, hint: str | None = None) -> None:
    """As :func:`refuse`, for inputs without line marks (a drawing: the entity's line)."""
    if over(key, count):
        raise BudgetError([Issue(file, line, path, message(key, count), hint or _HINTS.get(key))])


def count_polyline(points: Sequence[Sequence[float]], pitch: float) -> float:
    """Candidate spots a polyline mount makes: its length / ``pitch`` + 1 (a float, never
    expanded: a 2,000 km wall at 1 µm is 2e12 here, not a loop)."""
    length = 0.0
    for a, b in zip(points[:-1], points[1:]):
        length += math.hypot(float(b[0]) - float(a[0]), float(b[1]) - float(a[1]))
    if not pitch > 0:
        return math.inf
    return math.floor(length / pitch + 1e-6) + 1.0


_HINTS = {
    "lattice nodes": "check grid.spacing_m and repeat counts; split very large sites into several maps",
    "mount candidates": "raise pitch_m (a candidate every few centimetres is plenty) or shorten the mount",
    "extra reflectors": "list fewer extra reflectors, or give the installation as a layout file",
    "obstacle parts": "check the repeat count and step; merge rows of racks into one rectangle each",
    "obstacle vertices": "simplify the outlines (a rack is a rectangle)",
    "road samples": "raise --step-m / --unique-step-m, or check the site in parts",
    "sight pairs": "the site is too open for one program: add the racks and walls that block the laser, "
                   "or optimize the site in parts",
    "simulated steps": "shorten the mission, raise sim.dt_s or lower sim.max_time_s",
    "shiny spots": "a few shiny spots show the effect; sunlight belongs in `interference:`",
    "movers": "a few people and forklifts show the effect; give a long walk as one mover's path",
    "DXF entities": "check blocks that insert themselves or huge MINSERT arrays; explode the drawing in CAD",
}


def refuse_obstacles(specs: Sequence[object], marked: Marked, prefix: tuple[str | int, ...]) -> None:
    """Obstacle parts and corners of ``specs`` (``ObstacleSpec``, ``repeat`` counted, never
    expanded) against their caps; the message points at the entry that crosses the cap."""
    parts = vertices = 0.0
    for k, o in enumerate(specs):
        if o is None:
            continue
        rep = getattr(o, "repeat", None)
        n = float(rep.count) if rep is not None else 1.0
        poly = getattr(o, "polygon", None)
        corners = float(len(poly)) if poly is not None else 4.0
        parts += n
        vertices += n * corners
        loc = (*prefix, k, "repeat", "count") if rep is not None else (*prefix, k)
        refuse(marked, loc, "obstacle parts", parts)
        refuse(marked, loc if rep is not None else (*prefix, k, "polygon"), "obstacle vertices", vertices)


def refuse_roads(specs: Sequence[object], spacing: float, marked: Marked) -> None:
    """Lattice nodes the roads of a map would make, counted from their lengths (every road alone,
    and all together as an upper bound that counts crossings twice: only a single road over the
    cap is refused here; :func:`refuse` on the distinct nodes runs while they are built)."""
    for k, r in enumerate(specs):
        if r is None:
            continue
        pts = getattr(r, "points")
        length = sum(abs(float(q[0]) - float(p[0])) + abs(float(q[1]) - float(p[1])) for p, q in zip(pts, pts[1:]))
        rep = getattr(r, "repeat", None)
        n = (length / spacing + 1.0) * (float(rep.count) if rep is not None else 1.0)
        refuse(marked, ("roads", k, "points") if rep is None else ("roads", k, "repeat", "count"), "lattice nodes", n)


def refuse_exact_lidar(lidar: object, marked: Marked | None, file: str, command: str) -> None:
    """``check`` and ``optimize`` bound a fix's position std from the lidar's noise (the CRLB):
    a noise of exactly 0 (allowed for simulations on exact data) is a located error there."""
    for key, attr in (("range_noise_m", "range_noise"), ("bearing_noise_deg", "bearing_noise")):
        if not float(getattr(lidar, attr)) > 0:
            loc = ("lidar", key)
            msg = (f"{key} is 0: `{command}` bounds the position std of a fix by the lidar's noise "
                   "and needs it above 0")
            hint = "give the datasheet's noise (e.g. range_noise_m: 0.01, bearing_noise_deg: 0.1)"
            if marked is not None:
                raise InputError([marked.issue(loc, msg, hint)])
            raise InputError([Issue(file, 1, f"lidar.{key}", msg, hint)])


def refuse_samples(topo: object, step: float, option: str | None) -> None:
    """Positions ``check`` samples (every road segment, both directions, every ``step``) against
    the ``road samples`` cap; named after the option that set ``step`` (a usage error), else
    located at the map's roads."""
    from reflectorcli.errors import UsageError

    length = 0.0
    pieces = 0
    for road in getattr(topo, "roads"):
        for sg in road.segments:
            length += math.hypot(sg.b[0] - sg.a[0], sg.b[1] - sg.a[1])
            pieces += 1
    count = 2.0 * (length / step + pieces) if step > 0 else math.inf
    if not over("road samples", count):
        return
    if option is not None:
        raise UsageError(f"{option} {step:g} {message('road samples', count)}", hint=_HINTS["road samples"])
    marked = getattr(topo, "marked", None)
    if marked is not None:
        refuse(marked, ("roads",), "road samples", count)
    refuse_at(str(getattr(topo, "source")), 1, "roads", "road samples", count)
