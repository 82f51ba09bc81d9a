"""What the AGV's sensors report: lidar detections of reflectors, false returns, outages.

Only readings leave this module; the truth (which reflector, which return is false) stays with
the simulator for scoring.

The lidar sees a reflector when it is within ``min_range``..``max_range``, wide enough to be hit
fully by a beam (``diameter >= range * resolution``, the full-hit rule, and within the rule's
``reflector_range``), inside the field of view, not hidden by an obstacle, and not hidden by a
nearer reflector: the visibility rule of :mod:`reflectorcli.geometry.visibility`, with what a
real lidar returns at its edges (a partly hidden reflector whose visible part holds a full beam
returns that part's centre, reflectors within one footprint merge into one echo; ``Scan.clean``
marks those for scoring). The reflectors that may stand in the way are the cell's candidates
(those one obstacle hides from the whole cell are not among them, a difference from ``check``
only where a hidden reflector's span reaches past the obstacle's edge). What a scan needs is
prepared per 1 m cell of the lidar's position, lazily and cached: the reflectors within reach of
the cell, minus those that one obstacle hides from the whole cell (from all four corners of a
convex cell behind a convex piece, the whole cell is in its shadow), and, for the rest, the
obstacle pieces whose bounding box touches the box around the cell and the reflector — the only
ones that can cut the ray; and per 0.25 m sub-cell the pairs of reflectors that may come within a
footprint of each other (rule 5). Per scan, one compiled call
(:func:`~reflectorcli.sim.lidar_kernel.scan_rule`) applies the rule to those, with misses, false
returns and noise. Obstacles are split into convex pieces (rectangles as they are, other polygons
triangulated).

Noise comes from pre-drawn blocks of a :class:`numpy.random.Generator` (:class:`Pool`), so the
per-scan cost is a slice, and each kind of noise has its own stream (changing the miss
probability does not change the range noise).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import shapely
from numpy.typing import NDArray
from reflectorcli.geometry.neighbours import PointTree

from reflectorcli.geometry.visibility import NEARER_TOL, LidarRule, pairs_near

from .lidar_kernel import MAX_FALSE_PER_ZONE, returns, scan_rule

__all__ = ["Pool", "StepSensors", "convex_pieces", "segments_blocked", "rects_blocked", "Zone", "Lidar", "Scan"]

_EPS_T = 1e-9
_NO_I = np.zeros(0, dtype=np.int64)
_NO_F = np.zeros(0)
_NO_PLANES = np.zeros((0, 4, 3))


class Pool:
    """Pre-drawn random numbers from a Generator, handed out in slices (deterministic per seed)."""

    def __init__(self, rng: np.random.Generator, kind: str = "normal", block: int = 16384) -> None:
        self._rng = rng
        self._kind = kind
        self._block = block
        self._buf = self._draw(block)
        self._i = 0

    def _draw(self, n: int) -> NDArray[np.float64]:
        if self._kind == "normal":
            return self._rng.standard_normal(n)
        return self._rng.random(n)

    def take(self, n: int) -> NDArray[np.float64]:
        """The next ``n`` numbers."""
        if self._i + n > len(self._buf):
            rest = self._buf[self._i:]
            self._buf = np.concatenate([rest, self._draw(max(self._block, n))])
            self._i = 0
        out = self._buf[self._i:self._i + n]
        self._i += n
        return out

    def reserve(self, n: int) -> tuple[NDArray[np.float64], int]:
        """The buffer and the position of the next number, with at least ``n`` numbers from there
        (for a compiled caller that takes some of them and moves the position past them)."""
        if self._i + n > len(self._buf):
            rest = self._buf[self._i:]
            self._buf = np.concatenate([rest, self._draw(max(self._block, n))])
            self._i = 0
        return self._buf, self._i

    def one(self) -> float:
        """The next number as a Python float (what ``float(take(1)[0])`` gives, cheaper)."""
        i = self._i
        if i >= len(self._buf):
            self._buf = self._draw(self._block)  # nothing left over: a fresh block, as take would
            i = 0
        self._i = i + 1
        return float(self._buf[i])

    def floats(self, n: int) -> list[float]:
        """The next ``n`` numbers as Python floats (fast to index in scalar loops)."""
        return self.take(n).tolist()  # type: ignore[no-any-return]


class StepSensors:
    """The per-step sensors: odometer (nominal wheel travel), gyro and compass, with noise and bias.

    Noise comes from ``pool`` in blocks of ``block`` numbers, three per step (odometer, gyro,
    compass); a Generator's stream does not depend on how it is chunked, so the block size
    changes no number, and a short run converts fewer unused ones to floats.
    """

    __slots__ = ("_pool", "_block", "_buf", "_i", "dt", "odo_noise", "gyro_noise", "gyro_bias",
                 "compass_noise", "compass_bias")

    def __init__(self, pool: Pool, *, dt: float, odometer_noise: float, gyro_noise: float, gyro_bias: float,
                 compass_noise: float, compass_bias: float, block: int = 3 * 1024) -> None:
        self._pool = pool
        self._block = block
        self._buf = pool.floats(block)
        self._i = 0
        self.dt = dt
        self.odo_noise, self.gyro_noise, self.gyro_bias = odometer_noise, gyro_noise, gyro_bias
        self.compass_noise, self.compass_bias = compass_noise, compass_bias

    def read(self, v: float, w_true: float, heading: float) -> tuple[float, float, float]:
        """Odometer increment (metres) at nominal speed ``v``, gyro (rad/s), compass (rad)."""
        i = self._i
        buf = self._buf
        if i + 3 > len(buf):
            buf = self._buf = self._pool.floats(self._block)
            i = 0
        self._i = i + 3
        return (v * self.dt * (1.0 + self.odo_noise * buf[i]), w_true + self.gyro_bias + self.gyro_noise * buf[i + 1],
                heading + self.compass_bias + self.compass_noise * buf[i + 2])


def convex_pieces(polygons: Sequence[shapely.Polygon]) -> NDArray[np.float64]:
    """Obstacles as convex pieces of up to four half-planes ``n . p <= c``: array (K, 4, 3).

    Axis-parallel rectangles stay whole; other polygons are triangulated (constrained Delaunay
    where shapely has it, otherwise by ear clipping of the exterior through shapely).
    """
    rows: list[list[tuple[float, float, float]]] = []
    for poly in polygons:
        if poly.is_empty:
            continue
        x0, y0, x1, y1 = poly.bounds
        if abs(poly.area - (x1 - x0) * (y1 - y0)) <= 1e-9 * max(1.0, poly.area):
            rows.append([(-1.0, 0.0, -x0), (1.0, 0.0, x1), (0.0, -1.0, -y0), (0.0, 1.0, y1)])
            continue
        tris = _triangles(poly)
        for tri in tris:
            c = np.asarray(tri.exterior.coords)[:3]
            if _cross(c[1] - c[0], c[2] - c[0]) < 0:  # make counter-clockwise
                c = c[::-1]
            planes = []
            for i in range(3):
                p, q = c[i], c[(i + 1) % 3]
                n = np.array([q[1] - p[1], -(q[0] - p[0])])  # outward normal of a CCW edge
                planes.append((float(n[0]), float(n[1]), float(n @ p)))
            planes.append((0.0, 0.0, 1.0))  # padding: always satisfied
            rows.append(planes)
    return np.array(rows, dtype=float).reshape(-1, 4, 3)


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _triangles(poly: shapely.Polygon) -> list[shapely.Polygon]:
    fn = getattr(shapely, "constrained_delaunay_triangles", None)
    if fn is not None:
        return list(shapely.get_parts(fn(poly)))
    tris = shapely.get_parts(shapely.delaunay_triangles(poly))
    return [t for t in tris if poly.contains(t.representative_point())]


def segments_blocked(px: NDArray[np.float64], py: NDArray[np.float64], qx: NDArray[np.float64],
                     qy: NDArray[np.float64], planes: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether each segment p -> q passes through the interior of its convex piece.

    ``planes`` is (P, 4, 3): the piece of each segment. Touching an edge or ending on the
    boundary (a reflector on a shelf's face) does not block. Cyrus-Beck clipping, vectorised.

    >>> sq = convex_pieces([shapely.box(1, -1, 2, 1)])
    >>> z = np.zeros(2)
    >>> segments_blocked(z, z, np.array([3.0, 3.0]), np.array([0.0, 4.0]), np.repeat(sq, 2, axis=0))
    array([ True, False])
    """
    nx, ny, c = planes[..., 0], planes[..., 1], planes[..., 2]
    dx = (qx - px)[:, None]
    dy = (qy - py)[:, None]
    denom = nx * dx + ny * dy
    num = c - (nx * px[:, None] + ny * py[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / denom
    parallel = np.abs(denom) < 1e-15
    outside = (parallel & (num <= 1e-12)).any(axis=1)
    enter = np.where(denom < -1e-15, t, -np.inf).max(axis=1)
    leave = np.where(denom > 1e-15, t, np.inf).min(axis=1)
    t0 = np.maximum(enter, 0.0)
    t1 = np.minimum(leave, 1.0)
    return np.asarray((~outside) & (t1 - t0 > _EPS_T) & (enter < 1.0 - _EPS_T) & (leave > _EPS_T))


def rects_blocked(px: float, py: float, qx: NDArray[np.float64], qy: NDArray[np.float64],
                  x0: NDArray[np.float64], y0: NDArray[np.float64], x1: NDArray[np.float64],
                  y1: NDArray[np.float64]) -> NDArray[np.bool_]:
    """:func:`segments_blocked` for axis-parallel rectangles and one start point (slab test).

    Same rule: the segment must pass through the interior; touching or ending on an edge does
    not block.

    >>> bool(rects_blocked(0.0, 0.5, np.array([3.0]), np.array([0.5]), np.array([1.0]), np.array([0.0]),
    ...                    np.array([2.0]), np.array([1.0]))[0])
    True
    """
    dx = qx - px
    dy = qy - py
    par_x = np.abs(dx) < 1e-15
    par_y = np.abs(dy) < 1e-15
    sdx = np.where(par_x, 1.0, dx)
    sdy = np.where(par_y, 1.0, dy)
    ta = (x0 - px) / sdx
    tb = (x1 - px) / sdx
    tc = (y0 - py) / sdy
    td = (y1 - py) / sdy
    enter = np.maximum(np.where(par_x, -np.inf, np.minimum(ta, tb)), np.where(par_y, -np.inf, np.minimum(tc, td)))
    leave = np.minimum(np.where(par_x, np.inf, np.maximum(ta, tb)), np.where(par_y, np.inf, np.maximum(tc, td)))
    outside = (par_x & ((px <= x0 + 1e-12) | (px >= x1 - 1e-12))) | (par_y & ((py <= y0 + 1e-12) | (py >= y1 - 1e-12)))
    t0 = np.maximum(enter, 0.0)
    t1 = np.minimum(leave, 1.0)
    return (~outside) & (t1 - t0 > _EPS_T) & (enter < 1.0 - _EPS_T) & (leave > _EPS_T)


@dataclass(frozen=True)
class Zone:
    """An axis-parallel rectangle: interference (false returns per scan) or a lidar outage."""

    id: str
    x0: float
    y0: float
    x1: float
    y1: float
    rate: float = 0.0

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    def distance(self, x: float, y: float) -> float:
        dx = max(self.x0 - x, 0.0, x - self.x1)
        dy = max(self.y0 - y, 0.0, y - self.y1)
        return math.hypot(dx, dy)


class Scan(NamedTuple):
    """One lidar scan as the AGV's software receives it, plus the truth kept for scoring.

    (A named tuple: one is made per scan, and it is five times cheaper than a frozen dataclass.)
    """

    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    #: truth: reflector index of each detection, -1 for a false return
    truth: NDArray[np.int64]
    #: truth: reflectors that were visible (before misses)
    visible: int
    #: truth: per detection, False for a biased return (a partly hidden reflector's visible part,
    #: or a merged echo: rule 5's edges); None when every detection is clean
    clean: NDArray[np.bool_] | None = None


#: a cell's sub-cells (for the pairs of rule 5) are this many times smaller (each way)
_SUB = 4


class _Cell:
    __slots__ = ("cand", "xy", "xs", "ys", "pair_c", "pair_planes", "near", "occ")

    def __init__(self, cand: NDArray[np.int64], xy: NDArray[np.float64], pair_c: NDArray[np.int64],
                 pair_planes: NDArray[np.float64], near: bool = True) -> None:
        self.cand = cand
        self.xy = xy
        # 1-D coordinate arrays: boolean selection on them is ten times faster than on (n, 2)
        self.xs = np.ascontiguousarray(xy[:, 0])
        self.ys = np.ascontiguousarray(xy[:, 1])
        self.pair_c = pair_c
        self.pair_planes = pair_planes
        #: sub-cell -> the candidate pairs that may hide one another from somewhere in it (rule 5)
        self.occ: dict[tuple[int, int], tuple[NDArray[np.int64], NDArray[np.int64]]] = {}
        #: some reflector may be closer than the minimum range from somewhere in the cell
        self.near = near


class Lidar:
    """The lidar's view of a layout: visible reflectors, readings with noise, false returns.

    Parameters
    ----------
    reflectors_xy : (N, 2) reflector centres.
    diameter : reflector diameter (metres), for the full-hit rule.
    obstacles : polygons that block the laser.
    max_range, min_range, resolution, range_noise, bearing_noise : the lidar, SI units.
    interference : zones with ``rate`` false returns per scan (already scaled for sunlight).
    outages : zones where the lidar sees no reflector while it is inside.
    cell : size of the visibility cache cells (metres).
    cells : a dict to keep the visibility cache in (shared between lidars over the same layout,
        obstacles and range); keyed by the settings it depends on.
    """

    def __init__(self, reflectors_xy: NDArray[np.float64], *, diameter: float, obstacles: Sequence[shapely.Polygon],
                 max_range: float, min_range: float, resolution: float, range_noise: float, bearing_noise: float,
                 miss_prob: float = 0.0, interference: Sequence[Zone] = (), outages: Sequence[Zone] = (),
                 cell: float = 1.0, cells: dict[Any, Any] | None = None, rule: LidarRule | None = None) -> None:
        self.xy = np.ascontiguousarray(reflectors_xy, dtype=float).reshape(-1, 2)
        self.max_range = float(max_range)
        self.min_range = float(min_range)
        #: the visibility rule of :mod:`reflectorcli.geometry.visibility` (field of view, beam
        #: footprint, reflector range); reflectors hide each other whatever it says
        self.rule = rule if rule is not None else LidarRule(min_range=self.min_range, max_range=self.max_range,
                                                            resolution=float(resolution))
        self.radius = float(diameter) / 2.0
        self._half_fov = math.pi if self.rule.full_circle else self.rule.fov / 2.0
        # the full-hit rule caps the useful range: diameter >= range * resolution
        self.reach = min(self.max_range, self.rule.reach, diameter / resolution if resolution > 0 else math.inf)
        self.reach2 = self.reach * self.reach
        self.min2 = self.min_range * self.min_range
        self.max2 = self.max_range * self.max_range
        self.range_noise = float(range_noise)
        self.bearing_noise = float(bearing_noise)
        self.miss_prob = float(miss_prob)
        self.interference = tuple(z for z in interference if z.rate > 0)
        #: the zones for the compiled scan (x0, y0, x1, y1, rate), and the uniform and normal draws to
        #: reserve for their false returns per scan
        self._zones = np.array([(z.x0, z.y0, z.x1, z.y1, z.rate) for z in self.interference],
                               dtype=float).reshape(-1, 5)
        self._false_cap = len(self.interference) * MAX_FALSE_PER_ZONE
        self._false_draws = len(self.interference) * (1 + 2 * MAX_FALSE_PER_ZONE)
        #: the compiled scan's per-reading outputs (grown as cells need)
        self._src_buf = np.empty(0, dtype=np.int64)
        self._clean_buf = np.empty(0, dtype=np.bool_)
        #: what the lidar's view is inside an outage: no candidate
        self._blind = _Cell(_NO_I, np.zeros((0, 2)), _NO_I, _NO_PLANES, near=False)
        self.outages = tuple(outages)
        self.cell = float(cell)
        self.sub = self.cell / _SUB
        self.planes = convex_pieces(list(obstacles))
        lo = np.full((len(self.planes), 2), np.inf)
        hi = np.full((len(self.planes), 2), -np.inf)
        for k, poly in enumerate(_piece_bounds(obstacles)):
            lo[k], hi[k] = poly[:2], poly[2:]
        self.piece_lo, self.piece_hi = lo, hi
        self.piece_vertices = _piece_vertices(obstacles)
        # a piece is an axis-parallel rectangle when its four half-planes are the box's
        self.piece_is_rect = np.array([
            bool(np.allclose(np.abs(pl[:, :2]), [[1, 0], [1, 0], [0, 1], [0, 1]])) for pl in self.planes
        ], dtype=bool).reshape(-1)
        self._tree = PointTree(self.xy) if len(self.xy) else None
        shared = cells if cells is not None else {}
        key = (self.reach, self.min_range, self.cell, len(self.xy), len(self.planes), self.radius,
               self.rule.beam_width, self.rule.divergence)
        self._cells: dict[tuple[int, int], _Cell] = shared.setdefault(key, {})

    # ------------------------------------------------------------------ visibility
    def _cell(self, i: int, j: int) -> _Cell:
        c = self.cell
        x0, y0 = i * c, j * c
        cx, cy = x0 + c / 2, y0 + c / 2
        empty_i = np.zeros(0, dtype=np.int64)
        if self._tree is None:
            return _Cell(empty_i, np.zeros((0, 2)), empty_i, np.zeros((0, 4, 3)))
        cand = np.asarray(self._tree.query_ball_point((cx, cy), self.reach + c * math.sqrt(0.5) + 1e-6),
                          dtype=np.int64)
        cand.sort()
        pts = self.xy[cand]
        pair_c, pair_planes = empty_i, np.zeros((0, 4, 3))
        if len(cand) and len(self.planes):
            # pieces whose box meets the box around the cell and the reflector: the only ones
            # that can cut a ray from inside the cell to that reflector
            bx0 = np.minimum(pts[:, 0], x0)[:, None]
            bx1 = np.maximum(pts[:, 0], x0 + c)[:, None]
            by0 = np.minimum(pts[:, 1], y0)[:, None]
            by1 = np.maximum(pts[:, 1], y0 + c)[:, None]
            # only pieces within reach of the cell can lie between it and a candidate
            gx = np.maximum(np.maximum(self.piece_lo[:, 0] - (x0 + c), x0 - self.piece_hi[:, 0]), 0.0)
            gy = np.maximum(np.maximum(self.piece_lo[:, 1] - (y0 + c), y0 - self.piece_hi[:, 1]), 0.0)
            near_k = np.flatnonzero(gx * gx + gy * gy <= (self.reach + 1e-6) ** 2)
            lo_n, hi_n = self.piece_lo[near_k], self.piece_hi[near_k]
            touch = ((lo_n[None, :, 0] < bx1) & (hi_n[None, :, 0] > bx0)
                     & (lo_n[None, :, 1] < by1) & (hi_n[None, :, 1] > by0))
            pc, pk = np.nonzero(touch)
            pk = near_k[pk]
            hidden_all, clear = self._classify(x0, y0, c, pts[pc, 0], pts[pc, 1], pk)
            hidden = np.zeros(len(cand), dtype=bool)
            hidden[pc[hidden_all]] = True
            keep = ~hidden
            new_pos = np.cumsum(keep) - 1
            sel = keep[pc] & ~clear
            pair_c = new_pos[pc[sel]]
            pair_planes = np.ascontiguousarray(self.planes[pk[sel]])
            cand = cand[keep]
            pts = pts[keep]
        dc = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) if len(pts) else np.zeros(0)
        near = bool((dc <= self.min_range + c * math.sqrt(0.5) + 1e-9).any())
        return _Cell(cand, np.ascontiguousarray(pts), pair_c, pair_planes, near)

    def _classify(self, x0: float, y0: float, c: float, qx: NDArray[np.float64], qy: NDArray[np.float64],
                  pk: NDArray[np.int64]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """For pairs (reflector at ``(qx, qy)``, convex piece ``pk``) and the square cell at
        ``(x0, y0)`` of side ``c``: whether the piece hides the reflector from the whole cell, and
        whether it cannot hide it from anywhere in the cell (the rest needs a per-ray test)."""
        corners = np.array([(x0, y0), (x0 + c, y0), (x0 + c, y0 + c), (x0, y0 + c)])
        n = len(pk)
        from_corner = np.zeros((4, n), dtype=bool)
        rect = self.piece_is_rect[pk]
        if rect.any():  # rectangles (the usual shelves, walls, columns): the cheaper slab test
            ri = np.flatnonzero(rect)
            lo, hi = self.piece_lo[pk[ri]], self.piece_hi[pk[ri]]
            for k, (ax, ay) in enumerate(corners):
                from_corner[k, ri] = rects_blocked(ax, ay, qx[ri], qy[ri], lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])
        if not rect.all():
            gi = np.flatnonzero(~rect)
            planes = self.planes[pk[gi]]
            m = len(gi)
            for k, (ax, ay) in enumerate(corners):
                from_corner[k, gi] = segments_blocked(np.full(m, ax), np.full(m, ay), qx[gi], qy[gi], planes)
        # hidden from all four corners by one convex piece -> hidden from the whole cell
        hidden_all = np.asarray(from_corner.all(axis=0))
        # a piece that cuts no corner ray, does not overlap the cell and has no vertex inside
        # the hull of the cell and the reflector cannot cut any ray: the pair is clear
        clear = np.asarray(~from_corner.any(axis=0))
        if clear.any():
            ci = np.flatnonzero(clear)
            lo, hi = self.piece_lo[pk[ci]], self.piece_hi[pk[ci]]
            overlaps = (lo[:, 0] < x0 + c) & (hi[:, 0] > x0) & (lo[:, 1] < y0 + c) & (hi[:, 1] > y0)
            inside = _vertices_in_fan(self.piece_vertices[pk[ci]], qx[ci], qy[ci], corners)
            clear[ci[overlaps | inside]] = False
        return hidden_all, clear

    def _lookup(self, x: float, y: float) -> _Cell:
        key = (math.floor(x / self.cell), math.floor(y / self.cell))
        cell = self._cells.get(key)
        if cell is None:
            cell = self._cells[key] = self._cell(*key)
        return cell

    def visible(self, x: float, y: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Reflectors within reach and not hidden by an obstacle from the lidar at ``(x, y)``
        (rules 1, 3 and 4; no field of view, no rule 5): indices and offsets ``(n, 2)`` (map frame)."""
        cell = self._lookup(x, y)
        src = returns(cell.xs, cell.ys, x, y, 0.0, self.reach2, self.min2 if cell.near else -1.0, cell.pair_c,
                      cell.pair_planes, _NO_I, _NO_I, self.radius, math.pi, 0.0, 0.0, 0.0, 0.0)[0]
        return cell.cand[src], np.stack([cell.xs[src] - x, cell.ys[src] - y], axis=1)

    def _pairs(self, cell: _Cell, x: float, y: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The candidate pairs of ``cell`` that may come within a footprint from the lidar's
        sub-cell (:func:`~reflectorcli.geometry.visibility.pairs_near`, cached per sub-cell)."""
        s = self.sub
        skey = (math.floor(x / s), math.floor(y / s))
        pr = cell.occ.get(skey)
        if pr is None:
            pr = cell.occ[skey] = pairs_near((skey[0] + 0.5) * s, (skey[1] + 0.5) * s, s * math.sqrt(0.5),
                                             cell.xy, self.radius, self.rule)
        return pr

    # ------------------------------------------------------------------ readings
    def scan(self, x: float, y: float, heading: float, noise: Pool, uniform: Pool) -> Scan:
        """One scan from the lidar pose ``(x, y, heading)``: noisy ranges and bearings, false returns.

        Returns come in no particular order (true detections first, then false ones); the
        software does not rely on beam order. Bearings are the lidar-frame angles plus noise
        (within a noise width of [-pi, pi]). The visibility rule and rule 5's edges are one
        compiled call (:func:`~reflectorcli.sim.lidar_kernel.scan_rule`) on the cached cell data.
        """
        if self.outages and any(z.contains(x, y) for z in self.outages):
            cell = self._blind  # the lidar sees no reflector; interference still gives false returns
            pr = (_NO_I, _NO_I)
        else:
            c = self.cell
            key = (math.floor(x / c), math.floor(y / c))
            known = self._cells.get(key)
            if known is None:
                known = self._cells[key] = self._cell(*key)
            cell = known
            s = self.sub
            occ = cell.occ.get((math.floor(x / s), math.floor(y / s)))
            pr = self._pairs(cell, x, y) if occ is None else occ
        rule = self.rule
        nc = len(cell.xs)
        if len(self._src_buf) < nc + self._false_cap:
            self._src_buf = np.empty(2 * nc + self._false_cap, dtype=np.int64)
            self._clean_buf = np.empty(2 * nc + self._false_cap, dtype=np.bool_)
        # Pool.reserve, inlined (every scan)
        ui, ubuf = uniform._i, uniform._buf
        if ui + nc + self._false_draws > len(ubuf):
            ubuf, ui = uniform.reserve(nc + self._false_draws)
        ei, ebuf = noise._i, noise._buf
        if ei + 2 * (nc + self._false_cap) > len(ebuf):
            ebuf, ei = noise.reserve(2 * (nc + self._false_cap))
        rb, edges, n_vis, u_used = scan_rule(
            cell.xs, cell.ys, x, y, heading, self.reach2, self.min2 if cell.near else -1.0, cell.pair_c,
            cell.pair_planes, pr[0], pr[1], self.radius, self._half_fov, rule.beam_width, rule.divergence,
            rule.resolution, NEARER_TOL, ubuf, ui, self.miss_prob, self._zones, self.min2, self.max2,
            self.max_range, ebuf, ei, self.range_noise, self.bearing_noise, self._src_buf, self._clean_buf)
        m = rb.shape[1]
        uniform._i = ui + u_used
        noise._i = ei + 2 * m
        r, b = rb[0], rb[1]
        src = self._src_buf[:m]
        clean = self._clean_buf[:m].copy() if edges else None
        if m and src[-1] < 0:  # false returns (they come last)
            truth = np.where(src >= 0, cell.cand[np.maximum(src, 0)] if nc else -1, -1)
        else:
            truth = cell.cand[src]
        return Scan(r, b, truth, n_vis, clean)

def _piece_bounds(obstacles: Sequence[shapely.Polygon]) -> list[tuple[float, float, float, float]]:
    """Bounds of each convex piece, in the order :func:`convex_pieces` makes them."""
    out: list[tuple[float, float, float, float]] = []
    for poly in obstacles:
        if poly.is_empty:
            continue
        x0, y0, x1, y1 = poly.bounds
        if abs(poly.area - (x1 - x0) * (y1 - y0)) <= 1e-9 * max(1.0, poly.area):
            out.append((x0, y0, x1, y1))
            continue
        for tri in _triangles(poly):
            out.append(tri.bounds)
    return out


def _piece_vertices(obstacles: Sequence[shapely.Polygon]) -> NDArray[np.float64]:
    """Corners of each convex piece (K, 4, 2), triangles padded with their first corner."""
    out: list[list[tuple[float, float]]] = []
    for poly in obstacles:
        if poly.is_empty:
            continue
        x0, y0, x1, y1 = poly.bounds
        if abs(poly.area - (x1 - x0) * (y1 - y0)) <= 1e-9 * max(1.0, poly.area):
            out.append([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            continue
        for tri in _triangles(poly):
            c = [tuple(p) for p in np.asarray(tri.exterior.coords)[:3]]
            out.append([*c, c[0]])
    return np.array(out, dtype=float).reshape(-1, 4, 2)


def _vertices_in_fan(verts: NDArray[np.float64], qx: NDArray[np.float64], qy: NDArray[np.float64],
                     corners: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether any vertex of each piece (P, 4, 2) lies in the hull of the cell and its reflector.

    The hull is the cell plus the four triangles (reflector, corner i, corner i+1); a point in
    the cell counts as inside too (that case is handled as an overlap by the caller anyway).
    """
    vx, vy = verts[..., 0], verts[..., 1]  # (P, 4)
    inside = np.zeros(vx.shape, dtype=bool)
    X = np.stack([qx, qy], axis=1)[:, None, :]  # (P, 1, 2)
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        tri = (X[..., 0], X[..., 1], a[0], a[1], b[0], b[1])
        inside |= _in_triangle(vx, vy, *tri)
    return np.asarray(inside.any(axis=1))


def _in_triangle(px: NDArray[np.float64], py: NDArray[np.float64], ax: Any, ay: Any, bx: float, by: float,
                 cx: float, cy: float) -> NDArray[np.bool_]:
    d1 = (px - bx) * (ay - by) - (ax - bx) * (py - by)
    d2 = (px - cx) * (by - cy) - (bx - cx) * (py - cy)
    d3 = (px - ax) * (cy - ay) - (cx - ax) * (py - ay)
    neg = (d1 < -1e-12) | (d2 < -1e-12) | (d3 < -1e-12)
    pos = (d1 > 1e-12) | (d2 > 1e-12) | (d3 > 1e-12)
    return np.asarray(~(neg & pos))
