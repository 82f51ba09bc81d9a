"""``batch --study faults`` (issue 20): slip magnitude as the level, a random place per run, the
four outcomes per level."""

from __future__ import annotations

import json

from helpers_cli import run_cli
from helpers_sim import LINE_MAP, deep_merge, write_case
from reflectorcli.sim import load_mission
from reflectorcli.studies.faults import SLIP_AT_PATH, fault_level_sets, fault_rates
from reflectorcli.studies.records import RunRecord
from reflectorcli.studies.sweeps import STUDIES, study_levels

LINE_NOISY = deep_merge(LINE_MAP, {"lidar": {"range_noise_m": 0.005, "bearing_noise_deg": 0.05}})
NOISY = {"sensors": {"compass_noise_deg": 0.3, "odometer_noise": 0.001, "miss_prob": 0.05}}


def test_the_study_is_listed_with_the_issue_levels():
    study, levels = study_levels("faults")
    assert study is STUDIES["faults"] and levels == (0.1, 0.3, 0.6, 1.0)


def test_level_sets_fix_the_slip_and_draw_its_place_within_the_route(tmp_path):
    m = load_mission(write_case(tmp_path, NOISY, LINE_NOISY))
    sets, draws, note = fault_level_sets(m, [0.1, 0.6])
    assert [s["disturbance.slips"][0]["dx_m"] for s in sets] == [0.1, 0.6]
    lo, hi = draws[SLIP_AT_PATH]
    assert lo == 1.0 and hi == m.route_length - 1.0 and "random place" in note
    # a level set with a drawn place is a valid mission
    m2 = m.with_overrides({**sets[1], SLIP_AT_PATH: 5.0})
    assert m2.spec.disturbance.slips[0].at_m == 5.0 and m2.spec.disturbance.slips[0].dx_m == 0.6


def _rec(i, **summary):
    base = {"reached_goal": True, "on_road": True, "stopped": None,
            "localization": {"wrong_resets": 0, "lost_events": 0, "relocalizations": {"ok": 0, "ambiguous": 0}}}
    base.update(summary)
    return RunRecord(i, i, (), base)


def test_fault_rates_count_the_four_outcomes():
    recs = [_rec(0), _rec(1, reached_goal=False, stopped={"reason": "ambiguous"}),
            _rec(2, reached_goal=False, on_road=False),
            _rec(3, localization={"wrong_resets": 2, "lost_events": 1, "relocalizations": {"ok": 1}}),
            RunRecord(4, 4, (), None, "boom")]
    f = fault_rates(recs)
    assert (f["runs"], f["reached"], f["safe_stop"], f["off_road"], f["wrong_reset"]) == (4, 2, 1, 1, 1)
    assert f["rates"]["reached"] == 0.5 and f["lost_events"] == 1 and f["relocalizations_ok"] == 1


def test_batch_study_faults_reports_the_rates_per_level_and_draws_the_place_per_run(tmp_path):
    path = write_case(tmp_path, NOISY, LINE_NOISY)
    out = tmp_path / "runs.csv"
    res = run_cli("batch", path, "--study", "faults", "--levels", "0.1,0.6", "--runs", "3", "--workers", "1",
                  "-o", out, "--plot", tmp_path / "f.svg", "--json")
    assert res.exit_code == 0, res.stderr
    d = res.json()
    lv = d["study"]["levels"]
    assert [x["level"] for x in lv] == [0.1, 0.6]
    for x in lv:
        f = x["faults"]
        assert f["runs"] == 3 and f["wrong_reset"] == 0 and f["off_road"] == 0
    assert lv[0]["faults"]["rates"]["reached"] == 1.0
    assert lv[1]["faults"]["safe_stop"] >= 1  # beyond half a spacing on a periodic row
    rows = out.read_text(encoding="utf-8").splitlines()
    col = rows[0].split(",").index(SLIP_AT_PATH)
    places = {r.split(",")[col] for r in rows[1:]}
    assert len(places) >= 3  # drawn per run
    assert (tmp_path / "f.svg").stat().st_size > 1000
    again = run_cli("batch", path, "--study", "faults", "--levels", "0.1,0.6", "--runs", "3", "--workers", "1",
                    "--json").json()
    for k in ("wall_time_s",):
        d.pop(k), again.pop(k)
    assert json.dumps(d["study"], sort_keys=True) == json.dumps(again["study"], sort_keys=True)
