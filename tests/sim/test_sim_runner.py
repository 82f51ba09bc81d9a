"""The closed loop: zero offset without errors, corrections remove drift, mismatch handling,
sunlight rejection, determinism, and every example mission."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from helpers_cli import MISSIONS
from helpers_sim import LINE_MAP, PERFECT, deep_merge, write_case
from reflectorcli.sim import load_mission, simulate


@functools.lru_cache(maxsize=None)
def _load_example(path):
    return load_mission(path)  # shared by both schemes: the large map's lidar cells are built once


def last_offset(result) -> float:
    off = result.trace["offset_m"]
    return float(off[np.isfinite(off)][-1])


@pytest.mark.parametrize("scheme", ["limit", "pid", "none"])
def test_straight_run_without_errors_keeps_zero_offset(tmp_path, scheme):
    r = simulate(load_mission(write_case(tmp_path, PERFECT)), scheme=scheme)
    assert r.ok and r.reached_goal and r.on_road
    assert r.tracking.cross_track_max_m < 1e-9
    assert r.tracking.heading_rms_deg < 1e-9
    assert r.final_position_error_m < 0.003
    assert r.fixes == r.scans > 100 and r.position_rms_m < 1e-6


def test_wheel_mismatch_drifts_left_and_both_schemes_remove_it(tmp_path):
    m = load_mission(write_case(tmp_path, deep_merge(PERFECT, {"vehicle": {"wheel_radius_mismatch": 0.01,
                                                                           "yaw_rate_loop": False}})))
    free = simulate(m, scheme="none", record_trace=True)
    # the open drive, heading hold alone: the heading loop's steady error (eps/b) v / K makes it
    # drift ~6.7 mm per metre
    expected = (0.01 / 0.5) * 1.0 / m.spec.control.heading_gain_per_s * 20.0
    assert last_offset(free) == pytest.approx(expected, rel=0.25)
    assert not free.reached_goal
    limit = simulate(m, scheme="limit", record_trace=True)
    assert limit.ok and limit.tracking.cross_track_max_m < 0.05
    assert limit.limit_corrections >= 1
    pid = simulate(m, scheme="pid", record_trace=True)
    assert pid.ok and pid.tracking.straight_rms_m < 0.01 and abs(pid.tracking.straight_mean_m) < 0.005
    # the yaw-rate loop on the gyro rejects the mismatch: heading hold alone stays on the centre
    closed = simulate(m.with_overrides({"vehicle.yaw_rate_loop": True}), scheme="none", record_trace=True)
    assert abs(last_offset(closed)) < 0.005 and closed.reached_goal


def test_heading_bias_drifts_and_pid_removes_it(tmp_path):
    m = load_mission(write_case(tmp_path, deep_merge(PERFECT, {"vehicle": {"heading_bias_deg_per_m": -0.3,
                                                                           "yaw_rate_loop": False}})))
    free = simulate(m, scheme="none", record_trace=True)
    expected = -math.radians(0.3) / m.spec.control.heading_gain_per_s * 20.0
    assert last_offset(free) == pytest.approx(expected, rel=0.25)
    pid = simulate(m, scheme="pid")
    assert pid.ok and pid.tracking.cross_track_max_m < 0.3 * abs(expected)


def test_initial_offset_is_brought_back_without_s_curves(tmp_path):
    # 0.2 m off the node the corner calibration fails: the run goes on from the node's pose
    # only when the mission says so (issue 23)
    m = load_mission(write_case(tmp_path, deep_merge(PERFECT, {"vehicle": {"initial_offset_m": 0.2},
                                                               "start": {"case": "charger", "node": "CHG1",
                                                                         "assume_pose": True}})))
    assert not simulate(m.with_overrides({"start.assume_pose": False})).ok
    for scheme in ("limit", "pid"):
        r = simulate(m, scheme=scheme, record_trace=True)
        assert r.ok
        off = r.trace["offset_m"]
        off = off[np.isfinite(off)]
        assert abs(off[-1]) < 0.03
        assert off.min() > -0.06  # no big overshoot to the other side


def test_odometer_error_through_a_coverage_gap_triggers_mismatch_handling(tmp_path):
    case = deep_merge(PERFECT, {
        "vehicle": {"wheel_radius_error": 0.03},
        "disturbance": {"lidar_outages": [{"id": "dust", "rect": [3, -3, 12, 3]}]},
        "localization": {"estimate_odometer_scale": False},
    })
    m = load_mission(write_case(tmp_path, case))
    # the estimator learns the odometer's scale from the fixes before the gap: no mismatch at all
    learned = simulate(m.with_overrides({"localization.estimate_odometer_scale": True}))
    assert learned.ok and learned.mismatch_events == 0 and learned.final_position_error_m < 0.02
    assert learned.estimator.odometer_scale == pytest.approx(1.03, abs=0.003)
    # without the scale in the estimator the gap ends in the paper's mismatch cycle
    r = simulate(m, record_trace=True)
    assert r.mismatch_events >= 1 and r.slowdowns >= 1 and r.recalibrations >= 1
    assert r.no_fix > 0  # the gap
    assert r.ok and r.final_position_error_m < 0.02
    ev = list(r.trace["events"])
    first_mismatch = next(k for k, e in enumerate(ev) if "mismatch" in e)
    reset = next(k for k, e in enumerate(ev) if "recalibration" in e)
    assert reset > first_mismatch
    # the reset happens at low speed
    assert r.trace["v_cmd_mps"][reset] <= 0.3 + 1e-9


def test_without_fixes_dead_reckoning_carries_on_and_misses_the_goal(tmp_path):
    case = deep_merge(PERFECT, {
        "vehicle": {"wheel_radius_error": 0.03},
        "disturbance": {"lidar_outages": [{"id": "dark", "rect": [1.5, -3, 30, 3]}]},
        "localization": {"estimate_odometer_scale": False},
    })
    r = simulate(load_mission(write_case(tmp_path, case)))
    assert r.on_road and not r.reached_goal and not r.ok
    # the odometer under-reads by 3 %: the vehicle stops about 3 % of the dark stretch too far
    assert r.final_position_error_m == pytest.approx(0.03 * 18.5, rel=0.25)


def test_sunlight_false_returns_are_rejected(tmp_path):
    sunny = deep_merge(LINE_MAP, {"interference": [{"id": "window", "rect": [-2, -4, 22, 4], "false_per_scan": 4.0}]})
    case = deep_merge(PERFECT, {"disturbance": {"sunlight_scale": 2.0}})
    sun = deep_merge(LINE_MAP["lidar"], {"range_noise_m": 0.01, "bearing_noise_deg": 0.1})
    sunny["lidar"] = sun
    m = load_mission(write_case(tmp_path, case, sunny))
    r = simulate(m, scheme="pid")
    assert r.false_returns > 5 * r.scans
    assert r.false_used <= 0.001 * r.false_returns
    assert r.false_rejected == r.false_returns - r.false_used
    assert r.ok and r.fix_rms_m < 0.01 and r.mismatch_events == 0


def test_same_seed_same_result_other_seed_other_result(tmp_path):
    m = load_mission(next(p for p in MISSIONS if p.stem == "fine-shuttle"))
    a = simulate(m, seed=5, record_trace=True)
    b = simulate(m, seed=5, record_trace=True)
    c = simulate(m, seed=6, record_trace=True)
    strip = lambda s: {k: v for k, v in s.items() if k != "wall_time_s"}  # noqa: E731
    assert strip(a.summary()) == strip(b.summary())
    assert a.trace.to_csv() == b.trace.to_csv()
    assert a.trace.to_csv() != c.trace.to_csv()


@pytest.mark.parametrize("scheme", ["limit", "pid"])
@pytest.mark.parametrize("mission_file", MISSIONS, ids=lambda p: p.stem)
def test_every_example_mission_runs(mission_file, scheme):
    m = _load_example(mission_file)
    r = simulate(m, scheme=scheme)
    s = r.summary()
    assert s["scheme"] == scheme and s["sim_time_s"] > 0 and s["distance_m"] > 0
    assert r.on_road  # neither scheme ever leaves the road
    if "poor" not in mission_file.stem:  # that one is deliberately badly tuned for `tune`
        assert r.ok, s
    if scheme == "pid" and "poor" not in mission_file.stem:
        assert r.tracking.straight_rms_m <= 0.010


def test_calibration_uses_the_start_nodes_four_reflectors(tmp_path):
    m = load_mission(write_case(tmp_path, PERFECT))
    assert len(m.start_corners) == 4
    corners = m.layout.xy[m.start_corners]
    assert sorted(map(tuple, corners.round(6).tolist())) == [(-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)]
    r = simulate(m)
    cal = r.calibration
    assert cal.ok and cal.corners_seen == 4 and cal.fixes == m.spec.localization.calibration_scans
    assert math.hypot(cal.x, cal.y) < 1e-9


def test_calibration_without_all_four_reflectors_is_reported(tmp_path):
    m = load_mission(write_case(tmp_path, deep_merge(PERFECT, {"sensors": {"miss_prob": 0.8}})))
    cal = simulate(m, seed=2).calibration
    assert not cal.ok and "corner reflectors" in cal.reason and cal.corners_seen < 4
