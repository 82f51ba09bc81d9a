"""Mission-level checks (issue 8 item 2): each bad mission gives exact, located messages, exit 2."""

from __future__ import annotations

import json

from helpers_cli import run_cli
from helpers_mission_errors import MAP, case, messages
from reflectorcli.sim import load_mission


def test_the_base_case_is_valid(tmp_path):
    assert load_mission(case(tmp_path)).legs


def test_unknown_start_node(tmp_path):
    assert messages(case(tmp_path, {3: "start: {case: charger, node: CHG2}"})) == [
        "3: start.node: unknown node 'CHG2' in map 'line' | did you mean 'CHG1'?"]


def test_unknown_goal_node(tmp_path):
    msgs = messages(case(tmp_path, {4: "goals: [G, n_3_1]"}))
    assert len(msgs) == 1 and msgs[0].startswith("4: goals[1]: unknown node 'n_3_1' in map 'line'")


def test_goal_unreachable_on_the_road_graph(tmp_path):
    assert messages(case(tmp_path, {4: "goals: [G, ISL]"})) == [
        "4: goals[1]: goal 'ISL' cannot be reached from 'G' along the roads | "
        "the road graph has separate parts; connect them with a road"]


def test_start_that_is_not_a_calibration_node(tmp_path):
    msgs = messages(case(tmp_path, {3: "start: {case: return_path, node: n_4_0}"}))
    assert msgs == ["3: start.node: start node 'n_4_0' is not a calibration node: not all four of its reflectors "
                    "are placed | missing corner reflector(s): (4.5, 0.5) omit; nearest calibration nodes: "
                    "n_3_0, n_2_0, n_6_0"]


def test_start_case_the_node_does_not_serve(tmp_path):
    assert messages(case(tmp_path, {3: "start: {case: charger, node: G}"})) == [
        "3: start.case: node 'G' cannot serve the start case 'charger' (it has no 'charger' tag) | "
        "it serves: previous_target, return_path"]


def test_map_path_that_does_not_exist(tmp_path):
    msgs = messages(case(tmp_path, {2: "map: ../nowhere/map.yaml"}))
    assert len(msgs) == 1
    assert msgs[0].startswith("2: map: map file '../nowhere/map.yaml' does not exist (looked for ")
    assert msgs[0].endswith("| the map path is relative to the mission file")


def test_numeric_settings_out_of_physical_range(tmp_path):
    msgs = messages(case(tmp_path, {6: "  speed_mps: -1", 8: "  miss_prob: 1.5"},
                         ["  compass_noise_deg: -0.5", "  odometer_noise: .nan", "sim: {dt_s: 0}"]))
    assert msgs == [
        "6: vehicle.speed_mps: must be > 0.0, got -1 (a number)",
        "8: sensors.miss_prob: must be <= 1.0, got 1.5 (a number)",
        "9: sensors.compass_noise_deg: must be >= 0.0, got -0.5 (a number)",
        "10: sensors.odometer_noise: must be a finite number (not NaN or infinity)",
        "11: sim.dt_s: must be >= 0.001, got 0 (a number)",
    ]


def test_schema_and_node_problems_are_reported_together(tmp_path):
    msgs = messages(case(tmp_path, {3: "start: {case: charger, node: CHG9}", 6: "  speed_mps: -1"}))
    assert [m.split(":")[1].strip() for m in msgs] == ["start.node", "vehicle.speed_mps"]


def test_slow_speed_above_speed_and_time_step_longer_than_a_scan(tmp_path):
    msgs = messages(case(tmp_path, {6: "  speed_mps: 0.2"}, ["sim: {dt_s: 0.15}"]))
    # both at once: the schema's problem (the mapping starts there) and the semantic one beside it
    assert msgs == ["6: vehicle: slow_speed_mps (0.3) must not exceed speed_mps (0.2)",
                    "9: sim.dt_s: time step 0.15 s is longer than the lidar's scan period (0.1 s at 10 Hz) | "
                    "use a time step of at most one scan period"]
    msgs = messages(case(tmp_path, extra=["sim: {dt_s: 0.15}"]))
    assert msgs == ["9: sim.dt_s: time step 0.15 s is longer than the lidar's scan period (0.1 s at 10 Hz) | "
                    "use a time step of at most one scan period"]


def test_unbounded_simulation_is_refused(tmp_path):
    msgs = messages(case(tmp_path, extra=["sim: {dt_s: 0.001, max_time_s: 86400}"]))
    assert msgs == ["9: sim.max_time_s: would make 86,400,000 simulated steps, more than the 2,000,000 reflectorcli "
                    "allows | shorten the mission, raise sim.dt_s or lower sim.max_time_s"]


def test_unknown_keys_and_a_map_given_as_mission(tmp_path):
    msgs = messages(case(tmp_path, {7: "sensor:"}))
    assert msgs[0] == "8: sensor: unknown key 'sensor' (did you mean 'sensors'?)"
    (tmp_path / "as_mission.yaml").write_text(json.dumps(MAP), encoding="utf-8")
    res = run_cli("run", tmp_path / "as_mission.yaml")
    assert res.exit_code == 2 and "this is a map file, not a mission file" in res.stderr


def test_bad_scheme_and_unwritable_outputs_exit_2_before_work(tmp_path):
    path = case(tmp_path)
    res = run_cli("run", path, "--scheme", "fuzzy")
    assert res.exit_code == 2 and "'fuzzy' is not one of" in res.stderr and "'none'" in res.stderr
    res = run_cli("run", path, "--plot", tmp_path / "x.gif")
    assert res.exit_code == 2 and "unknown picture format" in res.stderr
    res = run_cli("run", path, "--trace", tmp_path)
    assert res.exit_code == 2 and "is a directory" in res.stderr
