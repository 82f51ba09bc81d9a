"""Missions on the sparse layout (README, "optimize"): pick-run on the dense paper-rule layout
and on the optimized paper-1m layout, through the command line as a user runs it.

Makes the optimized layout (``optimize maps/paper-1m.yaml -o``), runs ``missions/pick-run.yaml``
(seed 7) once as it is and once with ``layout:`` set to that layout (``run --json``), then a
batch of ``--runs`` runs on the optimized layout (``batch --json``), and prints the figures the
README quotes: goals reached on the road, cross-track RMS and max, the full fix's position RMS,
scans fixed, mismatch events, the paper's two-reflector fix RMS, and the batch's percentiles.

    .venv/bin/python benchmarks/bench_sparse_missions.py [--runs 4]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from collections.abc import Callable
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def cli(*args: str | Path) -> dict[str, Any]:
    proc = subprocess.run([sys.executable, "-c", "from reflectorcli.cli import main; main()", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"reflectorcli {' '.join(map(str, args))} exited {proc.returncode}:\n{proc.stderr}")
    out: dict[str, Any] = json.loads(proc.stdout) if proc.stdout.strip().startswith("{") else {}
    return out


def mm(v: float | None) -> str:
    return "–" if v is None else f"{1000 * v:.1f} mm"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4, help="runs of the batch on the optimized layout")
    args = ap.parse_args()
    mission = ROOT / "missions" / "pick-run.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        opt = Path(tmp) / "paper-1m.opt.layout.yaml"
        res = cli("optimize", ROOT / "maps" / "paper-1m.yaml", "-o", opt, "--json", "--quiet")
        sparse = Path(tmp) / "pick-run-sparse.yaml"
        text = mission.read_text(encoding="utf-8").replace("map: ../maps/paper-1m.yaml",
                                                            f"map: {(ROOT / 'maps' / 'paper-1m.yaml').as_posix()}\n"
                                                            f"layout: {opt.as_posix()}")
        sparse.write_text(text, encoding="utf-8")
        print(f"optimized paper-1m: {res.get('reflectors')} reflectors (paper rule {res.get('paper_rule')})")
        print("pick-run, seed 7                 dense (paper rule)   sparse (optimized)")
        runs = [cli("run", mission, "--seed", "7", "--json"), cli("run", sparse, "--seed", "7", "--json")]
        rows: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
            ("every goal reached on the road", lambda r: "yes" if r["reached_goal"] and r["on_road"] else "no"),
            ("cross-track RMS", lambda r: mm(r["tracking"]["cross_track_rms_m"])),
            ("cross-track max", lambda r: mm(r["tracking"]["cross_track_max_m"])),
            ("full fix position RMS", lambda r: mm(r["localization"]["fix_rms_m"])),
            ("scans fixed", lambda r: f"{r['localization']['fixes']:,} / {r['localization']['scans']:,}"),
            ("mismatch events", lambda r: str(r["localization"]["mismatch_events"])),
            ("paper's two-reflector fix RMS", lambda r: mm(r["localization"]["paper_fix"]["rms_m"])),
        ]
        for label, get in rows:
            print(f"  {label:<31}{get(runs[0]):<21}{get(runs[1])}")
        batch = cli("batch", sparse, "--runs", str(args.runs), "--json", "--quiet")
        print(f"batch of {batch['runs']} runs on the optimized layout: {batch['ok']} ok, cross-track RMS p95 "
              f"{mm(batch['cross_track_rms_m']['p95'])}, position RMS p95 {mm(batch['position_rms_m']['p95'])}")


if __name__ == "__main__":
    main()
