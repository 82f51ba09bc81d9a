"""Coverage: exact visibility intervals, gaps, CRLB geometry, association margin, calibration nodes.

The exact interval method is checked against the brute-force sampler
(:mod:`reflectorcli.coverage.brute`: every 5 cm, every reflector, shapely line of sight) on the
small test maps and on seeded random maps nobody tuned the method to.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from helpers_cli import MAPS, ROOT
from helpers_maps import topo_from

from reflectorcli.coverage.intervals import check_coverage, convex_parts, max_visible_range, sightline_blocked
from reflectorcli.geometry.fisher import position_std
from reflectorcli.coverage.brute import brute_force_coverage
from reflectorcli.model.layout import Layout
from reflectorcli.planning.placement import generate_layout
from reflectorcli.model.topology import load_map

DATA = ROOT / "tests" / "data" / "coverage"
STEP = 0.05


def custom_layout(topo, xy, diameter=0.08, calibration=()) -> Layout:
    """A layout with reflectors exactly where a test wants them."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    n = len(xy)
    return Layout(map_name=topo.name, diameter=diameter, height=0.2, ids=tuple(f"T{k}" for k in range(n)), xy=xy,
                  road=(None,) * n, node=(None,) * n, side=("extra",) * n, calibration_nodes=tuple(calibration),
                  start_roles=(), dropped=())


def without(layout: Layout, drop: np.ndarray) -> Layout:
    keep = np.flatnonzero(~drop)
    return dataclasses.replace(layout, ids=tuple(layout.ids[k] for k in keep), xy=layout.xy[keep],
                               road=tuple(layout.road[k] for k in keep), node=tuple(layout.node[k] for k in keep),
                               side=tuple(layout.side[k] for k in keep), calibration_nodes=())


def gaps_of(res, reason=None):
    return [(g.road, g.direction, g.reason, min(g.s_start, g.s_end), max(g.s_start, g.s_end))
            for g in res.gaps if reason is None or g.reason == reason]


def assert_agrees(topo, layout, step=STEP, tol=1e-6):
    """Exact gaps and brute-force samples agree: a sample fails exactly where an exact gap is.

    A failing sample lies in an exact gap (within ``tol``), a passing sample is not inside one
    (beyond ``tol`` of its ends), and every exact gap longer than a step holds failing samples.
    """
    res = check_coverage(topo, layout)
    brute = brute_force_coverage(topo, layout, step=step)
    exact = gaps_of(res)
    for ri, road in enumerate(topo.roads):
        for sign, d in ((1, "+"), (-1, "-")):
            sel = (brute.road == ri) & (brute.direction == sign)
            s = brute.s[sel]
            for reason, fail in (("ahead", brute.ahead[sel] < 2), ("total", brute.total[sel] < 3)):
                iv = [(a, b) for (r, dd, why, a, b) in exact if r == road.id and dd == d and why == reason]
                for sk, fk in zip(s, fail):
                    inside_loose = any(a - tol <= sk <= b + tol for a, b in iv)
                    inside_strict = any(a + tol < sk < b - tol for a, b in iv)
                    if fk:
                        assert inside_loose, f"{road.id} {d} {reason}: sample s={sk:.4f} fails, no exact gap there {iv}"
                    else:
                        assert not inside_strict, f"{road.id} {d} {reason}: sample s={sk:.4f} passes inside a gap {iv}"
                for a, b in iv:
                    if b - a > step + 1e-9:
                        assert any(a - tol <= sk <= b + tol for sk in s[fail]), (road.id, d, reason, a, b)
    return res, brute


# ----------------------------------------------------------------------------- shadows


def test_sightline_blocked_matches_shapely():
    rng = np.random.default_rng(11)
    polys = [shapely.box(1, 1, 3, 2), shapely.Polygon([(0, 0), (2, -1), (3, 1), (1, 2)]),
             shapely.Polygon([(5, 0), (8, 0), (8, 3), (7, 3), (7, 1), (5, 1)])]  # L shape: triangulated
    parts = convex_parts(polys)
    p, q = rng.uniform(-2, 10, (5000, 2)), rng.uniform(-2, 10, (5000, 2))
    lines = shapely.linestrings(np.stack([p, q], axis=1))
    ref = np.zeros(len(p), dtype=bool)
    for poly in polys:
        ref |= shapely.intersects(lines, poly) & ~shapely.touches(lines, poly)
    assert (sightline_blocked(p, q, parts) == ref).all()
    assert 0.2 < ref.mean() < 0.8


