"""Issue 23, "a newcomer's first hour", as a user meets it: tables that fit 80 columns, progress
off a terminal and --quiet, one message per mistake, every input kind named in the wrong place."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from helpers_batch import short_mission_text
from helpers_cli import ROOT, run_cli, write
from rich.cells import cell_len

from reflectorcli.cli import common
from reflectorcli.cli import progress as progress_mod


@pytest.fixture
def columns_80(monkeypatch):
    """An 80-column terminal: REFLECTORCLI_WIDTH sets the consoles' width (made again when it changes)."""
    monkeypatch.setenv("REFLECTORCLI_WIDTH", "80")
    yield
    monkeypatch.undo()
    assert common.out.width != 80 or common.out.is_terminal  # back to the default for the tests that follow


@pytest.fixture
def short(tmp_path) -> Path:
    return write(tmp_path, "short.yaml", short_mission_text())


def _fits(text: str, width: int = 80) -> None:
    for line in text.splitlines():
        assert cell_len(line.rstrip()) <= width, line
    assert "…" not in text, text  # no number (or anything else) cut short


# ----------------------------------------------------------------------------- 2. tables that fit


def test_run_tables_fit_80_columns_and_show_every_figure_whole(columns_80, short):
    res = run_cli("run", short)
    assert res.exit_code == 0, res.stderr
    _fits(res.stdout)
    js = run_cli("run", short, "--json").json()
    for value in (js["tracking"]["cross_track_rms_m"], js["tracking"]["cross_track_max_m"],
                  js["localization"]["fix_rms_m"]):
        assert f"{value * 1000:.1f}" in res.stdout  # in mm, whole
    assert f"{js['sim_time_s']:.1f}" in res.stdout  # times in s
    assert "(continued, 2 of 2)" in res.stdout  # 14 columns do not fit 80: stacked, the leg repeated


def test_batch_study_tables_fit_80_columns_in_mm(columns_80, short):
    res = run_cli("batch", short, "--study", "sunlight", "--levels", "0,1", "--runs", "1", "--workers", "1")
    assert res.exit_code == 0, res.stderr
    _fits(res.stdout)
    assert "Errors over the runs, mm" in res.stdout and "errors in mm" in res.stdout
    js = run_cli("batch", short, "--study", "sunlight", "--levels", "0,1", "--runs", "1", "--workers", "1",
                 "--json").json()
    assert "cross_track_rms_m" in js  # JSON keeps SI, units in keys


@pytest.mark.parametrize("args", [("layout", ROOT / "maps" / "paper-1m.yaml"),
                                  ("check", ROOT / "maps" / "nav350-aisles.yaml"),
                                  ("doctor",)])
def test_other_commands_fit_80_columns(columns_80, args):
    res = run_cli(*args)
    assert res.exit_code == 0, res.stderr
    _fits(res.stdout)


# ----------------------------------------------------------------------------- 3. progress


@pytest.fixture
def eager_progress(monkeypatch):
    """Progress at once and every call, as on work that takes minutes."""
    monkeypatch.setattr(progress_mod, "FIRST_AFTER_S", 0.0)
    monkeypatch.setattr(progress_mod, "LINE_EVERY_S", 0.0)


def test_progress_off_a_terminal_is_lines_on_stderr_and_quiet_silences_them(eager_progress):
    res = run_cli("check", ROOT / "maps" / "paper-1m.yaml", "--json")
    assert res.exit_code == 0
    assert res.json()["pass"] is True  # stdout is the JSON object alone
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("checking coverage: ")]
    assert lines and all(re.fullmatch(r"checking coverage: \d+ % \(.+\) · \d+ s", ln) for ln in lines), res.stderr
    assert "100 %" in lines[-1] or len(lines) > 1
    quiet = run_cli("check", ROOT / "maps" / "paper-1m.yaml", "--json", "--quiet")
    assert quiet.exit_code == 0 and "checking coverage" not in quiet.stderr
    assert quiet.stdout == res.stdout


def test_scan_reports_progress_per_frame(eager_progress, tmp_path):
    rows = ["angle_deg,range_m,intensity,frame"]
    for frame in range(3):
        rows += [f"{a / 2:.1f},{2.0 if 20 <= a <= 24 else 5.0},{900 if 20 <= a <= 24 else 50},{frame}"
                 for a in range(0, 80)]
    log = write(tmp_path, "log.csv", "\n".join(rows) + "\n")
    res = run_cli("scan", log, "--json")
    assert res.exit_code == 0, res.stderr
    assert "scan: reflectors in 3 frames: 100 % (3 of 3)" in res.stderr
    assert "reflectors in" not in run_cli("scan", log, "--json", "-q").stderr


def test_the_compile_note_is_one_whole_line_before_any_progress(eager_progress, monkeypatch, short):
    import reflectorcli.sim.lidar_kernel as lk

    monkeypatch.setattr(lk, "kernels_cached", lambda: False)
    res = run_cli("batch", short, "--runs", "2", "--workers", "1", "--json")
    lines = res.stderr.splitlines()
    note = [ln for ln in lines if "compiling" in ln]
    assert note == ["compiling the simulator's kernels (the first run on this machine; cached afterwards, "
                    "10–20 s) ..."]
    assert lines.index(note[0]) < min((k for k, ln in enumerate(lines) if " %" in ln), default=len(lines))


# ----------------------------------------------------------------------------- 6. one mistake, one message


