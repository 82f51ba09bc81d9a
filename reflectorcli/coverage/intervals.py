"""Coverage of every road by the reflector layout: visibility, gaps, geometry, association.

The question answered: from every point of every road, in both directions, can the AGV find
its position? The lidar sits ``mount_x`` ahead of the vehicle's reference point, which moves
along the road centre line, so along one straight segment the lidar moves on a line. The set
of lidar positions from which a reflector is visible is a union of **exact intervals** on that
line:

* range: ``min_range <= |L - R| <= r_max`` where ``r_max = min(max_range, diameter /
  resolution)`` (the full-hit rule: at least one beam must hit the reflector fully, so its
  diameter must cover one angular step at that range). On the line this is up to two
  intervals, one on each side of the reflector's foot point;
* the "ahead" half-plane: ahead of the lidar in the travel direction (strictly), which picks
  one of those two intervals;
* obstacle shadows: the lidar positions ``L`` for which the segment ``L -> R`` meets the
  interior of a convex obstacle part form the "shadow" of that part cast from ``R``, an
  intersection of open half-planes (the part's edges facing ``R`` and the two tangent lines
  from ``R``), hence one open interval on the line. Non-convex obstacles are split into
  triangles. Reflectors do not block one another.

Counts along each segment and direction then follow from a sweep over interval end points;
a **gap** is a stretch where fewer than two reflectors are visible ahead (``"ahead"``: the
paper's two-reflector fix is impossible) or fewer than three in all (``"total"``). Single
points where one reflector leaves view exactly where another enters are not gaps (stretches
shorter than :data:`MIN_GAP_M`).

**Geometry quality** is graded at sample points (every ``step`` metres of every segment and
direction): the Cramér-Rao bound of a fix of ``(x, y, heading)`` from a range and a bearing
measurement to every visible reflector, with the lidar's range noise ``sigma_r`` and bearing
noise ``sigma_b``. For a reflector at offset ``(dx, dy)``, distance ``r``, the range
measurement has gradient ``(-dx/r, -dy/r, 0)`` and the bearing ``(dy/r^2, -dx/r^2, -1)``; the
Fisher information is ``F = sum(g_r g_r^T / sigma_r^2 + g_b g_b^T / sigma_b^2)``. The reported
**position std** is ``sqrt(largest eigenvalue of the 2x2 position block of F^-1)``, i.e. the
standard deviation along the worst direction (computed through the Schur complement
``J = F_pp - f f^T / F_tt``, std ``= 1 / sqrt(smallest eigenvalue of J)``). A point whose
information is singular (fewer than two reflectors visible) has infinite std; such points are
``ahead``/``total`` gaps already and are not graded again.

The **association margin** is half the smallest distance between two reflectors that are both
visible from one lidar position: a dead-reckoning position error below it keeps every
detection nearest to its own predicted reflector (heading error is not included).

**How it stays fast** (16,000 reflectors, 8 km of road well under a second): candidate
(segment, reflector) pairs come from a sorted-coordinate box search; per segment, only obstacle
parts whose box overlaps a pair's sight-line triangle are considered, and the common cases
(an axis-aligned box, or any part lying between the road and the reflector) cast their shadow
from a few projected corners; a piece covered by one shadow is dropped before the one global
sweep that subtracts the remaining shadows (events of all pairs sorted once; each pair's
events sum to zero, so one cumulative sum serves them all). The Fisher information is
accumulated with ``np.bincount`` over flat (interval, sample) arrays, once per distinct lidar
position (the two travel directions share most of them).

**Calibration nodes** must see all of their corner reflectors (the four corners of the node's
cell on every road through it) from every calibration pose: the vehicle's reference point on
the node, heading along each road through the node in either direction, the lidar 360°.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.fisher import std_from_fisher
from reflectorcli.geometry.sight import ConvexParts, convex_parts, shadow_on_line, sightline_blocked
from reflectorcli.geometry.sweep import sort_by_key, subtract_intervals
from reflectorcli.model.vocab import GAP_REASONS as _VOCAB_GAP_REASONS
from reflectorcli.planning.placement import corner_spots
from reflectorcli.units import json_float

if TYPE_CHECKING:  # pragma: no cover
    from reflectorcli.model.layout import Layout
    from reflectorcli.model.topology import Topology

__all__ = [
    "MIN_GAP_M",
    "GAP_REASONS",
    "DEFAULT_MAX_STD_M",
    "Gap",
    "RoadCoverage",
    "CalibrationCheck",
    "AssociationMargin",
    "GeometryProfile",
    "CountProfile",
    "RoadCounts",
    "CoverageResult",
    "ConvexParts",
    "convex_parts",
    "max_visible_range",
    "sightline_blocked",
    "check_coverage",
]

#: Stretches shorter than this (metres) are not reported as gaps: they are single points where
#: one reflector leaves view exactly where another enters, or floating-point slivers.
MIN_GAP_M = 1e-6
#: Gap reasons of CONTRACT.md, in report order (defined in the vocabulary)
GAP_REASONS = _VOCAB_GAP_REASONS
#: Default tolerance of the position std (metres), as in the issue.
DEFAULT_MAX_STD_M = 0.01
#: Required reflector counts: ahead (the paper's fix) and in all (a robust full-pose fix).
NEED_AHEAD, NEED_TOTAL = 2, 3

_CHUNK = 1 << 18

Progress = Callable[[str, float], None]


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Gap:
    """A stretch of a road, in one travel direction, failing one rule."""

    road: str
    direction: str  # "+" towards the road's last point, "-" towards its first
    start: tuple[float, float]  # reference point where the gap begins (in travel order)
    end: tuple[float, float]
    length: float
    reason: str  # "ahead" | "total" | "geometry"
    #: arc length along the road (from its first point) of start and end
    s_start: float = 0.0
    s_end: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {"road": self.road, "direction": self.direction, "from": [_r(self.start[0]), _r(self.start[1])],
                "to": [_r(self.end[0]), _r(self.end[1])], "length_m": _r(self.length), "reason": self.reason}


@dataclass(frozen=True)
class RoadCoverage:
    """Per road: the fewest reflectors visible anywhere on it, its gaps and its worst geometry."""

    road: str
    length: float
    #: fewest visible ahead / in all, per direction ("+", "-")
    min_ahead: tuple[int, int]
    min_total: tuple[int, int]
    gaps: int
    gap_length: float
    #: worst sampled position std (metres) over both directions; inf when no fix is possible anywhere
    worst_std: float
    #: reflectors in range and sight somewhere on the road, and how many of them a nearer
    #: reflector hides over part of it (rule 5); the share of visible length that takes away
    counted: int = 0
    hidden: int = 0
    hidden_share: float = 0.0


@dataclass(frozen=True)
class CalibrationCheck:
    """One calibration node: how many of its corner reflectors the worst calibration pose sees."""

    node: str
    x: float
    y: float
    visible: int  # fewest corner reflectors seen over the calibration poses
    required: int  # corner spots of the node (4 on a plain node)
    ok: bool
    #: corner spots without a reflector in the layout, and reflectors hidden from some pose
    missing: tuple[tuple[float, float], ...] = ()
    hidden: tuple[str, ...] = ()


@dataclass(frozen=True)
class AssociationMargin:
    """Half the smallest distance between two reflectors seen together, and where."""

    margin: float  # metres; inf when no two reflectors are ever seen together
    reflectors: tuple[str, str] | None = None
    road: str | None = None
    direction: str | None = None
    at: tuple[float, float] | None = None  # a reference-point position from which both are seen


@dataclass(frozen=True, eq=False)
class GeometryProfile:
    """Sampled geometry quality (struct of arrays), one entry per sample point."""

    road: NDArray[np.int64]  # index into the map's roads
    direction: NDArray[np.int8]  # +1 / -1
    s: NDArray[np.float64]  # arc length along the road
    xy: NDArray[np.float64]  # reference point
    std: NDArray[np.float64]  # position std, metres (inf: no fix possible)
    visible: NDArray[np.int64]  # reflectors visible in all

    def __len__(self) -> int:
        return len(self.s)


@dataclass(frozen=True, eq=False)
class RoadCounts:
    """Stretches of the road centre line with a constant count of visible reflectors (struct of
    arrays, one entry per stretch, ordered by segment, then direction, then position).

    Each stretch lies on one straight segment; arc lengths are along the road from its first point
    (the reference point's, as for gaps), for either direction.
    """

    seg: NDArray[np.int64]  # index into the map's segments (road by road, in road order)
    road: NDArray[np.int64]  # index into the map's roads
    direction: NDArray[np.int8]  # +1 / -1
    s0: NDArray[np.float64]  # arc length along the road, s0 < s1
    s1: NDArray[np.float64]
    count: NDArray[np.int64]
    #: the reference point on the centre line at s0 and s1, and the segment's "+" unit vector
    p0: NDArray[np.float64]
    p1: NDArray[np.float64]
    u: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.s0)


@dataclass(frozen=True, eq=False)
class CountProfile:
    """The exact counts behind the gaps and the per-road minima: per road segment, travel direction
    and kind (ahead / in all), the elementary stretches of the reference point's position between
    consecutive visibility-interval ends, each with its count (nothing sampled). Read it with
    :meth:`stretches`."""

    seg_road: NDArray[np.int64]  # per segment
    seg_offset: NDArray[np.float64]  # per segment: arc length of its first point along its road
    seg_a: NDArray[np.float64]  # (S, 2) first point
    seg_u: NDArray[np.float64]  # (S, 2) unit direction
    seg_length: NDArray[np.float64]
    chan: NDArray[np.int64]  # 4 * seg + 2 * (direction == "-") + (kind == "total")
    s0: NDArray[np.float64]  # along the segment
    s1: NDArray[np.float64]
    count: NDArray[np.int64]
    #: the stretches that set the per-road minima: not a sliver shorter than MIN_GAP_M (a point where
    #: one reflector leaves as another enters) unless inside a gap
    counts_for_minimum: NDArray[np.bool_]

    def stretches(self, kind: str = "ahead") -> RoadCounts:
        """Maximal stretches of constant count (``kind``: ``"ahead"`` or ``"total"``). Slivers that
        set no minimum are left out and their neighbours meet over them, so the stretches of a
        segment and direction tile it, and their smallest count per road and direction is
        ``roads[].min_ahead`` (``min_total``)."""
        if kind not in ("ahead", "total"):
            raise ValueError(f"kind must be 'ahead' or 'total', not {kind!r}")
        sel = (self.chan % 2) == (0 if kind == "ahead" else 1)
        c, a, b, n, keep = self.chan[sel], self.s0[sel], self.s1[sel], self.count[sel], self.counts_for_minimum[sel]
        # a channel made only of slivers (a segment shorter than MIN_GAP_M) keeps them all
        has = np.zeros(4 * len(self.seg_road), dtype=bool)
        has[c[keep]] = True
        keep = keep | ~has[c]
        c, a, b, n = c[keep], a[keep], b[keep], n[keep]
        if len(c):
            same = (c[1:] == c[:-1]) & (a[1:] <= b[:-1] + MIN_GAP_M)
            # close the holes left by the slivers, then join neighbours with equal counts
            b = b.copy()
            b[:-1][same] = a[1:][same]
            start = np.flatnonzero(np.concatenate([[True], ~same | (n[1:] != n[:-1])]))
            c, a, b, n = c[start], a[start], np.maximum.reduceat(b, start), n[start]
        seg = c // 4
        off = self.seg_offset[seg]
        u = self.seg_u[seg]
        return RoadCounts(seg, self.seg_road[seg], np.where((c // 2) % 2 == 0, 1, -1).astype(np.int8),
                          off + a, off + b, n, self.seg_a[seg] + a[:, None] * u, self.seg_a[seg] + b[:, None] * u, u)


@dataclass(frozen=True, eq=False)
class CoverageResult:
    """Everything ``check`` reports. Render with :func:`reflectorcli.report.coverage_report.coverage_summary`."""

    map_name: str
    reflectors: int
    road_length: float
    max_std: float
    step: float
    gaps: tuple[Gap, ...]
    roads: tuple[RoadCoverage, ...]
    calibration: tuple[CalibrationCheck, ...]
    worst_std: float
    worst_at: tuple[str, str, float, float] | None  # road, direction, x, y
    association: AssociationMargin
    profile: GeometryProfile = field(repr=False)
    #: the exact counts along every road and direction (what ``check --plot`` colours roads by)
    counts: CountProfile | None = field(default=None, repr=False)
    #: the visible intervals after every rule but the field of view, and the segments they lie on
    #: (``(_Segs, _Vis)``): what :mod:`reflectorcli.coverage.unique` reads the views from
    visibility: Any = field(default=None, repr=False)

    @property
    def samples(self) -> int:
        return len(self.profile)

    @property
    def passed(self) -> bool:
        return not self.gaps and all(c.ok for c in self.calibration)

    def gaps_by_reason(self) -> dict[str, int]:
        return {r: sum(1 for g in self.gaps if g.reason == r) for r in GAP_REASONS}

    def to_json_dict(self) -> dict[str, Any]:
        """The CONTRACT.md ``check --json`` object (plus a few extra fields)."""
        a = self.association
        return {
            "pass": self.passed,
            "reflectors": self.reflectors,
            "samples": self.samples,
            "gaps": [g.to_json() for g in self.gaps],
            "calibration_nodes": [{"node": c.node, "visible": c.visible, "ok": c.ok, "required": c.required}
                                  for c in self.calibration],
            "worst_position_std_m": _r(self.worst_std) if math.isfinite(self.worst_std) else None,
            "association_margin_m": _r(a.margin) if math.isfinite(a.margin) else None,
            "worst_position_std_at": (None if self.worst_at is None else
                                      {"road": self.worst_at[0], "direction": self.worst_at[1],
                                       "x": _r(self.worst_at[2]), "y": _r(self.worst_at[3])}),
            "association_margin_at": (None if a.at is None else
                                      {"road": a.road, "direction": a.direction, "x": _r(a.at[0]), "y": _r(a.at[1]),
                                       "reflectors": list(a.reflectors or ())}),
            "max_std_m": _r(self.max_std),
            "sample_step_m": _r(self.step),
            "roads": [{"road": r.road, "length_m": _r(r.length), "min_ahead": list(r.min_ahead),
                       "min_total": list(r.min_total), "gaps": r.gaps,
                       "worst_position_std_m": _r(r.worst_std) if math.isfinite(r.worst_std) else None,
                       "counted": r.counted, "hidden": r.hidden, "hidden_share": _r(r.hidden_share)}
                      for r in self.roads],
        }


_r = json_float


# ----------------------------------------------------------------------------- geometry helpers
# (obstacles and sight lines: reflectorcli.geometry.sight)


def max_visible_range(lidar: Any, diameter: float) -> float:
    """Range limit: the lidar's ``max_range`` and the full-hit rule ``diameter >= range * resolution``."""
    full_hit = diameter / lidar.resolution if lidar.resolution > 0 else math.inf
    return float(min(lidar.max_range, full_hit))


# ----------------------------------------------------------------------------- the check


@dataclass(frozen=True, eq=False)
class _Segs:
    a: NDArray[np.float64]  # (S, 2)
    u: NDArray[np.float64]  # (S, 2) unit direction a -> b (the road's "+" direction)
    length: NDArray[np.float64]
    road: NDArray[np.int64]
    offset: NDArray[np.float64]  # arc length of a along its road


def _segments(topo: "Topology") -> _Segs:
    a, u, ln, rd, off = [], [], [], [], []
    for ri, road in enumerate(topo.roads):
        acc = 0.0
        for seg in road.segments:
            a.append(seg.a)
            u.append(seg.direction)
            ln.append(seg.length)
            rd.append(ri)
            off.append(acc)
            acc += seg.length
    return _Segs(np.array(a, dtype=float).reshape(-1, 2), np.array(u, dtype=float).reshape(-1, 2),
                 np.array(ln, dtype=float), np.array(rd, dtype=np.int64), np.array(off, dtype=float))


def check_coverage(topo: "Topology", layout: "Layout", *, max_std_m: float = DEFAULT_MAX_STD_M,
                   step_m: float | None = None, progress: Progress | None = None) -> CoverageResult:
    """Check every road of ``topo``, both directions, against ``layout``.

    Parameters
    ----------
    topo, layout
        The map and its reflectors (generated, or loaded from a layout file).
    max_std_m
        Tolerance of the sampled position std; stretches above it are ``"geometry"`` gaps.
    step_m
        Sample spacing of the geometry grading (default: a tenth of the grid spacing, at most
        0.1 m). Visibility gaps are exact and do not depend on it.
    progress
        Called as ``progress(stage, fraction_done)``.
    """
    from reflectorcli.geometry.visibility import LidarRule, shapes_of

    report = progress or (lambda stage, frac: None)
    lidar = topo.lidar
    m = float(lidar.mount_x)
    rule = LidarRule.from_lidar(lidar)
    refl = shapes_of(topo, layout)
    # per reflector: range and full hit (a flat one's width bounds its apparent width)
    r_each = np.minimum(float(lidar.max_range), rule.max_full_hit(refl.size)) if len(refl) else np.zeros(0)
    r_max = float(r_each.max()) if len(r_each) else max_visible_range(lidar, layout.diameter)
    r_min = float(lidar.min_range)
    step = float(step_m) if step_m is not None else min(0.1, topo.lattice.spacing / 10.0)
    if not step > 0:
        raise ValueError("step_m must be positive")
    segs = _segments(topo)
    xy = np.asarray(layout.xy, dtype=float).reshape(-1, 2)
    parts = convex_parts([o.polygon for o in topo.obstacles])
    report("visibility", 0.0)

    vis = _visibility(xy, segs, parts, m, r_min, r_each, report)
    if not refl.all_cylinders:
        vis = _flat_cut(vis, segs, refl, rule)
    report("occlusion", 0.5)
    seen = _occlusion(vis, segs, refl, rule)
    hidden = _hidden_by_road(vis, seen, segs, len(topo.roads))
    vis = seen
    report("counting", 0.6)
    counts = _count(vis, segs, m, rule)
    report("geometry", 0.7)
    if rule.full_circle:
        profile = _geometry(vis, segs, m, step, lidar.range_noise, lidar.bearing_noise)
    else:  # what each direction sees differs: grade each on its own view
        fwd = _geometry(_fov_clip(vis, rule.fov, 0), segs, m, step, lidar.range_noise, lidar.bearing_noise)
        bwd = _geometry(_fov_clip(vis, rule.fov, 1), segs, m, step, lidar.range_noise, lidar.bearing_noise)
        plus = fwd.direction > 0
        profile = GeometryProfile(fwd.road, fwd.direction, fwd.s, fwd.xy, np.where(plus, fwd.std, bwd.std),
                                  np.where(plus, fwd.visible, bwd.visible))
    report("association", 0.9)
    assoc = _association(vis, segs, xy, layout.ids, m, topo)
    calib = _calibration(topo, layout, parts, r_min, r_max, refl, rule)
    report("report", 0.97)
    res = _assemble(topo, layout, segs, counts, profile, assoc, calib, max_std_m, step, hidden)
    return replace(res, visibility=(segs, vis))


# --- visibility intervals


@dataclass(frozen=True, eq=False)
class _Vis:
    """Visible intervals, in lidar parameter ``tau`` along the segment line (``p = a + tau u``)."""

    seg: NDArray[np.int64]
    refl: NDArray[np.int64]
    t0: NDArray[np.float64]
    t1: NDArray[np.float64]
    #: True for the piece before the reflector's foot point (ahead when travelling "+")
    lo_side: NDArray[np.bool_]
    #: the reflector in the segment's frame: foot point ``tau`` and signed lateral offset
    t_r: NDArray[np.float64]
    h: NDArray[np.float64]


def _visibility(xy: NDArray[np.float64], segs: _Segs, parts: ConvexParts, m: float, r_min: float,
                r_each: Any, report: Progress) -> _Vis:
    """Range (per reflector: ``r_each``, a scalar or one per reflector) and obstacle shadows."""
    r_all = np.broadcast_to(np.asarray(r_each, dtype=float), (len(xy),))
    r_max = float(r_all.max()) if len(r_all) else 0.0
    dom_lo = min(-m, m)
    dom_hi = segs.length + abs(m)
    # candidate (segment, reflector) pairs: reflectors in the box around the lidar's path
    p_start = segs.a + dom_lo * segs.u
    p_end = segs.a + dom_hi[:, None] * segs.u
    seg_lo = np.minimum(p_start, p_end) - r_max
    seg_hi = np.maximum(p_start, p_end) + r_max
    order = np.argsort(xy[:, 0], kind="stable")
    xs = xy[order, 0]
    si_list, ri_list = [], []
    for s in range(len(segs.length)):
        i0, i1 = np.searchsorted(xs, [seg_lo[s, 0], seg_hi[s, 0]], side="left")
        cand = order[i0:i1]
        cy = xy[cand, 1]
        cand = np.sort(cand[(cy >= seg_lo[s, 1]) & (cy <= seg_hi[s, 1])])
        si_list.append(np.full(len(cand), s, dtype=np.int64))
        ri_list.append(cand)
    si = np.concatenate(si_list) if si_list else np.zeros(0, dtype=np.int64)
    ri = np.concatenate(ri_list) if ri_list else np.zeros(0, dtype=np.int64)
    u = segs.u[si]
    rel = xy[ri] - segs.a[si]
    t_r = rel[:, 0] * u[:, 0] + rel[:, 1] * u[:, 1]
    h = -rel[:, 0] * u[:, 1] + rel[:, 1] * u[:, 0]
    h2 = h * h
    r_pair = r_all[ri]
    keep = h2 <= r_pair * r_pair
    si, ri, t_r, h, h2, r_pair = si[keep], ri[keep], t_r[keep], h[keep], h2[keep], r_pair[keep]
    half_out = np.sqrt(r_pair * r_pair - h2)
    half_in = np.sqrt(np.maximum(r_min * r_min - h2, 0.0))
    hi_dom = dom_hi[si]
    # the two pieces of the range annulus on the line, clipped to where the lidar can be
    lo_a, lo_b = np.maximum(t_r - half_out, dom_lo), np.minimum(t_r - half_in, hi_dom)
    hi_a, hi_b = np.maximum(t_r + half_in, dom_lo), np.minimum(t_r + half_out, hi_dom)
    has_lo, has_hi = lo_b > lo_a, hi_b > hi_a
    keep = has_lo | has_hi
    si, ri, t_r, h = si[keep], ri[keep], t_r[keep], h[keep]
    lo_a, lo_b, hi_a, hi_b, has_lo, has_hi = (v[keep] for v in (lo_a, lo_b, hi_a, hi_b, has_lo, has_hi))
    n_pairs = len(si)
    report("visibility", 0.15)

    env_a = np.where(has_lo, lo_a, hi_a)
    env_b = np.where(has_hi, hi_b, lo_b)
    sp, s_lo, s_hi = _shadows(xy, segs, parts, si, ri, t_r, h, env_a, env_b, report)
    report("visibility", 0.45)

    # a piece inside one shadow is hidden whole; only pieces partly shadowed need the sweep
    dead_lo = np.zeros(n_pairs, dtype=bool)
    dead_hi = np.zeros(n_pairs, dtype=bool)
    dead_lo[sp[(s_lo <= lo_a[sp]) & (s_hi >= lo_b[sp])]] = True
    dead_hi[sp[(s_lo <= hi_a[sp]) & (s_hi >= hi_b[sp])]] = True
    alive = np.concatenate([has_lo & ~dead_lo, has_hi & ~dead_hi])  # indexed by side * n + pair
    pc_a = np.concatenate([lo_a, hi_a])
    pc_b = np.concatenate([lo_b, hi_b])
    sh_key = np.concatenate([sp, sp + n_pairs])
    sh_lo2, sh_hi2 = np.tile(s_lo, 2), np.tile(s_hi, 2)
    over = alive[sh_key] & (sh_lo2 < pc_b[sh_key]) & (sh_hi2 > pc_a[sh_key])
    sh_key, sh_lo2, sh_hi2 = sh_key[over], sh_lo2[over], sh_hi2[over]
    touched = np.zeros(2 * n_pairs, dtype=bool)
    touched[sh_key] = True
    free = np.flatnonzero(alive & ~touched)
    part = np.flatnonzero(alive & touched)
    vk, va, vb = subtract_intervals(part, pc_a[part], pc_b[part], sh_key, sh_lo2, sh_hi2)
    key = np.concatenate([free, vk])
    t0 = np.concatenate([pc_a[free], va])
    t1 = np.concatenate([pc_b[free], vb])
    pair = key % n_pairs if n_pairs else key
    lo_side = key < n_pairs
    order = np.lexsort((t0, pair))
    pair, t0, t1, lo_side = pair[order], t0[order], t1[order], lo_side[order]
    return _Vis(si[pair], ri[pair], t0, t1, lo_side, t_r[pair], h[pair])


def _shadows(xy: NDArray[np.float64], segs: _Segs, parts: ConvexParts, si: NDArray[np.int64],
             ri: NDArray[np.int64], t_r: NDArray[np.float64], h: NDArray[np.float64],
             env_a: NDArray[np.float64], env_b: NDArray[np.float64],
             report: Progress | None = None) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Shadow intervals ``(pair, lo, hi)`` (open, clipped to the pair's sight range).

    Works per segment in its frame (``tau`` along, lateral offset across). Candidate parts are
    those whose frame box overlaps the triangle of the pair's sight lines. A part lying wholly
    between the lidar's line and the reflector (the common case: a shelf between two aisles)
    casts the interval spanned by its vertices projected from the reflector onto the line;
    any other part goes through the general half-plane construction.
    """
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))
    if not len(parts) or not len(si):
        return empty
    bb = parts.bbox
    gidx, widx = parts.group_of()
    lo_t = np.minimum(env_a, t_r)
    hi_t = np.maximum(env_b, t_r)
    lo_y = np.minimum(h, 0.0)
    hi_y = np.maximum(h, 0.0)
    out_p, out_lo, out_hi = [], [], []
    bounds = np.searchsorted(si, np.arange(len(segs.length) + 1))
    n_seg = len(segs.length)
    every = max(1, n_seg // 20)
    for s in range(n_seg):
        if report is not None and s % every == 0:
            report("visibility", 0.15 + 0.3 * s / n_seg)
        k0, k1 = int(bounds[s]), int(bounds[s + 1])
        if k0 == k1:
            continue
        a, u = segs.a[s], segs.u[s]
        n = np.array([-u[1], u[0]])
        axis_frame = bool(u[0] == 0.0 or u[1] == 0.0)
        r = xy[ri[k0:k1]]
        p_a = a + lo_t[k0:k1, None] * u
        p_b = a + hi_t[k0:k1, None] * u
        w_lo = np.minimum(np.minimum(p_a, p_b), r).min(axis=0)
        w_hi = np.maximum(np.maximum(p_a, p_b), r).max(axis=0)
        near = np.flatnonzero((bb[:, 0] < w_hi[0]) & (bb[:, 2] > w_lo[0]) & (bb[:, 1] < w_hi[1]) & (bb[:, 3] > w_lo[1]))
        if not len(near):
            continue
        for g, (verts_all, _) in enumerate(parts.groups):
            ng = near[gidx[near] == g]
            if not len(ng):
                continue
            verts = verts_all[widx[ng]]  # (P, K, 2)
            rel = verts - a
            vt = rel @ u
            vy = rel @ n
            pt0, pt1, py0, py1 = vt.min(axis=1), vt.max(axis=1), vy.min(axis=1), vy.max(axis=1)
            box_g = parts.is_box[ng] if verts.shape[1] == 4 else None
            for c0 in range(k0, k1, 4096):
                c1 = min(c0 + 4096, k1)
                hit = ((pt0[None, :] < hi_t[c0:c1, None]) & (pt1[None, :] > lo_t[c0:c1, None])
                       & (py0[None, :] < hi_y[c0:c1, None]) & (py1[None, :] > lo_y[c0:c1, None]))
                pi, qi = np.nonzero(hit)
                if not len(pi):
                    continue
                p = pi + c0
                hp = h[p]
                big_h = np.abs(hp)
                flip = hp < 0
                y0 = np.where(flip, -py1[qi], py0[qi])  # lateral range, mirrored so R is at +|h|
                y1 = np.where(flip, -py0[qi], py1[qi])
                lo = np.empty(len(p))
                hi = np.empty(len(p))
                between = (y0 > 0) & (y1 < big_h)
                if axis_frame and box_g is not None:
                    # an axis-aligned box off the lidar's line, not holding R: clip it to the band
                    # between the line and R's parallel and project its corners from R (a corner
                    # on R's parallel projects to infinity: grazing sight lines along the road)
                    trp = t_r[p]
                    rect = box_g[qi] & (big_h > 0) & (y0 > 0) & ~((trp >= pt0[qi]) & (trp <= pt1[qi]) & (y1 >= big_h))
                    fr = np.flatnonzero(rect)
                    if len(fr):
                        tr_, hh = trp[fr], big_h[fr]
                        yc = np.minimum(y1[fr], hh)
                        ya = y0[fr]
                        ta, tb = pt0[qi[fr]] - tr_, pt1[qi[fr]] - tr_
                        with np.errstate(divide="ignore", invalid="ignore"):
                            ka, kb = hh / (hh - ya), hh / (hh - yc)
                            lo[fr] = tr_ + np.minimum(ta * ka, ta * kb)
                            hi[fr] = tr_ + np.maximum(tb * ka, tb * kb)
                    between &= ~rect
                    done = rect
                else:
                    done = np.zeros(len(p), dtype=bool)
                fb = np.flatnonzero(between)
                if len(fb):
                    pb, qb = p[fb], qi[fb]
                    trb = t_r[pb][:, None]
                    hb = h[pb][:, None]
                    tv = trb + (vt[qb] - trb) * hb / (hb - vy[qb])
                    lo[fb] = tv.min(axis=1)
                    hi[fb] = tv.max(axis=1)
                og = np.flatnonzero(~between & ~done)
                if len(og):
                    po = p[og]
                    lo_g, hi_g = shadow_on_line(xy[ri[po]], verts[qi[og]], np.broadcast_to(a, (len(og), 2)),
                                                 np.broadcast_to(u, (len(og), 2)))
                    lo[og] = lo_g
                    hi[og] = hi_g
                lo = np.maximum(lo, env_a[p])
                hi = np.minimum(hi, env_b[p])
                ok = hi > lo
                out_p.append(p[ok])
                out_lo.append(lo[ok])
                out_hi.append(hi[ok])
    if not out_p:
        return empty
    return np.concatenate(out_p), np.concatenate(out_lo), np.concatenate(out_hi)


# --- rule 5 along the segments


def _flat_cut(vis: _Vis, segs: _Segs, refl: Any, rule: Any) -> _Vis:
    """Pieces of flat reflectors cut to where they face the lidar and hold a full beam."""
    from reflectorcli.geometry.visibility import FLAT, candidate_stretches

    fl = refl.kind[vis.refl] == FLAT
    keep_p, keep_a, keep_b = [np.flatnonzero(~fl)], [vis.t0[~fl]], [vis.t1[~fl]]
    for sg in np.unique(vis.seg[fl]).tolist():
        rows = np.flatnonzero(fl & (vis.seg == sg))
        js = np.unique(vis.refl[rows])
        ok = candidate_stretches(segs.a[sg], segs.u[sg], -np.inf, np.inf, refl, rule, None, js)
        # every piece against every allowed stretch of its reflector
        lo_k = np.searchsorted(ok.refl, vis.refl[rows], "left")
        hi_k = np.searchsorted(ok.refl, vis.refl[rows], "right")
        n_ok = hi_k - lo_k
        rep = np.repeat(np.arange(len(rows)), n_ok)
        idx = np.repeat(lo_k, n_ok) + (np.arange(len(rep)) - np.repeat(np.cumsum(n_ok) - n_ok, n_ok))
        a = np.maximum(vis.t0[rows][rep], ok.t0[idx])
        b = np.minimum(vis.t1[rows][rep], ok.t1[idx])
        good = b > a
        keep_p.append(rows[rep[good]])
        keep_a.append(a[good])
        keep_b.append(b[good])
    p = np.concatenate(keep_p)
    a = np.concatenate(keep_a)
    b = np.concatenate(keep_b)
    order = np.lexsort((a, p))
    p, a, b = p[order], a[order], b[order]
    return _Vis(vis.seg[p], vis.refl[p], a, b, vis.lo_side[p], vis.t_r[p], vis.h[p])


def _fov_clip(vis: _Vis, fov: float, dirn: int) -> _Vis:
    """The pieces a lidar facing ``+u`` (``dirn`` 0) or ``-u`` (1) has in its field of view."""
    cut = np.abs(vis.h) * (math.cos(fov / 2) / math.sin(fov / 2))
    t0, t1 = vis.t0, vis.t1
    if dirn == 0:
        t1 = np.minimum(t1, vis.t_r - cut)
    else:
        t0 = np.maximum(t0, vis.t_r + cut)
    ok = t1 > t0
    return _Vis(vis.seg[ok], vis.refl[ok], t0[ok], t1[ok], vis.lo_side[ok], vis.t_r[ok], vis.h[ok])


def _occlusion(vis: _Vis, segs: _Segs, refl: Any, rule: Any) -> _Vis:
    """The visible intervals minus where a nearer reflector hides them (rule 5, exact)."""
    from reflectorcli.geometry.visibility import occlude

    if not len(vis.seg):
        return vis
    p, a, b = occlude(segs.a, segs.u, vis.seg, vis.refl, vis.t0, vis.t1, refl, rule)
    return _Vis(vis.seg[p], vis.refl[p], a, b, vis.lo_side[p], vis.t_r[p], vis.h[p])


@dataclass(frozen=True)
class _Hidden:
    """Per road: reflectors counted before rule 5 (anywhere on it), and those others hide."""

    counted: NDArray[np.int64]
    hidden: NDArray[np.int64]
    #: share of the visible length (summed over reflectors) that rule 5 takes away
    lost: NDArray[np.float64]


def _hidden_by_road(before: _Vis, after: _Vis, segs: _Segs, n_roads: int) -> _Hidden:
    road_b = segs.road[before.seg]
    road_a = segs.road[after.seg]
    len_b = before.t1 - before.t0
    # visible length left per (road, reflector), before and after
    key_b = road_b * (int(before.refl.max(initial=0)) + 1) + before.refl
    key_a = road_a * (int(before.refl.max(initial=0)) + 1) + after.refl
    uk, inv = np.unique(key_b, return_inverse=True)
    lb = np.bincount(inv, len_b, len(uk))
    pos = np.searchsorted(uk, key_a)
    la = np.bincount(pos, after.t1 - after.t0, len(uk)) if len(pos) else np.zeros(len(uk))
    road_u = uk // (int(before.refl.max(initial=0)) + 1)
    hid = la < lb - 1e-9
    counted = np.bincount(road_u, minlength=n_roads)
    hidden = np.bincount(road_u[hid], minlength=n_roads)
    tot_b = np.bincount(road_u, lb, n_roads)
    tot_a = np.bincount(road_u, la, n_roads)
    with np.errstate(invalid="ignore", divide="ignore"):
        lost = np.where(tot_b > 0, 1.0 - tot_a / np.where(tot_b > 0, tot_b, 1.0), 0.0)
    return _Hidden(counted.astype(np.int64), hidden.astype(np.int64), lost)


# --- counting along segments


@dataclass(frozen=True, eq=False)
class _Counts:
    """Per channel (segment, direction, kind): elementary intervals in reference-point ``s``."""

    chan: NDArray[np.int64]  # 4 * seg + 2 * (direction == "-") + (kind == "total")
    s0: NDArray[np.float64]
    s1: NDArray[np.float64]
    count: NDArray[np.int64]


def _channel_intervals(vis: _Vis, segs: _Segs, m: float, fov: float = 2 * math.pi
                       ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Visible intervals per channel in reference-point coordinates ``s`` (clipped to the segment).

    Direction "+": lidar at ``s + m``, facing ``+u``; direction "-": lidar at ``s - m``, facing
    ``-u``. A field of view under 360 degrees keeps a reflector only while its bearing is
    within ``fov / 2`` of the travel direction: ``tau <= t_r - |h| cot(fov / 2)`` going "+".
    Ends that land within a nanometre of the segment's ends are put on them (``(L + m) - m``
    is not always ``L`` in floating point, and a sliver there would count nothing).
    """
    ln = segs.length[vis.seg]
    chans, a_s, b_s = [], [], []
    half_fov = fov / 2.0
    cut = None
    if half_fov < math.pi - 1e-12:
        cot = math.cos(half_fov) / math.sin(half_fov)
        cut = np.abs(vis.h) * cot
    for dirn, shift in ((0, -m), (1, m)):
        t0, t1 = vis.t0, vis.t1
        if cut is not None:
            if dirn == 0:
                t1 = np.minimum(t1, vis.t_r - cut)
            else:
                t0 = np.maximum(t0, vis.t_r + cut)
        s0 = np.maximum(t0 + shift, 0.0)
        s1 = np.minimum(t1 + shift, ln)
        s0 = np.where(s0 <= 1e-9, 0.0, s0)
        s1 = np.where(s1 >= ln - 1e-9, ln, s1)
        ok = s1 > s0
        ahead = vis.lo_side if dirn == 0 else ~vis.lo_side
        for kind, sel in ((0, ok & ahead), (1, ok)):
            chans.append(4 * vis.seg[sel] + 2 * dirn + kind)
            a_s.append(s0[sel])
            b_s.append(s1[sel])
    return np.concatenate(chans), np.concatenate(a_s), np.concatenate(b_s)


def _count(vis: _Vis, segs: _Segs, m: float, rule: Any = None) -> _Counts:
    chan, s0, s1 = _channel_intervals(vis, segs, m, 2 * math.pi if rule is None else float(rule.fov))
    n_chan = 4 * len(segs.length)
    all_c = np.arange(n_chan, dtype=np.int64)
    # sentinels at both ends of every channel so every channel has its elementary intervals
    c = np.concatenate([chan, chan, all_c, all_c])
    pos = np.concatenate([s0, s1, np.zeros(n_chan), segs.length[all_c // 4]])
    d = np.concatenate([np.ones(len(chan), np.int64), -np.ones(len(chan), np.int64),
                        np.zeros(2 * n_chan, np.int64)])
    order = sort_by_key(c, pos)
    c, pos, d = c[order], pos[order], d[order]
    cnt = np.cumsum(d)
    k = np.flatnonzero((c[:-1] == c[1:]) & (pos[1:] > pos[:-1]))
    return _Counts(c[k], pos[k], pos[k + 1], cnt[k])


def _runs(chan: NDArray[np.int64], s0: NDArray[np.float64], s1: NDArray[np.float64],
          fail: NDArray[np.bool_]) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Merge failing, touching elementary intervals of a channel into runs."""
    k = np.flatnonzero(fail)
    if not len(k):
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    c, a, b = chan[k], s0[k], s1[k]
    # failing stretches separated by a passing sliver shorter than MIN_GAP_M (floating-point
    # noise where one reflector enters view exactly where another leaves) are one gap
    join = np.concatenate([[False], (c[1:] == c[:-1]) & (a[1:] <= b[:-1] + MIN_GAP_M)])
    start = np.flatnonzero(~join)
    return c[start], a[start], np.maximum.reduceat(b, start)


# --- geometry quality at samples


def _geometry(vis: _Vis, segs: _Segs, m: float, step: float, range_std: float,
              bearing_std: float) -> GeometryProfile:
    """CRLB position std at every sample (segment, direction, ``s``), vectorised.

    What the lidar sees in all directions depends only on where it is, so the Fisher
    information is computed once per distinct lidar position ``tau`` (the two directions share
    most of them) in the segment's frame, where the offset to a reflector is ``(t_r - tau, h)``;
    the std does not depend on the frame's rotation.
    """
    n_seg = len(segs.length)
    n_samp = np.maximum(np.ceil(segs.length / step - 1e-9).astype(np.int64), 0) + 1
    ds = np.where(n_samp > 1, segs.length / np.maximum(n_samp - 1, 1), 0.0)
    per_chan = np.repeat(n_samp, 2)  # channel = 2 * seg + (direction == "-")
    first = np.concatenate([[0], np.cumsum(per_chan)[:-1]])
    total = int(per_chan.sum())
    chan_of = np.repeat(np.arange(2 * n_seg), per_chan)
    k_in = np.arange(total) - first[chan_of]
    seg_of = chan_of // 2
    dir_sign = np.where(chan_of % 2 == 0, 1.0, -1.0)
    s = k_in * ds[seg_of]
    ref = segs.a[seg_of] + s[:, None] * segs.u[seg_of]
    tau = s + dir_sign * m
    # distinct lidar positions per segment, on a micrometre key
    shift = abs(m) + 1.0
    scale = 1e6
    span = int(np.ceil((float(segs.length.max(initial=0.0)) + 2 * shift) * scale)) + 2
    key = seg_of * span + np.rint((tau + shift) * scale).astype(np.int64)
    ukey, inv = np.unique(key, return_inverse=True)
    u_seg = ukey // span
    u_tau = (ukey - u_seg * span) / scale - shift
    n_u = len(ukey)

    # samples of each visible interval: a contiguous run of distinct positions
    k0 = np.searchsorted(ukey, vis.seg * span + np.ceil((vis.t0 + shift) * scale - 1e-3).astype(np.int64), "left")
    k1 = np.searchsorted(ukey, vis.seg * span + np.floor((vis.t1 + shift) * scale + 1e-3).astype(np.int64), "right")
    cnt = np.maximum(k1 - k0, 0)
    inv_r = 1.0 / range_std**2
    inv_b = 1.0 / bearing_std**2
    sums = np.zeros((6, n_u))
    csum = np.cumsum(cnt)
    cuts = np.searchsorted(csum, np.arange(0, int(csum[-1]) if len(csum) else 0, _CHUNK // 4), side="right")
    cuts = np.unique(np.concatenate([cuts, [len(cnt)]]))
    lo_i = 0
    for hi_i in cuts:
        if hi_i <= lo_i:
            continue
        c = cnt[lo_i:hi_i]
        n = int(c.sum())
        if n:
            rep = np.repeat(np.arange(lo_i, hi_i), c)
            samp = np.arange(n) - np.repeat(np.cumsum(c) - c - k0[lo_i:hi_i], c)
            dx = vis.t_r[rep] - u_tau[samp]
            dy = vis.h[rep]
            q = 1.0 / (dx * dx + dy * dy)
            dxq = dx * q
            dyq = dy * q
            c2 = dx * dxq  # cos^2 of the bearing
            cs = dx * dyq
            sums[0] += np.bincount(samp, c2, n_u)
            sums[1] += np.bincount(samp, q, n_u)
            sums[2] += np.bincount(samp, c2 * q, n_u)
            sums[3] += np.bincount(samp, cs * (inv_r - inv_b * q), n_u)
            sums[4] += np.bincount(samp, dyq, n_u)
            sums[5] += np.bincount(samp, dxq, n_u)
        lo_i = hi_i
    count = _run_counts(k0, k1, n_u)
    # F_xx = sum(c^2)/sr^2 + sum(s^2/r^2)/sb^2, with s^2 = 1 - c^2; and so on
    fxx = sums[0] * inv_r + (sums[1] - sums[2]) * inv_b
    fyy = (count - sums[0]) * inv_r + sums[2] * inv_b
    fxy = sums[3]
    fxt = -sums[4] * inv_b
    fyt = sums[5] * inv_b
    ftt = count * inv_b
    std_u = std_from_fisher(fxx, fxy, fyy, fxt, fyt, ftt)
    return GeometryProfile(segs.road[seg_of], np.where(dir_sign > 0, 1, -1).astype(np.int8),
                           segs.offset[seg_of] + s, ref, std_u[inv], count[inv])


def _run_counts(k0: NDArray[np.int64], k1: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """How many runs ``[k0, k1)`` cover each index ``0 .. n-1`` (difference array)."""
    ok = k1 > k0
    d = np.bincount(k0[ok], minlength=n + 1) - np.bincount(k1[ok], minlength=n + 1)
    return np.cumsum(d[:-1]).astype(np.int64)


# --- association margin


def _association(vis: _Vis, segs: _Segs, xy: NDArray[np.float64], ids: Sequence[str], m: float,
                 topo: "Topology") -> AssociationMargin:
    from reflectorcli.geometry.neighbours import PointTree

    if len(xy) < 2 or not len(vis.seg):
        return AssociationMargin(math.inf)
    # visible intervals in lidar tau, restricted to where a lidar can be in either direction
    ln = segs.length[vis.seg]
    t0 = np.maximum(vis.t0, np.minimum(-m, m))
    t1 = np.minimum(vis.t1, ln + abs(m))
    ok = t1 > t0
    seg, refl, t0, t1 = vis.seg[ok], vis.refl[ok], t0[ok], t1[ok]
    key = refl * len(segs.length) + seg
    order = np.argsort(key, kind="stable")
    key, seg, refl, t0, t1 = key[order], seg[order], refl[order], t0[order], t1[order]
    by_refl = np.searchsorted(refl, np.arange(len(xy) + 1))
    tree = PointTree(xy)
    nn, _ = tree.query(xy, k=2)
    radius = float(np.min(np.asarray(nn)[:, 1])) * 1.5 + 1e-9
    n_seg = len(segs.length)
    while True:
        pairs = tree.query_pairs(radius, output_type="ndarray")
        if len(pairs):
            d = np.hypot(*(xy[pairs[:, 0]] - xy[pairs[:, 1]]).T)
            order = np.lexsort((pairs[:, 1], pairs[:, 0], d))
            pairs, d = pairs[order], d[order]
            i, j = pairs[:, 0], pairs[:, 1]
            # expand every interval of i, then look up j's intervals on the same segment
            ci = by_refl[i + 1] - by_refl[i]
            rep = np.repeat(np.arange(len(i)), ci)
            row_i = np.repeat(by_refl[i], ci) + (np.arange(int(ci.sum())) - np.repeat(np.cumsum(ci) - ci, ci))
            kj = j[rep] * n_seg + seg[row_i]
            lo = np.searchsorted(key, kj, side="left")
            hi = np.searchsorted(key, kj, side="right")
            cj = hi - lo
            rep2 = np.repeat(np.arange(len(rep)), cj)
            row_j = np.repeat(lo, cj) + (np.arange(int(cj.sum())) - np.repeat(np.cumsum(cj) - cj, cj))
            row_i2 = row_i[rep2]
            a = np.maximum(t0[row_i2], t0[row_j])
            b = np.minimum(t1[row_i2], t1[row_j])
            both = b > a
            if both.any():
                pair_k = rep[rep2[both]]
                best = int(np.min(pair_k))  # pairs are sorted by distance
                w = np.flatnonzero(both & (rep[rep2] == best))[0]
                sg = int(seg[row_i2[w]])
                ta, tb = float(a[w]), float(b[w])
                # a reference position of either direction from which both are seen
                ln_s = float(segs.length[sg])
                s_plus = (max(ta, m) - m, min(tb, ln_s + m) - m)
                if s_plus[1] >= s_plus[0] and 0 <= s_plus[0] <= ln_s:
                    direction, s_at = "+", s_plus[0]
                else:
                    direction, s_at = "-", min(max(ta + m, 0.0), ln_s)
                at = segs.a[sg] + s_at * segs.u[sg]
                ii, jj = int(i[best]), int(j[best])
                return AssociationMargin(float(d[best]) / 2.0, (ids[ii], ids[jj]),
                                         topo.roads[int(segs.road[sg])].id, direction,
                                         (float(at[0]), float(at[1])))
        if radius > 4 * max(topo.lidar.max_range, 1.0):
            return AssociationMargin(math.inf)
        radius *= 2.0


# --- calibration nodes


def _calibration(topo: "Topology", layout: "Layout", parts: ConvexParts, r_min: float,
                 r_max: float, refl: Any = None, rule: Any = None) -> tuple[CalibrationCheck, ...]:
    """Corner reflectors seen from every calibration pose of every calibration node (vectorised)."""
    if not layout.calibration_nodes:
        return ()
    xy = np.asarray(layout.xy, dtype=float).reshape(-1, 2)
    spacing = topo.lattice.spacing
    m = topo.lidar.mount_x
    index = topo.node_index
    n_nodes = len(topo.nodes)
    want = np.zeros(n_nodes, dtype=bool)
    unknown = []
    for nid in layout.calibration_nodes:
        k = index.get(nid)
        if k is None:
            unknown.append(nid)
        else:
            want[k] = True
    # the wanted nodes' corner spots (the placement rule), and their road directions
    spot_xy, spot_seg, spot_node, _ = corner_spots(topo)
    keep = want[spot_node]
    corners, c_node = spot_xy[keep], spot_node[keep]
    seg_dir = np.array([s.direction for s in topo.segments], dtype=float).reshape(-1, 2)
    node, u = c_node[::4], seg_dir[spot_seg[keep][::4]]  # four spots per (node, segment)
    centre = topo.node_xy[node]
    poses = (centre[:, None, :] + (np.array([1.0, -1.0]) * m)[None, :, None] * u[:, None, :]).reshape(-1, 2)
    p_node = np.repeat(node, 2)
    c_node, corners = _unique_rows(c_node, corners)
    p_node, poses = _unique_rows(p_node, poses)
    n_c = np.bincount(c_node, minlength=n_nodes)
    n_p = np.bincount(p_node, minlength=n_nodes)
    p_start = np.concatenate([[0], np.cumsum(n_p)[:-1]])
    tol = 0.25 * min(spacing, min(s.width for s in topo.segments))
    if len(xy) and len(corners):
        from reflectorcli.geometry.neighbours import PointTree

        dist, near = PointTree(xy).query(corners)
        found = dist <= tol
    else:
        near = np.zeros(len(corners), dtype=np.int64)
        found = np.zeros(len(corners), dtype=bool)
    # every found corner against every pose of its node
    cf = np.flatnonzero(found)
    reps = n_p[c_node[cf]]
    row_c = np.repeat(cf, reps)
    row_p = np.repeat(p_start[c_node[cf]], reps) + (np.arange(int(reps.sum())) - np.repeat(np.cumsum(reps) - reps, reps))
    lp, rp = poses[row_p], xy[near[row_c]] if len(row_c) else np.zeros((0, 2))
    d = np.hypot(rp[:, 0] - lp[:, 0], rp[:, 1] - lp[:, 1])
    seen = (d >= r_min) & (d <= r_max) & ~sightline_blocked(lp, rp, parts)
    if refl is not None and rule is not None and len(row_c):
        seen &= _calibration_rule(lp, near[row_c], d, refl, rule, poses[row_p] - topo.node_xy[p_node[row_p]], m)
    per_pose = np.bincount(row_p, seen.astype(np.int64), minlength=len(poses))
    visible = np.full(n_nodes, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(visible, p_node, per_pose)
    visible = np.where(n_p > 0, visible, 0)
    n_missing = np.bincount(c_node[~found], minlength=n_nodes)
    n_hidden = np.bincount(c_node[row_c[~seen]], minlength=n_nodes)
    out = []
    for nid in layout.calibration_nodes:
        k = index.get(nid)
        if k is None:
            out.append(CalibrationCheck(nid, math.nan, math.nan, 0, 0, False))
            continue
        nd = topo.nodes[k]
        ok = bool(n_p[k] > 0 and n_missing[k] == 0 and visible[k] == n_c[k])
        missing: tuple[tuple[float, float], ...] = ()
        hidden: tuple[str, ...] = ()
        if n_missing[k]:
            sel = np.flatnonzero((c_node == k) & ~found)
            missing = tuple((round(float(x), 6), round(float(y), 6)) for x, y in corners[sel])
        if n_hidden[k]:
            bad = row_c[~seen]
            sel = np.unique(near[bad[c_node[bad] == k]])
            hidden = tuple(layout.ids[q] for q in sel)
        out.append(CalibrationCheck(nd.id, nd.x, nd.y, int(visible[k]), int(n_c[k]), ok, missing, hidden))
    return tuple(out)


def _calibration_rule(lp: NDArray[np.float64], j: NDArray[np.int64], d: NDArray[np.float64], refl: Any, rule: Any,
                      offset: NDArray[np.float64], m: float) -> NDArray[np.bool_]:
    """Rules 2, 3 and 5 for (pose, corner reflector) rows: field of view (heading from the pose's
    offset from its node: the lidar sits ``m`` ahead), full hit, not hidden by a nearer reflector."""
    from reflectorcli.geometry.neighbours import PointTree

    from reflectorcli.geometry.angles import wrap_angle as _wrap
    from reflectorcli.geometry.visibility import FLAT, angular_spans

    ok = np.ones(len(j), dtype=bool)
    if not rule.full_circle and m != 0:
        heading = np.arctan2(offset[:, 1], offset[:, 0]) + (math.pi if m < 0 else 0.0)
        bearing = np.arctan2(refl.xy[j, 1] - lp[:, 1], refl.xy[j, 0] - lp[:, 0])
        ok &= np.abs(_wrap(bearing - heading)) <= rule.fov / 2.0
    reach = rule.max_full_hit(refl.size[j])
    ok &= d <= reach
    fl = refl.kind[j] == FLAT
    if fl.any():
        f = refl.facing[j[fl]]
        q = refl.xy[j[fl]]
        cos_i = ((lp[fl, 0] - q[:, 0]) * np.cos(f) + (lp[fl, 1] - q[:, 1]) * np.sin(f)) / d[fl]
        good = (cos_i >= np.cos(refl.max_incidence[j[fl]]) - 1e-12) & (refl.size[j[fl]] * cos_i >= d[fl] * rule.resolution)
        ok[np.flatnonzero(fl)[~good]] = False
    rows = np.flatnonzero(ok)
    if not len(rows):
        return ok
    # the reflectors nearer than the corner (a few: the node's other corners); K nearest at a
    # time, more for the rows that fill all K
    tree = PointTree(refl.xy)
    k_near = min(16, len(refl))
    dist, nb = tree.query(lp[rows], k=k_near, distance_upper_bound=float(d[rows].max()) + 1e-6)
    dist, nb = np.asarray(dist).reshape(len(rows), -1), np.asarray(nb).reshape(len(rows), -1)
    inside = dist <= d[rows, None] + 1e-6
    full = np.asarray(inside.all(axis=1) & (k_near < len(refl)))
    r_i, c_i = np.nonzero(inside & ~full[:, None])
    rr_l, kk_l = [rows[r_i]], [nb[r_i, c_i]]
    for q in np.flatnonzero(full).tolist():
        extra = np.asarray(tree.query_ball_point(lp[rows[q]], float(d[rows[q]]) + 1e-6), dtype=np.int64)
        rr_l.append(np.full(len(extra), rows[q]))
        kk_l.append(extra)
    rr = np.concatenate(rr_l)
    kk = np.concatenate(kk_l)
    if not len(rr):
        return ok
    sel = kk != j[rr]
    rr, kk = rr[sel], kk[sel]
    jj = j[rr]
    lx, ly = lp[rr, 0], lp[rr, 1]
    mj, hwj, dj, _ = angular_spans(lx, ly, refl.xy[jj, 0], refl.xy[jj, 1], refl.kind[jj], refl.half[jj], refl.facing[jj])
    mk, hwk, dk, _ = angular_spans(lx, ly, refl.xy[kk, 0], refl.xy[kk, 1], refl.kind[kk], refl.half[kk], refl.facing[kk])
    phi = rule.footprint_angle(dj) if rule.has_footprint else 0.0
    hid = (np.abs(_wrap(mj - mk)) - hwj - hwk <= phi) & (dk * dk <= dj * dj + 1e-9)
    ok[rr[hid]] = False
    return ok


def _unique_rows(owner: NDArray[np.int64], pts: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Distinct points per owner (to a micrometre), sorted by owner."""
    q = np.rint(pts * 1e6).astype(np.int64)
    keys = np.stack([owner, q[:, 0], q[:, 1]], axis=1)
    _, first = np.unique(keys, axis=0, return_index=True)
    first = np.sort(first)
    order = first[np.argsort(owner[first], kind="stable")]
    return owner[order], pts[order]


# --- assembling the result


def _assemble(topo: "Topology", layout: "Layout", segs: _Segs, counts: _Counts, profile: GeometryProfile,
              assoc: AssociationMargin, calib: tuple[CalibrationCheck, ...], max_std: float,
              step: float, hidden: _Hidden | None = None) -> CoverageResult:
    n_seg = len(segs.length)
    chan = counts.chan
    kind = chan % 2
    need = np.where(kind == 0, NEED_AHEAD, NEED_TOTAL)
    fail = counts.count < need
    rc, ra, rb = _runs(chan, counts.s0, counts.s1, fail)
    gap_rows: list[tuple[int, int, str, float, float]] = []  # road, dir, reason, arc0, arc1
    for c, a, b in zip(rc.tolist(), ra.tolist(), rb.tolist()):
        sg = c // 4
        gap_rows.append((int(segs.road[sg]), (c // 2) % 2, "ahead" if c % 2 == 0 else "total",
                         segs.offset[sg] + a, segs.offset[sg] + b))
    # geometry: runs of consecutive samples above the tolerance (finite: a fix is possible there)
    bad = np.isfinite(profile.std) & (profile.std > max_std)
    if bad.any():
        road_dir = profile.road * 2 + (profile.direction < 0)
        k = np.flatnonzero(bad)
        brk = np.concatenate([[True], (np.diff(k) != 1) | (road_dir[k[1:]] != road_dir[k[:-1]])])
        starts = np.flatnonzero(brk)
        ends = np.concatenate([starts[1:], [len(k)]]) - 1
        for st, en in zip(starts, ends):
            i0, i1 = k[st], k[en]
            gap_rows.append((int(profile.road[i0]), 0 if profile.direction[i0] > 0 else 1, "geometry",
                             float(profile.s[i0]), float(profile.s[i1])))
    gaps = _merge_gaps(topo, gap_rows)

    # per-road summaries. The minima follow the gaps: a stretch shorter than MIN_GAP_M is no
    # gap (a point where one reflector leaves as another enters), so it sets no minimum either,
    # unless it belongs to a failing run long enough to be one
    long_enough = (counts.s1 - counts.s0) >= MIN_GAP_M
    if len(rc):
        in_gap = np.zeros(len(chan), dtype=bool)
        run_long = (rb - ra) >= MIN_GAP_M
        for c_, a_, b_ in zip(rc[run_long].tolist(), ra[run_long].tolist(), rb[run_long].tolist()):
            lo_i = np.searchsorted(chan, c_, "left")
            hi_i = np.searchsorted(chan, c_, "right")
            sub = np.arange(lo_i, hi_i)
            in_gap[sub[(counts.s0[sub] >= a_ - 1e-12) & (counts.s1[sub] <= b_ + 1e-12) & fail[sub]]] = True
        long_enough |= in_gap
    min_cnt = np.full(4 * n_seg, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(min_cnt, chan[long_enough], counts.count[long_enough])
    # a channel whose every stretch is a sliver (a segment shorter than MIN_GAP_M): its own minimum
    empty = min_cnt == np.iinfo(np.int64).max
    if empty.any():
        np.minimum.at(min_cnt, chan[empty[chan]], counts.count[empty[chan]])
    roads = []
    std_by_road = np.full(len(topo.roads), -np.inf)
    np.maximum.at(std_by_road, profile.road, np.where(np.isfinite(profile.std), profile.std, -np.inf))
    for ri, road in enumerate(topo.roads):
        sidx = np.flatnonzero(segs.road == ri)
        mins = [[int(min_cnt[4 * s + 2 * d + k]) for s in sidx] for d in (0, 1) for k in (0, 1)]
        rg = [g for g in gaps if g.road == road.id]
        roads.append(RoadCoverage(
            road.id, road.length,
            (min(mins[0], default=0), min(mins[2], default=0)),
            (min(mins[1], default=0), min(mins[3], default=0)),
            len(rg), float(sum(g.length for g in rg)),
            float(std_by_road[ri]) if np.isfinite(std_by_road[ri]) else math.inf,
            int(hidden.counted[ri]) if hidden is not None else 0,
            int(hidden.hidden[ri]) if hidden is not None else 0,
            float(hidden.lost[ri]) if hidden is not None else 0.0,
        ))
    finite = np.isfinite(profile.std)
    if finite.any():
        w = int(np.flatnonzero(finite)[np.argmax(profile.std[finite])])
        worst = float(profile.std[w])
        worst_at: tuple[str, str, float, float] | None = (
            topo.roads[int(profile.road[w])].id, "+" if profile.direction[w] > 0 else "-",
            float(profile.xy[w, 0]), float(profile.xy[w, 1]))
    else:
        worst, worst_at = math.inf, None
    count_profile = CountProfile(segs.road, segs.offset, segs.a, segs.u, segs.length, chan, counts.s0, counts.s1,
                                 counts.count, long_enough)
    return CoverageResult(topo.name, len(layout), topo.road_length, float(max_std), float(step), gaps,
                          tuple(roads), calib, worst, worst_at, assoc, profile, count_profile)


def _merge_gaps(topo: "Topology", rows: list[tuple[int, int, str, float, float]]) -> tuple[Gap, ...]:
    """Join gaps that touch across a road's corners; order by road, direction, reason, position."""
    rows.sort(key=lambda r: (r[0], r[1], GAP_REASONS.index(r[2]), r[3], r[4]))
    merged: list[list[Any]] = []
    for r in rows:
        if merged and merged[-1][:3] == list(r[:3]) and r[3] <= merged[-1][4] + 1e-9:
            merged[-1][4] = max(merged[-1][4], r[4])
        else:
            merged.append(list(r))
    out = []
    for ri, d, reason, a, b in merged:
        if reason != "geometry" and b - a < MIN_GAP_M:
            continue
        road = topo.roads[ri]
        pa, pb = _road_point(road, a), _road_point(road, b)
        if d == 0:
            out.append(Gap(road.id, "+", pa, pb, b - a, reason, a, b))
        else:
            out.append(Gap(road.id, "-", pb, pa, b - a, reason, b, a))
    return tuple(out)


def _road_point(road: Any, s: float) -> tuple[float, float]:
    acc = 0.0
    for seg in road.segments:
        if s <= acc + seg.length + 1e-12 or seg is road.segments[-1]:
            t = min(max(s - acc, 0.0), seg.length)
            dx, dy = seg.direction
            return (round(seg.a[0] + t * dx, 9) + 0.0, round(seg.a[1] + t * dy, 9) + 0.0)
        acc += seg.length
    return (float(road.points[0][0]), float(road.points[0][1]))
