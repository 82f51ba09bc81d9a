"""The AGV's own position estimate around its filter: calibration, lidar fixes, mismatch handling.

This is the software side of the method (METHOD.md sections 2 and 3). It sees only sensor
readings: odometer increments, compass and gyro, lidar detections. The estimate itself (dead
reckoning with the biases and odometer scale it learns from the fixes) is the extended Kalman
filter of :mod:`reflectorcli.sim.ekf`. Each lidar scan gives a fix
(:class:`~reflectorcli.localize.Localizer`, or the fast :class:`TrackingLocalizer`); a fix that
agrees with the estimate is fused; one that disagrees by more than the mismatch threshold (and
beyond the estimate's own uncertainty) is a *mismatch event*: the AGV slows down, and once at low
speed a fix that agrees with the previous one resets the pose to it (a *recalibration*). Through
coverage gaps (no fix) it carries on by dead reckoning. :func:`calibrate` is the calibration on a
node's four corner reflectors.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numba import njit

from reflectorcli.geometry.angles import wrap_angle
from reflectorcli.localize.localizer import Fix, Localizer



class SensingModel(Protocol):
    """The software's own sensing model: the visibility rule over the plan and the mapped
    obstacles (the runner builds it with the lidar class of the truth, on the plan, without noise)."""

    rule: Any
    radius: float
    sub: float

    def _lookup(self, x: float, y: float) -> Any: ...

    def _pairs(self, cell: Any, x: float, y: float) -> tuple[np.ndarray, np.ndarray]: ...

__all__ = ["Calibration", "calibrate", "make_corner_localizer", "FixDecision", "MismatchHandler", "TrackFix",
           "TrackingLocalizer", "EdgeGuard"]


@dataclass(frozen=True)
class Calibration:
    """The start pose the AGV settles on at its calibration node."""

    ok: bool
    x: float
    y: float
    heading: float
    scans: int
    fixes: int
    reason: str = ""
    #: how many of the node's corner reflectors the calibration fixes used (all four when ok)
    corners_seen: int = 0
    corners: int = 0


def calibrate(localizer: Localizer, prior: tuple[float, float, float], mount_x: float,
              take_scan: Callable[[], tuple[np.ndarray, np.ndarray]], scans: int,
              corners: np.ndarray | None = None, corner_localizer: Localizer | None = None) -> Calibration:
    """Calibrate standing on the start node, from the node's own corner reflectors (METHOD.md 2).

    ``prior`` is the node's pose (reference point) the AGV believes it stands at; ``take_scan``
    returns one scan's (ranges, bearings); ``corners`` are the indices (into the localizer's
    reflectors) of the node's corner reflectors; ``corner_localizer`` may pass a localizer over
    just those (see :func:`corner_localizer`), built once. Each scan is fixed against those reflectors
    only; the fixes that used every corner are averaged. Without such a fix the scans are fixed
    against the whole layout instead (``ok`` False, with the reason), and without any fix the
    prior is kept.
    """
    px, py, ph = prior
    lprior = (px + mount_x * math.cos(ph), py + mount_x * math.sin(ph), ph)
    corner_idx = np.asarray(corners if corners is not None else [], dtype=np.int64)
    own = corner_localizer
    if own is None and len(corner_idx) >= 2:
        own = make_corner_localizer(localizer, corner_idx)
    readings = [take_scan() for _ in range(scans)]
    xs: list[float] = []
    ys: list[float] = []
    hs: list[float] = []
    seen = 0
    reason = ""
    if own is not None:
        # one batched call: the calibration is the largest fixed cost of a short run
        for f in own.locate_many([lprior] * len(readings), readings):
            n_used = len(np.unique(f.used)) if f.ok else 0
            seen = max(seen, n_used)
            if f.ok and n_used == len(corner_idx):
                xs.append(f.x - mount_x * math.cos(f.heading))
                ys.append(f.y - mount_x * math.sin(f.heading))
                hs.append(f.heading)
            elif not f.ok:
                reason = f.reason
        if not xs:
            reason = (f"no scan fixed on all {len(corner_idx)} corner reflectors of the node (at most {seen})"
                      + (f"; {reason}" if reason else ""))
    else:
        reason = "the node's corner reflectors are not in the layout"
    ok = bool(xs)
    if not xs:  # fall back on the whole layout, so the run can still start
        for r, b in readings:
            f = localizer.locate(lprior, r, b)
            if f.ok:
                xs.append(f.x - mount_x * math.cos(f.heading))
                ys.append(f.y - mount_x * math.sin(f.heading))
                hs.append(f.heading)
    if not xs:
        return Calibration(False, px, py, ph, scans, 0, reason or "no fix", seen, len(corner_idx))
    h = math.atan2(sum(math.sin(a) for a in hs), sum(math.cos(a) for a in hs))
    return Calibration(ok, sum(xs) / len(xs), sum(ys) / len(ys), h, scans, len(xs), "" if ok else reason,
                       seen, len(corner_idx))


def make_corner_localizer(localizer: Localizer, corners: np.ndarray) -> Localizer:
    """A localizer over a calibration node's corner reflectors only (the paper's calibration)."""
    return Localizer(localizer.xy[np.asarray(corners, dtype=np.int64)], range_std_m=localizer.range_std,
                     bearing_std_rad=localizer.bearing_std, max_range_m=localizer.max_range,
                     prior_position_gate_m=0.1)


@dataclass(slots=True)
class FixDecision:
    """What the AGV does with one scan's fix."""

    #: "none" (no usable fix), "blend", "mismatch" (slow down), "wait" (slow, confirming), "reset"
    action: str
    #: the fix as a reference-point pose
    x: float = math.nan
    y: float = math.nan
    heading: float = math.nan
    #: distance between the fix and dead reckoning
    disagreement: float = math.nan


