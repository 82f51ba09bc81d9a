"""One as-built rule for a survey and a drive: the same facts on site give the same layout,
and a calibration node whose corner is missing or out of tolerance is dropped by both."""

from __future__ import annotations

import csv
import io

import numpy as np
from helpers_cli import ROOT

from reflectorcli.asbuilt import as_built_layout, compare_as_built, within_tolerance
from reflectorcli.asbuilt.layout import kept_calibration_nodes
from reflectorcli.io.measured import parse_measured
from reflectorcli.mapping.asbuilt import MappingResult
from reflectorcli.model.topology import load_map
from reflectorcli.planning.placement import generate_layout

MINI = ROOT / "tests" / "golden" / "survey" / "mini.yaml"
REMOVED = "R_0.5_-0.5"  # a corner of CHG1
MOVED = "R_4.5_3.5"  # a corner of P1, moved 5 cm


def _site():
    topo = load_map(MINI)
    plan = generate_layout(topo)
    xy = plan.xy.copy()
    xy[plan.index[MOVED], 0] += 0.05
    return topo, plan, xy


def _survey(topo, plan, xy):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["id", "x", "y"])
    for k, rid in enumerate(plan.ids):
        if rid != REMOVED:
            w.writerow([rid, repr(float(xy[k, 0])), repr(float(xy[k, 1]))])
    w.writerow(["U1", "2", "-0.6"])
    return as_built_layout(topo, compare_as_built(plan, parse_measured(buf.getvalue())))


def _drive(topo, plan, xy):
    est = xy.copy()
    est[plan.index[REMOVED]] = np.nan
    n = len(plan)
    res = MappingResult(plan=plan, xy=est, std=np.full(n, 1e-3), seen=np.full(n, 9, dtype=np.int64),
                        missing=(REMOVED,), not_covered=(), unexpected_xy=np.array([[2.0, -0.6]]),
                        unexpected_std=np.array([1e-3]), poses=np.zeros((0, 3)), tolerance=0.02)
    assert res.out_of_tolerance == (MOVED,)
    return res.as_built(topo)


def test_survey_and_drive_give_the_same_as_built_layout():
    topo, plan, xy = _site()
    a, b = _survey(topo, plan, xy), _drive(topo, plan, xy)
    for f in ("ids", "road", "node", "side", "calibration_nodes", "start_roles", "dropped", "warnings", "map_path"):
        assert getattr(a, f) == getattr(b, f), f
    np.testing.assert_array_equal(a.xy, b.xy)


def test_map_reflectors_drops_a_calibration_node_whose_corner_is_missing():
    """It kept it before (the plan's calibration nodes whole); survey --check dropped it."""
    topo, plan, xy = _site()
    built = _drive(topo, plan, xy)
    assert {"CHG1", "P1"} <= set(plan.calibration_nodes)
    assert "CHG1" not in built.calibration_nodes and "P1" not in built.calibration_nodes
    assert all(n in built.calibration_nodes for n, _ in built.start_roles)
    assert any("CHG1" in w for w in built.warnings)
    assert REMOVED not in built.ids and built.side[built.index["U1"]] == "surveyed"


def test_a_node_whose_corners_all_hold_stays():
    topo, plan, _ = _site()
    assert kept_calibration_nodes(topo, plan, ()) == plan.calibration_nodes
    assert kept_calibration_nodes(topo, plan, ("not-a-reflector",)) == plan.calibration_nodes


def test_within_tolerance_counts_the_tolerance_itself_as_within():
    assert within_tolerance([[0.0, 0.0]], [[0.02, 0.0]], 0.02).tolist() == [True]
    assert within_tolerance([[0.0, 0.0]], [[0.0200001, 0.0]], 0.02).tolist() == [False]
