"""Terminal summary (rich renderables) of the as-built check. Builds renderables; never prints."""

from __future__ import annotations

from rich.console import Group, RenderableType
from .console import FitTable
from rich.text import Text

from reflectorcli.model.layout import Layout
from reflectorcli.asbuilt.compare import AsBuiltCheck

__all__ = ["as_built_summary"]


def _mm(v: float) -> str:
    return f"{v * 1000:+.1f}"


def as_built_summary(check: AsBuiltCheck, *, as_built: Layout | None = None, max_rows: int = 40) -> RenderableType:
    """Head line, then tables of out-of-tolerance, missing and unexpected reflectors."""
    n_out = len(check.out_of_tolerance)
    verdict = ("PASS", "bold green") if check.passed else ("FAIL", "bold red")
    head = Text.assemble(
        ("As-built check ", "bold"), (check.plan.map_name, "bold cyan"), "  ", verdict, "  ",
        f"{check.checked:,} of {len(check.plan):,} planned reflectors measured · tolerance "
        f"{check.tolerance * 1000:.1f} mm · {n_out} out of tolerance · {len(check.missing)} missing · "
        f"{len(check.unexpected)} unexpected · max error {check.max_error_m * 1000:.1f} mm · "
        f"rms {check.rms_error_m * 1000:.1f} mm",
    )
    parts: list[RenderableType] = [head]
    if check.out_of_tolerance:
        worst = sorted(check.out_of_tolerance, key=lambda d: (-d.error_m, d.id))
        t = FitTable(title=f"Out of tolerance ({n_out}, worst first)", title_justify="left", show_edge=False)
        for col, just in (("id", "left"), ("plan x", "right"), ("plan y", "right"), ("measured x", "right"),
                          ("measured y", "right"), ("dx mm", "right"), ("dy mm", "right"), ("error mm", "right"),
                          ("line", "right")):
            t.add_column(col, justify=just)  # type: ignore[arg-type]
        for d in worst[:max_rows]:
            t.add_row(d.id, f"{d.x_plan:.3f}", f"{d.y_plan:.3f}", f"{d.x:.3f}", f"{d.y:.3f}", _mm(d.dx), _mm(d.dy),
                      f"{d.error_m * 1000:.1f}", str(d.line))
        if n_out > max_rows:
            t.add_row(f"… {n_out - max_rows} more (see --json)", *[""] * 8)
        parts.append(t)
    if check.missing:
        t = FitTable(title=f"Missing ({len(check.missing)}): planned, not measured", title_justify="left",
                  show_edge=False)
        for col in ("id", "x", "y", "road", "node"):
            t.add_column(col, justify="right" if col in ("x", "y") else "left")
        plan = check.plan
        for rid in check.missing[:max_rows]:
            k = plan.index[rid]
            t.add_row(rid, f"{plan.xy[k, 0]:.3f}", f"{plan.xy[k, 1]:.3f}", plan.road[k] or "", plan.node[k] or "")
        if len(check.missing) > max_rows:
            t.add_row(f"… {len(check.missing) - max_rows} more (see --json)", "", "", "", "")
        parts.append(t)
    if check.unexpected:
        t = FitTable(title=f"Unexpected ({len(check.unexpected)}): measured, not in the plan", title_justify="left",
                  show_edge=False)
        for col in ("id", "x", "y", "nearest planned", "distance m", "line"):
            t.add_column(col, justify="left" if col in ("id", "nearest planned") else "right")
        for u in check.unexpected[:max_rows]:
            t.add_row(u.id, f"{u.x:.3f}", f"{u.y:.3f}", u.nearest or "",
                      "" if u.nearest_m is None else f"{u.nearest_m:.3f}", str(u.line))
        if len(check.unexpected) > max_rows:
            t.add_row(f"… {len(check.unexpected) - max_rows} more (see --json)", "", "", "", "", "")
        parts.append(t)
    if check.passed and not check.unexpected:
        parts.append(Text("Every planned reflector was found within tolerance.", style="green"))
    if as_built is not None:
        lost = [n for n in check.plan.calibration_nodes if n not in set(as_built.calibration_nodes)]
        parts.append(Text(f"As built: {len(as_built):,} reflectors, {len(as_built.calibration_nodes):,} calibration "
                          f"nodes ({len(lost)} lost" + (f": {', '.join(lost[:8])}{' …' if len(lost) > 8 else ''}"
                                                        if lost else "") + ")"))
        for w in as_built.warnings:
            parts.append(Text(f"warning: {w}", style="yellow"))
    return Group(*parts)
