"""Every bad-input case of the map loader: located message, exit 2, no traceback."""

from __future__ import annotations

import textwrap

import pytest
from helpers_cli import run_cli, write

GOOD_HEAD = "name: t\ngrid:\n  spacing_m: 1\n"

CASES = [
    ("missing", None, [":1: <file>: map file not found"]),
    ("empty", "", [":1: <file>: map file is empty"]),
    ("comment-only", "# nothing here\n", [":1: <file>: map file is empty"]),
    ("not-a-mapping", "- a\n- b\n", [":1: <file>: map file must be a mapping of keys to values, not a list"]),
    ("scalar", "hello\n", [":1: <file>: map file must be a mapping of keys to values, not a single value"]),
    ("yaml-syntax", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [3, 0]]\n",
     [":6: <file>: YAML syntax error: did not find expected ',' or '}' "
      "(while parsing a flow mapping that starts on line 5)"]),
    ("bad-indent", "name: t\ngrid:\n  spacing_m: 1\n   origin: [0, 0]\n",
     [":4: <file>: YAML syntax error: mapping values are not allowed"]),
    ("duplicate-key", GOOD_HEAD + "name: u\nroads: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":4: name: duplicate key"]),
    ("misspelt-key", "name: t\ngrid:\n  spacing: 1\nroads: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":3: grid.spacing: unknown key 'spacing' (did you mean 'spacing_m'?)"]),
    ("misspelt-top", GOOD_HEAD + "road: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":4: road: unknown key 'road' (did you mean 'roads'?)"]),
    ("wrong-type", GOOD_HEAD + "road_width_m: wide\nroads: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":4: road_width_m: expected a number, got 'wide' (a string)"]),
    ("bool-not-number", GOOD_HEAD + "road_width_m: true\nroads: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":4: road_width_m: expected a number, got true (a boolean)"]),
    ("zero-spacing", "name: t\ngrid:\n  spacing_m: 0\nroads: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":3: grid.spacing_m: must be >= 0.01, got 0 (a number)"]),
    ("negative-width", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [1, 0]], width_m: -1}\n",
     [":5: roads[0].width_m: must be > 0.0, got -1 (a number)"]),
    ("nan", GOOD_HEAD + "road_width_m: .nan\nroads: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":4: road_width_m: must be a finite number (not NaN or infinity)"]),
    ("huge-coordinate", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [1.0e+308, 0]]}\n",
     [":5: roads[0].points[1][0]: must be <= 1000000.0, got 1e+308 (a number)"]),
    ("exponent-as-text", GOOD_HEAD + "road_width_m: 1e3\nroads: [{id: a, points: [[0, 0], [1, 0]]}]\n",
     [":4: road_width_m: expected a number, got '1e3' (a string)\n    hint: YAML reads an exponent"]),
    ("off-lattice", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [2.5, 0]]}\n",
     [":5: roads[0].points[1]: point [2.5, 0] is not on the lattice (origin [0, 0], spacing 1 m)"]),
    ("off-lattice-origin", "name: t\ngrid: {spacing_m: 1, origin: [0.5, 0]}\nroads:\n  - {id: a, points: [[0, 0], [2, 0]]}\n",
     [":4: roads[0].points[0]: point [0, 0] is not on the lattice (origin [0.5, 0], spacing 1 m)"]),
    ("diagonal", GOOD_HEAD + "roads:\n  - id: a\n    points:\n      - [0, 0]\n      - [3, 3]\n",
     [":8: roads[0].points[1]: segment [0, 0] -> [3, 3] is diagonal; roads run along x or y"]),
    ("repeated-point", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [0, 0]]}\n",
     [":5: roads[0].points[1]: point repeats the previous one"]),
    ("one-point", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0]]}\n",
     [":5: roads[0].points: needs at least 2 items, has 1"]),
    ("point-three-coords", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0, 1], [1, 0]]}\n",
     [":5: roads[0].points[0]: needs at most 2 items, has 3"]),
    ("duplicate-road", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [1, 0]]}\n  - {id: a, points: [[0, 1], [1, 1]]}\n",
     [":6: roads[1].id: duplicate road id 'a'"]),
    ("duplicate-by-repeat", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [1, 0]], repeat: {count: 3, step: [0, 2]}}\n"
     "  - {id: a.1, points: [[5, 0], [6, 0]]}\n",
     [":6: roads[1].id: duplicate road id 'a.1'"]),
    ("repeat-zero", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [1, 0]], repeat: {count: 0, step: [0, 2]}}\n",
     [":5: roads[0].repeat.count: must be >= 1, got 0 (a number)"]),
    ("repeat-off-lattice", GOOD_HEAD + "roads:\n  - {id: a, points: [[0, 0], [1, 0]], repeat: {count: 2, step: [0, 2.5]}}\n",
     [":5: roads[0].repeat.step: step [0, 2.5] is not a whole number of grid steps (1 m)"]),
    ("node-off-road", GOOD_HEAD + "nodes:\n  - {id: P, at: [5, 5]}\nroads:\n  - {id: a, points: [[0, 0], [3, 0]]}\n",
     [":5: nodes[0].at: node 'P' at [5, 5] is not on any road"]),
    ("node-off-lattice", GOOD_HEAD + "nodes:\n  - {id: P, at: [1.5, 0]}\nroads:\n  - {id: a, points: [[0, 0], [3, 0]]}\n",
     [":5: nodes[0].at: node 'P' at [1.5, 0] is not on the lattice"]),
    ("duplicate-node", GOOD_HEAD + "nodes:\n  - {id: P, at: [1, 0]}\n  - {id: P, at: [2, 0]}\n"
     "roads:\n  - {id: a, points: [[0, 0], [3, 0]]}\n",
     [":6: nodes[1].id: duplicate node id 'P'"]),
    ("two-names-one-point", GOOD_HEAD + "nodes:\n  - {id: P, at: [1, 0]}\n  - {id: Q, at: [1, 0]}\n"
     "roads:\n  - {id: a, points: [[0, 0], [3, 0]]}\n",
     [":6: nodes[1].at: node 'Q' is at the same point as node 'P'"]),
    ("rect-inverted", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nobstacles:\n  - {id: o, rect: [3, 3, 1, 1]}\n",
     [":6: obstacles[0].rect: rect [3, 3, 1, 1] is empty or inverted"]),
    ("rect-short", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nobstacles:\n  - {id: o, rect: [3, 3, 1]}\n",
     [":6: obstacles[0].rect: needs at least 4 items, has 3"]),
    ("polygon-self-crossing", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nobstacles:\n"
     "  - {id: o, polygon: [[0, 2], [1, 3], [1, 2], [0, 3]]}\n",
     [":6: obstacles[0].polygon: polygon is not valid: Self-intersection[0.5 2.5]"]),
    ("polygon-degenerate", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nobstacles:\n"
     "  - {id: o, polygon: [[0, 2], [1, 3], [2, 4]]}\n",
     [":6: obstacles[0].polygon: polygon has no area (its corners lie on one line)"]),
    ("obstacle-no-shape", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nobstacles:\n  - {id: o, kind: wall}\n",
     [":6: obstacles[0]: give exactly one of 'rect' or 'polygon'"]),
    ("obstacle-kind", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nobstacles:\n  - {id: o, kind: shelv, rect: [0, 2, 1, 3]}\n",
     [":6: obstacles[0].kind: must be one of 'shelf', 'wall', 'column' or 'other', got 'shelv' (a string) "
      "(did you mean 'shelf'?)"]),
    ("duplicate-obstacle", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nobstacles:\n"
     "  - {id: o, rect: [0, 2, 1, 3]}\n  - {id: o, rect: [0, 5, 1, 6]}\n",
     [":7: obstacles[1].id: duplicate obstacle id 'o'"]),
    ("omit-off-plan", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nreflectors:\n  omit: [[1.2, 0.5]]\n",
     [":6: reflectors.omit[0]: [1.2, 0.5] is not a planned reflector spot"]),
    ("extra-on-planned", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nreflectors:\n"
     "  extra: [{id: X, at: [0.5, 0.5]}]\n",
     [":6: reflectors.extra[0].at: extra reflector 'X' is on planned reflector R_0.5_0.5"]),
    ("min-over-max-range", GOOD_HEAD + "roads: [{id: a, points: [[0, 0], [3, 0]]}]\nlidar:\n  min_range_m: 40\n",
     [":6: lidar: min_range_m must be smaller than max_range_m"]),
    ("no-roads", GOOD_HEAD, [":1: roads: missing required key 'roads'"]),
]


