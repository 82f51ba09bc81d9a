"""The truth as one object: the vehicle body, its step sensors and its lidar, with their noise.

:class:`Truth` is what the run loop drives: ``step`` moves the body by the drive's commands and
returns the step sensors' readings; ``encoders`` the wheel speeds the drive reports; ``scan``
one lidar scan from the true lidar pose; ``stand`` the readings of a step standing still. The
faults of :mod:`reflectorcli.sim.truth.faults` act on it (a slip moves the body, a kidnap carries
it, a knocked reflector moves in the lidar's world, movers stand in the laser's way).
"""

from __future__ import annotations

import math

from .faults import Faults
from .sensors import Lidar, Pool, Scan, StepSensors
from .vehicle import Body

__all__ = ["Truth"]


class Truth:
    """The vehicle and its sensors on simulated time."""

    __slots__ = ("body", "sensors", "lidar", "noise", "uniform", "mount_x", "faults", "slipped")

    def __init__(self, body: Body, sensors: StepSensors, lidar: Lidar, *, noise: Pool, uniform: Pool,
                 mount_x: float, faults: Faults | None = None) -> None:
        self.body = body
        self.sensors = sensors
        self.lidar = lidar
        self.noise, self.uniform = noise, uniform
        self.mount_x = mount_x
        self.faults = faults
        #: a slip happened in the last step
        self.slipped = False

    def step(self, t: float, v_cmd: float, w_cmd: float) -> tuple[float, float, float]:
        """Move the body one step by the drive's commands; the odometer, gyro and compass readings
        (of the move; a slip due in the step happens after them, unsensed)."""
        body = self.body
        w_true = body.step(t, v_cmd, w_cmd)
        reading = self.sensors.read(body.v, w_true, body.heading)
        if self.faults is not None and self.faults.slips:
            self.slipped = self.faults.step(t + self.sensors.dt, body)
        return reading

    def stand(self) -> tuple[float, float, float]:
        """The step sensors' readings of one step standing still."""
        return self.sensors.read(0.0, 0.0, self.body.heading)

    def encoders(self) -> tuple[float, float]:
        """The wheel speeds the drive reports: speed (m/s) and turn rate (rad/s)."""
        return self.body.v, self.body.w

    def lidar_pose(self) -> tuple[float, float, float]:
        b = self.body
        h = b.heading
        return b.x + self.mount_x * math.cos(h), b.y + self.mount_x * math.sin(h), h

    def scan(self, t: float = 0.0) -> Scan:
        """One lidar scan from the true lidar pose at time ``t``."""
        lx, ly, h = self.lidar_pose()
        sc = self.lidar.scan(lx, ly, h, self.noise, self.uniform)
        f = self.faults
        if f is not None and f.acts_on_scans:
            sc = f.scan(sc, t, lx, ly, h, self.lidar.xy)
        return sc

    def carry(self, to: tuple[float, float, float]) -> None:
        """A kidnap: the stopped vehicle is carried to ``to`` (x, y, heading in radians)."""
        Faults.carry(self.body, to)
