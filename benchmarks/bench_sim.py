"""Real-time factor of the mission simulator on every example mission (median of 9 runs).

Prints, per mission and scheme (each example mission as it is and with issue 13's strong
mechanical error: 4 % wheel mismatch, 0.3 deg/m heading bias, compass and gyro biases): simulated seconds, wall seconds, the real-time factor
(simulated / wall), steps and scans, and the cost of the parts measured separately: the
calibration at the start node (a fixed cost per run: five full fixes), the lidar model and the
fix per scan (on the run's own poses), and what is left per step (the inlined step loop, the
per-scan decisions and control, scoring). The first run of a mission also builds the lidar's
visibility cells and loads the compiled kernels (numba's cache); it is reported apart ("cold").

Then the tracking figures issue 5 asks for, over several seeds with 1 % wheel-radius mismatch and
0.2 deg/m heading bias forced on every mission: goals reached on the road, the worst RMS offset on
straights (PID target <= 10 mm) and the largest offset (the limit scheme must stay on the road).
Missions named ``tune-*`` carry deliberately poor gains and are left out of that part.

Then issue 13's "done when" figures: on the examples as they are and with 2 % and 4 % wheel
mismatch, 0.5 deg compass bias and 0.3 deg/m heading bias (and a 0.05 deg/s gyro bias): the limit
scheme's worst |mean offset on straights| against its deadband + 10 mm, every goal within the
goal tolerance, PID's worst RMS on straights against 5 mm, and the final bias estimates against
the truth (within 20 %, or 0.01 deg/s and 0.05 deg).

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


#: issue 13's mechanical and sensor errors (plus a gyro bias, so that its estimate is measured)
ISSUE13_SETS = {
    "as file": {},
    "2 % mismatch": {"vehicle.wheel_radius_mismatch": 0.02, "sensors.compass_bias_deg": 0.5,
                     "vehicle.heading_bias_deg_per_m": 0.3, "sensors.gyro_bias_deg_s": 0.05},
    "4 % mismatch": {"vehicle.wheel_radius_mismatch": 0.04, "sensors.compass_bias_deg": 0.5,
                     "vehicle.heading_bias_deg_per_m": 0.3, "sensors.gyro_bias_deg_s": 0.05},
}


def _bias_ok(est: float | None, truth: float, floor: float) -> bool:
    return est is not None and abs(est - truth) <= max(0.2 * abs(truth), floor)


def issue13(files: list[Path], seeds: int) -> bool:
    """Issue 13's "done when" figures over ``seeds`` seeds per mission, error set and scheme: the
    limit scheme's mean offset on straights against its deadband + 10 mm, goals within tolerance,
    PID RMS on straights against 5 mm, final bias estimates against 20 % (or 0.01 deg/s, 0.05 deg)."""
    print(f"\nissue 13 over {seeds} seeds: |mean offset on straights| (limit <= deadband + 10 mm), straight RMS "
          f"(pid <= 5 mm), goals within tolerance, bias estimates within 20 % (or 0.01 deg/s, 0.05 deg)")
    print(f"{'mission':<18} {'errors':<13} {'scheme':<6} {'|mean| mm':>9} {'limit mm':>8} {'RMS mm':>7} "
          f"{'goals':>7} {'worst goal mm':>13} {'gyro b deg/s':>13} {'compass b deg':>13} {'scale':>7}  verdict")
    all_ok = True
    for f in files:
        base = load_mission(f)
        if base.name.startswith("tune-"):
            continue
        for label, over in ISSUE13_SETS.items():
            mission = base.with_overrides(over) if over else base
            ss = mission.spec.sensors
            for scheme in ("limit", "pid"):
                runs = [simulate(mission, seed=mission.spec.seed + i, scheme=scheme) for i in range(seeds)]
                sums = [r.summary() for r in runs]
                mean = max(abs(s["tracking"]["straight_mean_m"]) for s in sums) * 1e3
                rms = max(s["tracking"]["straight_rms_m"] for s in sums) * 1e3
                tol = mission.spec.sim.goal_tolerance_m
                legs = [leg for r in runs for leg in r.legs]
                goals_ok = sum(leg.reached for leg in legs)
                worst = max(leg.final_position_error_m for leg in legs) * 1e3
                est = [s.get("estimator") or {} for s in sums]
                gb = [e.get("gyro_bias_deg_s") for e in est]
                cb = [e.get("compass_bias_deg") for e in est]
                sc = [e.get("odometer_scale") for e in est]
                bias_ok = all(_bias_ok(g, ss.gyro_bias_deg_s, 0.01) and _bias_ok(c, ss.compass_bias_deg, 0.05)
                              for g, c in zip(gb, cb))
                deadband = mission.spec.control.limit.deadband_m * 1e3
                if scheme == "limit":
                    ok = mean <= deadband + 10.0 and goals_ok == len(legs) and worst <= tol * 1e3 and bias_ok
                else:
                    ok = rms <= 5.0 and goals_ok == len(legs) and worst <= tol * 1e3 and bias_ok
                all_ok &= ok

                def span(v: list[float | None]) -> str:
                    w = [x for x in v if x is not None]
                    return f"{min(w):.3f}..{max(w):.3f}" if w else "-"

                print(f"{mission.name:<18} {label:<13} {scheme:<6} {mean:9.1f} {deadband + 10:8.0f} {rms:7.1f} "
                      f"{goals_ok:>3}/{len(legs):<3} {worst:13.1f} {span(gb):>13} {span(cb):>13} "
                      f"{span(sc)[:13]:>7}  {'ok' if ok else 'NOT MET'}")
    print(f"issue 13 figures: {'all met' if all_ok else 'NOT all met'}")
    return all_ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*", type=Path)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--seeds", type=int, default=8, help="seeds per mission and scheme for the tracking figures")
    ap.add_argument("--issue13-seeds", type=int, default=4, help="seeds per mission, error set and scheme (issue 13)")
    ap.add_argument("--only-issue13", action="store_true", help="print issue 13's figures only")
    args = ap.parse_args()
    files = args.missions or sorted((ROOT / "missions").glob("*.yaml"))
    if args.only_issue13:
        issue13(files, args.issue13_seeds)
        return 0
    print(f"{'mission':<22} {'scheme':<6} {'sim s':>7} {'cold s':>7} {'wall s':>7} {'x real time':>11} {'x (cpu)':>8} "
          f"{'steps':>6} {'scans':>6} {'calib ms':>8} {'us/step':>8} {'lidar us/scan':>13} {'fix us/scan':>11}")
    worst = math.inf
    cases = []
    for f in files:
        base = load_mission(f)
        cases.append(base)
        if not base.name.startswith("tune-"):  # and with strong mechanical error (issue 12's second case)
            cases.append(base.with_overrides(ISSUE13_SETS["4 % mismatch"]))
    for k, mission in enumerate(cases):
        label = mission.name if k == 0 or cases[k - 1].name != mission.name else "  + 4 % mismatch"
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
            print(f"{label:<22} {scheme:<6} {res.sim_time_s:7.1f} {cold:7.3f} {wall:7.3f} {rtf:11.0f} "
                  f"{res.sim_time_s / cpu:8.0f} "
                  f"{res.steps:6d} {res.scans:6d} {ms_cal:8.2f} {per_step:8.1f} {us_scan:13.1f} {us_fix:11.1f}"
                  f"   {'ok' if res.ok else 'FAILED'}")
    print(f"\nslowest: {worst:.0f}x real time (target >= 1000x at dt 0.02 s with a 10-15 Hz lidar); "
          f"machine load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    tracking(files, args.seeds)
    issue13(files, args.issue13_seeds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
