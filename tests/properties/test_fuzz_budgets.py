"""Fuzz (issue 26): no input makes the tool work without end, no number breaks it, no output path
destroys an input. Each case runs under a time and a memory budget, so that a new key that
expands or divides without a bound reopens the hole visibly.

- maps and missions: a valid small file with its numbers (and repeat counts, pitches, lists)
  replaced by extremes (1e308, 1e-9, NaN, inf, 0, huge counts): loading and laying out answers
  (a result or located errors), never an exception of another kind, within budget;
- DXF drawings: seeded byte mutations of the example drawing: imported or refused, never a crash;
- output paths: random outputs among the inputs, inside a bag, links and loops: refused or safe.

Memory is the process's peak RSS growth over the suite (monotonic, so a single blow-up shows);
time is per case. Case counts scale with FUZZ_CASES (default 500, as the other fuzz tests).
"""

from __future__ import annotations

import math
import os
import random
import resource
import time
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers_cli import ROOT
from reflectorcli.errors import InputError, UsageError

SCALE = float(os.environ.get("FUZZ_CASES", "500")) / 500
#: per case: seconds (a loaded 2-core CI machine; a hang or a quadratic blow-up takes minutes)
CASE_S = 2.0 * float(os.environ.get("CASE_TIME_SCALE", "5"))
#: peak memory growth of the whole suite
GROWTH_KB = 500 << 10

EXTREMES = [1e308, -1e308, 1e-9, -1e-9, 1e-300, 0, -0.0, 1e12, -1e12, 1e6, 100_000, 10**9, 2**63,
            math.nan, math.inf, -math.inf, 0.001, 1e-6, 5000.5]


def _rss_kb() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


_START_KB = _rss_kb()


def _within_budget(t0: float, what: Any) -> None:
    elapsed = time.perf_counter() - t0
    assert elapsed < CASE_S, (elapsed, what)
    assert _rss_kb() - _START_KB < GROWTH_KB, (_rss_kb() - _START_KB, what)


def _numeric_paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _numeric_paths(v, (*prefix, k))
    elif isinstance(node, list):
        for k, v in enumerate(node):
            out += _numeric_paths(v, (*prefix, k))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        out.append(prefix)
    return out


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    for k in path[:-1]:
        doc = doc[k]
    doc[path[-1]] = value


def _base_map() -> dict[str, Any]:
    return {
        "name": "fz", "grid": {"spacing_m": 1.0, "origin": [0, 0]}, "road_width_m": 1.0,
        "nodes": [{"id": "CHG1", "at": [0, 0], "tags": ["charger"]}, {"id": "P1", "at": [8, 0]}],
        "roads": [{"id": "main", "points": [[0, 0], [8, 0]]},
                  {"id": "aisle", "points": [[0, 3], [8, 3]], "repeat": {"count": 2, "step": [0, 3]}},
                  {"id": "cross", "points": [[0, 0], [0, 6]]}],
        "obstacles": [{"id": "rack", "kind": "shelf", "rect": [1, 1.7, 7, 2.3], "repeat": {"count": 2, "step": [0, 3]}},
                      {"id": "col", "kind": "column", "polygon": [[4, -1.4], [4.4, -1.4], [4.4, -1.0]]}],
        "reflectors": {"diameter_m": 0.08, "height_m": 0.2, "setback_m": 0.0, "extra": [{"id": "X1", "at": [9, 1]}]},
        "lidar": {"max_range_m": 30, "min_range_m": 0.1, "resolution_deg": 0.25, "range_noise_m": 0.01,
                  "bearing_noise_deg": 0.1, "rate_hz": 10, "mount_x_m": 0.3, "beam_width_m": 0.0,
                  "divergence_mrad": 0.0},
        "interference": [{"id": "sun", "rect": [0, 0, 4, 4], "false_per_scan": 1.0}],
        "mounts": [{"id": "w", "kind": "wall", "points": [[0, -2], [8, -2]], "pitch_m": 1.0},
                   {"id": "c", "kind": "column", "at": [4.4, -1.0]}],
    }


@st.composite
def extreme_maps(draw: Any) -> dict[str, Any]:
    doc = _base_map()
    paths = _numeric_paths(doc)
    for _ in range(draw(st.integers(1, 3))):
        _set(doc, draw(st.sampled_from(paths)), draw(st.sampled_from(EXTREMES)))
    return doc


def _dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False)


