"""Survey sheets for installers: the walking order, tie distances, zones, and the csv/imk texts.

A :class:`SurveyPlan` is the layout arranged for the people who build it: every reflector gets a
sequence number in **walking order**, the distances to the **two nearest reference points**
(the map's ``references`` and its named nodes) so it can be placed with a tape measure, and the
**zone** (map tile) of the printed sheet it is on. The five sheet formats are rendered from the
plan: ``csv`` and ``imk`` here, ``svg`` in :mod:`.survey_svg`, ``html`` in :mod:`.survey_html`,
``dxf`` in :mod:`.survey_dxf`. :func:`write_survey` writes any of them atomically; every output
is byte-deterministic (no dates, no random ids) so sheets diff cleanly.

Walking order
    Roads are taken in map order. Each road is walked out and back: out along the side on the
    walker's left, back along the other side, so the installer always has the reflectors on the
    left hand and ends near where the road was entered. A road is entered from whichever end is
    nearer to the last reflector mounted. A reflector belongs to the road the layout credits it
    to (a shared corner goes to the first road in map order); one with no road (extra or
    surveyed reflectors) goes to the nearest road.

Zones
    The sheet is cut into tiles of ``zone_size`` metres (default 24 m x 16 m: with its margin a
    zone's drawing is about 26 m wide, 260 mm at 1:100, an A4 landscape page) anchored at the whole-metre corner south-west of the
    reflectors. Tiles are named like a map grid: a column letter from the west (A, B, ...,
    Z, AA, ...) and a row number from the south (1, 2, ...), e.g. ``B3``. Tiles without a
    reflector are left out; zones are listed in the order the walk first enters them.

IMK (SICK NAV350 reflector layout)
    One landmark per line, ``globID x_mm y_mm type subtype size_mm layer``, integers separated
    by single spaces, ``\\n`` line ends, header lines starting with ``#`` (map, units, counts).
    What is known from public sources: SICK's own ROS driver ``sick_scan_xd`` loads a NAV350
    layout from an imk file (``readNAVIMKfile`` in ``sick_nav_scandata_parser.cpp``, launch
    option ``nav_set_landmark_layout_by_imk_file``); it skips empty lines, lines starting with
    ``#`` and a line starting with ``globID``, needs at least seven whitespace-separated
    integers per landmark and reads them as globID (16 bit), x_mm and y_mm (32 bit signed),
    type (8 bit), subtype (16 bit), size_mm (16 bit) and one or more layer ids (16 bit each),
    then sends them to the sensor with ``mNLAYAddLandmark``. :func:`read_imk` reads exactly
    that way. What is *not* in those sources is the meaning of the type and subtype codes
    (SICK documents them in the NAV350 telegram listing, which is not public); see below.
    Choices made here:

    - ``globID`` is the reflector's sequence number in walking order (1-based), the ``seq``
      column of the csv and html sheets, so the controller's landmark ids and the installer's
      sheet agree. It is a 16-bit field: more than 65,535 reflectors are refused.
    - ``x_mm``, ``y_mm`` are map coordinates rounded to the nearest millimetre (the sensor's
      layout frame is taken to be the map frame).
    - ``type`` :data:`IMK_TYPE_CYLINDER` (2) and ``subtype`` :data:`IMK_SUBTYPE_DEFAULT` (1) are
      written for the cylindrical pole reflectors of this method. The values are an assumption
      (type 2 = cylindrical, as the sensor's reflector-type setting ``NLMDReflType`` is
      commonly used), not verified against SICK's listing: check them against a layout
      exported by SOPAS ET and override with ``--imk-type``/``--imk-subtype`` if they differ.
    - ``size_mm`` is the reflector's diameter in millimetres.
    - ``layer`` is one layer id, 0 by default (``sick_scan_xd``'s default ``nav_curr_layer``).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray

from ..errors import UsageError
from ..layout import Layout
from ..topology import Road, Topology, fmt_num
from ..yamlio import atomic_write

__all__ = [
    "SURVEY_FORMATS",
    "CSV_COLUMNS",
    "DEFAULT_ZONE_SIZE",
    "IMK_TYPE_CYLINDER",
    "IMK_SUBTYPE_DEFAULT",
    "IMK_MAX_GLOB_ID",
    "RefPoint",
    "Zone",
    "SurveyPlan",
    "survey_plan",
    "parse_formats",
    "survey_csv",
    "survey_imk",
    "ImkLandmark",
    "read_imk",
    "render_survey",
    "survey_file_name",
    "write_survey",
]

#: Sheet formats, in the order they are written.
SURVEY_FORMATS = ("csv", "html", "svg", "dxf", "imk")
#: Columns of the csv sheet: the reflector, then the two tape measurements (reference id and
#: straight-line distance in metres), then the sequence number in walking order and the zone.
CSV_COLUMNS = ("id", "x", "y", "height_m", "diameter_m", "road", "node", "side",
               "ref1", "ref1_dist_m", "ref2", "ref2_dist_m", "seq", "zone")
#: Zone (sheet tile) size in metres, width along x and height along y.
DEFAULT_ZONE_SIZE = (24.0, 16.0)
#: IMK landmark type and subtype written for cylindrical pole reflectors (see module notes).
IMK_TYPE_CYLINDER = 2
IMK_SUBTYPE_DEFAULT = 1
#: globID is a 16-bit field in the sensor.
IMK_MAX_GLOB_ID = 65_535


@dataclass(frozen=True)
class RefPoint:
    """A point an installer measures from: a map reference (column, wall mark) or a named node."""

    id: str
    x: float
    y: float
    #: ``"reference"`` (the map's ``references``) or ``"node"`` (a named topology node)
    kind: str


@dataclass(frozen=True, eq=False)
class Zone:
    """One tile of the printed sheet and the rows (walking-order positions) on it."""

    name: str
    bounds: tuple[float, float, float, float]
    rows: NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class SurveyPlan:
    """A layout in walking order with tie distances and zones; rows are walking-order positions.

    Row ``k`` is reflector ``order[k]`` of :attr:`layout`; its sequence number is ``k + 1``.
    """

    topo: Topology
    layout: Layout
    #: layout index of each row
    order: NDArray[np.int64]
    #: ``"out"`` or ``"back"``: the leg of the road's walk each row is mounted on
    leg: tuple[str, ...]
    #: index into :attr:`topo.roads` of the road each row is walked with
    walk_road: NDArray[np.int64]
    refs: tuple[RefPoint, ...]
    #: (rows, 2) index into :attr:`refs` of the nearest and second-nearest reference, -1 if none
    tie_ref: NDArray[np.int64]
    #: (rows, 2) distances in metres to those references, NaN if none
    tie_dist: NDArray[np.float64]
    zones: tuple[Zone, ...]
    #: zone index (into :attr:`zones`) of each row
    zone_of_row: NDArray[np.int64]
    zone_size: tuple[float, float]

    def __len__(self) -> int:
        return len(self.order)

    @cached_property
    def ids(self) -> tuple[str, ...]:
        return tuple(self.layout.ids[k] for k in self.order)

    @cached_property
    def xy(self) -> NDArray[np.float64]:
        """Reflector positions, (rows, 2), walking order."""
        return np.ascontiguousarray(self.layout.xy[self.order]).reshape(-1, 2)

    @cached_property
    def seq(self) -> NDArray[np.int64]:
        return np.arange(1, len(self.order) + 1, dtype=np.int64)

    def road(self, row: int) -> str | None:
        return self.layout.road[int(self.order[row])]

    def node(self, row: int) -> str | None:
        return self.layout.node[int(self.order[row])]

    def side(self, row: int) -> str:
        return self.layout.side[int(self.order[row])]

    def zone_name(self, row: int) -> str:
        return self.zones[int(self.zone_of_row[row])].name

    def ties(self, row: int) -> list[tuple[RefPoint, float]]:
        """The (reference, distance) pairs of one row, nearest first."""
        out = []
        for j in range(2):
            r = int(self.tie_ref[row, j])
            if r >= 0:
                out.append((self.refs[r], float(self.tie_dist[row, j])))
        return out

    @cached_property
    def walk_length_m(self) -> float:
        """Straight-line length of the walk from reflector to reflector, metres."""
        if len(self.order) < 2:
            return 0.0
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum())

    @cached_property
    def calibration_xy(self) -> NDArray[np.float64]:
        pts = [(self.topo.node(n).x, self.topo.node(n).y) for n in self.layout.calibration_nodes
               if n in self.topo.node_index]
        return np.array(pts, dtype=float).reshape(-1, 2)

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """Bounding box of roads, obstacles, reflectors and reference points."""
        parts = [np.asarray(self.topo.bounds()).reshape(2, 2)]
        if len(self.order):
            parts.append(self.xy)
        if self.refs:
            parts.append(np.array([(r.x, r.y) for r in self.refs], dtype=float))
        pts = np.vstack(parts)
        x0, y0 = pts.min(axis=0)
        x1, y1 = pts.max(axis=0)
        return (float(x0) - margin, float(y0) - margin, float(x1) + margin, float(y1) + margin)


# ----------------------------------------------------------------------------- building the plan


def _project(road: Road, pts: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arc length along ``road`` and signed offset (left of travel positive) of each point."""
    n = len(pts)
    best = np.full(n, np.inf)
    s_out = np.zeros(n)
    d_out = np.zeros(n)
    offset = 0.0
    for seg in road.segments:
        a = np.asarray(seg.a, dtype=float)
        u = np.asarray(seg.direction, dtype=float)
        lft = np.asarray(seg.left, dtype=float)
        rel = pts - a
        t = np.clip(rel @ u, 0.0, seg.length)
        dist = np.hypot(*(rel - t[:, None] * u).T) if n else np.zeros(0)
        better = dist < best - 1e-9  # the first segment wins a tie (a corner point)
        best = np.where(better, dist, best)
        s_out = np.where(better, offset + t, s_out)
        d_out = np.where(better, rel @ lft, d_out)
        offset += seg.length
    return s_out, d_out


