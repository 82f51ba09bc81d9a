"""Echoes: what a scan returns at the edges of rule 5 -- a partly hidden reflector's visible
part, merged echoes of neighbours within one beam footprint -- grouped once
(:func:`_merge_groups`) for the general model (:func:`scan_echoes`) and the simulator's lean
cylinder path (:func:`cylinder_echoes`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.angles import TWO_PI, wrap_angles
from reflectorcli.geometry.pointrule import NEARER_TOL, angular_spans
from reflectorcli.geometry.shapes import F, LidarRule

__all__ = ["Echoes", "scan_echoes", "cylinder_echoes", "resolve_echoes", "pairs_near"]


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


def _merge_groups(n: int, a: NDArray[np.int64], b: NDArray[np.int64], members: NDArray[np.int64], width: F
                  ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """The echoes of ``members`` (the reflectors still returning) when the pairs ``(a, b)`` merge:
    connected groups by repeated label propagation (groups are tiny). Returns the group labels,
    each member's group, each group's size and the member that names it (the heaviest by
    ``width``, the first of equals)."""
    label = np.arange(n)
    for _ in range(n if len(a) else 0):
        la, lb = label[a], label[b]
        low = np.minimum(la, lb)
        if np.array_equal(la, low) and np.array_equal(lb, low):
            break
        np.minimum.at(label, a, low)
        np.minimum.at(label, b, low)
        label = label[label]
    groups, inv = np.unique(label[members], return_inverse=True)
    size = np.bincount(inv, minlength=len(groups))
    heavy = np.full(len(groups), -1.0)
    np.maximum.at(heavy, inv, width[members])
    is_heavy = width[members] >= heavy[inv]
    source = np.full(len(groups), -1, dtype=np.int64)
    source[inv[is_heavy][::-1]] = members[is_heavy][::-1]
    return groups, inv, size, source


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
        ext = np.concatenate([m - TWO_PI, m, m + TWO_PI])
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
            rel = wrap_angles(mid[kk] - mid[rows])  # k's centre relative to j's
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
    idx = np.flatnonzero(alive)
    width = vis_hi - vis_lo
    centre = 0.5 * (vis_lo + vis_hi)
    groups, inv, size, src = _merge_groups(n, pj[mg], pk[mg], idx, width)
    wsum = np.bincount(inv, width[idx], len(groups))
    # bearings near each other: average offsets from the group's first member (no wrap trouble)
    first = np.zeros(len(groups))
    first[inv[::-1]] = centre[idx][::-1]
    off = wrap_angles(centre[idx] - first[inv])
    bearing = wrap_angles(first + np.bincount(inv, width[idx] * off, len(groups)) / np.maximum(wsum, 1e-300))
    rng = np.bincount(inv, width[idx] * d[idx], len(groups)) / np.maximum(wsum, 1e-300)
    cl = clean[src] & (size == 1)
    return Echoes(rng, bearing, src, cl, size > 1)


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
    gaps = np.diff(bs, append=bs[0] + TWO_PI)
    cut = int(np.argmax(gaps))
    if gaps[cut] <= 2 * float(hw.max()) + phi_max:
        return _echoes_general(b, d, radius, detectable, rule)
    order = np.roll(order, -(cut + 1))
    bs = b[order]
    bs = bs - bs[0]
    bs = np.where(bs < 0, bs + TWO_PI, bs)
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
        return src, wrap_angles(centre[src] + (shift if scalar else shift[src])), d[src], clean[src]
    sh = np.full(n, float(shift)) if scalar else np.asarray(shift, dtype=float)
    # merged echoes (footprint only), weighted by visible width
    groups, inv, size, g_src = _merge_groups(n, pj[mg], pk[mg], src, width)
    wsum = np.bincount(inv, width[src], len(groups))
    cb = np.bincount(inv, width[src] * centre[src], len(groups)) / wsum
    cd = np.bincount(inv, width[src] * d[src], len(groups)) / wsum
    return g_src, wrap_angles(cb + sh[g_src]), cd, clean[g_src] & (size == 1)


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
    ext = np.concatenate([m - TWO_PI, m, m + TWO_PI])
    ext_i = np.concatenate([order, order, order])
    s0 = np.searchsorted(ext, b - w, "left")
    s1 = np.searchsorted(ext, b + w, "right")
    cnt = np.minimum(s1 - s0, 3 * n)
    rows = np.repeat(np.arange(n), cnt)
    kk = ext_i[np.repeat(s0, cnt) + (np.arange(len(rows)) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
    g = np.abs(wrap_angles(b[kk] - b[rows])) - reach[rows] - reach[kk]
    sel = (kk != rows) & (g <= phi[rows]) & (d[kk] <= d[rows] + 2.0 * half_diag + 1e-9)
    j, k = rows[sel], kk[sel]
    key = np.unique(j * n + k)
    return key // n, key % n