@settings(max_examples=max(10, int(60 * SCALE)), deadline=None, suppress_health_check=list(HealthCheck),
          derandomize=True)
@given(doc=extreme_maps())
def test_extreme_numbers_in_a_map_are_answered_within_budget(tmp_path_factory: Any, doc: dict[str, Any]) -> None:
    from reflectorcli.model.topology import load_map
    from reflectorcli.planning.placement import generate_layout

    path = tmp_path_factory.mktemp("fzb") / "map.yaml"
    path.write_text(_dump(doc))
    t0 = time.perf_counter()
    try:
        topo = load_map(path)
        lay = generate_layout(topo)
        assert all(math.isfinite(v) for v in lay.xy.ravel())
    except InputError as exc:
        assert exc.issues and all(i.file == str(path) and i.line >= 1 for i in exc.issues)
    _within_budget(t0, doc)


@st.composite
def extreme_missions(draw: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    doc: dict[str, Any] = {
        "name": "fzm", "map": "map.yaml", "seed": 1, "start": {"case": "charger", "node": "CHG1"}, "goals": ["P1"],
        "vehicle": {"speed_mps": 1.0, "slow_speed_mps": 0.3, "wheel_base_m": 0.5, "steering_lag_s": 0.2},
        "sensors": {"compass_noise_deg": 0.5, "odometer_noise": 0.001, "miss_prob": 0.0},
        "sim": {"dt_s": 0.02, "max_time_s": 60},
        "world": {"install_error_m": 0.01, "shiny": [{"at": [2, 1], "width_m": 0.08}],
                  "obstacles": [{"id": "pal", "rect": [5, 0.6, 5.5, 1.0], "repeat": {"count": 2, "step": [0, 0.5]}}]},
    }
    paths = _numeric_paths(doc)
    for _ in range(draw(st.integers(1, 3))):
        _set(doc, draw(st.sampled_from(paths)), draw(st.sampled_from(EXTREMES)))
    if draw(st.booleans()):  # many shiny spots or pallets
        n = draw(st.sampled_from([10, 1001, 5000]))
        doc["world"]["shiny"] = [{"at": [0.01 * k, 1.5]} for k in range(n)]
    return doc, _base_map()


@settings(max_examples=max(8, int(30 * SCALE)), deadline=None, suppress_health_check=list(HealthCheck),
          derandomize=True)
@given(pair=extreme_missions())
def test_extreme_numbers_in_a_mission_are_answered_within_budget(tmp_path_factory: Any, pair: Any) -> None:
    from reflectorcli.sim import load_mission

    doc, mp = pair
    folder = tmp_path_factory.mktemp("fzbm")
    (folder / "map.yaml").write_text(_dump(mp))
    path = folder / "mission.yaml"
    path.write_text(_dump(doc))
    t0 = time.perf_counter()
    try:
        load_mission(path)
    except InputError as exc:
        assert exc.issues and all(i.line >= 1 for i in exc.issues)
    _within_budget(t0, doc)


# ---- DXF: byte mutations of the example drawing -------------------------------------------------
DXF = (ROOT / "maps" / "small-warehouse.dxf").read_bytes()


def _mutate_dxf(data: bytes, rng: random.Random) -> bytes:
    lines = data.split(b"\n")
    for _ in range(rng.choice([1, 1, 2, 3])):
        k = rng.randrange(len(lines))
        kind = rng.randrange(6)
        if kind == 0:  # a flipped byte
            ln = bytearray(lines[k] or b" ")
            ln[rng.randrange(len(ln))] ^= 1 << rng.randrange(8)
            lines[k] = bytes(ln)
        elif kind == 1:  # a number replaced by an extreme
            lines[k] = rng.choice([b"nan", b"inf", b"-inf", b"1e300", b"1e12", b"-0", b"0", b"1e-300"])
        elif kind == 2:  # a line dropped
            del lines[k]
        elif kind == 3:  # a line repeated
            lines.insert(k, lines[k])
        elif kind == 4:  # a non-UTF-8 byte
            lines[k] = lines[k] + b"\xff"
        else:  # cut short
            lines = lines[:k]
    return b"\n".join(lines)


def test_mutated_drawings_are_imported_or_refused_within_budget(tmp_path: Path) -> None:
    from reflectorcli.dxfimport import ImportOptions, import_drawing

    rng = random.Random(26)
    n = max(10, int(40 * SCALE))
    for case in range(n):
        plan = tmp_path / f"m{case}.dxf"
        plan.write_bytes(_mutate_dxf(DXF, rng))
        t0 = time.perf_counter()
        try:
            import_drawing(plan, ImportOptions(grid_m=1.0))
        except (InputError, UsageError):
            pass
        _within_budget(t0, case)


# ---- output paths ------------------------------------------------------------------------------
def test_random_output_paths_never_land_on_an_input(tmp_path: Path) -> None:
    from reflectorcli.cli.common import check_writable, refuse_clobber
    from reflectorcli.io.files import inside, same_file

    mp = tmp_path / "map.yaml"
    mp.write_text(_dump(_base_map()))
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "bag_0.db3").write_bytes(b"SQLite format 3\0")
    (tmp_path / "link.yaml").symlink_to(mp)
    (tmp_path / "loop1").symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(tmp_path / "loop1")
    (tmp_path / "hard.yaml").hardlink_to(mp)
    (tmp_path / "notes.txt").write_text("notes\n")
    names = ["map.yaml", "link.yaml", "hard.yaml", "loop1", "notes.txt", "bag", "bag/metadata.yaml", "bag/x.db3",
             "new/sub/out.yaml", "out.yaml", "./map.yaml", "bag/../map.yaml", "a" * 300 + ".yaml", "map.yaml/x"]
    rng = random.Random(23)
    inputs = [mp, bag]
    for _ in range(max(50, int(200 * SCALE))):
        outs = [(f"output {k}", tmp_path / rng.choice(names)) for k in range(rng.choice([1, 2]))]
        try:
            for what, p in outs:
                check_writable(p, "layout file")
            refuse_clobber([("layout file", p) for _w, p in outs], list(inputs))
        except UsageError:
            continue
        for _w, p in outs:  # accepted: none is an input, inside the bag, or a file of another kind
            assert not any(same_file(p, src) for src in inputs), p
            assert not inside(p, bag), p
            assert not (p.is_file() and p.stat().st_size and b"kind: reflectorcli/layout" not in p.read_bytes()), p


