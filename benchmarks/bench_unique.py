"""The uniqueness proof and ``optimize --unique`` (issue 25 part B): figures for the note.

Per example map (paper-1m, fine-0.5m, distribution-centre, nav350-aisles, front-270):

1. ``check MAP --json`` as a subprocess: the share of road poses with a look-alike under the
   paper rule (``unique.share``), and, for the distribution centre, the whole process's wall time
   (goal: 5 s or less; median of ``--repeats`` runs);
2. ``optimize MAP --unique --json -o out/unique/<map>.layout.yaml``: reflectors with and without
   the requirement, as a share of the paper rule (goal on paper-1m: 0 % ambiguous at 25 % or
   less), wall time; then ``check MAP --layout OUT --require-unique`` on the result (it must pass).
   The layouts stay in out/unique/ for the global-localization benchmark.

Run: /work/main/.venv/bin/python benchmarks/bench_unique.py [--maps NAME ...] [--skip-optimize NAME ...]
     [--time-limit-s T] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-c", "from reflectorcli.cli import main; main()"]
MAPS = ["paper-1m", "fine-0.5m", "distribution-centre", "nav350-aisles", "front-270"]
#: CPU seconds (user + sys) of every command run, in order
CPU_S: list[float] = []


def _run(*args: str) -> tuple[int, dict, float, str]:
    """Exit code, JSON, wall time and stderr of one command; its CPU time (user + sys) goes to CPU_S."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([*CLI, *args], capture_output=True, cwd=ROOT, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU_S.append((r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
    if proc.returncode not in (0, 1):
        sys.exit(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return proc.returncode, json.loads(proc.stdout), wall, proc.stderr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", default=MAPS, help="map names (default: the five of the issue)")
    ap.add_argument("--skip-optimize", nargs="*", default=[], help="maps to check only (no optimize --unique)")
    ap.add_argument("--time-limit-s", type=float, default=None, help="optimize's --time-limit-s")
    ap.add_argument("--repeats", type=int, default=3, help="runs of the distribution centre's check (median)")
    args = ap.parse_args()
    out_dir = ROOT / "out" / "unique"
    out_dir.mkdir(parents=True, exist_ok=True)
    print(f"load: {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores")
    print("\n1. check under the paper rule (poses every 0.25 m, both headings, tolerance 0.05 m)")
    print(f"{'map':22} {'reflectors':>10} {'poses':>7} {'ambiguous':>10} {'stretches':>9} {'wall s':>7} {'cpu s':>6}")
    for name in args.maps:
        m = ROOT / "maps" / f"{name}.yaml"
        walls, cpus = [], []
        runs = args.repeats if name == "distribution-centre" else 1
        for _ in range(runs):
            _, d, wall, _ = _run("check", str(m), "--json")
            walls.append(wall)
            cpus.append(CPU_S[-1])
        u = d["unique"]
        print(f"{name:22} {d['reflectors']:10d} {u['poses']:7d} {100 * u['share']:9.1f}% {len(u['stretches']):9d} "
              f"{statistics.median(walls):7.2f} {statistics.median(cpus):6.2f}"
              + (f"  (medians of {runs}; wall {', '.join(f'{w:.2f}' for w in walls)}; goal <= 5 s whole process)"
                 if runs > 1 else ""))
    print("\n2. optimize --unique, then check --layout OUT --require-unique")
    print(f"{'map':22} {'unique':>7} {'without':>8} {'paper':>6} {'share':>7} {'w/o share':>9} {'ambig.':>7} "
          f"{'wall s':>7} {'check':>6}")
    for name in args.maps:
        if name in args.skip_optimize:
            print(f"{name:22} (skipped)")
            continue
        m = ROOT / "maps" / f"{name}.yaml"
        out = out_dir / f"{name}.layout.yaml"
        extra = ["--time-limit-s", str(args.time_limit_s)] if args.time_limit_s else []
        rc, d, wall, err = _run("optimize", str(m), "--unique", "--json", "-o", str(out), *extra)
        crc, c, _, _ = _run("check", str(m), "--layout", str(out), "--require-unique", "--json")
        paper = d["paper_rule"]
        wo = d.get("reflectors_without_unique")
        print(f"{name:22} {d['reflectors']:7d} {wo if wo is not None else '-':>8} {paper:6d} "
              f"{100 * d['reflectors'] / paper:6.1f}% "
              + (f"{100 * wo / paper:8.1f}% " if wo is not None else f"{'-':>9} ")
              + f"{100 * c['unique']['share']:6.1f}% {wall:7.1f} {'pass' if crc == 0 else 'FAIL':>6}"
              + ("  (time limited)" if d.get("time_limited") else ""))
        for line in err.splitlines():
            if "not unique" in line or "uncovered" in line or "time limit" in line:
                print(f"{'':22} {line.strip()}")
    print(f"\nlayouts: {out_dir}")


if __name__ == "__main__":
    main()
