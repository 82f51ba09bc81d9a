"""The AGV's pose estimator: an extended Kalman filter over pose, sensor biases and odometer scale.

State ``[x, y, heading, gyro_bias, compass_bias, odometer_scale]`` (reference point, map frame,
SI units). The filter is multi-rate, as AGV software usually is:

* every step (:meth:`PoseEKF.predict`) the mean moves by the odometer increment times the scale
  along the heading, which follows the bias-corrected gyro; the step's partial derivatives are
  summed, and the compass's difference from the estimate is averaged;
* once per lidar scan (:meth:`PoseEKF.cycle`) the covariance is propagated over the interval
  with the summed Jacobian and process noise, and the averaged compass is fused
  (it measures ``heading + compass_bias``);
* every lidar fix is fused with the fix's own covariance (:meth:`PoseEKF.fuse`), after the
  mismatch test on its innovation (:meth:`PoseEKF.innovation`).

Biases are observable because the fixes measure the heading to a few hundredths of a degree:
the gyro bias from the heading the gyro loses between fixes, the compass bias from the compass's
constant difference from the fixed heading, the odometer scale from the distance the fixes see
against the distance the wheels count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reflectorcli.geometry.angles import wrap_angle

__all__ = ["EkfNoise", "PoseEKF", "N_STATE"]

N_STATE = 6
_PI = math.pi


# The covariance is a 6 x 6 array updated in place by the compiled kernels below (one call per
# scan each): in plain Python the same arithmetic on lists cost 15-40 us per scan, and numpy
# calls (about a microsecond each whatever their size) more. The structure of F and H is
# written out; rows 3-5 of a propagated covariance are the mirror of its columns 3-5, so P stays
# exactly symmetric.
@njit(cache=True, nogil=True)
def _propagate(P: NDArray[np.float64], e02: float, e12: float, e03: float, e13: float, e23: float, e05: float,
               e15: float, q_pos: float, q_head: float, q_gyro: float, q_compass: float, q_scale: float) -> None:
    """``P = F P F^T + Q`` for ``F = I + E`` with E's seven entries (0,2) (1,2) (0,3) (1,3) (2,3)
    (0,5) (1,5); ``Q`` diagonal (``q_pos`` on x and y)."""
    a = np.empty((3, 6))
    for j in range(6):  # A = F P: rows 0..2 change
        a[0, j] = P[0, j] + e02 * P[2, j] + e03 * P[3, j] + e05 * P[5, j]
        a[1, j] = P[1, j] + e12 * P[2, j] + e13 * P[3, j] + e15 * P[5, j]
        a[2, j] = P[2, j] + e23 * P[3, j]
    for i in range(3):  # A F^T: columns 0..2 change; rows 0..2 by the formula
        c2, c3, c5 = a[i, 2], a[i, 3], a[i, 5]
        a[i, 0] += e02 * c2 + e03 * c3 + e05 * c5
        a[i, 1] += e12 * c2 + e13 * c3 + e15 * c5
        a[i, 2] = c2 + e23 * c3
    for i in range(3):
        for j in range(6):
            P[i, j] = a[i, j]
        for j in range(3, 6):  # rows 3..5 by symmetry
            P[j, i] = a[i, j]
    P[0, 0] += q_pos
    P[1, 1] += q_pos
    P[2, 2] += q_head
    P[3, 3] += q_gyro
    P[4, 4] += q_compass
    P[5, 5] += q_scale


@njit(cache=True, nogil=True)
def _fuse_compass(P: NDArray[np.float64], nu: float, r: float) -> tuple[float, float, float, float, float, float]:
    """Fuse ``heading + compass_bias`` (innovation ``nu``, variance ``r``); the state change (a tuple:
    returning an array from compiled code costs more than the update)."""
    ph = np.empty(6)
    for j in range(6):
        ph[j] = P[2, j] + P[4, j]
    s = ph[2] + ph[4] + r
    g = nu / s
    dx = np.empty(6)
    for i in range(6):
        dx[i] = ph[i] * g
        ki = ph[i] / s
        for j in range(6):
            P[i, j] -= ki * ph[j]
    return dx[0], dx[1], dx[2], dx[3], dx[4], dx[5]


@njit(cache=True, nogil=True)
def _fuse_pose(P: NDArray[np.float64], n0: float, n1: float, n2: float, i00: float, i01: float, i02: float,
               i11: float, i12: float, i22: float) -> tuple[float, float, float, float, float, float]:
    """Fuse a pose fix (``H = [I3 0]``, innovation ``n``, ``S^-1`` upper triangle ``i``); the state
    change. ``K = P H^T S^-1``, ``P -= K H P``."""
    k = np.empty((6, 3))
    dx = np.empty(6)
    for i in range(6):
        h0, h1, h2 = P[0, i], P[1, i], P[2, i]
        k0 = h0 * i00 + h1 * i01 + h2 * i02
        k1 = h0 * i01 + h1 * i11 + h2 * i12
        k2 = h0 * i02 + h1 * i12 + h2 * i22
        k[i, 0], k[i, 1], k[i, 2] = k0, k1, k2
        dx[i] = k0 * n0 + k1 * n1 + k2 * n2
    top = P[:3].copy()
    for i in range(6):
        for j in range(6):
            P[i, j] -= k[i, 0] * top[0, j] + k[i, 1] * top[1, j] + k[i, 2] * top[2, j]
    return dx[0], dx[1], dx[2], dx[3], dx[4], dx[5]


@njit(cache=True, nogil=True)
def _innovate(P: NDArray[np.float64], nu0: float, nu1: float, nu2: float, c0: float, c1: float, c2: float,
              c3: float, c4: float, c5: float, fm: float, fr: float, pend: NDArray[np.float64]
              ) -> tuple[float, float, bool]:
    """A pose fix's innovation ``nu`` with its covariance ``c`` (upper triangle) plus the floors:
    the position's squared Mahalanobis distance, the heading's normalised innovation squared,
    and whether ``S`` inverts (then ``pend`` = ``nu`` and ``S^-1``'s upper triangle)."""
    s00, s01, s02 = P[0, 0] + c0 + fm, P[0, 1] + c1, P[0, 2] + c2
    s11, s12, s22 = P[1, 1] + c3 + fm, P[1, 2] + c4, P[2, 2] + c5 + fr
    # S^-1 by cofactors (S symmetric positive definite)
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    det = s00 * c00 + s01 * c01 + s02 * c02
    ok = det > 0
    if ok:
        pend[0], pend[1], pend[2] = nu0, nu1, nu2
        pend[3], pend[4], pend[5] = c00 / det, c01 / det, c02 / det
        pend[6], pend[7], pend[8] = c11 / det, c12 / det, c22 / det
    nis = nu2 * nu2 / s22 if s22 > 0 else math.inf
    det2 = s00 * s11 - s01 * s01
    d2 = (nu0 * (s11 * nu0 - s01 * nu1) + nu1 * (s00 * nu1 - s01 * nu0)) / det2 if det2 > 0 else math.inf
    return d2, nis, ok


@njit(cache=True, nogil=True)
def _fuse_scalar(P: NDArray[np.float64], kk: int, nu: float, r: float) -> tuple[float, float, float, float, float,
                                                                                float]:
    """Fuse a measurement of state ``kk`` alone (innovation ``nu``, variance ``r``); the state change."""
    ph = P[:, kk].copy()
    s = ph[kk] + r
    dx = np.empty(6)
    for i in range(6):
        dx[i] = ph[i] * nu / s
        pi = ph[i] / s
        for j in range(6):
            P[i, j] -= pi * ph[j]
    return dx[0], dx[1], dx[2], dx[3], dx[4], dx[5]




@dataclass(frozen=True)
class EkfNoise:
    """The filter's noise model, SI units (standard deviations unless named ``q_``: densities)."""

    #: relative noise of one odometer increment
    odometer: float = 0.001
    #: gyro white noise per step (rad/s) and compass white noise per reading (rad)
    gyro: float = math.radians(0.1)
    compass: float = math.radians(0.5)
    #: position random walk per metre driven (wheel slip, floor), m^2/m
    q_position: float = 0.0005**2
    #: heading random walk per metre driven (what the gyro cannot see), rad^2/m
    q_heading: float = math.radians(0.01) ** 2
    #: random walks of the gyro bias (rad^2/s^3), compass bias (rad^2/s) and scale (1/m)
    q_gyro_bias: float = math.radians(0.0005) ** 2
    q_compass_bias: float = math.radians(0.0005) ** 2
    q_scale: float = 1e-5**2
    #: floor of the compass's variance per update (the compass's noise is not quite white)
    compass_floor: float = math.radians(0.05) ** 2
    #: floor of a lidar fix's position and heading variance
    fix_floor_m: float = 0.0005
    fix_floor_rad: float = math.radians(0.005)


class PoseEKF:
    """The extended Kalman filter of the module docstring; the estimate is ``x, y, heading``,
    ``gyro_bias``, ``compass_bias``, ``scale``, the covariance ``P`` (6 x 6)."""

    __slots__ = ("x", "y", "heading", "gyro_bias", "compass_bias", "scale", "P", "noise", "dt",
                 "_dx", "_dy", "_gx", "_gy", "_t", "_d", "_odo2", "_csum", "_cn", "rate", "estimate_scale",
                 "_pending", "heading_nis", "heading_innovation", "_q", "_pend", "_floors")

    def __init__(self, pose: tuple[float, float, float], *, dt: float, noise: EkfNoise,
                 pose_std: tuple[float, float], gyro_bias: float = 0.0, gyro_bias_std: float = math.radians(0.5),
                 compass_bias: float = 0.0, compass_bias_std: float = math.radians(2.0), scale: float = 1.0,
                 scale_std: float = 0.02) -> None:
        self.x, self.y, self.heading = pose
        self.gyro_bias, self.compass_bias, self.scale = gyro_bias, compass_bias, scale
        self.noise = noise
        self.dt = dt
        #: the innovation kept for fuse (nu, S^-1 upper triangle) and the fix floors' variances
        self._pend = np.zeros(9)
        self._floors = (noise.fix_floor_m**2, noise.fix_floor_rad**2)
        #: the noise model's constants as cycle uses them
        self._q = (noise.q_position, noise.odometer**2, noise.gyro**2 * dt, noise.q_heading, noise.q_gyro_bias,
                   noise.q_compass_bias, noise.q_scale if scale_std > 0 else 0.0, noise.compass**2, noise.compass_floor)
        diag = [pose_std[0] ** 2, pose_std[0] ** 2, pose_std[1] ** 2, gyro_bias_std**2, compass_bias_std**2,
                scale_std**2]
        #: the covariance (6 x 6), updated in place by the compiled kernels
        self.P: NDArray[np.float64] = np.diag(diag)
        self.estimate_scale = scale_std > 0
        #: the last bias-corrected gyro rate (what the drive's yaw-rate loop reads)
        self.rate = 0.0
        self._pending: bool | None = None
        #: normalised innovation squared of the heading of the last fix offered to :meth:`innovation`
        self.heading_nis = 0.0
        self.heading_innovation = 0.0
        self._clear()

    def _clear(self) -> None:
        self._dx = self._dy = self._gx = self._gy = self._t = self._d = self._odo2 = 0.0
        self._csum = 0.0
        self._cn = 0

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.heading)

    # ------------------------------------------------------------------ every step
    def predict(self, odo: float, gyro: float, compass: float) -> None:
        """One step: odometer increment (metres), gyro rate (rad/s), compass heading (rad)."""
        dt = self.dt
        w = gyro - self.gyro_bias
        self.rate = w
        ds = odo * self.scale
        hm = self.heading + 0.5 * w * dt
        c, s = math.cos(hm), math.sin(hm)
        dx, dy = ds * c, ds * s
        self.x += dx
        self.y += dy
        self.heading += w * dt
        # the interval's Jacobian, summed: tau is the time from the interval's start to mid-step
        tau = self._t + 0.5 * dt
        self._gx += dy * tau
        self._gy -= dx * tau
        self._dx += dx
        self._dy += dy
        self._t += dt
        self._d += abs(odo)
        self._odo2 += odo * odo
        dc = compass - self.heading
        if dc > _PI or dc < -_PI:
            dc = wrap_angle(dc)
        self._csum += dc
        self._cn += 1

    # ------------------------------------------------------------------ once per scan
    def cycle(self) -> None:
        """Propagate the covariance over the steps since the last cycle and fuse their compass."""
        q_pos, odo2, gyro2dt, q_head, q_gb, q_cb, q_sc, comp2, comp_floor = self._q
        P = self.P
        t = self._t
        if t > 0.0:
            s = self.scale if self.scale != 0.0 else 1.0
            d, dx, dy = self._d, self._dx, self._dy
            _propagate(P, -dy, dx, self._gx, self._gy, -t, dx / s, dy / s, q_pos * d + odo2 * self._odo2,
                       gyro2dt * t + q_head * d, q_gb * t, q_cb * t, q_sc * d)
        if self._cn:
            # the compass measures heading + compass bias: H = e_heading + e_compass_bias
            self._apply(_fuse_compass(P, self._csum / self._cn - self.compass_bias, comp2 / self._cn + comp_floor))
        self._dx = self._dy = self._gx = self._gy = self._t = self._d = self._odo2 = self._csum = 0.0
        self._cn = 0

    def _apply(self, dxs: tuple[float, float, float, float, float, float]) -> None:
        d0, d1, d2, d3, d4, d5 = dxs
        self.x += d0
        self.y += d1
        self.heading = wrap_angle(self.heading + d2)
        self.gyro_bias += d3
        self.compass_bias += d4
        if self.estimate_scale:
            self.scale += d5

    def innovation(self, fix: tuple[float, float, float], cov: tuple[float, ...]) -> float:
        """Squared Mahalanobis distance of a reference-point fix's position innovation; ``cov`` is
        the fix's covariance as the upper triangle ``(xx, xy, xh, yy, yh, hh)``. The innovation is
        kept for :meth:`fuse`."""
        nu2 = wrap_angle(fix[2] - self.heading)
        d2, nis, ok = _innovate(self.P, fix[0] - self.x, fix[1] - self.y, nu2, cov[0], cov[1], cov[2], cov[3],
                                cov[4], cov[5], self._floors[0], self._floors[1], self._pend)
        self._pending = True if ok else None
        self.heading_innovation = nu2
        self.heading_nis = nis
        return d2

    def fuse(self) -> None:
        """Fuse the fix whose :meth:`innovation` was just computed (with its own covariance)."""
        if self._pending is None:
            return
        self._pending = None
        n0, n1, n2, i00, i01, i02, i11, i12, i22 = self._pend.tolist()
        self._apply(_fuse_pose(self.P, n0, n1, n2, i00, i01, i02, i11, i12, i22))

    def reset(self, fix: tuple[float, float, float], cov: tuple[float, ...]) -> None:
        """Take a fix as the pose (a recalibration): the pose's covariance is the fix's, its
        correlation with the biases is dropped, the biases keep theirs."""
        n = self.noise
        self.x, self.y, self.heading = fix
        self._pending = None
        P = self.P
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        xx, xy, xh, yy, yh, hh = (float(v) for v in cov)
        fm = n.fix_floor_m**2
        P[:3, :3] = [[xx + fm, xy, xh], [xy, yy + fm, yh], [xh, yh, hh + n.fix_floor_rad**2]]

    def stationary(self, gyro_mean: float, gyro_var: float, compass_mean: float, compass_var: float,
                   heading: tuple[float, float]) -> None:
        """Calibration at rest: the vehicle stands still (the gyro's mean is its bias) on a heading
        known from the node's reflectors (``(value, variance)``; the compass's mean minus it is the
        compass bias). Fused as two scalar measurements."""
        self._scalar(3, gyro_mean - self.gyro_bias, gyro_var)
        self._scalar(4, wrap_angle(compass_mean - heading[0]) - self.compass_bias, compass_var + heading[1])

    def _scalar(self, k: int, nu: float, r: float) -> None:
        """Fuse a measurement of state ``k`` alone (innovation ``nu``, variance ``r``)."""
        self._apply(_fuse_scalar(self.P, k, nu, r))

    @property
    def covariance(self) -> NDArray[np.float64]:
        """The covariance as a 6 x 6 array (a copy)."""
        return self.P.copy()

    def std(self) -> NDArray[np.float64]:
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))
