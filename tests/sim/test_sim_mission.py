"""Mission files: routes along the roads, start poses, overrides, pickling."""

from __future__ import annotations

import math
import pickle

import pytest

from helpers_cli import MISSIONS
from helpers_sim import LINE_MAP, PERFECT, deep_merge, write_case
from reflectorcli.errors import InputError
from reflectorcli.sim import load_mission, override_paths, resolve_scheme, simulate

GRID_MAP = {
    "name": "grid",
    "grid": {"spacing_m": 1.0},
    "nodes": [{"id": "CHG1", "at": [0, 0], "tags": ["charger"]}, {"id": "A", "at": [6, 4], "tags": ["station"]},
              {"id": "B", "at": [0, 4], "tags": ["station"]}],
    "roads": [{"id": "south", "points": [[0, 0], [6, 0]]}, {"id": "north", "points": [[0, 4], [6, 4]]},
              {"id": "west", "points": [[0, 0], [0, 4]]}, {"id": "east", "points": [[6, 0], [6, 4]]}],
}


def test_routes_are_shortest_and_cut_at_corners(tmp_path):
    m = load_mission(write_case(tmp_path, {"goals": ["A", "B", "CHG1"]}, GRID_MAP))
    assert [(leg.start, leg.goal) for leg in m.legs] == [("CHG1", "A"), ("A", "B"), ("B", "CHG1")]
    assert [leg.length for leg in m.legs] == [10.0, 6.0, 4.0]
    first = m.legs[0]
    assert len(first.straights) == 2  # one corner
    assert first.nodes[0] == "CHG1" and first.nodes[-1] == "A"
    s0, s1 = first.straights
    assert s0.a == (0.0, 0.0) and s1.b == (6.0, 4.0) and s0.b == s1.a
    assert {round(math.degrees(s.heading)) for s in first.straights} <= {0, 90}
    assert m.legs[1].straights[0].heading == pytest.approx(math.pi)
    assert m.route_length == 20.0


def test_a_multi_leg_mission_reaches_every_goal(tmp_path):
    m = load_mission(write_case(tmp_path, deep_merge(PERFECT, {"goals": ["A", "B", "CHG1"]}), GRID_MAP))
    r = simulate(m)
    assert r.ok and [leg.reached for leg in r.legs] == [True, True, True]
    assert sum(leg.turns for leg in r.legs) == 3
    assert r.distance_m == pytest.approx(20.0, abs=0.05)


def test_scheme_auto_follows_grid_spacing(tmp_path):
    assert resolve_scheme(load_mission(write_case(tmp_path, {})), None) == "limit"
    fine = deep_merge(LINE_MAP, {"grid": {"spacing_m": 0.5}})
    assert resolve_scheme(load_mission(write_case(tmp_path, {}, fine)), None) == "pid"
    assert resolve_scheme(load_mission(write_case(tmp_path, {"control": {"scheme": "pid"}})), None) == "pid"


def test_overrides_change_settings_and_are_validated(tmp_path):
    m = load_mission(write_case(tmp_path, {}))
    m2 = m.with_overrides({"control.pid.kp": 2.5, "vehicle.wheel_radius_mismatch": 0.01,
                           "disturbance.sunlight_scale": 3.0})
    assert m2.spec.control.pid.kp == 2.5 and m2.spec.vehicle.wheel_radius_mismatch == 0.01
    assert m.spec.control.pid.kp != 2.5  # the original is untouched
    assert dict(m2.overrides)["control.pid.kp"] == 2.5
    assert m2.topo is m.topo and m2.cache is m.cache  # same map: simulator parts are shared
    with pytest.raises(InputError) as e:
        m.with_overrides({"control.pid.kpp": 1.0})
    assert "unknown setting 'kpp'" in str(e.value) and "control.pid.kp" in str(e.value)
    with pytest.raises(InputError) as e:
        m.with_overrides({"sensors.miss_prob": 1.5})
    assert "sensors.miss_prob: must be <= 1" in str(e.value)
    assert "vehicle.speed_mps" in override_paths(m.spec)


def test_missions_pickle_without_their_caches():
    m = load_mission(next(p for p in MISSIONS if p.stem == "fine-shuttle"))
    simulate(m)
    assert m.cache
    m2 = pickle.loads(pickle.dumps(m))
    assert m2.cache == {} and m2.spec == m.spec and len(m2.legs) == len(m.legs)
    assert simulate(m2, seed=3).summary()["distance_m"] == simulate(m, seed=3).summary()["distance_m"]


def test_batch_randomize_paths_are_checked(tmp_path):
    good = load_mission(write_case(tmp_path, {"batch": {"randomize": {"vehicle.wheel_radius_mismatch": [0, 0.02]}}}))
    assert good.spec.batch.randomize == {"vehicle.wheel_radius_mismatch": [0, 0.02]}
    with pytest.raises(InputError) as e:
        load_mission(write_case(tmp_path, {"batch": {"randomize": {"vehicle.wheel_mismatch": [0, 0.02]}}}))
    assert "batch.randomize.vehicle.wheel_mismatch" in str(e.value)
    with pytest.raises(InputError) as e:
        load_mission(write_case(tmp_path, {"batch": {"randomize": {"sensors.miss_prob": [0.3, 0.1]}}}))
    assert "inverted" in str(e.value)


def test_a_mission_can_name_an_as_built_layout(tmp_path):
    from reflectorcli.planning.placement import generate_layout
    from reflectorcli.model.layout import write_layout
    from reflectorcli.model.topology import load_map

    path = write_case(tmp_path, deep_merge(PERFECT, {"layout": "built.layout.yaml"}))
    write_layout(generate_layout(load_map(tmp_path / "map.yaml")), tmp_path / "built.layout.yaml")
    m = load_mission(path)
    assert len(m.layout) == len(generate_layout(m.topo)) and simulate(m).ok
    other = deep_merge(LINE_MAP, {"name": "elsewhere"})
    (tmp_path / "other.yaml").write_text(__import__("json").dumps(other), encoding="utf-8")
    write_layout(generate_layout(load_map(tmp_path / "other.yaml")), tmp_path / "built.layout.yaml")
    with pytest.raises(InputError) as e:
        load_mission(path)
    assert "layout is for map 'elsewhere', the mission's map is 'line'" in str(e.value)
    with pytest.raises(InputError) as e:
        load_mission(write_case(tmp_path, {"layout": "missing.yaml"}))
    assert "layout file 'missing.yaml' does not exist" in str(e.value)
