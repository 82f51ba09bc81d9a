"""Survey ties an installer can measure: a clear line, at most survey.max_tie_m, else a mounted reflector.

The oracle is shapely's own relation (the open tie meets an obstacle's interior), independent of
:func:`reflectorcli.geometry.sight.sightline_blocked` that the plan uses.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from helpers_cli import MAPS, ROOT, run_cli
from helpers_survey import assert_ties_measurable, crosses, read_csv_sheet, read_imk_sheet

from reflectorcli.model.topology import load_map
from reflectorcli.planning.placement import generate_layout
from reflectorcli.survey.formats import render_survey, survey_file_name
from reflectorcli.survey.imk import IMK_SUBTYPE_CYLINDER, IMK_SUBTYPE_FLAT, IMK_TYPE_REFLECTOR
from reflectorcli.survey.plan import survey_plan

MINI = ROOT / "tests" / "golden" / "survey" / "mini.yaml"
PAPER = ROOT / "maps" / "paper-1m.yaml"


@pytest.mark.parametrize("path", [*MAPS, MINI], ids=[*(m.stem for m in MAPS), "mini"])
def test_no_tie_crosses_an_obstacle_or_is_too_long_on_every_example_map(path):
    topo = load_map(path)
    plan = survey_plan(topo, generate_layout(topo))
    assert_ties_measurable(topo, plan)


def test_paper_map_ties_no_longer_cross_the_racks_from_the_stations():
    topo = load_map(PAPER)
    plan = survey_plan(topo, generate_layout(topo))
    # what the nearest-two rule tied before: P1/P2 to the next aisles, straight through the shelves
    refs = np.array([(r.x, r.y) for r in plan.refs])
    d = np.hypot(plan.xy[:, None, 0] - refs[None, :, 0], plan.xy[:, None, 1] - refs[None, :, 1])
    nearest = np.argsort(d, axis=1, kind="stable")[:, :2]
    lines = shapely.linestrings(np.stack([np.broadcast_to(plan.xy[:, None, :], (len(plan), 2, 2)).reshape(-1, 2),
                                          refs[nearest.ravel()]], axis=1))
    crossed = crosses(lines, [o.polygon for o in topo.obstacles])
    assert crossed.sum() > 50, "the old rule crossed the racks (the reason for this rule)"
    assert_ties_measurable(topo, plan)
    # stations still tie the reflectors of their own aisle; the mid-aisle ones chain along it
    assert plan.reflector_ties > 0 and plan.untied == 0


def test_references_come_first_and_the_fallback_is_the_nearest_earlier_clear_reflector():
    topo = load_map(MINI)
    plan = survey_plan(topo, generate_layout(topo))
    by_id = {plan.ids[r]: r for r in range(len(plan))}
    # T1 is on the column's south face: P1 is behind the column, CHG1 and MARK-W beyond 5 m
    t1 = [(rp.label, round(d, 3)) for rp, d in plan.ties(by_id["T1"])]
    assert t1 == [("MARK-E", 2.746), ("X1 (reflector, seq 8)", 0.7)]
    # the far end of the spur: MARK-E at 5.83 m is over the 5 m cap, so the reflector below it
    r = by_id["R_3.5_3.5"]
    ties = plan.ties(r)
    assert ties[0][0].id == "P1" and ties[1][0].kind == "reflector" and ties[1][0].id == "R_3.5_2.5"
    assert ties[1][0].seq == by_id["R_3.5_2.5"] + 1
    # with the cap at 30 m every reflector ties to two references (T1: MARK-E and CHG1, 6.1 m)
    wide = load_map(MINI)
    from dataclasses import replace

    plan30 = survey_plan(replace(wide, survey_max_tie=30.0), generate_layout(wide))
    assert plan30.reflector_ties == 0 and plan30.untied == 0
    assert [rp.id for rp, _ in plan30.ties(by_id["T1"])] == ["MARK-E", "CHG1"]


def test_the_first_reflector_with_nothing_in_reach_has_a_blank_tie():
    from dataclasses import replace

    topo = load_map(MINI)
    plan = survey_plan(replace(topo, survey_max_tie=0.4), generate_layout(topo))
    assert np.isnan(plan.tie_dist[0]).all() and plan.ties(0) == []
    # 1 m spacing (X1 0.5 m from its neighbour): nothing within 0.4 m, so nothing is tied at all
    assert plan.untied == len(plan)


def test_imk_writes_each_reflectors_own_type_and_size():
    topo = load_map(MINI)
    plan = survey_plan(topo, generate_layout(topo))
    marks = read_imk_sheet(render_survey(plan, "imk"))
    by_id = {plan.ids[r]: marks[r] for r in range(len(plan))}
    assert by_id["T1"][3:6] == (IMK_TYPE_REFLECTOR, IMK_SUBTYPE_FLAT, 100)  # 0.1 m tape
    assert by_id["X1"][3:6] == (IMK_TYPE_REFLECTOR, IMK_SUBTYPE_CYLINDER, 80)
    assert all(m[3:6] == (1, 2, 80) for k, m in by_id.items() if k != "T1")
    # the published SOPAS layouts (sick_scan_xd issue 229) read "1 2 60": a 60 mm pole
    assert (IMK_TYPE_REFLECTOR, IMK_SUBTYPE_CYLINDER) == (1, 2)


def test_imk_size_follows_an_extras_own_diameter_and_a_flat_default(tmp_path):
    text = MINI.read_text().replace("- {id: X1, at: [6, 0.5]}", "- {id: X1, at: [6, 0.5], diameter_m: 0.06}")
    p = tmp_path / "m.yaml"
    p.write_text(text)
    topo = load_map(p)
    plan = survey_plan(topo, generate_layout(topo))
    marks = {plan.ids[r]: m for r, m in enumerate(read_imk_sheet(render_survey(plan, "imk")))}
    assert marks["X1"][4:6] == (IMK_SUBTYPE_CYLINDER, 60)
    flat = tmp_path / "flat.yaml"
    flat.write_text(MINI.read_text().replace("  diameter_m: 0.08\n", "  diameter_m: 0.08\n  type: flat\n  width_m: 0.05\n")
                    .replace("- {id: X1, at: [6, 0.5]}", "- {id: X1, at: [6, 0.5], facing_deg: 90}"))
    topo = load_map(flat)
    plan = survey_plan(topo, generate_layout(topo))
    marks = {plan.ids[r]: m for r, m in enumerate(read_imk_sheet(render_survey(plan, "imk")))}
    assert marks["R_0.5_0.5"][3:6] == (1, IMK_SUBTYPE_FLAT, 50)
    assert marks["X1"][3:6] == (1, IMK_SUBTYPE_FLAT, 50)  # an extra takes the map's default type


def test_imk_overrides_replace_the_codes_on_every_line(tmp_path):
    res = run_cli("survey", MINI, "-f", "imk", "-o", tmp_path, "--imk-type", "3", "--imk-subtype", "4")
    assert res.exit_code == 0, res.stderr
    marks = read_imk_sheet((tmp_path / survey_file_name("survey-mini", "imk")).read_bytes())
    assert {m[3:5] for m in marks} == {(3, 4)}
    res = run_cli("survey", MINI, "-f", "imk", "-o", tmp_path / "b", "--imk-subtype", "300")
    assert res.exit_code == 2 and "0..255" in res.stderr


@pytest.mark.parametrize("body, where", [
    ("survey:\n  max_tie_m: -1\n", "survey.max_tie_m"),
    ("survey:\n  max_tie_m: many\n", "survey.max_tie_m"),
    ("survey:\n  max_tie: 30\n", "survey.max_tie"),
    ("survey: 30\n", "survey"),
])
def test_bad_survey_keys_are_located_with_exit_2(tmp_path, body, where):
    text = MINI.read_text().replace("survey:\n  max_tie_m: 5\n", body)
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    res = run_cli("survey", p, "-f", "csv", "-o", tmp_path / "out")
    assert res.exit_code == 2, res.stderr
    assert "Traceback" not in res.stderr
    line = text.splitlines().index(next(ln for ln in text.splitlines() if ln.startswith("survey"))) + 1
    first = res.stderr.strip().splitlines()[0]
    assert f"bad.yaml:{line}" in first or f"bad.yaml:{line + 1}" in first, res.stderr
    assert where in res.stderr
    if "max_tie:" in body:
        assert "max_tie_m" in res.stderr  # did you mean


def test_as_built_check_takes_the_csv_sheet_with_reflector_ties(tmp_path):
    res = run_cli("survey", MINI, "-f", "csv", "-o", tmp_path)
    assert res.exit_code == 0, res.stderr
    sheet = tmp_path / survey_file_name("survey-mini", "csv")
    rows = read_csv_sheet(sheet.read_bytes())
    assert any("(reflector, seq" in r["ref2"] for r in rows)  # quoted cells with a comma inside
    res = run_cli("survey", MINI, "--check", sheet, "--json")
    assert res.exit_code == 0, res.stderr
    import json

    out = json.loads(res.stdout)
    assert out["checked"] == len(rows) and not out["missing"] and not out["out_of_tolerance"]
