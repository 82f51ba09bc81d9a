"""Bags that ROS 2 Humble, Iron and Jazzy read (issue 21): metadata version 8 with the QoS as a
YAML string (as Humble's parser reads it), offered QoS per topic, ``/odom`` covariance by its
message's convention, ROS 1 ``seq`` per topic, and the MCAP file through the ``mcap`` readers."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from helpers_bags import bag_mission
from helpers_cli import run_cli
from reflectorcli.io.bagwriter import TOPIC_QOS, TOPICS, UNMEASURED_VAR
from reflectorcli.sim import load_mission
from reflectorcli.sim.recording import record_run


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags21")
    mission = load_mission(bag_mission(d))
    out = {}
    for fmt, storage, distro in (("ros2", "sqlite3", "humble"), ("ros2", "mcap", "humble"),
                                 ("ros2", "sqlite3", "kilted"), ("ros1", "sqlite3", "humble")):
        _res, path = record_run(mission, d / f"b-{fmt}-{storage}-{distro}", fmt=fmt, storage=storage,
                                ros_distro=distro)
        out[(fmt, storage, distro)] = path
    return out


def _humble_metadata(path):
    """metadata.yaml read the way rosbag2 Humble's YAML decoder does: plain YAML, and each
    topic's offered_qos_profiles a *string* that is itself YAML (a list of profiles)."""
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {}
    for t in info["topics_with_message_count"]:
        meta = t["topic_metadata"]
        qos = meta["offered_qos_profiles"]
        assert isinstance(qos, str), "Humble reads offered_qos_profiles as std::string ('bad conversion' otherwise)"
        topics[meta["name"]] = (meta, yaml.safe_load(qos), t["message_count"])
    return info, topics


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_metadata_is_version_8_with_qos_strings_humble_can_read(recorded, storage):
    info, topics = _humble_metadata(recorded[("ros2", storage, "humble")])
    assert info["version"] == 8
    assert info["storage_identifier"] == storage
    assert set(topics) == set(TOPICS)
    for name, (meta, profiles, count) in topics.items():
        assert count > 0 and meta["serialization_format"] == "cdr"
        assert isinstance(profiles, list) and len(profiles) == 1
        p = profiles[0]
        assert set(p) >= {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
                          "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
        rel, dur, depth = TOPIC_QOS[name]
        assert p["history"] == 1 and p["depth"] == depth  # keep last
        assert p["reliability"] == (1 if rel == "reliable" else 2)
        assert p["durability"] == (1 if dur == "transient_local" else 2)
        assert p["deadline"] == {"sec": 0, "nsec": 0}
    assert topics["/tf_static"][1][0]["durability"] == 1  # transient local: late tf2 listeners get the mount


def test_kilted_writes_version_9_with_qos_lists(recorded):
    info = yaml.safe_load((recorded[("ros2", "sqlite3", "kilted")] / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["version"] == 9
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in info["topics_with_message_count"]}
    assert isinstance(qos["/tf_static"], list) and qos["/tf_static"][0]["durability"] == "transient_local"


def test_mcap_file_reads_with_the_mcap_ros2_decoder(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = recorded[("ros2", "mcap", "humble")]
    (mcap_file,) = path.glob("*.mcap")
    counts: dict[str, int] = {}
    odom = []
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/odom":
                odom.append(decoded)
            if channel.topic == "/tf_static":
                (tf,) = decoded.transforms
                assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "laser")
        channels = {c.topic: c for c in summary.channels.values()}
    assert set(counts) == set(TOPICS) and counts["/tf_static"] == 1
    assert all(c.message_encoding == "cdr" for c in channels.values())
    assert yaml.safe_load(channels["/tf_static"].metadata["offered_qos_profiles"])[0]["durability"] == 1
    cov = np.array([m.pose.covariance for m in odom])
    _check_odom_covariance(cov)


def _check_odom_covariance(cov):
    assert (cov >= 0).all(), "nav_msgs/Odometry has no -1 = unknown convention (sensor_msgs/Imu has)"
    m = cov.reshape(-1, 6, 6)
    assert np.allclose(m, np.transpose(m, (0, 2, 1)))  # symmetric
    assert (np.diagonal(m, axis1=1, axis2=2) > 0).all()  # positive definite (diagonal)
    assert np.all(np.diff(cov[:, 0]) >= 0) and cov[-1, 0] > cov[0, 0]  # dead reckoning grows
    assert np.all(np.diff(cov[:, 35]) >= 0)
    assert (cov[:, 14] == UNMEASURED_VAR).all() and (cov[:, 21] == UNMEASURED_VAR).all()


def test_ros1_seq_counts_per_topic(recorded):
    from rosbags.highlevel import AnyReader

    seqs: dict[str, list[int]] = {}
    with AnyReader([recorded[("ros1", "sqlite3", "humble")]]) as reader:
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            h = msg.transforms[0].header if conn.topic in ("/tf", "/tf_static") else msg.header
            seqs.setdefault(conn.topic, []).append(h.seq)
    for topic, s in seqs.items():
        assert s == list(range(1, len(s) + 1)), topic


def test_sqlite_odom_covariance_and_cli_choice(recorded, tmp_path):
    from rosbags.highlevel import AnyReader

    with AnyReader([recorded[("ros2", "sqlite3", "humble")]]) as reader:
        conns = [c for c in reader.connections if c.topic == "/odom"]
        cov = np.array([reader.deserialize(raw, c.msgtype).pose.covariance for c, _t, raw in reader.messages(conns)])
    _check_odom_covariance(cov)
    r = run_cli("run", bag_mission(tmp_path), "--bag", tmp_path / "b", "--bag-ros-distro", "galactic")
    assert r.exit_code == 2 and "--bag-ros-distro" in r.stderr and "humble" in r.stderr
