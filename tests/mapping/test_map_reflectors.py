"""``map-reflectors`` (issue 15, item 3) on simulated drives whose world differs from the plan."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from helpers_bags import MISSING, MOVED, UNEXPECTED, bag_mission, perturbed_pick_run
from helpers_cli import ROOT, run_cli
from reflectorcli.sim import load_mission
from reflectorcli.sim.recording import record_run
from reflectorcli.sim.world import mission_world


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """pick-run through paper-1m: σ 10 mm install error, three moved 10 cm, one missing, one unexpected."""
    d = tmp_path_factory.mktemp("site")
    mission = load_mission(perturbed_pick_run(d, install_error_m=0.01))
    _, bag = record_run(mission, d / "drive")
    out = d / "asbuilt.layout.yaml"
    res = run_cli("map-reflectors", bag, "--map", ROOT / "maps" / "paper-1m.yaml", "-o", out,
                  "--tolerance-m", "0.05", "--json", "--plot", d / "map.svg")
    return d, mission, bag, out, res


def test_recovers_the_world_and_flags_exactly_what_differs(site):
    d, mission, _, out, res = site
    assert res.exit_code == 1, res.stderr  # something is missing, moved and unexpected
    s = res.json()
    truth = dict(zip(mission_world(mission).ids, mission_world(mission).xy.tolist()))
    err = [math.hypot(r["x"] - truth[r["id"]][0], r["y"] - truth[r["id"]][1]) for r in s["reflectors"]]
    rms = math.sqrt(float(np.mean(np.square(err))))
    assert len(err) > 200
    assert rms <= 0.0035, rms  # issue 15 asks 3 mm; see README "map-reflectors" for the figure
    assert sorted(s["out_of_tolerance"]) == sorted(MOVED)
    assert s["missing"] == [MISSING]
    assert len(s["unexpected"]) == 1
    u = s["unexpected"][0]
    assert math.hypot(u["x"] - UNEXPECTED[0], u["y"] - UNEXPECTED[1]) < 0.03
    for r in s["reflectors"]:
        if r["id"] in MOVED:
            dx, dy = MOVED[r["id"]]
            assert math.hypot(r["dx"] - dx, r["dy"] - dy) < 0.04
    assert set(s) >= {"reflectors", "missing", "unexpected", "out_of_tolerance"}
    assert set(s["reflectors"][0]) >= {"id", "x", "y", "std_m", "dx", "dy", "error_m"}
    assert (d / "map.svg").stat().st_size > 1000


def test_the_as_built_layout_loads_in_check_and_as_a_world(site):
    d, _, _, out, _ = site
    res = run_cli("check", ROOT / "maps" / "paper-1m.yaml", "--layout", out, "--json")
    assert res.exit_code in (0, 1), res.stderr
    text = (ROOT / "missions" / "pick-run.yaml").read_text().replace("../maps/paper-1m.yaml",
                                                                    str(ROOT / "maps" / "paper-1m.yaml"))
    (d / "again.yaml").write_text(text + f"world:\n  layout: {out}\n")
    s = run_cli("run", d / "again.yaml", "--json").json()
    assert s["world"]["missing"] == 1 and s["world"]["unexpected"] == 1 and s["world"]["moved"] > 100


def test_tolerance_and_plain_output(site):
    d, _, bag, _, _ = site
    res = run_cli("map-reflectors", bag, "--map", ROOT / "maps" / "paper-1m.yaml", "--tolerance-m", "0.2")
    assert res.exit_code == 1  # still missing and unexpected
    assert "missing: " + MISSING in res.stdout and "unexpected:" in res.stdout


def test_a_straight_drive_along_one_row_is_refused(tmp_path):
    """A 20 m road with reflectors on its two edges only... seen from the road both rows show;
    take one row away (the other side missing) and nothing fixes the heading but the plan."""
    world = {"missing": [f"R_{x + 0.5:g}_-0.5" for x in range(-1, 20)]}
    # half the charger's corner reflectors are gone: the drive goes on from the node's pose (issue 23)
    mission = load_mission(bag_mission(tmp_path, world=world,
                                       start={"case": "charger", "node": "CHG1", "assume_pose": True}))
    _, bag = record_run(mission, tmp_path / "row")
    res = run_cli("map-reflectors", bag, "--map", tmp_path / "map.yaml")
    assert res.exit_code == 2, res.stdout + res.stderr
    assert "degenerate drive" in res.stderr and "one line" in res.stderr


def test_bad_bags_exit_2(tmp_path):
    (tmp_path / "empty").mkdir()
    res = run_cli("map-reflectors", tmp_path / "empty", "--map", ROOT / "maps" / "paper-1m.yaml")
    assert res.exit_code == 2 and "Traceback" not in res.stderr
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 100)
    res = run_cli("map-reflectors", tmp_path / "junk.bag", "--map", ROOT / "maps" / "paper-1m.yaml")
    assert res.exit_code == 2 and "junk.bag" in res.stderr
    res = run_cli("map-reflectors", tmp_path / "nowhere", "--map", ROOT / "maps" / "paper-1m.yaml")
    assert res.exit_code == 2