def test_reflector_on_an_obstacle_face_is_hidden_only_through_it():
    parts = convex_parts([shapely.box(0, 0, 2, 1)])
    r = np.array([[1.0, 0.0]] * 3)  # on the bottom face
    lidar = np.array([[1.0, 3.0], [1.0, -3.0], [5.0, 0.0]])  # through the box, away from it, along the face
    assert sightline_blocked(lidar, r, parts).tolist() == [True, False, False]


# ----------------------------------------------------------------------------- CRLB


def test_crlb_hand_computed_right_angle():
    # Lidar at the origin, reflectors at (d, 0) and (0, d). Gradients (x, y, heading):
    #   range to (d,0): (-1, 0, 0); bearing: (0, -1/d, -1); range to (0,d): (0, -1, 0); bearing: (1/d, 0, -1).
    # F = [[A, 0, -1/(d sb^2)], [0, A, 1/(d sb^2)], [., ., 2/sb^2]] with A = 1/sr^2 + 1/(d^2 sb^2).
    # Schur complement J = A I - 1/(2 d^2 sb^2) [[1, -1], [-1, 1]] has eigenvalues A and 1/sr^2,
    # so the worst-direction position std is exactly sr, whatever d and sb.
    for d, sr, sb in ((2.0, 0.01, math.radians(0.1)), (7.5, 0.03, 0.004)):
        assert position_std((0, 0), np.array([[d, 0], [0, d]]), sr, sb) == pytest.approx(sr, rel=1e-9)


def test_crlb_against_explicit_inverse():
    rng = np.random.default_rng(3)
    for _ in range(20):
        pts = rng.uniform(-5, 5, (int(rng.integers(2, 8)), 2))
        sr, sb = 0.01, math.radians(0.1)
        fim = np.zeros((3, 3))
        for dx, dy in pts:
            r2 = dx * dx + dy * dy
            g_r = np.array([-dx, -dy, 0]) / math.sqrt(r2)
            g_b = np.array([dy / r2, -dx / r2, -1])
            fim += np.outer(g_r, g_r) / sr**2 + np.outer(g_b, g_b) / sb**2
        cov = np.linalg.inv(fim)
        want = math.sqrt(np.linalg.eigvalsh(cov[:2, :2]).max())
        assert position_std((0, 0), pts, sr, sb) == pytest.approx(want, rel=1e-6)


def test_crlb_one_reflector_is_no_fix():
    assert position_std((0, 0), np.array([[1.0, 2.0]]), 0.01, 0.001) == math.inf


def test_geometry_profile_matches_brute_force_std():
    topo = load_map(DATA / "column-gap.yaml")
    lay = generate_layout(topo)
    res = check_coverage(topo, lay, step_m=STEP)
    brute = brute_force_coverage(topo, lay, step=STEP, with_std=True)
    prof = res.profile
    key = {(int(r), int(d), round(float(s), 6)): k for k, (r, d, s) in enumerate(zip(prof.road, prof.direction, prof.s))}
    same = agree = 0
    for r, d, s, tot, std in zip(brute.road, brute.direction, brute.s, brute.total, brute.std):
        k = key.get((int(r), int(d), round(float(s), 6)))
        assert k is not None
        if prof.visible[k] != tot:  # a sample exactly on a visibility boundary
            continue
        same += 1
        if math.isinf(std):
            agree += math.isinf(prof.std[k])
        else:
            agree += prof.std[k] == pytest.approx(std, rel=1e-6)
    assert same > 0.9 * len(brute.s)
    assert agree == same


# ----------------------------------------------------------------------------- rules


def test_ahead_rule_at_grid_lines():
    # one road, reflectors only on the grid lines x = 2.5 and x = 5.5
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [8, 0]]}],
                      "lidar": {"max_range_m": 30, "mount_x_m": 0.3}})
    lay = custom_layout(topo, [[2.5, 0.5], [2.5, -0.5], [5.5, 0.5], [5.5, -0.5]])
    res = check_coverage(topo, lay)
    ahead = {(d, round(a, 9), round(b, 9)) for _, d, _, a, b in gaps_of(res, "ahead")}
    # "+": between the lines (s = 2.2 .. 5.2) only the pair at 5.5 is ahead, which is enough; once
    # the lidar (0.3 m ahead of the reference point) reaches x = 5.5 at s = 5.2 that pair is abeam,
    # not ahead, and nothing is left. "-": the lidar is 0.3 m behind; the pair at 2.5 stops being
    # ahead when the lidar reaches it at s = 2.8.
    assert ahead == {("+", 5.2, 8.0), ("-", 0.0, 2.8)}
    # all four are visible everywhere within 30 m: no "total" gap
    assert not gaps_of(res, "total")
    # the last pair ahead is exactly the one on the next grid line
    lonely = custom_layout(topo, [[2.5, 0.5], [2.5, -0.5], [5.5, 0.5]])
    res1 = check_coverage(topo, lonely)
    assert ("r", "+", "ahead", pytest.approx(2.2), 8.0) in gaps_of(res1, "ahead")
    assert_agrees(topo, lay)


