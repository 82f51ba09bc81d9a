"""Batch and tuning figures: speed-up of the process pool, the Dask path's identical statistics,
and how much the tuner improves a mission with deliberately poor gains on held-out seeds.

Run: .venv/bin/python benchmarks/bench_batch.py [--runs N] [--repeats R] [--no-dask] [--no-tune]

Timings are wall-clock medians of ``--repeats`` batches, each including the start of its
workers (what a user waits for). The machine may be shared: compare the two worker counts
from the same invocation only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from reflectorcli.batch import (
    DaskExecutor,
    PoolExecutor,
    SerialExecutor,
    default_workers,
    plan_runs,
    randomize_spec,
    run_batch,
)
from reflectorcli.sim import load_mission

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "missions" / "tune-poor-gains.yaml"


def _stable(stats: dict) -> dict:
    return {k: v for k, v in stats.items() if k != "wall_time_s"}


def time_batch(mission, tasks, workers: int, repeats: int) -> tuple[float, dict]:
    times, stats = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        executor = SerialExecutor() if workers == 1 else PoolExecutor(workers)
        with executor:
            res = run_batch(mission, tasks, executor=executor)
        times.append(time.perf_counter() - t0)
        s = _stable(res.stats())
        assert stats is None or s == stats, "statistics changed between repeats"
        stats = s
    return statistics.median(times), stats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=24)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster comparison")
    ap.add_argument("--no-tune", action="store_true", help="skip the tuning figure")
    args = ap.parse_args()

    mission = load_mission(MISSION)
    tasks = plan_runs(mission.seed, args.runs, ranges=randomize_spec(mission))
    print(f"mission {mission.name}: {args.runs} runs per batch, median of {args.repeats}; "
          f"{default_workers()} cores visible, load average {os.getloadavg()[0]:.2f}")
    t1, s1 = time_batch(mission, tasks, 1, args.repeats)
    t2, s2 = time_batch(mission, tasks, 2, args.repeats)
    print(f"{'workers':>8} {'wall s':>8} {'runs/s':>8}")
    for w, t in ((1, t1), (2, t2)):
        print(f"{w:>8} {t:>8.2f} {args.runs / t:>8.2f}")
    print(f"speed-up 2 workers vs 1: {t1 / t2:.2f}x   statistics identical: {s1 == s2}")
    print(f"cross-track RMS p50/p95/max: {s1['cross_track_rms_m']}")

    if not args.no_dask:
        from dask.distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=40) as cluster:
            with DaskExecutor(cluster.scheduler_address) as ex:
                t0 = time.perf_counter()
                res = run_batch(mission, tasks, executor=ex)  # includes the workers' warm-up
                td = time.perf_counter() - t0
        sd = _stable(res.stats())
        print(f"dask LocalCluster (2 worker processes): {td:.2f} s, statistics identical to the local pool: {sd == s1}")

    if not args.no_tune:
        from reflectorcli.tuning import tune

        with PoolExecutor(2) as pool:
            t0 = time.perf_counter()
            result = tune(mission, executor=pool)
            tt = time.perf_counter() - t0
        b, a = result.before, result.after
        print(f"tune {mission.name}: {len(result.steps)} steps, {result.runs} runs, {tt:.1f} s on 2 workers")
        print(f"  mission's gains kp={result.start.kp:g} ki={result.start.ki:g} kd={result.start.kd:g}: "
              f"cross-track RMS {b.cross_track_rms_m * 1000:.2f} mm on held-out seeds {list(result.check_seeds)}")
        print(f"  tuned gains     kp={result.gains.kp:g} ki={result.gains.ki:g} kd={result.gains.kd:g}: "
              f"cross-track RMS {a.cross_track_rms_m * 1000:.2f} mm  -> {result.improvement * 100:.1f} % lower")


if __name__ == "__main__":
    main()
