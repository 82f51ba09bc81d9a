"""Start-up cost of the command line: whole-process times and where the import time goes.

Each command runs as a fresh process (``reflectorcli`` of this venv), so the figures include the
interpreter, every import and the work itself. The reference is ``python -c "import numpy"`` in the
same venv, timed in the same rounds (interleaved with the commands, so a busy machine slows both
alike): the ratio to it is the figure to compare across machines. Targets on a quiet machine:
layout 0.25 s, run 0.45 s, check 0.4 s (about 2.5x, 4.5x and 4x ``import numpy``).

CPU time (user + system, from the child's rusage) is printed beside the wall time: it suffers
less from a loaded machine than the wall clock does.

Then ``python -X importtime`` of each command lists the imports that cost most (cumulative
microseconds, the top-level packages only), and whether a command imports a package it does not
use (scipy.spatial, numba, matplotlib, dask, ezdxf, rosbags: each on its own path only).

Last, the simulator's first run in a process against a warm one (``pick-run``, fresh processes,
median): where the first run's extra time goes, numba's loading of the compiled kernels from its
cache (calls, seconds) and, inside it, the one-time set-up of numba's typing and target contexts
that the first cached kernel of a process triggers.

Run: .venv/bin/python benchmarks/bench_startup.py [--repeats N] [--top K] [--no-importtime] [--no-first-run]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
CLI = str(BIN / "reflectorcli") if (BIN / "reflectorcli").exists() else None

#: (label, arguments of reflectorcli, target in s on a quiet machine, target as a multiple of import numpy)
COMMANDS: list[tuple[str, list[str], float | None, float | None]] = [
    ("layout", ["layout", "maps/paper-1m.yaml", "--json"], 0.25, 2.5),
    ("run", ["run", "missions/pick-run.yaml", "--json"], 0.45, 4.5),
    ("check", ["check", "maps/paper-1m.yaml", "--json"], 0.40, 4.0),
    ("--help", ["--help"], None, None),
]
NUMPY = ("import numpy", [sys.executable, "-c", "import numpy"])
#: packages each command must not import (their own paths only)
HEAVY = ("scipy.spatial", "scipy.optimize", "numba", "matplotlib", "dask", "ezdxf", "rosbags")

#: one fresh process: the first simulation of pick-run against a warm one, numba's cache loading
FIRST_RUN = r"""
import json, sys, time
t0 = time.perf_counter()
import numba.core.base as base, numba.core.caching as caching
from reflectorcli.sim import load_mission
from reflectorcli.sim.runner import simulate
spent = {"load": 0.0, "loads": 0, "refresh": 0.0}
_load, _refresh = caching.Cache.load_overload, base.BaseContext.refresh
def load(self, *a, **k):
    t = time.perf_counter()
    try:
        return _load(self, *a, **k)
    finally:
        spent["load"] += time.perf_counter() - t
        spent["loads"] += 1
def refresh(self, *a, **k):
    t = time.perf_counter()
    try:
        return _refresh(self, *a, **k)
    finally:
        spent["refresh"] += time.perf_counter() - t
caching.Cache.load_overload, base.BaseContext.refresh = load, refresh
t1 = time.perf_counter()
m = load_mission("missions/pick-run.yaml")
t2 = time.perf_counter()
simulate(m)
t3 = time.perf_counter()
first_load, first_refresh, loads = spent["load"], spent["refresh"], spent["loads"]
simulate(m)
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "mission": t2 - t1, "first": t3 - t2, "warm": t4 - t3, "cache_load": first_load,
                  "loads": loads, "refresh": first_refresh}))
