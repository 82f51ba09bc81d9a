"""ROS bags written with rosbags' writers (issue 15): ROS 2 (sqlite3 or mcap) and ROS 1.

:class:`BagStreams` holds a run's contents as plain arrays (SI units, poses ``x, y, heading``);
:func:`write_bag` turns them into ``sensor_msgs/LaserScan`` on ``/scan``, ``nav_msgs/Odometry``
on ``/odom`` and ``/ground_truth``, ``sensor_msgs/Imu`` on ``/imu``, ``tf2_msgs/TFMessage`` on
``/tf`` (``map -> odom``, ``odom -> base_link``) and ``/tf_static`` (``base_link -> laser``).
Stamps are the simulated clock (seconds from the run's start). The bag is written beside its
target and moved into place when complete, so a failed write leaves nothing half-made.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from reflectorcli.errors import UsageError

__all__ = ["BagStreams", "FORMATS", "STORAGES", "TOPICS", "bag_target", "write_bag"]

FORMATS = ("ros2", "ros1")
STORAGES = ("sqlite3", "mcap")
TOPICS = ("/scan", "/odom", "/imu", "/ground_truth", "/tf", "/tf_static")
_TF_MSG = "geometry_msgs/TransformStamped[] transforms\n"


@dataclass(frozen=True, eq=False)
class BagStreams:
    """A run's messages as arrays (one row per message)."""

    scan_t: NDArray[np.float64]
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    scan_time: float
    ranges: NDArray[np.float32]
    intensities: NDArray[np.float32]
    odom_t: NDArray[np.float64]
    #: the AGV's dead-reckoned pose in ``odom`` and its speeds ``v, w``
    odom_pose: NDArray[np.float64]
    odom_twist: NDArray[np.float64]
    #: relative odometer noise, gyro noise (rad/s)
    odom_std: tuple[float, float]
    imu_rate: NDArray[np.float64]
    imu_heading: NDArray[np.float64]
    #: gyro noise (rad/s), compass noise (rad)
    imu_std: tuple[float, float]
    truth_pose: NDArray[np.float64]
    truth_twist: NDArray[np.float64]
    #: ``map -> odom`` at each odometry time
    map_odom: NDArray[np.float64]
    #: ``base_link -> laser``: x, y, z
    laser_mount: tuple[float, float, float]


def bag_target(path: str | os.PathLike[str], fmt: str) -> Path:
    """Where the bag goes: a ROS 2 bag is the directory itself, a ROS 1 bag a ``.bag`` file
    (the suffix added when missing)."""
    p = Path(path)
    if fmt == "ros1" and p.suffix != ".bag":
        p = p.with_name(p.name + ".bag")
    return p


def _check_target(p: Path, fmt: str) -> None:
    if not p.exists():
        if not p.parent.exists():
            raise UsageError(f"cannot write the bag: folder {p.parent} does not exist")
        return
    is_bag = (p.is_dir() and (p / "metadata.yaml").is_file()) if fmt == "ros2" else p.is_file()
    if not is_bag:
        what = "a directory that is not a ROS 2 bag" if p.is_dir() else "a file that is not a ROS 2 bag directory"
        raise UsageError(f"--bag {p} exists and is {what if fmt == 'ros2' else 'a directory'}; not overwriting it",
                         hint="give a new path (an existing bag of the same format is replaced)")


def _time(ts: Any, t: float) -> Any:
    ns = int(round(t * 1e9))
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def write_bag(path: str | os.PathLike[str], streams: BagStreams, *, fmt: Literal["ros2", "ros1"] = "ros2",
              storage: Literal["sqlite3", "mcap"] = "sqlite3", progress: Any = None) -> Path:
    """Write ``streams`` as a bag at ``path`` (see :func:`bag_target`); returns where it went.

    ``progress``: called as ``progress(done, total)`` now and then.
    """
    if fmt not in FORMATS:
        raise UsageError(f"unknown bag format '{fmt}'", hint="use ros2 or ros1")
    if storage not in STORAGES:
        raise UsageError(f"unknown bag storage '{storage}'", hint="use sqlite3 or mcap")
    target = bag_target(path, fmt)
    _check_target(target, fmt)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    tmp = tmp_dir / target.name
    try:
        if fmt == "ros2":
            _write(tmp, streams, ros1=False, storage=storage, progress=progress)
        else:
            _write(tmp, streams, ros1=True, storage=storage, progress=progress)
        if target.exists():
            if target.is_dir():
                shutil.rmtree(target)
            else:
                target.unlink()
        os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return target


def _quat(ts: Any, h: float, ros1: bool) -> Any:
    return ts.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(h / 2), w=math.cos(h / 2))


