"""Terminal summaries (rich renderables) of library results. Builds renderables; never prints.

:class:`FitTable` is the table of every command's terminal output: it never cuts a number. At
render time it knows the terminal's width; a header wraps at its spaces, and when the columns
still do not fit, they are stacked: the table is printed as several tables one under the other,
each repeating the key columns (the row's name), each within the width.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from rich.cells import cell_len
from rich.console import Console, ConsoleOptions, Group, RenderableType
from rich.table import Table
from rich.text import Text

from reflectorcli.errors import group_lines
from reflectorcli.model.layout import Layout
from reflectorcli.model.topology import Topology, fmt_num

__all__ = ["layout_summary", "FitTable"]

Justify = Literal["default", "left", "center", "right", "full"]


@dataclass
class _Col:
    header: str
    justify: Justify
    style: str | None
    no_wrap: bool


@dataclass
class _Row:
    cells: tuple[RenderableType, ...]
    end_section: bool
    style: str | None


def _cell_width(cell: RenderableType, wrap: bool) -> int:
    """Narrowest width that cuts nothing of a cell (a str or a Text): its widest line, or with
    ``wrap`` its longest word (prose wraps at spaces; a number has none). Other renderables: 1."""
    if isinstance(cell, str):
        try:
            plain = Text.from_markup(cell).plain  # rich renders a str cell's markup: "[green]yes[/]" is 3 wide
        except Exception:  # not valid markup: rich prints it as it is
            plain = cell
    elif isinstance(cell, Text):
        plain = cell.plain
    else:
        return 1
    # only prose wraps (at its spaces): "114 / 114" or "CHG1 → P1" are kept whole
    parts = plain.split() if wrap and any(c.isalpha() for c in plain) and len(plain.split()) > 2 else plain.split("\n")
    return max((cell_len(p) for p in parts), default=0)


class FitTable:
    """A rich table that fits the console's width without cutting a cell: headers wrap at their
    spaces, and when that is not enough the columns are stacked in several tables, each with the
    first ``keys`` columns again. Same ``add_column`` / ``add_row`` as :class:`rich.table.Table`.

    >>> import io
    >>> from rich.console import Console
    >>> t = FitTable(title="demo", keys=1)
    >>> t.add_column("leg", justify="left")
    >>> for k in range(8):
    ...     t.add_column(f"figure {k} mm")
    >>> t.add_row("mission", *(f"{1234.5 + k:.1f}" for k in range(8)))
    >>> console = Console(width=40, record=True, color_system=None, file=io.StringIO())
    >>> console.print(t)
    >>> text = console.export_text()
    >>> "…" in text, all(f"{1234.5 + k:.1f}" in text for k in range(8))
    (False, True)
    """

    def __init__(self, title: str | None = None, *, keys: int = 1, show_edge: bool = False,
                 title_justify: Justify = "left", **table_options: Any) -> None:
        self.title = title
        self.keys = keys
        self.show_edge = show_edge
        self.title_justify: Justify = title_justify
        self.table_options = table_options
        self.columns: list[_Col] = []
        self.rows: list[_Row] = []

    def add_column(self, header: str = "", *, justify: Justify = "left", style: str | None = None,
                   no_wrap: bool = False) -> None:
        self.columns.append(_Col(header, justify, style, no_wrap))

    def add_row(self, *cells: RenderableType, end_section: bool = False, style: str | None = None) -> None:
        self.rows.append(_Row(tuple(cells), end_section, style))

    @property
    def row_count(self) -> int:
        return len(self.rows)

    def _needs(self) -> list[int]:
        """Narrowest width of each column (padding included) that cuts no cell and no header word."""
        needs = []
        for k, col in enumerate(self.columns):
            cells = [_cell_width(r.cells[k], not col.no_wrap) for r in self.rows if k < len(r.cells)]
            words = col.header.split() if not col.no_wrap else [col.header]
            needs.append(max([*cells, *(cell_len(w) for w in words), 1]) + 2)
        return needs

    def _naturals(self) -> list[int]:
        """Width of each column (padding included) with its header and every cell on one line."""
        out = []
        for k, col in enumerate(self.columns):
            cells = [_cell_width(r.cells[k], False) for r in self.rows if k < len(r.cells)]
            out.append(max([*cells, cell_len(col.header), 1]) + 2)
        return out

    def widths(self, indices: Sequence[int], width: int) -> list[int]:
        """Widths (padding included) of the columns ``indices`` in ``width``: each at its natural
        width, the ones with the most to spare narrowed first, never below what they need."""
        needs, naturals = self._needs(), self._naturals()
        alloc = [max(naturals[k], needs[k]) for k in indices]
        floor = [needs[k] for k in indices]
        over = sum(alloc) + max(len(alloc) - 1, 0) - width
        while over > 0:
            spare = [a - f for a, f in zip(alloc, floor)]
            j = max(range(len(alloc)), key=lambda i: spare[i])
            if spare[j] <= 0:
                break
            alloc[j] -= 1
            over -= 1
        return alloc

    def groups(self, width: int) -> list[list[int]]:
        """Column indices of each stacked table within ``width`` (the key columns in each)."""
        needs = self._needs()
        keys = list(range(min(self.keys, len(self.columns))))
        key_w = sum(needs[k] for k in keys) + max(len(keys) - 1, 0)
        groups: list[list[int]] = []
        current: list[int] = []
        used = key_w
        for k in range(len(keys), len(self.columns)):
            extra = needs[k] + (1 if (keys or current) else 0)
            if current and used + extra > width:
                groups.append(keys + current)
                current, used = [], key_w
                extra = needs[k] + (1 if keys else 0)
            current.append(k)
            used += extra
        if current or not groups:
            groups.append(keys + current)
        return groups

    def _table(self, indices: Sequence[int], title: str | None, width: int) -> Table:
        table = Table(title=title, title_justify=self.title_justify, show_edge=self.show_edge, **self.table_options)
        for k, w in zip(indices, self.widths(indices, width)):
            col = self.columns[k]
            table.add_column(col.header, justify=col.justify, style=col.style, no_wrap=col.no_wrap, width=w - 2)
        for row in self.rows:
            table.add_row(*(row.cells[k] if k < len(row.cells) else "" for k in indices),
                          end_section=row.end_section, style=row.style)
        return table

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> Iterator[RenderableType]:
        groups = self.groups(options.max_width)
        for n, indices in enumerate(groups):
            title = self.title if n == 0 else (f"(continued, {n + 1} of {len(groups)})" if self.title else None)
            yield self._table(indices, title, options.max_width)


def layout_summary(topo: Topology, layout: Layout, *, max_rows: int = 40, elapsed_s: float | None = None) -> RenderableType:
    """Counts per road, dropped spots and calibration nodes of a layout."""
    counts = layout.counts_per_road()
    head = Text.assemble(
        ("Layout ", "bold"), (topo.name, "bold cyan"), "  ",
        f"{len(layout):,} reflectors · {len(topo.nodes):,} nodes · {len(topo.roads):,} roads · "
        f"{topo.road_length:,.0f} m of road · {len(layout.calibration_nodes):,} calibration nodes",
        *((f" · {elapsed_s:.2f} s",) if elapsed_s is not None else ()),
    )
    roads = FitTable(title="Reflectors per road", title_justify="left", show_edge=False)
    roads.add_column("road")
    roads.add_column("length m", justify="right")
    roads.add_column("nodes", justify="right")
    roads.add_column("reflectors", justify="right")
    roads.add_column("calibration nodes", justify="right")
    calib = set(layout.calibration_nodes)
    shown = topo.roads if len(topo.roads) <= max_rows else topo.roads[: max_rows - 1]
    for road in shown:
        nodes = {n for s in road.segments for n in s.nodes}
        ids = {topo.node(n).id for n in nodes}
        roads.add_row(road.id, fmt_num(road.length), str(len(nodes)), str(counts.get(road.id, 0)),
                      str(len(ids & calib)))
    if len(shown) < len(topo.roads):
        rest = topo.roads[len(shown):]
        roads.add_row(f"… {len(rest)} more", fmt_num(sum(r.length for r in rest)), "",
                      str(sum(counts.get(r.id, 0) for r in rest)), "")
    if "(extra)" in counts:
        roads.add_row("(extra)", "", "", str(counts["(extra)"]), "")

    parts: list[RenderableType] = [head, roads]
    by_reason = layout.dropped_by_reason()
    if layout.dropped:
        drops = FitTable(title=f"Dropped spots ({len(layout.dropped)}: "
                            + ", ".join(f"{n} {r}" for r, n in by_reason.items() if n) + ")",
                      title_justify="left", show_edge=False)
        for col in ("x", "y", "reason", "by", "road", "node"):
            drops.add_column(col, justify="right" if col in "xy" else "left")
        for d in layout.dropped[:max_rows]:
            drops.add_row(fmt_num(d.x), fmt_num(d.y), d.reason, d.by or "", d.road, d.node)
        if len(layout.dropped) > max_rows:
            drops.add_row("…", "", f"{len(layout.dropped) - max_rows} more (see --json)", "", "", "")
        parts.append(drops)
    else:
        parts.append(Text("No spot dropped: every planned reflector is placed.", style="green"))

    starts = FitTable(title="Start nodes (calibration nodes with a role)", title_justify="left", show_edge=False)
    starts.add_column("node")
    starts.add_column("x", justify="right")
    starts.add_column("y", justify="right")
    starts.add_column("roles")
    named = [(n, r) for n, r in layout.start_roles if r != ("return_path",)]
    for n, r in named[:max_rows]:
        node = topo.node(n)
        starts.add_row(n, fmt_num(node.x), fmt_num(node.y), ", ".join(r))
    others = len(layout.start_roles) - len(named)
    if others:
        starts.add_row(f"+ {others:,}", "", "", "other calibration nodes (return_path)")
    parts.append(starts)
    for w in group_lines([f"warning: {w}" for w in layout.warnings]):
        parts.append(Text(w, style="yellow"))
    return Group(*parts)