def test_range_limit():
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [10, 0]]}],
                      "lidar": {"max_range_m": 2.0, "min_range_m": 0.1, "mount_x_m": 0.0}})
    lay = custom_layout(topo, [[6.0, 0.5], [6.0, -0.5], [6.0, 1.5]], diameter=0.2)
    res = check_coverage(topo, lay)
    a = math.sqrt(4 - 0.25)  # the pair at lateral 0.5 enters the 2 m range here
    ahead = [(d, a0, b0) for _, d, _, a0, b0 in gaps_of(res, "ahead")]
    plus = [g for g in ahead if g[0] == "+"]
    assert plus[0][1] == 0.0 and plus[0][2] == pytest.approx(6 - a, abs=1e-9)
    assert plus[1][1] == pytest.approx(6.0, abs=1e-9) and plus[1][2] == 10.0
    # three in all only where the third (lateral 1.5) is within 2 m too
    total = [(d, a0, b0) for _, d, _, a0, b0 in gaps_of(res, "total") if d == "+"]
    c = math.sqrt(4 - 2.25)
    # and where the pole at lateral 0.5 hides the one at 1.5 (both 0.1 m in radius), from (t, 0):
    # atan2(1.5, x) and atan2(0.5, x), x = 6 - t, come within the two half-widths
    from scipy.optimize import brentq

    def gap(t):
        x = 6.0 - t
        return (abs(math.atan2(1.5, x) - math.atan2(0.5, x)) - math.asin(0.1 / math.hypot(x, 1.5))
                - math.asin(0.1 / math.hypot(x, 0.5)))

    h0 = brentq(gap, 4.5, 6.0, xtol=1e-14)
    assert total == [("+", 0.0, pytest.approx(6 - c)), ("+", pytest.approx(h0, abs=1e-9), pytest.approx(12 - h0)),
                     ("+", pytest.approx(6 + c), 10.0)]
    assert_agrees(topo, lay)


def test_full_hit_limit():
    # 0.25 deg resolution: a 0.04 m reflector is fully hit out to 9.17 m only, under a 30 m max range
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [20, 0]]}],
                      "lidar": {"max_range_m": 30, "resolution_deg": 0.25, "mount_x_m": 0.0}})
    lay = custom_layout(topo, [[15, 0.5], [15, -0.5], [15, 1]], diameter=0.04)
    r = max_visible_range(topo.lidar, 0.04)
    assert r == pytest.approx(0.04 / math.radians(0.25))
    res = check_coverage(topo, lay)
    first = [g for g in gaps_of(res, "ahead") if g[1] == "+"][0]
    assert first[3] == 0.0 and first[4] == pytest.approx(15 - math.sqrt(r * r - 0.25), abs=1e-9)
    wide = check_coverage(topo, dataclasses.replace(lay, diameter=0.2))
    first_wide = [g for g in gaps_of(wide, "ahead") if g[1] == "+"][0]
    assert first_wide[4] == pytest.approx(15 - math.sqrt(30**2 - 0.25), abs=1e-9) or first_wide[3] > 0
    assert_agrees(topo, lay)


def test_min_range_hole():
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [4, 0]]}],
                      "lidar": {"max_range_m": 30, "min_range_m": 1.0, "mount_x_m": 0.0}})
    lay = custom_layout(topo, [[2, 0.5], [2, -0.5], [-3, 0.5], [7, 0.5]])
    res = check_coverage(topo, lay)
    b = math.sqrt(1 - 0.25)
    plus = [g for g in gaps_of(res, "ahead") if g[1] == "+"]
    # ahead "+": the pair at x=2 is too close within 2 - b .. 2, then behind; the one at 7 alone
    assert plus == [("r", "+", "ahead", pytest.approx(2 - b), 4.0)]
    assert_agrees(topo, lay)