def _write(path: Path, s: BagStreams, *, ros1: bool, storage: str, progress: Any) -> None:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        ts.register(get_types_from_msg(_TF_MSG, "tf2_msgs/msg/TFMessage"))
    T = ts.types
    Header, Vec3, Pose, Point = T["std_msgs/msg/Header"], T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Pose"], \
        T["geometry_msgs/msg/Point"]
    Twist, PoseCov, TwistCov = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/PoseWithCovariance"], \
        T["geometry_msgs/msg/TwistWithCovariance"]
    Odom, Imu, Scan = T["nav_msgs/msg/Odometry"], T["sensor_msgs/msg/Imu"], T["sensor_msgs/msg/LaserScan"]
    TFS, TFM, Transform = T["geometry_msgs/msg/TransformStamped"], T["tf2_msgs/msg/TFMessage"], \
        T["geometry_msgs/msg/Transform"]
    seq = [0]

    def header(t: float, frame: str) -> Any:
        if ros1:
            seq[0] += 1
            return Header(seq=seq[0], stamp=_time(ts, t), frame_id=frame)
        return Header(stamp=_time(ts, t), frame_id=frame)

    def tf(t: float, parent: str, child: str, x: float, y: float, z: float, h: float) -> Any:
        return TFS(header=header(t, parent), child_frame_id=child,
                   transform=Transform(translation=Vec3(x=x, y=y, z=z), rotation=_quat(ts, h, ros1)))

    def odom(t: float, frame: str, pose: NDArray[np.float64], twist: NDArray[np.float64],
             pcov: NDArray[np.float64], tcov: NDArray[np.float64]) -> Any:
        return Odom(header=header(t, frame), child_frame_id="base_link",
                    pose=PoseCov(pose=Pose(position=Point(x=float(pose[0]), y=float(pose[1]), z=0.0),
                                           orientation=_quat(ts, float(pose[2]), ros1)), covariance=pcov),
                    twist=TwistCov(twist=Twist(linear=Vec3(x=float(twist[0]), y=0.0, z=0.0),
                                               angular=Vec3(x=0.0, y=0.0, z=float(twist[1]))), covariance=tcov))

    zero36 = np.zeros(36)
    tcov_odom = np.zeros(36)
    tcov_odom[0] = s.odom_std[0] ** 2
    tcov_odom[35] = s.odom_std[1] ** 2
    pcov_odom = np.zeros(36)
    pcov_odom[0] = pcov_odom[7] = pcov_odom[35] = -1.0  # dead reckoning: unbounded; -1 says "unknown"
    imu_ori = np.zeros(9)
    imu_ori[8] = s.imu_std[1] ** 2
    imu_ori[0] = imu_ori[4] = 1e6  # roll and pitch are not measured
    imu_w = np.zeros(9)
    imu_w[8] = s.imu_std[0] ** 2
    no_acc = np.zeros(9)
    no_acc[0] = -1.0  # no accelerometer (REP 145: covariance[0] = -1)

    msgs: list[tuple[float, int, str, Any]] = []  # t, order, topic, message
    for k, t in enumerate(s.scan_t.tolist()):
        n = s.ranges.shape[1]
        msgs.append((t, 0, "/scan", Scan(
            header=header(t, "laser"), angle_min=s.angle_min, angle_max=s.angle_min + s.angle_increment * (n - 1),
            angle_increment=s.angle_increment, time_increment=0.0, scan_time=s.scan_time, range_min=s.range_min,
            range_max=s.range_max, ranges=np.asarray(s.ranges[k], dtype=np.float32),
            intensities=np.asarray(s.intensities[k], dtype=np.float32))))
    for k, t in enumerate(s.odom_t.tolist()):
        p, tw = s.odom_pose[k], s.odom_twist[k]
        msgs.append((t, 1, "/odom", odom(t, "odom", p, tw, pcov_odom, tcov_odom)))
        msgs.append((t, 2, "/imu", Imu(header=header(t, "base_link"), orientation=_quat(ts, float(s.imu_heading[k]), ros1),
                                        orientation_covariance=imu_ori,
                                        angular_velocity=Vec3(x=0.0, y=0.0, z=float(s.imu_rate[k])),
                                        angular_velocity_covariance=imu_w,
                                        linear_acceleration=Vec3(x=0.0, y=0.0, z=0.0),
                                        linear_acceleration_covariance=no_acc)))
        msgs.append((t, 3, "/ground_truth", odom(t, "map", s.truth_pose[k], s.truth_twist[k], zero36, zero36)))
        mo = s.map_odom[k]
        msgs.append((t, 4, "/tf", TFM(transforms=[
            tf(t, "map", "odom", float(mo[0]), float(mo[1]), 0.0, float(mo[2])),
            tf(t, "odom", "base_link", float(p[0]), float(p[1]), 0.0, float(p[2]))])))
    t0 = float(min(s.scan_t[0] if len(s.scan_t) else 0.0, s.odom_t[0] if len(s.odom_t) else 0.0))
    static = TFM(transforms=[tf(t0, "base_link", "laser", *s.laser_mount, 0.0)])
    msgs.sort(key=lambda m: (m[0], m[1]))
    types = {"/scan": Scan.__msgtype__, "/odom": Odom.__msgtype__, "/imu": Imu.__msgtype__,
             "/ground_truth": Odom.__msgtype__, "/tf": TFM.__msgtype__, "/tf_static": TFM.__msgtype__}
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    total = len(msgs) + 1
    if ros1:
        from rosbags.rosbag1 import Writer as W1

        with W1(path) as w1:
            conns = {tp: w1.add_connection(tp, mt, typestore=ts, latching=1 if tp == "/tf_static" else None)
                     for tp, mt in types.items()}
            w1.write(conns["/tf_static"], _ns(t0), ser(static, TFM.__msgtype__))
            for k, (t, _o, tp, m) in enumerate(msgs):
                w1.write(conns[tp], _ns(t), ser(m, types[tp]))
                if progress is not None and k % 2000 == 0:
                    progress(k + 1, total)
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as W2

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with W2(path, version=9, storage_plugin=plugin) as w2:
            conns = {tp: w2.add_connection(tp, mt, typestore=ts) for tp, mt in types.items()}
            w2.write(conns["/tf_static"], _ns(t0), ser(static, TFM.__msgtype__))
            for k, (t, _o, tp, m) in enumerate(msgs):
                w2.write(conns[tp], _ns(t), ser(m, types[tp]))
                if progress is not None and k % 2000 == 0:
                    progress(k + 1, total)
    if progress is not None:
        progress(total, total)


def _ns(t: float) -> int:
    return int(round(t * 1e9))
