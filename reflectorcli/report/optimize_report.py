"""What ``optimize`` shows: the terminal summary and the drawing of the optimized layout."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from rich.console import Group, RenderableType
from .console import FitTable
from rich.text import Text

if TYPE_CHECKING:
    from reflectorcli.model.topology import Topology
    from reflectorcli.optimize import OptimizeResult

__all__ = ["optimize_summary", "plot_optimized"]


def optimize_summary(res: "OptimizeResult", *, max_rows: int = 40) -> RenderableType:
    """Reflectors used against the paper's rule, the bound, the time, and per road the fewest visible ahead."""
    verdict = "[green]PASS[/]" if res.passed else "[red]FAIL[/]"
    share = f"{100 * res.share:.1f} %" if res.paper_rule else "-"
    head = Text.from_markup(
        f"{res.layout.map_name}: {verdict} · [bold]{res.reflectors:,}[/] reflectors "
        f"({share} of the paper rule's {res.paper_rule:,}) · "
        + (f"lower bound {res.lower_bound:,} (LP {res.lp_bound:.1f}; at most {100 * res.gap:.1f} % above optimal) · "
           if res.bound_proven else "no lower bound proven · ")
        + f"{res.candidates:,} candidates, {res.forced} forced · {res.rounds} round(s) · {res.wall_time_s:.1f} s"
        + (" · [yellow]time limit: ONLY THE PAPER RULE[/]" if res.only_paper_rule else
           " · [yellow]time limit: best found so far[/]" if res.time_limited else ""))
    parts: list[RenderableType] = [head]
    if res.settings.unique:
        u = res.unique
        without = res.reflectors_without_unique
        extra = ""
        if without is not None:
            extra = (f"; {without:,} reflectors without the requirement"
                     + (f" ({100 * without / res.paper_rule:.1f} % of the paper rule)" if res.paper_rule else ""))
        if u is not None and u.unique:
            parts.append(Text(f"unique: no road pose has a look-alike ({len(u.poses):,} poses every "
                              f"{u.step:g} m, both headings){extra}", style="green"))
        elif u is not None:
            parts.append(Text(f"NOT unique: {100 * u.share:.1f} % of {len(u.poses):,} road poses still have a "
                              f"look-alike, in {len(u.stretches)} stretch(es){extra}", style="red"))
    c = res.check
    parts.append(Text(f"check: {len(c.gaps)} gap(s), worst position std {c.worst_std * 1000:.2f} mm, "
                      f"association margin {c.association.margin:.3f} m, "
                      f"{len(res.layout.calibration_nodes)} calibration node(s)"))
    t = FitTable(title="fewest visible ahead per road (+ / -)", title_justify="left", show_edge=False)
    t.add_column("road")
    t.add_column("min ahead +", justify="right")
    t.add_column("min ahead -", justify="right")
    for road, (a, b) in res.min_ahead[:max_rows]:
        t.add_row(road, str(a), str(b))
    if len(res.min_ahead) > max_rows:
        t.add_row(f"… {len(res.min_ahead) - max_rows} more", "", "")
    parts.append(t)
    if res.uncovered:
        u = FitTable(title="uncovered: no layout from the candidates covers these", title_justify="left",
                  show_edge=False)
        u.add_column("stretch")
        for item in res.uncovered[:max_rows]:
            u.add_row(item.explain())
        parts.append(u)
    if res.not_unique:
        nu = FitTable(title="not unique: no layout from the candidates tells these poses from their look-alikes",
                   title_justify="left", show_edge=False)
        nu.add_column("stretch")
        for item in res.not_unique[:max_rows]:
            nu.add_row(item.explain())
        parts.append(nu)
    for note in res.notes:
        parts.append(Text(f"note: {note}"))
    return Group(*parts)


def plot_optimized(topo: "Topology", res: "OptimizeResult", path: str | os.PathLike[str]) -> None:
    """The map, the paper rule's spots (faint), the optimized reflectors and any uncovered stretch."""
    from .plots import draw_layout, draw_map, new_map_axes, save_figure

    title = (f"{topo.name}: optimized {res.reflectors:,} of {res.paper_rule:,} reflectors · "
             f"bound {res.lower_bound:,} · {'PASS' if res.passed else 'FAIL'}")
    fig, ax = new_map_axes(topo, title=title)
    draw_map(ax, topo)
    many = res.paper_rule > 3000
    ax.scatter([], [])  # keep colour cycling stable
    from reflectorcli.planning import generate_layout

    paper = generate_layout(topo)
    ax.scatter(paper.xy[:, 0], paper.xy[:, 1], s=1.0 if many else 6.0, c="#bdbdbd", lw=0, zorder=4,
               label=f"paper rule spot ({len(paper):,})")
    draw_layout(ax, topo, res.layout)
    mounts = [k for k, s in enumerate(res.layout.side) if s == "mount"]
    if mounts:
        ax.scatter(res.layout.xy[mounts, 0], res.layout.xy[mounts, 1], s=14, marker="^", c="#00838f", lw=0,
                   zorder=6, label=f"on a mount ({len(mounts)})")
    for k, u in enumerate(res.uncovered):
        ax.plot([u.start[0], u.end[0]], [u.start[1], u.end[1]], color="#d50000", lw=3, zorder=7,
                label="uncovered" if k == 0 else None)
    for k, u in enumerate(res.not_unique):
        ax.plot([u.start[0], u.end[0]], [u.start[1], u.end[1]], color="#c51162", lw=2, ls=(0, (2, 1)), zorder=7,
                label="not unique: no candidate breaks a look-alike" if k == 0 else None)
    offsets = [k for k, i in enumerate(res.layout.ids) if i.startswith("U_")]
    if offsets:
        ax.scatter(res.layout.xy[offsets, 0], res.layout.xy[offsets, 1], s=14, marker="D", facecolors="none",
                   edgecolors="#c51162", lw=0.8, zorder=6, label=f"off the rule's spots, for uniqueness ({len(offsets)})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    save_figure(fig, path)
