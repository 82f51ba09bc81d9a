"""Survey sheets: every format read back and compared with the layout, on every example map."""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest
from helpers_cli import MAPS, ROOT, run_cli
from helpers_survey import read_csv_sheet, read_dxf_sheet, read_html_sheet, read_imk_sheet, read_svg_sheet

from reflectorcli.errors import InputError, UsageError
from reflectorcli.planning.placement import generate_layout
from reflectorcli.model.layout import write_layout
from reflectorcli.survey.csvsheet import CSV_COLUMNS
from reflectorcli.survey.formats import SURVEY_FORMATS, parse_formats, render_survey, survey_file_name
from reflectorcli.survey.imk import read_imk, survey_imk
from reflectorcli.survey.plan import survey_plan
from reflectorcli.model.topology import load_map

MAP_IDS = [m.stem for m in MAPS]
SMALL = [m for m in MAPS if m.stem != "distribution-centre"]
MINI = ROOT / "tests" / "golden" / "survey" / "mini.yaml"


@pytest.fixture(scope="module", params=MAPS, ids=MAP_IDS)
def planned(request):
    topo = load_map(request.param)
    lay = generate_layout(topo)
    return topo, lay, survey_plan(topo, lay)


# ----------------------------------------------------------------------------- the plan


def test_walking_order_is_a_permutation_grouped_by_road_out_on_the_left_and_back(planned):
    topo, lay, plan = planned
    assert sorted(plan.order.tolist()) == list(range(len(lay)))
    # roads are walked one after the other, in map order
    road_index = {r.id: i for i, r in enumerate(topo.roads)}
    walked = plan.walk_road.tolist()
    assert walked == sorted(walked)
    for ri in set(walked):
        rows = np.flatnonzero(plan.walk_road == ri)
        assert rows.tolist() == list(range(rows[0], rows[-1] + 1)), "a road's reflectors are contiguous"
        legs = [plan.leg[r] for r in rows]
        assert legs == sorted(legs, key=lambda g: g != "out"), "out leg first, then back"
        for r in rows:
            credited = lay.road[plan.order[r]]
            if credited is not None:
                assert road_index[credited] == ri


def test_walk_is_monotone_along_each_leg_on_a_straight_road(planned):
    topo, lay, plan = planned
    for ri, road in enumerate(topo.roads):
        if len(road.segments) != 1:
            continue
        seg = road.segments[0]
        rows = np.flatnonzero(plan.walk_road == ri)
        if not len(rows):
            continue
        axis = seg.axis
        out = [r for r in rows if plan.leg[r] == "out"]
        back = [r for r in rows if plan.leg[r] == "back"]
        along_out = plan.xy[out, axis]
        along_back = plan.xy[back, axis]
        d_out = np.diff(along_out)
        assert (d_out >= -1e-9).all() or (d_out <= 1e-9).all()
        if len(out) > 1 and len(back) > 1:
            # the back leg returns: opposite sense to the out leg
            assert np.sign(along_out[-1] - along_out[0]) == -np.sign(along_back[-1] - along_back[0])


def test_ties_are_clear_bounded_references_first_then_earlier_reflectors(planned):
    """Every tie: a clear line (shapely's own interior test) within max_tie; references first."""
    from helpers_survey import assert_ties_measurable

    topo, _, plan = planned
    assert len(plan.refs) >= 2, "every example map has named nodes or references to measure from"
    assert_ties_measurable(topo, plan)
    assert plan.untied == 0
    filled = ~np.isnan(plan.tie_dist)
    # a reflector tie only after the reference ties; both slots used on every example map but the
    # first row's second one (fine-0.5m: one reference in reach, nothing mounted before it)
    assert filled[:, 0].all() and filled[1:, 1].all()
    refl = plan.tie_row >= 0
    assert not (refl[:, 0] & ~refl[:, 1]).any()
    assert (plan.tie_row[refl] < np.nonzero(refl)[0]).all(), "a reflector tie goes to an earlier row"


def test_every_row_is_in_exactly_one_zone_that_contains_it(planned):
    _, lay, plan = planned
    seen = np.concatenate([z.rows for z in plan.zones])
    assert sorted(seen.tolist()) == list(range(len(plan)))
    for z in plan.zones:
        x0, y0, x1, y1 = z.bounds
        p = plan.xy[z.rows]
        assert ((p[:, 0] >= x0 - 1e-9) & (p[:, 0] < x1 + 1e-9) & (p[:, 1] >= y0 - 1e-9) & (p[:, 1] < y1 + 1e-9)).all()


# ----------------------------------------------------------------------------- read back, every map


