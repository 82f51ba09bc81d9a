"""Neighbour queries over a set of 2-D points without scipy: :class:`PointTree`.

The subset of :class:`scipy.spatial.cKDTree` that ``check`` and ``layout`` use (nearest ``k``
within an upper bound, pairs within a radius, points in a ball), on shapely's STRtree (already
loaded with the map): importing ``scipy.spatial`` costs more than a whole ``layout`` or most of a
``check`` on a small map, so these commands do without it. Distances are ``sqrt(dx*dx + dy*dy)``
and bounds are compared squared, as the KD-tree does (an upper bound is exclusive, a radius
inclusive); results are ordered by distance, ties by index.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

__all__ = ["PointTree"]


class PointTree:
    """Points ``xy`` (``(n, 2)``) for neighbour queries.

    >>> t = PointTree(np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]))
    >>> d, k = t.query(np.array([[0.9, 0.0]]), k=2)
    >>> d.round(3).tolist(), k.tolist()
    ([[0.1, 0.9]], [[1, 0]])
    >>> t.query_pairs(1.0).tolist()
    [[0, 1]]
    >>> t.query_ball_point((2.5, 0.0), 1.5)
    [1, 2]
    """

    def __init__(self, xy: ArrayLike) -> None:
        self.data = np.ascontiguousarray(np.asarray(xy, dtype=float).reshape(-1, 2))
        self.n = len(self.data)
        self._tree = shapely.STRtree(np.asarray(shapely.points(self.data)))

    @staticmethod
    def _boxes(pts: NDArray[np.float64], r: float) -> Any:
        """Squares of half-side ``r`` (a hair more: the exact test follows) around the points."""
        h = float(r) * (1 + 1e-9) + 1e-12
        return shapely.box(pts[:, 0] - h, pts[:, 1] - h, pts[:, 0] + h, pts[:, 1] + h)

    def _within(self, pts: NDArray[np.float64], r: float, *, strict: bool = False
                ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """(query row, point, distance) of every point within ``r`` of a query point (closer than
        ``r`` when ``strict``), sorted by row, distance, point. As the KD-tree does, the squared
        distance is compared with ``r * r``."""
        if not math.isfinite(r):
            qi = np.repeat(np.arange(len(pts), dtype=np.int64), self.n)
            pi = np.tile(np.arange(self.n, dtype=np.int64), len(pts))
        else:
            qi, pi = self._tree.query(self._boxes(pts, r))  # candidates by box; the exact test below
            qi, pi = qi.astype(np.int64), pi.astype(np.int64)
        dx = pts[qi, 0] - self.data[pi, 0]
        dy = pts[qi, 1] - self.data[pi, 1]
        d2 = dx * dx + dy * dy
        keep = d2 < r * r if strict else d2 <= r * r
        qi, pi, d = qi[keep], pi[keep], np.sqrt(d2[keep])
        order = np.lexsort((pi, d, qi))
        return qi[order], pi[order], d[order]

    def query(self, x: ArrayLike, k: int = 1, distance_upper_bound: float = math.inf) -> tuple[Any, Any]:
        """Distances to and indices of the ``k`` nearest points of every query point (``inf`` and
        ``n`` where fewer lie closer than the bound), shaped as :meth:`cKDTree.query` shapes them: one
        query point gives scalars (``k == 1``) or ``(k,)``; many give ``(m,)`` or ``(m, k)``."""
        pts = np.asarray(x, dtype=float)
        single = pts.ndim == 1
        pts = pts.reshape(-1, 2)
        m = len(pts)
        dist = np.full((m, k), np.inf)
        idx = np.full((m, k), self.n, dtype=np.int64)
        if self.n and m:
            ub = float(distance_upper_bound)
            if not math.isfinite(ub):
                # all points within a radius that holds k of them for every query hold its k
                # nearest: start from the points' mean spacing, double until it does
                _, near = self._tree.query_nearest(shapely.points(pts), return_distance=True, all_matches=False)
                ext = np.ptp(self.data, axis=0) if self.n > 1 else np.zeros(2)
                spacing = math.sqrt(max(float(ext[0] * ext[1]), float(ext.max()) ** 2 / self.n, 1e-18) / self.n)
                r = max(float(np.max(near)), spacing * math.sqrt(k), 1e-9)
                while True:
                    qi, pi, d = self._within(pts, r)
                    if int(np.bincount(qi, minlength=m).min()) >= min(k, self.n):
                        break
                    r *= 2.0
            else:
                qi, pi, d = self._within(pts, ub, strict=True)
            start = np.searchsorted(qi, np.arange(m))
            rank = np.arange(len(qi)) - start[qi]
            take = rank < k
            dist[qi[take], rank[take]] = d[take]
            idx[qi[take], rank[take]] = pi[take]
        if k == 1:
            dist, idx = dist[:, 0], idx[:, 0]
        if single:
            return (float(dist[0]), int(idx[0])) if k == 1 else (dist[0], idx[0])
        return dist, idx

    def query_pairs(self, r: float, output_type: str = "ndarray") -> NDArray[np.int64]:
        """Pairs ``(i, j)``, ``i < j``, at most ``r`` apart, sorted."""
        qi, pi, _ = self._within(self.data, float(r))
        keep = qi < pi
        pairs = np.column_stack([qi[keep], pi[keep]]).astype(np.int64).reshape(-1, 2)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]

    def query_ball_point(self, x: ArrayLike, r: float) -> list[int]:
        """Indices of the points at most ``r`` from the point ``x``, ascending."""
        p = np.asarray(x, dtype=float).reshape(2)
        pi = np.asarray(self._tree.query(self._boxes(p.reshape(1, 2), r)[0]), dtype=np.int64)
        dx = p[0] - self.data[pi, 0]
        dy = p[1] - self.data[pi, 1]
        keep = dx * dx + dy * dy <= float(r) * float(r)
        return [int(i) for i in np.sort(pi[keep]).tolist()]
