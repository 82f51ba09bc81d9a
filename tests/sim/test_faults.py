"""Faults that lose the pose (issue 20): each fault kind, the recovery paths (reset confirmed,
relocalized, safe stop, never a wrong reset), the honest counters and the located errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from helpers_cli import run_cli
from helpers_sim import LINE_MAP, PERFECT, deep_merge, write_case
from reflectorcli.errors import InputError
from reflectorcli.sim import load_mission, simulate
from reflectorcli.sim.truth.faults import Faults, Mover, Slip, mover_position
from reflectorcli.sim.truth.sensors import Scan

ROOT = Path(__file__).resolve().parents[2]
JITTER = ROOT / "tests" / "sim" / "data" / "paper-1m-jitter.layout.yaml"

#: the line map with sensor noise (the paper's lidar figures) and misses
NOISY = {"sensors": {"compass_noise_deg": 0.3, "odometer_noise": 0.001, "miss_prob": 0.05}}
LINE_NOISY = deep_merge(LINE_MAP, {"lidar": {"range_noise_m": 0.005, "bearing_noise_deg": 0.05}})


def run(tmp_path: Path, mission: dict, map_data: dict | None = None):
    return simulate(load_mission(write_case(tmp_path, mission, map_data if map_data is not None else LINE_NOISY)))


def slip(dx: float, at_m: float = 8.0, **extra) -> dict:
    return deep_merge({**NOISY, "disturbance": {"slips": [{"at_m": at_m, "dx_m": dx}]}}, extra)


# ------------------------------------------------------------------ slips and the mismatch path

def test_a_credible_slip_goes_the_mismatch_path_and_the_reset_is_confirmed(tmp_path):
    r = run(tmp_path, slip(0.3))
    s = r.summary()
    assert r.ok, s["stopped"]
    loc = s["localization"]
    assert loc["mismatch_events"] >= 1 and loc["slowdowns"] >= 1 and loc["recalibrations"] >= 1
    assert loc["wrong_resets"] == 0 and loc["lost_events"] == 0
    (f,) = s["faults"]
    assert f["kind"] == "slip" and f["recovered"] is True and 0.0 <= f["detected_after_s"] < 1.0
    assert s["stopped"] is None


def test_a_slip_beyond_half_a_spacing_on_a_periodic_row_is_a_safe_stop_not_a_wrong_reset(tmp_path):
    r = run(tmp_path, slip(0.6))
    s = r.summary()
    assert not r.reached_goal and r.on_road
    loc = s["localization"]
    assert loc["wrong_resets"] == 0 and loc["lost_events"] >= 1
    assert loc["relocalizations"]["ok"] == 0
    st = s["stopped"]
    assert st is not None and st["reason"] == "ambiguous" and len(st["alike"]) >= 2
    assert s["faults"][0]["recovered"] is False


def test_relocalize_false_keeps_the_paper_path(tmp_path):
    # beyond the localizer's association gate and not confirmed by anything: no fix, no mismatch,
    # it drives on by dead reckoning and ends off its goal, as before the recovery existed
    s = run(tmp_path, slip(0.6, localization={"relocalize": False})).summary()
    assert s["stopped"] is None and s["localization"]["lost_events"] == 0
    assert not s["reached_goal"] and s["final_position_error_m"] == pytest.approx(0.6, abs=0.05)


def test_a_slip_of_one_spacing_is_invisible_on_a_periodic_row_but_counted_as_wrong_associations(tmp_path):
    s = run(tmp_path, slip(1.0)).summary()
    loc = s["localization"]
    # the fixes agree with dead reckoning one spacing off: nothing to notice, no reset, but every
    # association after the slip is wrong, and counted without a world: section
    assert loc["wrong_associations"] > 50 and loc["wrong_resets"] == 0 and loc["mismatch_events"] == 0
    assert not s["reached_goal"] and s["faults"][0]["detected_after_s"] is None


def test_a_slip_at_a_place_happens_when_the_vehicle_passes_it(tmp_path):
    r = run(tmp_path, {**NOISY, "disturbance": {"slips": [{"at": [5.0, 0.0], "dx_m": 0.2}]}})
    (f,) = r.summary()["faults"]
    assert math.hypot(f["at"][0] - 5.0, f["at"][1]) <= 0.1 and r.ok


def test_slips_move_the_body_in_the_vehicle_frame_once():
    from reflectorcli.sim.truth.vehicle import Body, VehicleParams

    p = VehicleParams(dt=0.02, wheel_base=0.5, max_speed=1, accel=1, max_turn_rate=1, turn_accel=1)
    b = Body(p, 1.0, 2.0, math.pi / 2)
    f = Faults([Slip(None, 0.0, 0.3, 0.1, math.radians(5))], [], {}, [], reflector_range=20, max_range=20,
               half_fov=math.pi, range_noise=0, bearing_noise=0, seed=1)
    assert f.step(0.0, b) and not f.step(0.02, b)
    assert (b.x, b.y) == pytest.approx((1.0 - 0.1, 2.0 + 0.3))
    assert b.heading == pytest.approx(math.pi / 2 + math.radians(5))


# ------------------------------------------------------------------ kidnaps

def test_an_announced_kidnap_on_a_periodic_row_stops_safely(tmp_path):
    m = {**NOISY, "goals": ["G", "CHG1"],
         "disturbance": {"kidnaps": [{"after_goal": 1, "to": [10.0, 0.0, 180.0], "announced": True}]}}
    r = run(tmp_path, m)
    s = r.summary()
    assert s["stopped"]["reason"] == "ambiguous" and s["stopped"]["lost"] == "announced kidnap"
    assert s["localization"]["wrong_resets"] == 0 and r.on_road and not r.reached_goal
    assert s["faults"][0]["kind"] == "kidnap" and s["faults"][0]["announced"] is True


def test_an_announced_kidnap_on_a_layout_without_look_alikes_relocalizes_and_goes_on(tmp_path):
    m = {"name": "kidnap", "map": str(ROOT / "maps" / "paper-1m.yaml"), "layout": str(JITTER), "seed": 7,
         "start": {"case": "charger", "node": "CHG1"}, "goals": ["P1", "P2"],
         "sensors": {"miss_prob": 0.1},
         "disturbance": {"kidnaps": [{"after_goal": 1, "to": [10.0, 6.0, 90.0], "announced": True}]}}
    path = tmp_path / "k.yaml"
    import json

    path.write_text(json.dumps(m), encoding="utf-8")
    r = simulate(load_mission(path))
    s = r.summary()
    assert r.ok, s["stopped"]
    assert s["localization"]["relocalizations"] == {"ok": 1, "ambiguous": 0}
    assert s["localization"]["wrong_resets"] == 0
    assert s["faults"][0]["recovered"] is True


def test_an_unannounced_kidnap_never_ends_in_a_wrong_reset(tmp_path):
    m = {**NOISY, "goals": ["G", "CHG1"],
         "disturbance": {"kidnaps": [{"after_goal": 1, "to": [10.0, 0.0, 180.0], "announced": False}]}}
    r = run(tmp_path, m)
    s = r.summary()
    assert s["localization"]["wrong_resets"] == 0
    assert s["localization"]["lost_events"] >= 1 and s["stopped"] is not None


# ------------------------------------------------------------------ movers, dirty and knocked reflectors

def _scan(r, b, truth):
    return Scan(np.array(r, float), np.array(b, float), np.array(truth, np.int64), len(truth), None)


def _faults(movers=(), degraded=None, knocked=()):
    return Faults([], list(movers), dict(degraded or {}), list(knocked), reflector_range=10.0, max_range=20.0,
                  half_fov=math.pi, range_noise=0.0, bearing_noise=0.0, seed=3)


def _mover(at, size, reflective=False):
    p = np.array([at, at], float)
    return Mover("m", p, np.array([0.0, 0.0]), 0.0, size / 2, 0.0, False, reflective)


def test_a_mover_blocks_the_returns_behind_it_and_not_those_before_it():
    sc = _scan([3.0, 1.0, 3.0], [0.0, 0.0, math.pi / 2], [0, 1, 2])
    out = _faults([_mover((2.0, 0.0), 0.4)]).scan(sc, 0.0, 0.0, 0.0, 0.0, np.zeros((3, 2)))
    assert out.truth.tolist() == [1, 2]


def test_a_reflective_mover_returns_like_a_reflector_from_its_centre():
    sc = _scan([5.0], [math.pi / 2], [0])
    f = _faults([_mover((2.0, 0.0), 0.4, reflective=True)])
    out = f.scan(sc, 0.0, 0.0, 0.0, 0.0, np.zeros((1, 2)))
    assert out.truth.tolist() == [0, -1]
    assert out.ranges[1] == pytest.approx(2.0) and out.bearings[1] == pytest.approx(0.0)
    assert f.vest_returns == 1


def test_a_degraded_reflector_is_seen_only_within_its_share_of_the_range():
    sc = _scan([2.0, 6.0], [0.0, 0.0], [4, 4])
    out = _faults(degraded={4: 0.5}).scan(sc, 0.0, 0.0, 0.0, 0.0, np.zeros((5, 2)))
    assert out.ranges.tolist() == [2.0]


def test_a_knocked_reflector_returns_from_its_new_place_after_its_time():
    xy = np.array([[3.0, 0.0]])
    sc = _scan([3.0], [0.0], [0])
    f = _faults(knocked=[(0, 5.0, 0.0, 1.0)])
    assert f.scan(sc, 4.0, 0.0, 0.0, 0.0, xy) is sc
    out = f.scan(sc, 6.0, 0.0, 0.0, 0.0, xy)
    assert out.ranges[0] == pytest.approx(math.hypot(3, 1)) and out.bearings[0] == pytest.approx(math.atan2(1, 3))


def test_movers_go_back_and_forth_along_their_path():
    m = Mover("m", np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([0.0, 2.0]), 1.0, 0.2, 1.0, True, False)
    assert mover_position(m, 0.0) == (0.0, 0.0)
    assert mover_position(m, 2.0) == pytest.approx((1.0, 0.0))
    assert mover_position(m, 4.0) == pytest.approx((1.0, 0.0))  # on its way back
    once = Mover("m", m.path, m.cum, 1.0, 0.2, 0.0, False, False)
    assert mover_position(once, 10.0) == (2.0, 0.0)


def test_a_vest_crossing_beside_a_reflector_is_rejected_and_the_goal_reached(tmp_path):
    base = run(tmp_path, NOISY).summary()
    vest = {"id": "vest", "path": [[6.0, 1.2], [6.0, 0.6], [6.0, 1.2]], "speed_mps": 0.5, "size_m": 0.3,
            "loop": True, "reflective": True}
    r = run(tmp_path, {**NOISY, "disturbance": {"movers": [vest]}})
    s = r.summary()
    assert r.ok and s["localization"]["wrong_resets"] == 0
    assert s["localization"]["false_returns"] > base["localization"]["false_returns"]
    assert s["localization"]["false_used"] == 0


def test_a_forklift_blocking_the_view_for_3_s_is_driven_through_by_dead_reckoning(tmp_path):
    base = run(tmp_path, NOISY).summary()
    # a 3 m forklift crossing the road ahead, standing in the laser's way for about 3 s
    fork = {"id": "fork", "path": [[9.0, -3.0], [9.0, 3.0]], "speed_mps": 1.0, "size_m": 3.0, "start_s": 4.0}
    r = run(tmp_path, {**NOISY, "disturbance": {"movers": [fork]}})
    s = r.summary()
    assert r.ok and s["localization"]["wrong_resets"] == 0 and s["localization"]["lost_events"] == 0
    assert s["localization"]["fixes"] <= base["localization"]["fixes"]


def test_a_knocked_reflector_does_not_end_in_a_wrong_reset(tmp_path):
    layout_id = load_mission(write_case(tmp_path, NOISY, LINE_NOISY)).layout.ids[10]
    r = run(tmp_path, {**NOISY, "world": {"knocked": [{"id": layout_id, "at_s": 2.0, "dx_m": 0.3, "dy_m": 0.0}]}})
    s = r.summary()
    assert r.ok and s["localization"]["wrong_resets"] == 0
    assert [f["kind"] for f in s["faults"]] == ["knocked"]


def test_faults_are_deterministic(tmp_path):
    vest = {"id": "vest", "path": [[4.0, 1.0], [12.0, 1.0]], "speed_mps": 0.7, "size_m": 0.3, "reflective": True}
    m = {**NOISY, "disturbance": {"movers": [vest], "slips": [{"at_m": 10.0, "dx_m": 0.2}]}}
    a = run(tmp_path, m).summary()
    b = run(tmp_path, m).summary()
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b


# ------------------------------------------------------------------ the start calibration (issue 23)

def test_a_failed_start_calibration_ends_the_run_unless_the_pose_is_assumed(tmp_path):
    ids = load_mission(write_case(tmp_path, NOISY, LINE_NOISY)).corners_of("CHG1")
    layout = load_mission(write_case(tmp_path, NOISY, LINE_NOISY)).layout
    gone = [layout.ids[int(ids[0])], layout.ids[int(ids[1])]]
    r = run(tmp_path, {**NOISY, "world": {"missing": gone}})
    s = r.summary()
    assert not r.ok and s["stopped"]["reason"] == "calibration_failed" and s["distance_m"] == 0.0
    assert s["stopped"]["lost"]  # the calibration's reason
    r2 = run(tmp_path, {**NOISY, "world": {"missing": gone}, "start": {"case": "charger", "node": "CHG1",
                                                                        "assume_pose": True}})
    assert r2.summary()["stopped"] is None and r2.distance_m > 10


# ------------------------------------------------------------------ located errors and the command line

@pytest.mark.parametrize("bad, where, text", [
    ({"disturbance": {"slips": [{"at": [1, 0], "at_m": 3, "dx_m": 0.1}]}}, "disturbance.slips[0]", "exactly one"),
    ({"disturbance": {"slips": [{"at_m": 3}]}}, "disturbance.slips[0]", "moves nothing"),
    ({"disturbance": {"kidnaps": [{"after_goal": 2, "to": [10, 0, 0]}]}}, "disturbance.kidnaps[0].after_goal",
     "1 goal"),
    ({"disturbance": {"kidnaps": [{"after_goal": 1, "to": [10.5, 0, 0]}]}}, "disturbance.kidnaps[0].to", "node"),
    ({"disturbance": {"movers": [{"id": "a", "path": [[0, 1]]}, {"id": "a", "path": [[0, 2]]}]}},
     "disturbance.movers[1].id", "twice"),
    ({"world": {"degraded": [{"id": "nope", "range_scale": 0.5}]}}, "world.degraded[0].id", "unknown reflector"),
    ({"world": {"knocked": [{"id": "nope", "at_s": 1}]}}, "world.knocked[0].id", "unknown reflector"),
])
def test_bad_fault_entries_are_located(tmp_path, bad, where, text):
    with pytest.raises(InputError) as exc:
        load_mission(write_case(tmp_path, deep_merge(PERFECT, bad), LINE_NOISY))
    issue = exc.value.issues[0]
    assert issue.path == where and text in issue.message and issue.line > 0


def test_run_exits_1_on_a_safe_stop_with_the_reason_in_json(tmp_path):
    path = write_case(tmp_path, slip(0.6), LINE_NOISY)
    res = run_cli("run", path, "--json")
    assert res.exit_code == 1
    d = res.json()
    assert d["on_road"] is True and d["stopped"]["reason"] == "ambiguous" and d["stopped"]["alike"]
    res = run_cli("run", path)
    assert res.exit_code == 1 and "safe stop" in res.stdout and "not recovered" in res.stdout
