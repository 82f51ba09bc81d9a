"""Obstacles and sight lines: convex parts, whether a segment is blocked, shadows along a line.

One home for the obstacle test every sensing question uses (``check``'s exact intervals, the
visibility rule's stretches, calibration poses). An obstacle blocks a sight line ``L -> Q``
when the open segment meets its interior; touching its boundary does not block.

The **shadow** of a convex part cast from a reflector ``R`` is the set of lidar positions whose
sight line to ``R`` meets the part's interior: beyond every edge facing ``R`` and inside the two
tangent lines from ``R``, an intersection of open half-planes, hence one open interval on any
line. Non-convex obstacles are split into triangles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ConvexParts", "convex_parts", "sightline_blocked", "shadow_on_line", "shadow_constraints"]

_TINY = 1e-12
_EDGE_EPS = 1e-9  # metres: a reflector this close to an edge's line counts as facing it


@dataclass(frozen=True, eq=False)
class ConvexParts:
    """Obstacles as convex parts, grouped by vertex count (CCW, no closing vertex).

    ``groups[k]`` holds ``(vertices (P, k, 2), owner (P,))``; ``bbox`` and ``owner`` are over
    all parts in group order.
    """

    groups: tuple[tuple[NDArray[np.float64], NDArray[np.int64]], ...]
    bbox: NDArray[np.float64]  # (P, 4) xmin, ymin, xmax, ymax
    owner: NDArray[np.int64]  # obstacle index of each part
    #: the part is an axis-aligned rectangle (the common case, with a fast shadow)
    is_box: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __len__(self) -> int:
        return len(self.owner)

    def group_of(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(group number, index within group) of every part (computed once)."""
        return self._group_of

    @cached_property
    def tree(self) -> Any:
        """A shapely STRtree over the parts' bounding boxes, built on first use and kept: a
        caller asking many sight-line questions of the same obstacles builds it once."""
        import shapely

        bb = self.bbox
        return shapely.STRtree(shapely.box(bb[:, 0], bb[:, 1], bb[:, 2], bb[:, 3]))

    @cached_property
    def _group_of(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        g = np.concatenate([np.full(len(v), k, dtype=np.int64) for k, (v, _) in enumerate(self.groups)]
                           or [np.zeros(0, dtype=np.int64)])
        i = np.concatenate([np.arange(len(v), dtype=np.int64) for v, _ in self.groups]
                           or [np.zeros(0, dtype=np.int64)])
        return g, i


def convex_parts(polygons: Sequence[Any]) -> ConvexParts:
    """Split shapely polygons into convex parts (convex ones stay whole, others become triangles).

    The shadow of a union is the union of the parts' shadows, up to sight lines running exactly
    along a shared diagonal (a set of measure zero).
    """
    import shapely

    by_k: dict[int, tuple[list[NDArray[np.float64]], list[int]]] = {}
    for oi, poly in enumerate(polygons):
        poly = shapely.remove_repeated_points(shapely.orient_polygons(poly), 1e-9)
        pieces: list[Any]
        if abs(poly.convex_hull.area - poly.area) <= 1e-9 * max(poly.area, 1.0) and not poly.interiors:
            pieces = [poly]
        else:
            tri = shapely.constrained_delaunay_triangles(poly)
            pieces = [shapely.orient_polygons(t) for t in shapely.get_parts(tri)]
        for piece in pieces:
            v = np.asarray(piece.exterior.coords, dtype=float)[:-1]
            v = _drop_collinear(v)
            if len(v) < 3:
                continue
            if _signed_area(v) < 0:
                v = v[::-1]
            lst = by_k.setdefault(len(v), ([], []))
            lst[0].append(v)
            lst[1].append(oi)
    groups = tuple((np.array(vs, dtype=float).reshape(-1, k, 2), np.array(ow, dtype=np.int64))
                   for k, (vs, ow) in sorted(by_k.items()))
    if groups:
        allv = [v for v, _ in groups]
        bbox = np.concatenate([np.concatenate([v.min(axis=1), v.max(axis=1)], axis=1) for v in allv])
        owner = np.concatenate([o for _, o in groups])
        is_box = np.concatenate([_axis_box(v) for v in allv])
    else:
        bbox = np.zeros((0, 4))
        owner = np.zeros(0, dtype=np.int64)
        is_box = np.zeros(0, dtype=bool)
    return ConvexParts(groups, bbox, owner, is_box)


def _axis_box(v: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which of the (P, K, 2) polygons are axis-aligned rectangles."""
    if v.shape[1] != 4:
        return np.zeros(len(v), dtype=bool)
    e = np.roll(v, -1, axis=1) - v
    return np.asarray(np.all((e[..., 0] == 0) | (e[..., 1] == 0), axis=1), dtype=bool)


def _signed_area(v: NDArray[np.float64]) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _drop_collinear(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Remove vertices on the straight line between their neighbours (they add nothing)."""
    while len(v) > 3:
        prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
        cross = (v[:, 0] - prev[:, 0]) * (nxt[:, 1] - prev[:, 1]) - (v[:, 1] - prev[:, 1]) * (nxt[:, 0] - prev[:, 0])
        scale = np.hypot(nxt[:, 0] - prev[:, 0], nxt[:, 1] - prev[:, 1])
        flat = np.abs(cross) <= 1e-12 * np.maximum(scale, 1e-12) ** 2
        if not flat.any():
            break
        v = v[~flat] if (~flat).sum() >= 3 else v[:3]
    return v


def shadow_constraints(r: NDArray[np.float64], verts: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                                NDArray[np.float64],
                                                                                NDArray[np.bool_]]:
    """Open half-planes ``a . x < c`` whose intersection is the shadow of each convex part.

    ``r`` (B, 2) reflector positions, ``verts`` (B, K, 2) CCW vertices. Returns ``a`` (B, 2K, 2)
    unit normals, ``c`` (B, 2K) and a validity mask (B, 2K). The shadow of a part cast from
    ``R`` is the set of points ``x`` whose segment to ``R`` meets the part's interior: beyond
    every edge facing ``R``, and inside the two tangent lines from ``R`` (the cone). A
    reflector inside the part yields no constraint: it is hidden from everywhere.
    """
    e = np.roll(verts, -1, axis=1) - verts  # edge k: v_k -> v_{k+1}
    n = np.stack([e[..., 1], -e[..., 0]], axis=-1)  # outward normal (CCW polygon)
    n_len = np.hypot(n[..., 0], n[..., 1])
    n_len = np.where(n_len > 0, n_len, 1.0)
    n = n / n_len[..., None]
    rel = r[:, None, :] - verts
    facing = np.einsum("bki,bki->bk", n, rel) > -_EDGE_EPS
    c_edge = np.einsum("bki,bki->bk", n, verts)
    # silhouette vertices: the facing flag changes between the edge before and the edge after
    sil = facing != np.roll(facing, 1, axis=1)
    t = verts - r[:, None, :]
    m = np.stack([-t[..., 1], t[..., 0]], axis=-1)
    m_len = np.hypot(m[..., 0], m[..., 1])
    centroid = verts.mean(axis=1)
    side = np.einsum("bki,bi->bk", m, centroid - r)
    ok_m = sil & (m_len > _TINY) & (np.abs(side) > _TINY)
    sgn = np.where(side > 0, -1.0, 1.0)
    m = m * (sgn / np.where(m_len > _TINY, m_len, 1.0))[..., None]
    c_tan = np.einsum("bki,bi->bk", m, r)
    a = np.concatenate([n, m], axis=1)
    c = np.concatenate([c_edge, c_tan], axis=1)
    valid = np.concatenate([facing, ok_m], axis=1)
    return a, c, valid


def shadow_on_line(r: NDArray[np.float64], verts: NDArray[np.float64], p0: NDArray[np.float64],
                    u: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Open interval ``(lo, hi)`` of ``t`` with ``p0 + t u`` in the shadow; empty when lo >= hi."""
    a, c, valid = shadow_constraints(r, verts)
    alpha = np.einsum("bki,bi->bk", a, u)
    beta = c - np.einsum("bki,bi->bk", a, p0)
    pos = valid & (alpha > _TINY)
    neg = valid & (alpha < -_TINY)
    flat = valid & ~pos & ~neg
    with np.errstate(divide="ignore", invalid="ignore"):
        q = beta / np.where(pos | neg, alpha, 1.0)
    hi = np.where(pos, q, np.inf).min(axis=1)
    lo = np.where(neg, q, -np.inf).max(axis=1)
    never = (flat & (beta <= 0)).any(axis=1)
    hi = np.where(never, -np.inf, hi)
    return lo, hi


def sightline_blocked(p: NDArray[np.float64], q: NDArray[np.float64], parts: ConvexParts) -> NDArray[np.bool_]:
    """Whether each segment ``p[i] -> q[i]`` meets the interior of an obstacle part.

    Vectorised over segments; candidate parts by bounding box. ``q`` plays the reflector (the
    shadow is cast from it); touching an obstacle's boundary does not block.
    """
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    q = np.asarray(q, dtype=float).reshape(-1, 2)
    out = np.zeros(len(p), dtype=bool)
    if not len(parts) or not len(p):
        return out
    import shapely

    lo = np.minimum(p, q)
    hi = np.maximum(p, q)
    gidx, widx = parts.group_of()
    # candidate parts by bounding box (the parts' R-tree, built once per ConvexParts); exact test below
    si, pi = parts.tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
    for g, (verts, _) in enumerate(parts.groups):
        sel = gidx[pi] == g
        if not sel.any():
            continue
        s_g = si[sel]
        a, c, valid = shadow_constraints(q[s_g], verts[widx[pi[sel]]])
        inside = np.where(valid, np.einsum("bki,bi->bk", a, p[s_g]) < c, True).all(axis=1)
        out[s_g[inside]] = True
    return out