def _assign_roads(topo: Topology, layout: Layout) -> NDArray[np.int64]:
    """Road index of every reflector: the credited road, else the nearest one (first on ties)."""
    road_index = {r.id: i for i, r in enumerate(topo.roads)}
    out = np.array([road_index.get(r, -1) if r is not None else -1 for r in layout.road], dtype=np.int64)
    lost = np.flatnonzero(out < 0)
    if len(lost):
        lines = np.array([r.line for r in topo.roads], dtype=object)
        pts = shapely.points(layout.xy[lost])
        for chunk in range(0, len(lost), 4096):
            sl = slice(chunk, chunk + 4096)
            dist = shapely.distance(pts[sl][:, None], lines[None, :])
            out[lost[sl]] = np.argmin(dist, axis=1)
    return out


def _walking_order(topo: Topology, layout: Layout) -> tuple[NDArray[np.int64], list[str], NDArray[np.int64]]:
    n = len(layout)
    if n == 0:
        return np.zeros(0, dtype=np.int64), [], np.zeros(0, dtype=np.int64)
    road_of = _assign_roads(topo, layout)
    by_road: dict[int, NDArray[np.int64]] = {}
    order_roads = np.argsort(road_of, kind="stable")
    splits = np.flatnonzero(np.diff(road_of[order_roads])) + 1
    for grp in np.split(order_roads, splits):
        by_road[int(road_of[grp[0]])] = grp
    order: list[NDArray[np.int64]] = []
    legs: list[str] = []
    roads_of_rows: list[NDArray[np.int64]] = []
    pos = np.asarray(topo.roads[0].points[0], dtype=float)
    for ri, road in enumerate(topo.roads):
        members = by_road.get(ri)
        if members is None:
            continue
        pts = layout.xy[members]
        s, d = _project(road, pts)
        first = np.asarray(road.points[0], dtype=float)
        last = np.asarray(road.points[-1], dtype=float)
        if np.hypot(*(pos - last)) < np.hypot(*(pos - first)) - 1e-9:
            s, d = road.length - s, -d
        s = np.round(s, 6)
        out_mask = d >= 0
        out_idx, back_idx = members[out_mask], members[~out_mask]
        # sort keys: arc length, then layout order (deterministic ties)
        out_sorted = out_idx[np.lexsort((out_idx, s[out_mask]))]
        back_sorted = back_idx[np.lexsort((back_idx, -s[~out_mask]))]
        seq = np.concatenate([out_sorted, back_sorted])
        order.append(seq)
        legs += ["out"] * len(out_sorted) + ["back"] * len(back_sorted)
        roads_of_rows.append(np.full(len(seq), ri, dtype=np.int64))
        pos = layout.xy[seq[-1]]
    return np.concatenate(order), legs, np.concatenate(roads_of_rows)