def test_csv_reads_back_as_the_layout(planned):
    topo, lay, plan = planned
    rows = read_csv_sheet(render_survey(plan, "csv"))
    assert list(rows[0].keys()) == list(CSV_COLUMNS)
    assert len(rows) == len(lay)
    for seq, row in enumerate(rows, start=1):
        k = lay.index[row["id"]]
        assert int(row["seq"]) == seq
        assert (float(row["x"]), float(row["y"])) == pytest.approx(tuple(lay.xy[k]), abs=1e-6)
        assert row["road"] == (lay.road[k] or "") and row["node"] == (lay.node[k] or "")
        assert row["side"] == lay.side[k]
        assert float(row["height_m"]) == pytest.approx(lay.height)
        assert float(row["diameter_m"]) == pytest.approx(lay.diameter)
        ref = {r.id: (r.x, r.y) for r in plan.refs}
        kinds = []
        for j in ("1", "2"):
            name = row[f"ref{j}"]
            if not name:
                assert seq == 1 and j == "2" and row["ref2_dist_m"] == ""
                kinds = [*kinds, kinds[-1]]
                continue
            if name.endswith(")") and " (reflector, seq " in name:  # a tie to a mounted reflector
                rid, seq = name[:-1].split(" (reflector, seq ")
                assert int(seq) < int(row["seq"]) and rows[int(seq) - 1]["id"] == rid
                at, kinds = tuple(lay.xy[lay.index[rid]]), [*kinds, "reflector"]
            else:
                at, kinds = ref[name], [*kinds, "reference"]
            assert float(row[f"ref{j}_dist_m"]) == pytest.approx(math.hypot(at[0] - lay.xy[k, 0], at[1] - lay.xy[k, 1]),
                                                                abs=5e-4)
        if kinds[0] == kinds[1] and row["ref2"]:  # nearest first within a kind; references before reflectors
            assert float(row["ref1_dist_m"]) <= float(row["ref2_dist_m"])
        assert kinds != ["reflector", "reference"]


def test_imk_reads_back_as_the_layout(planned):
    _, lay, plan = planned
    data = render_survey(plan, "imk")
    marks = read_imk_sheet(data)
    assert len(marks) == len(lay)
    assert [m[0] for m in marks] == list(range(1, len(lay) + 1))
    for (gid, x_mm, y_mm, typ, sub, size, *layers), rid in zip(marks, plan.ids):
        k = lay.index[rid]
        assert (x_mm, y_mm) == (round(lay.xy[k, 0] * 1000), round(lay.xy[k, 1] * 1000))
        # cylindrical poles (every example map): type 1 reflector, subtype 2 cylinder, as SOPAS exports
        assert (typ, sub, size, layers) == (1, 2, round(lay.diameter * 1000), [0])
    # the library reader agrees with the independent one
    lib = read_imk(data.decode())
    assert [(m.glob_id, m.x_mm, m.y_mm, m.size_mm, m.layers) for m in lib] == \
        [(m[0], m[1], m[2], m[5], tuple(m[6:])) for m in marks]


def test_dxf_reads_back_as_the_layout(planned, tmp_path):
    topo, lay, plan = planned
    path = tmp_path / "s.dxf"
    path.write_bytes(render_survey(plan, "dxf"))
    dxf = read_dxf_sheet(path)
    assert {"ROADS", "OBSTACLES", "REFLECTORS", "IDS", "CALIBRATION"} <= dxf["layers"]
    assert dxf["units"] == 6  # metres
    assert set(dxf["circles"]) == set(lay.ids)
    for rid, (x, y, r, seq) in dxf["circles"].items():
        k = lay.index[rid]
        assert (x, y) == pytest.approx(tuple(lay.xy[k]), abs=1e-9)
        assert r == pytest.approx(lay.diameter / 2)
        assert plan.ids[seq - 1] == rid
    assert sorted(dxf["ids"]) == sorted(lay.ids)
    assert sorted(dxf["calibration"]) == sorted(lay.calibration_nodes)
    assert dxf["roads"] == len(list(topo.segments)) + len(topo.roads)
    assert dxf["obstacles"] == len(topo.obstacles)


def test_svg_reads_back_as_the_layout(planned):
    _, lay, plan = planned
    svg = read_svg_sheet(render_survey(plan, "svg"))
    assert set(svg["circles"]) == set(lay.ids)
    for rid, (x, y, r) in svg["circles"].items():
        k = lay.index[rid]
        assert (x, y) == pytest.approx(tuple(lay.xy[k]), abs=1e-6)
        assert r == pytest.approx(lay.diameter / 2)
    assert sorted(svg["labels"]) == sorted(lay.ids)
    assert len(svg["dimensions"]) == sum(len(plan.ties(r)) for r in range(len(plan)))
    assert {"scale-bar", "north-arrow", "roads", "obstacles", "references"} <= svg["group_ids"]


