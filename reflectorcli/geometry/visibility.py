"""The one sensing model: which reflectors a lidar sees, from a point and along a road.

``check``, the simulator and ``optimize`` all ask the same question, so they share this
module. A reflector ``j`` is **visible** from the lidar at ``L`` with heading ``psi`` when
all of these hold (issue 12; CONTRACT.md "Additions" has the map keys):

1. range: ``min_range <= d <= max_range`` (``d = |Q - L|``, ``Q`` the reflector's centre;
   a lidar inside a cylinder sees nothing of it);
2. field of view: the centre bearing is within ``fov / 2`` of ``psi`` (touching the edge counts);
3. full hit: ``d <= reflector_range`` and the apparent width is at least ``d * resolution``
   (a cylinder's diameter; a flat reflector's ``width * cos(incidence)``, seen only from its
   front with ``incidence <= max_incidence``);
4. line of sight: no obstacle crosses ``L -> Q`` (the caller's obstacle test, see :func:`visible`);
5. separated: no **nearer** reflector ``k`` (``d_k^2 <= d_j^2 + NEARER_TOL``: a tie hides both)
   comes within one beam footprint of it in angle. A cylinder of radius ``r`` spans
   ``bearing +- asin(r / d)``; a flat one spans its two end points. With
   ``beam(d) = beam_width + d * divergence`` and ``phi = beam(d_j) / d_j``, ``j`` is hidden by
   ``k`` when the angular gap between the two spans is at most ``phi`` (for cylinders
   ``|bearing_j - bearing_k| <= alpha_j + alpha_k + phi``); touching counts. Any reflector
   standing there hides, whether or not the lidar sees it itself (it is a solid object). A
   lidar inside a reflector sees nothing behind it either.

::

      L ----------- k ------------ j        alpha_k = asin(r_k / d_k)
        \\  ) alpha_k + alpha_j + phi        j hidden when the bearings differ by no more
         `-----------------------.          than the two half-widths plus the footprint angle

Along a straight road the lidar moves on a line ``L(t) = P0 + t u``; the set of ``t`` where
``j`` is visible is a union of intervals, found here **exactly**:

* rules 1-3 are closed form (an annulus, a half-line for the field of view, a cone and a
  quadratic for a flat reflector's incidence and full hit);
* rule 4 is the caller's shadow intervals (:func:`sight_shadows` reuses the obstacle
  shadows of :mod:`reflectorcli.coverage`);
* rule 5: ``k`` can hide ``j`` somewhere on a piece of ``j``'s stretch only when ``k`` lies
  within ``rho`` of the triangle (piece, ``Q_j``) (``rho`` bounds ``d_k * sin`` of the allowed
  angle), so candidate pairs come from a bucketed box query in the segment's frame. For two
  cylinders and no footprint the condition is algebraic: with ``v = Q - L``,
  ``|dtheta| <= alpha_j + alpha_k`` is ``v_j.v_k + r_j r_k >= 0`` and
  ``|r_k v_j + r_j v_k|^2 >= (v_j x v_k)^2``, and both sides are quadratic in ``t`` (Lagrange's
  identity), so the hidden set is solved in closed form. Otherwise (a footprint, a flat
  reflector) the line is cut at the pair's critical points (foot points, the collinear point,
  where the nearer one changes, the footprint-free roots), each piece is sampled on a grid
  refined towards its ends, and every change of the hidden state is bisected to
  :data:`T_TOL` metres, using the very arithmetic of the point rule.

The brute-force oracle (sample by sample along a road, :func:`visible` at every sample) is
:mod:`reflectorcli.geometry.visibility_brute`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.angles import TWO_PI, wrap_angle

__all__ = [
    "CYLINDER",
    "FLAT",
    "REFLECTOR_TYPES",
    "NEARER_TOL",
    "T_TOL",
    "REASONS",
    "Reflectors",
    "LidarRule",
    "angular_spans",
    "hidden_mask",
    "visible",
    "visibility_reasons",
    "Stretches",
    "candidate_stretches",
    "hidden_pieces",
    "subtract_stretches",
    "visible_stretches",
    "occlude",
    "Echoes",
    "scan_echoes",
    "cylinder_echoes",
    "resolve_echoes",
    "pairs_near",
    "shapes_of",
    "sight_shadows",
]

#: reflector kinds (``Reflectors.kind``)
CYLINDER, FLAT = 0, 1
REFLECTOR_TYPES = {"cylinder": CYLINDER, "flat": FLAT}
#: ``k`` counts as nearer than ``j`` when ``d_k^2 <= d_j^2 + NEARER_TOL`` (m^2): equal distances
#: (a pair mirrored about the road centre) hide each other, as their merged echo would
NEARER_TOL = 1e-9
#: interval ends found by bisection are this close (metres) to the true end
T_TOL = 1e-7
#: reasons of :func:`visibility_reasons`, by code (0 = visible)
REASONS = ("visible", "range", "fov", "full_hit", "sight", "hidden")

_TWO_PI = TWO_PI
F = NDArray[np.float64]
SightArg = Union[None, NDArray[np.bool_], Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.bool_]]]


def _wrap(a: Any) -> Any:
    """Angle(s) to [-pi, pi): :func:`reflectorcli.geometry.angles.wrap_angle` on arrays."""
    return wrap_angle(np.asarray(a, dtype=float))


# ----------------------------------------------------------------------------- data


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
        return cls(xy, CYLINDER, diameter, 0.0, math.radians(60.0))

    @classmethod
    def flats(cls, xy: Any, width: Any, facing: Any, max_incidence: Any = math.radians(60.0)) -> "Reflectors":
        """Flat reflectors (tape) of width ``width`` facing ``facing`` (radians) at ``xy``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return cls(xy, FLAT, width, facing, max_incidence)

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
    fov: float = _TWO_PI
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
        return self.fov >= _TWO_PI - 1e-12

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


# ----------------------------------------------------------------------------- the point rule