def _reference_points(topo: Topology) -> tuple[RefPoint, ...]:
    refs = [RefPoint(r.id, float(r.x), float(r.y), "reference") for r in topo.references]
    refs += [RefPoint(n.id, float(n.x), float(n.y), "node") for n in topo.nodes if n.id != n.lattice_id]
    return tuple(refs)


def _col_name(i: int) -> str:
    """Spreadsheet-style column letters: 0 -> A, 25 -> Z, 26 -> AA."""
    name = ""
    i += 1
    while i:
        i, rem = divmod(i - 1, 26)
        name = chr(ord("A") + rem) + name
    return name


def _zones(xy: NDArray[np.float64], size: tuple[float, float]) -> tuple[tuple[Zone, ...], NDArray[np.int64]]:
    if not len(xy):
        return (), np.zeros(0, dtype=np.int64)
    zw, zh = size
    x0 = math.floor(float(xy[:, 0].min()))
    y0 = math.floor(float(xy[:, 1].min()))
    col = np.floor((xy[:, 0] - x0) / zw + 1e-9).astype(np.int64)
    row = np.floor((xy[:, 1] - y0) / zh + 1e-9).astype(np.int64)
    key = col * (int(row.max()) + 1) + row
    # zones in the order the walk first enters them
    _, first = np.unique(key, return_index=True)
    zones: list[Zone] = []
    zone_of_row = np.zeros(len(xy), dtype=np.int64)
    for zi, k in enumerate(sorted(first.tolist())):
        c, r = int(col[k]), int(row[k])
        rows = np.flatnonzero(key == key[k])
        zone_of_row[rows] = zi
        bx, by = x0 + c * zw, y0 + r * zh
        zones.append(Zone(f"{_col_name(c)}{r + 1}", (bx, by, bx + zw, by + zh), rows))
    return tuple(zones), zone_of_row


