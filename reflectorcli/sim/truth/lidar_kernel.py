"""The simulated lidar's per-scan rule, compiled (numba): one call per scan.

:class:`~reflectorcli.sim.sensors.Lidar` prepares, per cell and sub-cell of the lidar's
position (cached), the candidates within reach, the reflectors one obstacle hides from the whole
sub-cell, the (reflector, obstacle piece) pairs that still need a ray test, and the pairs of
reflectors that may come within a footprint of each other (rule 5,
:func:`~reflectorcli.geometry.visibility.pairs_near`). This kernel then applies the visibility
rule of :mod:`reflectorcli.geometry.visibility` from one lidar pose, with what a real lidar
returns at rule 5's edges — the model of :func:`~reflectorcli.geometry.visibility.scan_echoes`
for equal cylinders:

* rules 1-4: range (and the full-hit reach), obstacles (Cyrus-Beck on each pair's convex
  piece: the ray must pass through the piece's interior), field of view;
* a reflector whose span a nearer one overlaps returns the centre of the largest part of its
  span outside the union of its nearer partners' spans, at its own range, when that part still
  holds a full beam (at least one angular step wide), else nothing;
* reflectors whose spans do not overlap but lie within one beam footprint (at the farther one's
  range) merge into one echo at their visible-width-weighted centre and range, named after the
  heaviest member (ties: the lowest index).

Every candidate stands in the way, seen or not (solid); only detectable ones return or merge.
Per scan this costs a few microseconds where the same rule in numpy calls cost 100-400 (about a
microsecond per call, eighty calls); ``tests/sim/test_lidar_kernel.py`` holds it to
:func:`~reflectorcli.geometry.visibility.scan_echoes` and
:func:`~reflectorcli.geometry.visibility.visibility_reasons` on random scenes.

Compiled once per machine and cached beside this file (``cache=True``); no fast-math, so the
results are IEEE arithmetic in the order written, the same bytes on every run.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["scan_rule", "returns", "kernels_cached"]

_EPS_T = 1e-9
_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True)
def _wrap(a: float) -> float:
    """Angle to [-pi, pi) (as :func:`reflectorcli.geometry.angles.wrap_angle`)."""
    if -_PI <= a < _PI:
        return a
    return (a + _PI) % _TWO_PI - _PI


@njit(cache=True, nogil=True)
def _blocked(x: float, y: float, qx: float, qy: float, planes: np.ndarray, p: int) -> bool:
    """Whether the ray from ``(x, y)`` (t = 0) to ``(qx, qy)`` (t = 1) passes through the interior
    of the convex piece ``planes[p]`` (half-planes ``n . p <= c``; padding rows ``(0, 0, c > 0)``
    always hold). Touching an edge or ending on the boundary does not block."""
    t0 = 0.0
    t1 = 1.0
    for s in range(planes.shape[1]):
        nx = planes[p, s, 0]
        ny = planes[p, s, 1]
        c = planes[p, s, 2]
        pn = nx * x + ny * y
        num = c - pn
        den = nx * qx + ny * qy - pn
        if -1e-15 < den < 1e-15:
            if num <= 1e-12:
                return False  # parallel and outside this side: the ray misses the piece
            continue
        tt = num / den
        if den < 0:
            if tt > t0:
                t0 = tt
        elif tt < t1:
            t1 = tt
        if t1 - t0 <= _EPS_T:
            return False
    return t1 - t0 > _EPS_T and t0 < 1.0 - _EPS_T and t1 > _EPS_T


@njit(cache=True, nogil=True)
def _prep(i: int, xs: np.ndarray, ys: np.ndarray, x: float, y: float, r2: np.ndarray, d: np.ndarray,
          b: np.ndarray, hw: np.ndarray, phi: np.ndarray, have: np.ndarray, radius: float, beam_width: float,
          divergence: float, fp: bool) -> None:
    """Range, bearing, half-width and footprint angle of candidate ``i``."""
    di = math.sqrt(r2[i])
    d[i] = di
    b[i] = math.atan2(ys[i] - y, xs[i] - x)
    hw[i] = math.asin(min(radius / max(di, radius), 1.0))
    if fp:
        phi[i] = (beam_width / di if di > 0 else math.inf) + divergence
    have[i] = True


@njit(cache=True, nogil=True)
def _find(label: np.ndarray, i: int) -> int:
    while label[i] != i:
        label[i] = label[label[i]]
        i = label[i]
    return i


#: false returns drawn at most per interference zone and scan (the caller reserves draws for them)
MAX_FALSE_PER_ZONE = 64


@njit(cache=True, nogil=True)
def scan_rule(xs: np.ndarray, ys: np.ndarray, x: float, y: float, heading: float, reach2: float, min2: float,
              pc: np.ndarray, planes: np.ndarray, pj: np.ndarray, pk: np.ndarray,
              radius: float, half_fov: float, beam_width: float, divergence: float, resolution: float,
              nearer_tol: float, u: np.ndarray, ui: int, miss_prob: float, zones: np.ndarray, false_min2: float,
              false_max2: float, max_range: float, e: np.ndarray, ei: int, range_noise: float,
              bearing_noise: float, src_out: np.ndarray, clean_out: np.ndarray) -> tuple[np.ndarray, bool, int, int]:
    """The readings of one scan: :func:`returns`, less the missed ones, plus false returns, plus noise.

    Uniform draws come from ``u[ui:]``: first one per return (missed when below ``miss_prob``;
    none drawn when ``miss_prob`` is 0), then per interference zone within ``max_range`` of the
    lidar (``zones`` rows ``x0, y0, x1, y1, rate``) one for its Poisson count of false returns
    this scan (by inversion, at most :data:`MAX_FALSE_PER_ZONE`) and two per false return for its
    place, uniform in the zone (kept when its squared range is within ``false_min2..false_max2``).
    Standard normal draws come from ``e[ei:]``: with ``m`` readings, ``e[ei + t]`` for the
    ``t``-th reading's range and ``e[ei + m + t]`` for its bearing. The caller reserves enough of
    both and then takes ``u_used`` uniform and ``2 m`` normal numbers.

    Returns ``(readings, edges, visible, u_used)``: ``readings`` (2, m) the ranges and bearings,
    ``visible`` the number of true returns before misses; per reading the source candidate (-1 for
    a false return: they come last, clean) and whether it is clean go to ``src_out[:m]`` and
    ``clean_out[:m]`` (the caller's buffers, at least ``len(xs)`` + the false returns' cap long:
    one array crosses back to Python per scan, not four).
    """
    src, rng, brg, cln, edges = returns(xs, ys, x, y, heading, reach2, min2, pc, planes, pj, pk, radius, half_fov,
                                        beam_width, divergence, resolution, nearer_tol)
    n_vis = src.shape[0]
    used = 0
    if miss_prob > 0.0:
        keep = np.empty(n_vis, np.bool_)
        cnt = 0
        for t in range(n_vis):
            keep[t] = u[ui + t] >= miss_prob
            if keep[t]:
                cnt += 1
        used = n_vis
        if cnt < n_vis:
            src, rng, brg, cln = src[keep], rng[keep], brg[keep], cln[keep]
    nz = zones.shape[0]
    if nz:
        fr = np.empty(nz * MAX_FALSE_PER_ZONE)
        fb = np.empty(nz * MAX_FALSE_PER_ZONE)
        nf = 0
        for z in range(nz):
            x0, y0, x1, y1, lam = zones[z, 0], zones[z, 1], zones[z, 2], zones[z, 3], zones[z, 4]
            gx = max(x0 - x, 0.0, x - x1)
            gy = max(y0 - y, 0.0, y - y1)
            if math.sqrt(gx * gx + gy * gy) > max_range:
                continue
            # a Poisson count by inversion from one uniform number (small rates, as per scan)
            q = u[ui + used]
            used += 1
            p = math.exp(-lam)
            k = 0
            cdf = p
            while q > cdf and k < MAX_FALSE_PER_ZONE:
                k += 1
                p *= lam / k
                cdf += p
            for _ in range(k):
                fx = x0 + (x1 - x0) * u[ui + used] - x
                fy = y0 + (y1 - y0) * u[ui + used + 1] - y
                used += 2
                d2 = fx * fx + fy * fy
                if false_min2 <= d2 <= false_max2:
                    fr[nf] = math.sqrt(d2)
                    fb[nf] = _wrap(math.atan2(fy, fx) - heading)
                    nf += 1
        if nf:
            m0 = src.shape[0]
            src2 = np.empty(m0 + nf, np.int64)
            rng2 = np.empty(m0 + nf)
            brg2 = np.empty(m0 + nf)
            cln2 = np.ones(m0 + nf, np.bool_)
            src2[:m0] = src
            rng2[:m0] = rng
            brg2[:m0] = brg
            cln2[:m0] = cln
            src2[m0:] = -1
            rng2[m0:] = fr[:nf]
            brg2[m0:] = fb[:nf]
            src, rng, brg, cln = src2, rng2, brg2, cln2
    m = src.shape[0]
    out = np.empty((2, m))
    for t in range(m):
        out[0, t] = rng[t] + range_noise * e[ei + t]
        out[1, t] = brg[t] + bearing_noise * e[ei + m + t]
        src_out[t] = src[t]
        clean_out[t] = cln[t]
    return out, edges, n_vis, used


@njit(cache=True, nogil=True)
def returns(xs: np.ndarray, ys: np.ndarray, x: float, y: float, heading: float, reach2: float, min2: float,
            pc: np.ndarray, planes: np.ndarray, pj: np.ndarray, pk: np.ndarray,
            radius: float, half_fov: float, beam_width: float, divergence: float, resolution: float,
            nearer_tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """The returns of one scan from the lidar at ``(x, y)`` with ``heading`` (no noise).

    ``xs, ys``: the candidates (reflector centres, equal cylinders of ``radius``); ``pc[i]``, ``planes[i]``: a candidate
    and a convex piece that may cut its ray; ``pj, pk``: pairs that may come within a footprint
    (both orders, sorted by ``pj``); ``half_fov`` >= pi for a full circle; ``min2 < 0`` when no candidate can be
    nearer than the minimum range.

    Returns ``(source, range, bearing, clean, edges)``: per return the candidate that names it,
    its range, its bearing in the lidar frame (heading removed, in [-pi, pi)), whether it is
    clean, and whether any return came from rule 5's edges (``clean`` all True otherwise).
    """
    n = xs.shape[0]
    ok = np.zeros(n, np.bool_)
    r2 = np.empty(n)
    d = np.empty(n)
    b = np.empty(n)
    hw = np.empty(n)
    phi = np.zeros(n)
    have = np.zeros(n, np.bool_)  # d, b, hw, phi computed (lazily: atan2 and asin are the cost)
    fp = beam_width > 0.0 or divergence > 0.0
    for i in range(n):
        ax = xs[i] - x
        ay = ys[i] - y
        d2 = ax * ax + ay * ay
        r2[i] = d2
        ok[i] = d2 <= reach2 and d2 >= min2
    for p in range(pc.shape[0]):
        ci = pc[p]
        if ok[ci] and _blocked(x, y, xs[ci], ys[ci], planes, p):
            ok[ci] = False
    for i in range(n):
        if ok[i]:
            _prep(i, xs, ys, x, y, r2, d, b, hw, phi, have, radius, beam_width, divergence, fp)
            if half_fov < _PI and abs(_wrap(b[i] - heading)) > half_fov:
                ok[i] = False
    # rule 5 on the listed pairs: j (visible so far) farther, k nearer, within a footprint
    m = pj.shape[0]
    hit = np.zeros(m, np.bool_)
    gap = np.empty(m)
    rel = np.empty(m)
    n_hit = 0
    for q in range(m):
        j = pj[q]
        k = pk[q]
        if not ok[j] or r2[k] > r2[j] + nearer_tol:
            continue
        if not have[k]:
            _prep(k, xs, ys, x, y, r2, d, b, hw, phi, have, radius, beam_width, divergence, fp)
        rk = b[k] - b[j]  # both in [-pi, pi]: one turn at most
        if rk >= _PI:
            rk -= _TWO_PI
        elif rk < -_PI:
            rk += _TWO_PI
        g = abs(rk) - hw[j] - hw[k]
        if g <= phi[j]:
            hit[q] = True
            gap[q] = g
            rel[q] = rk
            n_hit += 1
    if n_hit == 0:
        cnt = 0
        for i in range(n):
            if ok[i]:
                cnt += 1
        src = np.empty(cnt, np.int64)
        rng = np.empty(cnt)
        brg = np.empty(cnt)
        cnt = 0
        for i in range(n):
            if ok[i]:
                src[cnt] = i
                rng[cnt] = d[i]
                brg[cnt] = _wrap(b[i] - heading)
                cnt += 1
        return src, rng, brg, np.ones(cnt, np.bool_), False

    clean = ok.copy()
    alive = ok.copy()
    vis_lo = np.empty(n)
    vis_hi = np.empty(n)
    for i in range(n):
        vis_lo[i] = b[i] - hw[i]
        vis_hi[i] = b[i] + hw[i]
    # overlaps: per farther j, its span minus the union of its nearer partners' spans (the pairs
    # of one j are consecutive: pairs_near lists them sorted by j, then k)
    cut_a = np.empty(m)
    cut_b = np.empty(m)
    for q in range(m):
        if hit[q]:
            clean[pj[q]] = False
    q0 = 0
    while q0 < m:
        j = pj[q0]
        q1 = q0 + 1
        while q1 < m and pj[q1] == j:
            q1 += 1
        nc = 0
        for q in range(q0, q1):
            if hit[q] and gap[q] < 0.0:
                c = b[j] + rel[q]
                ca = c - hw[pk[q]]
                cb = c + hw[pk[q]]
                t = nc  # insertion by the cut's lower end (few cuts)
                while t > 0 and cut_a[t - 1] > ca:
                    cut_a[t] = cut_a[t - 1]
                    cut_b[t] = cut_b[t - 1]
                    t -= 1
                cut_a[t] = ca
                cut_b[t] = cb
                nc += 1
        q0 = q1
        if nc == 0:
            continue
        lo_j = b[j] - hw[j]
        hi_j = b[j] + hw[j]
        best_a = lo_j
        best_w = -1.0
        run = lo_j
        for t in range(nc):
            w = min(cut_a[t], hi_j) - run
            if w > best_w:
                best_w = w
                best_a = run
            if cut_b[t] > run:
                run = cut_b[t]
        w = hi_j - max(run, lo_j)
        if w >= best_w:  # the piece after the last cut (ties: the later piece)
            best_w = w
            best_a = max(run, lo_j)
        if best_w < resolution:
            alive[j] = False
        else:
            vis_lo[j] = best_a
            vis_hi[j] = best_a + best_w
    # merges: non-overlapping pairs within a footprint, both still returning
    label = np.arange(n)
    merged = False
    for q in range(m):
        if hit[q] and gap[q] >= 0.0 and alive[pj[q]] and alive[pk[q]]:
            ra = _find(label, pj[q])
            rb = _find(label, pk[q])
            if ra != rb:
                merged = True
                if ra < rb:
                    label[rb] = ra
                else:
                    label[ra] = rb
    cnt = 0
    for i in range(n):
        if alive[i] and (not merged or _find(label, i) == i):
            cnt += 1
    src = np.empty(cnt, np.int64)
    rng = np.empty(cnt)
    brg = np.empty(cnt)
    cln = np.empty(cnt, np.bool_)
    if not merged:
        cnt = 0
        for i in range(n):
            if alive[i]:
                src[cnt] = i
                rng[cnt] = d[i]
                brg[cnt] = _wrap(0.5 * (vis_lo[i] + vis_hi[i]) - heading)
                cln[cnt] = clean[i]
                cnt += 1
        return src, rng, brg, cln, True
    # groups in order of their lowest member (a root is its group's lowest index)
    slot = np.full(n, -1, np.int64)
    cnt = 0
    for i in range(n):
        if alive[i] and _find(label, i) == i:
            slot[i] = cnt
            cnt += 1
    wsum = np.zeros(cnt)
    woff = np.zeros(cnt)
    wd = np.zeros(cnt)
    size = np.zeros(cnt, np.int64)
    heavy = np.full(cnt, -1.0)
    first = np.empty(cnt)
    for i in range(n):
        if not alive[i]:
            continue
        g = slot[_find(label, i)]
        ctr = 0.5 * (vis_lo[i] + vis_hi[i])
        w = vis_hi[i] - vis_lo[i]
        if size[g] == 0:
            first[g] = ctr
        # centres near each other: offsets from the group's first member (no wrap trouble)
        woff[g] += w * _wrap(ctr - first[g])
        wsum[g] += w
        wd[g] += w * d[i]
        size[g] += 1
        if w > heavy[g]:
            heavy[g] = w
            src[g] = i
    for g in range(cnt):
        ws = max(wsum[g], 1e-300)
        rng[g] = wd[g] / ws
        brg[g] = _wrap(first[g] + woff[g] / ws - heading)
        cln[g] = size[g] == 1 and clean[src[g]]
    return src, rng, brg, cln, True


def kernels_cached() -> bool:
    """Whether numba's cache already holds the simulator's kernels (otherwise the first scan
    compiles them, 10–20 s on a 2-core machine, once). A hint for the command line; numba's own
    cache decides, and any doubt answers True (say nothing)."""
    try:
        import os

        # numba's dispatcher keeps its on-disk cache private (and untyped)
        return bool(os.path.exists(scan_rule._cache._cache_file._index_path))  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001 - numba's internals may move; the hint is not worth an error
        return True
