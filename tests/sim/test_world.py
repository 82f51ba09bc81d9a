"""The world is not the plan (issue 12, item 3): seeded perturbations, what the lidar sees, what
the run reports."""

from __future__ import annotations

import numpy as np
import pytest

from helpers_sim import LINE_MAP, PERFECT, deep_merge, write_case
from reflectorcli.sim import load_mission, simulate
from reflectorcli.sim.runner import sim_parts
from reflectorcli.sim.world import MOVED_TOL_M, build_world, mission_world

XY = np.array([[x + 0.5, s * 0.5] for x in range(-1, 20) for s in (-1, 1)], dtype=float)
IDS = tuple(f"R{k}" for k in range(len(XY)))


def test_placement_error_is_seeded_and_deterministic():
    a = build_world(XY, IDS, radius=0.04, install_error=0.01, seed=3)
    b = build_world(XY, IDS, radius=0.04, install_error=0.01, seed=3)
    c = build_world(XY, IDS, radius=0.04, install_error=0.01, seed=4)
    assert np.array_equal(a.xy, b.xy)
    assert not np.array_equal(a.xy, c.xy)
    assert a.moved == int(np.count_nonzero(np.hypot(*(a.xy - XY).T) > MOVED_TOL_M))


def test_placement_error_has_the_stated_spread():
    xy = np.zeros((20_000, 2))
    w = build_world(xy, tuple(map(str, range(len(xy)))), radius=0.04, install_error=0.02, seed=11)
    assert np.std(w.xy) == pytest.approx(0.02, rel=0.03)
    assert abs(np.mean(w.xy)) < 0.001


def test_a_missing_reflector_does_not_move_the_others():
    full = build_world(XY, IDS, radius=0.04, install_error=0.01, seed=5)
    less = build_world(XY, IDS, radius=0.04, install_error=0.01, seed=5, missing=("R3",))
    assert "R3" not in less.ids and less.missing == ("R3",)
    keep = [k for k, rid in enumerate(full.ids) if rid != "R3"]
    assert np.array_equal(full.xy[keep], less.xy)


def test_shiny_spots_and_as_built_truth():
    moved = XY.copy()
    moved[2] += (0.1, 0.0)
    w = build_world(XY, IDS, radius=0.04, as_built=(IDS[:-1] + ("NEW",), moved), shiny=((3.0, 1.0, 0.2),))
    assert w.ids[-1] == "shiny.1" and w.shiny_mask.tolist().count(True) == 1
    assert w.radius[-1] == pytest.approx(0.1)
    assert w.plan_index[-1] == -1 and w.plan_index[-2] == -1  # shiny, and NEW (not in the plan)
    assert w.moved == 1 and w.unexpected == 1 and w.missing == (IDS[-1],)
    assert w.summary()["moved"] == 1 and w.summary()["missing"] == 1 and w.summary()["shiny"] == 1


#: the line map with a real lidar's noise (a noiseless localizer rejects any misplaced return)
NOISY_MAP = deep_merge(LINE_MAP, {"lidar": {"range_noise_m": 0.01, "bearing_noise_deg": 0.1}})


#: a world with placement errors fails the corner calibration of the noise-free lidar and every
#: fix after it (residuals beyond a zero noise): since issue 20 and 23 that ends the run (a failed
#: calibration, then lost after refused scans) unless the mission assumes the node's pose and keeps
#: the paper's path; these tests study what the lidar sees, on the paper's path
ASSUME = {"start": {"case": "charger", "node": "CHG1", "assume_pose": True}, "localization": {"relocalize": False}}


def _mission(tmp_path, world=None, map_data=None):
    m = deep_merge(PERFECT, {"world": world, **ASSUME} if world is not None else {})
    return load_mission(write_case(tmp_path, m, map_data))


def test_no_world_section_is_the_plan_exactly(tmp_path):
    plain = simulate(_mission(tmp_path)).summary()
    zero = simulate(_mission(tmp_path, {"install_error_m": 0.0, "missing": [], "shiny": []})).summary()
    for s in (plain, zero):
        s.pop("wall_time_s")
    assert plain == zero
    assert plain["world"]["moved"] == 0 and plain["localization"]["wrong_associations"] == 0


def test_the_lidar_sees_the_world_and_the_localizer_keeps_the_plan(tmp_path):
    mission = _mission(tmp_path, {"install_error_m": 0.01, "missing": ["R_5.5_0.5"],
                                  "shiny": [{"at": [8.0, 1.0], "width_m": 0.1}],
                                  "obstacles": [{"id": "pallet", "rect": [10.2, 0.1, 11.8, 0.4]}]})
    parts = sim_parts(mission)
    world = mission_world(mission)
    assert np.array_equal(parts.lidar.xy, world.xy)
    assert np.array_equal(parts.localizer.xy, mission.layout.xy)
    assert len(world) == len(mission.layout) - 1 + 1
    # the pallet (on the road side, by the north row) hides the reflectors behind it
    behind = [k for k, rid in enumerate(world.ids) if rid in ("R_10.5_0.5", "R_11.5_0.5")]
    vis, _ = parts.lidar.visible(10.5, -0.2)
    assert not set(behind) & set(vis.tolist())
    s = simulate(mission).summary()
    assert s["world"]["missing"] == 1 and s["world"]["shiny"] == 1 and s["world"]["moved"] > 30
    assert s["reached_goal"]


def test_a_shiny_spot_where_a_reflector_fell_is_a_wrong_association(tmp_path):
    s = simulate(_mission(tmp_path, {"missing": ["R_6.5_0.5", "R_6.5_-0.5"],
                                     "shiny": [{"at": [6.52, 0.5], "width_m": 0.08},
                                               {"at": [6.52, -0.5], "width_m": 0.08}]}, NOISY_MAP)).summary()
    assert s["localization"]["wrong_associations"] > 0
    clean = simulate(_mission(tmp_path, map_data=NOISY_MAP)).summary()
    assert clean["localization"]["wrong_associations"] == 0


def test_the_world_follows_the_run_seed_and_overrides(tmp_path):
    mission = _mission(tmp_path, {"install_error_m": 0.01})
    a, b = mission_world(mission, 1).xy.copy(), mission_world(mission, 2).xy.copy()
    assert not np.array_equal(a, b)
    assert np.array_equal(a, mission_world(mission, 1).xy)
    bigger = mission.with_overrides({"world.install_error_m": 0.05})
    assert np.std(mission_world(bigger, 1).xy - mission.layout.xy) > 3 * np.std(a - mission.layout.xy)


def test_batch_randomize_may_draw_the_install_error(tmp_path):
    from helpers_cli import run_cli

    path = write_case(tmp_path, deep_merge(PERFECT, {"batch": {"randomize": {"world.install_error_m": [0.0, 0.02]}},
                                                     **ASSUME}))
    res = run_cli("batch", path, "--runs", "2", "--workers", "1", "--json")
    assert res.exit_code == 0, res.stderr
    assert res.json()["ok"] == 2