def test_the_same_mistake_repeated_is_grouped(tmp_path):
    lay = tmp_path / "fine.layout.yaml"
    assert run_cli("layout", ROOT / "maps" / "fine-0.5m.yaml", "-o", lay).exit_code == 0
    res = run_cli("check", ROOT / "maps" / "paper-1m.yaml", "--layout", lay)
    assert res.exit_code == 2
    assert res.stderr.count("is not a node of map 'paper-1m'") == 3
    assert res.stderr.count("hint: was this layout made for another map?") == 1
    assert re.search(r"\.\.\. and \d+ more like it", res.stderr), res.stderr
    assert len(res.stderr.splitlines()) <= 6


def test_a_key_typo_and_a_bad_start_case_are_reported_together(tmp_path):
    text = (ROOT / "missions" / "pick-run.yaml").read_text(encoding="utf-8")
    text = text.replace("map: ../maps/", f"map: {(ROOT / 'maps').as_posix()}/").replace("seed: 7", "sed: 7")
    text = text.replace("case: charger, node: CHG1", "case: previous_target, node: CHG1")
    res = run_cli("run", write(tmp_path, "m.yaml", text))
    assert res.exit_code == 2
    assert "unknown key 'sed' (did you mean 'seed'?)" in res.stderr
    assert "start.case: node 'CHG1' cannot serve the start case 'previous_target'" in res.stderr
    assert "2 problems found" in res.stderr


@pytest.fixture
def inputs(tmp_path) -> dict[str, Path]:
    lay = tmp_path / "paper.layout.yaml"
    assert run_cli("layout", ROOT / "maps" / "paper-1m.yaml", "-o", lay).exit_code == 0
    bag = tmp_path / "drive.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n" + bytes(64))
    return {
        "map": ROOT / "maps" / "paper-1m.yaml", "mission": ROOT / "missions" / "pick-run.yaml", "layout": lay,
        "dxf": ROOT / "maps" / "small-warehouse.dxf", "bag": bag,
        "scans": write(tmp_path, "scans.json", '{"scans": [{"prior": [1, 0.5, 0], "detections": [[1.2, 10]]}]}\n'),
        "csv": write(tmp_path, "log.csv", "angle_deg,range_m,intensity\n0,1.0,100\n"),
    }


@pytest.mark.parametrize("argv, given, needle", [
    (["check", "{dxf}"], "dxf", "this is a DXF drawing, not a map file"),
    (["check", "{scans}"], "scans", "this is a scans file (SCANS.json), not a map file"),
    (["check", "{bag}"], "bag", "this is a ROS bag, not a map file"),
    (["check", "{layout}"], "layout", "this is a layout file, not a map file"),
    (["layout", "{mission}"], "mission", "this is a mission file, not a map file"),
    (["run", "{map}"], "map", "this is a map file, not a mission file"),
    (["run", "{csv}"], "csv", "this is a lidar log (CSV), not a mission file"),
    (["locate", "{layout}", "{map}"], "map", "this is a map file, not a scans file (SCANS.json); "
                                             "locate takes LAYOUT SCANS.json"),
    (["locate", "{layout}", "{bag}"], "bag", "this is a ROS bag, not a scans file"),
    (["locate", "{scans}", "{scans}"], "scans", "locate takes LAYOUT SCANS.json"),
    (["scan", "{layout}"], "layout", "this is a layout file, not a ROS bag or a lidar log (CSV)"),
    (["map-reflectors", "{mission}", "--map", "{map}"], "mission", "this is a mission file, not a ROS bag"),
    (["import-dxf", "{map}", "-o", "{out}", "--grid-m", "1"], "map", "this is a map file, not a DXF drawing"),
    (["survey", "{map}", "--check", "{layout}"], "layout", "not a measured-positions sheet (CSV)"),
])
def test_every_input_kind_is_named_in_the_wrong_place(inputs, tmp_path, argv, given, needle):
    args = [a.format(**inputs, out=tmp_path / "out.yaml") for a in argv]
    res = run_cli(*args)
    assert res.exit_code == 2
    assert needle in res.stderr, res.stderr
    assert str(inputs[given]) in res.stderr.splitlines()[0]
    assert len(res.stderr.splitlines()) == 2  # one located message and its hint, not a dozen schema errors


def test_locate_with_its_arguments_swapped_says_so(inputs):
    res = run_cli("locate", inputs["scans"], inputs["layout"])
    assert res.exit_code == 2
    assert "the two files are swapped" in res.stderr
    assert f"reflectorcli locate {inputs['layout']} {inputs['scans']}" in res.stderr


def test_survey_names_the_reflectors_without_a_tie(tmp_path):
    text = (ROOT / "maps" / "paper-1m.yaml").read_text(encoding="utf-8")
    assert "\nsurvey:" not in text
    m = write(tmp_path, "short-ties.yaml", text + "survey:\n  max_tie_m: 0.5\n")
    res = run_cli("survey", m, "--format", "csv", "-o", tmp_path / "sheets")
    assert res.exit_code == 0, res.stderr
    warning = " ".join(res.stderr.split())  # the console wraps it
    found = re.search(r"(\d[\d,]*) of 336 reflectors have no tie \((R_\S+) \(seq (\d+)\), (R_\S+) \(seq \d+\), "
                      r"(R_\S+) \(seq \d+\) and ([\d,]+) more\)", warning)
    assert found, warning
    assert int(found.group(1).replace(",", "")) == 3 + int(found.group(6).replace(",", ""))
