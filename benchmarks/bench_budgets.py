"""How fast and how small the refusals of issue 26 are: every input of the issue (the case table
``tests/support/issue26_cases.py``) run as a user runs it, one process each, with its exit code,
wall time and peak memory (RSS), against the issue's "under 2 s and under 500 MB".

Run: .venv/bin/python benchmarks/bench_budgets.py [--repeats R] [CASE ...]

The wall time includes the interpreter's start and the command's imports (about 1 s of it on a
quiet machine: ``bench_startup.py``); the median of ``--repeats`` runs is printed, with the load
average, since a busy shared machine stretches every figure.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "tests" / "support"), str(ROOT / "tests")]

import issue26_cases  # noqa: E402

_MEASURE = issue26_cases.MEASURE_SCRIPT


def run_case(name: str) -> tuple[int | str, float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        args, _codes, _text = issue26_cases.CASES[name](Path(tmp))
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, "-c", _MEASURE, *map(str, args)], capture_output=True, text=True,
                                  env=env, timeout=120, errors="replace")
        except subprocess.TimeoutExpired:
            return "timeout", 120.0, 0
        wall = time.perf_counter() - t0
        rss = int(proc.stderr.rsplit("maxrss_kb=", 1)[1].split()[0]) if "maxrss_kb=" in proc.stderr else 0
        return proc.returncode, wall, rss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("cases", nargs="*")
    a = ap.parse_args()
    names = a.cases or sorted(issue26_cases.CASES)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; median of {a.repeats} run(s)")
    print(f"{'case':32s} {'exit':>4s} {'wall s':>7s} {'peak MB':>8s}")
    walls, peaks = [], []
    for name in names:
        runs = [run_case(name) for _ in range(a.repeats)]
        wall = statistics.median(r[1] for r in runs)
        rss = max(r[2] for r in runs)
        walls.append(wall)
        peaks.append(rss)
        print(f"{name:32s} {runs[0][0]!s:>4s} {wall:7.2f} {rss / 1024:8.0f}", flush=True)
    print(f"{len(names)} cases: wall median {statistics.median(walls):.2f} s, max {max(walls):.2f} s; "
          f"peak RSS max {max(peaks) / 1024:.0f} MB")


if __name__ == "__main__":
    main()
