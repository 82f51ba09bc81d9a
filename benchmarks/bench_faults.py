"""Faults that lose the pose (issue 20): the figures for the note.

Prints

1. per example mission, a 0.3 m forward slip at mid-route: mismatch events, slow-downs, resets
   (recalibrations), lost events, relocalizations, wrong resets, and whether the goal was reached;
2. ``batch --study faults`` on ``pick-run`` (a forward slip of each level at a random place along
   the route, ``--runs`` per level): goal reached / safe stop / wrong reset / off road per level,
   with the paper rule's layout and with ``--layout`` (default: ``tests/sim/data/
   paper-1m-jitter.layout.yaml``, the paper rule with every reflector away from the charger
   jittered by up to 0.15 m, a layout without look-alikes; pass the output of ``optimize --unique``
   when it exists);
3. an announced kidnap on ``pick-run`` (after P1, to the node at (10, 6)) on both layouts;
4. a vest (reflective mover) crossing beside a reflector, a forklift blocking the view for about
   3 s, and a reflector knocked 0.3 m during the run, on ``pick-run``;
5. the simulator's real-time factor, warm, in-process, median of ``--repeats`` runs per example
   mission (as it is, and with the vest, the forklift and a slip). ``--only-speed`` prints this
   part alone, with nothing but the public API (``load_mission``, ``simulate``): the same script
   measures a checkout from before the split.

    .venv/bin/python benchmarks/bench_faults.py [--runs 10] [--repeats 5] [--layout L] [--only-speed]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from reflectorcli.sim import load_mission, simulate  # noqa: E402

MISSIONS = sorted((ROOT / "missions").glob("*.yaml"))
PICK = ROOT / "missions" / "pick-run.yaml"
JITTER = ROOT / "tests" / "sim" / "data" / "paper-1m-jitter.layout.yaml"


def slip_mid(m: Any, dx: float = 0.3) -> dict[str, Any]:
    return {"disturbance.slips": [{"at_m": round(0.5 * m.route_length, 3), "dx_m": dx, "dy_m": 0.0,
                                   "dheading_deg": 0.0, "at": None}]}


def line(name: str, s: dict[str, Any]) -> str:
    loc = s["localization"]
    st = s.get("stopped")
    return (f"{name:<22} mismatch {loc['mismatch_events']:>2}  slowdowns {loc['slowdowns']:>2}  resets "
            f"{loc['recalibrations']:>2}  lost {loc['lost_events']:>2}  reloc ok {loc['relocalizations']['ok']} "
            f"ambiguous {loc['relocalizations']['ambiguous']}  wrong resets {loc['wrong_resets']}  "
            f"wrong assoc {loc['wrong_associations']:>4}  goal {'yes' if s['reached_goal'] else 'no ':<3} "
            f"road {'yes' if s['on_road'] else 'no '}"
            + (f"  stopped: {st['reason']} ({len(st['alike'])} look-alikes)" if st else ""))


def part_slips() -> None:
    print("1. a 0.3 m forward slip at mid-route, per example mission")
    for path in MISSIONS:
        m = load_mission(path)
        r = simulate(m.with_overrides(slip_mid(m)))
        print("  " + line(m.name, r.summary()))


def study(mission: Any, runs: int, levels: tuple[float, ...]) -> list[dict[str, Any]]:
    from reflectorcli.studies.batch import plan_runs, simulate_task
    from reflectorcli.studies.faults import fault_level_sets, fault_rates

    sets, draws, _note = fault_level_sets(mission, levels)
    out = []
    for lv, fixed in zip(levels, sets):
        recs = [simulate_task(mission, t) for t in plan_runs(mission.seed, runs, ranges=draws, fixed=fixed)]
        out.append({"level": lv, **fault_rates(recs), "errors": sum(r.failed for r in recs)})
    return out


def part_study(runs: int, layout: Path) -> None:
    levels = (0.1, 0.3, 0.6, 1.0)
    base = load_mission(PICK)
    for name, m in (("paper rule", base), (f"layout {layout.name}", base.with_overrides({"layout": str(layout)}))):
        t0 = time.perf_counter()
        rows = study(m, runs, levels)
        print(f"2. batch --study faults on pick-run, {name}: {runs} runs per level ({time.perf_counter() - t0:.0f} s)")
        print("   slip m   reached  safe stop  wrong reset  off road  lost events  relocalized  raised")
        for r in rows:
            q = r["rates"]
            print(f"   {r['level']:>6g}   {100 * q['reached']:6.1f} %  {100 * q['safe_stop']:6.1f} %   "
                  f"{100 * q['wrong_reset']:6.1f} %   {100 * q['off_road']:6.1f} %  {r['lost_events']:>11}  "
                  f"{r['relocalizations_ok']:>11}  {r['errors']:>6}")


def part_kidnap(layout: Path) -> None:
    print("3. an announced kidnap on pick-run after P1, carried to the node at (10, 6) heading 90 deg")
    base = load_mission(PICK)
    kid = {"disturbance.kidnaps": [{"after_goal": 1, "to": [10.0, 6.0, 90.0], "announced": True}]}
    for name, m in (("paper rule", base), (layout.name, base.with_overrides({"layout": str(layout)}))):
        print("  " + line(name[:22], simulate(m.with_overrides(kid)).summary()))


def fault_cases(m: Any) -> dict[str, dict[str, Any]]:
    """The vest, the forklift and the knocked reflector on pick-run's first road (x = 0, north)."""
    ids = list(m.layout.ids)
    xy = m.layout.xy
    # the reflector nearest (0.5, 3.5): beside the first road
    k = min(range(len(ids)), key=lambda i: (xy[i, 0] - 0.5) ** 2 + (xy[i, 1] - 3.5) ** 2)
    vest = {"id": "vest", "path": [[1.2, 3.5], [0.55, 3.5], [1.2, 3.5]], "speed_mps": 0.5, "size_m": 0.3,
            "start_s": 0.0, "loop": True, "reflective": True}
    # a 3 m forklift crossing the road 2 m ahead at 1 m/s: in the laser's way about 3 s
    fork = {"id": "fork", "path": [[-3.0, 5.0], [3.0, 5.0]], "speed_mps": 1.0, "size_m": 3.0, "start_s": 3.0,
            "loop": False, "reflective": False}
    return {"vest beside " + ids[k]: {"disturbance.movers": [vest]},
            "forklift for ~3 s": {"disturbance.movers": [fork]},
            "knocked " + ids[k]: {"world.knocked": [{"id": ids[k], "at_s": 2.0, "dx_m": 0.3, "dy_m": 0.0}]}}


