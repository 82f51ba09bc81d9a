"""What kind of input a file is, told from its first bytes, so that a file given in the wrong
place is named ("this is a scans file; locate takes LAYOUT SCANS.json") instead of drowning the
user in the schema errors of the kind that was expected.

:func:`sniff` looks at a path (at most :data:`HEAD_BYTES` of it; a folder by its
``metadata.yaml``) and returns one of :data:`KINDS` or None when it cannot tell; it never raises.
:func:`refuse_other_kind` raises a located :class:`~reflectorcli.errors.InputError` when a file
is clearly of another kind than the one a reader expects, and does nothing otherwise (the reader
then reports the file's own problems).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Final

from reflectorcli.errors import InputError

__all__ = ["KINDS", "HEAD_BYTES", "sniff", "describe", "refuse_other_kind"]

#: Bytes read from the start of a file to tell its kind.
HEAD_BYTES: Final = 16384

#: Each kind: what to call it, and where it goes (the command that takes it).
KINDS: Final[dict[str, tuple[str, str]]] = {
    "map": ("a map file", "commands take it first: `reflectorcli check MAP`, `layout MAP`, `survey MAP`"),
    "mission": ("a mission file", "`reflectorcli run MISSION` (or tune, batch) takes it"),
    "layout": ("a layout file", "`reflectorcli check MAP --layout LAYOUT` and `locate LAYOUT SCANS.json` take it"),
    "scans": ("a scans file (SCANS.json)", "`reflectorcli locate LAYOUT SCANS.json` takes it"),
    "dxf": ("a DXF drawing", "`reflectorcli import-dxf PLAN.dxf -o MAP.yaml --grid-m S` makes a map of it"),
    "bag": ("a ROS bag", "`reflectorcli scan BAG` and `map-reflectors BAG --map MAP` take it"),
    "lidar-csv": ("a lidar log (CSV)", "`reflectorcli scan LOG.csv` takes it"),
    "measured": ("a measured-positions sheet (CSV)", "`reflectorcli survey MAP --check MEASURED.csv` takes it"),
}

_YAML_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*:", re.MULTILINE)


def _head(path: Path) -> bytes | None:
    try:
        with path.open("rb") as fh:
            return fh.read(HEAD_BYTES)
    except OSError:
        return None


def sniff(path: str | os.PathLike[str]) -> str | None:
    """The kind of the file (or folder) at ``path``, one of :data:`KINDS`, or None.

    >>> sniff("maps/paper-1m.yaml"), sniff("missions/pick-run.yaml"), sniff("maps/small-warehouse.dxf")
    ('map', 'mission', 'dxf')
    """
    p = Path(path)
    if p.is_dir():
        return "bag" if (p / "metadata.yaml").is_file() else None
    head = _head(p)
    if not head:
        return None
    if head.startswith((b"#ROSBAG", b"\x89MCAP")):
        return "bag"
    if head.startswith(b"SQLite format 3\x00") and (p.parent / "metadata.yaml").is_file():
        return "bag"
    if head.startswith(b"AutoCAD Binary DXF"):
        return "dxf"
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff")
    lines = [ln.strip() for ln in text.splitlines()]
    if len(lines) >= 2 and lines[0] == "0" and lines[1] == "SECTION":
        return "dxf"
    stripped = text.lstrip()
    if stripped.startswith("{") or stripped.startswith("["):
        # JSON: a scans file has its "scans" list (a YAML flow mapping would start so too)
        return "scans" if re.match(r'\{\s*"scans"\s*:', stripped) else None
    first = next((ln for ln in lines if ln and not ln.startswith("#")), "")
    columns = {c.strip().lower() for c in re.split(r"[,;]", first)}
    if {"angle_deg", "range_m"} <= columns:
        return "lidar-csv"
    if "id" in columns and ({"x", "y"} <= columns or {"x_m", "y_m"} <= columns) and ":" not in first:
        return "measured"
    keys = set(_YAML_KEY.findall(text))
    if re.search(r"^kind:\s*[\"']?reflectorcli/layout", text, re.MULTILINE):
        return "layout"
    if "grid" in keys and "roads" in keys:
        return "map"
    if "map" in keys and keys & {"goals", "jobs", "start"}:
        return "mission"
    return None


def describe(kind: str) -> str:
    """``"a scans file (SCANS.json)"`` for ``"scans"``."""
    return KINDS[kind][0]


def refuse_other_kind(path: str | os.PathLike[str], expected: str | tuple[str, ...], *,
                      takes: str | None = None) -> None:
    """:class:`InputError` when ``path`` is clearly another kind of input than ``expected`` (one
    kind or several).

    ``takes`` says what the command wanted (``"locate takes LAYOUT SCANS.json"``); without it the
    message names the kind expected.

    >>> refuse_other_kind("maps/paper-1m.yaml", "scans", takes="locate takes LAYOUT SCANS.json")
    Traceback (most recent call last):
    ...
    reflectorcli.errors.InputError: maps/paper-1m.yaml:4: grid: this is a map file, not a scans file (SCANS.json); locate takes LAYOUT SCANS.json
        hint: commands take it first: `reflectorcli check MAP`, `layout MAP`, `survey MAP`
    """
    wanted_kinds = (expected,) if isinstance(expected, str) else expected
    kind = sniff(path)
    if kind is None or kind in wanted_kinds:
        return
    names = " or ".join(describe(k) for k in wanted_kinds)
    wanted = takes or f"{names} is expected here"
    line, key = _telltale(Path(path), kind)
    raise InputError.single(str(path), f"this is {describe(kind)}, not {names}; {wanted}", line=line, path=key,
                            hint=KINDS[kind][1])


#: The key that gives a YAML or JSON kind away, where the message points.
_TELLTALE = {"layout": "kind", "mission": "map", "map": "grid", "scans": "scans"}


def _telltale(path: Path, kind: str) -> tuple[int, str]:
    key = _TELLTALE.get(kind)
    head = _head(path) if key is not None and not path.is_dir() else None
    if key is None or not head:
        return 1, "<file>"
    text = head.decode("utf-8", errors="replace")
    found = re.search(rf'^"?{key}"?\s*:' if kind != "scans" else rf'"{key}"\s*:', text, re.MULTILINE)
    if found is None:
        return 1, "<file>"
    return text.count("\n", 0, found.start()) + 1, key
