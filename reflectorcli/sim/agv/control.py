"""Road-centring corrections: the paper's limit scheme and its optimised scheme (Kalman + PID).

Both turn the lateral offset from the road centre (metres, left of the travel direction
positive) into a heading correction (radians, counter-clockwise positive) that is added to the
road's direction; the vehicle's heading loop then steers to it. They run once per lidar scan.

* :class:`LimitScheme` (METHOD.md section 4): ``correction = -gain x offset`` (1 degree per 0.1 m
  by default), towards the centre, capped. Once the correction has brought the vehicle back
  (the offset is within ``release`` of the centre, or has crossed it) the angle is set back to
  0 degrees, and no correction is made while the offset stays within the ``deadband``; beyond it
  correction starts again. This hysteresis is what stops the S-shaped path inertia would cause.
* :class:`OffsetKalman` filters the lidar's offset and heading error (state ``[e, psi]``),
  predicting with the dead-reckoned motion between scans and rejecting measurements whose
  innovation is beyond ``gate_sigma`` standard deviations (sunlight, reflections).
* :class:`PidScheme` (METHOD.md section 5): the discrete PID on the filtered offset,
  ``e(k) = 0 - offset(k)``, ``u(k) = Kp e(k) + Ki sum e(n) + Kd (e(k) - e(k-1))``,
  ``correction (deg) = u(k) x unit deflection (deg per m)``, with an output limit and
  anti-windup by conditional integration (an error is not added to the sum while the output is
  saturated in the direction of that error).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

from reflectorcli.geometry.angles import wrap_angle

if TYPE_CHECKING:  # pragma: no cover
    from reflectorcli.model.schema import MissionFile
    from ..mission import Road

__all__ = ["LimitScheme", "PidScheme", "OffsetKalman", "KalmanUpdate", "RoadController"]

_PI = math.pi
#: distance from the end of a straight at which the vehicle counts as stopped on the node
STOP_TOL = 0.002
#: slowest approach speed near a node, so that the last millimetres do not take forever
CREEP = 0.03


class LimitScheme:
    """The paper's limit scheme with its ±deadband hysteresis.

    Parameters
    ----------
    gain_deg_per_m : correction in degrees per metre of offset (10: 1 degree per 0.1 m).
    deadband_m : no correction starts while ``|offset|`` stays within this, once the angle was reset.
    release_m : the angle is set back to 0 when ``|offset|`` falls within this, or the offset crosses 0.
    max_deflection_deg : cap of the correction angle.

    >>> s = LimitScheme(10.0, 0.03, 0.005, 15.0)
    >>> round(math.degrees(s.update(0.02)), 6)      # inside the band at the start: no correction
    0.0
    >>> round(math.degrees(s.update(0.05)), 6)      # beyond: 1 degree per 0.1 m, towards the centre
    -0.5
    >>> round(math.degrees(s.update(0.02)), 6)      # correcting: keeps on until back at the centre
    -0.2
    >>> round(math.degrees(s.update(0.004)), 6), s.active   # back: angle set to 0, band holds again
    (0.0, False)
    """

    def __init__(self, gain_deg_per_m: float, deadband_m: float, release_m: float, max_deflection_deg: float) -> None:
        self.gain = math.radians(gain_deg_per_m)
        self.deadband = deadband_m
        self.release = min(release_m, deadband_m)
        self.max = math.radians(max_deflection_deg)
        self.active = False
        self._sign = 0.0
        self.corrections = 0

    def reset(self) -> None:
        self.active = False
        self._sign = 0.0

    def update(self, offset: float) -> float:
        """Correction angle (radians) for the measured ``offset`` (metres, left positive)."""
        if self.active:
            crossed = self._sign * offset < 0
            if abs(offset) <= self.release or crossed:
                self.active = False  # back at the centre: the angle goes back to 0
                return 0.0
        elif abs(offset) > self.deadband:
            self.active = True
            self.corrections += 1
            self._sign = 1.0 if offset > 0 else -1.0
        else:
            return 0.0
        u = -self.gain * offset
        return max(-self.max, min(self.max, u))


class PidScheme:
    """The discrete PID of METHOD.md section 5, with output limit and anti-windup.

    >>> p = PidScheme(kp=2.0, ki=0.5, kd=1.0, unit_deflection_deg_per_m=10.0, max_deflection_deg=15.0)
    >>> round(math.degrees(p.update(0.01)), 9)   # e = -0.01: u = 2(-.01) + .5(-.01) + 1(-.01 - 0)
    -0.35
    >>> round(math.degrees(p.update(0.02)), 9)   # e = -0.02: u = -.04 + .5(-.03) + (-.02 + .01)
    -0.65
    """

    def __init__(self, kp: float, ki: float, kd: float, unit_deflection_deg_per_m: float,
                 max_deflection_deg: float) -> None:
        self.kp, self.ki, self.kd = kp, ki, kd
        self.unit_deg = unit_deflection_deg_per_m
        self.max_deg = max_deflection_deg
        self.sum = 0.0
        self.prev: float | None = None
        self.saturated = 0

    def reset(self) -> None:
        self.sum = 0.0
        self.prev = None

    def update(self, offset: float) -> float:
        """Correction angle (radians) for the filtered ``offset`` (metres, left positive)."""
        e = -offset  # set point 0: e(k) = 0 - offset
        prev = 0.0 if self.prev is None else self.prev  # e(-1) = 0, as the formula reads
        s = self.sum + e
        u = self.kp * e + self.ki * s + self.kd * (e - prev)
        deg = u * self.unit_deg
        if deg > self.max_deg or deg < -self.max_deg:
            self.saturated += 1
            if (deg > 0) == (e > 0):
                # anti-windup: do not integrate an error that drives the output further into the limit
                s = self.sum
            deg = max(-self.max_deg, min(self.max_deg, deg))
        self.sum = s
        self.prev = e
        return math.radians(deg)


class KalmanUpdate(NamedTuple):
    """The filter's state after one measurement, and whether the measurement was accepted.

    (A named tuple: one is made per scan, and it is several times cheaper than a frozen dataclass.)
    """

    offset: float
    heading: float
    accepted: bool


class OffsetKalman:
    """Kalman filter on ``[offset e, heading error psi]`` relative to the current road.

    Prediction between scans uses the dead-reckoned change of offset and heading and adds process
    noise in proportion to the distance driven; the update uses the lidar fix's offset and heading
    error with their variances. A measurement whose normalised innovation exceeds ``gate_sigma``
    is rejected (counted in :attr:`rejected`).
    """

    def __init__(self, offset_noise_m: float, heading_noise_rad: float, gate_sigma: float) -> None:
        self.q_e = offset_noise_m**2
        self.q_h = heading_noise_rad**2
        self.gate2 = gate_sigma**2
        self.rejected = 0
        self.reset(0.0, 0.0, 0.05**2, math.radians(2.0) ** 2)

    def reset(self, e: float, psi: float, var_e: float, var_psi: float) -> None:
        self.e, self.psi = e, psi
        self.p00, self.p01, self.p11 = var_e, 0.0, var_psi
        self._run = 0

    def predict(self, de: float, dpsi: float, ds: float) -> None:
        """Motion since the last scan: dead-reckoned offset change ``de``, heading change, distance."""
        a = abs(ds)
        self.e += de
        self.psi += dpsi
        # offset and heading errors grow together: e drifts by ds * psi-error
        p00 = self.p00 + 2 * a * self.p01 + a * a * self.p11 + self.q_e * a
        p01 = self.p01 + a * self.p11
        self.p00, self.p01, self.p11 = p00, p01, self.p11 + self.q_h * a

    def update(self, e_meas: float, psi_meas: float, r_e: float, r_psi: float) -> KalmanUpdate:
        """Fuse one lidar measurement (offset, heading error, their variances)."""
        e, psi, p00, p01, p11 = self.e, self.psi, self.p00, self.p01, self.p11  # locals: once per scan
        ye = e_meas - e
        yh = psi_meas - psi
        s00 = p00 + r_e
        s01 = p01
        s11 = p11 + r_psi
        det = s00 * s11 - s01 * s01
        if det <= 0:
            return KalmanUpdate(e, psi, False)
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        d2 = ye * (i00 * ye + i01 * yh) + yh * (i01 * ye + i11 * yh)
        if d2 > self.gate2:
            self.rejected += 1
            self._run += 1
            if self._run < 5:
                return KalmanUpdate(self.e, self.psi, False)
            # several rejections in a row: the filter, not the lidar, is off; start again from it
            self.reset(e_meas, psi_meas, r_e, r_psi)
            return KalmanUpdate(self.e, self.psi, True)
        self._run = 0
        # K = P S^-1
        k00 = p00 * i00 + p01 * i01
        k01 = p00 * i01 + p01 * i11
        k10 = p01 * i00 + p11 * i01
        k11 = p01 * i01 + p11 * i11
        e += k00 * ye + k01 * yh
        psi += k10 * ye + k11 * yh
        self.e, self.psi = e, psi
        self.p00, self.p01, self.p11 = ((1 - k00) * p00 - k01 * p01, (1 - k00) * p01 - k01 * p11,
                                        -k10 * p01 + (1 - k11) * p11)
        return KalmanUpdate(e, psi, True)


class RoadController:
    """The AGV's motion commands from its own estimate: turn on the spot to a straight's
    direction, drive it (accelerate, cruise, brake to a stop on its end node), and hold the road
    centre with the mission's scheme (``limit``, ``pid`` or ``none``) once per lidar scan.

    The heading loop is proportional: turn-rate command ``heading_gain x (road heading +
    correction - estimated heading)``.
    """

    def __init__(self, scheme: str, spec: MissionFile, scan_period: float) -> None:
        vs, cs = spec.vehicle, spec.control
        self.scheme = scheme
        self.scan_period = scan_period
        self.k_head = float(cs.heading_gain_per_s)
        self.w_max = math.radians(vs.turn_rate_deg_s)
        self.a_turn = math.radians(vs.turn_accel_deg_s2)
        self.a_brake = 0.8 * vs.accel_mps2
        self.v_cruise, self.v_slow = vs.speed_mps, vs.slow_speed_mps
        self.limit = LimitScheme(cs.limit.gain_deg_per_m, cs.limit.deadband_m, cs.limit.release_m,
                                 cs.limit.max_deflection_deg)
        self.pid = PidScheme(cs.pid.kp, cs.pid.ki, cs.pid.kd, cs.pid.unit_deflection_deg_per_m, cs.pid.max_deflection_deg)
        self.kf = OffsetKalman(cs.kalman.offset_noise_m, math.radians(cs.kalman.heading_noise_deg), cs.kalman.gate_sigma)
        #: the road-centring correction, radians, added to the road's direction
        self.delta = 0.0
        self.road: Road | None = None
        self._e_last = 0.0
        self._h_last = 0.0

    @staticmethod
    def turn_needed(road: Road, heading: float) -> tuple[bool, bool]:
        """Whether a turn to ``road`` is needed from the estimated ``heading``, and whether it is a
        corner (not a re-alignment after a stop)."""
        err0 = wrap_angle(road.heading - heading)
        return abs(err0) >= math.radians(0.2), abs(err0) > math.radians(45.0)

    def begin(self, road: Road, est_x: float, est_y: float, est_heading: float) -> None:
        """A new phase (turn or drive) on ``road``: correction and filters start afresh."""
        self.road = road
        self.delta = 0.0
        self.limit.reset()
        self.pid.reset()
        e0 = -(est_x - road.ax) * road.cy + (est_y - road.ay) * road.cx
        self.kf.reset(e0, wrap_angle(est_heading - road.heading), 0.02**2, math.radians(1.0) ** 2)
        self._e_last, self._h_last = e0, est_heading

    def turn(self, heading: float, w: float) -> float | None:
        """Turn-rate command towards the road's heading; None once aligned and still."""
        err = wrap_angle(self.road.heading - heading)  # type: ignore[union-attr]
        if abs(err) < 0.0035 and abs(w) < 0.01:
            return None
        wc = math.sqrt(2.0 * self.a_turn * abs(err))
        if wc > self.w_max:
            wc = self.w_max
        return 2.0 * err if abs(2.0 * err) < wc else math.copysign(wc, err)

    def speed(self, est_x: float, est_y: float, v: float, slow: bool) -> float | None:
        """Speed command along the road: cruise (slow after a mismatch), brake to the end node;
        None once stopped there."""
        road = self.road
        rem = road.length - ((est_x - road.ax) * road.cx + (est_y - road.ay) * road.cy)  # type: ignore[union-attr]
        if rem <= STOP_TOL:
            return None if v <= 1e-9 else 0.0
        vc = self.v_slow if slow else self.v_cruise
        vb = math.sqrt(2.0 * self.a_brake * rem)
        if vb < vc:
            vc = vb if vb > CREEP else CREEP
        return vc

    def steer(self, heading: float) -> float:
        """Turn-rate command of the heading loop while driving."""
        err = self.road.heading + self.delta - heading  # type: ignore[union-attr]
        if err > _PI or err < -_PI:
            err = wrap_angle(err)
        return self.k_head * err

    def on_scan(self, prior: tuple[float, float, float], fix_pose: tuple[float, float, float] | None, fix: Any,
                est: tuple[float, float, float], v: float) -> bool:
        """Update the correction after a scan while driving. ``prior`` is the estimate before the
        scan's fix, ``est`` after; ``fix_pose`` the fix taken (reference point), None if none.
        Returns False when the optimised scheme's filter rejected the fix."""
        road = self.road
        assert road is not None
        ax, ay, cx, cy = road.ax, road.ay, road.cx, road.cy
        e_est = -(est[0] - ax) * cy + (est[1] - ay) * cx
        if self.scheme == "limit":
            self.delta = self.limit.update(e_est)
            return True
        if self.scheme != "pid":
            return True
        kf = self.kf
        e_pre = -(prior[0] - ax) * cy + (prior[1] - ay) * cx
        kf.predict(e_pre - self._e_last, wrap_angle(prior[2] - self._h_last), v * self.scan_period)
        accepted = True
        if fix_pose is not None:
            ef = -(fix_pose[0] - ax) * cy + (fix_pose[1] - ay) * cx
            psi_f = wrap_angle(fix_pose[2] - road.heading)
            r_e, r_p = offset_variances(fix, cx, cy)
            accepted = kf.update(ef, psi_f, max(r_e, 1e-8), max(r_p, 1e-10)).accepted
        self.delta = self.pid.update(kf.e)
        self._e_last, self._h_last = e_est, est[2]
        return accepted


def offset_variances(fix: Any, cx: float, cy: float) -> tuple[float, float]:
    """Variance of a fix's lateral offset from a road along ``(cx, cy)``, and of its heading."""
    if hasattr(fix, "var_along"):  # the fast fix: plain floats, no array
        return float(fix.var_along(-cy, cx)), float(fix.var_heading)
    cov = fix.cov
    return (float(cov[0, 0] * cy * cy + cov[1, 1] * cx * cx - 2 * cov[0, 1] * cx * cy), float(cov[2, 2]))
