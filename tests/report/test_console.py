"""FitTable: what a person reads fits the width and never loses a character of a number."""

from __future__ import annotations

import io

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rich.cells import cell_len
from rich.console import Console
from rich.text import Text

from reflectorcli.report.console import FitTable


def render(table: FitTable, width: int) -> str:
    console = Console(width=width, record=True, color_system=None, file=io.StringIO())
    console.print(table)
    return console.export_text()


def table_of(ncols: int, values: list[str], *, key: str = "mission") -> FitTable:
    t = FitTable(title="errors, mm", keys=1)
    t.add_column("leg")
    for k in range(ncols):
        t.add_column(f"figure {k} p95", justify="right")
    t.add_row(key, *values)
    t.add_row(Text("all", style="bold"), *reversed(values), end_section=True)
    return t


@settings(max_examples=60, deadline=None)
@given(width=st.integers(30, 160), values=st.lists(
    st.floats(-1e6, 1e6, allow_nan=False).map(lambda v: f"{v:,.1f}"), min_size=1, max_size=16))
def test_every_value_is_printed_whole_within_the_width(width, values):
    text = render(table_of(len(values), values), width)
    assert "…" not in text
    assert all(cell_len(line.rstrip()) <= width for line in text.splitlines())
    cells = {c.strip() for line in text.splitlines() for c in line.split("│")}
    assert set(values) <= cells


def test_a_wide_table_is_stacked_with_its_key_column_repeated():
    values = [f"{1000 + k:.1f}" for k in range(10)]
    text = render(table_of(10, values), 60)
    assert text.count("(continued,") >= 1
    assert text.count("mission") == text.count("(continued,") + 1  # the row's name in every part
    wide = render(table_of(10, values), 200)
    assert "(continued," not in wide and wide.count("mission") == 1


def test_prose_wraps_at_its_spaces_numbers_do_not():
    t = FitTable()
    t.add_column("scan")
    t.add_column("hidden", justify="right")
    t.add_column("reason")
    t.add_row("0", "114 / 114", "fewer than two reflectors associated with the prior " * 2)
    text = render(t, 40)
    assert "114 / 114" in text and "…" not in text
    assert "reflectors" in text and all(cell_len(line.rstrip()) <= 40 for line in text.splitlines())


@pytest.mark.parametrize("cell, width", [("[green]yes[/]", 3), (Text("no"), 2), ("[not markup", 11)])
def test_markup_is_measured_as_printed(cell, width):
    t = FitTable()
    t.add_column("ok")
    t.add_row(cell)
    assert t.widths([0], 80) == [max(width, 2) + 2]
