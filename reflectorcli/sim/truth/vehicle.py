"""The AGV's body: a differential drive on simulated time, with the paper's mechanical errors.

State ``x = (px, py, heading, v, w)``: the reference point (midway between the drive wheels) in
the map frame, the heading (radians, 0 = +x, counter-clockwise positive), and the *nominal*
forward speed ``v`` and turn rate ``w`` - what the drive believes it does, i.e. what the wheel
encoders report through the nominal wheel radius. Input ``u = (v_cmd, w_cmd)``.

The true motion differs from the nominal one by the errors the paper blames for drift:

* wheel-radius mismatch ``eps``: the right wheel is ``1 + eps`` times larger than believed, so a
  straight command curves with ``eps / wheel_base`` radians per metre;
* common wheel-radius error ``k``: both wheels ``1 + k`` larger (odometer under-reads distance);
* heading bias: an extra turn of ``bias`` radians per metre driven (axle or caster misalignment);
* steering lag: the turn rate follows its command through a first-order lag ``tau`` (inertia);
* limits on speed, acceleration, turn rate and turn acceleration.

:func:`update` is the one dynamics function, ``update(t, x, u, params) -> x_next`` (the
python-control signature, discrete time with step ``params.dt``). It works on plain floats: it is
called once per simulation step and must stay cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["VehicleParams", "State", "update", "true_rates", "Body"]

#: ``(px, py, heading, v, w)``
State = tuple[float, float, float, float, float]


@dataclass(frozen=True)
class VehicleParams:
    """The vehicle in SI units (radians)."""

    dt: float
    wheel_base: float
    max_speed: float
    accel: float
    max_turn_rate: float
    turn_accel: float
    #: right wheel radius / believed radius - 1
    mismatch: float = 0.0
    #: both wheels' radius / believed radius - 1
    radius_error: float = 0.0
    #: extra turn per metre driven, rad/m, left positive
    heading_bias: float = 0.0
    steering_lag: float = 0.0
    #: values :func:`update` needs, packed once so the hot path does one attribute lookup
    packed: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lag = 1.0 if self.steering_lag <= 0 else -math.expm1(-self.dt / self.steering_lag)
        # right and left wheel radius over the believed one
        rr = (1.0 + self.mismatch) * (1.0 + self.radius_error)
        rl = 1.0 + self.radius_error
        object.__setattr__(self, "packed", (
            self.dt, self.wheel_base, self.max_speed, self.accel * self.dt, self.max_turn_rate,
            self.turn_accel * self.dt, rr, rl, self.heading_bias, lag,
        ))


def true_rates(v: float, w: float, params: VehicleParams) -> tuple[float, float]:
    """True forward speed and turn rate for nominal ``(v, w)``.

    >>> p = VehicleParams(dt=0.02, wheel_base=0.5, max_speed=1, accel=1, max_turn_rate=1,
    ...                   turn_accel=1, mismatch=0.01)
    >>> v, w = true_rates(1.0, 0.0, p)
    >>> round(v, 6), round(w, 6)          # 1 % larger right wheel: 0.02 rad/m to the left
    (1.005, 0.02)
    """
    _dt, b, _vm, _a, _wm, _al, rr, rl, bias, _lag = params.packed
    half = 0.5 * w * b
    vr = (v + half) * rr
    vl = (v - half) * rl
    vt = 0.5 * (vr + vl)
    return vt, (vr - vl) / b + bias * vt


def update(t: float, x: State, u: tuple[float, float], params: VehicleParams) -> State:
    """One step of ``params.dt``: limits, steering lag, wheel errors, then exact arc motion.

    ``t`` is unused (the vehicle is time-invariant) but kept for the common signature.

    >>> p = VehicleParams(dt=0.1, wheel_base=0.5, max_speed=1, accel=10, max_turn_rate=1,
    ...                   turn_accel=10)
    >>> x = (0.0, 0.0, 0.0, 0.0, 0.0)
    >>> for k in range(10):
    ...     x = update(k * 0.1, x, (1.0, 0.0), p)
    >>> [round(c, 9) for c in x]       # one metre straight ahead, no error
    [1.0, 0.0, 0.0, 1.0, 0.0]
    """
    return _advance(x[0], x[1], x[2], x[3], x[4], u[0], u[1], params.packed)[:5]


def _advance(px: float, py: float, h: float, v: float, w: float, vc: float, wc: float, packed: tuple[float, ...]
             ) -> tuple[float, float, float, float, float, float, float]:
    """:func:`update` on plain floats: the new ``(x, y, heading, v, w)``, the true turn rate (what a
    gyro measures) and the chord driven."""
    dt, b, vmax, dv_max, wmax, dw_max, rr, rl, bias, lag = packed
    # speed: clamp the command, then the acceleration
    if vc > vmax:
        vc = vmax
    elif vc < -vmax:
        vc = -vmax
    dv = vc - v
    if dv > dv_max:
        dv = dv_max
    elif dv < -dv_max:
        dv = -dv_max
    v += dv
    # turn rate: clamp, first-order lag (inertia), turn acceleration limit
    if wc > wmax:
        wc = wmax
    elif wc < -wmax:
        wc = -wmax
    dw = (wc - w) * lag
    if dw > dw_max:
        dw = dw_max
    elif dw < -dw_max:
        dw = -dw_max
    w += dw
    # true wheel speeds from the nominal ones
    half = 0.5 * w * b
    vr = (v + half) * rr
    vl = (v - half) * rl
    vt = 0.5 * (vr + vl)
    wt = (vr - vl) / b + bias * vt
    # exact integration along the arc (midpoint heading, chord length)
    dh = wt * dt
    if -1e-9 < dh < 1e-9:
        chord = vt * dt
    else:
        chord = vt * dt * math.sin(0.5 * dh) / (0.5 * dh)
    hm = h + 0.5 * dh
    return (px + chord * math.cos(hm), py + chord * math.sin(hm), h + dh, v, w, wt, chord)


class Body:
    """The vehicle's truth on simulated time: the state :func:`update` advances, and the distance
    driven. The simulator's only way of moving the vehicle.

    >>> p = VehicleParams(dt=0.1, wheel_base=0.5, max_speed=1, accel=10, max_turn_rate=1,
    ...                   turn_accel=10, mismatch=0.01)
    >>> b = Body(p, 0.0, 0.0, 0.0)
    >>> round(b.step(0.0, 1.0, 0.0), 6), round(b.distance, 6)   # true turn rate (the gyro's), distance
    (0.02, 0.1005)
    """

    __slots__ = ("params", "x", "y", "heading", "v", "w", "distance")

    def __init__(self, params: VehicleParams, x: float, y: float, heading: float) -> None:
        self.params = params
        self.x, self.y, self.heading = x, y, heading
        #: nominal speed and turn rate (what the drive's encoders report)
        self.v = self.w = 0.0
        self.distance = 0.0

    @property
    def state(self) -> State:
        return (self.x, self.y, self.heading, self.v, self.w)

    def step(self, t: float, v_cmd: float, w_cmd: float) -> float:
        """Advance one step by :func:`update`; returns the true turn rate (what a gyro measures)."""
        self.x, self.y, self.heading, self.v, self.w, wt, chord = _advance(
            self.x, self.y, self.heading, self.v, self.w, v_cmd, w_cmd, self.params.packed)
        # the chord of the step's arc: the distance travelled
        self.distance += chord if chord >= 0.0 else -chord
        return wt
