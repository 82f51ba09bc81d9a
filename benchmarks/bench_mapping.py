"""map-reflectors on a 114 m drive through paper-1m (issue 15: a 100 m drive maps in <= 30 s), and
whether the uncertainties tell the truth (issue 22, item 5).

The world: σ 10 mm installation error, three reflectors moved by 10 cm, one missing, one
unexpected (tests/support/helpers_bags.py). Prints the drive's length, the bag's writing time, the
mapping time (whole in-process call: reading, extraction, association, adjustment, coverage)
and the RMS of the estimates against the world's truth, and whether exactly the moved, missing
and unexpected reflectors were flagged.

Calibration figures (RMS of error / stated std; ``std`` is the major semi-axis, so a calibrated
estimate gives 1 for a thin ellipse and sqrt(2) = 1.41 for a round one; target 0.7-1.5):

- ``map-reflectors``' ``std_m`` against the truth over the benchmark's reflectors; the same with
  the common frame shift removed (the frame is the plan's best fit: it is off by the mean
  installation error of the planned reflectors, which the stated std carries as one shift);
- ``locate`` fixes on the drive's own scans (the bag's beams, the same extraction, prior the true
  pose off by 5 cm and 0.5 deg): the fix's ``std_m`` against its error;
- ``check``'s CRLB (the Fisher bound from the lidar's stated noise, at the true pose, over the
  reflectors each fix used) against those fixes' errors: RMS error / RMS bound.

Run: .venv/bin/python benchmarks/bench_mapping.py [--locate-every 3]
"""

from __future__ import annotations

import argparse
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
from reflectorcli.io.bagwriter import write_bag  # noqa: E402
from reflectorcli.sim.recording import Recorder, bag_streams  # noqa: E402
from reflectorcli.sim.runner import simulate  # noqa: E402
from reflectorcli.sim.world import mission_world  # noqa: E402


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(v)))) if len(v) else math.nan


def laser_truth(rec: Recorder, mission: object) -> np.ndarray:
    """``(t, x, y, heading)`` of the lidar at every scan the bag holds (the renderer's poses)."""
    a = rec.arrays()
    lid = mission.topo.lidar  # type: ignore[attr-defined]
    k_scan = np.floor(a["t"] * float(lid.rate_hz) + 1e-9).astype(np.int64)
    first = np.flatnonzero(np.diff(np.concatenate([[-1], k_scan])) > 0)
    h = a["h"][first]
    mx = float(lid.mount_x)
    return np.column_stack([a["t"][first], a["x"][first] + mx * np.cos(h), a["y"][first] + mx * np.sin(h), h])