"""


def _argv(args: list[str]) -> list[str]:
    # the console script when installed, else the module (same code, one interpreter start)
    return [CLI, *args] if CLI else [sys.executable, "-c", "from reflectorcli.cli import main; main()", *args]


def _once(argv: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system) of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def whole_process(repeats: int) -> dict[str, list[tuple[float, float]]]:
    """(wall, cpu) per label; one warm-up round (file cache), then ``repeats`` interleaved rounds."""
    jobs = [(NUMPY[0], NUMPY[1])] + [(label, _argv(args)) for label, args, _, _ in COMMANDS]
    for _, argv in jobs:
        _once(argv)
    times: dict[str, list[tuple[float, float]]] = {label: [] for label, _ in jobs}
    for _ in range(repeats):
        for label, argv in jobs:
            times[label].append(_once(argv))
    return times


def importtime(args: list[str], top: int) -> tuple[list[tuple[int, int, str]], list[tuple[str, int]]]:
    """``(cumulative us, self us, module)`` of the costliest top-level imports of one command, and
    the :data:`HEAVY` packages it imported (name, cumulative us)."""
    if CLI:
        argv = [sys.executable, "-X", "importtime", CLI, *args]
    else:
        argv = [sys.executable, "-X", "importtime", "-c", "from reflectorcli.cli import main; main()", *args]
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=False)
    rows = []
    heavy: list[tuple[str, int]] = []
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line or "self [us]" in line:
            continue
        _, self_us, cum_us, name = (p.strip(" ") for p in line.replace("import time:", "|").split("|"))
        depth = (len(name) - len(name.lstrip(" "))) // 2
        name = name.strip()
        if name in HEAVY:
            heavy.append((name, int(cum_us)))
        # top-level packages (numpy, scipy.spatial, reflectorcli.sim, ...): the first two levels
        if depth <= 1:
            rows.append((int(cum_us), int(self_us), name))
    rows.sort(reverse=True)
    return rows[:top], heavy


def first_run(repeats: int) -> None:
    """The simulator's first run in a process against a warm one (fresh processes, median)."""
    import json

    rows = []
    for _ in range(repeats):
        proc = subprocess.run([sys.executable, "-c", FIRST_RUN], cwd=ROOT, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            print("first run: failed:", proc.stderr.strip().splitlines()[-1:] or "")
            return
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))

    def med(key: str) -> float:
        return statistics.median(r[key] for r in rows)

    first, warm = med("first"), med("warm")
    print(f"\nsimulator, pick-run, median of {repeats} fresh processes: first run {first:.3f} s, warm run "
          f"{warm:.3f} s, first / warm {first / warm:.2f} (target <= 1.5)")
    print(f"  of the first run: numba's cache loading {med('cache_load'):.3f} s over {int(med('loads'))} kernels, of "
          f"which {med('refresh'):.3f} s numba's one-time context set-up; the rest "
          f"{first - med('cache_load'):.3f} s (warm {warm:.3f} s)")
    print(f"  before it: imports {med('import'):.3f} s, loading the mission {med('mission'):.3f} s")


def _load() -> str:
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:
        return "load n/a"
    return f"load {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cpus"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7, help="rounds of every command (median reported)")
    ap.add_argument("--top", type=int, default=8, help="imports listed per command")
    ap.add_argument("--no-importtime", action="store_true", help="skip the -X importtime listing")
    ap.add_argument("--no-first-run", action="store_true", help="skip the simulator's first-run figure")
    args = ap.parse_args()

    print(f"whole process, median of {args.repeats} (min in brackets); {_load()} before")
    times = whole_process(args.repeats)

    def med(label: str, k: int) -> float:
        return statistics.median(t[k] for t in times[label])

    ref, ref_cpu = med(NUMPY[0], 0), med(NUMPY[0], 1)
    print(f"{'command':<48} {'wall s':>7} {'min s':>6} {'x numpy':>7} {'cpu s':>6} {'x numpy':>7}  target (quiet)")
    rows = [('python -c "import numpy"', NUMPY[0], None, None)]
    rows += [("reflectorcli " + " ".join(cmd), label, ts, tx) for label, cmd, ts, tx in COMMANDS]
    for text, label, target_s, target_x in rows:
        wall, cpu = med(label, 0), med(label, 1)
        goal = f"{target_s:.2f} s, {target_x:.1f}x" if target_s is not None else ""
        print(f"{text:<48} {wall:>7.3f} {min(t[0] for t in times[label]):>6.3f} {wall / ref:>7.2f} "
              f"{cpu:>6.3f} {cpu / ref_cpu:>7.2f}  {goal}")
    print(_load() + " after")
    if shutil.which("hyperfine"):
        print("(hyperfine is installed: e.g. hyperfine -w 2 'reflectorcli layout maps/paper-1m.yaml --json')")
    if not args.no_importtime:
        for label, cmd, _, _ in COMMANDS:
            rows, heavy = importtime(cmd, args.top)
            print(f"\n-X importtime: reflectorcli {' '.join(cmd)}  (cumulative ms, self ms, module)")
            for cum, own, name in rows:
                print(f"  {cum / 1e3:8.1f} {own / 1e3:8.1f}  {name}")
            print("  imports of", ", ".join(HEAVY) + ":", ", ".join(f"{n} {us / 1e3:.0f} ms" for n, us in heavy) or "none")
    if not args.no_first_run:
        first_run(max(3, args.repeats // 2))


if __name__ == "__main__":
    main()
