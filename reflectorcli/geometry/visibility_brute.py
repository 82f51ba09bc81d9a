"""The brute-force oracle for :mod:`reflectorcli.geometry.visibility`: sample, apply the point rule.

Along a straight line ``P0 + t u`` the lidar is put at every ``step`` metres (both ends
included) and :func:`~reflectorcli.geometry.visibility.visibility_reasons` is asked about every
reflector there, with line of sight tested by shapely (a sight line is blocked when it meets
an obstacle's interior; touching its boundary does not block). It shares no interval code with
the exact stretches on purpose: it is their independent check. Slow; use it on small maps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from reflectorcli.geometry.visibility import LidarRule, Reflectors, Stretches, visibility_reasons

__all__ = ["BruteStretch", "brute_stretches", "disagreements"]


@dataclass(frozen=True, eq=False)
class BruteStretch:
    """Sampled visibility along a line: ``t`` (S,), and the reason code per (sample, reflector)."""

    t: NDArray[np.float64]
    code: NDArray[np.int8]  # (S, N): 0 visible, see REASONS

    @property
    def seen(self) -> NDArray[np.bool_]:
        return np.asarray(self.code == 0)


def _shapely_sight(obstacles: Sequence[Any]) -> Any:
    if not obstacles:
        return None
    polys = list(obstacles)
    tree = shapely.STRtree(polys)
    geoms = np.asarray(polys, dtype=object)

    def clear(lp: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.bool_]:
        lines = shapely.linestrings(np.stack([np.broadcast_to(lp, q.shape), q], axis=1))
        li, pi = tree.query(lines, predicate="intersects")
        blocked = np.zeros(len(q), dtype=bool)
        if len(li):
            hit = ~shapely.touches(np.asarray(lines)[li], geoms[pi])
            blocked[li[hit]] = True
        return ~blocked

    return clear


def brute_stretches(p0: Sequence[float], u: Sequence[float], length: float, refl: Reflectors, rule: LidarRule, *,
                    heading: int | None = None, obstacles: Sequence[Any] = (), step: float = 0.01) -> BruteStretch:
    """Sample ``t`` in ``[0, length]`` every ``step``; the lidar faces ``heading * u`` (``None``: 360 deg)."""
    ua = np.asarray(u, dtype=float)
    ua = ua / float(np.hypot(ua[0], ua[1]))
    n = int(np.floor(length / step + 1e-9)) + 1
    ts = np.arange(n) * step
    if length - ts[-1] > 1e-9:
        ts = np.append(ts, length)
    sight = _shapely_sight(obstacles)
    psi = float(np.arctan2(ua[1], ua[0])) + (np.pi if heading == -1 else 0.0)
    use = rule if heading is not None else LidarRule(**{**rule.__dict__, "fov": 2 * np.pi})
    codes = np.zeros((len(ts), len(refl)), dtype=np.int8)
    for i, t in enumerate(ts):
        lp = np.asarray(p0, dtype=float) + t * ua
        codes[i] = visibility_reasons(lp, psi, refl, use, sight=sight)
    return BruteStretch(np.asarray(ts, dtype=np.float64), codes)


def disagreements(exact: Stretches, brute: BruteStretch, tol: float = 1e-6) -> list[tuple[int, float, bool]]:
    """Samples where the exact stretches and the sampled rule disagree, beyond ``tol`` of an end.

    Returns ``(reflector, t, sampled_visible)`` for each disagreement.
    """
    out: list[tuple[int, float, bool]] = []
    n = brute.code.shape[1]
    ends: dict[int, list[float]] = {}
    for r, a, b in zip(exact.refl.tolist(), exact.t0.tolist(), exact.t1.tolist()):
        ends.setdefault(r, []).extend((a, b))
    for j in range(n):
        seen = brute.seen[:, j]
        inside = exact.contains(np.full(len(brute.t), j), brute.t)
        bad = np.flatnonzero(seen != inside)
        e = np.asarray(ends.get(j, []))
        for i in bad.tolist():
            t = float(brute.t[i])
            if len(e) and float(np.min(np.abs(e - t))) <= tol:
                continue
            out.append((j, t, bool(seen[i])))
    return out
