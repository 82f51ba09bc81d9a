"""MEASURED.csv: as-built reflector positions from the installer's survey.

At least the columns ``id,x,y`` (map metres; other columns are ignored, so the csv survey sheet
itself, with ``x`` and ``y`` overwritten, is a valid input). A row with both ``x`` and ``y``
blank means "not found on site".
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectorcli.errors import InputError, Issue, did_you_mean
from reflectorcli.io.files import read_text
from reflectorcli.units import MAX_COORD_M

__all__ = [
    "MEASURED_COLUMNS",
    "Measured",
    "parse_measured",
    "read_measured",
]


#: Columns MEASURED.csv must have.
MEASURED_COLUMNS = ("id", "x", "y")


@dataclass(frozen=True, eq=False)
class Measured:
    """Rows of a MEASURED.csv: ids, positions (NaN, NaN when not found on site), source lines."""

    file: str
    ids: tuple[str, ...]
    xy: NDArray[np.float64]
    lines: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.ids)




# ----------------------------------------------------------------------------- reading MEASURED.csv


def parse_measured(text: str, *, file: str = "<measured>") -> Measured:
    """Parse MEASURED.csv text; every problem is reported at once as ``file:line: column: message``.

    The first non-empty line that is not a ``#`` comment is the header. Column names are
    matched case-insensitively; ``id``, ``x`` and ``y`` are required, others are ignored.

    Examples
    --------
    >>> m = parse_measured("id,x,y\\nR_0.5_0.5,0.51,0.5\\nR_1.5_0.5,,\\n")
    >>> m.ids, m.xy[0].tolist(), bool(np.isnan(m.xy[1]).all())
    (('R_0.5_0.5', 'R_1.5_0.5'), [0.51, 0.5], True)
    """
    if text.startswith("\ufeff"):  # spreadsheet programs like to add a byte-order mark
        text = text[1:]
    issues: list[Issue] = []
    reader = csv.reader(io.StringIO(text, newline=""))
    header: list[str] | None = None
    col: dict[str, int] = {}
    ids: list[str] = []
    xs: list[float] = []
    ys: list[float] = []
    lines: list[int] = []
    first_line: dict[str, int] = {}
    try:
        for row in reader:
            line = reader.line_num
            if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [c.strip().lower() for c in row]
                if len(row) == 1 and ";" in row[0]:
                    raise InputError([Issue(file, line, "<header>", "columns are separated by ';', not ','",
                                            "export the spreadsheet as CSV with commas")])
                for name in MEASURED_COLUMNS:
                    if name in header:
                        col[name] = header.index(name)
                    else:
                        guess = did_you_mean(name, header)
                        hint = (f"did you mean '{guess}'?" if guess else
                                f"the header must name the columns {', '.join(MEASURED_COLUMNS)}")
                        issues.append(Issue(file, line, name, f"missing column '{name}'", hint))
                dups = sorted({c for c in header if c and header.count(c) > 1} & set(MEASURED_COLUMNS))
                for name in dups:
                    issues.append(Issue(file, line, name, f"column '{name}' appears more than once"))
                if issues:
                    raise InputError(issues)
                continue
            if len(row) < len(header) and len(row) <= max(col.values()):
                issues.append(Issue(file, line, "<row>", f"row has {len(row)} fields, the header has {len(header)}",
                                    "a comma is missing, or the row was cut short"))
                continue
            rid = row[col["id"]].strip()
            if not rid:
                issues.append(Issue(file, line, "id", "empty id", "every row needs the reflector's id"))
                continue
            if rid in first_line:
                issues.append(Issue(file, line, "id", f"duplicate id '{rid}'",
                                    f"already measured on line {first_line[rid]}"))
                continue
            vals: list[float] = []
            bad = False
            cells = [row[col["x"]].strip(), row[col["y"]].strip()]
            if (cells[0] == "") != (cells[1] == ""):
                blank = "x" if cells[0] == "" else "y"
                issues.append(Issue(file, line, blank, f"'{blank}' is blank but the other coordinate is not",
                                    "blank both x and y for a reflector that was not found"))
                continue
            for name, cell in zip(("x", "y"), cells):
                if cell == "":
                    vals.append(math.nan)
                    continue
                try:
                    v = float(cell)
                except ValueError:
                    hint = ("use a point as the decimal separator" if "," in cell
                            else "a number of metres, e.g. 12.503")
                    issues.append(Issue(file, line, name, f"not a number: '{cell}'", hint))
                    bad = True
                    continue
                if not math.isfinite(v):
                    issues.append(Issue(file, line, name, f"not a finite number: '{cell}'"))
                    bad = True
                    continue
                if abs(v) > MAX_COORD_M:
                    issues.append(Issue(file, line, name, f"{cell} m is not a position in a building",
                                        f"map coordinates are metres, at most {MAX_COORD_M:,.0f} from the origin; "
                                        "was it written in millimetres?"))
                    bad = True
                    continue
                vals.append(v)
            if bad:
                continue
            first_line[rid] = line
            ids.append(rid)
            xs.append(vals[0])
            ys.append(vals[1])
            lines.append(line)
    except csv.Error as exc:
        issues.append(Issue(file, reader.line_num or 1, "<row>", f"CSV syntax error: {exc}",
                            "check the quotes on this line"))
    if header is None and not issues:
        issues.append(Issue(file, 1, "<file>", "no header and no rows",
                            f"the first line names the columns, e.g. '{','.join(MEASURED_COLUMNS)}'"))
    if issues:
        raise InputError(issues)
    xy = np.column_stack([np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)]).reshape(-1, 2)
    return Measured(file=file, ids=tuple(ids), xy=xy, lines=tuple(lines))


def read_measured(path: str | os.PathLike[str]) -> Measured:
    """Read MEASURED.csv from ``path``; see :func:`parse_measured`."""
    from reflectorcli.io.kinds import refuse_other_kind

    file = str(path)
    text = read_text(path, "measured positions file", hint="save the spreadsheet as 'CSV UTF-8'")
    refuse_other_kind(path, "measured", takes="survey --check takes MEASURED.csv")
    return parse_measured(text, file=file)