def part_world() -> None:
    print("4. people, forklifts and reflectors on pick-run")
    m = load_mission(PICK)
    base = simulate(m).summary()
    print("  " + line("no fault", base) + f"  fixes {base['localization']['fixes']}  false "
          f"{base['localization']['false_returns']}")
    for name, over in fault_cases(m).items():
        s = simulate(m.with_overrides(over)).summary()
        print("  " + line(name[:22], s) + f"  fixes {s['localization']['fixes']}  false "
              f"{s['localization']['false_returns']} (used {s['localization']['false_used']})")


def rtf(m: Any, repeats: int) -> tuple[float, float]:
    simulate(m)  # warm: cells, compiled kernels, localizers
    walls = []
    sim = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = simulate(m)
        walls.append(time.perf_counter() - t0)
        sim = r.sim_time_s
    w = statistics.median(walls)
    return sim / w, w


def part_speed(repeats: int, with_faults: bool) -> None:
    print(f"5. real-time factor, warm, in-process, median of {repeats}")
    for path in MISSIONS:
        m = load_mission(path)
        f, w = rtf(m, repeats)
        row = f"  {m.name:<18} {f:8.0f}x ({w * 1000:.0f} ms wall)"
        if with_faults:
            over = dict(fault_cases(m)["forklift for ~3 s"]) if m.topo.name == "paper-1m" else {}
            over.update(slip_mid(m, 0.1))
            f2, w2 = rtf(m.with_overrides(over), repeats)
            row += f"   with faults {f2:8.0f}x ({w2 * 1000:.0f} ms wall)"
        print(row)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10, help="runs per level of the faults study")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--layout", type=Path, default=JITTER, help="a layout without look-alikes for pick-run")
    ap.add_argument("--only-speed", action="store_true")
    ap.add_argument("--skip-study", action="store_true")
    a = ap.parse_args()
    if a.only_speed:
        part_speed(a.repeats, with_faults=False)
        return
    part_slips()
    if not a.skip_study:
        part_study(a.runs, a.layout.resolve())
    part_kidnap(a.layout.resolve())
    part_world()
    part_speed(a.repeats, with_faults=True)


if __name__ == "__main__":
    main()
