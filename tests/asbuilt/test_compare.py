"""The as-built check: known perturbations are flagged exactly; located CSV errors; as-built layout."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from helpers_cli import MAPS, ROOT, run_cli

from reflectorcli.asbuilt import DEFAULT_TOLERANCE_M, as_built_layout, compare_as_built
from reflectorcli.io.measured import parse_measured, read_measured
from reflectorcli.errors import InputError, UsageError
from reflectorcli.planning.placement import generate_layout
from reflectorcli.model.layout import load_layout
from reflectorcli.survey.csvsheet import survey_csv
from reflectorcli.survey.plan import survey_plan
from reflectorcli.model.topology import load_map

MINI = ROOT / "tests" / "golden" / "survey" / "mini.yaml"


def _sheet_rows(topo, lay):
    return list(csv.DictReader(io.StringIO(survey_csv(survey_plan(topo, lay)))))


def _write_rows(rows, fields=("id", "x", "y")) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _perturb(topo, lay, seed):
    """A measured sheet with known faults: moved out of and within tolerance, removed, blanked, extra."""
    rng = np.random.default_rng(seed)
    rows = _sheet_rows(topo, lay)
    pick = rng.permutation(len(rows))
    far, near, gone, blank = pick[:6], pick[6:12], pick[12:15], pick[15:17]
    truth = {"out": {}, "missing": set(), "unexpected": {}}
    for k in far:
        ang, r = rng.uniform(0, 2 * np.pi), rng.uniform(0.025, 0.08)
        dx, dy = r * math.cos(ang), r * math.sin(ang)
        rows[k]["x"] = repr(float(rows[k]["x"]) + dx)
        rows[k]["y"] = repr(float(rows[k]["y"]) + dy)
        truth["out"][rows[k]["id"]] = (dx, dy)
    for k in near:
        ang, r = rng.uniform(0, 2 * np.pi), rng.uniform(0.0, 0.015)
        rows[k]["x"] = repr(float(rows[k]["x"]) + r * math.cos(ang))
        rows[k]["y"] = repr(float(rows[k]["y"]) + r * math.sin(ang))
    for k in blank:
        rows[k]["x"] = rows[k]["y"] = ""
        truth["missing"].add(rows[k]["id"])
    for k in gone:
        truth["missing"].add(rows[k]["id"])
    kept = [r for i, r in enumerate(rows) if i not in set(gone.tolist())]
    for j in range(2):
        x, y = float(rng.uniform(0, 5)), float(rng.uniform(0, 5))
        kept.append({"id": f"NEW-{j}", "x": repr(x), "y": repr(y)})
        truth["unexpected"][f"NEW-{j}"] = (x, y)
    order = rng.permutation(len(kept))  # the surveyor's order is not the sheet's
    return [kept[i] for i in order], truth


@pytest.mark.parametrize("map_path", MAPS, ids=[m.stem for m in MAPS])
def test_known_perturbations_are_flagged_exactly(map_path):
    topo = load_map(map_path)
    lay = generate_layout(topo)
    rows, truth = _perturb(topo, lay, seed=11)
    check = compare_as_built(lay, parse_measured(_write_rows(rows), file="m.csv"))
    assert {d.id for d in check.out_of_tolerance} == set(truth["out"])
    for d in check.out_of_tolerance:
        dx, dy = truth["out"][d.id]
        assert (d.dx, d.dy) == pytest.approx((dx, dy), abs=1e-9)
    assert set(check.missing) == truth["missing"]
    assert {u.id: (u.x, u.y) for u in check.unexpected} == truth["unexpected"]
    assert check.checked == len(lay) - len(truth["missing"])
    assert not check.passed
    obj = check.to_json_dict()
    assert {"checked", "missing", "out_of_tolerance", "unexpected"} <= set(obj)
    assert all(set(o) >= {"id", "dx", "dy", "error_m"} for o in obj["out_of_tolerance"])


def test_the_csv_sheet_itself_passes_and_tolerance_is_inclusive():
    topo = load_map(MINI)
    lay = generate_layout(topo)
    rows = _sheet_rows(topo, lay)
    check = compare_as_built(lay, parse_measured(survey_csv(survey_plan(topo, lay))))
    assert check.passed and check.checked == len(lay) and check.max_error_m == 0
    rows[0]["x"] = repr(float(rows[0]["x"]) + DEFAULT_TOLERANCE_M)
    assert compare_as_built(lay, parse_measured(_write_rows(rows))).passed
    rows[0]["x"] = repr(float(rows[0]["x"]) + 0.0005)
    assert not compare_as_built(lay, parse_measured(_write_rows(rows))).passed
    assert compare_as_built(lay, parse_measured(_write_rows(rows)), tolerance=0.03).passed
    with pytest.raises(UsageError):
        compare_as_built(lay, parse_measured(_write_rows(rows)), tolerance=-1)


def test_unexpected_alone_does_not_fail_but_is_reported_with_the_nearest_planned():
    topo = load_map(MINI)
    lay = generate_layout(topo)
    rows = _sheet_rows(topo, lay) + [{"id": "R_0.5_0.6", "x": "0.5", "y": "0.52"}]
    check = compare_as_built(lay, parse_measured(_write_rows(rows)))
    assert check.passed
    (u,) = check.unexpected
    assert (u.nearest, round(u.nearest_m, 6)) == ("R_0.5_0.5", 0.02)


# ----------------------------------------------------------------------------- located CSV errors


@pytest.mark.parametrize("text, expected", [
    ("id,x,y\nA,1,zz\n", ["m.csv:2: y: not a number: 'zz'"]),
    ("id,x,y\nA,1,2\nA,2,3\n", ["m.csv:3: id: duplicate id 'A'", "already measured on line 2"]),
    ("id,x,y\nA,,2\n", ["m.csv:2: x: 'x' is blank"]),
    ("id,x,y\nA,1\n", ["m.csv:2: <row>: row has 2 fields"]),
    ("id,x,y\n,1,2\n", ["m.csv:2: id: empty id"]),
    ("id,x,y\nA,nan,2\n", ["m.csv:2: x: not a finite number"]),
    ("id,x,y\nA,1e308,2\n", ["m.csv:2: x: 1e308 m is not a position in a building"]),
    ("id,x,y\nA,1,-2500000\n", ["m.csv:2: y: -2500000 m is not", "millimetres"]),
    ("id,xx,y\nA,1,2\n", ["m.csv:1: x: missing column 'x'", "did you mean 'xx'?"]),
    ("id;x;y\nA;1;2\n", ["m.csv:1: <header>: columns are separated by ';'"]),
    ("", ["m.csv:1: <file>: no header and no rows"]),
    ('id,x,y\n"A,1,2\n', ["m.csv:"]),
])
def test_bad_measured_csv_is_a_located_error(text, expected):
    with pytest.raises(InputError) as exc:
        parse_measured(text, file="m.csv")
    msg = str(exc.value)
    for part in expected:
        assert part in msg


def test_all_problems_are_reported_at_once_and_comments_bom_and_extra_columns_are_fine():
    with pytest.raises(InputError) as exc:
        parse_measured("id,x,y\nA,q,1\nB,1,w\n", file="m.csv")
    assert len(exc.value.issues) == 2
    m = parse_measured("\ufeff# surveyed 2026\nID, X ,Y,note\nA,1,2,ok\n\nB,,,not found\n")
    assert m.ids == ("A", "B") and m.lines == (3, 5)
    assert m.xy[0].tolist() == [1.0, 2.0] and np.isnan(m.xy[1]).all()


def test_read_measured_reports_a_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_measured(tmp_path / "nope.csv")
    (tmp_path / "latin.csv").write_bytes("id,x,y\nÄ,1,2\n".encode("latin-1"))
    with pytest.raises(InputError, match="UTF-8"):
        read_measured(tmp_path / "latin.csv")


def test_unplanned_row_without_position_is_an_error():
    topo = load_map(MINI)
    lay = generate_layout(topo)
    with pytest.raises(InputError, match="m.csv:2: id: 'GHOST' is not a planned reflector"):
        compare_as_built(lay, parse_measured("id,x,y\nGHOST,,\n", file="m.csv"))


# ----------------------------------------------------------------------------- as-built layout


def test_as_built_layout_has_measured_positions_and_loses_calibration_nodes_with_their_corners(tmp_path):
    topo = load_map(MINI)
    lay = generate_layout(topo)
    rows = _sheet_rows(topo, lay)
    by_id = {r["id"]: r for r in rows}
    # CHG1's corners: one missing; P1's: one moved 5 cm; an extra pole appears
    removed = "R_0.5_-0.5"
    moved = "R_4.5_3.5"
    by_id[moved]["x"] = repr(4.55)
    kept = [r for r in rows if r["id"] != removed] + [{"id": "NEW", "x": "2", "y": "-0.6"}]
    check = compare_as_built(lay, parse_measured(_write_rows(kept)))
    built = as_built_layout(topo, check)
    assert removed not in built.ids
    assert built.xy[built.index[moved]].tolist() == [4.55, 3.5]
    assert built.side[built.index["NEW"]] == "surveyed"
    assert built.road[built.index["NEW"]] is None
    assert len(built) == len(lay)  # one removed, one added
    assert "CHG1" in lay.calibration_nodes and "P1" in lay.calibration_nodes
    assert "CHG1" not in built.calibration_nodes and "P1" not in built.calibration_nodes
    assert set(built.calibration_nodes) < set(lay.calibration_nodes)
    assert all(n in built.calibration_nodes for n, _ in built.start_roles)
    assert any("CHG1" in w for w in built.warnings)

    # through the CLI: exit 1, the layout file loads back for `check --layout`
    (tmp_path / "m.csv").write_text(_write_rows(kept))
    out = tmp_path / "as-built.yaml"
    res = run_cli("survey", MINI, "--check", tmp_path / "m.csv", "--write-layout", out, "--json")
    assert res.exit_code == 1, res.stderr
    obj = res.json()
    assert obj["missing"] == [removed]
    assert [o["id"] for o in obj["out_of_tolerance"]] == [moved]
    assert obj["unexpected"][0]["id"] == "NEW"
    assert set(obj["as_built_layout"]["lost_calibration_nodes"]) >= {"CHG1", "P1"}
    loaded = load_layout(out)
    assert loaded.ids == built.ids
    np.testing.assert_array_equal(loaded.xy, built.xy)
    assert loaded.side == built.side and loaded.calibration_nodes == built.calibration_nodes
    assert loaded.map_path is not None and load_map(loaded.map_path).name == topo.name


def test_check_command_accepts_the_as_built_layout_when_it_exists(tmp_path):
    from reflectorcli.cli import app

    if "check" not in {c.name for c in app.registered_commands}:
        pytest.skip("the coverage `check` command is not registered yet")
    topo = load_map(MINI)
    lay = generate_layout(topo)
    (tmp_path / "m.csv").write_text(survey_csv(survey_plan(topo, lay)))
    out = tmp_path / "as-built.yaml"
    assert run_cli("survey", MINI, "--check", tmp_path / "m.csv", "--write-layout", out).exit_code == 0
    res = run_cli("check", MINI, "--layout", out, "--json")
    assert res.exit_code in (0, 1), res.stderr
    assert res.json()["reflectors"] == len(lay)


def test_cli_check_passes_with_exit_0_and_prints_a_table(tmp_path):
    topo = load_map(MINI)
    lay = generate_layout(topo)
    (tmp_path / "m.csv").write_text(survey_csv(survey_plan(topo, lay)))
    res = run_cli("survey", MINI, "--check", tmp_path / "m.csv")
    assert res.exit_code == 0, res.stderr
    assert "PASS" in res.stdout and f"{len(lay)} of {len(lay)}" in res.stdout
    res = run_cli("survey", MINI, "--check", tmp_path / "m.csv", "--json")
    obj = res.json()
    assert obj["pass"] is True and obj["checked"] == len(lay) and obj["missing"] == []


def test_cli_check_failing_prints_the_deviation_table_and_exits_1(tmp_path):
    topo = load_map(MINI)
    lay = generate_layout(topo)
    rows = _sheet_rows(topo, lay)
    rows[3]["y"] = repr(float(rows[3]["y"]) - 0.04)
    (tmp_path / "m.csv").write_text(_write_rows(rows[:-1]))
    res = run_cli("survey", MINI, "--check", tmp_path / "m.csv", "--tolerance-m", "0.01")
    assert res.exit_code == 1
    assert "FAIL" in res.stdout and "Out of tolerance" in res.stdout and rows[3]["id"] in res.stdout
    assert "-40.0" in res.stdout  # dy in millimetres
    assert "Missing (1)" in res.stdout and rows[-1]["id"] in res.stdout


def test_cli_check_bad_csv_exits_2_with_file_line_column(tmp_path):
    (tmp_path / "m.csv").write_text("id,x,y\nR_0.5_0.5,0.5,abc\n")
    res = run_cli("survey", MINI, "--check", tmp_path / "m.csv")
    assert res.exit_code == 2
    assert f"{tmp_path / 'm.csv'}:2: y: not a number: 'abc'" in res.stderr
    assert "Traceback" not in res.stderr


def test_sheets_can_be_made_from_an_as_built_layout_with_surveyed_reflectors(tmp_path):
    topo = load_map(MINI)
    lay = generate_layout(topo)
    rows = _sheet_rows(topo, lay) + [{"id": "NEW", "x": "2", "y": "-0.6"}]
    (tmp_path / "m.csv").write_text(_write_rows(rows))
    built = tmp_path / "as-built.yaml"
    assert run_cli("survey", MINI, "--check", tmp_path / "m.csv", "--write-layout", built).exit_code == 0
    res = run_cli("survey", MINI, "--layout", built, "-f", "csv,html,svg,dxf,imk", "-o", tmp_path / "s", "--json")
    assert res.exit_code == 0, res.stderr
    assert res.json()["reflectors"] == len(lay) + 1
    sheet = list(csv.DictReader(io.StringIO((tmp_path / "s" / "survey-mini.survey.csv").read_text())))
    new = next(r for r in sheet if r["id"] == "NEW")
    # walked with the nearest road (main), on the right-hand (back) leg since y < 0
    assert new["side"] == "surveyed" and new["road"] == ""
    main_rows = [int(r["seq"]) for r in sheet if r["road"] == "main"]
    assert min(main_rows) < int(new["seq"]) < max(main_rows)
