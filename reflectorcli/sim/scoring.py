"""Scoring a run against the truth: per-leg counters and the per-step offsets.

Only the run loop sees this; the AGV's software never reads it. :class:`Scorer` takes the truth
and the estimate every step and keeps what the result needs; :meth:`Scorer.scan` scores each
scan's fix against the scan's truth labels (which reflector made each return): wrong
associations, false and biased returns, the fix's error, and on every ``PAPER_EVERY``-th fixed
scan the paper's two-reflector fix computed on the same detections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from reflectorcli.geometry.angles import wrap_angle
from reflectorcli.localize.localizer import Localizer, two_reflector_fix

from .agv.estimator import TrackFix
from .agv.scan import ScanOutcome, paper_pair
from .counters import LegCounters
from .mission import Road

__all__ = ["LegCounters", "Scorer", "PAPER_EVERY", "WRONG_RESET_M", "paper_pose", "matched", "outside_3sigma"]

#: every this many fixed scans, the paper's two-reflector fix is computed beside the full fix
PAPER_EVERY = 10
#: a reset or relocalization to a pose further than this from the truth is a wrong reset
WRONG_RESET_M = 0.1

_PI = math.pi


@dataclass
class Scorer:
    """Truth against estimate, every step: position error, and on a drive the offset, heading
    error and whether the vehicle is still on the road."""

    n_legs: int
    legs: list[LegCounters] = field(init=False)
    #: true cross-track offset, heading error and the on-straights flag of every driving step
    offsets: list[float] = field(default_factory=list)
    headings: list[float] = field(default_factory=list)
    straight: list[bool] = field(default_factory=list)
    #: index into :attr:`offsets` where each leg's driving samples begin
    leg_start: list[int] = field(default_factory=list)
    #: sum of squared |estimate - truth| over every step
    est2: float = 0.0
    steps: int = 0
    off_road: bool = False
    #: the AGV's full localizer (the paper's fix beside it) and the world's plan index (world
    #: reflector -> plan reflector, -1 none; None: not scored)
    localizer: Localizer | None = None
    plan_array: np.ndarray | None = None
    _paper_k: int = 0

    def __post_init__(self) -> None:
        self.legs = [LegCounters() for _ in range(self.n_legs)]

    def begin_leg(self, index: int) -> LegCounters:
        self.leg_start.append(len(self.offsets))
        return self.legs[index]

    def step(self, x: float, y: float, heading: float, est_x: float, est_y: float,
             road: Road | None, leg: LegCounters) -> float:
        """Score one step; ``road`` is the straight being driven (None while turning). Returns
        the true offset (NaN while turning)."""
        ex, ey = est_x - x, est_y - y
        self.est2 += ex * ex + ey * ey
        self.steps += 1
        if road is None:
            return math.nan
        dxa = x - road.ax
        dya = y - road.ay
        cx, cy = road.cx, road.cy
        along = dxa * cx + dya * cy
        off = -dxa * cy + dya * cx
        self.offsets.append(off)
        eh = heading - road.heading
        if eh > _PI or eh < -_PI:
            eh = wrap_angle(eh)
        self.headings.append(eh)
        self.straight.append(road.s_lo <= along <= road.s_hi)
        hw = road.half_width
        if off > hw or off < -hw:
            self.off_road = True
            leg.on_road = False
        return off

    @property
    def position_rms(self) -> float:
        return math.sqrt(self.est2 / self.steps) if self.steps else 0.0

    def scan(self, out: ScanOutcome, truth: np.ndarray, clean: np.ndarray | None, ranges: np.ndarray,
             bearings: np.ndarray, x: float, y: float, lidar_x: float, lidar_y: float, leg: LegCounters) -> None:
        """Score one scan's outcome against its truth labels (``truth``: world index per return,
        -1 false; ``clean``: unbiased returns), the true reference point ``(x, y)`` and lidar
        position."""
        fix = out.track
        if fix is None:
            return
        det, refl = matched(fix, len(truth))
        wrong, biased, used_b, n_false, used_false = _score_fix(
            truth, clean if clean is not None else _NO_B, det, refl,
            self.plan_array if self.plan_array is not None else _NO_I)
        if self.plan_array is not None:
            leg.wrong_associations += wrong
        leg.edge_returns += biased
        leg.edge_fixes += used_b
        leg.false_returns += n_false
        leg.false_used += used_false
        leg.false_rejected += n_false - used_false
        if fix.ok and self.localizer is not None:
            self._paper_k += 1
            if self._paper_k >= PAPER_EVERY:
                self._paper_k = 0
                ppose = paper_pose(self.localizer, fix, ranges, bearings)
                leg.paper_scans += 1
                if ppose is not None:
                    leg.paper_fixes += 1
                    leg.paper_err2 += (ppose[0] - lidar_x) ** 2 + (ppose[1] - lidar_y) ** 2
                    leg.full_err2 += (fix.x - lidar_x) ** 2 + (fix.y - lidar_y) ** 2
        dec = out.decision
        if dec.action == "reset" and math.hypot(dec.x - x, dec.y - y) > WRONG_RESET_M:
            leg.wrong_resets += 1
        if dec.action not in ("none", "lost"):
            fex = dec.x - x
            fey = dec.y - y
            e2 = fex * fex + fey * fey
            leg.fix_err2 += e2
            if e2 > leg.fix_err_max2:
                leg.fix_err_max2 = e2
            ref, cov_ref = out.ref, out.cov_ref
            if cov_ref is not None and ref is not None and outside_3sigma(ref[0] - x, ref[1] - y, cov_ref):
                leg.fix_outliers += 1


def matched(fix: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The detections a fix used and their reflectors, as arrays (empty for a refused fix, or one
    whose association does not cover the scan's ``n`` detections)."""
    if not fix.ok:
        return _NO_I, _NO_I
    if type(fix) is TrackFix:
        return fix.det_a, fix.refl_a
    assoc = np.asarray(fix.assoc, dtype=np.int64)
    if len(assoc) != n:
        return _NO_I, _NO_I
    det = np.flatnonzero(assoc >= 0)
    return det, assoc[det]


