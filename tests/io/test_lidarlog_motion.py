"""``read_motion``: /odom, /tf (map -> odom, odom -> base_link) and /tf_static (the mount) of a
bag the simulator wrote, read back; none from a CSV or a bag without them; and ``scan --map``
tracking that bag from start to end with no wrong pose."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from helpers_bags import bag_mission
from helpers_cli import run_cli
from reflectorcli.io.lidarlog import read_log, read_motion
from reflectorcli.sim import load_mission
from reflectorcli.sim.recording import record_run

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "bags"


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("motion")
    mp = bag_mission(d)
    mission = load_mission(mp)
    out = {}
    for fmt in ("ros2", "ros1"):
        _, path = record_run(mission, d / f"run-{fmt}", fmt=fmt)
        out[fmt] = path
    return mission, mp, out


@pytest.mark.parametrize("fmt", ["ros2", "ros1"])
def test_motion_read_back(drive, fmt):
    from rosbags.highlevel import AnyReader

    mission, _, paths = drive
    m = read_motion(paths[fmt])
    assert m is not None
    assert m.mount == pytest.approx((mission.topo.lidar.mount_x, 0.0, 0.0), abs=1e-9)
    assert len(m.odom_t) > 10 and np.all(np.diff(m.odom_t) >= 0)
    assert len(m.map_odom_t) == len(m.odom_t)
    # map -> odom composed with odom -> base_link is the AGV's belief; against /ground_truth
    truth = []
    with AnyReader([paths[fmt]]) as r:
        conns = [c for c in r.connections if c.topic == "/ground_truth"]
        for conn, _, raw in r.messages(connections=conns):
            g = r.deserialize(raw, conn.msgtype).pose.pose
            truth.append((g.position.x, g.position.y))
    mo, o = m.map_odom[0], m.odom_pose[0]
    c, s = math.cos(mo[2]), math.sin(mo[2])
    belief = (mo[0] + c * o[0] - s * o[1], mo[1] + s * o[0] + c * o[1])
    assert belief == pytest.approx(truth[0], abs=0.05)
    # interpolation holds the ends and passes through the samples
    t = m.odom_t[[0, len(m.odom_t) // 2, -1]]
    assert m.odom_at(t) == pytest.approx(m.odom_pose[[0, len(m.odom_t) // 2, -1]], abs=1e-9)
    assert m.odom_at(np.array([m.odom_t[-1] + 5.0]))[0] == pytest.approx(m.odom_pose[-1], abs=1e-9)


def test_no_motion_in_csv_or_scan_only_bags(tmp_path):
    csv = tmp_path / "s.csv"
    csv.write_text("angle_deg,range_m,intensity\n0,1,2\n")
    assert read_motion(csv) is None
    bag = REAL / "ref_707.bag"
    if not bag.exists():
        pytest.skip("no real bags here")
    assert read_motion(bag) is None
    assert len(read_log(bag)) > 0


def test_scan_map_tracks_the_simulated_drive(drive):
    """Without a prior, with the right one and with one a quarter turn off: every kept pose is the
    truth's. The line map is periodic (poles 1 m apart along one road): one spacing on looks the
    same, so frames are refused as ambiguous rather than answered (tests/localize/test_track.py
    tracks a lane that is not periodic from start to end)."""
    mission, mp, paths = drive
    from rosbags.highlevel import AnyReader

    gt = []
    with AnyReader([paths["ros2"]]) as r:
        conns = [c for c in r.connections if c.topic == "/ground_truth"]
        for conn, _, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, conn.msgtype)
            q = msg.pose.pose.orientation
            gt.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, msg.pose.pose.position.x,
                       msg.pose.pose.position.y, math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)))
    gt = np.array(gt)
    mx = mission.topo.lidar.mount_x

    def truth(t):
        h = np.interp(t, gt[:, 0], np.unwrap(gt[:, 3]))
        return (np.interp(t, gt[:, 0], gt[:, 1]) + mx * math.cos(h), np.interp(t, gt[:, 0], gt[:, 2]) + mx * math.sin(h), h)

    p0 = truth(gt[0, 0])
    for extra in ([], ["--prior", f"{p0[0]},{p0[1]},{math.degrees(p0[2])}"],
                  ["--prior", f"{p0[0]},{p0[1]},{math.degrees(p0[2]) + 90}"]):
        res = run_cli("scan", paths["ros2"], "--map", mission.topo.source, "--json", *extra)
        assert res.exit_code == 0, res.stderr
        poses = res.json()["poses"]
        assert poses and all(p["reason"] for p in poses if not p["ok"])
        for p in poses:
            if p["ok"]:
                x, y, h = truth(p["t"])
                assert math.hypot(p["x"] - x, p["y"] - y) < 0.1, (extra, p)
                assert abs(math.remainder(math.radians(p["heading_deg"]) - h, 2 * math.pi)) < math.radians(2)
        refused = [p["reason"] for p in poses if not p["ok"]]
        assert refused.count("ambiguous") >= 0.5 * len(refused), (extra, set(refused))
