"""optimize (issue 14): per example map, reflectors used against the paper rule, the gap to the
lower bound, the wall time, and a mission on the optimized layout against the dense one.

Per map in maps/*.yaml, ``reflectorcli optimize MAP -o OUT --json`` as a subprocess (wall time
from start to exit), then ``check --layout OUT`` on the result. Targets (issue 14): at most 50 %
of the paper rule (goal 30 %), within 20 % of the bound, distribution-centre in 120 s or less.
Then missions/pick-run.yaml twice: as it is (the paper rule's dense layout) and with
``layout:`` set to the optimized paper-1m layout; tracking and fix figures side by side.

Run: .venv/bin/python benchmarks/bench_optimize.py [--maps NAME ...] [--time-limit-s T]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-c", "from reflectorcli.cli import main; main()"]


def _run(*args: str) -> tuple[int, dict, float]:
    t0 = time.perf_counter()
    proc = subprocess.run([*CLI, *args], capture_output=True, cwd=ROOT, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        sys.exit(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return proc.returncode, json.loads(proc.stdout), wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", help="map names (default: every maps/*.yaml)")
    ap.add_argument("--time-limit-s", type=float, default=None)
    args = ap.parse_args()
    maps = sorted((ROOT / "maps").glob("*.yaml"))
    if args.maps:
        maps = [m for m in maps if m.stem in args.maps]
    tmp = Path(tempfile.mkdtemp(prefix="bench-opt-"))
    print(f"load: {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores")
    print(f"{'map':22} {'used':>6} {'paper':>6} {'share':>7} {'bound':>6} {'gap':>6} {'wall s':>7} {'check':>6}")
    ok = True
    opt_paper = None
    for m in maps:
        out = tmp / f"{m.stem}.opt.layout.yaml"
        extra = ["--time-limit-s", str(args.time_limit_s)] if args.time_limit_s else []
        rc, d, wall = _run("optimize", str(m), "-o", str(out), "--json", *extra)
        crc, _, _ = _run("check", str(m), "--layout", str(out), "--json")
        share = d["reflectors"] / d["paper_rule"]
        gap = (d["reflectors"] - d["lower_bound"]) / d["lower_bound"] if d["lower_bound"] else 0.0
        print(f"{m.stem:22} {d['reflectors']:6d} {d['paper_rule']:6d} {100 * share:6.1f}% {d['lower_bound'] or 0:6d} "
              f"{100 * gap:5.1f}% {wall:7.1f} {'pass' if crc == 0 else 'FAIL':>6}"
              + (" (time limit)" if d.get("time_limited") else ""))
        ok &= crc == 0 and share <= 0.5 and gap <= 0.2
        if m.stem == "distribution-centre":
            ok &= wall <= 120
        if m.stem == "paper-1m":
            opt_paper = out
    if opt_paper is not None:
        mission = yaml.safe_load((ROOT / "missions" / "pick-run.yaml").read_text())
        mission["map"] = str(ROOT / "maps" / "paper-1m.yaml")
        dense = tmp / "pick-run-dense.yaml"
        dense.write_text(yaml.safe_dump(mission, sort_keys=False))
        mission["layout"] = str(opt_paper)
        sparse = tmp / "pick-run-opt.yaml"
        sparse.write_text(yaml.safe_dump(mission, sort_keys=False))
        print("\npick-run on paper-1m:      dense (paper rule)   optimized")
        res = [_run("run", str(p), "--json")[1] for p in (dense, sparse)]
        rows = [("reached goal on road", lambda r: f"{r['reached_goal'] and r['on_road']}"),
                ("cross-track RMS mm", lambda r: f"{1000 * r['tracking']['cross_track_rms_m']:.1f}"),
                ("cross-track max mm", lambda r: f"{1000 * r['tracking']['cross_track_max_m']:.1f}"),
                ("position RMS mm", lambda r: f"{1000 * r['localization']['position_rms_m']:.1f}"),
                ("fixes / scans", lambda r: f"{r['localization']['fixes']} / {r['localization'].get('scans', '-')}"),
                ("paper fix RMS mm", lambda r: (f"{1000 * r['localization']['paper_fix']['rms_m']:.1f}"
                                                if r['localization'].get('paper_fix') else "-")),
                ("mismatch events", lambda r: f"{r['localization']['mismatch_events']}")]
        for label, f in rows:
            print(f"  {label:24} {f(res[0]):>18} {f(res[1]):>11}")
    print(f"load: {os.getloadavg()[0]:.2f} (1 min)")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
