"""A recorded drive for mapping (issue 15, item 3): the lidar's scans and the vehicle's odometry
from one ROS 1 or ROS 2 bag (``rosbags.highlevel.AnyReader``).

- scans: every ``sensor_msgs/LaserScan`` of the scan topic, as :class:`~reflectorcli.io.lidarlog.LaserFrame`;
- odometry: ``nav_msgs/Odometry`` on ``/odom`` (the pose in the vehicle's ``odom`` frame);
- the start in the map: the first ``map -> odom`` transform on ``/tf`` (the AGV's own
  localization), when there is one;
- the laser's mount: ``base_link -> laser`` on ``/tf_static`` (or ``/tf``), when there is one.

Damaged bags, bags without scans or without odometry are :class:`~reflectorcli.errors.InputError`
(exit 2) naming the file.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.errors import InputError
from reflectorcli.io.files import check_size
from reflectorcli.io.lidarlog import LaserFrame, read_bag

__all__ = ["Drive", "read_drive"]

_ODOM = "nav_msgs/msg/Odometry"
_TF = "tf2_msgs/msg/TFMessage"


@dataclass(frozen=True, eq=False)
class Drive:
    """Scans, odometry ``(t, x, y, heading)`` in ``odom``, and what the bag says of the frames."""

    frames: tuple[LaserFrame, ...]
    odom_t: NDArray[np.float64]
    odom_pose: NDArray[np.float64]
    #: ``map -> odom`` at the start, None when the bag has no such transform
    map_odom: tuple[float, float, float] | None
    #: ``base_link -> laser`` (x, y, heading), None when the bag does not say
    mount: tuple[float, float, float] | None

    def odom_at(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The odometry pose at times ``t`` (linear in x, y and the unwrapped heading)."""
        h = np.unwrap(self.odom_pose[:, 2])
        return np.column_stack([np.interp(t, self.odom_t, self.odom_pose[:, 0]),
                                np.interp(t, self.odom_t, self.odom_pose[:, 1]), np.interp(t, self.odom_t, h)])


def _yaw(q: Any) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def _stamp(h: Any, fallback: int) -> float:
    s = h.stamp
    return s.sec + s.nanosec * 1e-9 if (s.sec or s.nanosec) else fallback * 1e-9


def read_drive(path: str | os.PathLike[str], *, topic: str | None = None, odom_topic: str = "/odom") -> Drive:
    """The drive recorded in the bag at ``path`` (a ROS 2 bag directory or file, a ROS 1 ``.bag``)."""
    from rosbags.highlevel import AnyReader

    p = Path(path)
    file = str(p)
    if not p.exists():
        raise InputError.single(file, "bag not found", hint="check the path")
    from reflectorcli.io.kinds import refuse_other_kind

    refuse_other_kind(p, "bag", takes="map-reflectors takes BAG --map MAP")
    frames = read_bag(p, topic=topic)
    bag = p.parent if p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists() else p
    check_size(bag, "bag")
    odom: list[tuple[float, float, float, float]] = []
    map_odom: tuple[float, float, float] | None = None
    mount: tuple[float, float, float] | None = None
    try:
        with AnyReader([bag]) as reader:
            conns = [c for c in reader.connections if (c.msgtype == _ODOM and c.topic == odom_topic)
                     or (c.msgtype == _TF and c.topic in ("/tf", "/tf_static"))]
            if not any(c.msgtype == _ODOM for c in conns):
                have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise InputError.single(file, f"no nav_msgs/Odometry on '{odom_topic}' in the bag",
                                        hint="mapping needs the odometry to carry poses between scans; topics: "
                                             + ", ".join(have))
            for conn, stamp, raw in reader.messages(connections=conns):
                m: Any = reader.deserialize(raw, conn.msgtype)
                if conn.msgtype == _ODOM:
                    q = m.pose.pose
                    row = (_stamp(m.header, stamp), q.position.x, q.position.y, _yaw(q.orientation))
                    if all(math.isfinite(v) for v in row):  # a NaN pose carries nothing: left out
                        odom.append(row)
                    continue
                for tf in m.transforms:
                    par, child = tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/")
                    tr = tf.transform
                    pose = (float(tr.translation.x), float(tr.translation.y), _yaw(tr.rotation))
                    if not all(math.isfinite(v) for v in pose):
                        continue
                    if par == "map" and child == "odom" and map_odom is None:
                        map_odom = pose
                    elif par == "base_link" and child in ("laser", "scan", "lidar") and mount is None:
                        mount = pose
    except InputError:
        raise
    except Exception as exc:  # rosbags' own errors for damaged bags
        raise InputError.single(file, f"cannot read the bag: it is damaged or incomplete ({_reason(exc)})",
                                hint="is it a complete ROS 1 .bag or ROS 2 bag directory?") from None
    if len(odom) < 2:
        raise InputError.single(file, f"{len(odom)} odometry message(s) on '{odom_topic}'",
                                hint="mapping needs the odometry over the whole drive")
    if not frames:
        raise InputError.single(file, "no scans in the bag")
    a = np.array(sorted(odom), dtype=float)
    keep = np.concatenate([[True], np.diff(a[:, 0]) > 0])
    a = a[keep]
    return Drive(tuple(frames), a[:, 0], a[:, 1:], map_odom, mount)


def _reason(exc: Exception) -> str:
    """A reader's exception as a short reason (a bare ``KeyError: 516`` says nothing to a user)."""
    text = str(exc).strip()
    if isinstance(exc, (KeyError, IndexError)) or not text:
        return f"{type(exc).__name__} in the bag reader: a message refers to a record the bag does not hold"
    return text