def angular_spans(lx: Any, ly: Any, qx: Any, qy: Any, kind: Any, half: Any, facing: Any,
                  ) -> tuple[F, F, F, F]:
    """Angular span of each reflector seen from ``(lx, ly)`` (all arguments broadcast).

    Returns ``(mid, half_width, d, bearing)``: the span is ``mid +- half_width`` (radians, map
    frame), ``d`` the range to the centre, ``bearing`` the centre's bearing. A cylinder's span is
    centred on its bearing, ``asin(r / d)`` wide each way; a flat reflector spans its end points.
    A lidar inside a cylinder (``d <= r``) gets ``half_width = pi``: nothing behind it is seen.

    >>> mid, hw, d, b = angular_spans(0.0, 0.0, np.array([2.0]), np.array([0.0]), 0, 0.04, 0.0)
    >>> round(float(hw[0]), 6), float(d[0])
    (0.020001, 2.0)
    """
    dx = np.asarray(qx, dtype=float) - lx
    dy = np.asarray(qy, dtype=float) - ly
    dx, dy = np.broadcast_arrays(dx, dy)
    d = np.hypot(dx, dy)
    bearing = np.arctan2(dy, dx)
    half = np.broadcast_to(np.asarray(half, dtype=float), d.shape)
    kind = np.broadcast_to(np.asarray(kind), d.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        hw = np.where(d > half, np.arcsin(np.minimum(half / np.where(d > 0, d, 1.0), 1.0)), math.pi)
    mid = bearing.copy()
    fl = kind == FLAT
    if np.any(fl):
        f = np.broadcast_to(np.asarray(facing, dtype=float), d.shape)[fl]
        tx, ty = -np.sin(f) * half[fl], np.cos(f) * half[fl]
        c = bearing[fl]
        ra = _wrap(np.arctan2(dy[fl] + ty, dx[fl] + tx) - c)
        rb = _wrap(np.arctan2(dy[fl] - ty, dx[fl] - tx) - c)
        lo, hi = np.minimum(ra, rb), np.maximum(ra, rb)
        mid[fl] = c + (lo + hi) / 2.0
        hw_f = (hi - lo) / 2.0
        # the lidar on the plate itself: it sees nothing past it
        hw[fl] = np.where(d[fl] > 1e-12, hw_f, math.pi)
    return mid, hw, d, bearing


def _incidence_cos(lx: Any, ly: Any, qx: Any, qy: Any, facing: Any, d: Any) -> Any:
    """cos(incidence): the normal against the direction from the reflector to the lidar."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return ((lx - qx) * np.cos(facing) + (ly - qy) * np.sin(facing)) / np.where(d > 0, d, 1.0)


def _apparent_ok(rule: LidarRule, lx: Any, ly: Any, refl: Reflectors, idx: Any, d: F) -> NDArray[np.bool_]:
    """Rule 3 (full hit) for reflectors ``idx`` at ranges ``d``."""
    kind = refl.kind[idx]
    size = refl.size[idx]
    ok = d <= rule.reach
    app = size.copy()
    fl = kind == FLAT
    if np.any(fl):
        q = refl.xy[idx][fl]
        cos_i = _incidence_cos(lx, ly, q[:, 0], q[:, 1], refl.facing[idx][fl], d[fl])
        front = cos_i >= np.cos(np.minimum(refl.max_incidence[idx][fl], math.pi / 2)) - 1e-12
        app[fl] = np.where(front & (cos_i > 0), size[fl] * cos_i, -1.0)
    ok &= app >= d * rule.resolution
    return ok


def hidden_mask(mid: F, hw: F, d: F, rule: LidarRule, targets: Any = None) -> NDArray[np.bool_]:
    """Rule 5 from one lidar position: which reflectors a nearer one hides.

    ``mid``, ``hw``, ``d`` from :func:`angular_spans` over every reflector that may stand in the
    way (all those near the lidar); ``targets`` (indices, default all) are the ones to test.
    Pairs come from the spans sorted by angle (duplicated at +-2 pi for the wrap), so the cost
    is ``n log n`` plus the pairs that are close in angle.

    >>> mid, hw, d, _ = angular_spans(0.0, 0.0, np.array([2.0, 4.0, 0.0]), np.array([0.0, 0.0, 3.0]), 0, 0.04, 0.0)
    >>> hidden_mask(mid, hw, d, LidarRule()).tolist()
    [False, True, False]
    """
    n = len(mid)
    tg = np.arange(n) if targets is None else np.asarray(targets, dtype=np.int64).reshape(-1)
    out = np.zeros(len(tg), dtype=bool)
    if n < 2 or not len(tg):
        return out
    phi = rule.footprint_angle(d[tg]) if rule.has_footprint else np.zeros(len(tg))
    order = np.argsort(mid, kind="stable")
    m = mid[order]
    ext = np.concatenate([m - _TWO_PI, m, m + _TWO_PI])
    ext_i = np.concatenate([order, order, order])
    w = hw[tg] + float(hw.max()) + phi + 1e-12
    lo = np.searchsorted(ext, mid[tg] - w, "left")
    hi = np.searchsorted(ext, mid[tg] + w, "right")
    cnt = np.minimum(hi - lo, 3 * n)
    rows = np.repeat(np.arange(len(tg)), cnt)
    if not len(rows):
        return out
    k = ext_i[np.repeat(lo, cnt) + (np.arange(len(rows)) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
    j = tg[rows]
    sel = k != j
    rows, j, k = rows[sel], j[sel], k[sel]
    gap = np.abs(_wrap(mid[j] - mid[k])) - hw[j] - hw[k]
    hid = (gap <= phi[rows]) & (d[k] * d[k] <= d[j] * d[j] + NEARER_TOL)
    out[rows[hid]] = True
    return out


def visibility_reasons(lidar_xy: Sequence[float], heading: float, refl: Reflectors, rule: LidarRule, *,
                       sight: SightArg = None, targets: Any = None) -> NDArray[np.int8]:
    """Why each reflector is or is not visible from ``lidar_xy`` (codes into :data:`REASONS`).

    The first failing rule wins (range, field of view, full hit, line of sight, hidden).
    ``sight`` is ``None`` (no obstacles), a boolean mask of clear sight lines (one per
    target), or a callable ``clear(L (2,), Q (n, 2)) -> (n,) bool`` asked only about the
    reflectors that pass rules 1-3. ``targets`` restricts the answer to those indices (all
    reflectors still hide).

    >>> r = Reflectors.cylinders([[2, 0], [4, 0], [0, 40], [-3, 0]])
    >>> [REASONS[c] for c in visibility_reasons((0, 0), 0.0, r, LidarRule(fov=math.pi))]
    ['visible', 'hidden', 'range', 'fov']
    """
    lx, ly = float(lidar_xy[0]), float(lidar_xy[1])
    n = len(refl)
    tg = np.arange(n) if targets is None else np.asarray(targets, dtype=np.int64).reshape(-1)
    code = np.zeros(len(tg), dtype=np.int8)
    if not len(tg):
        return code
    q = refl.xy[tg]
    dx, dy = q[:, 0] - lx, q[:, 1] - ly
    d = np.hypot(dx, dy)
    inside = (refl.kind[tg] == CYLINDER) & (d <= refl.half[tg])
    r1 = (d >= rule.min_range) & (d <= rule.max_range) & ~inside
    code[~r1] = 1
    if not rule.full_circle:
        rel = np.abs(_wrap(np.arctan2(dy, dx) - heading))
        code[(code == 0) & (rel > rule.fov / 2.0)] = 2
    live = np.flatnonzero(code == 0)
    if len(live):
        ok = _apparent_ok(rule, lx, ly, refl, tg[live], d[live])
        code[live[~ok]] = 3
    live = np.flatnonzero(code == 0)
    if len(live) and sight is not None:
        if callable(sight):
            clear = np.asarray(sight(np.array([lx, ly]), q[live]), dtype=bool)
        else:
            clear = np.asarray(sight, dtype=bool).reshape(-1)[live]
        code[live[~clear]] = 4
    live = np.flatnonzero(code == 0)
    if len(live):
        # every reflector near enough to stand in the way hides; far ones cannot
        dall = np.hypot(refl.xy[:, 0] - lx, refl.xy[:, 1] - ly)
        near = np.flatnonzero(dall <= float(d[live].max()) + 1e-6)
        mid, hw, dn, _ = angular_spans(lx, ly, refl.xy[near, 0], refl.xy[near, 1], refl.kind[near],
                                       refl.half[near], refl.facing[near])
        pos = np.searchsorted(near, tg[live])
        hid = hidden_mask(mid, hw, dn, rule, pos)
        code[live[hid]] = 5
    return code


def visible(lidar_xy: Sequence[float], heading: float, refl: Reflectors, rule: LidarRule, *,
            sight: SightArg = None, targets: Any = None) -> NDArray[np.bool_]:
    """The point rule: a boolean mask, True where the reflector is visible (rules 1-5).

    See :func:`visibility_reasons` for ``sight`` and ``targets``.

    Poles of 80 mm, 0.5 m to the side, 1 m apart, seen from the road centre: the row shows 7.

    >>> poles = Reflectors.cylinders([[x + 0.5, 0.5] for x in range(30)])
    >>> np.flatnonzero(visible((0.0, 0.0), 0.0, poles, LidarRule())).tolist()
    [0, 1, 2, 3, 4, 5, 6]
    """
    return visibility_reasons(lidar_xy, heading, refl, rule, sight=sight, targets=targets) == 0


# ----------------------------------------------------------------------------- stretches along a line


@dataclass(frozen=True, eq=False)
class Stretches:
    """Intervals ``[t0, t1]`` of the line parameter, per reflector (sorted by reflector, then t0)."""

    refl: NDArray[np.int64]
    t0: F
    t1: F

    def __len__(self) -> int:
        return len(self.refl)

    @classmethod
    def empty(cls) -> "Stretches":
        return cls(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))

    @classmethod
    def make(cls, refl: Any, t0: Any, t1: Any) -> "Stretches":
        refl = np.asarray(refl, dtype=np.int64).reshape(-1)
        t0 = np.asarray(t0, dtype=float).reshape(-1)
        t1 = np.asarray(t1, dtype=float).reshape(-1)
        ok = t1 > t0
        refl, t0, t1 = refl[ok], t0[ok], t1[ok]
        order = np.lexsort((t0, refl))
        return cls(refl[order], t0[order], t1[order])

    def of(self, j: int) -> list[tuple[float, float]]:
        k0, k1 = np.searchsorted(self.refl, [j, j + 1])
        return [(float(a), float(b)) for a, b in zip(self.t0[k0:k1], self.t1[k0:k1])]

    def length(self, n: int) -> F:
        """Total length per reflector ``0 .. n-1``."""
        return np.bincount(self.refl, self.t1 - self.t0, minlength=n)

    def contains(self, j: Any, t: Any) -> NDArray[np.bool_]:
        """Whether ``t`` lies in a stretch of reflector ``j`` (elementwise over queries)."""
        j = np.asarray(j, dtype=np.int64).reshape(-1)
        t = np.asarray(t, dtype=float).reshape(-1)
        out = np.zeros(len(t), dtype=bool)
        k0 = np.searchsorted(self.refl, j, "left")
        k1 = np.searchsorted(self.refl, j, "right")
        for q in np.flatnonzero(k1 > k0):
            i = int(np.searchsorted(self.t0[k0[q]:k1[q]], t[q], "right")) - 1
            out[q] = i >= 0 and bool(self.t1[k0[q] + i] >= t[q])
        return out


def _frame(p0: Sequence[float], u: Sequence[float], xy: F) -> tuple[F, F]:
    """Reflectors in the line's frame: foot-point parameter ``t`` and lateral offset (left +)."""
    ux, uy = float(u[0]), float(u[1])
    rx = xy[:, 0] - float(p0[0])
    ry = xy[:, 1] - float(p0[1])
    return rx * ux + ry * uy, ry * ux - rx * uy


def _quad_ge0(a2: F, a1: F, a0: F) -> tuple[F, F, F, F]:
    """``{t : a2 t^2 + a1 t + a0 >= 0}`` as two closed intervals ``[l1, h1], [l2, h2]`` (empty: l > h)."""
    inf = np.inf
    n = len(a2)
    l1, h1 = np.full(n, inf), np.full(n, -inf)
    l2, h2 = np.full(n, inf), np.full(n, -inf)
    disc = a1 * a1 - 4.0 * a2 * a0
    sq = np.sqrt(np.maximum(disc, 0.0))
    qq = -0.5 * (a1 + np.where(a1 >= 0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        ra = np.where(a2 != 0, qq / np.where(a2 != 0, a2, 1.0), np.nan)
        rb = np.where(qq != 0, a0 / np.where(qq != 0, qq, 1.0), np.nan)
    rlo = np.fmin(ra, rb)
    rhi = np.fmax(ra, rb)
    rlo = np.where(np.isnan(rlo), rhi, rlo)
    rhi = np.where(np.isnan(rhi), rlo, rhi)
    pos = a2 > 0
    neg = a2 < 0
    lin = a2 == 0
    # a2 > 0: everywhere when the discriminant is not positive, else outside the roots
    allp = pos & (disc <= 0)
    l1[allp], h1[allp] = -inf, inf
    two = pos & (disc > 0)
    l1[two], h1[two] = -inf, rlo[two]
    l2[two], h2[two] = rhi[two], inf
    # a2 < 0: between the roots
    btw = neg & (disc >= 0)
    l1[btw], h1[btw] = rlo[btw], rhi[btw]
    # linear
    up = lin & (a1 > 0)
    dn = lin & (a1 < 0)
    cst = lin & (a1 == 0) & (a0 >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -a0 / np.where(a1 != 0, a1, 1.0)
    l1[up], h1[up] = root[up], inf
    l1[dn], h1[dn] = -inf, root[dn]
    l1[cst], h1[cst] = -inf, inf
    return l1, h1, l2, h2


def candidate_stretches(p0: Sequence[float], u: Sequence[float], t_lo: float, t_hi: float, refl: Reflectors,
                        rule: LidarRule, heading: int | None = None,
                        idx: Any = None) -> Stretches:
    """Rules 1-3 (and 2 when ``heading`` is +1 or -1: the lidar faces ``heading * u``) along the
    line ``P0 + t u``, ``t`` in ``[t_lo, t_hi]``, in closed form. ``idx`` restricts the reflectors.

    >>> r = Reflectors.cylinders([[5.0, 0.5]])
    >>> s = candidate_stretches((0, 0), (1, 0), -10, 30, r, LidarRule(max_range=4.0))
    >>> [(round(a, 4), round(b, 4)) for a, b in s.of(0)]
    [(1.0314, 5.0), (5.0, 8.9686)]
    """
    jj = np.arange(len(refl)) if idx is None else np.asarray(idx, dtype=np.int64).reshape(-1)
    xy = refl.xy[jj]
    tj, hj = _frame(p0, u, xy)
    half = refl.half[jj]
    kind = refl.kind[jj]
    cyl = kind == CYLINDER
    dmax = np.minimum(rule.max_range, rule.max_full_hit(refl.size[jj]))
    dmin = np.where(cyl, np.maximum(rule.min_range, half), rule.min_range)
    h2 = hj * hj
    ok = h2 <= dmax * dmax
    out_o = np.sqrt(np.maximum(dmax * dmax - h2, 0.0))
    out_i = np.sqrt(np.maximum(dmin * dmin - h2, 0.0))
    # pieces: (piece row, lo, hi); two per reflector (before and after its foot point)
    rows = np.concatenate([np.arange(len(jj)), np.arange(len(jj))])
    lo = np.concatenate([tj - out_o, tj + out_i])
    hi = np.concatenate([tj - out_i, tj + out_o])
    keep = np.concatenate([ok, ok])
    # a touching inner circle leaves one point between the pieces: harmless
    lo = np.maximum(lo, t_lo)
    hi = np.minimum(hi, t_hi)
    if heading in (1, -1) and not rule.full_circle:
        half_fov = rule.fov / 2.0
        ah = np.abs(np.concatenate([hj, hj]))
        tt = np.concatenate([tj, tj])
        if half_fov <= 0:
            keep &= False
        else:
            cot = math.cos(half_fov) / math.sin(half_fov) if half_fov < math.pi else -np.inf
            with np.errstate(invalid="ignore"):
                reach = np.where(ah > 0, ah * cot, 0.0)
            if heading == 1:
                hi = np.minimum(hi, tt - reach)
            else:
                lo = np.maximum(lo, tt + reach)
    fl = np.flatnonzero(~cyl)
    if len(fl):
        # a flat reflector: incidence within max_incidence (a cone from Q: one interval on the
        # line) and full hit width * n.(L - Q) >= res * d^2 (a quadratic: one interval)
        f = refl.facing[jj[fl]]
        ux, uy = float(u[0]), float(u[1])
        nt = np.cos(f) * ux + np.sin(f) * uy
        nh = np.sin(f) * ux - np.cos(f) * uy  # the normal's lateral component (left +)
        # g(t) = n.(L - Q) = nt (t - tj) - nh hj
        g1, g0 = nt, -nt * tj[fl] - nh * hj[fl]
        # d^2 = t^2 - 2 tj t + tj^2 + hj^2
        e1, e0 = -2.0 * tj[fl], tj[fl] ** 2 + hj[fl] ** 2
        cm = np.cos(np.minimum(refl.max_incidence[jj[fl]], math.pi / 2))
        # incidence: g >= 0 and g^2 - cm^2 d^2 >= 0
        a2 = g1 * g1 - cm * cm
        a1 = 2 * g1 * g0 - cm * cm * e1
        a0 = g0 * g0 - cm * cm * e0
        l1, h1, l2, h2_ = _quad_ge0(a2, a1, a0)
        gl, gh = _half_line_ge0(g1, g0)
        # full hit: res d^2 - w g <= 0  <=>  -res d^2 + w g >= 0
        w = refl.size[jj[fl]]
        b2 = np.full(len(fl), -rule.resolution)
        b1 = -rule.resolution * e1 + w * g1
        b0 = -rule.resolution * e0 + w * g0
        m1, n1, m2, n2 = _quad_ge0(b2, b1, b0)
        # the incidence set is convex (a cone cut by a line): the hull of its pieces within g >= 0
        ia = np.fmin(np.where(np.maximum(l1, gl) <= np.minimum(h1, gh), np.maximum(l1, gl), np.inf),
                     np.where(np.maximum(l2, gl) <= np.minimum(h2_, gh), np.maximum(l2, gl), np.inf))
        ib = np.fmax(np.where(np.maximum(l1, gl) <= np.minimum(h1, gh), np.minimum(h1, gh), -np.inf),
                     np.where(np.maximum(l2, gl) <= np.minimum(h2_, gh), np.minimum(h2_, gh), -np.inf))
        fa = np.fmin(m1, m2)  # b2 < 0: a single interval [m1, n1]
        fb = np.fmax(np.where(n1 >= m1, n1, -np.inf), np.where(n2 >= m2, n2, -np.inf))
        ca = np.maximum(ia, fa)
        cb = np.minimum(ib, fb)
        for side in (0, len(jj)):
            r = fl + side
            lo[r] = np.maximum(lo[r], ca)
            hi[r] = np.minimum(hi[r], cb)
    keep &= hi > lo
    return Stretches.make(jj[rows[keep]], lo[keep], hi[keep])


def _half_line_ge0(a1: F, a0: F) -> tuple[F, F]:
    """``{t : a1 t + a0 >= 0}`` as ``[lo, hi]`` (empty: lo > hi)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -a0 / np.where(a1 != 0, a1, 1.0)
    lo = np.where(a1 > 0, root, -np.inf)
    hi = np.where(a1 < 0, root, np.inf)
    none = (a1 == 0) & (a0 < 0)
    lo = np.where(none, np.inf, lo)
    hi = np.where(none, -np.inf, hi)
    return lo, hi


def _sort_by_key(key: NDArray[np.int64], pos: F) -> NDArray[np.int64]:
    """Order by (key, pos): one float key when it keeps positions apart to a nanometre (faster
    than a two-key lexsort), else the lexsort."""
    if not len(pos):
        return np.zeros(0, dtype=np.int64)
    lo = float(pos.min())
    width = 2.0 ** math.ceil(math.log2(max(float(pos.max()) - lo, 1e-9) + 1.0))
    k_lo, k_hi = int(key.min()), int(key.max())
    if (k_hi - k_lo + 1) * width * 2.3e-16 > 1e-9:
        return np.lexsort((pos, key))
    return np.argsort((key - k_lo) * width + (pos - lo), kind="stable")


def subtract_stretches(a: Stretches, b: Stretches) -> Stretches:
    """``a`` minus the union of ``b``, per reflector (one sweep over all reflectors at once)."""
    if not len(a) or not len(b):
        return a
    na, nb = len(a), len(b)
    key = np.concatenate([a.refl, a.refl, b.refl, b.refl])
    pos = np.concatenate([a.t0, a.t1, b.t0, b.t1])
    d_a = np.concatenate([np.ones(na, np.int64), -np.ones(na, np.int64), np.zeros(2 * nb, np.int64)])
    d_b = np.concatenate([np.zeros(2 * na, np.int64), np.ones(nb, np.int64), -np.ones(nb, np.int64)])
    order = _sort_by_key(key, pos)
    key, pos, d_a, d_b = key[order], pos[order], d_a[order], d_b[order]
    base = np.cumsum(d_a)
    cut = np.cumsum(d_b)
    k = np.flatnonzero((key[:-1] == key[1:]) & (base[:-1] > 0) & (cut[:-1] == 0) & (pos[1:] > pos[:-1]))
    vk, va, vb = key[k], pos[k], pos[k + 1]
    if len(k) > 1:
        join = np.concatenate([[False], (vk[1:] == vk[:-1]) & (va[1:] <= vb[:-1])])
        start = np.flatnonzero(~join)
        vb = np.maximum.reduceat(vb, start)
        va, vk = va[start], vk[start]
    return Stretches(vk, va, vb)


# --- rule 5 along a line


def _rho(refl: Reflectors, idx: NDArray[np.int64], rule: LidarRule, reach: float) -> F:
    """How far from the triangle (piece, Q_j) a reflector can be and still hide ``j``.

    At a hiding position the angle between ``v_k`` and ``v_j`` is at most
    ``A = alpha_j + alpha_k + phi``; with ``asin(x) <= pi x / 2`` and ``d_k <= d_j`` that puts
    ``Q_k`` within ``d_k sin(A) <= pi/2 (s_j + s_max) + beam_width + divergence d_k`` of the
    segment ``L Q_j``. ``A >= pi/2`` needs ``d_k`` below ``2 s`` or ``4 beam_width``.
    """
    s_max = float(refl.half.max()) if len(refl) else 0.0
    rho = (math.pi / 2) * (refl.half[idx] + s_max) + 4.0 * rule.beam_width + rule.divergence * reach
    rho = np.maximum(rho, 2.0 * s_max)
    if rule.divergence > 0.25:
        rho = np.maximum(rho, reach + s_max)
    return rho + 1e-6


def hidden_pieces(p0: Sequence[float], u: Sequence[float], refl: Reflectors, rule: LidarRule, pieces: Stretches,
                  *, hiders: Any = None, bucket: float = 0.5) -> Stretches:
    """Rule 5 along the line ``P0 + t u``: where a nearer reflector hides ``j`` within its pieces.

    ``pieces`` are candidate stretches of the targets (rules 1-4 already applied); the answer
    holds closed hidden intervals keyed by reflector (subtract them with
    :func:`subtract_stretches`). ``hiders`` restricts the reflectors that may stand in the way
    (default all).
    """
    pid, lo, hi = _hidden_raw(p0, u, refl, rule, pieces, hiders, bucket)
    return Stretches.make(pieces.refl[pid], lo, hi)


def _hidden_raw(p0: Sequence[float], u: Sequence[float], refl: Reflectors, rule: LidarRule, pieces: Stretches,
                hiders: Any = None, bucket: float = 0.5) -> tuple[NDArray[np.int64], F, F]:
    """Hidden intervals ``(piece index, lo, hi)`` of :func:`hidden_pieces`, unsorted."""
    none = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
    if not len(pieces) or len(refl) < 2:
        return none
    pid, kk, tj, hj, tk, hk = _hider_pairs(p0, u, refl, rule, pieces, hiders, bucket)
    if not len(pid):
        return none
    j = pieces.refl[pid]
    a, b = pieces.t0[pid], pieces.t1[pid]
    fast = (refl.kind[j] == CYLINDER) & (refl.kind[kk] == CYLINDER)
    if rule.has_footprint:
        fast[:] = False
    out_p, out_lo, out_hi = [], [], []
    fi = np.flatnonzero(fast)
    if len(fi):
        rj, rk = refl.half[j[fi]], refl.half[kk[fi]]
        # the line passes near a reflector: the spans' two branches of q >= 0 may meet there
        near = (np.abs(hk[fi]) <= 2.0 * rk) | (np.abs(hj[fi]) <= 2.0 * rj)
        for sel, fn in ((~near, _hidden_closed), (near, _hidden_closed_near)):
            g = fi[sel]
            if len(g):
                p, lo, hi = fn(tj[g], hj[g], refl.half[j[g]], tk[g], hk[g], refl.half[kk[g]], a[g], b[g])
                out_p.append(g[p])
                out_lo.append(lo)
                out_hi.append(hi)
    si = np.flatnonzero(~fast)
    if len(si):
        p, lo, hi = _hidden_numeric(p0, u, refl, rule, j[si], kk[si], tj[si], hj[si], tk[si], hk[si], a[si], b[si])
        out_p.append(si[p])
        out_lo.append(lo)
        out_hi.append(hi)
    if not out_p:
        return none
    p = np.concatenate(out_p)
    return pid[p], np.concatenate(out_lo), np.concatenate(out_hi)


def occlude(seg_a: F, seg_u: F, seg: NDArray[np.int64], refl_idx: NDArray[np.int64], t0: F, t1: F,
            refl: Reflectors, rule: LidarRule) -> tuple[NDArray[np.int64], F, F]:
    """Rule 5 over many segments at once: pieces ``(seg, reflector, [t0, t1])`` minus where a
    nearer reflector hides them. Returns the visible parts as ``(piece index, t0, t1)``, sorted
    by piece then ``t0`` (a piece may split into several parts, or vanish).
    """
    n = len(seg)
    if not n:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    bounds = np.searchsorted(seg, np.arange(int(seg.max()) + 2)) if np.all(np.diff(seg) >= 0) else None
    if bounds is None:
        raise ValueError("pieces must be sorted by segment")
    op, o0, o1 = [], [], []
    for s in np.unique(seg).tolist():
        k0, k1 = int(bounds[s]), int(bounds[s + 1])
        pcs = Stretches(refl_idx[k0:k1], t0[k0:k1], t1[k0:k1])
        p, lo, hi = _hidden_raw(seg_a[s], seg_u[s], refl, rule, pcs)
        # per segment: small keys, so the subtraction sorts on one float key
        vis = subtract_stretches(Stretches(np.arange(k1 - k0, dtype=np.int64), pcs.t0, pcs.t1), Stretches(p, lo, hi))
        op.append(vis.refl + k0)
        o0.append(vis.t0)
        o1.append(vis.t1)
    return np.concatenate(op), np.concatenate(o0), np.concatenate(o1)


def _hider_pairs(p0: Sequence[float], u: Sequence[float], refl: Reflectors, rule: LidarRule, pieces: Stretches,
                 hiders: Any, bucket: float) -> tuple[NDArray[np.int64], NDArray[np.int64], F, F, F, F]:
    """(piece, k) pairs with ``k`` in the box around the triangle (piece, Q_j) grown by ``rho``,
    and both in the line's frame (``t_j, h_j, t_k, h_k``).

    Hiders are bucketed by lateral offset (``bucket`` metres) and sorted by ``t`` within a
    bucket, so each (piece, bucket) row is one ``searchsorted`` on a combined key.
    """
    j = pieces.refl
    tj, hj = _frame(p0, u, refl.xy[j])
    dj_max = np.maximum(np.hypot(pieces.t0 - tj, hj), np.hypot(pieces.t1 - tj, hj))
    reach = float(dj_max.max())
    rho = _rho(refl, j, rule, reach)
    box_t0 = np.minimum(pieces.t0, tj) - rho
    box_t1 = np.maximum(pieces.t1, tj) + rho
    box_h0 = np.minimum(0.0, hj) - rho
    box_h1 = np.maximum(0.0, hj) + rho
    hk_all = np.arange(len(refl)) if hiders is None else np.asarray(hiders, dtype=np.int64).reshape(-1)
    # a cheap map-frame box first (the frame's box turned back is inside it)
    p0a, ua = np.asarray(p0, dtype=float), np.asarray(u, dtype=float)
    corners = np.array([[box_t0.min(), box_h0.min()], [box_t0.min(), box_h1.max()],
                        [box_t1.max(), box_h0.min()], [box_t1.max(), box_h1.max()]])
    cm = p0a + corners[:, :1] * ua + corners[:, 1:] * np.array([-ua[1], ua[0]])
    qx, qy = refl.xy[hk_all, 0], refl.xy[hk_all, 1]
    pre = (qx >= cm[:, 0].min()) & (qx <= cm[:, 0].max()) & (qy >= cm[:, 1].min()) & (qy <= cm[:, 1].max())
    hk_all = hk_all[pre]
    tk, hk = _frame(p0, u, refl.xy[hk_all])
    inb = ((tk >= box_t0.min()) & (tk <= box_t1.max()) & (hk >= box_h0.min()) & (hk <= box_h1.max()))
    hk_all, tk, hk = hk_all[inb], tk[inb], hk[inb]
    if not len(hk_all):
        e = np.zeros(0)
        return np.zeros(0, np.int64), np.zeros(0, np.int64), e, e, e, e
    # wide, flat triangles (a reflector beside the road) in lateral bands of ``bucket`` metres;
    # tall, narrow ones (seen up a cross aisle) in bands four times as tall (fewer rows per piece)
    wide = (box_t1 - box_t0) > 4.0 * (box_h1 - box_h0)
    pid_l, pos_l = [], []
    for sel, g in ((wide, float(bucket)), (~wide, 4.0 * float(bucket))):
        rows = np.flatnonzero(sel)
        if len(rows):
            pp, ps = _band_query(rows, g, tk, hk, tj, hj, rho, pieces.t0, pieces.t1, box_h0, box_h1)
            pid_l.append(pp)
            pos_l.append(ps)
    pid = np.concatenate(pid_l)
    pos = np.concatenate(pos_l)
    k_s, h_s, t_s = hk_all, hk, tk
    kk = k_s[pos]
    hh = h_s[pos]
    tt = t_s[pos]
    sel = (kk != j[pid]) & (hh >= box_h0[pid]) & (hh <= box_h1[pid])
    pid, kk, hh, tt = pid[sel], kk[sel], hh[sel], tt[sel]
    # Q_k must come within rho of the line L(t) Q_j for some t in the piece: |cross| <= rho d_j.
    # cross is linear in t and rho d_j convex, so on either side of the root of cross the
    # excess |cross| - rho d_j is concave and an end point of the piece decides
    tjp, hjp = tj[pid], hj[pid]
    a, b = pieces.t0[pid], pieces.t1[pid]
    c_a = (tjp - a) * hh - hjp * (tt - a)
    c_b = (tjp - b) * hh - hjp * (tt - b)
    rp = rho[pid]
    near_line = ((c_a * c_b <= 0) | (np.abs(c_a) <= rp * np.hypot(tjp - a, hjp))
                 | (np.abs(c_b) <= rp * np.hypot(tjp - b, hjp)))
    # and be nearer somewhere: d_k^2 - d_j^2 is linear in t, so again an end decides
    n_a = (tt - a) ** 2 + hh * hh - (tjp - a) ** 2 - hjp * hjp
    n_b = (tt - b) ** 2 + hh * hh - (tjp - b) ** 2 - hjp * hjp
    nearer = np.minimum(n_a, n_b) <= NEARER_TOL
    sel = near_line & nearer
    return pid[sel], kk[sel], tjp[sel], hjp[sel], tt[sel], hh[sel]


def _band_query(rows: NDArray[np.int64], g: float, tk: F, hk: F, tj: F, hj: F, rho: F, t0: F, t1: F, box_h0: F,
                box_h1: F) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(piece, hider position) pairs: hiders in band ``floor(h / g)``, sorted by ``t`` within a
    band, each (piece, band) row one ``searchsorted`` on a combined key; the t-range of a row
    is the grown triangle's within that band."""
    band = np.zeros(len(hk), dtype=np.int64) if math.isinf(g) else np.floor(hk / g).astype(np.int64)
    tmin = float(tk.min())
    span = float(tk.max()) - tmin + 2.0
    hb0, hb1 = int(band.min()), int(band.max())
    key = (band - hb0) * span + (tk - tmin)
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    if math.isinf(g):
        b_lo = np.zeros(len(rows), dtype=np.int64)
        b_hi = b_lo
    else:
        b_lo = np.maximum(np.floor(box_h0[rows] / g).astype(np.int64), hb0)
        b_hi = np.minimum(np.floor(box_h1[rows] / g).astype(np.int64), hb1)
    nb = np.maximum(b_hi - b_lo + 1, 0)
    row_p = np.repeat(rows, nb)
    row_b = np.repeat(b_lo, nb) + (np.arange(len(row_p)) - np.repeat(np.cumsum(nb) - nb, nb))
    base = (row_b - hb0) * span
    # the cross-section of the triangle at lateral offset y is [t0 + l (tj - t0), t1 + l (tj - t1)],
    # l = y / hj; over the band grown by rho, and then grown by rho along t
    hjr, tjr, rr = hj[row_p], tj[row_p], rho[row_p]
    if math.isinf(g):
        y_lo, y_hi = np.minimum(0.0, hjr), np.maximum(0.0, hjr)
    else:
        y_lo = np.maximum(row_b * g - rr, np.minimum(0.0, hjr))
        y_hi = np.minimum((row_b + 1) * g + rr, np.maximum(0.0, hjr))
    safe = np.abs(hjr) > 1e-9
    hs = np.where(safe, hjr, 1.0)
    l_lo = np.where(safe, np.clip(y_lo / hs, 0.0, 1.0), 0.0)
    l_hi = np.where(safe, np.clip(y_hi / hs, 0.0, 1.0), 1.0)
    a_r, b_r = t0[row_p], t1[row_p]
    l_min, l_max = np.minimum(l_lo, l_hi), np.maximum(l_lo, l_hi)
    left = np.minimum(a_r + l_min * (tjr - a_r), a_r + l_max * (tjr - a_r)) - rr
    right = np.maximum(b_r + l_min * (tjr - b_r), b_r + l_max * (tjr - b_r)) + rr
    lo_t = np.clip(left - tmin, -1.0, span - 1.0)
    hi_t = np.clip(right - tmin, -1.0, span - 1.0)
    # conservative by a micrometre: the float key is exact to far better than that
    s0 = np.searchsorted(key_s, base + lo_t - 1e-6, "left")
    s1 = np.searchsorted(key_s, base + hi_t + 1e-6, "right")
    cnt = np.maximum(s1 - s0, 0)
    pid = np.repeat(row_p, cnt)
    pos = np.repeat(s0, cnt) + (np.arange(len(pid)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    return pid, order[pos]


def _hidden_closed(tj: F, hj: F, rj: F, tk: F, hk: F, rk: F, a: F,
                   b: F) -> tuple[NDArray[np.int64], F, F]:
    """Two cylinders, no footprint: where ``k`` hides ``j`` on ``[a, b]``, in closed form.

    In the frame of ``j``'s foot point (``tau = t - t_j``; small numbers, accurate roots) the
    hidden set is ``{q >= 0} & {X >= 0} & {nearer}``, plus where the lidar is inside ``k``, with
    ``X = v_j.v_k + r_j r_k`` and ``q = |r_k v_j + r_j v_k|^2 - (v_j x v_k)^2``. ``q >= 0`` alone
    also holds where the spans are nearly opposite (``|dtheta| >= pi - |alpha_j - alpha_k|``);
    that branch is separated from the true one by ``q < 0`` while both half-widths stay below
    30 degrees (the line keeps two radii clear of both centres; otherwise
    :func:`_hidden_closed_near`), so one ``X`` test per piece of ``{q >= 0}`` tells them apart.
    """
    t = tk - tj
    aa, bb = a - tj, b - tj
    # nearer: d_k^2 - d_j^2 - tol = -2 t tau + (t^2 + hk^2 - hj^2 - tol) <= 0, within [a, b]
    c_n = t * t + hk * hk - hj * hj - NEARER_TOL
    with np.errstate(divide="ignore", invalid="ignore"):
        root_n = c_n / (2.0 * t)
    lo_c = np.where(t > 0, np.maximum(aa, root_n), aa)
    hi_c = np.where(t < 0, np.minimum(bb, root_n), bb)
    never = (t == 0) & (c_n > 0)
    live = np.flatnonzero((hi_c > lo_c) & ~never)
    t, hj_, hk_, rj_, rk_, lo_c, hi_c = t[live], hj[live], hk[live], rj[live], rk[live], lo_c[live], hi_c[live]
    rr = rj_ + rk_
    r2 = rr * rr
    e = rk_ * hj_ + rj_ * hk_
    c1 = hj_ - hk_
    c0 = -hj_ * t
    # q = r2 (tau - w)^2 + e^2 - (c0 + c1 tau)^2 with w = rj t / rr
    a2 = r2 - c1 * c1
    a1 = -2.0 * rj_ * rr * t - 2.0 * c0 * c1
    a0 = rj_ * rj_ * t * t + e * e - c0 * c0
    disc = a1 * a1 - 4.0 * a2 * a0
    sq = np.sqrt(np.maximum(disc, 0.0))
    qq = -0.5 * (a1 + np.copysign(sq, a1))
    with np.errstate(divide="ignore", invalid="ignore"):
        ra = qq / a2
        rb = a0 / qq
    r_lo = np.fmin(ra, rb)
    r_hi = np.fmax(ra, rb)
    inf = np.inf
    pos = a2 > 0
    real = disc > 0
    # {q >= 0} as [l1, h1] u [l2, h2]: a2 > 0: outside the roots (everywhere without real
    # roots); a2 < 0: between them; a2 == 0 (rare): a half-line
    l1 = np.where(pos, -inf, np.where(real, r_lo, inf))
    h1 = np.where(pos, np.where(real, r_lo, inf), np.where(real, r_hi, -inf))
    l2 = np.where(pos & real, r_hi, inf)
    h2 = np.where(pos & real, inf, -inf)
    flat = a2 == 0
    if flat.any():
        f = np.flatnonzero(flat)
        hl, hh = _half_line_ge0(a1[f], a0[f])
        l1[f], h1[f], l2[f], h2[f] = hl, hh, inf, -inf
    ps, los, his = [], [], []
    for lq, hq in ((l1, h1), (l2, h2)):
        lo = np.maximum(lq, lo_c)
        hi = np.minimum(hq, hi_c)
        ok = np.flatnonzero(hi > lo)
        m = 0.5 * (lo[ok] + hi[ok])
        x = m * (m - t[ok]) + hj_[ok] * hk_[ok] + rj_[ok] * rk_[ok]
        ok = ok[x >= 0]
        ps.append(live[ok])
        los.append(lo[ok])
        his.append(hi[ok])
    p = np.concatenate(ps)
    return p, np.concatenate(los) + tj[p], np.concatenate(his) + tj[p]


def _hidden_closed_near(tj: F, hj: F, rj: F, tk: F, hk: F, rk: F, a: F,
                        b: F) -> tuple[NDArray[np.int64], F, F]:
    """:func:`_hidden_closed` where the line passes within two radii of a reflector: ``X >= 0``
    solved as its own quadratic (no one-point test), the stretch inside ``k`` added."""
    t = tk - tj
    aa, bb = a - tj, b - tj
    nl, nh = _half_line_ge0(2.0 * t, -(t * t + hk * hk - hj * hj - NEARER_TOL))
    one = np.ones(len(t))
    x1l, x1h, x2l, x2h = _quad_ge0(one, -t, hj * hk + rj * rk)
    rr = rj + rk
    w = rj * t / rr
    e = rk * hj + rj * hk
    c1 = hj - hk
    c0 = -hj * t
    q1l, q1h, q2l, q2h = _quad_ge0(rr * rr - c1 * c1, -2.0 * rr * rr * w - 2.0 * c0 * c1,
                                   rr * rr * w * w + e * e - c0 * c0)
    lo_c = np.maximum(nl, aa)
    hi_c = np.minimum(nh, bb)
    # outside both discs only (inside k is added below; pieces of j keep clear of j)
    s_k = np.sqrt(np.maximum(rk * rk - hk * hk, 0.0))
    ins = np.abs(hk) < rk
    ps, los, his = [], [], []
    idx = np.arange(len(t))
    for ql, qh in ((q1l, q1h), (q2l, q2h)):
        for xl, xh in ((x1l, x1h), (x2l, x2h)):
            lo = np.maximum(np.maximum(ql, xl), lo_c)
            hi = np.minimum(np.minimum(qh, xh), hi_c)
            # cut out the stretch inside k, where the formula does not hold
            for l2, h2 in ((lo, np.where(ins, np.minimum(hi, t - s_k), hi)),
                           (np.where(ins, np.maximum(lo, t + s_k), np.inf), np.where(ins, hi, -np.inf))):
                ok = h2 > l2
                ps.append(idx[ok])
                los.append(l2[ok])
                his.append(h2[ok])
    if ins.any():
        lo = np.maximum(t - s_k, lo_c)
        hi = np.minimum(t + s_k, hi_c)
        ok = ins & (hi > lo)
        ps.append(idx[ok])
        los.append(lo[ok])
        his.append(hi[ok])
    p = np.concatenate(ps)
    return p, np.concatenate(los) + tj[p], np.concatenate(his) + tj[p]


def _hidden_state(p0: Sequence[float], u: Sequence[float], refl: Reflectors, rule: LidarRule, j: NDArray[np.int64],
                  k: NDArray[np.int64], t: F) -> NDArray[np.bool_]:
    """Whether ``k`` hides ``j`` from ``L(t)`` (elementwise), with the point rule's arithmetic."""
    lx = float(p0[0]) + t * float(u[0])
    ly = float(p0[1]) + t * float(u[1])
    mj, hwj, dj, _ = angular_spans(lx, ly, refl.xy[j, 0], refl.xy[j, 1], refl.kind[j], refl.half[j], refl.facing[j])
    mk, hwk, dk, _ = angular_spans(lx, ly, refl.xy[k, 0], refl.xy[k, 1], refl.kind[k], refl.half[k], refl.facing[k])
    phi = rule.footprint_angle(dj) if rule.has_footprint else 0.0
    gap = np.abs(_wrap(mj - mk)) - hwj - hwk
    return np.asarray((gap <= phi) & (dk * dk <= dj * dj + NEARER_TOL), dtype=bool)


#: sample fractions of each piece between critical points: refined towards both ends
_FRACS = np.unique(np.concatenate([[0.0, 1.0], 0.5 ** np.arange(1, 9), 1.0 - 0.5 ** np.arange(1, 9),
                                   np.linspace(0, 1, 9)]))


def _hidden_numeric(p0: Sequence[float], u: Sequence[float], refl: Reflectors, rule: LidarRule, j: NDArray[np.int64],
                    k: NDArray[np.int64], tj: F, hj: F, tk: F, hk: F, a: F,
                    b: F) -> tuple[NDArray[np.int64], F, F]:
    """The general case (a footprint, a flat reflector): critical points, a refined grid, bisection."""
    n = len(j)
    crit = [a, b, tj, tk]
    with np.errstate(divide="ignore", invalid="ignore"):
        # where L, Q_j, Q_k are collinear; where the nearer one changes
        crit.append(np.where(hj != hk, (tj * hk - hj * tk) / np.where(hj != hk, hk - hj, 1.0), a))
        crit.append(np.where(tk != tj, (tk * tk + hk * hk - tj * tj - hj * hj) / np.where(tk != tj, 2 * (tk - tj), 1.0), a))
    # footprint-free roots of the two-disc condition with the half sizes (hints, exact for poles)
    rj, rk = refl.half[j], refl.half[k]
    t = tk - tj
    rr = rj + rk
    w = rj * t / rr
    e = rk * hj + rj * hk
    c1 = hj - hk
    c0 = -hj * t
    for r in _quad_roots(rr * rr - c1 * c1, -2.0 * rr * rr * w - 2.0 * c0 * c1, rr * rr * w * w + e * e - c0 * c0):
        crit.append(r + tj)
    for r in _quad_roots(np.ones(n), -t, hj * hk + rj * rk):
        crit.append(r + tj)
    # collinear end points of flat reflectors
    ends_j = _ends(p0, u, refl, j)
    ends_k = _ends(p0, u, refl, k)
    for ej in ends_j:
        for ek in ends_k:
            (t1, h1), (t2, h2) = ej, ek
            with np.errstate(divide="ignore", invalid="ignore"):
                crit.append(np.where(h1 != h2, (t1 * h2 - h1 * t2) / np.where(h1 != h2, h2 - h1, 1.0), a))
    c = np.stack(crit, axis=1)
    c = np.where(np.isfinite(c), c, a[:, None])
    c = np.clip(c, a[:, None], b[:, None])
    c.sort(axis=1)
    # samples: every sub-piece [c_i, c_i+1] at _FRACS
    lo_c, hi_c = c[:, :-1], c[:, 1:]
    smp = lo_c[..., None] + (hi_c - lo_c)[..., None] * _FRACS[None, None, :]
    smp = smp.reshape(n, -1)
    m = smp.shape[1]
    rows = np.repeat(np.arange(n), m)
    state = _hidden_state(p0, u, refl, rule, j[rows], k[rows], smp.reshape(-1)).reshape(n, m)
    if not state.any():
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    # refine every change of state between neighbouring samples
    ch_r, ch_c = np.nonzero(state[:, 1:] != state[:, :-1])
    x0 = smp[ch_r, ch_c].copy()
    x1 = smp[ch_r, ch_c + 1].copy()
    s0 = state[ch_r, ch_c]
    width = float((x1 - x0).max()) if len(x0) else 0.0
    iters = max(1, int(math.ceil(math.log2(max(width, T_TOL) / T_TOL))))
    for _ in range(iters):
        if not len(x0):
            break
        xm = 0.5 * (x0 + x1)
        sm = _hidden_state(p0, u, refl, rule, j[ch_r], k[ch_r], xm)
        same = sm == s0
        x0 = np.where(same, xm, x0)
        x1 = np.where(same, x1, xm)
    edge = 0.5 * (x0 + x1)
    # runs of hidden samples -> intervals: a run starts at a (hidden first sample) or at an edge
    ps, los, his = [], [], []
    starts_r = [np.flatnonzero(state[:, 0])]
    start_pos = [a[starts_r[0]]]
    rise = ~s0  # a change from visible to hidden
    fall = s0
    start_rows = np.concatenate([starts_r[0], ch_r[rise]])
    start_at = np.concatenate([start_pos[0], edge[rise]])
    start_col = np.concatenate([np.zeros(len(starts_r[0]), np.int64), ch_c[rise] + 1])
    end_rows = np.concatenate([ch_r[fall], np.flatnonzero(state[:, -1])])
    end_at = np.concatenate([edge[fall], b[np.flatnonzero(state[:, -1])]])
    end_col = np.concatenate([ch_c[fall], np.full(int(state[:, -1].sum()), m - 1, np.int64)])
    so = np.lexsort((start_col, start_rows))
    eo = np.lexsort((end_col, end_rows))
    ps.append(start_rows[so])
    los.append(start_at[so])
    his.append(end_at[eo])
    return np.concatenate(ps), np.concatenate(los), np.concatenate(his)


def _quad_roots(a2: F, a1: F, a0: F) -> tuple[F, F]:
    """Real roots of ``a2 t^2 + a1 t + a0`` (NaN where there are none)."""
    disc = a1 * a1 - 4.0 * a2 * a0
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    qq = -0.5 * (a1 + np.where(a1 >= 0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        return qq / a2, a0 / qq


def _ends(p0: Sequence[float], u: Sequence[float], refl: Reflectors,
          idx: NDArray[np.int64]) -> list[tuple[F, F]]:
    """End points of flat reflectors in the line's frame (cylinders: their centre, twice)."""
    q = refl.xy[idx]
    f = refl.facing[idx]
    s = np.where(refl.kind[idx] == FLAT, refl.half[idx], 0.0)
    tx, ty = -np.sin(f) * s, np.cos(f) * s
    out = []
    for sg in (1.0, -1.0):
        e = np.stack([q[:, 0] + sg * tx, q[:, 1] + sg * ty], axis=1)
        out.append(_frame(p0, u, e))
    return out


def visible_stretches(p0: Sequence[float], u: Sequence[float], length: float, refl: Reflectors, rule: LidarRule, *,
                      heading: int | None = None, shadows: Stretches | None = None, obstacles: Sequence[Any] = (),
                      idx: Any = None) -> Stretches:
    """Where each reflector is visible from the lidar at ``P0 + t u``, ``t`` in ``[0, length]``.

    ``heading`` (+1 / -1: the lidar faces ``+u`` / ``-u``; ``None``: ignore the field of view).
    Line of sight: ``shadows`` (open blocked intervals per reflector) or ``obstacles`` (shapely
    polygons, through :func:`sight_shadows`). ``idx`` restricts the targets (all reflectors
    still hide). Returns sorted, disjoint stretches per reflector.

    >>> poles = Reflectors.cylinders([[x, 0.5] for x in range(0, 30)])
    >>> s = visible_stretches((0, 0), (1, 0), 20.0, poles, LidarRule(), heading=1, idx=[20])
    >>> [(round(a, 3), round(b, 3)) for a, b in s.of(20)]
    [(13.27, 20.0)]
    """
    u = np.asarray(u, dtype=float)
    u = u / float(np.hypot(u[0], u[1]))
    cand = candidate_stretches(p0, u, 0.0, float(length), refl, rule, heading, idx)
    if shadows is None and len(obstacles):
        shadows = sight_shadows(p0, u, refl, cand, obstacles)
    if shadows is not None and len(shadows):
        cand = subtract_stretches(cand, shadows)
    hid = hidden_pieces(p0, u, refl, rule, cand)
    return subtract_stretches(cand, hid)


def sight_shadows(p0: Sequence[float], u: Sequence[float], refl: Reflectors, pieces: Stretches,
                  obstacles: Sequence[Any]) -> Stretches:
    """Rule 4 along a line: open intervals where an obstacle crosses ``L(t) -> Q_j``, per piece.

    The obstacle shadows of :mod:`reflectorcli.geometry.sight` (convex parts, half-planes).
    """
    from reflectorcli.geometry.sight import convex_parts, shadow_on_line

    parts = convex_parts(list(obstacles))
    if not len(parts) or not len(pieces):
        return Stretches.empty()
    gidx, widx = parts.group_of()
    q = refl.xy[pieces.refl]
    p0a = np.asarray(p0, dtype=float)
    ua = np.asarray(u, dtype=float)
    la = p0a + pieces.t0[:, None] * ua
    lb = p0a + pieces.t1[:, None] * ua
    lo = np.minimum(np.minimum(la, lb), q)
    hi = np.maximum(np.maximum(la, lb), q)
    bb = parts.bbox
    hit = ((bb[None, :, 0] < hi[:, None, 0]) & (bb[None, :, 2] > lo[:, None, 0])
           & (bb[None, :, 1] < hi[:, None, 1]) & (bb[None, :, 3] > lo[:, None, 1]))
    pi, qi = np.nonzero(hit)
    out_r, out_lo, out_hi = [], [], []
    for g, (verts, _) in enumerate(parts.groups):
        sel = gidx[qi] == g
        if not sel.any():
            continue
        pp = pi[sel]
        s_lo, s_hi = shadow_on_line(q[pp], verts[widx[qi[sel]]], np.broadcast_to(p0a, (len(pp), 2)),
                                     np.broadcast_to(ua, (len(pp), 2)))
        s_lo = np.maximum(s_lo, pieces.t0[pp])
        s_hi = np.minimum(s_hi, pieces.t1[pp])
        ok = s_hi > s_lo
        out_r.append(pieces.refl[pp[ok]])
        out_lo.append(s_lo[ok])
        out_hi.append(s_hi[ok])
    if not out_r:
        return Stretches.empty()
    return Stretches.make(np.concatenate(out_r), np.concatenate(out_lo), np.concatenate(out_hi))


# ----------------------------------------------------------------------------- what a scan returns


@dataclass(frozen=True, eq=False)
class Echoes:
    """The returns of one scan (struct of arrays), in the lidar's frame of offsets.

    ``bearing`` is in the frame of the offsets given (add nothing: the caller rotates);
    ``source`` the reflector that dominates the return (the heaviest of a merge); ``clean``
    False for a biased return (a partly hidden reflector's visible part, or a merge).
    """

    range: F
    bearing: F
    source: NDArray[np.int64]
    clean: NDArray[np.bool_]
    merged: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.range)


def _largest_free(ov: NDArray[np.int64], pj: NDArray[np.int64], pk: NDArray[np.int64], rel: F, mid: F, hw: F,
                  lo: F, hi: F, vis_lo: F, vis_hi: F, alive: NDArray[np.bool_], resolution: float) -> None:
    """For every ``j`` of the overlapping pairs ``ov``: the largest part of its span outside the
    union of its nearer partners' spans (sorted cuts, a running maximum per ``j``); ``j`` goes
    dark when that part is narrower than one beam step."""
    j = pj[ov]
    c = mid[j] + rel[ov]  # k's centre unwrapped next to j's span
    cut_a = c - hw[pk[ov]]
    cut_b = c + hw[pk[ov]]
    # each cut alone leaves the larger of the pieces either side of it; more cuts only shrink
    # what is left, so a reflector that one cut leaves without a full beam is dark
    lo_j, hi_j = lo[j], hi[j]
    wa = np.minimum(cut_a, hi_j) - lo_j
    wb = hi_j - np.maximum(cut_b, lo_j)
    left = wa >= wb
    best = np.where(left, wa, wb)
    dark = best < resolution
    if dark.any():
        alive[j[dark]] = False
        gone = np.zeros(len(mid), dtype=bool)
        gone[j[dark]] = True
        keep = ~gone[j]
        if not keep.any():
            return
        j, cut_a, cut_b = j[keep], cut_a[keep], cut_b[keep]
        lo_j, hi_j, best, left = lo_j[keep], hi_j[keep], best[keep], left[keep]
    if len(j) == 1 or not np.any(np.bincount(j) > 1):
        # one cut per reflector (the usual case: its neighbour in a row)
        start = np.where(left, lo_j, np.maximum(cut_b, lo_j))
        vis_lo[j] = start
        vis_hi[j] = start + best
        return
    a_min = float(cut_a.min())
    width_a = float(cut_a.max()) - a_min + 1.0
    order = np.argsort(j * width_a + (cut_a - a_min), kind="stable")
    j, cut_a, cut_b = j[order], cut_a[order], cut_b[order]
    first = np.empty(len(j), dtype=bool)
    first[0] = True
    np.not_equal(j[1:], j[:-1], out=first[1:])
    start = np.flatnonzero(first)
    # running maximum of cut ends within each j (shifted per group so one accumulate serves all)
    grp = np.cumsum(first) - 1
    b_min = float(cut_b.min())
    shift = grp * (float(cut_b.max()) - b_min + 1.0)
    run = np.maximum.accumulate(cut_b - b_min + shift) - shift + b_min
    lo_j, hi_j = lo[j], hi[j]
    prev = np.empty(len(j))
    prev[0] = 0.0
    prev[1:] = run[:-1]
    free_a = np.where(first, lo_j, np.maximum(prev, lo_j))
    width = np.minimum(cut_a, hi_j) - free_a
    # the piece after the last cut of each j
    last = np.empty(len(start), dtype=np.int64)
    last[:-1] = start[1:] - 1
    last[-1] = len(j) - 1
    js = j[start]
    tail_a = np.maximum(run[last], lo[js])
    tail_w = hi[js] - tail_a
    best_in = np.maximum.reduceat(width, start)
    at = np.where(width >= best_in[grp], np.arange(len(j)), len(j))
    first_best = np.minimum.reduceat(at, start)
    use_tail = tail_w >= best_in
    best_w = np.where(use_tail, tail_w, best_in)
    best_a = np.where(use_tail, tail_a, free_a[np.minimum(first_best, len(j) - 1)])
    ok = best_w >= resolution
    alive[js[~ok]] = False
    keep = js[ok]
    vis_lo[keep] = best_a[ok]
    vis_hi[keep] = best_a[ok] + best_w[ok]


def scan_echoes(dx: F, dy: F, kind: NDArray[Any], half: F, facing: F, detectable: NDArray[np.bool_],
                rule: LidarRule) -> Echoes:
    """What a lidar at the origin returns from the reflectors at offsets ``(dx, dy)``.

    Every entry is a solid object in the scan plane; ``detectable`` marks the ones that pass
    rules 1-4 and can return light. Then, as real lidars do at the edges of rule 5:

    * a reflector whose span a nearer one overlaps returns the centre of its largest visible
      part, at its own range, when that part still holds a full beam (``>= resolution`` wide),
      else nothing (the range jump at the nearer one's edge keeps the two echoes apart);
    * reflectors whose spans do not overlap but lie within one beam footprint (``phi`` at the
      farther one's range) return one merged echo at their intensity-weighted centre
      (weights: the visible angular widths).

    The clean returns are exactly the reflectors the point rule calls visible, less the
    nearer partners of merges.

    A pole 2 m ahead covers part of one 4 m ahead: the farther returns its visible part's centre.

    >>> e = scan_echoes(np.array([2.0, 4.0]), np.array([0.0, 0.1]), np.zeros(2, np.int8), np.full(2, 0.04),
    ...                 np.zeros(2), np.ones(2, bool), LidarRule())
    >>> e.source.tolist(), e.clean.tolist(), [round(float(b), 4) for b in e.bearing]
    ([0, 1], [True, False], [0.0, 0.0275])
    """
    n = len(dx)
    mid, hw, d, _ = angular_spans(0.0, 0.0, dx, dy, kind, half, facing)
    lo, hi = mid - hw, mid + hw
    vis_lo = lo.copy()
    vis_hi = hi.copy()
    clean = detectable.copy()
    alive = detectable.copy()
    empty_i = np.zeros(0, np.int64)
    pj, pk, gap = empty_i, empty_i, np.zeros(0)
    if n >= 2:
        phi_all = rule.footprint_angle(d) if rule.has_footprint else np.zeros(n)
        order = np.argsort(mid, kind="stable")
        m = mid[order]
        ext = np.concatenate([m - _TWO_PI, m, m + _TWO_PI])
        ext_i = np.concatenate([order, order, order])
        w = hw + float(hw.max()) + phi_all + 1e-12
        s0 = np.searchsorted(ext, mid - w, "left")
        s1 = np.searchsorted(ext, mid + w, "right")
        cnt = np.minimum(s1 - s0, 3 * n)
        rows = np.repeat(np.arange(n), cnt)
        if len(rows):
            kk = ext_i[np.repeat(s0, cnt) + (np.arange(len(rows)) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
            sel = (kk != rows) & detectable[rows]
            rows, kk = rows[sel], kk[sel]
            rel = _wrap(mid[kk] - mid[rows])  # k's centre relative to j's
            g = np.abs(rel) - hw[rows] - hw[kk]
            near = (g <= phi_all[rows]) & (d[kk] * d[kk] <= d[rows] * d[rows] + NEARER_TOL)
            pj, pk, gap, rel = rows[near], kk[near], g[near], rel[near]
            clean[pj] = False
            # overlaps: cut the nearer spans out of the farther one, keep the largest piece left
            ov = np.flatnonzero(gap < 0)
            if len(ov):
                _largest_free(ov, pj, pk, rel, mid, hw, lo, hi, vis_lo, vis_hi, alive, rule.resolution)
    # merges: non-overlapping pairs within one footprint, both still returning
    mg = np.flatnonzero(gap >= 0)
    mg = mg[alive[pj[mg]] & alive[pk[mg]]]
    label = np.arange(n)
    if len(mg):
        # connected groups by repeated label propagation (groups are tiny)
        a, b = pj[mg], pk[mg]
        for _ in range(n):
            la, lb = label[a], label[b]
            low = np.minimum(la, lb)
            if np.array_equal(la, low) and np.array_equal(lb, low):
                break
            np.minimum.at(label, a, low)
            np.minimum.at(label, b, low)
            label = label[label]
    idx = np.flatnonzero(alive)
    width = vis_hi - vis_lo
    centre = 0.5 * (vis_lo + vis_hi)
    lab = label[idx]
    groups, inv = np.unique(lab, return_inverse=True)
    wsum = np.bincount(inv, width[idx], len(groups))
    # bearings near each other: average offsets from the group's first member (no wrap trouble)
    first = np.zeros(len(groups))
    first[inv[::-1]] = centre[idx][::-1]
    off = _wrap(centre[idx] - first[inv])
    bearing = _wrap(first + np.bincount(inv, width[idx] * off, len(groups)) / np.maximum(wsum, 1e-300))
    rng = np.bincount(inv, width[idx] * d[idx], len(groups)) / np.maximum(wsum, 1e-300)
    size = np.bincount(inv, minlength=len(groups))
    # the heaviest member names the return
    heavy = np.full(len(groups), -1.0)
    np.maximum.at(heavy, inv, width[idx])
    is_heavy = width[idx] >= heavy[inv]
    src = np.full(len(groups), -1, dtype=np.int64)
    src[inv[is_heavy][::-1]] = idx[is_heavy][::-1]
    cl = clean[src] & (size == 1)
    return Echoes(rng, bearing, src, cl, size > 1)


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


def cylinder_echoes(b: F, d: F, radius: float, detectable: NDArray[np.bool_], rule: LidarRule
                    ) -> tuple[NDArray[np.int64], F, F, NDArray[np.bool_]] | None:
    """:func:`scan_echoes` for cylinders of one radius, lean enough for every simulated scan.

    ``b``, ``d``: bearings and ranges of the solid reflectors near the lidar. Returns ``None``
    when no two spans come within a footprint of each other (every detectable reflector returns
    cleanly: the common case, decided in a few vectorised steps), else ``(source, bearing,
    range, clean)`` of the returns. The spans are sorted by angle from the middle of the
    widest empty sector, so no pair straddles the cut.
    """
    n = len(b)
    if n < 2:
        return None
    hw = np.arcsin(np.minimum(radius / np.maximum(d, radius), 1.0))
    phi_max = rule.beam_width / max(float(d.min()), radius) + rule.divergence if rule.has_footprint else 0.0
    order = np.argsort(b)
    bs = b[order]
    gaps = np.diff(bs, append=bs[0] + _TWO_PI)
    cut = int(np.argmax(gaps))
    if gaps[cut] <= 2 * float(hw.max()) + phi_max:
        return _echoes_general(b, d, radius, detectable, rule)
    order = np.roll(order, -(cut + 1))
    bs = b[order]
    bs = bs - bs[0]
    bs = np.where(bs < 0, bs + _TWO_PI, bs)
    hs = hw[order]
    # sweep in order of the spans' lower ends: a cluster is a connected union of spans
    by_lo = np.argsort(bs - hs, kind="stable")
    order, bs, hs = order[by_lo], bs[by_lo], hs[by_lo]
    lo, hi = bs - hs, bs + hs
    reach = np.maximum.accumulate(hi)
    touch = lo[1:] <= reach[:-1] + phi_max  # element i+1 touches something before it
    if not touch.any():
        return None
    # clusters of spans within a footprint of one another; every pair inside a cluster
    start = np.concatenate([[True], ~touch])
    cid = np.cumsum(start) - 1
    c_end = np.concatenate([np.flatnonzero(start)[1:], [n]])[cid]
    pos = np.arange(n)
    cnt = c_end - pos - 1
    cnt[~np.concatenate([touch, [False]]) & start] = 0  # singletons pair with nothing
    a = np.repeat(pos, cnt)
    if not len(a):
        return None
    q = a + 1 + (np.arange(len(a)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    ia, iq = order[a], order[q]
    da, dq = d[ia], d[iq]
    a_near = da * da <= dq * dq + NEARER_TOL
    q_near = dq * dq <= da * da + NEARER_TOL
    g = np.abs(bs[q] - bs[a]) - hs[a] - hs[q]
    phi_a = rule.footprint_angle(da) if rule.has_footprint else 0.0
    phi_q = rule.footprint_angle(dq) if rule.has_footprint else 0.0
    # j farther, k nearer (a tie: both ways)
    hit_q = a_near & (g <= phi_q) & detectable[iq]
    hit_a = q_near & (g <= phi_a) & detectable[ia]
    if not (hit_q.any() or hit_a.any()):
        return None
    pj = np.concatenate([iq[hit_q], ia[hit_a]])
    pk = np.concatenate([ia[hit_q], iq[hit_a]])
    gap = np.concatenate([g[hit_q], g[hit_a]])
    # in the rotated frame no pair wraps
    rot = np.empty(n)
    rot[order] = bs
    return resolve_echoes(pj, pk, gap, rot, b - rot, hw, d, detectable, rule)


def resolve_echoes(pj: NDArray[np.int64], pk: NDArray[np.int64], gap: F, mid: F, shift: Any, hw: F, d: F,
                   detectable: NDArray[np.bool_], rule: LidarRule
                   ) -> tuple[NDArray[np.int64], F, F, NDArray[np.bool_]]:
    """The returns, given the pairs ``(j farther, k nearer)`` within a footprint and their gaps.

    ``mid`` are span centres in a frame where no pair wraps, ``shift`` what takes them back to
    the caller's frame (a scalar or per reflector). See :func:`scan_echoes` for the model.
    """
    n = len(mid)
    rel = mid[pk] - mid[pj]
    clean = detectable.copy()
    clean[pj] = False
    alive = detectable.copy()
    vis_lo = mid - hw
    vis_hi = mid + hw
    ov = np.flatnonzero(gap < 0)
    if len(ov):
        _largest_free(ov, pj, pk, rel, mid, hw, mid - hw, mid + hw, vis_lo, vis_hi, alive, rule.resolution)
    centre = 0.5 * (vis_lo + vis_hi)
    width = vis_hi - vis_lo
    mg = np.flatnonzero(gap >= 0)
    mg = mg[alive[pj[mg]] & alive[pk[mg]]]
    src = np.flatnonzero(alive)
    scalar = np.ndim(shift) == 0
    if not len(mg):
        return src, _wrap(centre[src] + (shift if scalar else shift[src])), d[src], clean[src]
    sh = np.full(n, float(shift)) if scalar else np.asarray(shift, dtype=float)
    # merged echoes (footprint only): groups by label propagation, weighted by visible width
    label = np.arange(n)
    x, y = pj[mg], pk[mg]
    for _ in range(n):
        low = np.minimum(label[x], label[y])
        if np.array_equal(label[x], low) and np.array_equal(label[y], low):
            break
        np.minimum.at(label, x, low)
        np.minimum.at(label, y, low)
        label = label[label]
    lab = label[src]
    groups, inv = np.unique(lab, return_inverse=True)
    wsum = np.bincount(inv, width[src], len(groups))
    cb = np.bincount(inv, width[src] * centre[src], len(groups)) / wsum
    cd = np.bincount(inv, width[src] * d[src], len(groups)) / wsum
    size = np.bincount(inv, minlength=len(groups))
    heavy = np.full(len(groups), -1.0)
    np.maximum.at(heavy, inv, width[src])
    is_heavy = width[src] >= heavy[inv]
    g_src = np.full(len(groups), -1, dtype=np.int64)
    g_src[inv[is_heavy][::-1]] = src[is_heavy][::-1]
    return g_src, _wrap(cb + sh[g_src]), cd, clean[g_src] & (size == 1)


def _echoes_general(b: F, d: F, radius: float, detectable: NDArray[np.bool_], rule: LidarRule
                    ) -> tuple[NDArray[np.int64], F, F, NDArray[np.bool_]]:
    e = scan_echoes(d * np.cos(b), d * np.sin(b), np.zeros(len(b), np.int8), np.full(len(b), radius),
                    np.zeros(len(b)), detectable, rule)
    return e.source, e.bearing, e.range, e.clean


def pairs_near(cx: float, cy: float, half_diag: float, xy: F, radius: float, rule: LidarRule
               ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Pairs ``(j, k)`` of equal cylinders that may come within a footprint of each other, ``k``
    the nearer, seen from anywhere within ``half_diag`` of ``(cx, cy)`` (both orders listed).

    Conservative: from the centre their centre bearings may differ by the widest half-widths
    within reach of the square, the footprint, and what moving ``half_diag`` turns them by.
    A simulator caches this per small square and tests only these pairs per scan.
    """
    n = len(xy)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    dx, dy = xy[:, 0] - cx, xy[:, 1] - cy
    d = np.hypot(dx, dy)
    b = np.arctan2(dy, dx)
    near_d = d - half_diag
    wild = near_d <= radius * 2.0  # the square comes close to it: it may span anything
    with np.errstate(divide="ignore", invalid="ignore"):
        hw = np.where(wild, math.pi, np.arcsin(np.minimum(radius / near_d, 1.0)))
        turn = np.where(wild, math.pi, np.arcsin(np.minimum(half_diag / d, 1.0)))
        phi = (rule.beam_width / np.maximum(near_d, radius) + rule.divergence) if rule.has_footprint else np.zeros(n)
    reach = hw + turn
    w = reach + float(reach.max()) + phi + 1e-9
    order = np.argsort(b, kind="stable")
    m = b[order]
    ext = np.concatenate([m - _TWO_PI, m, m + _TWO_PI])
    ext_i = np.concatenate([order, order, order])
    s0 = np.searchsorted(ext, b - w, "left")
    s1 = np.searchsorted(ext, b + w, "right")
    cnt = np.minimum(s1 - s0, 3 * n)
    rows = np.repeat(np.arange(n), cnt)
    kk = ext_i[np.repeat(s0, cnt) + (np.arange(len(rows)) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
    g = np.abs(_wrap(b[kk] - b[rows])) - reach[rows] - reach[kk]
    sel = (kk != rows) & (g <= phi[rows]) & (d[kk] <= d[rows] + 2.0 * half_diag + 1e-9)
    j, k = rows[sel], kk[sel]
    key = np.unique(j * n + k)
    return key // n, key % n
