"""Global localization (issue 25): correct / ambiguous / no match / wrong per layout, and speed.

Scans are drawn at random road poses (the lidar on a road's centre line at the road's heading,
either direction, the mount ahead of the reference point, as ``check`` samples them), simulated
under the sensing rule of the map (range, field of view, full hit, obstacles, occlusion) with the
map's lidar noise, ``--miss`` of the visible reflectors missed and ``--false`` false returns per
scan, and localized with :class:`GlobalLocalizer` told the same miss rate. A fix is **wrong** when
it is further than 0.1 m or 2 deg from the truth; it must be 0 on every layout.

Layouts: the paper rule of every example map, and any layout file given on the command line (its
reflectors; roads and lidar from the map it names), e.g. the unique layouts of
``optimize --unique``. The median time per scan (in process, after the tables are built) is the
speed figure (wall clock, and the process's CPU time, which a loaded machine does not inflate);
the goal is 20 ms on the distribution centre.

Run: .venv/bin/python benchmarks/bench_global.py [--scans 60] [--miss 0.03] [--false 1] [LAYOUT ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reflectorcli.localize.globalloc import GlobalLocalizer, road_poses, simulate_scan  # noqa: E402
from reflectorcli.model.layout import load_layout  # noqa: E402
from reflectorcli.model.topology import load_map  # noqa: E402
from reflectorcli.planning.placement import generate_layout  # noqa: E402

MAPS = ("paper-1m", "fine-0.5m", "distribution-centre", "nav350-aisles", "front-270")


def measure(name: str, topo, lay, n: int, miss: float, n_false: int, seed: int) -> dict[str, float]:
    t0 = time.perf_counter()
    gl = GlobalLocalizer.from_layout(lay, topo.lidar, topo=topo)
    build = time.perf_counter() - t0
    poses = road_poses(topo)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(poses), min(n, len(poses)), replace=False)
    out = {"correct": 0, "ambiguous": 0, "no_match": 0, "too_few": 0, "wrong": 0}
    times, cpu = [], []
    for i in pick:
        p = poses[i]
        r, b, _ = simulate_scan(gl, p, rng, miss_prob=miss, n_false=n_false)
        t, c = time.perf_counter(), time.process_time()
        res = gl.localize(r, b, miss_prob=miss)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        if res.ok:
            assert res.pose is not None
            e = math.hypot(res.pose[0] - p[0], res.pose[1] - p[1])
            eh = abs(math.remainder(res.pose[2] - p[2], 2 * math.pi))
            out["wrong" if e > 0.1 or eh > math.radians(2) else "correct"] += 1
        else:
            out[str(res.reason)] += 1
    return {**out, "scans": float(len(pick)), "reflectors": float(len(lay)), "build_s": build,
            "median_ms": 1e3 * statistics.median(times), "p90_ms": 1e3 * float(np.percentile(times, 90)),
            "cpu_ms": 1e3 * statistics.median(cpu)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("layouts", nargs="*", help="layout files (from layout -o / optimize --unique -o)")
    ap.add_argument("--scans", type=int, default=60, help="random road poses per layout")
    ap.add_argument("--miss", type=float, default=0.03, help="share of visible reflectors missed")
    ap.add_argument("--false", dest="n_false", type=int, default=1, help="false returns per scan")
    ap.add_argument("--seed", type=int, default=25)
    ap.add_argument("--maps", default=",".join(MAPS), help="example maps (paper rule), comma separated")
    ap.add_argument("--jitter", type=float, default=0.0,
                    help="also measure each map's paper layout with every reflector moved by up to this (m) in x and y: "
                         "a layout without the grid's symmetry, to show the answers it allows")
    a = ap.parse_args()
    rows = []
    for m in [s for s in a.maps.split(",") if s]:
        topo = load_map(ROOT / "maps" / f"{m}.yaml")
        lay = generate_layout(topo)
        rows.append((f"{m} (paper rule)", measure(m, topo, lay, a.scans, a.miss, a.n_false, a.seed)))
        if a.jitter > 0:
            rng = np.random.default_rng(a.seed)
            moved = dataclasses.replace(lay, xy=lay.xy + rng.uniform(-a.jitter, a.jitter, lay.xy.shape))
            rows.append((f"{m} (jittered {a.jitter:g} m)", measure(m, topo, moved, a.scans, a.miss, a.n_false, a.seed)))
    for path in a.layouts:
        lay = load_layout(path)
        if lay.map_path is None:
            sys.exit(f"{path}: the layout names no map (its roads are needed for the poses)")
        topo = load_map(lay.map_path)
        rows.append((Path(path).name, measure(path, topo, lay, a.scans, a.miss, a.n_false, a.seed)))
    print(f"global localization: {a.scans} random road poses per layout, {a.miss:.0%} missed, "
          f"{a.n_false} false return(s) per scan; wrong = ok but > 0.1 m or > 2 deg off")
    head = f"{'layout':38s} {'refl':>6s} {'scans':>5s} {'correct':>7s} {'ambig':>6s} {'no_match':>8s} " \
           f"{'too_few':>7s} {'wrong':>5s} {'med ms':>7s} {'p90 ms':>7s} {'cpu ms':>7s} {'build s':>7s}"
    print(head)
    print("-" * len(head))
    for name, r in rows:
        print(f"{name:38s} {int(r['reflectors']):6d} {int(r['scans']):5d} {int(r['correct']):7d} "
              f"{int(r['ambiguous']):6d} {int(r['no_match']):8d} {int(r['too_few']):7d} {int(r['wrong']):5d} "
              f"{r['median_ms']:7.1f} {r['p90_ms']:7.1f} {r['cpu_ms']:7.1f} {r['build_s']:7.2f}")
    if any(r["wrong"] for _, r in rows):
        print("WRONG FIXES: the localizer answered a pose off the truth")


if __name__ == "__main__":
    main()
