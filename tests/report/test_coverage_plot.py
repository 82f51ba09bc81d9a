"""``check --plot``: roads coloured by the exact number of reflectors visible ahead."""

from __future__ import annotations

import numpy as np
from helpers_cli import ROOT, run_cli
from helpers_maps import topo_from

from reflectorcli.coverage.intervals import check_coverage
from reflectorcli.model.layout import Layout
from reflectorcli.report.coverage_report import AHEAD_CAP, ahead_colours, ahead_lines, plot_coverage

DATA = ROOT / "tests" / "data" / "coverage"
LABEL = "reflectors visible ahead"


def poles(topo, xy) -> Layout:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    n = len(xy)
    return Layout(map_name=topo.name, diameter=0.08, height=0.2, ids=tuple(f"T{k}" for k in range(n)), xy=xy,
                  road=(None,) * n, node=(None,) * n, side=("extra",) * n, calibration_nodes=(), start_roles=(),
                  dropped=())


def grid_lines_case():
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [8, 0]]}], "lidar": {"max_range_m": 30, "mount_x_m": 0.3}})
    lay = poles(topo, [[2.5, 0.5], [2.5, -0.5], [5.5, 0.5], [5.5, -0.5]])
    return topo, lay, check_coverage(topo, lay)


def test_lines_follow_the_exact_counts_each_direction_on_its_right():
    _, _, res = grid_lines_case()
    lines, val = ahead_lines(res, 0.2)
    got = [(round(float(p[0, 0]), 9), round(float(p[0, 1]), 9), round(float(p[1, 0]), 9), round(float(p[1, 1]), 9), int(v))
           for p, v in zip(lines, val)]
    # "+" runs towards +x: its right is -y; "-" runs towards -x: its right is +y (the road's "+" order)
    assert got == [(0.0, -0.2, 2.2, -0.2, 4), (2.2, -0.2, 5.2, -0.2, 2), (5.2, -0.2, 8.0, -0.2, 0),
                   (0.0, 0.2, 2.8, 0.2, 0), (2.8, 0.2, 5.8, 0.2, 2), (5.8, 0.2, 8.0, 0.2, 4)]
    # counts from the cap on share a colour, and neighbours of one colour are one piece
    lines, val = ahead_lines(res, 0.2, cap=2)
    assert val.tolist() == [2, 0, 0, 2]


def test_lines_close_up_at_a_road_corner():
    topo = topo_from({"roads": [{"id": "l", "points": [[0, 0], [4, 0], [4, 4]]}], "lidar": {"max_range_m": 30}})
    lay = poles(topo, [[x, y] for x in (-1, 2, 5) for y in (-1, 2, 5)])
    lines, _ = ahead_lines(check_coverage(topo, lay), 0.25)
    ends = {(round(float(x), 9), round(float(y), 9)) for x, y in lines.reshape(-1, 2)}
    # "+" turns left at (4, 0): its right side runs at y = -0.25, then x = 4.25; both reach (4.25, -0.25)
    assert (4.25, -0.25) in ends
    assert (0.0, -0.25) in ends and (4.25, 4.0) in ends  # the road's own ends are not lengthened


def test_colours_red_below_the_minimum():
    cols = ahead_colours(2, AHEAD_CAP)
    assert len(cols) == AHEAD_CAP + 1
    red = [int(c[1:3], 16) > int(c[5:7], 16) for c in cols]
    assert red[:2] == [True, True] and not any(red[2:])


def test_plot_is_written_with_its_colour_scale_and_is_deterministic(tmp_path):
    topo, lay, res = grid_lines_case()
    a, b = tmp_path / "a.svg", tmp_path / "b.svg"
    plot_coverage(topo, lay, res, a)
    plot_coverage(topo, lay, check_coverage(topo, lay), b)
    text = a.read_text(encoding="utf-8")
    assert LABEL in text and "≥10" in text and "each direction on its right-hand side" in text
    assert a.read_bytes() == b.read_bytes()


def test_check_plot_cli_colours_roads_and_is_deterministic(tmp_path):
    for name in ("one.svg", "two.svg"):
        res = run_cli("check", DATA / "column-gap.yaml", "--plot", tmp_path / name)
        assert res.exit_code == 1  # the column leaves gaps, still marked beside the road
    text = (tmp_path / "one.svg").read_text(encoding="utf-8")
    assert LABEL in text and "gap: ahead" in text
    assert (tmp_path / "one.svg").read_bytes() == (tmp_path / "two.svg").read_bytes()
    res = run_cli("check", DATA / "column-gap.yaml", "--plot", tmp_path / "three.png")
    assert (tmp_path / "three.png").stat().st_size > 1000
