"""Rendering of :class:`~reflectorcli.coverage.CoverageResult`: rich tables and a map drawing.

Builds renderables and writes pictures; never prints. matplotlib is imported only by
:func:`plot_coverage`, so the terminal report stays fast.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Group, RenderableType
from .console import FitTable
from rich.text import Text

from reflectorcli.model.topology import fmt_num

if TYPE_CHECKING:  # pragma: no cover
    from reflectorcli.coverage.intervals import CoverageResult
    from reflectorcli.coverage.unique import UniqueResult
    from reflectorcli.model.layout import Layout
    from reflectorcli.model.topology import Topology

__all__ = ["AHEAD_CAP", "ahead_colours", "ahead_lines", "check_json", "coverage_summary", "plot_coverage",
           "unique_summary"]


def check_json(res: "CoverageResult", unique: "UniqueResult | None" = None) -> dict[str, Any]:
    """The ``check --json`` object: the coverage result's, with the uniqueness proof's ``unique`` object
    and ``roads[].ambiguous_share`` ([+, -]) added when there is one."""
    from reflectorcli.units import json_float

    d = res.to_json_dict()
    if unique is not None:
        d["unique"] = unique.to_json()
        share = dict(zip(unique.road_ids, unique.road_share))
        for r in d["roads"]:
            a = share.get(r["road"], (0.0, 0.0))
            r["ambiguous_share"] = [json_float(a[0]), json_float(a[1])]
    return d


def unique_summary(unique: "UniqueResult", *, max_rows: int = 40) -> RenderableType:
    """The uniqueness proof: the ambiguous share, and the ambiguous stretches with look-alikes."""
    n = len(unique.poses)
    amb = int(unique.ambiguous.sum())
    head = (f"Uniqueness: {100 * unique.share:.1f} % of {n:,} road poses are ambiguous (a pose every "
            f"{fmt_num(unique.step)} m, both headings; views matched one to one within {fmt_num(unique.tol)} m)")
    if not amb:
        return Text(head.replace("are ambiguous", "are ambiguous: none") + ": one scan tells every pose.",
                    style="green")
    t = FitTable(title=head, title_justify="left", show_edge=False)
    for col in ("road", "dir", "from", "to", "length m", "look-alikes", "nearest look-alike (lidar x, y, heading)"):
        t.add_column(col, justify="right" if col in ("length m", "look-alikes") else "left")
    rows = sorted(unique.stretches, key=lambda s: -s.length)
    for st in rows[:max_rows]:
        near = st.alike[0] if st.alike else None
        t.add_row(st.road, st.direction, _pt(st.start), _pt(st.end), f"{st.length:.2f}", f"{st.alike_count:,}",
                  "" if near is None else f"({fmt_num(near[0])}, {fmt_num(near[1])}, {fmt_num(near[2])}°)")
    if len(rows) > max_rows:
        t.add_row("…", "", f"{len(rows) - max_rows} more stretches (see --json)", "", "", "", "")
    return t



def _mm(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v * 1000:.2f}"


def _num(v: float) -> str:
    return fmt_num(v) if math.isfinite(v) else "—"


def _pt(p: tuple[float, float]) -> str:
    return f"({fmt_num(p[0])}, {fmt_num(p[1])})"


def _pct(pm: tuple[float, float]) -> str:
    return f"{100 * pm[0]:.0f} / {100 * pm[1]:.0f}"


def _hidden(r: Any) -> str:
    return f"{r.hidden} / {r.counted}" if r.counted else ""


def coverage_summary(res: "CoverageResult", *, max_rows: int = 40, elapsed_s: float | None = None,
                     unique: "UniqueResult | None" = None) -> RenderableType:
    """Per-road table, gaps, calibration and association figures of a coverage check (and the
    uniqueness proof's stretches, when given)."""
    verdict = ("PASS", "bold green") if res.passed else ("FAIL", "bold red")
    head = Text.assemble(
        ("Coverage ", "bold"), (res.map_name, "bold cyan"), "  ", verdict, "  ",
        f"{res.reflectors:,} reflectors · {res.road_length:,.0f} m of road · {len(res.roads):,} roads · "
        f"{res.samples:,} samples every {fmt_num(res.step)} m",
        *((f" · {elapsed_s:.2f} s",) if elapsed_s is not None else ()),
    )
    table = FitTable(title="Per road (both directions: + / -)", title_justify="left", show_edge=False)
    table.add_column("road")
    table.add_column("length m", justify="right")
    table.add_column("min ahead", justify="right")
    table.add_column("min in all", justify="right")
    table.add_column("gaps", justify="right")
    table.add_column("gap m", justify="right")
    table.add_column("worst std mm", justify="right")
    table.add_column("hidden", justify="right")
    amb = dict(zip(unique.road_ids, unique.road_share)) if unique is not None else None
    if amb is not None:
        table.add_column("ambiguous %", justify="right")
    # roads with gaps first, then the rest in map order
    rows = sorted(res.roads, key=lambda r: r.gaps == 0)
    shown = rows if len(rows) <= max_rows else rows[: max_rows - 1]
    for r in shown:
        style = "red" if r.gaps else None
        extra = [] if amb is None else [_pct(amb.get(r.road, (0.0, 0.0)))]
        table.add_row(r.road, fmt_num(r.length), f"{r.min_ahead[0]} / {r.min_ahead[1]}",
                      f"{r.min_total[0]} / {r.min_total[1]}", str(r.gaps), f"{r.gap_length:.2f}" if r.gaps else "",
                      _mm(r.worst_std), _hidden(r), *extra, style=style)
    if len(shown) < len(rows):
        rest = rows[len(shown):]
        table.add_row(f"… {len(rest)} more", fmt_num(sum(r.length for r in rest)),
                      f"{min(min(r.min_ahead) for r in rest)}", f"{min(min(r.min_total) for r in rest)}",
                      str(sum(r.gaps for r in rest)), "",
                      _mm(max((r.worst_std for r in rest), default=math.nan)),
                      f"{sum(r.hidden for r in rest)} / {sum(r.counted for r in rest)}",
                      *([] if amb is None else [""]))
    parts: list[RenderableType] = [head, table]
    counted = sum(r.counted for r in res.roads)
    if counted:
        share = sum(r.hidden_share * r.length for r in res.roads) / max(sum(r.length for r in res.roads), 1e-9)
        parts.append(Text(f"Reflectors hide each other (column 'hidden': hidden by a nearer one over part of the "
                          f"road / in range and sight there): {100 * share:.0f} % of the visible length is lost to "
                          "them, road-length weighted."))

    if res.gaps:
        by = res.gaps_by_reason()
        n_amb = sum(1 for g in res.gaps if g.reason == "ambiguous")
        if n_amb:
            by["ambiguous"] = n_amb
        gt = FitTable(title=f"Gaps ({len(res.gaps)}: " + ", ".join(f"{n} {k}" for k, n in by.items() if n) + ")",
                   title_justify="left", show_edge=False)
        for col in ("road", "dir", "reason", "from", "to", "length m"):
            gt.add_column(col, justify="right" if col == "length m" else "left")
        for g in res.gaps[:max_rows]:
            gt.add_row(g.road, g.direction, g.reason, _pt(g.start), _pt(g.end), f"{g.length:.3f}")
        if len(res.gaps) > max_rows:
            gt.add_row("…", "", f"{len(res.gaps) - max_rows} more (see --json)", "", "", "")
        parts.append(gt)
    else:
        parts.append(Text("No gap: at least two reflectors ahead and three in all everywhere, in both directions.",
                          style="green"))

    if res.worst_at is not None:
        road, d, x, y = res.worst_at
        flag = "" if res.worst_std <= res.max_std else f"  (above the tolerance {_mm(res.max_std)} mm)"
        parts.append(Text(f"Worst position std (CRLB): {_mm(res.worst_std)} mm on {road} ({d}) at "
                          f"{_pt((x, y))}{flag}"))
    a = res.association
    if math.isfinite(a.margin) and a.at is not None and a.reflectors is not None:
        parts.append(Text(f"Association margin: {a.margin:.3f} m (half the distance between {a.reflectors[0]} and "
                          f"{a.reflectors[1]}, seen together from {a.road} ({a.direction}) at {_pt(a.at)}); "
                          "the dead-reckoned position must stay closer than this."))
    else:
        parts.append(Text("Association margin: no two reflectors are ever seen together."))

    if unique is not None:
        parts.append(unique_summary(unique, max_rows=max_rows))

    bad = [c for c in res.calibration if not c.ok]
    if res.calibration:
        if bad:
            ct = FitTable(title=f"Calibration nodes failing ({len(bad)} of {len(res.calibration)})", title_justify="left",
                       show_edge=False)
            for col in ("node", "x", "y", "visible", "required", "missing / hidden"):
                ct.add_column(col, justify="right" if col in ("x", "y", "visible", "required") else "left")
            for c in bad[:max_rows]:
                why = ", ".join([*(f"no reflector at {_pt(p)}" for p in c.missing), *(f"{h} hidden" for h in c.hidden)])
                if not math.isfinite(c.x):
                    why = "not a node of this map"
                ct.add_row(c.node, _num(c.x), _num(c.y), str(c.visible), str(c.required), why)
            if len(bad) > max_rows:
                ct.add_row("…", "", "", "", "", f"{len(bad) - max_rows} more (see --json)")
            parts.append(ct)
        else:
            parts.append(Text(f"All {len(res.calibration):,} calibration nodes see all their corner reflectors.",
                              style="green"))
    return Group(*parts)


#: Counts at or above this share the top colour of the ``check --plot`` colour scale ("≥ 10").
AHEAD_CAP = 10


def ahead_colours(need: int, cap: int) -> list[str]:
    """Colours of the counts ``0 .. cap``: red shades below ``need``, a sequential map from it on."""
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    reds = colormaps["Reds"]
    below = [to_hex(reds(0.95 - 0.45 * k / max(need - 1, 1))) for k in range(need)]
    seq = colormaps["YlGnBu"]
    n_ok = cap - need + 1
    above = [to_hex(seq(0.3 + 0.65 * k / max(n_ok - 1, 1))) for k in range(n_ok)]
    return below + above


def ahead_lines(res: "CoverageResult", offset: float, cap: int = AHEAD_CAP) -> tuple[np.ndarray, np.ndarray]:
    """Line pieces ``(N, 2, 2)`` and their counts (capped at ``cap``) of the visible-ahead count
    along every road: each travel direction on its own right-hand side, ``offset`` metres (per
    segment, an array) from the centre line. Pieces come from the exact stretches (their ends are
    visibility-interval ends); neighbours that fall into the same colour are joined. Pieces that
    meet at a road's corner are lengthened by the offset so the two sides close up there."""
    prof = res.counts
    if prof is None:
        return np.zeros((0, 2, 2)), np.zeros(0, dtype=np.int64)
    st = prof.stretches("ahead")
    val = np.minimum(st.count, cap)
    if len(val):
        first = np.concatenate([[True], (st.seg[1:] != st.seg[:-1]) | (st.direction[1:] != st.direction[:-1])
                                | (val[1:] != val[:-1])])
        start = np.flatnonzero(first)
        last = np.concatenate([start[1:], [len(val)]]) - 1
    else:
        start = last = np.zeros(0, dtype=np.int64)
    seg, sign, val = st.seg[start], st.direction[start].astype(float), val[start]
    s0, s1 = st.s0[start], st.s1[last]
    p0, p1, u = st.p0[start].copy(), st.p1[last].copy(), st.u[start]
    off = np.broadcast_to(np.asarray(offset, dtype=float), (len(prof.seg_road),))[seg]
    # lengthen at interior corners of a road (not at its ends)
    n_seg = len(prof.seg_road)
    seg_lo = prof.seg_offset[seg]
    seg_hi = seg_lo + prof.seg_length[seg]
    prev_same = np.concatenate([[False], prof.seg_road[1:] == prof.seg_road[:-1]])
    next_same = np.concatenate([prof.seg_road[:-1] == prof.seg_road[1:], [False]]) if n_seg else prev_same
    at_lo = (s0 <= seg_lo + 1e-9) & prev_same[seg]
    at_hi = (s1 >= seg_hi - 1e-9) & next_same[seg]
    p0 -= np.where(at_lo, off, 0.0)[:, None] * u
    p1 += np.where(at_hi, off, 0.0)[:, None] * u
    # right of the travel direction t = sign * u is (t_y, -t_x)
    right = sign[:, None] * np.stack([u[:, 1], -u[:, 0]], axis=1) * off[:, None]
    return np.stack([p0 + right, p1 + right], axis=1), val.astype(np.int64)


def plot_coverage(topo: "Topology", layout: "Layout", res: "CoverageResult", path: str | os.PathLike[str], *,
                  unique: "UniqueResult | None" = None) -> None:
    """The map with every road coloured by the number of reflectors visible ahead (the exact
    counts, each travel direction drawn on its right-hand side of the centre line), gaps beside the
    road on the travel direction's right (outside the count line), the ambiguous stretches of the
    uniqueness proof further out (thin, dashed) and the reflectors."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D

    from reflectorcli.coverage.intervals import NEED_AHEAD

    from .plots import draw_layout, draw_map, new_map_axes, save_figure

    title = f"{topo.name}: {'PASS' if res.passed else 'FAIL'} · {len(res.gaps)} gaps · worst std {_mm(res.worst_std)} mm"
    fig, ax = new_map_axes(topo, title=title)
    draw_map(ax, topo)
    draw_layout(ax, topo, layout)

    # visible ahead, per direction: a line inside the corridor on the travel direction's right,
    # as wide as a fifth of the road (in points, between 0.5 and 3)
    ax.apply_aspect()
    x0, x1 = ax.get_xlim()
    pt_per_m = ax.get_position().width * fig.get_figwidth() * 72.0 / max(x1 - x0, 1e-9)
    widths = np.array([s.width for s in topo.segments], dtype=float)
    lines, val = ahead_lines(res, 0.17 * widths)
    lw = float(np.clip(0.2 * float(np.median(widths)) * pt_per_m, 0.5, 3.0)) if len(widths) else 1.0
    cap = max(AHEAD_CAP, NEED_AHEAD + 1)
    cmap = ListedColormap(ahead_colours(NEED_AHEAD, cap))
    norm = BoundaryNorm(np.arange(-0.5, cap + 1.0), cmap.N)
    lc = LineCollection(list(lines), array=val, cmap=cmap, norm=norm, linewidths=lw, capstyle="butt", zorder=4)
    ax.add_collection(lc)
    ax.add_line(Line2D([], [], color=cmap(norm(NEED_AHEAD + 2)), lw=2.0,
                       label="road colour: reflectors visible ahead,\neach direction on its right-hand side"))
    from mpl_toolkits.axes_grid1 import make_axes_locatable  # type: ignore[import-untyped]

    # below the map (a fixed distance in inches, clear of the x label), so it never collides with
    # the legend on the right
    cax = make_axes_locatable(ax).append_axes("bottom", size=0.12, pad=0.55)
    cb = fig.colorbar(lc, cax=cax, orientation="horizontal", ticks=np.arange(cap + 1))
    cb.ax.set_xticklabels([str(k) for k in range(cap)] + [f"≥{cap}"])
    cb.ax.tick_params(length=0)
    cb.set_label(f"reflectors visible ahead (each direction on its right; red: below the {NEED_AHEAD} a fix needs)")

    colours = {"ahead": "#d50000", "total": "#ff6d00", "geometry": "#aa00ff", "ambiguous": "#c51162"}
    seen: set[str] = set()
    for g in res.gaps:
        g_road = next(r for r in topo.roads if r.id == g.road)
        pts = _road_polyline(g_road, min(g.s_start, g.s_end), max(g.s_start, g.s_end))
        # draw on the right of the travel direction, so "+" and "-" gaps do not overlap
        off = g_road.width * 0.3 * (-1 if g.direction == "+" else 1)
        shifted = _offset_polyline(pts, off)
        label = None if g.reason in seen else f"gap: {g.reason}"
        seen.add(g.reason)
        if len(shifted) == 1 or np.allclose(shifted[0], shifted[-1]):
            ax.plot([shifted[0][0]], [shifted[0][1]], marker="o", ms=4, color=colours[g.reason], zorder=7, label=label)
        else:
            ax.plot(shifted[:, 0], shifted[:, 1], color=colours[g.reason], lw=3, solid_capstyle="butt", zorder=7,
                    label=label)
    if unique is not None:
        _draw_ambiguous(ax, topo, unique)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    save_figure(fig, path)


def _draw_ambiguous(ax: Any, topo: "Topology", unique: "UniqueResult") -> None:
    """Marks beside the road (on the travel direction's right, outside the gap line) over every
    ambiguous stretch; a stretch of one pose is a dot."""
    by_id = {r.id: r for r in topo.roads}
    label: str | None = f"ambiguous: a look-alike elsewhere ({100 * unique.share:.0f} % of road poses)"
    for st in unique.stretches:
        road = by_id[st.road]
        pts = _road_polyline(road, min(st.s_start, st.s_end), max(st.s_start, st.s_end))
        off = road.width * 0.42 * (-1 if st.direction == "+" else 1)
        shifted = _offset_polyline(pts, off)
        if len(shifted) == 1 or np.allclose(shifted[0], shifted[-1]):
            ax.plot([shifted[0][0]], [shifted[0][1]], marker=".", ms=3, color="#c51162", zorder=6, label=label)
        else:
            ax.plot(shifted[:, 0], shifted[:, 1], color="#c51162", lw=1.0, ls=(0, (2, 1)), zorder=6, label=label)
        label = None


def _road_polyline(road: object, s0: float, s1: float) -> np.ndarray:
    """Points of the road's centre line between arc lengths s0 and s1."""
    pts = []
    acc = 0.0
    for seg in road.segments:  # type: ignore[attr-defined]
        a, b = acc, acc + seg.length
        lo, hi = max(s0, a), min(s1, b)
        if hi >= lo:
            d = np.array(seg.direction)
            pts.append(np.asarray(seg.a) + (lo - a) * d)
            pts.append(np.asarray(seg.a) + (hi - a) * d)
        acc = b
    return np.array(pts, dtype=float).reshape(-1, 2)


def _offset_polyline(pts: np.ndarray, off: float) -> np.ndarray:
    """Shift each piece of an axis-parallel polyline to its left by ``off`` (negative: right)."""
    if len(pts) < 2:
        return pts
    out = pts.copy()
    for k in range(0, len(pts) - 1, 2):
        d = pts[k + 1] - pts[k]
        n = np.hypot(*d)
        if n == 0:
            continue
        left = np.array([-d[1], d[0]]) / n
        out[k] += off * left
        out[k + 1] += off * left
    return out
