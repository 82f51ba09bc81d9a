"""The drive controller: a PI yaw-rate loop on the gyro, under the heading loop.

Real differential drives close a loop on the measured turn rate: the heading loop asks for a
turn rate, the drive compares it with the gyro (bias-corrected by the estimator) and adjusts
what it commands the wheels. A wheel-radius mismatch or an axle misalignment turns the vehicle
by a constant rate per metre; to the yaw-rate loop that is a disturbance, and the integral
removes it. Without the loop (``vehicle.yaw_rate_loop: false``, the open drive) the wheels get
the heading loop's request as it is, and the disturbance leaves a constant heading error.

The loop runs every step::

    e = w_ref - w_gyro
    u = w_ref + kp e + ki sum(e) dt        (the integral clamped to +- i_max: anti-windup)

Steering lag and the turn-rate and turn-acceleration limits stay in the vehicle model.
"""

from __future__ import annotations

__all__ = ["YawRateLoop", "OpenDrive"]


class YawRateLoop:
    """PI on the turn rate; ``update(w_ref, w_gyro) -> w_cmd`` (rad/s).

    >>> loop = YawRateLoop(kp=0.5, ki=5.0, dt=0.02, i_max=1.0)
    >>> w = 0.0
    >>> for _ in range(200):                    # the wheels turn 0.02 rad/s more than commanded
    ...     w = loop.update(0.0, w + 0.02)
    >>> round(w, 4)                             # the loop commands it away
    -0.02
    """

    __slots__ = ("kp", "ki_dt", "i_max", "integral")

    def __init__(self, *, kp: float, ki: float, dt: float, i_max: float) -> None:
        self.kp = kp
        self.ki_dt = ki * dt
        self.i_max = i_max
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def update(self, w_ref: float, w_gyro: float) -> float:
        e = w_ref - w_gyro
        i = self.integral + self.ki_dt * e
        if i > self.i_max:
            i = self.i_max
        elif i < -self.i_max:
            i = -self.i_max
        self.integral = i
        return w_ref + self.kp * e + i


class OpenDrive:
    """Today's open drive: the wheels get the heading loop's request as it is."""

    __slots__ = ()
    integral = 0.0

    def reset(self) -> None:
        pass

    @staticmethod
    def update(w_ref: float, w_gyro: float) -> float:
        return w_ref