class MismatchHandler:
    """The comparison of lidar fixes with dead reckoning, and the slow-down / reset cycle (its
    decisions are counted by the scan handler into the run's counters, not here)."""

    def __init__(self, *, threshold: float, slow_speed: float, max_fix_std: float, mount_x: float,
                 gate_chi2: float | None = None) -> None:
        self.threshold = threshold
        #: with an estimator that knows its uncertainty: a disagreement beyond the threshold is a
        #: mismatch only when the innovation's squared Mahalanobis distance exceeds this too
        self.gate_chi2 = gate_chi2
        self.slow_speed = slow_speed
        self.max_fix_std = max_fix_std
        self.mount_x = mount_x
        self.slow = False
        self._pending: tuple[float, float] | None = None

    def decide(self, fix: Fix | TrackFix, est: tuple[float, float, float], speed: float,
               mahalanobis2: float | None = None) -> FixDecision:
        """Judge ``fix`` (lidar pose) against the estimate ``est`` (reference point) at ``speed``;
        ``mahalanobis2`` is the squared Mahalanobis distance of the fix's position innovation."""
        if not fix.ok or not (fix.std_m <= self.max_fix_std):
            return FixDecision("none")
        m = self.mount_x
        fx = fix.x - m * math.cos(fix.heading)
        fy = fix.y - m * math.sin(fix.heading)
        dx, dy = fx - est[0], fy - est[1]
        d = math.hypot(dx, dy)
        out = FixDecision("blend", fx, fy, fix.heading, d)
        beyond = d > self.threshold and (self.gate_chi2 is None or mahalanobis2 is None
                                         or mahalanobis2 > self.gate_chi2)
        if beyond and not self.slow:
            self.slow = True
            self._pending = None
            out.action = "mismatch"
            return out
        if self.slow:
            if speed > self.slow_speed + 0.02:
                # still braking: keep the latest disagreement, so that the first fix at low speed
                # can confirm it before the growing dead-reckoning error outruns the association
                self._pending = (dx, dy)
                out.action = "wait"
                return out
            # at low speed: two fixes that agree with each other before trusting them
            if self._pending is not None and math.hypot(dx - self._pending[0], dy - self._pending[1]) \
                    <= 0.5 * self.threshold:
                self.slow = False
                self._pending = None
                out.action = "reset"
                return out
            self._pending = (dx, dy)
            out.action = "wait"
        return out


