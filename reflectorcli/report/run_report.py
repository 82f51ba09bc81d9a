"""Reports of a simulated mission: rich tables per leg and for the mission, the trace CSV, plots.

Reads a :class:`~reflectorcli.sim.RunResult`; never prints (the CLI renders what this builds).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

from rich.console import Group, RenderableType
from rich.text import Text

from reflectorcli.io.files import atomic_write

from .console import FitTable

if TYPE_CHECKING:  # pragma: no cover
    from ..sim import Mission, RunResult

__all__ = ["run_summary", "write_trace", "plot_run"]


def _mm(v: float) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v * 1000:.1f}"


def _yes(flag: bool) -> Text:
    return Text("yes", style="green") if flag else Text("no", style="bold red")


def run_summary(mission: Mission, result: RunResult) -> RenderableType:
    """Head line, a tracking table and a localization table (rows: legs, then the mission)."""
    head = Text.assemble(
        ("Mission ", "bold"), (result.mission, "bold cyan"), "  ",
        f"map {mission.topo.name} · scheme {result.scheme} · seed {result.seed} · "
        f"{len(result.legs)} legs · {result.distance_m:.1f} m in {result.sim_time_s:.1f} s simulated "
        f"({result.wall_time_s:.2f} s wall)",
    )
    verdict = Text.assemble(
        "reached goal: ", _yes(result.reached_goal), " · stayed on the road: ", _yes(result.on_road),
        f" · final position error {_mm(result.final_position_error_m)} mm",
        *((Text(" · timed out", style="bold red"),) if result.timed_out else ()),
    )
    cal = result.calibration
    calib = Text(f"calibration at {mission.spec.start.node} ({mission.spec.start.case}): "
                 + (f"{cal.fixes}/{cal.scans} fixes from its {cal.corners} corner reflectors" if cal.ok
                    else f"failed ({cal.reason}); " + ("fixed on the whole layout instead" if cal.fixes
                                                       else "started from the node's pose")),
                 style="" if cal.ok else "yellow")

    tr = FitTable(title="Tracking: true offset from the road centre, mm (str. = on straights, away from turns; "
                        "head. = heading error RMS; end = final position error)", keys=1)
    for col in ("leg", "route", "route m", "turns", "RMS", "max", "p95", "str. mean", "str. RMS",
                "head. °", "time s", "end", "goal", "road"):
        tr.add_column(col, justify="left" if col in ("leg", "route") else "right", no_wrap=col == "route")
    for leg in result.legs:
        t = leg.tracking
        tr.add_row(str(leg.index), f"{leg.start} → {leg.goal}", f"{leg.route_m:.1f}", str(leg.turns),
                   _mm(t.cross_track_rms_m), _mm(t.cross_track_max_m), _mm(t.cross_track_p95_m),
                   _mm(t.straight_mean_m), _mm(t.straight_rms_m), f"{t.heading_rms_deg:.2f}",
                   f"{leg.time_s:.1f}", _mm(leg.final_position_error_m), _yes(leg.reached), _yes(leg.on_road))
    t = result.tracking
    tr.add_row(Text("mission", style="bold"), "", f"{mission.route_length:.1f}",
               str(sum(leg.turns for leg in result.legs)), _mm(t.cross_track_rms_m), _mm(t.cross_track_max_m),
               _mm(t.cross_track_p95_m), _mm(t.straight_mean_m), _mm(t.straight_rms_m), f"{t.heading_rms_deg:.2f}",
               f"{result.sim_time_s:.1f}", _mm(result.final_position_error_m), _yes(result.reached_goal),
               _yes(result.on_road), end_section=True)

    lo = FitTable(title="Localization: fix error against truth, mm; false returns (sunlight) rejected or used; "
                        "Kalman-gated fixes; mismatch events, slowdowns, recalibrations", keys=1)
    for col in ("leg", "scans", "fixes", "no fix", "fix RMS", "false", "rejected", "used",
                "KF gated", "mismatch", "slowdowns", "recal."):
        lo.add_column(col, justify="left" if col == "leg" else "right")
    for leg in result.legs:
        lo.add_row(str(leg.index), str(leg.scans), str(leg.fixes), str(leg.no_fix), _mm(leg.fix_rms_m),
                   str(leg.false_returns), str(leg.false_rejected), str(leg.false_used), str(leg.kalman_rejected),
                   str(leg.mismatch_events), str(leg.slowdowns), str(leg.recalibrations))
    lo.add_row(Text("mission", style="bold"), str(result.scans), str(result.fixes), str(result.no_fix),
               _mm(result.fix_rms_m), str(result.false_returns), str(result.false_rejected), str(result.false_used),
               str(result.kalman_rejected), str(result.mismatch_events), str(result.slowdowns),
               str(result.recalibrations))
    est = Text(f"dead-reckoned estimate against truth: RMS {_mm(result.position_rms_m)} mm over {result.steps:,} steps")
    paper = Text(f"the paper's two-reflector fix on {result.paper_scans} sampled scans: {result.paper_fixes} fixes, "
                 f"RMS {_mm(result.paper_fix_rms_m)} mm against {_mm(result.full_fix_rms_same_scans_m)} mm for the "
                 "full fix on the same scans")
    return Group(head, verdict, calib, tr, lo, est, paper, *fault_parts(result))


def fault_parts(result: RunResult) -> list[RenderableType]:
    """The faults of the run and how each ended, the recovery counts and a safe stop (nothing
    for a run without faults or recovery events)."""
    parts: list[RenderableType] = []
    if result.faults:
        ft = FitTable(title="Faults: when and where they happened, how long until the AGV noticed, how each ended",
                   title_justify="left", show_edge=False)
        for col in ("kind", "id", "t s", "at", "noticed after s", "ended"):
            ft.add_column(col, justify="right" if col in ("t s", "noticed after s") else "left")
        for f in result.faults:
            at = f.get("at")
            ended = f.get("recovered")
            ft.add_row(str(f["kind"]) + (" (announced)" if f.get("announced") else ""), str(f.get("id", "")),
                       f"{f['t_s']:.2f}", f"{at[0]:.2f}, {at[1]:.2f}" if at else "",
                       "" if f.get("detected_after_s") is None else f"{f['detected_after_s']:.2f}",
                       Text("recovered", style="green") if ended else Text("not recovered", style="bold red"))
        parts.append(ft)
    if result.faults or result.lost_events or result.stopped is not None:
        parts.append(Text(f"recovery: {result.lost_events} lost events, {result.reloc_ok} relocalizations "
                          f"({result.reloc_ambiguous} ambiguous), {result.wrong_resets} wrong resets, "
                          f"{result.wrong_associations} scans with a wrong association",
                          style="bold red" if result.wrong_resets else ""))
    st = result.stopped
    if st is not None:
        alike = st.get("alike") or []
        parts.append(Text(f"safe stop at {st['at'][0]:.2f}, {st['at'][1]:.2f}: {st['reason']}"
                          + (f" ({st['lost']})" if st.get("lost") else "")
                          + (f"; {len(alike)} look-alike poses, first " + ", ".join(
                              f"[{a[0]:.2f}, {a[1]:.2f}, {a[2]:.0f}°]" for a in alike[:3]) if alike else ""),
                          style="bold yellow"))
    return parts


def write_trace(result: RunResult, path: str | os.PathLike[str]) -> None:
    """The per-step trace as CSV (atomically). The run must have been made with ``record_trace``."""
    if result.trace is None:
        raise ValueError("the run has no trace; simulate(..., record_trace=True)")
    atomic_write(path, result.trace.to_csv())


def plot_run(mission: Mission, result: RunResult, path: str | os.PathLike[str]) -> None:
    """The route on the map with the true path, and the offset (true and estimated) along the route."""
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.gridspec import GridSpec

    from .plots import draw_layout, draw_map, save_figure

    if result.trace is None:
        raise ValueError("the run has no trace; simulate(..., record_trace=True)")
    topo = mission.topo
    tr = result.trace
    x0, y0, x1, y1 = topo.bounds(margin=1.0)
    w, h = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    scale = min(14.0 / w, 9.0 / h)
    fig = plt.figure(figsize=(max(w * scale, 6.0) + 2.5, max(h * scale, 3.0) + 3.2), dpi=100)
    gs = GridSpec(2, 1, height_ratios=[max(h * scale, 3.0), 2.6], figure=fig, hspace=0.3)
    ax = fig.add_subplot(gs[0])
    ax.set_aspect("equal")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{result.mission} on {topo.name}: scheme {result.scheme}, seed {result.seed}")
    draw_map(ax, topo)
    draw_layout(ax, topo, mission.layout)
    for leg in mission.legs:
        pts = [leg.straights[0].a] + [s.b for s in leg.straights] if leg.straights else []
        if pts:
            xs, ys = zip(*pts)
            ax.plot(xs, ys, color="#1565c0", lw=1.2, ls="--", zorder=6)
    ax.plot(tr["x_m"], tr["y_m"], color="#d81b60", lw=0.9, zorder=7, label="true path")
    start = topo.node(mission.spec.start.node)
    ax.plot([start.x], [start.y], marker="s", ms=7, color="#2e7d32", zorder=8, label="start")
    for g in mission.spec.goals:
        n = topo.node(g)
        ax.plot([n.x], [n.y], marker="*", ms=10, color="#f57f17", zorder=8)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)

    bx = fig.add_subplot(gs[1])
    drive = tr["phase"] == "drive"
    t = tr["t_s"]
    off = np.where(drive, tr["offset_m"], np.nan) * 1000
    est = np.where(drive, tr["est_offset_m"], np.nan) * 1000
    bx.plot(t, off, color="#d81b60", lw=0.8, label="true offset")
    bx.plot(t, est, color="#1565c0", lw=0.6, alpha=0.7, label="estimated offset")
    if result.scheme == "limit":
        band = mission.spec.control.limit.deadband_m * 1000
        bx.axhspan(-band, band, color="#c8e6c9", alpha=0.5, lw=0, label="deadband")
    bx.axhline(0, color="#555555", lw=0.5)
    bx.set_xlabel("simulated time [s]")
    bx.set_ylabel("offset [mm], left +")
    bx.set_title(f"offset along the route: RMS {result.tracking.cross_track_rms_m * 1000:.1f} mm, "
                 f"max {result.tracking.cross_track_max_m * 1000:.1f} mm")
    ev = tr["events"]
    marks = [k for k, e in enumerate(ev) if e and ("mismatch" in e or "recalibration" in e)]
    if marks:
        bx.plot(t[marks], np.zeros(len(marks)), "v", color="#ff6f00", ms=5, label="mismatch / recalibration")
    bx.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    save_figure(fig, path)
