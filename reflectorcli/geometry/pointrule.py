"""The point rule: which reflectors a lidar sees from one pose (rules 1-5 of
:mod:`reflectorcli.geometry.visibility`), with the reason for each one it does not see.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.angles import TWO_PI, wrap_angles
from reflectorcli.geometry.shapes import CYLINDER, F, FLAT, LidarRule, Reflectors, Vec

__all__ = ["NEARER_TOL", "REASONS", "angular_spans", "hidden_mask", "visibility_reasons", "visible"]


#: ``k`` counts as nearer than ``j`` when ``d_k^2 <= d_j^2 + NEARER_TOL`` (m^2): equal distances
#: (a pair mirrored about the road centre) hide each other, as their merged echo would
NEARER_TOL = 1e-9


#: reasons of :func:`visibility_reasons`, by code (0 = visible)
REASONS = ("visible", "range", "fov", "full_hit", "sight", "hidden")


SightArg = Union[None, NDArray[np.bool_], Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.bool_]]]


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
        ra = wrap_angles(np.arctan2(dy[fl] + ty, dx[fl] + tx) - c)
        rb = wrap_angles(np.arctan2(dy[fl] - ty, dx[fl] - tx) - c)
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
    ext = np.concatenate([m - TWO_PI, m, m + TWO_PI])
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
    gap = np.abs(wrap_angles(mid[j] - mid[k])) - hw[j] - hw[k]
    hid = (gap <= phi[rows]) & (d[k] * d[k] <= d[j] * d[j] + NEARER_TOL)
    out[rows[hid]] = True
    return out


def visibility_reasons(lidar_xy: Vec, heading: float, refl: Reflectors, rule: LidarRule, *,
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
        rel = np.abs(wrap_angles(np.arctan2(dy, dx) - heading))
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


def visible(lidar_xy: Vec, heading: float, refl: Reflectors, rule: LidarRule, *,
            sight: SightArg = None, targets: Any = None) -> NDArray[np.bool_]:
    """The point rule: a boolean mask, True where the reflector is visible (rules 1-5).

    See :func:`visibility_reasons` for ``sight`` and ``targets``.

    Poles of 80 mm, 0.5 m to the side, 1 m apart, seen from the road centre: the row shows 7.

    >>> poles = Reflectors.cylinders([[x + 0.5, 0.5] for x in range(30)])
    >>> np.flatnonzero(visible((0.0, 0.0), 0.0, poles, LidarRule())).tolist()
    [0, 1, 2, 3, 4, 5, 6]
    """
    return np.asarray(visibility_reasons(lidar_xy, heading, refl, rule, sight=sight, targets=targets) == 0)