def test_html_reads_back_as_the_layout_one_section_per_zone(planned):
    _, lay, plan = planned
    html = read_html_sheet(render_survey(plan, "html"))
    assert [z["name"] for z in html["zones"]] == [z.name for z in plan.zones]
    seen: dict[str, dict[str, str]] = {}
    for z in html["zones"]:
        for rid, cells in z["rows"].items():
            assert rid not in seen, f"{rid} listed in two zones"
            seen[rid] = cells
        assert len(z["svgs"]) == 1
    assert set(seen) == set(lay.ids)
    for rid, cells in seen.items():
        k = lay.index[rid]
        assert (float(cells["x"]), float(cells["y"])) == pytest.approx(tuple(lay.xy[k]), abs=1e-6)
        assert plan.ids[int(cells["seq"]) - 1] == rid
    text = html["text"]
    # self-contained: no scripts, no external resources, every link is a fragment
    assert "<script" not in text and "<link" not in text and "<img" not in text
    for el in html["root"].iter():
        for attr in ("href", "src"):
            if el.get(attr) is not None:
                assert el.get(attr).startswith("#")
    assert "break-before: page" in text and "@page" in text
    # ids are unique across the inline drawings (clip paths are looked up by id)
    ids = [el.get("id") for el in html["root"].iter() if el.get("id")]
    assert len(ids) == len(set(ids))


# ----------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("fmt", SURVEY_FORMATS)
def test_each_format_is_byte_identical_when_exported_twice(fmt):
    topo = load_map(SMALL[0])
    a = render_survey(survey_plan(topo, generate_layout(topo)), fmt)
    topo = load_map(SMALL[0])
    b = render_survey(survey_plan(topo, generate_layout(topo)), fmt)
    assert a == b
    for stamp in (b"2026", b"2025", b"CreationDate"):
        if fmt != "dxf":
            assert stamp not in a


def test_cli_writes_every_format_twice_with_the_same_bytes(tmp_path):
    for d in ("a", "b"):
        res = run_cli("survey", MINI, "--format", "csv,html", "-f", "svg", "--format", "dxf", "-f", "imk",
                      "-o", tmp_path / d, "--json")
        assert res.exit_code == 0, res.stderr
        obj = res.json()
        assert [f["format"] for f in obj["files"]] == list(SURVEY_FORMATS)
    for fmt in SURVEY_FORMATS:
        name = survey_file_name("survey-mini", fmt)
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert not list((tmp_path / "a").glob(".*.tmp")), "no temporary files left behind"


# ----------------------------------------------------------------------------- CLI and errors


def test_cli_survey_from_a_layout_file_equals_survey_from_the_map(tmp_path):
    topo = load_map(MINI)
    write_layout(generate_layout(topo), tmp_path / "l.yaml")
    assert run_cli("survey", MINI, "-f", "csv", "-o", tmp_path / "map").exit_code == 0
    assert run_cli("survey", MINI, "-f", "csv", "-o", tmp_path / "lay", "--layout", tmp_path / "l.yaml").exit_code == 0
    name = survey_file_name("survey-mini", "csv")
    assert (tmp_path / "map" / name).read_bytes() == (tmp_path / "lay" / name).read_bytes()


def test_cli_refuses_a_layout_of_another_map(tmp_path):
    topo = load_map(SMALL[0])
    write_layout(generate_layout(topo), tmp_path / "l.yaml")
    res = run_cli("survey", MINI, "-f", "csv", "-o", tmp_path, "--layout", tmp_path / "l.yaml")
    assert res.exit_code == 2
    assert "is for map" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize("args, needle", [
    (["-f", "pdf", "-o", "X"], "unknown survey format 'pdf'"),
    (["-o", "X"], "no sheet format given"),
    (["-f", "csv"], "no output directory"),
    (["-f", "csv", "--check", "m.csv"], "give one of them"),
    (["-f", "csv", "-o", "X", "--write-layout", "o.yaml"], "--write-layout needs --check"),
])
def test_cli_usage_errors_exit_2_with_a_message(tmp_path, args, needle):
    args = [str(tmp_path / a) if a in ("X", "m.csv", "o.yaml") else a for a in args]
    res = run_cli("survey", MINI, *args)
    assert res.exit_code == 2, res.stdout
    assert needle in res.stderr
    assert "Traceback" not in res.stderr


def test_cli_bad_map_is_a_located_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(MINI.read_text().replace("spacing_m: 1.0", "spacing_m: -1"))
    res = run_cli("survey", bad, "-f", "csv", "-o", tmp_path)
    assert res.exit_code == 2
    assert f"{bad}:" in res.stderr and "grid.spacing_m" in res.stderr