def test_omitted_reflectors_leave_a_gap():
    topo = load_map(DATA / "omitted.yaml")
    lay = generate_layout(topo)
    res = check_coverage(topo, lay)
    ahead = gaps_of(res, "ahead")
    a = math.sqrt(1.5**2 - 0.25)
    # "+": past the grid line 2.5 (s = 2.2) nothing of 3.5 is left; 4.5 right enters at 4.5 - a,
    # the pair at 5.5 at 5.5 - a: two ahead again from s = 5.5 - a - 0.3
    assert ("main", "+", "ahead", pytest.approx(2.2), pytest.approx(5.5 - a - 0.3)) in ahead
    assert not res.passed
    full = check_coverage(topo, dataclasses.replace(lay, xy=lay.xy))
    assert len(full.gaps) == len(res.gaps)
    assert_agrees(topo, lay)


def test_column_hides_reflectors():
    topo = load_map(DATA / "column-gap.yaml")
    lay = generate_layout(topo)
    res = check_coverage(topo, lay)
    assert [g[1:3] for g in gaps_of(res) if g[2] != "geometry"] == [("+", "ahead"), ("+", "total"),
                                                                     ("-", "ahead"), ("-", "total")]
    for g in gaps_of(res, "ahead"):
        assert 4.0 < g[3] < g[4] < 6.0
    # without the column: no gap at all
    clear = dataclasses.replace(topo, obstacles=())
    assert check_coverage(clear, lay).passed
    # the node in front of the column cannot calibrate
    bad = [c for c in res.calibration if not c.ok]
    assert [c.node for c in bad] == ["n_5_0"]
    assert bad[0].visible == 3 and bad[0].required == 4 and set(bad[0].hidden) == {"R_4.5_1", "R_5.5_1"}
    assert_agrees(topo, lay)


def test_obstacle_across_the_road_hides_everything_behind_it():
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [10, 0]]}],
                      "obstacles": [{"id": "wall", "kind": "wall", "rect": [5.2, -3, 5.4, 3]}],
                      "lidar": {"max_range_m": 30, "mount_x_m": 0.3}})
    lay = generate_layout(topo)
    res = check_coverage(topo, lay)
    assert not res.passed
    assert_agrees(topo, lay)


def test_adding_reflectors_fills_the_gaps_of_a_sparse_layout():
    """No longer an invariant in general (issue 12: a new reflector may hide others behind it;
    tests/geometry states what still holds: removing one never hides another). On this map the
    full layout still leaves less uncovered than a sparse one."""
    topo = load_map(DATA / "column-gap.yaml")
    lay = generate_layout(topo)
    rng = np.random.default_rng(5)
    sparse = without(lay, rng.random(len(lay)) < 0.3)
    def gap_len(res):
        return sum(g.length for g in res.gaps if g.reason != "geometry")
    assert gap_len(check_coverage(topo, lay)) <= gap_len(check_coverage(topo, sparse)) + 1e-9


# ----------------------------------------------------------------------------- examples


@pytest.mark.parametrize("path", MAPS, ids=lambda p: p.stem)
def test_examples_have_no_gap(path: Path):
    topo = load_map(path)
    lay = generate_layout(topo)
    res = check_coverage(topo, lay)
    assert res.gaps == ()
    assert res.passed
    assert all(c.ok for c in res.calibration) and len(res.calibration) == len(lay.calibration_nodes)
    assert 0 < res.worst_std < 0.01
    assert 0 < res.association.margin <= topo.lattice.spacing / 2 + 1e-9


def test_paper_example_agrees_with_brute_force_on_a_cut():
    # the first two roads of paper-1m (main and the first aisle), all of its obstacles
    topo = load_map(ROOT / "maps" / "paper-1m.yaml")
    cut = dataclasses.replace(topo, roads=topo.roads[:2])
    lay = generate_layout(topo)
    assert_agrees(cut, lay, step=0.1)


# ----------------------------------------------------------------------------- random maps


