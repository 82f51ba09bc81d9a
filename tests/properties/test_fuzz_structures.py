"""Hypothesis fuzz: arbitrary YAML structures where a map is expected never crash ``layout`` or ``check``.

The mutation fuzz (tests/test_fuzz_commands.py) edits real files line by line; this one builds documents
that keep the map's keys but fill them with any YAML value, so every validator sees shapes its
author did not think of.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers_cli import run_cli  # noqa: E402

LOCATED = re.compile(r"^\S.*:\d+: \S.*: .+")
PROGRESS_LINE = re.compile(r"^.+: \d+ %( \(.*\))? · \d+ s$")


def _first_message(stderr: str) -> str:
    """The first line that is not a progress line (off a terminal, a slow machine prints some)."""
    return next((ln for ln in stderr.splitlines() if not PROGRESS_LINE.match(ln)), "")

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.sampled_from([0, 1, -1, 0.5, 1e-9, 1e9, "CHG1", "n_0_0", "shelf", "rect"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["id", "at", "points", "rect", "x"]), inner,
                                                 max_size=3)), max_leaves=12)


@st.composite
def valid_map(draw):
    """A small valid map: roads on a 1 m lattice, a named node, an obstacle, lidar settings."""
    rows = draw(st.lists(st.integers(0, 6), min_size=1, max_size=3, unique=True))
    roads = [{"id": f"r{k}", "points": [[0, 2 * y], [draw(st.integers(2, 8)), 2 * y]]} for k, y in enumerate(rows)]
    roads.append({"id": "cross", "points": [[0, 0], [0, 12]]})
    spacing = draw(st.sampled_from([0.5, 1.0]))
    doc = {"name": "fz", "grid": {"spacing_m": spacing, "origin": [0, 0]},
           "road_width_m": 1.0, "nodes": [{"id": "CHG1", "at": [0, 0], "tags": ["charger"]}], "roads": roads,
           "obstacles": [{"id": "o1", "kind": "column", "rect": [3.2, 0.7, 3.6, 1.2]}],
           "references": [{"id": "M1", "at": [-1, -1]}],
           "reflectors": {"diameter_m": 0.08, "height_m": 0.2, "omit": [[0.5, spacing / 2]], "extra": [{"id": "X1", "at": [5, 5]}]},
           "lidar": {"max_range_m": 30, "min_range_m": 0.1, "resolution_deg": 0.25, "range_noise_m": 0.01,
                     "bearing_noise_deg": 0.1, "rate_hz": 10, "mount_x_m": 0.3},
           "interference": [{"id": "sun", "rect": [0, 0, 4, 4], "false_per_scan": 1.0}]}
    return doc


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _corrupt(draw, doc, edits: int, replacement, keep=()):
    """Delete or replace ``edits`` places of ``doc`` (any depth, but not the paths in ``keep``)."""
    for _ in range(edits):
        paths = [p for p in _paths(doc) if p and p not in keep]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.booleans()) and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(replacement)
    return doc


@st.composite
def maps_strategy(draw):
    """A valid map with zero to three places (any depth) replaced by arbitrary YAML values."""
    return _corrupt(draw, draw(valid_map()), draw(st.integers(0, 3)), values)


maps = maps_strategy()


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(doc=maps)
def test_any_map_structure_gets_an_answer_not_a_crash(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("fz") / "map.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    for args, codes in ((("layout", path, "--json"), (0, 2)), (("check", path, "--json"), (0, 1, 2))):
        res = run_cli(*args)
        assert res.exit_code in codes, (args[0], res.exit_code, res.stderr)
        assert "Traceback" not in res.stderr and "internal error" not in res.stderr, res.stderr
        if res.exit_code == 2:
            assert LOCATED.match(_first_message(res.stderr)), res.stderr
            break


# ------------------------------------------------------------------------------------ missions
ROOT = Path(__file__).resolve().parents[2]
MISSION_SRC = ROOT / "missions" / "fine-shuttle.yaml"


@st.composite
def missions_strategy(draw):
    """The fine-shuttle mission (map path absolute) with one to three leaves replaced or deleted."""
    doc = yaml.safe_load(MISSION_SRC.read_text())
    doc["map"] = str((MISSION_SRC.parent / doc["map"]).resolve())
    replacement = st.one_of(values, st.sampled_from(
        [0.0, -0.5, 1e-6, 1e6, 0.99, 50.0, "pid", "limit", "CHG1", "P1", "n_0_0"]))
    return _corrupt(draw, doc, draw(st.integers(1, 3)), replacement, keep=(("map",),))


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(doc=missions_strategy())
def test_any_mission_structure_gets_an_answer_not_a_crash(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("fzm") / "mission.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    res = run_cli("run", path, "--json")
    assert res.exit_code in (0, 1, 2), (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr, res.stderr
    if res.exit_code == 2:
        assert LOCATED.match(_first_message(res.stderr)), res.stderr
