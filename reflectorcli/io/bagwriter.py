"""ROS bags written with rosbags' writers (issue 15): ROS 2 (sqlite3 or mcap) and ROS 1.

:class:`BagStreams` holds a run's contents as plain arrays (SI units, poses ``x, y, heading``);
:func:`write_bag` turns them into ``sensor_msgs/LaserScan`` on ``/scan``, ``nav_msgs/Odometry``
on ``/odom`` and ``/ground_truth``, ``sensor_msgs/Imu`` on ``/imu``, ``tf2_msgs/TFMessage`` on
``/tf`` (``map -> odom``, ``odom -> base_link``) and ``/tf_static`` (``base_link -> laser``).
Stamps are the simulated clock (seconds from the run's start). The bag is written beside its
target and moved into place when complete, so a failed write leaves nothing half-made.

What real tools need, and how it is met:

- rosbag2 metadata **version 8** by default (``ros_distro`` humble, iron or jazzy): ROS 2 Humble
  and Iron read ``offered_qos_profiles`` as a YAML *string* and refuse version 9's list ("bad
  conversion"); ``kilted`` (and rolling) write version 9.
- every topic carries the QoS its publisher would offer (:data:`TOPIC_QOS`), so ``ros2 bag play``
  republishes it that way: ``/tf_static`` reliable, transient local, depth 1 (tf2's static
  broadcaster), so late-joining tf2 listeners still get ``base_link -> laser``; ``/scan`` and
  ``/imu`` as sensor data (best effort, depth 5); ``/odom``, ``/ground_truth`` and ``/tf``
  reliable, volatile (``/tf`` depth 100 as tf2's broadcaster).
- ``/odom`` pose covariance by ``nav_msgs/Odometry``'s convention (row-major 6x6 over x, y, z,
  roll, pitch, yaw; no "-1 = unknown", which is ``sensor_msgs/Imu``'s): dead reckoning's
  growing x/y variance ``(odometer noise x distance)^2`` and yaw variance from the integrated gyro
  noise, and a large variance (1e6) for z, roll and pitch, which a planar vehicle does not measure.
- ROS 1 ``header.seq`` counts per topic (as each publisher does), not over the whole bag.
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

__all__ = ["BagStreams", "FORMATS", "STORAGES", "TOPICS", "ROS_DISTROS", "TOPIC_QOS", "UNMEASURED_VAR",
           "bag_target", "check_target", "write_bag", "odom_pose_covariance"]

FORMATS = ("ros2", "ros1")
STORAGES = ("sqlite3", "mcap")
TOPICS = ("/scan", "/odom", "/imu", "/ground_truth", "/tf", "/tf_static")
_TF_MSG = "geometry_msgs/TransformStamped[] transforms\n"
#: rosbag2 metadata version each ROS 2 distribution reads (the first is the default).
ROS_DISTROS = {"humble": 8, "iron": 8, "jazzy": 8, "kilted": 9, "rolling": 9}
#: offered QoS per topic: (reliability, durability, depth); history keep-last, liveliness automatic
TOPIC_QOS = {
    "/scan": ("best_effort", "volatile", 5),
    "/odom": ("reliable", "volatile", 10),
    "/imu": ("best_effort", "volatile", 5),
    "/ground_truth": ("reliable", "volatile", 10),
    "/tf": ("reliable", "volatile", 100),
    "/tf_static": ("reliable", "transient_local", 1),
}
#: variance written for what a planar vehicle does not measure (z, roll, pitch)
UNMEASURED_VAR = 1e6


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


def check_target(p: Path, fmt: str) -> None:
    """Refuse, before any work, a bag target that is not a bag of ``fmt``: an existing folder
    that is not a ROS 2 bag, a file that is not a ROS 1 bag (``#ROSBAG V2.0``). A missing parent
    folder is created by :func:`write_bag`, as for every output."""
    if not p.exists():
        return
    if fmt == "ros2":
        is_bag = p.is_dir() and (p / "metadata.yaml").is_file()
    else:
        is_bag = p.is_file() and (p.stat().st_size == 0 or _ros1_magic(p))
    if not is_bag:
        what = ("a directory that is not a ROS 2 bag" if p.is_dir() else "a file that is not a ROS 2 bag directory") \
            if fmt == "ros2" else ("a directory" if p.is_dir() else "a file that is not a ROS 1 bag")
        raise UsageError(f"--bag {p} exists and is {what}; not overwriting it",
                         hint="give a new path (an existing bag of the same format is replaced)")


def _ros1_magic(p: Path) -> bool:
    try:
        with open(p, "rb") as fh:
            return fh.read(13) == b"#ROSBAG V2.0\n"
    except OSError:
        return False


_check_target = check_target


def _time(ts: Any, t: float) -> Any:
    ns = int(round(t * 1e9))
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _qos(topic: str) -> Any:
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    rel, dur, depth = TOPIC_QOS[topic]
    zero = QosTime(sec=0, nsec=0)  # rmw's default: no deadline, no lifespan, no lease
    return Qos(history=QosHistory.KEEP_LAST, depth=depth,
               reliability=QosReliability.RELIABLE if rel == "reliable" else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if dur == "transient_local" else QosDurability.VOLATILE,
               deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


def odom_pose_covariance(pose: NDArray[np.float64], t: NDArray[np.float64], odom_std: tuple[float, float]
                         ) -> NDArray[np.float64]:
    """Row-major 6x6 pose covariances (one row of 36 per message) of dead-reckoned ``pose``
    (``x, y, heading`` at times ``t``): x and y variance ``(relative odometer noise x distance
    driven)^2`` (at least 1e-9 m^2), yaw variance the gyro's white noise integrated over the
    samples, z, roll and pitch :data:`UNMEASURED_VAR`."""
    n = len(t)
    cov = np.zeros((n, 36))
    if n == 0:
        return cov
    step = np.hypot(np.diff(pose[:, 0], prepend=pose[0, 0]), np.diff(pose[:, 1], prepend=pose[0, 1]))
    dist = np.cumsum(step)
    dt = np.diff(t, prepend=t[0])
    var_xy = np.maximum((odom_std[0] * dist) ** 2, 1e-9)
    var_yaw = np.maximum(np.cumsum((odom_std[1] * dt) ** 2), 1e-12)
    cov[:, 0] = cov[:, 7] = var_xy
    cov[:, 14] = cov[:, 21] = cov[:, 28] = UNMEASURED_VAR
    cov[:, 35] = var_yaw
    return cov


def write_bag(path: str | os.PathLike[str], streams: BagStreams, *, fmt: Literal["ros2", "ros1"] = "ros2",
              storage: Literal["sqlite3", "mcap"] = "sqlite3", progress: Any = None,
              ros_distro: str = "humble") -> Path:
    """Write ``streams`` as a bag at ``path`` (see :func:`bag_target`); returns where it went.

    ``ros_distro`` picks the rosbag2 metadata version (:data:`ROS_DISTROS`; ROS 2 bags only).
    ``progress``: called as ``progress(done, total)`` now and then.
    """
    if ros_distro not in ROS_DISTROS:
        raise UsageError(f"unknown ROS distribution '{ros_distro}'", hint=f"use one of {', '.join(ROS_DISTROS)}")
    if fmt not in FORMATS:
        raise UsageError(f"unknown bag format '{fmt}'", hint="use ros2 or ros1")
    if storage not in STORAGES:
        raise UsageError(f"unknown bag storage '{storage}'", hint="use sqlite3 or mcap")
    target = bag_target(path, fmt)
    _check_target(target, fmt)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    tmp = tmp_dir / target.name
    try:
        if fmt == "ros2":
            _write(tmp, streams, ros1=False, storage=storage, progress=progress, version=ROS_DISTROS[ros_distro])
        else:
            _write(tmp, streams, ros1=True, storage=storage, progress=progress, version=0)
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


def _write(path: Path, s: BagStreams, *, ros1: bool, storage: str, progress: Any, version: int) -> None:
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
    seq = dict.fromkeys(TOPICS, 0)  # ROS 1: each publisher counts its own messages

    def header(t: float, frame: str, topic: str, bump: bool = True) -> Any:
        if ros1:
            if bump:
                seq[topic] += 1
            return Header(seq=seq[topic], stamp=_time(ts, t), frame_id=frame)
        return Header(stamp=_time(ts, t), frame_id=frame)

    def tf(t: float, parent: str, child: str, x: float, y: float, z: float, h: float, topic: str) -> Any:
        # the transforms of one TFMessage share their message's number
        return TFS(header=header(t, parent, topic, bump=False), child_frame_id=child,
                   transform=Transform(translation=Vec3(x=x, y=y, z=z), rotation=_quat(ts, h, ros1)))

    def odom(t: float, frame: str, pose: NDArray[np.float64], twist: NDArray[np.float64],
             pcov: NDArray[np.float64], tcov: NDArray[np.float64], topic: str) -> Any:
        return Odom(header=header(t, frame, topic), child_frame_id="base_link",
                    pose=PoseCov(pose=Pose(position=Point(x=float(pose[0]), y=float(pose[1]), z=0.0),
                                           orientation=_quat(ts, float(pose[2]), ros1)), covariance=pcov),
                    twist=TwistCov(twist=Twist(linear=Vec3(x=float(twist[0]), y=0.0, z=0.0),
                                               angular=Vec3(x=0.0, y=0.0, z=float(twist[1]))), covariance=tcov))

    zero36 = np.zeros(36)
    tcov_odom = np.zeros(36)
    tcov_odom[0] = s.odom_std[0] ** 2
    tcov_odom[35] = s.odom_std[1] ** 2
    pcov_odom = odom_pose_covariance(np.asarray(s.odom_pose, dtype=float).reshape(-1, 3),
                                     np.asarray(s.odom_t, dtype=float), s.odom_std)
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
            header=header(t, "laser", "/scan"), angle_min=s.angle_min, angle_max=s.angle_min + s.angle_increment * (n - 1),
            angle_increment=s.angle_increment, time_increment=0.0, scan_time=s.scan_time, range_min=s.range_min,
            range_max=s.range_max, ranges=np.asarray(s.ranges[k], dtype=np.float32),
            intensities=np.asarray(s.intensities[k], dtype=np.float32))))
    for k, t in enumerate(s.odom_t.tolist()):
        p, tw = s.odom_pose[k], s.odom_twist[k]
        msgs.append((t, 1, "/odom", odom(t, "odom", p, tw, pcov_odom[k], tcov_odom, "/odom")))
        msgs.append((t, 2, "/imu", Imu(header=header(t, "base_link", "/imu"), orientation=_quat(ts, float(s.imu_heading[k]), ros1),
                                        orientation_covariance=imu_ori,
                                        angular_velocity=Vec3(x=0.0, y=0.0, z=float(s.imu_rate[k])),
                                        angular_velocity_covariance=imu_w,
                                        linear_acceleration=Vec3(x=0.0, y=0.0, z=0.0),
                                        linear_acceleration_covariance=no_acc)))
        msgs.append((t, 3, "/ground_truth", odom(t, "map", s.truth_pose[k], s.truth_twist[k], zero36, zero36,
                                                 "/ground_truth")))
        mo = s.map_odom[k]
        if ros1:
            seq["/tf"] += 1
        msgs.append((t, 4, "/tf", TFM(transforms=[
            tf(t, "map", "odom", float(mo[0]), float(mo[1]), 0.0, float(mo[2]), "/tf"),
            tf(t, "odom", "base_link", float(p[0]), float(p[1]), 0.0, float(p[2]), "/tf")])))
    t0 = float(min(s.scan_t[0] if len(s.scan_t) else 0.0, s.odom_t[0] if len(s.odom_t) else 0.0))
    if ros1:
        seq["/tf_static"] += 1
    static = TFM(transforms=[tf(t0, "base_link", "laser", *s.laser_mount, 0.0, "/tf_static")])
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
        with W2(path, version=9 if version == 9 else 8, storage_plugin=plugin) as w2:
            conns = {tp: w2.add_connection(tp, mt, typestore=ts, offered_qos_profiles=[_qos(tp)])
                     for tp, mt in types.items()}
            w2.write(conns["/tf_static"], _ns(t0), ser(static, TFM.__msgtype__))
            for k, (t, _o, tp, m) in enumerate(msgs):
                w2.write(conns[tp], _ns(t), ser(m, types[tp]))
                if progress is not None and k % 2000 == 0:
                    progress(k + 1, total)
    if progress is not None:
        progress(total, total)


def _ns(t: float) -> int:
    return int(round(t * 1e9))
