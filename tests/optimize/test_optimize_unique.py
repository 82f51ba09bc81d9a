"""optimize --unique (issue 25 part B): offset candidates, look-alike cuts, the count without
the requirement, and the time limit's paper-rule result (issue 23 point 5)."""

from __future__ import annotations

import numpy as np
from helpers_cli import ROOT, run_cli
from helpers_maps import topo_from

from reflectorcli.coverage import check_coverage
from reflectorcli.coverage.unique import Views, check_unique
from reflectorcli.model.layout import load_layout
from reflectorcli.model.topology import load_map
from reflectorcli.optimize import Settings, candidates_of, optimize_layout, optimize_unique
from reflectorcli.optimize.unique import cut_rows, offset_spots

PAPER = ROOT / "maps" / "paper-1m.yaml"


def _unique_of(topo, layout):
    return check_unique(topo, check_coverage(topo, layout), layout.xy)


def test_offset_spots_stay_off_corridors_obstacles_and_rule_spots():
    topo = load_map(PAPER)
    paper = candidates_of(topo)
    xy, road, side = offset_spots(topo, paper.xy)
    assert len(xy) == len(road) == len(side) > 2 * len(paper)
    d = np.hypot(*(xy[:, None, :] - paper.xy[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    assert (d > 0.2).all()
    import shapely

    pts = shapely.points(xy)
    corr = shapely.union_all(list(topo.corridors))
    assert not (shapely.contains(corr, pts) & ~shapely.intersects(corr.boundary, pts)).any()
    assert not (shapely.contains(topo.obstacle_union, pts)
                & ~shapely.intersects(topo.obstacle_union.boundary, pts)).any()
    ext = candidates_of(topo, offsets=True)
    assert len(ext) == len(paper) + len(xy)
    assert set(ext.source) == {"paper", "extra", "offset"}


def test_symmetric_road_needs_a_counterpart_cut():
    # the whole 8 m road in range: every sparse cover is symmetric about its middle, so each pose
    # looks like its half turn; only building one of two mirrored candidates breaks that
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [8, 0]]}],
                      "lidar": {"max_range_m": 30.0, "mount_x_m": 0.0}})
    base = optimize_layout(topo, Settings())
    assert _unique_of(topo, base.layout).share == 1.0
    res = optimize_unique(topo, Settings(unique=True))
    assert res.passed and res.unique.unique
    assert res.reflectors_without_unique == base.reflectors <= res.reflectors
    again = _unique_of(topo, res.layout)
    assert again.unique and check_coverage(topo, res.layout).passed


def test_cut_rows_name_the_breakers():
    # pose 0 sees candidates 0 and 1, pose 1 sees 2 (where pose 0 sees 0) and 3 (nowhere in pose 0)
    v = Views(3, np.array([0, 0, 1, 1]), np.array([0, 1, 2, 3]), np.array([1.0, 2.0, 1.0, 5.0]),
              np.array([0.5, -0.5, 0.5, 0.0]))
    (d, m), (d2, m2) = cut_rows(v, np.array([[0, 1], [0, 2]]), 0.05)
    assert d.tolist() == [1, 3]
    assert m.tolist() == [[0, 2]]
    # pose 2 sees nothing: pose 0's candidates all break the pair alone
    assert d2.tolist() == [0, 1] and m2.tolist() == []
    (d3, m3), = cut_rows(Views(2, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0),
                                np.zeros(0)), np.array([[0, 1]]), 0.05)
    assert not len(d3) and not len(m3)  # nothing tells two empty views apart


def test_fine_map_unique_at_a_fraction_of_the_paper_rule(tmp_path):
    out = tmp_path / "u.layout.yaml"
    r = run_cli("optimize", ROOT / "maps" / "fine-0.5m.yaml", "--unique", "--json", "-o", out)
    assert r.exit_code == 0, r.stderr
    obj = r.json()
    assert obj["unique"] is True and obj["pass"] is True
    assert isinstance(obj["reflectors_without_unique"], int)
    assert obj["reflectors_without_unique"] <= obj["reflectors"] <= 0.25 * obj["paper_rule"]
    assert obj["ambiguous_share"] == 0.0 and obj["ambiguous_stretches"] == []
    assert "unique" in out.read_text().splitlines()[0]
    chk = run_cli("check", ROOT / "maps" / "fine-0.5m.yaml", "--layout", out, "--require-unique", "--json")
    assert chk.exit_code == 0, chk.stderr
    assert chk.json()["unique"]["share"] == 0.0
    assert len(load_layout(out)) == obj["reflectors"]


def test_without_unique_the_json_is_unchanged():
    obj = run_cli("optimize", ROOT / "maps" / "fine-0.5m.yaml", "--json").json()
    assert "unique" not in obj and "reflectors_without_unique" not in obj
    assert isinstance(obj["lower_bound"], int)


def test_time_limit_paper_rule_is_said_everywhere(tmp_path):
    out = tmp_path / "t.layout.yaml"
    r = run_cli("optimize", PAPER, "--time-limit-s", "0", "--json", "-o", out)
    assert r.exit_code == 0, r.stderr
    obj = r.json()
    assert obj["time_limited"] is True and obj["lower_bound"] is None
    assert obj["reflectors"] == obj["paper_rule"] and obj["pass"] is True
    assert "only the paper rule" in r.stderr
    first = out.read_text().splitlines()[0]
    assert first.startswith("#") and "ONLY THE PAPER RULE" in first and "lower bound none proven" in first


def test_time_limit_counts_from_the_start():
    topo = load_map(PAPER)
    import time

    started = time.perf_counter() - 10.0  # the command began 10 s ago
    res = optimize_layout(topo, Settings(time_limit_s=5.0), started=started)
    assert res.time_limited and res.only_paper_rule and not res.bound_proven
    assert res.wall_time_s >= 10.0


# the goal on paper-1m (0 % ambiguous at <= 25 % of the paper rule) takes a minute: it is
# benchmarks/bench_unique.py's figure, not a test


def test_repair_mode_starts_from_the_plain_optimum_and_cuts(monkeypatch):
    import reflectorcli.optimize.solver as solver

    monkeypatch.setattr(solver, "_FULL_RESOLVE_MAX", 100)  # paper-1m's candidates go by repair
    topo = load_map(PAPER)
    res = optimize_unique(topo, Settings(unique=True))
    assert res.passed and res.unique.unique
    assert _unique_of(topo, res.layout).unique
    assert check_coverage(topo, res.layout).passed
