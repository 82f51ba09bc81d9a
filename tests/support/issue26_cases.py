"""The inputs of issue 26 ("No input makes the tool work without end, no number breaks it, and no
output destroys an input"), each built small in a folder: ``CASES`` maps a case name to a builder
``(tmp) -> (args, allowed exit codes, text the located message must hold)``.

A plain module (not conftest) so the table-driven test and a by-hand run share the very inputs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from helpers_cli import ROOT

MAPS = ROOT / "maps"
MISSIONS = ROOT / "missions"

Case = tuple[tuple[Any, ...], tuple[int, ...], str]

_HEAD = "name: t\ngrid: {spacing_m: 1}\n"
_ROAD = "roads: [{id: a, points: [[0, 0], [10, 0]]}]\n"


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text, encoding="utf-8")
    return p


def _map(tmp: Path, extra: str, head: str = _HEAD + _ROAD) -> Path:
    return _write(tmp, "map.yaml", head + extra)


def _mission(tmp: Path, extra: str, map_extra: str = "") -> Path:
    _write(tmp, "map.yaml", _HEAD + "roads: [{id: a, points: [[0, 0], [10, 0]]}]\n"
           "nodes: [{id: A, at: [0, 0], tags: [charger]}, {id: B, at: [10, 0]}]\n" + map_extra)
    return _write(tmp, "mission.yaml", "name: m\nmap: map.yaml\nstart: {case: charger, node: A}\ngoals: [B]\n" + extra)


# ---- maps and missions: budgets and ranges ------------------------------------------------------
def recursive_alias(tmp: Path) -> Case:
    return ("layout", _write(tmp, "map.yaml", _HEAD + "roads: &a [*a]\n")), (2,), "recursive alias"


def recursive_alias_world_layout(tmp: Path) -> Case:
    _write(tmp, "world.yaml", "kind: reflectorcli/layout\nversion: 1\nmap_name: t\ndiameter_m: 0.08\n"
           "reflectors: &r [*r]\n")
    return ("run", _mission(tmp, "world: {layout: world.yaml}\n")), (2,), "recursive alias"


def recursive_alias_bag_metadata(tmp: Path) -> Case:
    bag = tmp / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: &a [*a]\n")
    return ("scan", bag), (2,), "recursive alias"


def mount_pitch_nano(tmp: Path) -> Case:
    m = _map(tmp, "mounts: [{id: w, kind: wall, points: [[0, 2], [10, 2]], pitch_m: 1.0e-9}]\n")
    return ("optimize", m), (2,), "pitch_m"


def mount_2km_at_1mm(tmp: Path) -> Case:
    m = _map(tmp, "mounts: [{id: w, kind: wall, points: [[0, 2], [2000, 2]], pitch_m: 0.01}]\n"
                  "keep: []\n")
    # 2 km at 1 cm: 200,001 candidates, one over the cap
    return ("optimize", m), (2,), "mount candidates"


def mount_2000km(tmp: Path) -> Case:
    m = _map(tmp, "mounts: [{id: w, kind: wall, points: [[-1000000, 2], [1000000, 2]], pitch_m: 0.01}]\n")
    return ("layout", m), (2,), "mount candidates"


def mount_zigzag(tmp: Path) -> Case:
    pts = ", ".join(f"[{k}, {2 + (k % 2)}]" for k in range(10_000))
    m = _map(tmp, f"mounts: [{{id: z, kind: wall, points: [{pts}], pitch_m: 0.01}}]\n")
    return ("check", m), (2,), "mount candidates"


def world_obstacles_repeat(tmp: Path) -> Case:
    ms = _mission(tmp, "world: {obstacles: [{id: p, rect: [3, 1, 3.5, 1.5], repeat: {count: 100000, "
                       "step: [0, 0.001]}}]}\n")
    return ("run", ms), (2,), "obstacle parts"


def shiny_many(tmp: Path) -> Case:
    spots = ", ".join(f"{{at: [{k * 0.01:.2f}, 2]}}" for k in range(1001))
    return ("run", _mission(tmp, f"world: {{shiny: [{spots}]}}\n")), (2,), "shiny spots"


def noise_huge(tmp: Path) -> Case:
    return ("check", _map(tmp, "lidar: {range_noise_m: 1.0e+308}\n")), (2,), "range_noise_m"


def noise_bearing_huge(tmp: Path) -> Case:
    return ("optimize", _map(tmp, "lidar: {bearing_noise_deg: 1.0e+308}\n")), (2,), "bearing_noise_deg"


def noise_both_zero(tmp: Path) -> Case:
    return ("check", _map(tmp, "lidar: {range_noise_m: 0, bearing_noise_deg: 0}\n")), (2,), "noise"


def noise_zero_optimize(tmp: Path) -> Case:
    return ("optimize", _map(tmp, "lidar: {range_noise_m: 0, bearing_noise_deg: 0}\n")), (2,), "noise"


def mount_x_huge(tmp: Path) -> Case:
    return ("check", _map(tmp, "lidar: {mount_x_m: 1.0e+308}\n")), (2,), "mount_x_m"


def road_width_huge(tmp: Path) -> Case:
    return ("layout", _write(tmp, "map.yaml", _HEAD + "road_width_m: 1.0e+308\n" + _ROAD)), (2,), "road_width_m"


def road_grid_optimize(tmp: Path) -> Case:
    # the 283-byte map of the issue: a 100 x 100 m grid of roads every metre
    m = _write(tmp, "map.yaml", "name: g\ngrid: {spacing_m: 1}\nroads:\n"
               "  - {id: h, points: [[0, 0], [100, 0]], repeat: {count: 101, step: [0, 1]}}\n"
               "  - {id: v, points: [[0, 0], [0, 100]], repeat: {count: 101, step: [1, 0]}}\n")
    return ("optimize", m), (2,), "candidates"


def extra_many(tmp: Path) -> Case:
    ex = ", ".join(f"{{id: X{k}, at: [{k * 0.001:.3f}, 3]}}" for k in range(10_001))
    return ("check", _map(tmp, f"reflectors: {{extra: [{ex}]}}\n")), (2,), "extra reflectors"


def nodes_over_cap(tmp: Path) -> Case:
    m = _write(tmp, "map.yaml", _HEAD + "nodes: [{id: CHG1, at: [0, 0], tags: [charger]}]\n"
               "roads: [{id: a, points: [[0, 0], [200000, 0]]}]\n")
    return ("layout", m), (2,), "lattice nodes"


def steps_over_cap(tmp: Path) -> Case:
    return ("run", _mission(tmp, "sim: {dt_s: 0.001, max_time_s: 86000}\n")), (2,), "simulated steps"


def step_m_tiny(tmp: Path) -> Case:
    return ("check", _map(tmp, ""), "--step-m", "1e-9"), (2,), "road samples"


def _dxf(tmp: Path, build: Callable[[Any, Any], None], name: str = "plan.dxf") -> Path:
    import ezdxf

    doc = ezdxf.new("R2013", setup=False, units=6)
    for layer in ("ROADS", "RACKS", "WALLS", "COLUMNS", "REFERENCES"):
        doc.layers.add(layer)
    msp = doc.modelspace()
    msp.add_line((0, 0), (10, 0), dxfattribs={"layer": "ROADS"})
    build(doc, msp)
    path = tmp / name
    doc.saveas(path)
    return path


def _imp(tmp: Path, plan: Path, *extra: str) -> tuple[Any, ...]:
    return ("import-dxf", plan, "-o", tmp / "out.yaml", "--grid-m", "1", *extra)


def dxf_self_insert(tmp: Path) -> Case:
    def build(doc: Any, msp: Any) -> None:
        blk = doc.blocks.new("SELF")
        blk.add_line((0, 2), (1, 2), dxfattribs={"layer": "WALLS"})
        blk.add_blockref("SELF", (0, 0))
        blk.add_blockref("SELF", (1, 0))
        msp.add_blockref("SELF", (0, 0), dxfattribs={"layer": "WALLS"})
    return _imp(tmp, _dxf(tmp, build)), (1,), "inserts itself"


def dxf_minsert(tmp: Path) -> Case:
    def build(doc: Any, msp: Any) -> None:
        blk = doc.blocks.new("R")
        blk.add_lwpolyline([(0, 2), (0.1, 2), (0.1, 2.1), (0, 2.1)], close=True, dxfattribs={"layer": "RACKS"})
        ref = msp.add_blockref("R", (0, 0), dxfattribs={"layer": "RACKS"})
        ref.grid(size=(1000, 1000), spacing=(0.2, 0.2))
    return _imp(tmp, _dxf(tmp, build)), (2,), "DXF entities"


def dxf_huge_circle(tmp: Path) -> Case:
    return _imp(tmp, _dxf(tmp, lambda d, m: m.add_circle((5, 5), 1e12, dxfattribs={"layer": "COLUMNS"}))), \
        (1,), "radius"


def dxf_huge_road(tmp: Path) -> Case:
    return _imp(tmp, _dxf(tmp, lambda d, m: m.add_line((-1e12, 3), (1e12, 3), dxfattribs={"layer": "ROADS"}))), \
        (1,), "drawing units"


def dxf_nan_wall(tmp: Path) -> Case:
    return _imp(tmp, _dxf(tmp, lambda d, m: m.add_line((math.nan, 2), (3, 2), dxfattribs={"layer": "WALLS"}))), \
        (1,), "not a finite number"


def dxf_nan_road(tmp: Path) -> Case:
    return _imp(tmp, _dxf(tmp, lambda d, m: m.add_line((0, 5), (math.nan, 5), dxfattribs={"layer": "ROADS"}))), \
        (1,), "not a finite number"


def dxf_nan_point(tmp: Path) -> Case:
    return _imp(tmp, _dxf(tmp, lambda d, m: m.add_point((math.nan, 1), dxfattribs={"layer": "REFERENCES"})),
                "--references", "REFERENCES"), (1,), "not a finite number"


def dxf_insert_scale(tmp: Path) -> Case:
    def build(doc: Any, msp: Any) -> None:
        blk = doc.blocks.new("B")
        blk.add_line((0, 2), (1, 2), dxfattribs={"layer": "WALLS"})
        msp.add_blockref("B", (0, 0), dxfattribs={"layer": "WALLS", "xscale": 1e300, "yscale": 1e300})
    return _imp(tmp, _dxf(tmp, build)), (1,), "xscale"


def dxf_insert_nan_rotation(tmp: Path) -> Case:
    def build(doc: Any, msp: Any) -> None:
        blk = doc.blocks.new("B")
        blk.add_line((0, 2), (1, 2), dxfattribs={"layer": "WALLS"})
        msp.add_blockref("B", (0, 0), dxfattribs={"layer": "WALLS", "rotation": math.nan})
    return _imp(tmp, _dxf(tmp, build)), (1,), "rotation"


def dxf_flipped_byte(tmp: Path) -> Case:
    plan = _dxf(tmp, lambda d, m: m.add_line((0, 2), (3, 2), dxfattribs={"layer": "WALLS"}))
    raw = plan.read_bytes()
    k = raw.rfind(b"\n 10\n")
    plan.write_bytes(raw[:k] + b"\n -0\n" + raw[k + 5:])
    return _imp(tmp, plan), (1, 2), plan.name


def dxf_layer_not_utf8(tmp: Path) -> Case:
    plan = _dxf(tmp, lambda d, m: m.add_line((0, 2), (3, 2), dxfattribs={"layer": "WALLSX"}), name="p.dxf")
    raw = plan.read_bytes().replace(b"WALLSX", b"WALLS\xff")
    plan.write_bytes(raw)
    return _imp(tmp, plan, "--json"), (0, 1, 2), ""


def dxf_dev_zero(tmp: Path) -> Case:
    return _imp(tmp, Path("/dev/zero")), (2,), "not a regular file"


def dxf_over_cap(tmp: Path) -> Case:
    plan = tmp / "big.dxf"
    with open(plan, "wb") as fh:  # sparse: 300 MB by size, no disk used
        fh.truncate(300 << 20)
    return _imp(tmp, plan), (2,), "more than the 256 MB"


def dxf_many_racks(tmp: Path) -> Case:
    # 100,000 closed rack polylines (written as text: ezdxf would take minutes to write them)
    rack = ("  0\nLWPOLYLINE\n  8\nRACKS\n 90\n4\n 70\n1\n 10\n0\n 20\n2\n 10\n1\n 20\n2\n"
            " 10\n1\n 20\n3\n 10\n0\n 20\n3\n")
    plan = tmp / "racks.dxf"
    plan.write_text("  0\nSECTION\n  2\nENTITIES\n  0\nLINE\n  8\nROADS\n 10\n0\n 20\n0\n 11\n10\n 21\n0\n"
                    + rack * 100_000 + "  0\nENDSEC\n  0\nEOF\n")
    return _imp(tmp, plan), (2,), "DXF entities"
def dxf_grid_nano(tmp: Path) -> Case:
    return ("import-dxf", _dxf(tmp, lambda d, m: None), "-o", tmp / "out.yaml", "--grid-m", "1e-9"), (2,), "--grid-m"


def dxf_road_million_nodes(tmp: Path) -> Case:
    return _imp(tmp, _dxf(tmp, lambda d, m: m.add_line((0, 5), (999_999, 5), dxfattribs={"layer": "ROADS"}))), \
        (2,), "lattice nodes"


# ---- outputs over inputs -------------------------------------------------------------------------
def _paper(tmp: Path) -> tuple[Path, Path]:
    mp = _write(tmp, "paper.yaml", (MAPS / "paper-1m.yaml").read_text(encoding="utf-8"))
    ms = _write(tmp, "pick.yaml", (MISSIONS / "pick-run.yaml").read_text(encoding="utf-8")
                .replace("../maps/paper-1m.yaml", "paper.yaml"))
    return mp, ms


def out_bag_metadata(tmp: Path) -> Case:
    bag = tmp / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    mp, _ = _paper(tmp)
    return ("map-reflectors", bag, "--map", mp, "-o", bag / "metadata.yaml"), (2,), "inside the input folder"


def out_bag_db3(tmp: Path) -> Case:
    bag = tmp / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    mp, _ = _paper(tmp)
    return ("map-reflectors", bag, "--map", mp, "-o", bag / "x.db3"), (2,), "inside the input folder"


def out_ros1_trace_is_bag(tmp: Path) -> Case:
    _, ms = _paper(tmp)
    return ("run", ms, "--bag-format", "ros1", "--bag", tmp / "X.bag", "--trace", tmp / "X.bag"), (2,), "same file"


def out_trace_in_bag(tmp: Path) -> Case:
    _, ms = _paper(tmp)
    return ("run", ms, "--bag", tmp / "D", "--trace", tmp / "D" / "metadata.yaml"), (2,), "inside the bag"


def out_bag_over_notes(tmp: Path) -> Case:
    _, ms = _paper(tmp)
    (tmp / "notes.bag").write_text("my notes\n")
    return ("run", ms, "--bag-format", "ros1", "--bag", tmp / "notes.bag"), (2,), "not a ros1 bag"


def out_bag_suffix_means_ros1(tmp: Path) -> Case:
    _, ms = _paper(tmp)
    (tmp / "notes.bag").write_text("my notes\n")
    return ("run", ms, "--bag", tmp / "notes.bag"), (2,), "not a ros1 bag"


def out_dxf_hard_link(tmp: Path) -> Case:
    plan = _dxf(tmp, lambda d, m: None)
    link = tmp / "link.yaml"
    link.hardlink_to(plan)
    return ("import-dxf", plan, "-o", link, "--grid-m", "1"), (2,), "would destroy it"


def out_long_name(tmp: Path) -> Case:
    mp, _ = _paper(tmp)
    return ("layout", mp, "-o", tmp / ("a" * 5000 + ".yaml")), (2,), "bytes long"


def _loop(tmp: Path) -> Path:
    a, b = tmp / "loop-a", tmp / "loop-b"
    a.symlink_to(b)
    b.symlink_to(a)
    return a


def out_loop_layout(tmp: Path) -> Case:
    mp, _ = _paper(tmp)
    return ("layout", mp, "-o", _loop(tmp)), (2,), "symbolic link loop"


def out_loop_optimize(tmp: Path) -> Case:
    mp, _ = _paper(tmp)
    return ("optimize", mp, "-o", _loop(tmp)), (2,), "symbolic link loop"


def out_loop_trace(tmp: Path) -> Case:
    _, ms = _paper(tmp)
    return ("run", ms, "--trace", _loop(tmp)), (2,), "symbolic link loop"


def out_missing_bag_folder(tmp: Path) -> Case:
    # issue 23.1: the rule is "missing folders are created" for every output; a folder that
    # cannot be made (a file in the way) is refused before the run
    _, ms = _paper(tmp)
    (tmp / "nodir2").write_text("a file\n")
    return ("run", ms, "--bag", tmp / "nodir2" / "drive"), (2,), "is a file, not a folder"


def out_layout_over_notes(tmp: Path) -> Case:
    mp, _ = _paper(tmp)
    (tmp / "notes.yaml").write_text("shopping: [milk]\n")
    return ("layout", mp, "-o", tmp / "notes.yaml"), (2,), "not a layout file"


CASES: dict[str, Callable[[Path], Case]] = {
    name: fn for name, fn in globals().items()
    if callable(fn) and not name.startswith("_") and getattr(fn, "__module__", None) == __name__
    and name not in ("CASES",)
}


#: run a command in a child process and report its peak memory (VmHWM) on stderr; shared by the
#: memory tests and benchmarks/bench_budgets.py
MEASURE_SCRIPT = """
import sys
sys.argv = ["reflectorcli", *sys.argv[1:]]
try:
    from reflectorcli.cli import main
    main()
finally:
    # VmHWM: this process's peak (ru_maxrss would carry the parent's high-water mark over exec)
    hwm = next(l.split()[1] for l in open("/proc/self/status") if l.startswith("VmHWM"))
    sys.stderr.write(f"\\nmaxrss_kb={hwm}\\n")
"""
