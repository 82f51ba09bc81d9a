"""The AGV's own position estimate: calibration, dead reckoning, lidar fixes, mismatch handling.

This is the software side of the method (METHOD.md sections 2 and 3). It sees only sensor
readings: odometer increments, compass and gyro, lidar detections. Dead reckoning integrates the
odometer along the heading, which follows the gyro and is pulled towards the compass with a time
constant. Each lidar scan gives a fix (:class:`~reflectorcli.localize.Localizer`); a fix that
agrees with dead reckoning is blended in; one that disagrees by more than the mismatch threshold
is a *mismatch event*: the AGV slows down, and once at low speed takes two fixes that agree with
each other and resets dead reckoning to the fix (a *recalibration*). Through coverage gaps (no
fix) it carries on by dead reckoning.

The per-step dead-reckoning update is inlined in :mod:`reflectorcli.sim.runner` for speed; this
module holds the per-scan logic and the calibration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..localize import Fix, Localizer

__all__ = ["Calibration", "calibrate", "FixDecision", "MismatchHandler", "TrackingLocalizer", "wrap"]


def wrap(a: float) -> float:
    """Angle in [-pi, pi).

    >>> round(wrap(3 * math.pi / 2), 6)
    -1.570796
    """
    return (a + math.pi) % (2 * math.pi) - math.pi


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


def calibrate(localizer: Localizer, prior: tuple[float, float, float], mount_x: float,
              take_scan: Callable[[], tuple[np.ndarray, np.ndarray]], scans: int) -> Calibration:
    """Average ``scans`` fixes taken standing on the start node; reference-point pose.

    ``prior`` is the node's pose (reference point) the AGV believes it stands at; ``take_scan``
    returns one scan's (ranges, bearings). Without any fix the prior is kept (``ok`` False).
    """
    px, py, ph = prior
    lprior = (px + mount_x * math.cos(ph), py + mount_x * math.sin(ph), ph)
    xs: list[float] = []
    ys: list[float] = []
    hs: list[float] = []
    reason = ""
    for _ in range(scans):
        r, b = take_scan()
        f = localizer.locate(lprior, r, b)
        if f.ok:
            xs.append(f.x - mount_x * math.cos(f.heading))
            ys.append(f.y - mount_x * math.sin(f.heading))
            hs.append(f.heading)
        else:
            reason = f.reason
    if not xs:
        return Calibration(False, px, py, ph, scans, 0, reason or "no fix")
    h = math.atan2(sum(math.sin(a) for a in hs), sum(math.cos(a) for a in hs))
    return Calibration(True, sum(xs) / len(xs), sum(ys) / len(ys), h, scans, len(xs))


@dataclass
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
    """The comparison of lidar fixes with dead reckoning, and the slow-down / reset cycle."""

    def __init__(self, *, threshold: float, slow_speed: float, max_fix_std: float, mount_x: float) -> None:
        self.threshold = threshold
        self.slow_speed = slow_speed
        self.max_fix_std = max_fix_std
        self.mount_x = mount_x
        self.slow = False
        self._pending: tuple[float, float] | None = None
        self.mismatch_events = 0
        self.slowdowns = 0
        self.recalibrations = 0

    def decide(self, fix: Fix, est: tuple[float, float, float], speed: float) -> FixDecision:
        """Judge ``fix`` (lidar pose) against the estimate ``est`` (reference point) at ``speed``."""
        if not fix.ok or not (fix.std_m <= self.max_fix_std):
            return FixDecision("none")
        m = self.mount_x
        fx = fix.x - m * math.cos(fix.heading)
        fy = fix.y - m * math.sin(fix.heading)
        dx, dy = fx - est[0], fy - est[1]
        d = math.hypot(dx, dy)
        out = FixDecision("blend", fx, fy, fix.heading, d)
        if d > self.threshold and not self.slow:
            self.mismatch_events += 1
            self.slowdowns += 1
            self.slow = True
            self._pending = None
            out.action = "mismatch"
            return out
        if self.slow:
            if speed > self.slow_speed + 0.02:
                out.action = "wait"
                return out
            # at low speed: two fixes that agree with each other before trusting them
            if self._pending is not None and math.hypot(dx - self._pending[0], dy - self._pending[1]) \
                    <= 0.5 * self.threshold:
                self.slow = False
                self._pending = None
                self.recalibrations += 1
                out.action = "reset"
                return out
            self._pending = (dx, dy)
            out.action = "wait"
        return out


class TrackingLocalizer:
    """Per-scan fixes while tracking, falling back to the full :class:`Localizer` on any doubt.

    While the AGV tracks its position the dead-reckoned prior is good to millimetres, so each
    detection's reflector is simply the nearest one to where the prior puts it, within a tight
    gate. On the nearest ``k`` detections this gives a closed-form weighted rigid fit (2-D
    Procrustes) with its information matrix: one vectorised pass, a few dozen microseconds, where
    the full localizer's coarse-to-fine association with a rigid-distance vote costs about a
    millisecond. Whenever the simple answer could be wrong — fewer than three matches, two
    detections on one reflector, a residual beyond ``residual_sigma`` (a false return near a
    reflector), or no match at all after a gap — the scan goes to the full localizer, which
    refuses rather than guesses. Counts of both paths are kept (:attr:`fast`, :attr:`full`).
    """

    def __init__(self, full: Localizer, *, k: int = 16, gate_m: float | None = None,
                 residual_sigma: float = 4.0) -> None:
        self.full = full
        self.k = int(k)
        self.gate = float(gate_m) if gate_m is not None else min(0.15, 0.2 * full.spacing)
        self.res2 = residual_sigma**2
        self.sr2 = full.range_std**2
        self.sb2 = full.bearing_std**2
        self.max_range = full.max_range
        self.xy = full.xy
        self.tree = full.tree
        self.fast = 0
        self.full_calls = 0

    def locate(self, prior: tuple[float, float, float], ranges: np.ndarray, bearings: np.ndarray) -> Fix:
        """Same contract as :meth:`Localizer.locate` (lidar pose prior, ranges, bearings)."""
        fix = self._fast(prior, ranges, bearings)
        if fix is None:
            self.full_calls += 1
            return self.full.locate(prior, ranges, bearings)
        self.fast += 1
        return fix

    def _fast(self, prior: tuple[float, float, float], r: np.ndarray, b: np.ndarray) -> Fix | None:
        n = len(r)
        if n < 3 or self.tree is None:
            return None
        if n > self.k:
            sel = np.argpartition(r, self.k - 1)[: self.k]
            rs, bs = r[sel], b[sel]
        else:
            sel = None
            rs, bs = r, b
        x0, y0, h0 = prior
        px = rs * np.cos(bs)
        py = rs * np.sin(bs)
        ch, sh = math.cos(h0), math.sin(h0)
        mxy = np.empty((len(rs), 2))
        mxy[:, 0] = x0 + ch * px - sh * py
        mxy[:, 1] = y0 + sh * px + ch * py
        d, idx = self.tree.query(mxy, distance_upper_bound=self.gate)
        m = d < self.gate
        nm = int(m.sum())
        if nm < 3:
            return None
        if nm < len(m):
            px, py, rs, idx = px[m], py[m], rs[m], idx[m]
        srt = np.sort(idx)
        if (srt[1:] == srt[:-1]).any():
            return None  # two detections on one reflector: let the full localizer sort it out
        q = self.xy[idx]
        qx, qy = q[:, 0], q[:, 1]
        w = 1.0 / (self.sr2 + rs * rs * self.sb2)
        W = float(w.sum())
        wpx, wpy = w * px, w * py
        pcx, pcy = float(wpx.sum()) / W, float(wpy.sum()) / W
        qcx, qcy = float(w @ qx) / W, float(w @ qy) / W
        # cross terms of the centred, weighted point sets
        sxx = float(wpx @ qx) - W * pcx * qcx
        syy = float(wpy @ qy) - W * pcy * qcy
        sxy = float(wpx @ qy) - W * pcx * qcy
        syx = float(wpy @ qx) - W * pcy * qcx
        th = math.atan2(sxy - syx, sxx + syy)
        ct, st = math.cos(th), math.sin(th)
        tx = qcx - (ct * pcx - st * pcy)
        ty = qcy - (st * pcx + ct * pcy)
        ux = ct * px - st * py
        uy = st * px + ct * py
        ex = ux + tx - qx
        ey = uy + ty - qy
        z = (ex * ex + ey * ey) * w
        if float(z.max()) > self.res2:
            return None
        # information matrix of (tx, ty, theta) for isotropic detection noise of variance 1/w
        a = -float(w @ uy)
        c = float(w @ ux)
        e = float(w @ (ux * ux + uy * uy))
        det_t = W * (W * e - c * c) - a * a * W
        if det_t <= 0:
            return None
        # closed-form inverse of [[W, 0, a], [0, W, c], [a, c, e]]
        i00 = (W * e - c * c) / det_t
        i01 = (a * c) / det_t
        i02 = -(a * W) / det_t
        i11 = (W * e - a * a) / det_t
        i12 = -(c * W) / det_t
        i22 = (W * W) / det_t
        cov = np.array([[i00, i01, i02], [i01, i11, i12], [i02, i12, i22]])
        tr = i00 + i11
        lam = 0.5 * tr + math.sqrt(max(0.25 * tr * tr - (i00 * i11 - i01 * i01), 0.0))
        assoc = np.full(n, -1, dtype=np.int64)
        if sel is None:
            if nm < len(m):
                assoc[np.flatnonzero(m)] = idx
            else:
                assoc[:] = idx
        else:
            assoc[sel[m] if nm < len(m) else sel] = idx
        return Fix(True, tx, ty, (th + math.pi) % (2 * math.pi) - math.pi, cov, math.sqrt(max(lam, 0.0)),
                   idx.astype(np.int64), n - nm, "", assoc, float(z.sum()), 2 * nm - 3)
