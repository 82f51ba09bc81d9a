"""Batch, study and tuning results for people: rich tables and matplotlib plots.

Tables are renderables (the CLI prints them); plots are written with
:func:`reflectorcli.report.plots.save_figure` (atomic, byte-stable). matplotlib is imported only
when a plot is drawn, so the tables cost nothing extra.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

from rich.console import Group, RenderableType
from rich.text import Text

from .console import FitTable

__all__ = ["batch_summary", "study_summary", "tune_summary", "plot_batch", "plot_study"]


def _num(v: Any, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}"


def _mm(v: Any) -> str:
    """A length in metres shown in millimetres (tracking and position errors: one unit for them all)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{1000 * v:.1f}"


def _pct(v: Any) -> str:
    return "–" if v is None else f"{100 * v:.1f} %"


def batch_summary(stats: Mapping[str, Any], *, mission: str, executor: str = "", workers: int = 1) -> RenderableType:
    """Success rate, error percentiles and mismatch events of a batch (``aggregate`` output)."""
    n, ok = stats["runs"], stats["ok"]
    head = Text.assemble(
        ("Batch ", "bold"), (mission, "bold cyan"), "  ",
        f"{n} of {stats.get('planned', n)} runs · {ok} ok · {stats['failed']} failed · "
        f"success {_pct(stats.get('success_rate'))}",
        *( [f" · seeds {stats['seeds'][0]}–{stats['seeds'][1]}"] if stats.get("seeds") else []),
        f" · {executor} x{workers}" if executor else "",
        f" · {stats['wall_time_s']:.1f} s",
    )
    table = FitTable(title="Errors over the runs, mm")
    table.add_column("figure")
    for col in ("p50", "p95", "max"):
        table.add_column(col, justify="right")
    for key, label in (("cross_track_rms_m", "cross-track RMS"), ("cross_track_max_m", "cross-track max"),
                       ("position_rms_m", "position RMS"), ("final_position_error_m", "final position error")):
        p = stats.get(key)
        if p:
            table.add_row(label, _mm(p["p50"]), _mm(p["p95"]), _mm(p["max"]))
    me = stats["mismatch_events"]
    parts: list[RenderableType] = [head, table,
                                   Text(f"mismatch events per run: mean {_num(me['mean'], 2)}, max {_num(me['max'], 0)}")]
    if stats.get("interrupted"):
        parts.append(Text(f"interrupted: {n} of {stats.get('planned', n)} runs finished", style="yellow"))
    errors = stats.get("errors") or []
    if errors:
        t = FitTable(title=f"Runs that raised ({len(errors)})")
        for col in ("run", "seed", "error"):
            t.add_column(col)
        for e in errors[:20]:
            t.add_row(str(e["index"]), str(e["seed"]), e["error"] or "")
        if len(errors) > 20:
            t.add_row("…", "", f"{len(errors) - 20} more (see --json)")
        parts.append(t)
    not_ok = stats.get("not_ok") or []
    if not_ok:
        seeds = ", ".join(str(e["seed"]) for e in not_ok[:12]) + (" …" if len(not_ok) > 12 else "")
        parts.append(Text(f"runs that missed a goal or left the road: seeds {seeds}", style="yellow"))
    return Group(*parts)