def random_map(seed: int):
    """A small random site: non-round grid, a few roads, rectangles, a rotated box, an L-shape,
    random lidar limits, and a random third of the reflectors left out."""
    rng = np.random.default_rng(seed)
    s = float(rng.choice([0.5, 0.8, 1.0, 1.3]))
    w = float(rng.choice([0.6, 1.0, 1.4]))
    n = int(rng.integers(6, 11))
    roads = [{"id": "h", "points": [[0, 0], [n * s, 0]]},
             {"id": "v", "points": [[int(rng.integers(1, n)) * s, -3 * s], [int(rng.integers(1, n)) * s, -3 * s]]}]
    roads[1]["points"][1] = [roads[1]["points"][0][0], 4 * s]
    roads.append({"id": "l", "points": [[0, 4 * s], [n * s, 4 * s], [n * s, 0]]})
    obstacles = []
    for k in range(int(rng.integers(2, 6))):
        x, y = rng.uniform(-1, n * s + 1), rng.uniform(-2 * s, 5 * s)
        obstacles.append({"id": f"o{k}", "kind": "column",
                          "rect": [round(x, 3), round(y, 3), round(x + rng.uniform(0.1, 1.5), 3),
                                   round(y + rng.uniform(0.1, 1.0), 3)]})
    cx, cy = rng.uniform(1, n * s - 1), rng.uniform(1, 3 * s)
    ang = rng.uniform(0, math.pi)
    box = [[cx + math.cos(ang + t) * 0.5, cy + math.sin(ang + t) * 0.5] for t in (0.4, 2.7, 3.5, 5.8)]
    obstacles.append({"id": "rot", "kind": "other", "polygon": [[round(a, 4), round(b, 4)] for a, b in box]})
    lx, ly = rng.uniform(0, n * s), rng.uniform(-2 * s, 0)
    obstacles.append({"id": "ell", "kind": "wall", "polygon": [[lx, ly], [lx + 1.2, ly], [lx + 1.2, ly + 0.3],
                                                                [lx + 0.3, ly + 0.3], [lx + 0.3, ly + 1.0],
                                                                [lx, ly + 1.0]]})
    lidar = {"max_range_m": round(float(rng.uniform(1.5, 6.0)), 3), "min_range_m": round(float(rng.uniform(0.05, 0.6)), 3),
             "resolution_deg": round(float(rng.uniform(0.2, 1.0)), 3), "mount_x_m": round(float(rng.uniform(0, 0.5)), 3)}
    topo = topo_from({"grid": {"spacing_m": s}, "road_width_m": w, "roads": roads, "obstacles": obstacles,
                      "reflectors": {"diameter_m": round(float(rng.uniform(0.02, 0.1)), 3),
                                     "setback_m": round(float(rng.uniform(0, 0.3)), 3)},
                      "lidar": lidar})
    lay = generate_layout(topo)
    return topo, without(lay, rng.random(len(lay)) < 0.33)


@pytest.mark.parametrize("seed", range(24))
def test_random_maps_agree_with_brute_force(seed: int):
    topo, lay = random_map(seed)
    res, brute = assert_agrees(topo, lay)
    assert brute.samples > 100


# ----------------------------------------------------------------------------- association margin


def test_association_margin_only_counts_reflectors_seen_together():
    base = {"roads": [{"id": "r", "points": [[0, 0], [6, 0]]}], "lidar": {"max_range_m": 30, "mount_x_m": 0.3}}
    topo = topo_from(base)
    grid = generate_layout(topo).xy
    close = np.vstack([grid, [[3.0, 8.0], [3.2, 8.0]]])  # 0.2 m apart, far off the road
    res = check_coverage(topo, custom_layout(topo, close))
    assert res.association.margin == pytest.approx(0.1)
    assert set(res.association.reflectors) == {f"T{len(grid)}", f"T{len(grid) + 1}"}
    # a wall between the road and the close pair: they are never seen, the grid's 1 m spacing rules
    walled = topo_from({**base, "obstacles": [{"id": "w", "kind": "wall", "rect": [-30, 5, 40, 5.2]}]})
    res = check_coverage(walled, custom_layout(walled, close))
    assert res.association.margin == pytest.approx(0.5)
    # a pair 0.4 m apart on both sides of the wall: one is seen, the other never, so never together
    split = np.vstack([grid, [[3.0, 4.9], [3.0, 5.3]]])
    res = check_coverage(walled, custom_layout(walled, split))
    assert res.association.margin == pytest.approx(0.5)
    res = check_coverage(topo, custom_layout(topo, split))  # without the wall they are
    assert res.association.margin == pytest.approx(0.2)


def test_no_reflectors_at_all():
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [3, 0]]}]})
    res = check_coverage(topo, custom_layout(topo, np.zeros((0, 2))))
    assert not res.passed
    assert {(g.direction, g.reason, g.length) for g in res.gaps} == {
        ("+", "ahead", 3.0), ("+", "total", 3.0), ("-", "ahead", 3.0), ("-", "total", 3.0)}
    assert math.isinf(res.worst_std) and math.isinf(res.association.margin)
    obj = res.to_json_dict()
    assert obj["worst_position_std_m"] is None and obj["association_margin_m"] is None


