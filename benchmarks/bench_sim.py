"""Real-time factor of the mission simulator on every example mission (median of 9 runs).

Prints, per mission and scheme: simulated seconds, wall seconds, the real-time factor
(simulated / wall), steps and scans, and the cost of the parts measured separately: the
calibration at the start node (a fixed cost per run: five full fixes), the lidar model and the
fix per scan (on the run's own poses), and what is left per step (the inlined step loop, the
per-scan decisions and control, scoring). The first run of a mission also builds the lidar's
visibility cells; it is reported apart ("cold"). Sub-cells of the visibility cache are sorted out
once the lidar has scanned in them a few times, so the first repeats of a mission can be a little
slower than the later ones (the median hides that).

Then the tracking figures issue 5 asks for, over several seeds with 1 % wheel-radius mismatch and
0.2 deg/m heading bias forced on every mission: goals reached on the road, the worst RMS offset on
straights (PID target <= 10 mm) and the largest offset (the limit scheme must stay on the road).
Missions named ``tune-*`` carry deliberately poor gains and are left out of that part.

    .venv/bin/python benchmarks/bench_sim.py [--repeats 9] [--seeds 8] [MISSION ...]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from reflectorcli.sim import load_mission, simulate  # noqa: E402
from reflectorcli.sim.estimator import TrackingLocalizer, calibrate, make_corner_localizer  # noqa: E402
from reflectorcli.sim.runner import sim_parts  # noqa: E402
from reflectorcli.sim.sensors import Pool  # noqa: E402


def parts_cost(mission, result) -> tuple[float, float]:
    """Microseconds per scan of the lidar model and of the fix, on the run's own lidar poses."""
    tr = result.trace
    parts = sim_parts(mission)
    mx = mission.topo.lidar.mount_x
    every = max(1, round(1.0 / (mission.topo.lidar.rate_hz * mission.spec.sim.dt_s)))
    idx = np.arange(0, len(tr), every)
    x, y, h = tr["x_m"][idx], tr["y_m"][idx], tr["heading_rad"][idx]
    lx, ly = x + mx * np.cos(h), y + mx * np.sin(h)
    noise, uni = Pool(np.random.default_rng(0)), Pool(np.random.default_rng(1), "uniform")
    t0 = time.perf_counter()
    scans = [parts.lidar.scan(float(a), float(b), float(c), noise, uni) for a, b, c in zip(lx, ly, h)]
    t_scan = (time.perf_counter() - t0) / len(idx)
    tracker = TrackingLocalizer(parts.localizer)
    t0 = time.perf_counter()
    for a, b, c, sc in zip(lx, ly, h, scans):
        tracker.locate((float(a), float(b), float(c)), sc.ranges, sc.bearings)
    t_fix = (time.perf_counter() - t0) / len(idx)
    return t_scan * 1e6, t_fix * 1e6


def calibration_cost(mission, repeats: int = 5) -> float:
    """Milliseconds of the start-node calibration (the runner's call, on the same scans)."""
    parts = sim_parts(mission)
    lid = mission.topo.lidar
    start = mission.topo.node(mission.spec.start.node)
    first = next((s for leg in mission.legs for s in leg.straights), None)
    h0 = math.radians(mission.spec.start.heading_deg) if mission.spec.start.heading_deg is not None else (
        first.heading if first is not None else 0.0)
    noise, uni = Pool(np.random.default_rng(0)), Pool(np.random.default_rng(1), "uniform")
    mx = lid.mount_x
    corners = mission.start_corners
    own = make_corner_localizer(parts.localizer, corners) if len(corners) >= 2 else None

    def take_scan():
        sc = parts.lidar.scan(start.x + mx * math.cos(h0), start.y + mx * math.sin(h0), h0, noise, uni)
        return sc.ranges, sc.bearings

    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        calibrate(parts.localizer, (start.x, start.y, h0), mx, take_scan, mission.spec.localization.calibration_scans,
                  corners=corners, corner_localizer=own)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def tracking(files: list[Path], seeds: int) -> None:
    """Reached-on-road counts and offsets over ``seeds`` seeds under the issue's mechanical errors."""
    errors = {"vehicle.wheel_radius_mismatch": 0.01, "vehicle.heading_bias_deg_per_m": 0.2}
    print(f"\ntracking over {seeds} seeds, wheel mismatch 1 %, heading bias 0.2 deg/m")
    print(f"{'mission':<22} {'scheme':<6} {'on road':>8} {'worst straight RMS mm':>22} {'max offset mm':>14}")
    worst_pid, all_on_road = 0.0, True
    for f in files:
        mission = load_mission(f)
        if mission.name.startswith("tune-"):
            continue
        mission = mission.with_overrides(errors)
        for scheme in ("limit", "pid"):
            runs = [simulate(mission, seed=mission.spec.seed + i, scheme=scheme).summary() for i in range(seeds)]
            ok = sum(r["reached_goal"] and r["on_road"] for r in runs)
            straight = max(r["tracking"]["straight_rms_m"] for r in runs) * 1e3
            peak = max(r["tracking"]["cross_track_max_m"] for r in runs) * 1e3
            all_on_road &= all(r["on_road"] for r in runs)
            if scheme == "pid":
                worst_pid = max(worst_pid, straight)
            print(f"{mission.name:<22} {scheme:<6} {ok:>4}/{seeds:<3} {straight:22.1f} {peak:14.1f}")
    print(f"PID worst straight RMS {worst_pid:.1f} mm (target <= 10 mm); limit and PID "
          f"{'always stayed on the road' if all_on_road else 'LEFT THE ROAD in some run'}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*", type=Path)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--seeds", type=int, default=8, help="seeds per mission and scheme for the tracking figures")
    args = ap.parse_args()
    files = args.missions or sorted((ROOT / "missions").glob("*.yaml"))
    print(f"{'mission':<22} {'scheme':<6} {'sim s':>7} {'cold s':>7} {'wall s':>7} {'x real time':>11} {'x (cpu)':>8} "
          f"{'steps':>6} {'scans':>6} {'calib ms':>8} {'us/step':>8} {'lidar us/scan':>13} {'fix us/scan':>11}")
    worst = math.inf
    for f in files:
        mission = load_mission(f)
        for scheme in ("limit", "pid"):
            t0 = time.perf_counter()
            res = simulate(mission, scheme=scheme)
            cold = time.perf_counter() - t0
            walls, cpus = [], []
            for _ in range(args.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                res = simulate(mission, scheme=scheme)
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
            wall = statistics.median(walls)
            cpu = statistics.median(cpus)
            rtf = res.sim_time_s / wall
            worst = min(worst, rtf)
            traced = simulate(mission, scheme=scheme, record_trace=True)
            us_scan, us_fix = parts_cost(mission, traced)
            ms_cal = calibration_cost(mission)
            per_step = (wall - ms_cal * 1e-3 - res.scans * (us_scan + us_fix) * 1e-6) / max(res.steps, 1) * 1e6
            print(f"{mission.name:<22} {scheme:<6} {res.sim_time_s:7.1f} {cold:7.3f} {wall:7.3f} {rtf:11.0f} "
                  f"{res.sim_time_s / cpu:8.0f} "
                  f"{res.steps:6d} {res.scans:6d} {ms_cal:8.2f} {per_step:8.1f} {us_scan:13.1f} {us_fix:11.1f}"
                  f"   {'ok' if res.ok else 'FAILED'}")
    print(f"\nslowest: {worst:.0f}x real time (target >= 1000x at dt 0.02 s with a 10-15 Hz lidar); "
          f"machine load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    tracking(files, args.seeds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
