"""Real lidar logs (:func:`read_log`) -> :class:`LaserFrame` sweeps.

- **ROS 1 bags** (``*.bag``) and **ROS 2 bags** (a directory with ``metadata.yaml``, or its
  ``*.db3``/``*.mcap`` file), read with ``rosbags.highlevel.AnyReader`` (no ROS install):
  ``sensor_msgs/msg/LaserScan`` messages of one topic (``topic=`` picks it when there are several).
- **CSV** with the header ``angle_deg,range_m,intensity`` (one beam per row). Frames are told
  apart by an optional integer ``frame`` column, or, without it, by blank lines between frames.
  An optional ``t_s`` column gives each frame's time (the first row of the frame counts);
  otherwise the frame's time is its index. ``#`` starts a comment line. Beams without a return
  may have an empty, ``nan`` or ``inf`` range.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.errors import InputError, Issue, did_you_mean
from reflectorcli.io.files import check_size, read_text

__all__ = [
    "CSV_COLUMNS",
    "LaserFrame",
    "Motion",
    "read_motion",
    "read_log",
    "read_bag",
    "read_csv",
]


CSV_COLUMNS = ("angle_deg", "range_m", "intensity")


_LASERSCAN = "sensor_msgs/msg/LaserScan"


@dataclass(frozen=True, eq=False)
class LaserFrame:
    """One lidar sweep: beam angles (rad, CCW from forward), ranges (m, NaN = no return),
    intensities (NaN when the log has none), time ``t`` (s)."""

    t: float
    angles: NDArray[np.float64]
    ranges: NDArray[np.float64]
    intensities: NDArray[np.float64]
    range_min: float = 0.0
    range_max: float = math.inf


@dataclass(frozen=True, eq=False)
class Motion:
    """How a recording says the AGV moved (issue 25): ``odom_pose (M, 3)`` the base's pose
    ``x, y, heading`` in the ``odom`` frame at ``odom_t`` (from ``/odom``, else the ``odom ->
    base_link`` transforms of ``/tf``); ``map_odom (K, 3)`` the ``map -> odom`` transforms of
    ``/tf`` at ``map_odom_t``; ``mount`` the lidar in the base frame (``base_link -> laser`` of
    ``/tf_static``: x, y, heading), or None when the bag has none."""

    odom_t: NDArray[np.float64]
    odom_pose: NDArray[np.float64]
    map_odom_t: NDArray[np.float64]
    map_odom: NDArray[np.float64]
    mount: tuple[float, float, float] | None

    def odom_at(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The base's odom pose at times ``t`` (linear in x, y and the unwrapped heading; held
        before the first and after the last message); NaN rows when there is no odometry."""
        t = np.asarray(t, float)
        if not len(self.odom_t):
            return np.full((len(t), 3), np.nan)
        h = np.unwrap(self.odom_pose[:, 2])
        out = np.stack([np.interp(t, self.odom_t, self.odom_pose[:, 0]),
                        np.interp(t, self.odom_t, self.odom_pose[:, 1]),
                        np.interp(t, self.odom_t, h)], 1)
        out[:, 2] = (out[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return out


def _yaw(q: Any) -> float:
    """Heading of a quaternion (rotation about z)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def read_motion(path: str | os.PathLike[str]) -> Motion | None:
    """The odometry and transforms of a bag (:class:`Motion`); None for a CSV log or a bag with
    neither ``/odom`` nor ``/tf``. Damaged messages raise :class:`InputError`."""
    p = Path(path)
    if p.suffix.lower() == ".csv" or not (p.suffix == ".bag" or _ros2_bag_dir(p) is not None):
        return None
    from rosbags.highlevel import AnyReader

    bag = _ros2_bag_dir(p) or p
    odom: list[tuple[float, float, float, float]] = []
    tf_odom: list[tuple[float, float, float, float]] = []
    map_odom: list[tuple[float, float, float, float]] = []
    mount: tuple[float, float, float] | None = None
    try:
        with AnyReader([bag]) as reader:
            conns = [c for c in reader.connections
                     if (c.topic == "/odom" and c.msgtype == "nav_msgs/msg/Odometry")
                     or (c.topic in ("/tf", "/tf_static") and c.msgtype == "tf2_msgs/msg/TFMessage")]
            if not any(c.topic in ("/odom", "/tf") for c in conns):
                return None
            for conn, stamp, raw in reader.messages(connections=conns):
                m: Any = reader.deserialize(raw, conn.msgtype)
                if conn.topic == "/odom":
                    hs = m.header.stamp
                    t = hs.sec + hs.nanosec * 1e-9 if (hs.sec or hs.nanosec) else stamp * 1e-9
                    pp = m.pose.pose
                    odom.append((float(t), float(pp.position.x), float(pp.position.y), _yaw(pp.orientation)))
                    continue
                for tr in m.transforms:
                    hs = tr.header.stamp
                    t = hs.sec + hs.nanosec * 1e-9 if (hs.sec or hs.nanosec) else stamp * 1e-9
                    v, q = tr.transform.translation, tr.transform.rotation
                    row = (float(t), float(v.x), float(v.y), _yaw(q))
                    parent, child = tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/")
                    if conn.topic == "/tf_static":
                        if parent == "base_link" and child in ("laser", "lidar", "base_laser", "scan"):
                            mount = row[1:]
                    elif parent == "map" and child == "odom":
                        map_odom.append(row)
                    elif parent == "odom" and child == "base_link":
                        tf_odom.append(row)
    except InputError:
        raise
    except Exception as exc:  # rosbags raises its own error types for damaged bags
        raise InputError.single(str(p), f"cannot read the bag's odometry: {type(exc).__name__}: {exc}",
                                hint="is it a complete ROS 1 .bag or ROS 2 bag directory?") from None
    src = odom or tf_odom

    def arr(rows: list[tuple[float, float, float, float]]) -> NDArray[np.float64]:
        a = np.array(rows, float).reshape(-1, 4)
        return a[np.argsort(a[:, 0], kind="stable")]

    o, mo = arr(src), arr(map_odom)
    return Motion(o[:, 0].copy(), o[:, 1:].copy(), mo[:, 0].copy(), mo[:, 1:].copy(), mount)


def _ros2_bag_dir(path: Path) -> Path | None:
    if path.is_dir() and (path / "metadata.yaml").exists():
        return path
    if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
        return path.parent
    return None


def read_log(path: str | os.PathLike[str], *, topic: str | None = None) -> list[LaserFrame]:
    """Frames of a lidar log: ROS 1 bag, ROS 2 bag (directory, ``.db3`` or ``.mcap``) or CSV."""
    p = Path(path)
    if not p.exists():
        raise InputError.single(str(p), "log not found", hint="check the path")
    from reflectorcli.io.kinds import refuse_other_kind

    refuse_other_kind(p, ("bag", "lidar-csv"), takes="a lidar log (a ROS 1/2 bag or a CSV log) is expected here")
    if p.suffix.lower() == ".csv":
        return read_csv(p)
    if p.suffix == ".bag" or _ros2_bag_dir(p) is not None:
        return read_bag(p, topic=topic)
    if p.is_dir():
        raise InputError.single(str(p), "directory is not a ROS 2 bag (no metadata.yaml)",
                                hint="give a ROS 2 bag directory, a ROS 1 .bag file or a .csv log")
    raise InputError.single(str(p), f"unknown log format '{p.suffix or p.name}'",
                            hint="supported: ROS 1 .bag, ROS 2 bag directory (.db3/.mcap), .csv")


def read_bag(path: str | os.PathLike[str], *, topic: str | None = None) -> list[LaserFrame]:
    """``LaserScan`` frames of one topic of a ROS 1 or ROS 2 bag, in recording order."""
    from rosbags.highlevel import AnyReader

    p = Path(path)
    bag = _ros2_bag_dir(p) or p
    file = str(p)
    check_size(bag, "log")
    if bag.is_dir() and (bag / "metadata.yaml").is_file():  # read by rosbags: its aliases counted first
        from reflectorcli.io.yamlio import load_marked

        load_marked(bag / "metadata.yaml", what="bag metadata file", example_key="rosbag2_bagfile_information")
    frames: list[LaserFrame] = []
    try:
        with AnyReader([bag]) as reader:
            scans = [c for c in reader.connections if c.msgtype == _LASERSCAN]
            topics = sorted({c.topic for c in scans})
            if not topics:
                have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise InputError.single(file, "no sensor_msgs/LaserScan topic in the bag",
                                        hint="topics: " + (", ".join(have) or "none"))
            if topic is None:
                if len(topics) > 1:
                    raise InputError.single(file, f"{len(topics)} LaserScan topics: " + ", ".join(topics),
                                            hint="choose one with --topic")
                topic = topics[0]
            elif topic not in topics:
                guess = did_you_mean(topic, topics)
                raise InputError.single(file, f"no LaserScan topic '{topic}'",
                                        hint=f"did you mean '{guess}'?" if guess else "topics: " + ", ".join(topics))
            conns = [c for c in scans if c.topic == topic]
            skipped = 0
            for conn, stamp, raw in reader.messages(connections=conns):
                m: Any = reader.deserialize(raw, conn.msgtype)
                head = (float(m.angle_min), float(m.angle_increment), float(m.range_min), float(m.range_max))
                if not all(np.isfinite(head)) or not float(m.range_max) > 0:
                    skipped += 1  # a scan with no usable angles or ranges: a skipped frame, counted
                    continue
                rng = np.asarray(m.ranges, np.float64)
                n = len(rng)
                ang = float(m.angle_min) + float(m.angle_increment) * np.arange(n, dtype=np.float64)
                inten = np.asarray(m.intensities, np.float64)
                if len(inten) != n:
                    inten = np.full(n, np.nan)
                hs = m.header.stamp
                t = hs.sec + hs.nanosec * 1e-9 if (hs.sec or hs.nanosec) else stamp * 1e-9
                rmin, rmax = float(m.range_min), float(m.range_max)
                bad = ~np.isfinite(rng) | (rng < rmin) | (rng > rmax)
                frames.append(LaserFrame(float(t), ang, np.where(bad, np.nan, rng), inten, rmin, rmax))
            if skipped:
                import warnings

                warnings.warn(f"{file}: {skipped:,} scan(s) with a non-finite angle or range limit skipped",
                              stacklevel=2)
    except InputError:
        raise
    except Exception as exc:  # rosbags raises its own error types for damaged bags
        raise InputError.single(file, f"cannot read the bag: it is damaged or incomplete ({_reason(exc)})",
                                hint="is it a complete ROS 1 .bag or ROS 2 bag directory?") from None
    return frames


def read_csv(path: str | os.PathLike[str]) -> list[LaserFrame]:
    """Frames of a CSV log (see the module docstring for the framing)."""
    file = str(path)
    text = read_text(path, "CSV log")
    lines = text.splitlines()
    head_no = next((k for k, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")), None)
    hint = "the first line names the columns: angle_deg,range_m,intensity[,frame][,t_s]"
    if head_no is None:
        raise InputError.single(file, "CSV log is empty", hint=hint)
    header = [h.strip() for h in next(csv.reader([lines[head_no]]))]
    issues: list[Issue] = []
    for name in CSV_COLUMNS:
        if name not in header:
            guess = did_you_mean(name, header)
            issues.append(Issue(file, head_no + 1, "header", f"missing column '{name}'",
                                f"did you mean to name '{guess}' '{name}'?" if guess else hint))
    for h in header:
        if h not in (*CSV_COLUMNS, "frame", "t_s"):
            guess = did_you_mean(h, (*CSV_COLUMNS, "frame", "t_s"))
            issues.append(Issue(file, head_no + 1, "header", f"unknown column '{h}'",
                                f"did you mean '{guess}'?" if guess else hint))
    if issues:
        raise InputError(issues)
    col = {h: k for k, h in enumerate(header)}
    has_frame = "frame" in col
    rows: list[tuple[int, float, float, float, float]] = []  # frame key, angle, range, intensity, t
    frame_key = 0
    gap = False
    for ln_no in range(head_no + 1, len(lines)):
        raw = lines[ln_no]
        if not raw.strip():
            gap = True
            continue
        if raw.lstrip().startswith("#"):
            continue
        if gap and not has_frame and rows:
            frame_key += 1
        gap = False
        cells = next(csv.reader([raw]))
        if len(cells) != len(header):
            issues.append(Issue(file, ln_no + 1, f"row {ln_no + 1}", f"{len(cells)} cells, header has {len(header)}"))
            continue
        vals: dict[str, float] = {}
        for name, k in col.items():
            cell = cells[k].strip()
            if name == "range_m" and cell.lower() in ("", "nan", "inf", "+inf"):
                vals[name] = math.nan
                continue
            try:
                vals[name] = float(cell)
            except ValueError:
                issues.append(Issue(file, ln_no + 1, name, f"not a number: {cell!r}"))
                continue
            if not math.isfinite(vals[name]):
                issues.append(Issue(file, ln_no + 1, name, f"must be finite, got {cell!r}"))
        if len(vals) != len(col):
            continue
        if has_frame:
            if vals["frame"] != int(vals["frame"]):
                issues.append(Issue(file, ln_no + 1, "frame", f"frame must be an integer, got {cells[col['frame']]!r}"))
                continue
            key = int(vals["frame"])
        else:
            key = frame_key
        if not math.isnan(vals["range_m"]) and vals["range_m"] < 0:
            issues.append(Issue(file, ln_no + 1, "range_m", f"range must not be negative, got {vals['range_m']}"))
            continue
        rows.append((key, vals["angle_deg"], vals["range_m"], vals["intensity"], vals.get("t_s", math.nan)))
        if len(issues) > 200:
            break
    if issues:
        raise InputError(issues)
    if not rows:
        raise InputError.single(file, "CSV log has no beams", line=head_no + 1, hint=hint)
    arr = np.array(rows, float)
    keys = arr[:, 0].astype(np.int64)
    frames: list[LaserFrame] = []
    # frames in order of first appearance; beams of a frame sorted by angle
    _, first = np.unique(keys, return_index=True)
    for fi, start in enumerate(np.sort(first)):
        sel = keys == keys[start]
        a = arr[sel]
        a = a[np.argsort(a[:, 1], kind="stable")]
        t = float(a[0, 4]) if "t_s" in col else float(fi)
        frames.append(LaserFrame(t, np.radians(a[:, 1]), a[:, 2], a[:, 3]))
    return frames


# ============================================================================= extraction



def _reason(exc: Exception) -> str:
    """A reader's exception as a short reason (a bare ``KeyError: 516`` says nothing to a user)."""
    text = str(exc).strip()
    if isinstance(exc, (KeyError, IndexError)) or not text:
        return f"{type(exc).__name__} in the bag reader: a message refers to a record the bag does not hold"
    return text