@pytest.mark.parametrize("name,text,expected", CASES, ids=[c[0] for c in CASES])
def test_bad_map_gets_located_message(tmp_path, name, text, expected):
    path = tmp_path / f"{name}.yaml" if text is None else write(tmp_path, f"{name}.yaml", text)
    res = run_cli("layout", path)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    assert res.stdout == ""
    for line in expected:
        assert f"{path}{line}" in res.stderr, res.stderr


def test_all_problems_reported_at_once(tmp_path):
    text = textwrap.dedent("""\
        name: t
        grid:
          spacing_m: 1
          origni: [0, 0]
        nodes:
          - {id: P, at: [9, 9]}
        roads:
          - {id: a, points: [[0, 0], [3, 3]]}
          - {id: b, points: [[0, 0], [0.5, 0]]}
          - {id: c, points: [[0, 0], [0, 2]], width_m: zero}
        obstacles:
          - {id: o, rect: [3, 3, 1, 1]}
        """)
    path = write(tmp_path, "m.yaml", text)
    res = run_cli("layout", path)
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith(str(path))]
    assert [ln.split(":")[1] for ln in lines] == ["4", "8", "9", "10", "12"]
    assert "5 problems found" in res.stderr


def test_directory_instead_of_file(tmp_path):
    res = run_cli("layout", tmp_path)
    assert res.exit_code == 2
    assert f"{tmp_path}:1: <file>: is a directory, not a map file" in res.stderr


