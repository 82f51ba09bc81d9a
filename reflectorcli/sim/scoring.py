"""Scoring a run against the truth: per-leg counters and the per-step offsets.

Only the simulator sees this; the AGV's software never reads it. :class:`Scorer` takes the truth and the estimate every step and keeps what the result needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from reflectorcli.geometry.angles import wrap_angle

from .mission import Road

__all__ = ["LegCounters", "Scorer"]

_PI = math.pi


@dataclass(slots=True)
class LegCounters:
    """What happened in one leg (scans, fixes, events) and how it ended."""

    turns: int = 0
    fixes: int = 0
    scans: int = 0
    no_fix: int = 0
    false_returns: int = 0
    false_rejected: int = 0
    false_used: int = 0
    mismatch_events: int = 0
    slowdowns: int = 0
    recalibrations: int = 0
    kalman_rejected: int = 0
    #: sum of squared errors of the used fixes (reference point, against the truth), and the largest
    fix_err2: float = 0.0
    fix_err_max2: float = 0.0
    #: the paper's two-reflector fix beside the full fix (every few fixed scans)
    paper_scans: int = 0
    paper_fixes: int = 0
    paper_err2: float = 0.0
    full_err2: float = 0.0
    #: navigating on the paper's fix: scans with a full fix where the paper's fix was impossible
    paper_unavailable: int = 0
    #: agreeing fixes not fused: their innovation in pose and heading was beyond the 99.9 % gate
    fixes_gated: int = 0
    #: scans whose fix used a wrong reflector (truth from the world: reflectorcli.sim.world)
    wrong_associations: int = 0
    #: biased returns the lidar gave (rule 5's edges: a partly hidden reflector, a merged echo),
    #: and the fixes that used one
    edge_returns: int = 0
    edge_fixes: int = 0
    #: fixes taken whose error against the truth lies outside their own 3-sigma ellipse (99.7 %)
    fix_outliers: int = 0
    distance: float = 0.0
    time: float = 0.0
    final_error: float = math.nan
    reached: bool = False
    on_road: bool = True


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
