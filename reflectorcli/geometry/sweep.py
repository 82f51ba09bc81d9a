"""The interval sweep: sets of intervals keyed by owner (a reflector, a segment and direction),
combined for all owners at once by sorting their end points and summing ``+1``/``-1`` events.

Used by the stretches of :mod:`reflectorcli.geometry.stretches` and by ``check``'s coverage
(:mod:`reflectorcli.coverage.intervals`): one implementation, one sort order.

>>> key, lo, hi = subtract_intervals(np.array([0, 1]), np.array([0.0, 0.0]), np.array([4.0, 2.0]),
...                                  np.array([0]), np.array([1.0]), np.array([2.0]))
>>> key.tolist(), lo.tolist(), hi.tolist()
([0, 0, 1], [0.0, 2.0, 0.0], [1.0, 4.0, 2.0])
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["sort_by_key", "subtract_intervals"]

I64 = NDArray[np.int64]
F = NDArray[np.float64]


def sort_by_key(key: I64, pos: F) -> I64:
    """Order by (key, pos): one float key when it keeps positions apart to a nanometre (faster
    than a two-key lexsort), else the lexsort.

    >>> sort_by_key(np.array([1, 0, 1]), np.array([0.5, 3.0, 0.25])).tolist()
    [1, 2, 0]
    """
    if not len(pos):
        return np.zeros(0, dtype=np.int64)
    lo = float(pos.min())
    width = 2.0 ** math.ceil(math.log2(max(float(pos.max()) - lo, 1e-9) + 1.0))
    k_lo, k_hi = int(key.min()), int(key.max())
    if (k_hi - k_lo + 1) * width * 2.3e-16 > 1e-9:
        return np.lexsort((pos, key)).astype(np.int64, copy=False)
    return np.argsort((key - k_lo) * width + (pos - lo), kind="stable").astype(np.int64, copy=False)


def subtract_intervals(a_key: I64, a_lo: F, a_hi: F, b_key: I64, b_lo: F, b_hi: F) -> tuple[I64, F, F]:
    """The intervals ``a`` minus the union of the intervals ``b`` of the same key, every key in
    one sweep; touching pieces of one key joined. Each key's events sum to zero, so one global
    cumulative sum restarts at zero for every key."""
    na, nb = len(a_key), len(b_key)
    if not na:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    key = np.concatenate([a_key, a_key, b_key, b_key])
    pos = np.concatenate([a_lo, a_hi, b_lo, b_hi])
    d_a = np.concatenate([np.ones(na, np.int64), -np.ones(na, np.int64), np.zeros(2 * nb, np.int64)])
    d_b = np.concatenate([np.zeros(2 * na, np.int64), np.ones(nb, np.int64), -np.ones(nb, np.int64)])
    order = sort_by_key(key, pos)
    key, pos, d_a, d_b = key[order], pos[order], d_a[order], d_b[order]
    base = np.cumsum(d_a)
    cut = np.cumsum(d_b)
    k = np.flatnonzero((key[:-1] == key[1:]) & (base[:-1] > 0) & (cut[:-1] == 0) & (pos[1:] > pos[:-1]))
    vk, va, vb = key[k], pos[k], pos[k + 1]
    if len(k) > 1:
        # neighbouring elementary intervals of one key (split only by coinciding events)
        join = np.concatenate([[False], (vk[1:] == vk[:-1]) & (va[1:] <= vb[:-1])])
        start = np.flatnonzero(~join)
        vb = np.maximum.reduceat(vb, start)
        va, vk = va[start], vk[start]
    return vk, va, vb