def test_reflectors_in_line_hide_each_other():
    """Issue 12: reflectors are solid. In line with the road, only the nearest of each row counts."""
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [4, 0]]}], "lidar": {"max_range_m": 30}})
    pts = [[6, 0], [7, 0], [8, 0], [-2, 0], [-3, 0]]
    res = check_coverage(topo, custom_layout(topo, pts))
    # one ahead and one behind: the whole road fails "ahead" and "total" both ways
    for reason in ("ahead", "total"):
        got = sorted((d, round(a, 9), round(b, 9)) for _, d, _, a, b in gaps_of(res, reason))
        assert got == [("+", 0.0, 4.0), ("-", 0.0, 4.0)]
    road = res.roads[0]
    assert road.min_ahead == (1, 1) and road.min_total == (2, 2)
    assert road.counted == 5 and road.hidden == 3
    assert_agrees(topo, custom_layout(topo, pts))


def random_scatter(seed: int):
    """Reflectors scattered anywhere (not on a grid), star-shaped obstacles (often non-convex,
    split into triangles), a polyline road with a corner, random range limits and a mount that
    may put the lidar behind the reference point."""
    rng = np.random.default_rng(seed)
    roads = [{"id": "h", "points": [[0, 0], [8, 0], [8, 6]]}, {"id": "v", "points": [[3, -3], [3, 5]]}]
    obstacles = []
    for k in range(int(rng.integers(3, 9))):
        cx, cy, rad = rng.uniform(-2, 10), rng.uniform(-4, 7), rng.uniform(0.1, 1.2)
        angs = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(3, 7))))
        pts = [[round(cx + rad * math.cos(a), 4), round(cy + rad * math.sin(a), 4)] for a in angs]
        poly = shapely.Polygon(pts)
        if poly.is_valid and poly.area > 1e-3:
            obstacles.append({"id": f"o{k}", "kind": "other", "polygon": pts})
    topo = topo_from({"roads": roads, "obstacles": obstacles,
                      "lidar": {"max_range_m": float(rng.uniform(2, 10)), "min_range_m": float(rng.uniform(0.05, 1)),
                                "mount_x_m": float(rng.uniform(-0.3, 0.6))}})
    xy = np.column_stack([rng.uniform(-3, 11, 60), rng.uniform(-5, 8, 60)])
    return topo, custom_layout(topo, xy, diameter=float(rng.uniform(0.02, 0.1)))


@pytest.mark.parametrize("seed", range(12))
def test_scattered_reflectors_and_odd_obstacles_agree_with_brute_force(seed: int):
    topo, lay = random_scatter(seed)
    assert_agrees(topo, lay)


@pytest.mark.parametrize("seed", range(4))
def test_reversing_a_road_swaps_directions(seed: int):
    """Invariant: a road drawn the other way round has the same gaps with + and - swapped."""
    topo, lay = random_map(seed)
    res = check_coverage(topo, lay)
    rev_roads = []
    for road in topo.roads:
        pts = [list(p) for p in reversed(road.points)]
        rev_roads.append({"id": road.id, "points": pts, "width_m": road.width})
    spec = topo_from({"grid": {"spacing_m": topo.lattice.spacing}, "road_width_m": topo.road_width, "roads": rev_roads,
                      "obstacles": [{"id": o.id, "kind": o.kind,
                                     "polygon": [list(c) for c in o.polygon.exterior.coords[:-1]]} for o in topo.obstacles],
                      "reflectors": {"diameter_m": topo.reflectors.diameter, "setback_m": topo.reflectors.setback},
                      "lidar": {"max_range_m": topo.lidar.max_range, "min_range_m": topo.lidar.min_range,
                                "resolution_deg": math.degrees(topo.lidar.resolution), "mount_x_m": topo.lidar.mount_x}})
    rev = check_coverage(spec, lay)
    length = {r.id: r.length for r in topo.roads}
    swap = {"+": "-", "-": "+"}
    want = sorted((g.road, swap[g.direction], g.reason, round(length[g.road] - g.s_start, 6), round(length[g.road] - g.s_end, 6))
                  for g in res.gaps if g.reason != "geometry")
    got = sorted((g.road, g.direction, g.reason, round(g.s_start, 6), round(g.s_end, 6))
                 for g in rev.gaps if g.reason != "geometry")
    assert got == want