def test_cli_output_dir_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    res = run_cli("survey", MINI, "-f", "csv", "-o", f)
    assert res.exit_code == 2 and "is a file" in res.stderr


def test_parse_formats_accepts_repeats_and_commas_in_canonical_order():
    assert parse_formats(["imk", "csv, dxf", "csv"]) == ("csv", "dxf", "imk")
    with pytest.raises(UsageError):
        parse_formats(["csvv,html"])


def test_imk_refuses_more_landmarks_than_16_bit_ids(monkeypatch):
    import reflectorcli.survey.imk as survey

    topo = load_map(MINI)
    plan = survey_plan(topo, generate_layout(topo))
    monkeypatch.setattr(survey, "IMK_MAX_GLOB_ID", len(plan) - 1)
    with pytest.raises(UsageError, match="at most"):
        survey_imk(plan)


def test_imk_reader_locates_bad_lines():
    with pytest.raises(InputError) as exc:
        read_imk("# ok\n1 2 3 4 5 6 0\n1 2 3\n1 2 x 4 5 6 0\n", file="a.imk")
    text = str(exc.value)
    assert "a.imk:3:" in text and "a.imk:4:" in text


# ----------------------------------------------------------------------------- printing in Chromium


def _chromium() -> str | None:
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.mark.skipif(_chromium() is None, reason="Chromium is not installed")
def test_html_prints_to_pdf_in_headless_chromium_with_a_page_per_zone(tmp_path):
    topo = load_map(MINI)
    plan = survey_plan(topo, generate_layout(topo), zone_size=(4.0, 3.0))
    html = tmp_path / "s.html"
    html.write_bytes(render_survey(plan, "html"))
    pdf = tmp_path / "s.pdf"
    # --no-sandbox: CI containers run as root; a private profile dir keeps parallel runs apart
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-pdf-header-footer",
           f"--user-data-dir={tmp_path / 'profile'}", f"--print-to-pdf={pdf}", html.as_uri()]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF")
    import re

    pages = len(re.findall(rb"/Type\s*/Page(?![s\w])", data))
    assert pages >= 1 + len(plan.zones), f"{pages} pages for {len(plan.zones)} zones"


def test_cli_says_when_ties_fall_back_to_mounted_reflectors(tmp_path):
    text = MINI.read_text()
    far = tmp_path / "far.yaml"
    far.write_text(text.replace("max_tie_m: 5", "max_tie_m: 30"))
    res = run_cli("survey", far, "-f", "csv", "-o", tmp_path / "a")
    assert res.exit_code == 0
    # CHG1, P1 and the marks are within reach of every reflector: only T1 behind the column
    assert "warning" not in res.stderr
    lonely = tmp_path / "lonely.yaml"
    body = text.replace("[-1.5, -1.5]", "[-60, -1.5]").replace("[6.5, -1.5]", "[66, -1.5]")
    body = body.replace("  - {id: CHG1, at: [0, 0], tags: [charger]}\n", "").replace(
        "  - {id: P1, at: [4, 3], tags: [station]}\n", "").replace("nodes:\n", "")
    lonely.write_text(body)
    res = run_cli("survey", lonely, "-f", "csv", "-o", tmp_path / "b")
    assert res.exit_code == 0, res.stderr
    said = " ".join(res.stderr.split())
    # nothing within 5 m: the first reflector has no tie, every later one ties to mounted ones
    assert "1 of 21 reflectors have no tie" in said
    assert "20 of 21 reflectors are tied to an already-mounted reflector" in said
    rows = read_csv_sheet((tmp_path / "b" / survey_file_name("survey-mini", "csv")).read_bytes())
    assert rows[0]["ref1"] == "" and rows[0]["ref1_dist_m"] == ""
    assert all("(reflector, seq " in r["ref1"] for r in rows[1:])
    none = tmp_path / "none.yaml"
    none.write_text(body.split("references:")[0] + "reflectors:" + body.split("reflectors:", 1)[1])
    res = run_cli("survey", none, "-f", "csv", "-o", tmp_path / "c")
    assert res.exit_code == 0, res.stderr
    assert "0 reference point(s)" in " ".join(res.stderr.split())
    rows = read_csv_sheet((tmp_path / "c" / survey_file_name("survey-mini", "csv")).read_bytes())
    # nothing to measure from but the reflectors themselves: the first is blank, the rest chain
    assert rows and rows[0]["ref1"] == "" and rows[0]["ref1_dist_m"] == ""
    assert all(r["ref1"].endswith(")") and "(reflector, seq " in r["ref1"] for r in rows[1:])