def locate_calibration(bag: Path, mission: object, truth: np.ndarray, every: int) -> None:
    """``locate`` on the drive's scans against the truth, and check's CRLB against the same fixes."""
    from reflectorcli.geometry.fisher import fisher_information
    from reflectorcli.io.lidarlog import read_bag
    from reflectorcli.localize.extract import choose_threshold, extract_reflectors
    from reflectorcli.localize.localizer import Localizer

    lay, lid = mission.layout, mission.topo.lidar  # type: ignore[attr-defined]
    frames = read_bag(bag)
    thr, _ = choose_threshold(frames)
    loc = Localizer.from_layout(lay, lid)
    rng = np.random.default_rng(22)
    z2, z2_tr, err2, bound2 = [], [], [], []
    n = n_ok = 0
    refused: dict[str, int] = {}
    for k in range(0, min(len(frames), len(truth)), every):
        f = frames[k]
        t = truth[k]
        det = extract_reflectors(f, radius=lay.diameter / 2.0, threshold=thr)
        use = det.hits >= 2
        prior = t[1:] + rng.normal(0.0, [0.05, 0.05, math.radians(0.5)])
        fix = loc.locate(prior, det.ranges[use], det.bearings[use])
        n += 1
        if not fix.ok or not np.all(np.isfinite(fix.cov)):
            refused[fix.reason or "no covariance"] = refused.get(fix.reason or "no covariance", 0) + 1
            continue
        n_ok += 1
        e2 = (fix.x - t[1]) ** 2 + (fix.y - t[2]) ** 2
        err2.append(e2)
        z2.append(e2 / fix.std_m ** 2)
        z2_tr.append(e2 / (fix.cov[0, 0] + fix.cov[1, 1]))
        used = np.unique(np.asarray(fix.used, dtype=np.int64))
        if len(used) >= 2:
            P = np.linalg.inv(fisher_information(t[1:], lay.xy[used], float(lid.range_noise), float(lid.bearing_noise)))
            bound2.append(P[0, 0] + P[1, 1])
    if refused:
        print("locate refused:", ", ".join(f"{v} x {k}" for k, v in sorted(refused.items(), key=lambda kv: -kv[1])))
    if not err2:
        return
    rms_err = math.sqrt(float(np.mean(err2)))
    print(f"locate on {n} of the drive's scans (every {every}th, {n_ok} fixed): RMS error {rms_err * 1000:.2f} mm; "
          f"RMS(err/std_m) {math.sqrt(float(np.mean(z2))):.2f}, RMS(err/sqrt(trace)) "
          f"{math.sqrt(float(np.mean(z2_tr))):.2f} (1 when calibrated)")
    print(f"check's CRLB (stated noise, true pose, the fix's reflectors): RMS {math.sqrt(float(np.mean(bound2))) * 1000:.2f} mm; "
          f"RMS error / CRLB {rms_err / math.sqrt(float(np.mean(bound2))):.2f} (1 when the stated noise is the real one)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--locate-every", type=int, default=3, help="locate every n-th scan of the drive")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        path = perturbed_pick_run(d, install_error_m=0.01)
        # a longer tour: charger, P1, P2, home, then the main road to its east end (114 m)
        text = path.read_text().replace("goals: [P1, P2, CHG1]", "goals: [P1, P2, CHG1, n_30_0]")
        path.write_text(text)
        mission = load_mission(path)
        t0 = time.perf_counter()
        rec = Recorder()
        result = simulate(mission, seed=mission.seed, tap=rec)
        bag = write_bag(d / "drive", bag_streams(mission, mission_world(mission), rec, seed=mission.seed))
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
        e = np.array([res.xy[k] - truth[mission.layout.ids[k]] for k in est])
        err = np.hypot(e[:, 0], e[:, 1])
        rms = _rms(err)
        std = res.std[est]
        shift = e.mean(axis=0)
        e0 = e - shift
        err0 = np.hypot(e0[:, 0], e0[:, 1])
        exact = (sorted(res.out_of_tolerance) == sorted(MOVED) and res.missing == (MISSING,)
                 and len(res.unexpected_xy) == 1)
        print(f"drive {result.distance_m:.1f} m, {res.stats['scans']} scans ({res.stats['poses']} used, "
              f"{res.stats['observations']:,} detections); bag written in {t_bag:.1f} s")
        print(f"mapped in {t_map:.1f} s (target <= 30 s): {len(est)} reflectors, RMS against truth "
              f"{rms * 1000:.2f} mm, max {err.max() * 1000:.1f} mm (target RMS <= 2.5 mm); median std "
              f"{1000 * float(np.nanmedian(res.std)):.2f} mm")
        print(f"std_m calibration: RMS(err/std) {_rms(err / std):.2f} (target 0.7-1.5); common frame shift "
              f"({shift[0] * 1000:.2f}, {shift[1] * 1000:.2f}) mm = the plan's mean installation error; without it "
              f"RMS {_rms(err0) * 1000:.2f} mm, RMS(err/std) {_rms(err0 / std):.2f}; range offset estimated "
              f"{res.stats.get('range_offset_m', math.nan) * 1000:.2f} mm")
        marks = sorted(stages.items(), key=lambda kv: kv[1])
        print("stages (s from the start):", ", ".join(f"{k} {v:.1f}" for k, v in marks))
        print(f"flags exactly the moved, missing and unexpected: {exact} "
              f"(out of tolerance {list(res.out_of_tolerance)}, missing {list(res.missing)}, "
              f"unexpected {len(res.unexpected_xy)})")
        locate_calibration(bag, mission, laser_truth(rec, mission), args.locate_every)
        return 0 if exact else 1


if __name__ == "__main__":
    sys.exit(main())