def _minima_disagree(res):
    bad = []
    for r in res.roads:
        for d, name in ((0, "+"), (1, "-")):
            for reason, low, need in (("ahead", r.min_ahead[d], 2), ("total", r.min_total[d], 3)):
                has_gap = any(g.road == r.road and g.direction == name and g.reason == reason for g in res.gaps)
                if (low < need) != has_gap:
                    bad.append((r.road, name, reason, low, has_gap))
    return bad


@pytest.mark.parametrize("seed", range(40))
def test_road_minima_agree_with_gaps(seed: int):
    """A minimum under 2 ahead or 3 in all always comes with its gap, and only then.

    The bug of issue 12: on the corner road of these maps ``roads[].min_ahead`` and
    ``min_total`` said 0 with no gap listed. The gaps were right; the minima counted a
    floating-point sliver at the end of a segment, where ``(L + m) - m`` falls one ulp short of
    ``L``, so every interval ended just before the segment did and nothing was visible on the
    last 1e-15 m (too short to be a gap).
    """
    topo, lay = random_scatter(seed)
    assert _minima_disagree(check_coverage(topo, lay)) == []


def test_corner_road_minima_seed_0():
    topo, lay = random_scatter(0)
    res = check_coverage(topo, lay)
    h = next(r for r in res.roads if r.road == "h")
    assert h.min_ahead[0] > 0 and h.min_total[0] > 0


# ----------------------------------------------------------------------------- issue 12's keys


def test_new_lidar_and_reflector_keys_default_to_todays_rule_but_occlusion():
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [4, 0]]}]})
    assert topo.lidar.fov == pytest.approx(2 * math.pi)
    assert (topo.lidar.beam_width, topo.lidar.divergence, topo.lidar.reflector_range) == (0.0, 0.0, None)
    assert topo.reflectors.type == "cylinder"


@pytest.mark.parametrize("seed", range(6))
def test_footprint_fov_and_reflector_range_agree_with_brute_force(seed: int):
    rng = np.random.default_rng(100 + seed)
    topo0, lay0 = random_scatter(seed)
    spec = {"roads": [{"id": r.id, "points": [list(p) for p in r.points]} for r in topo0.roads],
            "obstacles": [{"id": o.id, "kind": o.kind, "polygon": [list(c) for c in o.polygon.exterior.coords[:-1]]}
                          for o in topo0.obstacles],
            "lidar": {"max_range_m": topo0.lidar.max_range, "min_range_m": topo0.lidar.min_range,
                      "mount_x_m": topo0.lidar.mount_x, "fov_deg": float(rng.choice([360.0, 270.0, 190.0])),
                      "beam_width_m": float(rng.choice([0.0, 0.02])), "divergence_mrad": float(rng.choice([0.0, 3.0])),
                      "reflector_range_m": float(rng.uniform(3, 10))}}
    topo = topo_from(spec)
    assert_agrees(topo, lay0)


def test_flat_extra_reflectors_agree_with_brute_force():
    spec = {"roads": [{"id": "r", "points": [[0, 0], [12, 0]]}],
            "lidar": {"max_range_m": 10.0, "mount_x_m": 0.3},
            "reflectors": {"extra": [
                {"id": "F1", "at": [4.0, 1.5], "type": "flat", "width_m": 0.1, "facing_deg": -90.0},
                {"id": "F2", "at": [7.0, -1.5], "type": "flat", "width_m": 0.2, "facing_deg": 100.0},
                {"id": "F3", "at": [10.0, 2.5], "type": "flat", "width_m": 0.05, "facing_deg": -120.0}]}}
    topo = topo_from(spec)
    xy = [[4.0, 1.5], [7.0, -1.5], [10.0, 2.5], [2.0, 0.7], [5.0, 0.7], [8.0, -0.7], [11.0, 0.7]]
    lay = dataclasses.replace(custom_layout(topo, xy), ids=("F1", "F2", "F3", "T3", "T4", "T5", "T6"))
    assert_agrees(topo, lay)


def test_flat_reflector_needs_width_and_facing():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="width_m"):
        topo_from({"roads": [{"id": "r", "points": [[0, 0], [4, 0]]}], "reflectors": {"type": "flat"}})
    with pytest.raises(ValidationError, match="facing_deg"):
        topo_from({"roads": [{"id": "r", "points": [[0, 0], [4, 0]]}],
                   "reflectors": {"extra": [{"id": "F", "at": [1, 2], "type": "flat", "width_m": 0.1}]}})