_NO_I = np.zeros(0, dtype=np.int64)
_NO_F = np.zeros(0)


class EdgeGuard:
    """The software's prediction of rule 5's edges, from its map and its estimate.

    A real lidar returns a biased centre for a reflector that a nearer one partly hides, and one
    merged echo for two within a beam footprint of each other (the simulator's lidar does both,
    :mod:`reflectorcli.sim.lidar_kernel`). The AGV knows its map and, while tracking, its pose to
    millimetres, so it can predict those edges with the same sensing rule: a match to reflector
    ``j`` is left out of the fast fix when, seen from the prior pose, a nearer reflector comes
    within one beam footprint of ``j`` in angle (rule 5: ``j`` partly hidden), or a farther one
    does without overlapping it (one merged echo), the footprint widened by ``margin`` metres for
    the estimate's own error. The partners tested are the map's pairs that may meet from the
    lidar's 0.25 m sub-cell (:func:`~reflectorcli.geometry.visibility.pairs_near`, both ways,
    cached per sub-cell of the plan ``predictor``'s cells). With fewer than three matches left the
    scan goes to the full localizer, which refuses rather than guesses.
    """

    def __init__(self, predictor: SensingModel, margin: float) -> None:
        self.lidar = predictor
        rule = predictor.rule
        self.beam_width = rule.beam_width + margin
        self.divergence = rule.divergence
        self.radius = predictor.radius
        self._csr: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def partners(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For the lidar at ``(x, y)``: the plan cell's candidates (sorted indices, x, y) and each
        one's partners as CSR (``indptr``, cell-local ``partners``), cached per sub-cell."""
        lid = self.lidar
        s = lid.sub
        key = (math.floor(x / s), math.floor(y / s))
        got = self._csr.get(key)
        if got is None:
            cell = lid._lookup(x, y)
            pj, pk = lid._pairs(cell, x, y)
            n = len(cell.cand)
            code = np.unique(np.concatenate([pj * n + pk, pk * n + pj]))
            a, b = code // n, code % n
            got = self._csr[key] = (cell.cand, cell.xs, cell.ys, np.searchsorted(a, np.arange(n + 1)).astype(np.int64),
                                    np.ascontiguousarray(b))
        return got


class TrackingLocalizer:
    """Per-scan fixes while tracking, falling back to the full :class:`Localizer` on any doubt.

    While the AGV tracks its position the dead-reckoned prior is good to millimetres, so each
    detection's reflector is simply the one where the prior puts it, within a tight gate: a
    lookup in a grid of cells (``2 x gate`` wide) that lists, for each cell, the reflectors whose
    gate disc overlaps it. On the nearest ``k`` detections this gives a closed-form weighted rigid
    fit (2-D Procrustes) with its information matrix: a few dozen array operations, where the full
    localizer's coarse-to-fine association with a rigid-distance vote costs about a millisecond.
    Whenever the simple answer could be wrong — fewer than three matches, two detections on one
    reflector, a residual beyond ``residual_sigma`` (a false return near a reflector), no match
    after a gap — the scan goes to the full localizer, which refuses rather than guesses. Counts
    of both paths are kept (:attr:`fast`, :attr:`full_calls`).
    """

    def __init__(self, full: Localizer, *, k: int = 12, gate_m: float | None = None,
                 residual_sigma: float = 4.0, grid: _GateGrid | None = None, guard: EdgeGuard | None = None) -> None:
        self.full = full
        self.k = int(k)
        self.gate = float(gate_m) if gate_m is not None else min(0.1, 0.2 * full.spacing)
        self.res2 = residual_sigma**2
        self.sr2 = full.range_std**2
        self.sb2 = full.bearing_std**2
        self.xy = full.xy
        self.fast = 0
        self.full_calls = 0
        #: the edge guard (None: every match may be used), and the matches it left out
        self.guard = guard
        self.guarded = 0
        self._grid = grid if grid is not None and grid.gate2 == self.gate**2 else _GateGrid(self.xy, self.gate)
        # the compiled fit's output buffers (read out as plain floats and lists every fix)
        self._out = np.empty(12)
        self._det = np.empty(self.k, dtype=np.int64)
        self._refl = np.empty(self.k, dtype=np.int64)

    def fresh(self) -> TrackingLocalizer:
        """The same localizer with its counters at zero (the gate grid is shared, not rebuilt)."""
        return TrackingLocalizer(self.full, k=self.k, gate_m=self.gate, residual_sigma=math.sqrt(self.res2),
                                 grid=self._grid, guard=self.guard)

    def locate(self, prior: tuple[float, float, float], ranges: np.ndarray, bearings: np.ndarray
               ) -> Fix | TrackFix:
        """Same contract as :meth:`Localizer.locate` (lidar pose prior, ranges, bearings)."""
        fix = self._fast(prior, ranges, bearings) if self._grid.ok else None
        if fix is None:
            self.full_calls += 1
            return self.full.locate(prior, ranges, bearings)
        self.fast += 1
        return fix

    def _fast(self, prior: tuple[float, float, float], r: np.ndarray, b: np.ndarray) -> TrackFix | None:
        n = len(r)
        if n < 3:
            return None
        g = self._grid
        out, det, refl = self._out, self._det, self._refl
        guard = self.guard
        if guard is not None:
            s = guard.lidar.sub
            got = guard._csr.get((math.floor(prior[0] / s), math.floor(prior[1] / s)))
            cand, cxs, cys, indptr, partners = got if got is not None else guard.partners(prior[0], prior[1])
            bw, dv, rad = guard.beam_width, guard.divergence, guard.radius
        else:
            cand, cxs, cys, indptr, partners, bw, dv, rad = _NO_I, _NO_F, _NO_F, _NO_I, _NO_I, 0.0, 0.0, 0.0
        nm = _track_fit(r, b, self.k, prior[0], prior[1], prior[2], g.slot0, g.slot1, g.xs_a, g.ys_a, g.x0, g.y0,
                        1.0 / g.c, g.nx, g.ny, g.gate2, g.two, self.sr2, self.sb2, self.res2, guard is not None, cand,
                        cxs, cys, indptr, partners, rad, bw, dv, out, det, refl)
        if nm < 3:
            return None
        tx, ty, th, i00, i01, i02, i11, i12, i22, lam, chi2, dropped = out.tolist()
        self.guarded += int(dropped)
        return TrackFix(tx, ty, wrap_angle(th), (i00, i01, i02, i11, i12, i22), math.sqrt(max(lam, 0.0)),
                        refl[:nm].copy(), det[:nm].copy(), n, chi2)


@njit(cache=True, nogil=True)
def _nearest(r: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` smallest of ``r`` in ascending order, ties by index (what a stable
    argsort's first ``k`` are), by insertion into a sorted list of ``k``: no full sort."""
    idx = np.empty(k, np.int64)
    val = np.empty(k)
    m = 0
    for i in range(r.shape[0]):
        v = r[i]
        if m == k and v >= val[k - 1]:
            continue
        t = m if m < k else k - 1
        while t > 0 and val[t - 1] > v:
            if t < k:
                val[t] = val[t - 1]
                idx[t] = idx[t - 1]
            t -= 1
        val[t] = v
        idx[t] = i
        if m < k:
            m += 1
    return idx[:m]


@njit(cache=True, nogil=True)
def _edge_suspect(c: int, x: float, y: float, cand: np.ndarray, cxs: np.ndarray, cys: np.ndarray,
                  indptr: np.ndarray, partners: np.ndarray, radius: float, beam_width: float,
                  divergence: float) -> bool:
    """Whether reflector ``c``'s echo seen from ``(x, y)`` is biased by rule 5's edges: a nearer
    partner within one footprint (at ``c``'s range) in angle, or a farther one within its own
    footprint without overlapping ``c`` (a merge). A reflector that is not a candidate of the
    lidar's cell should not be seen at all: suspect too."""
    lo, hi = 0, cand.shape[0]
    while lo < hi:  # cand is sorted
        mid = (lo + hi) // 2
        if cand[mid] < c:
            lo = mid + 1
        else:
            hi = mid
    if lo >= cand.shape[0] or cand[lo] != c:
        return True
    i = lo
    ax = cxs[i] - x
    ay = cys[i] - y
    dj2 = ax * ax + ay * ay
    dj = math.sqrt(dj2)
    if dj <= radius:
        return True
    bj = math.atan2(ay, ax)
    hj = math.asin(radius / dj)
    phj = beam_width / dj + divergence
    for t in range(indptr[i], indptr[i + 1]):
        k = partners[t]
        kx = cxs[k] - x
        ky = cys[k] - y
        dk2 = kx * kx + ky * ky
        dk = math.sqrt(dk2)
        if dk <= radius:
            return True
        # cheap rejection first: the angle between the two is beyond any bound that could hit
        # (asin(u) <= 1.6 u for u <= 0.9; beyond that, test exactly)
        phk = beam_width / dk + divergence
        u = radius / dk
        if u <= 0.9:
            bound = hj + 1.6 * u + max(phj, phk)
            if bound < 1.5:
                dot = ax * kx + ay * ky
                cross = ax * ky - ay * kx
                if dot <= 0.0 or cross * cross > (math.sin(bound) * dj * dk) ** 2:
                    continue
        g = math.atan2(ky, kx) - bj
        if g >= math.pi:
            g -= 2.0 * math.pi
        elif g < -math.pi:
            g += 2.0 * math.pi
        g = abs(g) - hj - math.asin(u)
        if dk2 <= dj2 + 1e-12:  # nearer: hides part of c, or merges with it
            if g <= phj:
                return True
        elif 0.0 <= g <= phk:  # farther, not overlapping: a merge
            return True
    return False


@njit(cache=True, nogil=True)
def _track_fit(r: np.ndarray, b: np.ndarray, k: int, x0: float, y0: float, h0: float, slot0: np.ndarray,
               slot1: np.ndarray, xs: np.ndarray, ys: np.ndarray, gx0: float, gy0: float, inv: float, nx: int,
               ny: int, gate2: float, two: bool, sr2: float, sb2: float, res2: float, guard: bool, cand: np.ndarray,
               cxs: np.ndarray, cys: np.ndarray, indptr: np.ndarray, partners: np.ndarray, radius: float,
               beam_width: float, divergence: float, out: np.ndarray, det: np.ndarray, refl: np.ndarray) -> int:
    """The fast fix of :class:`TrackingLocalizer`, compiled: on the nearest ``k`` detections,
    each matched to the reflector within the gate of where the prior puts it (the gate grid's
    slots), a closed-form weighted rigid fit (2-D Procrustes) and its information matrix.

    With ``guard``, a match to reflector ``c`` is left out when :func:`_edge_suspect` says its echo
    is biased (:class:`EdgeGuard`: ``cand``, ``cxs``, ``cys`` the plan cell's candidates, their
    partners as CSR, the reflectors' ``radius`` and the widened footprint). Writes ``out = (tx, ty, theta, cov upper triangle (6), largest position
    eigenvalue, chi2, matches left out by the guard)`` and the matched detections and reflectors
    into ``det``, ``refl``; returns how many matched,
    or 0 when the simple answer could be wrong (fewer than three, two detections on one
    reflector, a residual beyond ``res2``, a singular fit): the full localizer then decides.
    """
    n = r.shape[0]
    sel = _nearest(r, k) if n > k else np.arange(n)
    out[11] = 0.0
    ch, sh = math.cos(h0), math.sin(h0)
    W = Spx = Spy = Sqx = Sqy = Sxx = Syy = Sxy = Syx = Srr = 0.0
    used = np.empty((sel.shape[0], 5))
    nm = 0
    for p in sel:
        rr = r[p]
        bb = b[p]
        px = rr * math.cos(bb)
        py = rr * math.sin(bb)
        mx = x0 + ch * px - sh * py
        my = y0 + sh * px + ch * py
        ix = (mx - gx0) * inv
        iy = (my - gy0) * inv
        if not (0.0 <= ix < nx and 0.0 <= iy < ny):
            continue
        key = int(ix) * ny + int(iy)
        c = slot0[key]
        if c < 0:
            continue
        qx = xs[c]
        qy = ys[c]
        ddx = qx - mx
        ddy = qy - my
        d2 = ddx * ddx + ddy * ddy
        if two:
            c1 = slot1[key]
            if c1 >= 0:
                ddx = xs[c1] - mx
                ddy = ys[c1] - my
                d21 = ddx * ddx + ddy * ddy
                if d21 < d2:
                    c, qx, qy, d2 = c1, xs[c1], ys[c1], d21
        if d2 > gate2:
            continue
        if guard and _edge_suspect(c, x0, y0, cand, cxs, cys, indptr, partners, radius, beam_width, divergence):
            out[11] += 1.0  # a biased echo by the map: left out
            continue
        for t in range(nm):
            if refl[t] == c:
                return 0  # two detections on one reflector: let the full localizer sort it out
        w = 1.0 / (sr2 + sb2 * rr * rr)
        W += w
        wpx = w * px
        wpy = w * py
        Spx += wpx
        Spy += wpy
        Sqx += w * qx
        Sqy += w * qy
        Sxx += wpx * qx
        Syy += wpy * qy
        Sxy += wpx * qy
        Syx += wpy * qx
        Srr += w * rr * rr
        used[nm, 0], used[nm, 1], used[nm, 2], used[nm, 3], used[nm, 4] = px, py, qx, qy, w
        det[nm] = p
        refl[nm] = c
        nm += 1
    if nm < 3:
        return 0
    pcx, pcy, qcx, qcy = Spx / W, Spy / W, Sqx / W, Sqy / W
    th = math.atan2((Sxy - W * pcx * qcy) - (Syx - W * pcy * qcx), (Sxx - W * pcx * qcx) + (Syy - W * pcy * qcy))
    ct, st = math.cos(th), math.sin(th)
    tx = qcx - (ct * pcx - st * pcy)
    ty = qcy - (st * pcx + ct * pcy)
    chi2 = 0.0
    for t in range(nm):
        px, py, qx, qy, w = used[t, 0], used[t, 1], used[t, 2], used[t, 3], used[t, 4]
        ex = ct * px - st * py + tx - qx
        ey = st * px + ct * py + ty - qy
        z = (ex * ex + ey * ey) * w
        if z > res2:
            return 0  # a detection that does not fit: a false return near a reflector?
        chi2 += z
    # information matrix of (tx, ty, theta) for isotropic detection noise of variance 1/w;
    # sums of the rotated points follow from the sums of the unrotated ones
    a = -(st * Spx + ct * Spy)
    c_ = ct * Spx - st * Spy
    e = Srr
    det_t = W * (W * e - c_ * c_) - a * a * W
    if det_t <= 0:
        return 0
    i00 = (W * e - c_ * c_) / det_t
    i01 = (a * c_) / det_t
    i02 = -(a * W) / det_t
    i11 = (W * e - a * a) / det_t
    i12 = -(c_ * W) / det_t
    i22 = (W * W) / det_t
    tr = i00 + i11
    lam = 0.5 * tr + math.sqrt(max(0.25 * tr * tr - (i00 * i11 - i01 * i01), 0.0))
    out[0], out[1], out[2], out[3], out[4], out[5] = tx, ty, th, i00, i01, i02
    out[6], out[7], out[8], out[9], out[10] = i11, i12, i22, lam, chi2
    return nm


class TrackFix:
    """A fix from :class:`TrackingLocalizer`'s fast path: the attributes of
    :class:`~reflectorcli.localize.Fix`, with the arrays (``cov``, ``used``, ``assoc``) built only
    when asked for (most scans never need them, and building them costs more than the fit)."""

    __slots__ = ("x", "y", "heading", "std_m", "chi2", "dof", "rejected", "_c", "_refl", "_det", "_n", "det_a",
                 "refl_a")
    ok = True
    reason = ""

    def __init__(self, x: float, y: float, heading: float, c: tuple[float, ...], std_m: float,
                 refl_a: np.ndarray, det_a: np.ndarray, n: int, chi2: float) -> None:
        self.x, self.y, self.heading, self.std_m, self.chi2 = x, y, heading, std_m, chi2
        self._c, self._n = c, n
        #: the matched detections and reflectors as arrays (what compiled scoring reads); the
        #: lists are made when first asked for
        self.det_a, self.refl_a = det_a, refl_a
        self._det: list[int] | None = None
        self._refl: list[int] | None = None
        self.dof = 2 * len(refl_a) - 3
        self.rejected = n - len(refl_a)

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.heading)

    @property
    def detections(self) -> list[int]:
        """Index of each matched detection in the scan (same order as :attr:`reflectors`); not a copy."""
        if self._det is None:
            self._det = self.det_a.tolist()
        return self._det

    @property
    def reflectors(self) -> list[int]:
        """Reflector index of each matched detection; not a copy."""
        if self._refl is None:
            self._refl = self.refl_a.tolist()
        return self._refl

    @property
    def cov(self) -> np.ndarray:
        a, b, c, d, e, f = self._c
        return np.array([[a, b, c], [b, d, e], [c, e, f]])

    @property
    def used(self) -> np.ndarray:
        return self.refl_a.copy()

    @property
    def assoc(self) -> np.ndarray:
        out = np.full(self._n, -1, dtype=np.int64)
        out[self.det_a] = self.refl_a
        return out

    @property
    def cov_upper(self) -> tuple[float, ...]:
        """The covariance's upper triangle ``(xx, xy, xh, yy, yh, hh)`` as plain floats."""
        return self._c

    def var_along(self, ux: float, uy: float) -> float:
        """Variance of the position along the unit vector ``(ux, uy)``."""
        a, b, _c, d, _e, _f = self._c
        return a * ux * ux + 2 * b * ux * uy + d * uy * uy

    @property
    def var_heading(self) -> float:
        return self._c[5]


class _GateGrid:
    """Reflectors by cell of a square grid ``2 x gate`` wide: each cell lists (up to two) the
    reflectors whose gate disc overlaps it, so matching a point is one array lookup."""

    MAX_CELLS = 40_000_000

    def __init__(self, xy: np.ndarray, gate: float) -> None:
        self.gate2 = gate * gate
        self.ok = len(xy) >= 3
        if not self.ok:
            return
        c = self.c = 2.0 * gate
        self.x0 = float(xy[:, 0].min()) - 2 * c
        self.y0 = float(xy[:, 1].min()) - 2 * c
        nx = int((xy[:, 0].max() - self.x0) / c) + 3
        ny = int((xy[:, 1].max() - self.y0) / c) + 3
        if nx * ny > self.MAX_CELLS:
            self.ok = False
            return
        self.nx, self.ny = nx, ny
        slot0 = np.full(nx * ny, -1, dtype=np.int64)
        slot1 = np.full(nx * ny, -1, dtype=np.int64)
        ids = np.arange(len(xy))
        keys = []
        for dx in (-gate, gate):
            for dy in (-gate, gate):
                ix = ((xy[:, 0] + dx - self.x0) / c).astype(np.int64)
                iy = ((xy[:, 1] + dy - self.y0) / c).astype(np.int64)
                keys.append(ix * ny + iy)
        k = np.concatenate(keys)
        v = np.tile(ids, 4)
        kv = np.unique(np.stack([k, v], axis=1), axis=0)
        first = np.ones(len(kv), dtype=bool)
        first[1:] = kv[1:, 0] != kv[:-1, 0]
        slot0[kv[first, 0]] = kv[first, 1]
        rest = kv[~first]
        second = np.ones(len(rest), dtype=bool)
        second[1:] = rest[1:, 0] != rest[:-1, 0]
        slot1[rest[second, 0]] = rest[second, 1]
        if (~second).any():
            self.ok = False  # three reflectors within a gate of one spot: too dense for this grid
            return
        self.two = bool((slot1 >= 0).any())
        self.slot0, self.slot1, self.xy = slot0, slot1, xy
        #: the coordinates as contiguous columns (what the compiled fit reads)
        self.xs_a = np.ascontiguousarray(xy[:, 0])
        self.ys_a = np.ascontiguousarray(xy[:, 1])
