"""The scan handler: one lidar scan's readings, its fix, and what the AGV does with it.

Per scan (``1 / rate_hz`` seconds) the software gets the lidar's ranges and bearings (the truth
made them, :mod:`reflectorcli.sim.truth`; nothing else of it crosses over); the estimator propagates its covariance and fuses the compass; the tracking localizer
fixes the scan against the estimate (with ``localization.fix: paper`` the AGV then navigates on
the paper's two-reflector fix of the same association, and dead-reckons where that fix is
impossible); the mismatch handler decides on the fix's innovation (fuse, mismatch and slow down,
wait, reset) and the estimator takes the decision. On the return path, the first scans calibrate
on the move instead (:class:`MovingCalibration`). Scoring against the truth (wrong associations,
false and biased returns, the paper's fix beside the full one) is the run loop's
(:mod:`reflectorcli.sim.scoring`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from reflectorcli.geometry.angles import wrap_angle
from reflectorcli.localize.localizer import Localizer, two_reflector_fix

from .ekf import PoseEKF
from .estimator import Calibration, FixDecision, MismatchHandler, TrackFix, TrackingLocalizer
from .recovery import Recovery
from ..counters import LegCounters

__all__ = ["NavFix", "MovingCalibration", "ScanOutcome", "ScanHandler", "paper_pair", "paper_nav_fix",
           "reference_pose"]


@dataclass(slots=True)
class ScanOutcome:
    """What one scan did: the estimate before the fix, the decision, and the fix itself."""

    prior: tuple[float, float, float]
    decision: FixDecision
    #: the fix navigated on (the localizer's, or the paper's two-reflector fix of it)
    fix: Any
    events: str
    #: the localizer's own fix of the scan (None while calibrating on the move)
    track: Any = None
    #: the navigated fix as the reference point's pose and covariance (None without one)
    ref: tuple[float, float, float] | None = None
    cov_ref: tuple[float, ...] | None = None

    @property
    def fix_pose(self) -> tuple[float, float, float] | None:
        """The fix taken into the estimate (reference point), None when none was."""
        d = self.decision
        return (d.x, d.y, d.heading) if d.action in ("blend", "reset") else None


class NavFix:
    """A fix the AGV navigates on that is not the localizer's own: the paper's two-reflector fix
    (lidar pose, its 3 x 3 covariance)."""

    __slots__ = ("x", "y", "heading", "std_m", "cov")
    ok = True
    reason = ""

    def __init__(self, pose: tuple[float, float, float], cov: np.ndarray) -> None:
        self.x, self.y, self.heading = pose
        self.cov = cov
        self.std_m = float(math.sqrt(max(float(np.linalg.eigvalsh(cov[:2, :2])[-1]), 0.0)))


class _NoFix:
    ok = False
    std_m = math.nan
    reason = "the paper's fix needs a reflector ahead on each side"


_NO_FIX = _NoFix()


def reference_pose(fix: Any, mount_x: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """A lidar-pose fix as the reference point's pose, and its covariance carried over, as the
    upper triangle ``(xx, xy, xh, yy, yh, hh)`` (plain floats: this runs every scan)."""
    c, s = math.cos(fix.heading), math.sin(fix.heading)
    if type(fix) is TrackFix:
        a, b, cc, d, e, f = fix.cov_upper
    else:
        m = fix.cov
        a, b, cc, d, e, f = (float(m[0, 0]), float(m[0, 1]), float(m[0, 2]), float(m[1, 1]), float(m[1, 2]),
                             float(m[2, 2]))
    # ref = lidar - mount (cos h, sin h): J = [[1, 0, ms], [0, 1, -mc], [0, 0, 1]]
    ms, mc = mount_x * s, -mount_x * c
    xh = cc + ms * f
    yh = e + mc * f
    xx = a + 2 * ms * cc + ms * ms * f
    yy = d + 2 * mc * e + mc * mc * f
    xy = b + ms * e + mc * cc + ms * mc * f
    return (fix.x - mount_x * c, fix.y - mount_x * s, fix.heading), (xx, xy, xh, yy, yh, f)


class MovingCalibration:
    """The return-path calibration: at slow speed, while the estimate is in the start node's
    cell, each scan is fixed against the node's corner reflectors only; once ``scans`` fixes used
    every corner, the estimate moves by their mean difference from it (the estimate is smooth
    between scans, so the differences average, not the poses, which move)."""

    def __init__(self, corner_localizer: Localizer | None, corners: int, node: tuple[float, float], half_cell: float,
                 scans: int, mount_x: float) -> None:
        self.loc = corner_localizer
        self.corners = corners
        self.node = node
        self.half_cell = half_cell
        self.scans = scans
        self.mount_x = mount_x
        self.diffs: list[tuple[float, float, float]] = []
        self.covs: list[tuple[float, ...]] = []
        self.tried = 0
        self.entered = False
        self.seen = 0
        self.result: Calibration | None = None
        self.speed = 0.0
        self.distance = 0.0

    @property
    def active(self) -> bool:
        return self.result is None

    def scan(self, est: PoseEKF, ranges: np.ndarray, bearings: np.ndarray, speed: float) -> bool:
        """One scan while calibrating; True when the calibration has just finished."""
        xe, ye, he = est.x, est.y, est.heading
        in_cell = max(abs(xe - self.node[0]), abs(ye - self.node[1])) <= self.half_cell
        self.entered |= in_cell
        if in_cell:
            self.tried += 1
        if self.loc is not None and in_cell:
            m = self.mount_x
            f = self.loc.locate((xe + m * math.cos(he), ye + m * math.sin(he), he), ranges, bearings)
            n_used = len(np.unique(f.used)) if f.ok else 0
            self.seen = max(self.seen, n_used)
            if f.ok and n_used == self.corners:
                pose, cov = reference_pose(f, m)
                self.diffs.append((pose[0] - xe, pose[1] - ye, wrap_angle(pose[2] - he)))
                self.covs.append(cov)
                self.speed = max(self.speed, speed)
        if len(self.diffs) >= self.scans or (self.entered and not in_cell):
            n = len(self.diffs)
            if n:
                d = np.mean(np.array(self.diffs), axis=0)
                pose = (xe + float(d[0]), ye + float(d[1]), he + float(d[2]))
                # the mean of n fixes: the covariance of their sum over n squared
                est.reset(pose, tuple(float(v) for v in np.sum(np.array(self.covs), axis=0) / (n * n)))
                self.result = Calibration(True, pose[0], pose[1], pose[2], self.tried, n, "", self.seen, self.corners)
            else:
                self.result = Calibration(False, xe, ye, he, self.tried, 0,
                                          f"left the node's cell without a fix on all {self.corners} corner "
                                          f"reflectors (at most {self.seen})", self.seen, self.corners)
            return True
        return False


class ScanHandler:
    """Scans, fixes and decisions, with their counts into the current leg's counters."""

    def __init__(self, localizer: Localizer, tracker: TrackingLocalizer, handler: MismatchHandler, *,
                 mount_x: float, record: bool, paper: bool = False) -> None:
        self.localizer = localizer
        self.tracker = tracker
        self.handler = handler
        self.mount_x = mount_x
        self.record = record
        self.paper = paper
        #: a fix whose heading innovation is beyond 99.9 % of its expected spread (1 dof) and beyond
        #: 0.2 degrees is not fused (a full fix's heading is good to a few hundredths of a degree)
        self.gate_nis = 10.83
        self.gate_heading = math.radians(0.2)
        #: the return path's calibration on the move, while it runs
        self.moving: MovingCalibration | None = None
        #: the lost-pose logic (None: the paper's path as it is)
        self.recovery: Recovery | None = None

    @property
    def slow(self) -> bool:
        """The AGV drives slowly (after a mismatch until it has reset; while calibrating on the move)."""
        return self.handler.slow or (self.moving is not None and self.moving.active)

    def handle(self, ranges: np.ndarray, bearings: np.ndarray, speed: float, est: PoseEKF,
               lc: LegCounters) -> ScanOutcome:
        """One scan's readings (``ranges``, ``bearings``) at the wheels' ``speed``: the fix, the
        decision and what the estimator takes from it; the software's counts into ``lc``."""
        mx = self.mount_x
        est.cycle()
        xe, ye, he = est.x, est.y, est.heading
        prior = (xe, ye, he)
        lc.scans += 1
        moving = self.moving
        if moving is not None and moving.active:
            done = moving.scan(est, ranges, bearings, speed)
            lc.no_fix += 1
            events = ("scan;calibrating" + (";calibrated" if done else "")) if self.record else ""
            return ScanOutcome(prior, FixDecision("none"), None, events)
        tracker = self.tracker
        guarded = tracker.guarded
        fix = tracker.locate((xe + mx * math.cos(he), ye + mx * math.sin(he), he), ranges, bearings)
        lc.edge_guarded += tracker.guarded - guarded
        nav: Any = fix
        if self.paper and fix.ok:
            nav = paper_nav_fix(self.localizer, fix, ranges, bearings) or _NO_FIX
            if not nav.ok:
                lc.paper_unavailable += 1
        d2 = None
        ref: tuple[float, float, float] | None = None
        cov_ref = None
        if nav.ok:
            ref, cov_ref = reference_pose(nav, mx)
            d2 = est.innovation(ref, cov_ref)
        dec = self.handler.decide(nav, prior, speed, d2)
        events = "scan" if self.record else ""
        action = dec.action
        rec = self.recovery
        if rec is not None and rec.enabled:
            verdict = rec.confirm(ranges, bearings, est, ref) if action == "reset" and ref is not None else ""
            if verdict == "lost":
                action = dec.action = "lost"
            elif verdict == "outlier":
                # the global localizer puts it where the estimate is: the fixes were wrong, go on
                action = dec.action = "none"
                self.handler.slow = False
                self.handler._pending = None
                lc.resets_refused += 1
                if self.record:
                    events += ";reset_refused"
            elif rec.scan(len(ranges), action != "none" or (nav is not fix and fix.ok)):
                # (navigating on the paper's fix: a scan where only it is impossible is not refused)
                action = dec.action = "lost"
            if action == "lost":
                lc.lost_events += 1
                self.handler.slow = False
                self.handler._pending = None
                if self.record:
                    events += ";lost"
                return ScanOutcome(prior, dec, nav, events, fix, ref, cov_ref)
        if action == "none":
            lc.no_fix += 1
            if self.record:
                events += ";no_fix"
        else:
            lc.fixes += 1
            if action == "blend":
                if est.heading_nis <= self.gate_nis or abs(est.heading_innovation) <= self.gate_heading:
                    est.fuse()  # the innovation just tested
                else:  # a heading inconsistent with the estimate (a paper fix's outlier): not fused
                    lc.fixes_gated += 1
                    if self.record:
                        events += ";gated"
            elif action == "reset":
                est.reset(ref, cov_ref)  # type: ignore[arg-type]
                lc.recalibrations += 1
                if self.record:
                    events += ";recalibration"
            elif action == "mismatch":
                lc.mismatch_events += 1
                lc.slowdowns += 1
                if self.record:
                    events += ";mismatch;slowdown"
        return ScanOutcome(prior, dec, nav, events, fix, ref, cov_ref)