# ---- every number of every file schema has a stated physical range ---------------------------------
def _bounds(meta: list[Any]) -> tuple[Any, Any, bool]:
    lo = hi = None
    finite = False
    for m in meta:
        for attr in ("ge", "gt"):
            if getattr(m, attr, None) is not None:
                lo = getattr(m, attr)
        for attr in ("le", "lt"):
            if getattr(m, attr, None) is not None:
                hi = getattr(m, attr)
        if getattr(m, "allow_inf_nan", None) is False:
            finite = True
    return lo, hi, finite


def _numbers_of(tp: Any, meta: list[Any], path: str, seen: set[Any], out: list[tuple[str, str, Any]]) -> None:
    import types
    import typing

    from pydantic import BaseModel
    from pydantic.fields import FieldInfo

    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        base, *extra = typing.get_args(tp)
        more = list(meta) + list(extra)
        for a in extra:
            if isinstance(a, FieldInfo):
                more += a.metadata
        _numbers_of(base, more, path, seen, out)
    elif origin in (typing.Union, types.UnionType):
        for a in typing.get_args(tp):
            _numbers_of(a, meta, path, seen, out)
    elif origin in (list, tuple):
        for a in typing.get_args(tp):
            _numbers_of(a, [], path + "[]", seen, out)
    elif origin is dict:
        _numbers_of(typing.get_args(tp)[1], [], path + "{}", seen, out)
    elif isinstance(tp, type) and issubclass(tp, BaseModel):
        if tp not in seen:
            seen.add(tp)
            for name, f in tp.model_fields.items():
                _numbers_of(f.annotation, list(f.metadata), f"{path}.{name}", seen, out)
    elif tp in (float, int):
        out.append((path, tp.__name__, _bounds(meta)))


def test_every_number_in_every_file_schema_has_a_physical_range() -> None:
    """A new numeric key without a finite, bounded range fails here (issue 26.2): NaN, inf and
    1e308 are refused where they are read."""
    from reflectorcli.model.schema import LayoutFile, MapFile, MissionFile

    found: list[tuple[str, str, Any]] = []
    for model in (MapFile, MissionFile, LayoutFile):
        _numbers_of(model, [], model.__name__, set(), found)
    assert len(found) > 100
    loose = [(p, t, b) for p, t, b in found if b[0] is None or b[1] is None or (t == "float" and not b[2])]
    assert loose == []
