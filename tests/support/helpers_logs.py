"""Test helpers moved out of test_scans_and_logs.py (a plain module, imported by tests)."""

from __future__ import annotations
import math
from pathlib import Path
import numpy as np


RADIUS = 0.045


INC = math.radians(0.25)


ANGLES = -math.radians(135) + INC * np.arange(1081)


def synth_frame(centres, *, radius=RADIUS, wall=4.0, rng=None, noise=0.0, bright=9000.0, dim=600.0):
    """A 270-degree scan of cylinders at ``centres`` (x, y in the lidar frame) in a round room."""
    ranges = np.full(len(ANGLES), wall)
    inten = np.full(len(ANGLES), dim)
    ux, uy = np.cos(ANGLES), np.sin(ANGLES)
    for cx, cy in centres:
        # ray-circle intersection: t^2 - 2 t (u.c) + |c|^2 - R^2 = 0, nearest root
        uc = ux * cx + uy * cy
        disc = uc**2 - (cx * cx + cy * cy - radius**2)
        hit = (disc >= 0) & (uc > 0)
        t = uc - np.sqrt(np.where(hit, disc, 0.0))
        closer = hit & (t < ranges)
        ranges[closer] = t[closer]
        inten[closer] = bright
    if rng is not None and noise:
        ranges = ranges + rng.normal(0, noise, len(ranges))
        inten = inten * rng.uniform(0.8, 1.2, len(inten))
    return ranges, inten


def _laserscan(typestore, k, ranges, inten, stamp_ns):
    Time = typestore.types["builtin_interfaces/msg/Time"]
    Header = typestore.types["std_msgs/msg/Header"]
    LaserScan = typestore.types["sensor_msgs/msg/LaserScan"]
    kw = dict(seq=k) if "seq" in Header.__dataclass_fields__ else {}
    header = Header(**kw, stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="laser")
    return LaserScan(header=header, angle_min=float(ANGLES[0]), angle_max=float(ANGLES[-1]), angle_increment=INC,
                     time_increment=0.0, scan_time=0.025, range_min=0.02, range_max=30.0,
                     ranges=np.asarray(ranges, np.float32), intensities=np.asarray(inten, np.float32))


def write_bag(path: Path, version: int, frames, topics=("/scan",), mcap=False):
    from rosbags.typesys import Stores, get_typestore

    if version == 1:
        from rosbags.rosbag1 import Writer

        ts = get_typestore(Stores.ROS1_NOETIC)
        writer = Writer(path)
        ser = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        ts = get_typestore(Stores.ROS2_HUMBLE)
        writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
        ser = ts.serialize_cdr
    with writer:
        conns = [writer.add_connection(t, "sensor_msgs/msg/LaserScan", typestore=ts) for t in topics]
        for k, (r, i) in enumerate(frames):
            stamp = 1_700_000_000_000_000_000 + k * 25_000_000
            msg = _laserscan(ts, k, r, i, stamp)
            for c in conns:
                writer.write(c, stamp, ser(msg, "sensor_msgs/msg/LaserScan"))