def paper_pair(fix: TrackFix, ranges: np.ndarray, bearings: np.ndarray
                ) -> tuple[tuple[float, float, int], tuple[float, float, int]] | None:
    half = 0.5 * math.pi
    best_l = best_r = None
    for det, refl in zip(fix.detections, fix.reflectors):
        r, b = float(ranges[det]), float(bearings[det])
        if 0.0 < b < half:
            if best_l is None or r < best_l[0]:
                best_l = (r, b, refl)
        elif -half < b < 0.0:
            if best_r is None or r < best_r[0]:
                best_r = (r, b, refl)
    if best_l is None or best_r is None:
        return None
    return best_l, best_r


def paper_nav_fix(loc: Localizer, fix: Any, ranges: np.ndarray, bearings: np.ndarray) -> NavFix | None:
    """The paper's two-reflector fix to navigate on, with its covariance: the range and bearing
    noise carried through the formulas (numerical Jacobian, four more evaluations); None where
    the fix is impossible (no associated reflector ahead on one side)."""
    if type(fix) is TrackFix:
        pair = paper_pair(fix, ranges, bearings)
        if pair is None:
            return None
        (d1, a1, ia), (d2, b2, ib) = pair
    else:
        pf = loc.paper_fix(None, ranges, bearings, fix=fix)  # type: ignore[arg-type]
        if not pf.ok:
            return None
        return NavFix((pf.x, pf.y, pf.heading), pf.cov if np.all(np.isfinite(pf.cov)) else np.diag([1e-4, 1e-4, 1e-5]))
    A, B = loc.xy[ia], loc.xy[ib]
    x0 = np.array(two_reflector_fix(A, B, d1, a1, d2, b2))
    args = [d1, a1, d2, b2]
    sig = [loc.range_std, loc.bearing_std, loc.range_std, loc.bearing_std]
    J = np.empty((3, 4))
    for k in range(4):
        h = 1e-6
        p = list(args)
        p[k] += h
        xk = np.array(two_reflector_fix(A, B, *p))
        dk = xk - x0
        dk[2] = wrap_angle(dk[2])
        J[:, k] = dk / h
    cov = (J * np.square(sig)) @ J.T
    return NavFix((float(x0[0]), float(x0[1]), float(x0[2])), cov)
