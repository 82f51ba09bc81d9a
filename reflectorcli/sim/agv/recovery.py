"""The AGV's recovery when its pose may be lost (issue 20): it confirms a reset or stops.

- A **reset** of dead reckoning (the paper's mismatch path: slow down, two agreeing fixes at low
  speed) is accepted only when the global localizer confirms the fix: asked for the poses that
  explain the scan within what the estimate's uncertainty (3 sigma) and a credible slip
  (``localization.max_slip_m``) allow of the estimate (plus :data:`CONFIRM_TOL_M`), it answers
  one pose, within :data:`CONFIRM_TOL_M` of the fix. Otherwise the AGV is **lost**. (Without a global localizer
  the refix consistency at slow speed is the confirmation, as in the paper.)
- ``localization.lost_after_refused`` consecutive scans whose fix is refused (three returns or
  more and no usable fix) make it lost too, and so does an announced kidnap (power-on, manual
  mode, e-stop: the software is told its pose is unknown).
- Lost, the AGV stops and localizes globally from standing scans (no prior): one answer that
  every standing scan agrees on resets the estimate (a relocalization); an ambiguous answer, or
  none, is a **safe stop**, with the reason and the look-alike poses. It never guesses.

The global localizer is the software's own, built from its map (the plan); the run loop passes
it in (``None``: no global localizer; a lost AGV then stops). ``localization.relocalize: false``
keeps the paper's path as it was (no confirmation, never lost).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .ekf import PoseEKF

__all__ = ["CONFIRM_TOL_M", "GlobalLocalizing", "Recovery", "Relocalization"]

#: a confirmed fix: the global answer within this of it (position) ...
CONFIRM_TOL_M = 0.1
#: ... and of its heading
CONFIRM_TOL_RAD = math.radians(3.0)
#: standing scans agree when each is within this of their mean
AGREE_TOL_M = 0.1


class GlobalLocalizing(Protocol):
    """What the recovery needs of the global localizer (``reflectorcli.localize.GlobalLocalizer``)."""

    def localize(self, ranges_m: np.ndarray, bearings_rad: np.ndarray, *, miss_prob: float = 0.0,
                 near: tuple[float, float, float] | None = None, radius_m: float | None = None,
                 heading_tol_rad: float | None = None, **kw: Any) -> Any: ...


@dataclass
class Relocalization:
    """The answer of a standing global localization."""

    ok: bool
    #: the reference point's pose (ok)
    pose: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    cov: tuple[float, ...] = ()
    reason: str = ""
    #: look-alike lidar poses (x, y, heading rad), best first
    alike: list[tuple[float, float, float]] = field(default_factory=list)


class Recovery:
    """The software's lost-pose logic: reset confirmation, refused-scan count, relocalization."""

    def __init__(self, glob: GlobalLocalizing | None, *, enabled: bool, max_slip: float, lost_after: int,
                 mount_x: float, miss_prob: float, clean: Any = None) -> None:
        self.glob = glob
        #: the software's full localizer with the edge filter (cleans a scan of biased echoes)
        self.clean = clean
        self.enabled = enabled
        self.max_slip = max_slip
        self.lost_after = lost_after
        self.mount_x = mount_x
        self.miss_prob = miss_prob
        self.refused = 0
        #: why the AGV counted itself lost last ("" while not lost)
        self.reason = ""

    def confirm(self, ranges: np.ndarray, bearings: np.ndarray, est: PoseEKF,
                fix: tuple[float, float, float]) -> str:
        """Whether a reset to ``fix`` (reference point) is confirmed by the global localizer within
        the estimate's uncertainty and a credible slip: ``"accept"``; ``"outlier"`` when its one
        answer is where the estimate already is (the fix was wrong, not the estimate: no reset,
        and the AGV is not lost); ``"lost"`` otherwise (with :attr:`reason`)."""
        if not self.enabled or self.glob is None:
            return "accept"  # without a global localizer the paper's refix consistency is the confirmation
        std = est.std()
        # the region: the estimate's 3 sigma, a credible slip, and the confirmation's own tolerance
        pos = 3.0 * math.hypot(float(std[0]), float(std[1])) + self.max_slip + CONFIRM_TOL_M
        head = 3.0 * float(std[2]) + math.radians(10.0)
        m = self.mount_x
        x, y, h = est.x, est.y, est.heading
        res = self._global(ranges, bearings, near=(x + m * math.cos(h), y + m * math.sin(h), h), radius_m=pos,
                           heading_tol_rad=head)
        if not res.ok:
            self.reason = f"reset refused: {res.reason or 'no answer'} within {pos:.2f} m of the estimate"
            return "lost"
        gx, gy, gh = (float(v) for v in res.pose)
        fx, fy = fix[0] + m * math.cos(fix[2]), fix[1] + m * math.sin(fix[2])
        if math.hypot(gx - fx, gy - fy) <= CONFIRM_TOL_M and abs(math.remainder(gh - fix[2], 2 * math.pi)) <= CONFIRM_TOL_RAD:
            return "accept"
        ex, ey = x + m * math.cos(h), y + m * math.sin(h)
        if math.hypot(gx - ex, gy - ey) <= CONFIRM_TOL_M:
            self.refused = 0
            return "outlier"
        self.reason = "reset refused: the global answer is neither the fix nor the estimate"
        return "lost"

    def _global(self, r: np.ndarray, b: np.ndarray, **kw: Any) -> Any:
        """The global localizer's answer on a scan; when it finds no pose that explains the whole
        scan, the scan is cleaned of what the software's edge
        filter leaves out at that pose (rule 5's biased echoes, which it counts as unexplained)
        and asked again: the answer, ambiguous or not, is then on the clean detections."""
        assert self.glob is not None
        res = self.glob.localize(r, b, miss_prob=self.miss_prob, **kw)
        if res.ok or res.reason != "no_match" or self.clean is None or not getattr(res, "hypotheses", None):
            return res
        f = self.clean.locate(res.hypotheses[0].pose, r, b)
        if not f.ok:
            return res
        assoc = np.asarray(f.assoc, dtype=np.int64)
        det = np.flatnonzero(assoc >= 0)
        if len(assoc) != len(r) or len(det) < 3 or len(det) == len(r):
            return res
        return self.glob.localize(np.ascontiguousarray(r[det]), np.ascontiguousarray(b[det]),
                                  miss_prob=self.miss_prob, **kw)

    def scan(self, n_returns: int, fixed: bool) -> bool:
        """Count one scan (``fixed``: its fix was used); True when the AGV is now lost."""
        if not self.enabled:
            return False
        if fixed or n_returns < 3:
            self.refused = 0 if fixed else self.refused
            return False
        self.refused += 1
        if self.refused >= self.lost_after:
            self.reason = f"{self.refused} consecutive scans refused"
            return True
        return False

    def relocalize(self, scans: list[tuple[np.ndarray, np.ndarray]]) -> Relocalization:
        """Localize globally from standing scans (no prior)."""
        self.refused = 0
        if self.glob is None:
            return Relocalization(False, reason="no global localizer")
        poses: list[tuple[float, float, float]] = []
        covs: list[np.ndarray] = []
        first_bad: Any = None
        for r, b in scans:
            res = self._global(r, b)
            if res.ok:
                poses.append(tuple(float(v) for v in res.pose))  # type: ignore[arg-type]
                covs.append(np.asarray(res.cov, dtype=float))
            elif first_bad is None or (res.reason == "ambiguous" and first_bad.reason != "ambiguous"):
                first_bad = res
        if first_bad is not None and first_bad.reason == "ambiguous":
            return Relocalization(False, reason="ambiguous", alike=[tuple(float(v) for v in a)  # type: ignore[misc]
                                                                   for a in (first_bad.alike or [])])
        if not poses:
            return Relocalization(False, reason=(first_bad.reason if first_bad is not None else None) or "no_match")
        xs = np.array([p[0] for p in poses])
        ys = np.array([p[1] for p in poses])
        hs = np.array([p[2] for p in poses])
        mx, my = float(xs.mean()), float(ys.mean())
        mh = math.atan2(float(np.sin(hs).mean()), float(np.cos(hs).mean()))
        if np.any(np.hypot(xs - mx, ys - my) > AGREE_TOL_M):
            return Relocalization(False, reason="ambiguous", alike=poses)
        m = self.mount_x
        c = np.mean(covs, axis=0) / len(covs) if covs else np.diag([1e-4, 1e-4, 1e-5])
        # lidar pose -> reference point (the covariance carried over roughly: position and heading)
        ms, mc = m * math.sin(mh), -m * math.cos(mh)
        xx = float(c[0, 0] + ms * ms * c[2, 2])
        yy = float(c[1, 1] + mc * mc * c[2, 2])
        cov = (xx, float(c[0, 1]), float(c[0, 2] + ms * c[2, 2]), yy, float(c[1, 2] + mc * c[2, 2]), float(c[2, 2]))
        return Relocalization(True, (mx - m * math.cos(mh), my - m * math.sin(mh), mh), cov)