def study_summary(study: Mapping[str, Any], *, mission: str) -> RenderableType:
    """One row per level of a robustness study: success rate and errors against the level (the
    faults study: its four outcomes)."""
    if study["study"] == "faults":
        return _faults_summary(study, mission=mission)
    schemes = any("scheme" in lv for lv in study["levels"])
    table = FitTable(title=f"Study '{study['study']}' of {mission}: {study['parameter']} = {study['label']}; "
                     "errors in mm (xt = cross-track, pos = position)", keys=2 if schemes else 1)
    table.add_column("level", justify="right")
    if schemes:
        table.add_column("scheme")
    for col in ("runs", "success", "xt RMS p50", "xt RMS p95", "xt max", "pos RMS p50",
                "pos RMS p95", "false returns", "rejected", "mismatch mean", "raised"):
        table.add_column(col, justify="right")
    for lv in study["levels"]:
        table.add_row(f"{lv['level']:g}", *([str(lv.get("scheme", ""))] if schemes else []), str(lv["runs"]),
                      _pct(lv["success_rate"]),
                      _mm(lv["cross_track_rms_m"]["p50"]), _mm(lv["cross_track_rms_m"]["p95"]),
                      _mm(lv["cross_track_max_m"]["max"]), _mm(lv["position_rms_m"]["p50"]),
                      _mm(lv["position_rms_m"]["p95"]), _num(lv["false_returns"]["mean"], 0),
                      _num(lv["false_rejected"]["mean"], 0), _num(lv["mismatch_events"]["mean"], 2),
                      str(len(lv["errors"])))
    return table


def _faults_summary(study: Mapping[str, Any], *, mission: str) -> RenderableType:
    table = FitTable(title=f"Study 'faults' of {mission}: {study['label']}")
    for col in ("slip m", "runs", "goal reached", "safe stop", "wrong reset", "off road", "lost events",
                "relocalized", "raised"):
        table.add_column(col, justify="right")
    for lv in study["levels"]:
        f = lv["faults"]
        r = f["rates"]
        table.add_row(f"{lv['level']:g}", str(f["runs"]), _pct(r["reached"]), _pct(r["safe_stop"]),
                      _pct(r["wrong_reset"]), _pct(r["off_road"]), str(f["lost_events"]), str(f["relocalizations_ok"]),
                      str(len(lv["errors"])))
    return table


def tune_summary(result: Mapping[str, Any], *, mission: str) -> RenderableType:
    """The tuning stages (each candidate, its score) and the before/after figures."""
    steps = FitTable(title=f"Tuning {mission}: Kp alone, then Ki, then Kd; cross-track (xt) and score in mm")
    for col in ("stage", "value", "kp", "ki", "kd", "xt RMS", "xt p95", "effort °/m", "ok", "score", ""):
        steps.add_column(col, justify="left" if col in ("stage", "") else "right")
    for s in result["steps"]:
        steps.add_row(s["stage"], f"{s['value']:g}", f"{s['gains_kp']:g}", f"{s['gains_ki']:g}", f"{s['gains_kd']:g}",
                      _mm(s["cross_track_rms_m"]), _mm(s["cross_track_p95_m"]), _num(s["effort_deg_per_m"], 2),
                      f"{s['ok']}/{s['runs']}", _mm(s["score"]), "kept" if s["accepted"] else "")
    cmp_ = FitTable(title="Held-out seeds (not used for tuning); cross-track (xt) in mm")
    cmp_.add_column("")
    for col in ("kp", "ki", "kd", "xt RMS", "xt p95", "xt max", "heading RMS °", "effort °/m", "ok"):
        cmp_.add_column(col, justify="right")
    start, before, after = result["start"], result["before"], result["after"]
    for label, gains, fig in (("mission's gains", start, before), ("tuned gains", result, after)):
        if fig is None:
            continue
        cmp_.add_row(label, f"{gains['kp']:g}", f"{gains['ki']:g}", f"{gains['kd']:g}",
                     _mm(fig["cross_track_rms_m"]), _mm(fig["cross_track_p95_m"]), _mm(fig["cross_track_max_m"]),
                     _num(fig["heading_rms_deg"], 2), _num(fig["effort_deg_per_m"], 2), f"{fig['ok']}/{fig['runs']}")
    parts: list[RenderableType] = [steps, cmp_]
    imp = result.get("improvement")
    if imp is not None:
        parts.append(Text(f"cross-track RMS {'lower' if imp >= 0 else 'higher'} by {abs(imp) * 100:.1f} % "
                          f"on {len(result['check_seeds'])} held-out seeds; {result['runs']} runs in "
                          f"{result['wall_time_s']:.1f} s", style="green" if imp > 0 else "yellow"))
    if result.get("kept_start"):
        parts.append(Text("no candidate beat the mission's own gains on the tuning seeds: they are kept",
                          style="yellow"))
    if result.get("interrupted"):
        parts.append(Text(f"interrupted after {len(result['steps'])} steps", style="yellow"))
    return Group(*parts)