# ----------------------------------------------------------------------------- counts along roads (check --plot)


def stretch_rows(res, kind="ahead"):
    st = res.counts.stretches(kind)
    return [("+" if d > 0 else "-", round(float(a), 9), round(float(b), 9), int(n))
            for d, a, b, n in zip(st.direction, st.s0, st.s1, st.count)]


def test_count_stretches_hand_computed():
    """The visible-ahead count along a road, piece by piece (the case of test_ahead_rule_at_grid_lines):
    pairs of poles on the grid lines x = 2.5 and 5.5, the lidar 0.3 m ahead of the reference point.
    Going "+", both pairs are ahead until the lidar reaches x = 2.5 (s = 2.2), then the pair at 5.5
    until s = 5.2, then none; going "-" the lidar is 0.3 m behind, so the pairs fall behind at
    s = 5.8 and 2.8. No pole hides another here; all four are in range everywhere."""
    topo = topo_from({"roads": [{"id": "r", "points": [[0, 0], [8, 0]]}],
                      "lidar": {"max_range_m": 30, "mount_x_m": 0.3}})
    res = check_coverage(topo, custom_layout(topo, [[2.5, 0.5], [2.5, -0.5], [5.5, 0.5], [5.5, -0.5]]))
    assert stretch_rows(res) == [("+", 0.0, 2.2, 4), ("+", 2.2, 5.2, 2), ("+", 5.2, 8.0, 0),
                                 ("-", 0.0, 2.8, 0), ("-", 2.8, 5.8, 2), ("-", 5.8, 8.0, 4)]
    assert stretch_rows(res, "total") == [("+", 0.0, 8.0, 4), ("-", 0.0, 8.0, 4)]
    # poles in line with the road hide the ones behind them: one ahead each way, all along
    res = check_coverage(topo, custom_layout(topo, [[10, 0], [11, 0], [12, 0], [-2, 0], [-3, 0]]))
    assert stretch_rows(res) == [("+", 0.0, 8.0, 1), ("-", 0.0, 8.0, 1)]
    with pytest.raises(ValueError):
        res.counts.stretches("behind")


def assert_counts_match_brute(topo, lay, tol=1e-6):
    """At every brute-force sample away from a stretch end, the exact count is the sampled one."""
    res = check_coverage(topo, lay)
    brute = brute_force_coverage(topo, lay, step=STEP)
    compared = 0
    for kind, want in (("ahead", brute.ahead), ("total", brute.total)):
        st = res.counts.stretches(kind)
        for ri in range(len(topo.roads)):
            for sign in (1, -1):
                sel = (st.road == ri) & (st.direction == sign)
                a, b, n = st.s0[sel], st.s1[sel], st.count[sel]
                # the stretches of each segment tile it, and the segments tile the road
                assert a[0] == 0.0 and b[-1] == pytest.approx(topo.roads[ri].length, abs=1e-12)
                assert np.all(np.abs(a[1:] - b[:-1]) <= 1e-9)
                for s, w in zip(brute.s[(brute.road == ri) & (brute.direction == sign)],
                                want[(brute.road == ri) & (brute.direction == sign)]):
                    inside = np.flatnonzero((a + tol < s) & (s < b - tol))
                    if len(inside):
                        assert len(inside) == 1
                        assert n[inside[0]] == w, (topo.roads[ri].id, sign, kind, float(s), int(n[inside[0]]), int(w))
                        compared += 1
    return res, compared


@pytest.mark.parametrize("seed", range(4))
def test_count_stretches_agree_with_brute_force_on_random_maps(seed: int):
    # random_map has a road with a corner ("l"); random_scatter a polyline road and hiding poles
    for topo, lay in (random_map(seed), random_scatter(seed)):
        _, compared = assert_counts_match_brute(topo, lay)
        assert compared > 200


@pytest.mark.parametrize("seed", range(8))
def test_count_stretches_minima_are_the_road_minima(seed: int):
    """The smallest count of the stretches per road and direction is roads[].min_ahead / min_total."""
    for topo, lay in (random_map(seed), random_scatter(seed)):
        res = check_coverage(topo, lay)
        for kind, attr in (("ahead", "min_ahead"), ("total", "min_total")):
            st = res.counts.stretches(kind)
            for ri, road in enumerate(res.roads):
                got = tuple(int(st.count[(st.road == ri) & (st.direction == d)].min()) for d in (1, -1))
                assert got == getattr(road, attr), (road.road, kind)