def test_layout_file_given_as_map_and_map_given_as_layout(tmp_path):
    from helpers_cli import ROOT

    from reflectorcli.model.layout import load_layout
    from reflectorcli.errors import InputError

    with pytest.raises(InputError, match="this is a map file, not a layout file"):
        load_layout(ROOT / "maps" / "paper-1m.yaml")


def test_unwritable_output_fails_before_work(tmp_path):
    from helpers_cli import ROOT

    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = run_cli("layout", ROOT / "maps" / "paper-1m.yaml", "-o", blocker / "sub" / "out.yaml")
    assert res.exit_code == 2
    assert "cannot write layout file" in res.stderr


def test_bad_plot_extension(tmp_path):
    from helpers_cli import ROOT

    res = run_cli("layout", ROOT / "maps" / "paper-1m.yaml", "--plot", tmp_path / "x.gif")
    assert res.exit_code == 2
    assert "unknown picture format '.gif'" in res.stderr


def test_a_mission_or_layout_given_as_a_map_is_named_as_such(tmp_path):
    from helpers_cli import ROOT

    res = run_cli("check", ROOT / "missions" / "pick-run.yaml")
    assert res.exit_code == 2 and "this is a mission file, not a map" in res.stderr
    assert res.stderr.count("\n") <= 3  # one located message, not a dozen unknown keys
    lay = tmp_path / "l.yaml"
    assert run_cli("layout", ROOT / "maps" / "paper-1m.yaml", "-o", lay).exit_code == 0
    res = run_cli("layout", lay)
    assert res.exit_code == 2 and f"{lay}:2: kind: this is a layout file, not a map" in res.stderr
