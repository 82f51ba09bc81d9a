"""Cost of the visibility rule (issue 12): rule 5 in ``check`` and in the simulator's lidar.

1. On the large example map, the exact occlusion stretches (:func:`reflectorcli.geometry.
   visibility.occlude`) over every road segment: CPU seconds (best of ``--repeats``), pieces in
   and out, and the share of visible length reflectors take from each other.
2. Per map, the fewest reflectors visible ahead / in all over all roads, as ``check`` reports.
3. The simulator's lidar along an aisle of paper-1m: microseconds per scan with and without
   rule 5 (CPU, best of ``--repeats``).

Run: .venv/bin/python benchmarks/bench_visibility.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    reps = max(1, args.repeats)

    from reflectorcli.coverage import check_coverage
    from reflectorcli.coverage import intervals as cov
    from reflectorcli.geometry.sight import convex_parts
    from reflectorcli.geometry.visibility import LidarRule, Reflectors, occlude
    from reflectorcli.model.topology import load_map
    from reflectorcli.planning.placement import generate_layout
    from reflectorcli.sim.sensors import Lidar, Pool

    print(f"machine load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    topo = load_map(ROOT / "maps" / "distribution-centre.yaml")
    lay = generate_layout(topo)
    segs = cov._segments(topo)
    xy = np.asarray(lay.xy, dtype=float)
    lid = topo.lidar
    vis = cov._visibility(xy, segs, convex_parts([o.polygon for o in topo.obstacles]), lid.mount_x, lid.min_range,
                          cov.max_visible_range(lid, lay.diameter), lambda stage, frac: None)
    refl = Reflectors.cylinders(xy, lay.diameter)
    rule = LidarRule.from_lidar(lid)
    best = float("inf")
    for _ in range(reps):
        t = time.process_time()
        p, a, b = occlude(segs.a, segs.u, vis.seg, vis.refl, vis.t0, vis.t1, refl, rule)
        best = min(best, time.process_time() - t)
    before, after = float((vis.t1 - vis.t0).sum()), float((b - a).sum())
    print(f"occlusion on {topo.name}: {best:.3f} s CPU, {len(vis.seg):,} pieces -> {len(p):,}, "
          f"{100 * (1 - after / before):.0f} % of the visible length hidden by nearer reflectors")

    for path in sorted((ROOT / "maps").glob("*.yaml")):
        t = load_map(path)
        res = check_coverage(t, generate_layout(t))
        print(f"{path.stem:22s} fewest ahead {min(min(r.min_ahead) for r in res.roads):3d}, "
              f"in all {min(min(r.min_total) for r in res.roads):3d}, gaps {len(res.gaps)}")

    t = load_map(ROOT / "maps" / "paper-1m.yaml")
    lay = generate_layout(t)
    lid = t.lidar
    lidar = Lidar(lay.xy, diameter=lay.diameter, obstacles=[o.polygon for o in t.obstacles], max_range=lid.max_range,
                  min_range=lid.min_range, resolution=lid.resolution, range_noise=lid.range_noise,
                  bearing_noise=lid.bearing_noise, rule=LidarRule.from_lidar(lid))
    noise, uni = Pool(np.random.default_rng(1)), Pool(np.random.default_rng(2), "uniform")
    xs = np.linspace(1.0, 29.0, 2000)
    for x in xs:  # build the caches
        lidar.scan(float(x), 3.0, 0.0, noise, uni)

    def per_scan() -> float:
        t0 = time.process_time()
        for x in xs:
            lidar.scan(float(x), 3.0, 0.0, noise, uni)
        return (time.process_time() - t0) / len(xs) * 1e6

    with_rule = min(per_scan() for _ in range(reps))
    none = np.zeros(0, dtype=np.int64)
    lidar._pairs = lambda cell, x, y: (none, none)  # type: ignore[method-assign]  # no pair may meet: rule 5 off
    without = min(per_scan() for _ in range(reps))
    print(f"simulated lidar along aisle y=3 of paper-1m: {with_rule:.0f} us per scan with rule 5, "
          f"{without:.0f} us without (CPU)")


if __name__ == "__main__":
    main()