def plot_batch(records: Sequence[Any], path: str | os.PathLike[str], *, title: str) -> None:
    """Histograms of cross-track RMS and position RMS over the runs of a batch."""
    from .plots import save_figure  # noqa: I001 - first: it selects the headless backend

    import matplotlib.pyplot as plt

    def mm(v: Any) -> float:
        return math.nan if v is None else 1000.0 * float(v)

    xt = [mm(r.summary["tracking"]["cross_track_rms_m"]) for r in records if r.summary is not None]
    pos = [mm(r.summary["localization"]["position_rms_m"]) for r in records if r.summary is not None]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=100)
    for ax, values, label, colour in ((axes[0], xt, "cross-track RMS [mm]", "#1565c0"),
                                      (axes[1], pos, "position RMS [mm]", "#2e7d32")):
        finite = [v for v in values if v is not None and math.isfinite(v)]
        if finite:
            ax.hist(finite, bins=max(5, min(40, int(math.sqrt(len(finite))) * 2)), color=colour, alpha=0.85)
            for q, ls in ((50, "-"), (95, "--")):
                import numpy as np

                ax.axvline(float(np.percentile(finite, q)), color="#333333", ls=ls, lw=0.8, label=f"p{q}")
            ax.legend(fontsize=7, frameon=False)
        else:
            ax.text(0.5, 0.5, "no finished run", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
    fig.suptitle(title)
    save_figure(fig, path)


def plot_study(study: Mapping[str, Any], path: str | os.PathLike[str], *, title: str) -> None:
    """Success rate and cross-track / position errors against the swept level."""
    from .plots import save_figure  # noqa: I001 - first: it selects the headless backend

    import matplotlib.pyplot as plt

    levels = [lv["level"] for lv in study["levels"]]
    if study["study"] == "faults":
        fig, ax = plt.subplots(figsize=(6.5, 3.8), dpi=100)
        for key, label, color, mk in (("reached", "goal reached", "#2e7d32", "o"), ("safe_stop", "safe stop", "#f9a825", "s"),
                                      ("wrong_reset", "wrong reset", "#c62828", "x"), ("off_road", "off road", "#6a1b9a", "^")):
            ax.plot(levels, [100 * (lv["faults"]["rates"][key] or 0.0) for lv in study["levels"]], marker=mk,
                    color=color, label=label)
        ax.set_ylim(-5, 105)
        ax.set_ylabel("runs [%]")
        ax.set_xlabel(study["label"])
        ax.legend(fontsize=8, frameon=False)
        fig.suptitle(title)
        save_figure(fig, path)
        return

    def col(key: str, q: str) -> list[float]:
        return [math.nan if lv[key][q] is None else 1000.0 * lv[key][q] for lv in study["levels"]]

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 3.8), dpi=100)
    ax0.plot(levels, [100 * (lv["success_rate"] or 0.0) for lv in study["levels"]], marker="o", color="#2e7d32")
    ax0.set_ylim(-5, 105)
    ax0.set_ylabel("success rate [%]")
    ax0.set_xlabel(study["label"])
    ax1.plot(levels, col("cross_track_rms_m", "p50"), marker="o", color="#1565c0", label="cross-track RMS p50")
    ax1.plot(levels, col("cross_track_rms_m", "p95"), marker="o", ls="--", color="#1565c0", label="cross-track RMS p95")
    ax1.plot(levels, col("position_rms_m", "p50"), marker="s", color="#c62828", label="position RMS p50")
    ax1.plot(levels, col("position_rms_m", "p95"), marker="s", ls="--", color="#c62828", label="position RMS p95")
    ax1.set_ylabel("error [mm]")
    ax1.set_xlabel(study["label"])
    ax1.legend(fontsize=7, frameon=False)
    fig.suptitle(title)
    save_figure(fig, path)
