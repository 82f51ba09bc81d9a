"""Occlusion along a line: where obstacles (rule 4, :func:`sight_shadows`) and nearer reflectors
(rule 5, :func:`hidden_pieces`, :func:`occlude`) hide a reflector from a lidar moving on a line.

For two cylinders and no footprint the hidden set is solved in closed form; otherwise the line
is cut at the pair's critical points, sampled on a grid refined towards its ends, and every
change of the hidden state bisected to :data:`~reflectorcli.geometry.stretches.T_TOL` metres with
the very arithmetic of the point rule (:mod:`reflectorcli.geometry.visibility` has the details).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.angles import wrap_angles
from reflectorcli.geometry.pointrule import NEARER_TOL, angular_spans
from reflectorcli.geometry.shapes import CYLINDER, F, FLAT, LidarRule, Reflectors, Vec
from reflectorcli.geometry.stretches import T_TOL, Stretches, _frame, _half_line_ge0, _quad_ge0, subtract_stretches

__all__ = ["hidden_pieces", "occlude", "sight_shadows"]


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


def hidden_pieces(p0: Vec, u: Vec, refl: Reflectors, rule: LidarRule, pieces: Stretches,
                  *, hiders: Any = None, bucket: float = 0.5) -> Stretches:
    """Rule 5 along the line ``P0 + t u``: where a nearer reflector hides ``j`` within its pieces.

    ``pieces`` are candidate stretches of the targets (rules 1-4 already applied); the answer
    holds closed hidden intervals keyed by reflector (subtract them with
    :func:`subtract_stretches`). ``hiders`` restricts the reflectors that may stand in the way
    (default all).
    """
    pid, lo, hi = _hidden_raw(p0, u, refl, rule, pieces, hiders, bucket)
    return Stretches.make(pieces.refl[pid], lo, hi)


def _hidden_raw(p0: Vec, u: Vec, refl: Reflectors, rule: LidarRule, pieces: Stretches,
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


def _hider_pairs(p0: Vec, u: Vec, refl: Reflectors, rule: LidarRule, pieces: Stretches,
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


def _hidden_state(p0: Vec, u: Vec, refl: Reflectors, rule: LidarRule, j: NDArray[np.int64],
                  k: NDArray[np.int64], t: F) -> NDArray[np.bool_]:
    """Whether ``k`` hides ``j`` from ``L(t)`` (elementwise), with the point rule's arithmetic."""
    lx = float(p0[0]) + t * float(u[0])
    ly = float(p0[1]) + t * float(u[1])
    mj, hwj, dj, _ = angular_spans(lx, ly, refl.xy[j, 0], refl.xy[j, 1], refl.kind[j], refl.half[j], refl.facing[j])
    mk, hwk, dk, _ = angular_spans(lx, ly, refl.xy[k, 0], refl.xy[k, 1], refl.kind[k], refl.half[k], refl.facing[k])
    phi = rule.footprint_angle(dj) if rule.has_footprint else 0.0
    gap = np.abs(wrap_angles(mj - mk)) - hwj - hwk
    return np.asarray((gap <= phi) & (dk * dk <= dj * dj + NEARER_TOL), dtype=bool)


#: sample fractions of each piece between critical points: refined towards both ends
_FRACS = np.unique(np.concatenate([[0.0, 1.0], 0.5 ** np.arange(1, 9), 1.0 - 0.5 ** np.arange(1, 9),
                                   np.linspace(0, 1, 9)]))


def _hidden_numeric(p0: Vec, u: Vec, refl: Reflectors, rule: LidarRule, j: NDArray[np.int64],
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


def sight_shadows(p0: Vec, u: Vec, refl: Reflectors, pieces: Stretches,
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


def _quad_roots(a2: F, a1: F, a0: F) -> tuple[F, F]:
    """Real roots of ``a2 t^2 + a1 t + a0`` (NaN where there are none)."""
    disc = a1 * a1 - 4.0 * a2 * a0
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    qq = -0.5 * (a1 + np.where(a1 >= 0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        return qq / a2, a0 / qq


def _ends(p0: Vec, u: Vec, refl: Reflectors,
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
