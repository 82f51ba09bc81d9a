"""Bad ``world:`` entries of a mission: located messages, exit 2 (issue 12, item 3)."""

from __future__ import annotations

from helpers_mission_errors import case, messages


def test_unknown_missing_reflector(tmp_path):
    assert messages(case(tmp_path, extra=["world:", "  missing: [R_1.5_0.5, R_1.5_0.7]"])) == [
        "10: world.missing[1]: unknown reflector 'R_1.5_0.7' in the world's layout | did you mean 'R_1.5_0.5'?"]


def test_missing_listed_twice(tmp_path):
    msgs = messages(case(tmp_path, extra=["world:", "  missing: [R_1.5_0.5, R_1.5_0.5]"]))
    assert msgs == ["10: world.missing[1]: reflector 'R_1.5_0.5' is listed twice"]


def test_inverted_obstacle_and_missing_layout_all_reported(tmp_path):
    msgs = messages(case(tmp_path, extra=["world:", "  layout: nowhere.layout.yaml", "  obstacles:",
                                          "    - {id: pallet, rect: [3, 1, 2, 2]}"]))
    assert len(msgs) == 2
    assert msgs[0].startswith("10: world.layout: world layout file 'nowhere.layout.yaml' does not exist")
    assert msgs[1].startswith("12: world.obstacles[0].rect: rect is empty or inverted")


def test_bad_values_and_keys(tmp_path):
    msgs = messages(case(tmp_path, extra=["world:", "  install_error_m: -0.01", "  shiny:",
                                          "    - {at: [1, 2], widht_m: 0.1}"]))
    assert msgs[0].startswith("10: world.install_error_m:")
    assert any(m.startswith("12: world.shiny[0].widht_m:") and "width_m" in m for m in msgs)


def test_world_layout_of_another_map(tmp_path):
    from reflectorcli.model.layout import write_layout
    from reflectorcli.planning.placement import generate_layout
    from reflectorcli.model.topology import load_map
    from helpers_cli import MAPS

    other = generate_layout(load_map(next(m for m in MAPS if m.name == "paper-1m.yaml")))
    write_layout(other, tmp_path / "other.layout.yaml")
    msgs = messages(case(tmp_path, extra=["world:", "  layout: other.layout.yaml"]))
    assert msgs == ["10: world.layout: world layout is for map 'paper-1m', the mission's map is 'line'"]