def survey_plan(topo: Topology, layout: Layout, *,
                zone_size: tuple[float, float] = DEFAULT_ZONE_SIZE) -> SurveyPlan:
    """Arrange ``layout`` for installers: walking order, tie distances and zones.

    Parameters
    ----------
    topo
        The map the layout belongs to (roads for the walk, references and named nodes for ties).
    layout
        The reflectors to survey, generated (:func:`~reflectorcli.layout.generate_layout`) or
        loaded from a layout file.
    zone_size
        Width and height in metres of the sheet tiles used for the html page breaks.

    Examples
    --------
    >>> from reflectorcli.topology import load_map
    >>> from reflectorcli.layout import generate_layout
    >>> topo = load_map("maps/paper-1m.yaml")
    >>> plan = survey_plan(topo, generate_layout(topo))
    >>> plan.ids[:2], plan.leg[:1]
    (('R_-0.5_0.5', 'R_0.5_0.5'), ('out',))
    >>> [(r.id, round(d, 3)) for r, d in plan.ties(0)]
    [('CHG1', 0.707), ('COL-A1', 2.236)]
    """
    if not (zone_size[0] > 0 and zone_size[1] > 0 and all(map(math.isfinite, zone_size))):
        raise UsageError(f"zone size must be two positive numbers of metres, got {zone_size}")
    order, legs, walk_road = _walking_order(topo, layout)
    refs = _reference_points(topo)
    n = len(order)
    tie_ref = np.full((n, 2), -1, dtype=np.int64)
    tie_dist = np.full((n, 2), np.nan)
    xy = layout.xy[order].reshape(-1, 2)
    if refs and n:
        ref_xy = np.array([(r.x, r.y) for r in refs], dtype=float)
        k = min(2, len(refs))
        rank = np.arange(len(refs))
        step = max(1, 2_000_000 // len(refs))
        for lo in range(0, n, step):
            p = xy[lo:lo + step]
            dist = np.hypot(p[:, None, 0] - ref_xy[None, :, 0], p[:, None, 1] - ref_xy[None, :, 1])
            # nearest first; equal distances (to the nanometre) go to the earlier reference
            idx = np.lexsort((np.broadcast_to(rank, dist.shape), np.round(dist, 9)), axis=1)[:, :k]
            tie_ref[lo:lo + step, :k] = idx
            tie_dist[lo:lo + step, :k] = np.take_along_axis(dist, idx, axis=1)
    zones, zone_of_row = _zones(xy, zone_size)
    return SurveyPlan(topo=topo, layout=layout, order=order, leg=tuple(legs), walk_road=walk_road,
                      refs=refs, tie_ref=tie_ref, tie_dist=tie_dist, zones=zones,
                      zone_of_row=zone_of_row, zone_size=(float(zone_size[0]), float(zone_size[1])))


# ----------------------------------------------------------------------------- csv and imk


def _csv_field(value: str) -> str:
    if any(c in value for c in ',"\n\r'):
        return '"' + value.replace('"', '""') + '"'
    return value


def _mm(v: float) -> str:
    """A length in metres to the millimetre, without a trailing '-0.000'."""
    text = f"{v:.3f}"
    return "0.000" if text == "-0.000" else text


def survey_csv(plan: SurveyPlan) -> str:
    """The csv sheet: one row per reflector in walking order, columns :data:`CSV_COLUMNS`.

    Positions are written exactly (shortest form); tie distances to the millimetre. The file is
    also a valid ``MEASURED.csv`` for the as-built check: overwrite ``x`` and ``y`` with what was
    measured, blank both for a reflector that was not found.
    """
    lines = [",".join(CSV_COLUMNS)]
    height = fmt_num(plan.layout.height)
    diameter = fmt_num(plan.layout.diameter)
    for row in range(len(plan)):
        k = int(plan.order[row])
        x, y = plan.layout.xy[k]
        ties = plan.ties(row)
        tie_cells: list[str] = []
        for j in range(2):
            if j < len(ties):
                tie_cells += [ties[j][0].id, _mm(ties[j][1])]
            else:
                tie_cells += ["", ""]
        cells = [plan.layout.ids[k], fmt_num(x), fmt_num(y), height, diameter,
                 plan.layout.road[k] or "", plan.layout.node[k] or "", plan.layout.side[k],
                 *tie_cells, str(row + 1), plan.zone_name(row)]
        lines.append(",".join(_csv_field(c) for c in cells))
    return "\n".join(lines) + "\n"


def survey_imk(plan: SurveyPlan, *, layer: int = 0, landmark_type: int = IMK_TYPE_CYLINDER,
               subtype: int = IMK_SUBTYPE_DEFAULT) -> str:
    """The SICK NAV350 reflector layout (``.imk``) text; see the module notes for the choices.

    Raises :class:`~reflectorcli.errors.UsageError` when the layout has more reflectors than
    the sensor's 16-bit landmark ids allow, or a field is out of its range.
    """
    n = len(plan)
    if n > IMK_MAX_GLOB_ID:
        raise UsageError(f"the layout has {n:,} reflectors; a SICK reflector layout holds at most "
                         f"{IMK_MAX_GLOB_ID:,}", hint="survey the site in parts (one map per area)")
    if not 0 <= layer <= 65_535:
        raise UsageError(f"imk layer must be 0..65535, got {layer}")
    if not 0 <= landmark_type <= 255 or not 0 <= subtype <= 65_535:
        raise UsageError("imk landmark type must be 0..255 and subtype 0..65535")
    size_mm = int(round(plan.layout.diameter * 1000))
    mm = np.rint(plan.xy * 1000.0).astype(np.int64) if n else np.zeros((0, 2), dtype=np.int64)
    if n and np.abs(mm).max() > 2**31 - 1:
        raise UsageError("a reflector lies more than 2,147 km from the origin; imk coordinates are 32-bit mm")
    lines = [
        f"# reflector layout (landmark layout) for SICK NAV350 laser positioning: map {plan.layout.map_name}",
        "# written by reflectorcli survey; globID = seq of the installer's sheet (walking order)",
        f"# units: mm; type {landmark_type} subtype {subtype} (cylindrical pole reflector), "
        f"size = diameter; layer {layer}",
        f"# reflectors: {n}",
        "# globID x_mm y_mm type subtype size_mm layer",
    ]
    tail = f" {landmark_type} {subtype} {size_mm} {layer}"
    lines += [f"{i + 1} {int(mm[i, 0])} {int(mm[i, 1])}{tail}" for i in range(n)]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class ImkLandmark:
    glob_id: int
    x_mm: int
    y_mm: int
    type: int
    subtype: int
    size_mm: int
    layers: tuple[int, ...]


def read_imk(text: str, *, file: str = "<imk>") -> list[ImkLandmark]:
    """Parse an imk text the way SICK's public driver does: skip ``#`` and ``globID`` lines.

    Raises :class:`~reflectorcli.errors.InputError` for a line with fewer than seven fields or a
    field that is not an integer (the driver would skip such a line silently).
    """
    from ..errors import InputError, Issue

    out: list[ImkLandmark] = []
    issues: list[Issue] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#") or line.startswith("globID"):
            continue
        fields = line.split()
        if len(fields) < 7:
            issues.append(Issue(file, lineno, "<line>", f"needs at least 7 fields, has {len(fields)}"))
            continue
        try:
            vals = [int(f) for f in fields]
        except ValueError:
            issues.append(Issue(file, lineno, "<line>", "fields must be whole numbers"))
            continue
        out.append(ImkLandmark(vals[0], vals[1], vals[2], vals[3], vals[4], vals[5], tuple(vals[6:])))
    if issues:
        raise InputError(issues)
    return out


# ----------------------------------------------------------------------------- writing


def parse_formats(values: Iterable[str] | None) -> tuple[str, ...]:
    """``--format`` values (repeated or comma-separated) -> known formats in canonical order."""
    from ..errors import did_you_mean

    wanted: set[str] = set()
    for value in values or ():
        for part in value.split(","):
            name = part.strip().lower()
            if not name:
                continue
            if name not in SURVEY_FORMATS:
                guess = did_you_mean(name, SURVEY_FORMATS)
                raise UsageError(f"unknown survey format '{name}'" + (f" (did you mean '{guess}'?)" if guess else ""),
                                 hint=f"formats: {', '.join(SURVEY_FORMATS)}")
            wanted.add(name)
    return tuple(f for f in SURVEY_FORMATS if f in wanted)


_SAFE = re.compile(r"[^A-Za-z0-9_.\-]+")


def survey_file_name(map_name: str, fmt: str) -> str:
    """``<map name>.survey.<fmt>``, with characters unsafe in file names replaced by ``_``."""
    stem = _SAFE.sub("_", map_name).strip("._") or "map"
    return f"{stem}.survey.{fmt}"


def render_survey(plan: SurveyPlan, fmt: str, *, imk_layer: int = 0, imk_type: int = IMK_TYPE_CYLINDER,
                  imk_subtype: int = IMK_SUBTYPE_DEFAULT) -> bytes:
    """One sheet format as bytes (UTF-8 text, or the DXF file)."""
    if fmt == "csv":
        return survey_csv(plan).encode("utf-8")
    if fmt == "imk":
        return survey_imk(plan, layer=imk_layer, landmark_type=imk_type, subtype=imk_subtype).encode("utf-8")
    if fmt == "svg":
        from .survey_svg import survey_svg

        return survey_svg(plan).encode("utf-8")
    if fmt == "html":
        from .survey_html import survey_html

        return survey_html(plan).encode("utf-8")
    if fmt == "dxf":
        from .survey_dxf import survey_dxf

        return survey_dxf(plan)
    raise UsageError(f"unknown survey format '{fmt}'", hint=f"formats: {', '.join(SURVEY_FORMATS)}")


def write_survey(plan: SurveyPlan, formats: Sequence[str], out_dir: str | os.PathLike[str], *,
                 imk_layer: int = 0, imk_type: int = IMK_TYPE_CYLINDER,
                 imk_subtype: int = IMK_SUBTYPE_DEFAULT) -> list[tuple[str, Path, int]]:
    """Render every format first, then write each file atomically into ``out_dir``.

    Returns ``(format, path, bytes)`` per file. Nothing is written when a format cannot be
    rendered (for instance imk for a layout too large for the sensor).
    """
    rendered = [(fmt, render_survey(plan, fmt, imk_layer=imk_layer, imk_type=imk_type, imk_subtype=imk_subtype))
                for fmt in formats]
    out = Path(out_dir)
    written = []
    for fmt, data in rendered:
        path = out / survey_file_name(plan.layout.map_name, fmt)
        atomic_write(path, data)
        written.append((fmt, path, len(data)))
    return written
