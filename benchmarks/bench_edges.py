"""Rule 5's edges and the fixes (issue 12, item 2): what biased returns do, and what the edge guard does.

A real lidar returns a biased centre for a reflector a nearer one partly hides and one merged
echo for two within a beam footprint; the simulator's lidar does both. Per case, over several
seeds, with the AGV's edge guard off and on (``localization.edge_guard``): biased returns per
scan, the share of fixes that used one, fixes outside their own 3-sigma ellipse against the truth
(an honest fix has 0.3 % there), the fix RMS and worst fix error against the truth, scans without
a fix, and the cross-track RMS. Then the full localizer's edge filter on the lidar's own scans:
the share of biased detections it catches and of clean ones it takes with them.

Cases: the example missions; pick-run on paper-1m's optimized layout (sparse: the nearest
reflectors are the ones that hide each other); a drive on nav350-aisles (70 m range, 20 mm + 5
mrad footprint: merged echoes).

    .venv/bin/python benchmarks/bench_edges.py [--seeds 4]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from reflectorcli.sim import load_mission, simulate  # noqa: E402
from reflectorcli.sim.runner import sim_parts  # noqa: E402
from reflectorcli.sim.sensors import Pool  # noqa: E402


def filter_quality(mission, every: int = 25) -> tuple[int, int, int, int]:
    """The full localizer's edge filter on the lidar's scans along the run's own track (every
    ``every``-th step): biased detections it catches and misses, clean ones it takes and keeps."""
    import numpy as np

    r = simulate(mission, record_trace=True)
    parts = sim_parts(mission)
    tr, loc = r.trace, parts.localizer
    noise, uni = Pool(np.random.default_rng(0)), Pool(np.random.default_rng(1), "uniform")
    caught = missed = taken = kept = 0
    for i in range(0, len(tr), every):
        sc = parts.lidar.scan(float(tr["x_m"][i]), float(tr["y_m"][i]), float(tr["heading_rad"][i]), noise, uni)
        if sc.clean is None or len(sc.ranges) < 2:
            continue
        e = loc._edges(sc.ranges[None, :], sc.bearings[None, :], np.ones((1, len(sc.ranges)), bool))[0]
        bad = ~sc.clean & (sc.truth >= 0)
        caught += int((e & bad).sum())
        missed += int((~e & bad).sum())
        taken += int((e & ~bad).sum())
        kept += int((~e & ~bad).sum())
    return caught, missed, taken, kept


def _optimized_paper_mission(tmp: Path) -> Path:
    out = tmp / "paper-1m.opt.layout.yaml"
    subprocess.run([str(ROOT / ".venv" / "bin" / "reflectorcli"), "optimize", str(ROOT / "maps" / "paper-1m.yaml"),
                    "-o", str(out), "--json"], check=True, stdout=subprocess.DEVNULL)
    mission = yaml.safe_load((ROOT / "missions" / "pick-run.yaml").read_text())
    mission["name"] = "pick-run-optimized"
    mission["map"] = str(ROOT / "maps" / "paper-1m.yaml")
    mission["layout"] = str(out)
    path = tmp / "pick-run-optimized.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path


def _nav350_mission(tmp: Path) -> Path:
    mission = yaml.safe_load((ROOT / "missions" / "pick-run.yaml").read_text())
    mission.update(name="nav350-round", map=str(ROOT / "maps" / "nav350-aisles.yaml"),
                   start={"case": "charger", "node": "CHG1"}, goals=["P1", "P2", "CHG1"])
    path = tmp / "nav350-round.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-edges-"))
    files = sorted(p for p in (ROOT / "missions").glob("*.yaml") if not p.stem.startswith("tune-"))
    files += [_optimized_paper_mission(tmp), _nav350_mission(tmp)]
    print(f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {args.seeds} seeds per case")
    print(f"{'mission':<20} {'guard':<5} {'biased/scan':>11} {'fixes using':>11} {'outside 3s':>10} "
          f"{'fix RMS mm':>10} {'worst mm':>8} {'no fix':>7} {'XT RMS mm':>9} {'goals':>6}")
    for f in files:
        base = load_mission(f)
        for guard in (False, True):
            mission = base.with_overrides({"localization.edge_guard": guard})
            seen = scans = fixes = using = outl = nofix = reached = 0
            err2, xt2, worst = 0.0, 0.0, 0.0
            for k in range(args.seeds):
                r = simulate(mission, seed=mission.spec.seed + k)
                s = r.summary()
                loc = s["localization"]
                seen += loc["edge_returns"]["seen"]
                using += loc["edge_returns"]["fixes_using"]
                outl += loc["fix_outliers"]
                scans += loc["scans"]
                fixes += loc["fixes"]
                nofix += loc["no_fix"]
                err2 += (loc["fix_rms_m"] or 0.0) ** 2 * loc["fixes"]
                xt2 += s["tracking"]["cross_track_rms_m"] ** 2
                reached += bool(s["reached_goal"] and s["on_road"])
                worst = max(worst, loc["fix_max_m"] or 0.0)
            fix_rms = math.sqrt(err2 / fixes) * 1e3 if fixes else math.nan
            print(f"{base.name:<20} {'on' if guard else 'off':<5} {seen / max(scans, 1):11.1f} "
                  f"{100 * using / max(fixes, 1):10.1f}% {100 * outl / max(fixes, 1):9.2f}% {fix_rms:10.2f} "
                  f"{worst * 1e3:8.1f} {100 * nofix / max(scans, 1):6.1f}% {1e3 * math.sqrt(xt2 / args.seeds):9.2f} "
                  f"{reached:>3}/{args.seeds}")
    print("\nthe full localizer's edge filter on the lidar's scans along each run (the simulator's fallback;"
          " off for locate unless --edge-filter)")
    print(f"{'mission':<20} {'biased caught':>13} {'clean taken':>11}")
    for f in files:
        c, m_, t, k = filter_quality(load_mission(f))
        print(f"{load_mission(f).name:<20} {100 * c / max(c + m_, 1):12.1f}% {100 * t / max(t + k, 1):10.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
