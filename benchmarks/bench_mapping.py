"""map-reflectors on a 114 m drive through paper-1m (issue 15: a 100 m drive maps in <= 30 s).

The world: σ 10 mm installation error, three reflectors moved by 10 cm, one missing, one
unexpected (tests/support/helpers_bags.py). Prints the drive's length, the bag's writing time, the
mapping time (whole in-process call: reading, extraction, association, adjustment, coverage)
and the RMS of the estimates against the world's truth, and whether exactly the moved, missing
and unexpected reflectors were flagged.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "support"))

from helpers_bags import MISSING, MOVED, perturbed_pick_run  # noqa: E402

from reflectorcli.mapping import map_reflectors  # noqa: E402
from reflectorcli.sim import load_mission  # noqa: E402
from reflectorcli.sim.recording import record_run  # noqa: E402
from reflectorcli.sim.world import mission_world  # noqa: E402


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        path = perturbed_pick_run(d, install_error_m=0.01)
        # a longer tour: charger, P1, P2, home, then the main road to its east end (114 m)
        text = path.read_text().replace("goals: [P1, P2, CHG1]", "goals: [P1, P2, CHG1, n_30_0]")
        path.write_text(text)
        mission = load_mission(path)
        t0 = time.perf_counter()
        result, bag = record_run(mission, d / "drive")
        t_bag = time.perf_counter() - t0
        t0 = time.perf_counter()
        stages: dict[str, float] = {}

        def progress(stage: str, fraction: float) -> None:
            stages.setdefault(stage.split(" from ")[0].split(" ")[0], time.perf_counter() - t0)

        res = map_reflectors(bag, mission.layout, mission.topo.lidar,
                             obstacles=[o.polygon for o in mission.topo.obstacles], tolerance=0.05, progress=progress)
        t_map = time.perf_counter() - t0
        world = mission_world(mission)
        truth = dict(zip(world.ids, world.xy))
        est = [k for k in range(len(mission.layout)) if res.estimated[k] and mission.layout.ids[k] in truth]
        err = np.array([math.hypot(*(res.xy[k] - truth[mission.layout.ids[k]])) for k in est])
        rms = float(np.sqrt(np.mean(err ** 2)))
        exact = (sorted(res.out_of_tolerance) == sorted(MOVED) and res.missing == (MISSING,)
                 and len(res.unexpected_xy) == 1)
        print(f"drive {result.distance_m:.1f} m, {res.stats['scans']} scans ({res.stats['poses']} used, "
              f"{res.stats['observations']:,} detections); bag written in {t_bag:.1f} s")
        print(f"mapped in {t_map:.1f} s (target <= 30 s): {len(est)} reflectors, RMS against truth "
              f"{rms * 1000:.2f} mm, max {err.max() * 1000:.1f} mm (target RMS <= 3 mm); median std "
              f"{1000 * float(np.nanmedian(res.std)):.2f} mm")
        marks = sorted(stages.items(), key=lambda kv: kv[1])
        print("stages (s from the start):", ", ".join(f"{k} {v:.1f}" for k, v in marks))
        print(f"flags exactly the moved, missing and unexpected: {exact} "
              f"(out of tolerance {list(res.out_of_tolerance)}, missing {list(res.missing)}, "
              f"unexpected {len(res.unexpected_xy)})")
        return 0 if exact else 1


if __name__ == "__main__":
    sys.exit(main())