_NO_B = np.zeros(0, dtype=np.bool_)
_NO_I = np.zeros(0, dtype=np.int64)


@njit(cache=True, nogil=True)
def _score_fix(truth: np.ndarray, clean: np.ndarray, det: np.ndarray, refl: np.ndarray, plan: np.ndarray
               ) -> tuple[int, int, int, int, int]:
    """A fix against the truth, from its matches (detection ``det[t]`` on reflector ``refl[t]``;
    ``truth``: world index per detection, -1 false; ``plan``: world -> plan index, -1 none):
    whether it used a detection for a reflector other than the one that made it, the scan's
    biased returns, whether the fix used one, the false returns and how many the fix used
    (``clean`` empty: every return clean)."""
    wrong = 0
    used_b = 0
    used_false = 0
    n = plan.shape[0]
    for t in range(det.shape[0]):
        w = truth[det[t]]
        if w < 0:
            used_false += 1
        if w < 0 or w >= n or plan[w] != refl[t]:
            wrong = 1
        if clean.shape[0] and not clean[det[t]]:
            used_b = 1
    biased = 0
    for t in range(clean.shape[0]):
        if not clean[t]:
            biased += 1
    n_false = 0
    for t in range(truth.shape[0]):
        if truth[t] < 0:
            n_false += 1
    return wrong, biased, used_b, n_false, used_false


def outside_3sigma(ex: float, ey: float, cov: tuple[float, ...]) -> bool:
    """Whether the position error ``(ex, ey)`` lies outside the 3-sigma (99.7 %, 2 dof: 11.83)
    ellipse of the covariance ``cov`` (upper triangle ``(xx, xy, xh, yy, yh, hh)``)."""
    xx, xy, _xh, yy = cov[0], cov[1], cov[2], cov[3]
    det = xx * yy - xy * xy
    if det <= 0:
        return True
    return (ex * (yy * ex - xy * ey) + ey * (xx * ey - xy * ex)) / det > 11.83



def paper_pose(loc: Localizer, fix: Any, ranges: np.ndarray, bearings: np.ndarray
               ) -> tuple[float, float, float] | None:
    """The paper's two-reflector fix on the reflectors ``fix`` associated: the nearest ahead on
    the left (bearing in (0, 90) degrees) as A and on the right as B, as
    :meth:`Localizer.paper_fix` chooses them; plain floats for the fast fixes."""
    if type(fix) is not TrackFix:
        pf = loc.paper_fix(None, ranges, bearings, fix=fix)  # type: ignore[arg-type]
        return (pf.x, pf.y, pf.heading) if pf.ok else None
    pair = paper_pair(fix, ranges, bearings)
    if pair is None:
        return None
    (d1, a1, ia), (d2, b2, ib) = pair
    return two_reflector_fix(loc.xy[ia], loc.xy[ib], d1, a1, d2, b2)
