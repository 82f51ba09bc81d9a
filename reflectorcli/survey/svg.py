"""The survey drawing as hand-written SVG: byte-stable, fast for 16,000 reflectors, no fonts baked in.

The drawing is written directly rather than through matplotlib so that every reflector is one
element that can be found again (``<circle class="refl" id="refl-<seq>" data-id="<id>">``),
coordinates are exact map coordinates, and a 16,000-reflector site renders in well under a
second.

Frame
    The geometry group carries ``transform="matrix(100 0 0 -100 tx ty)"``: inside it, every
    coordinate is the map coordinate in metres, exactly as in the layout (x right, y up), so a
    reader recovers positions without rounding. Text sits outside that group (so it is not
    mirrored) in the viewBox frame, whose unit is the centimetre with y down. Printed at 100 %
    (``width``/``height`` in millimetres) the drawing is at **1:100**.

Contents
    road corridors and centre lines, obstacles, reflectors as circles at their true diameter
    with a thin locating ring and their id, the dashed tie lines ("dimensions") from each
    reflector to its two nearest reference points with the distance written at the middle,
    reference points (triangles) and named nodes (dots) with their ids, calibration nodes
    (green squares), spots left empty on purpose (``omit``, orange crosses), a scale bar and a
    north arrow. North is the map's +y axis: the map file carries no compass bearing, so the
    arrow says ``N (map +y)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from xml.sax.saxutils import escape, quoteattr

import numpy as np
from numpy.typing import NDArray

from reflectorcli.model.topology import fmt_num
from reflectorcli.survey.plan import SurveyPlan

__all__ = ["UNIT_PER_M", "PRINT_SCALE", "survey_svg", "svg_drawing", "nice_length"]

#: viewBox units per metre (the viewBox unit is the centimetre).
UNIT_PER_M = 100.0
#: The drawing prints at 1:PRINT_SCALE when ``width``/``height`` are honoured.
PRINT_SCALE = 100
#: paper millimetres per viewBox unit at the print scale (1 m -> 1000/PRINT_SCALE mm)
_MM_PER_UNIT = 1000.0 / PRINT_SCALE / UNIT_PER_M

_STYLE = (
    ".corr{fill:#e8eef7;stroke:none}"
    ".cl{fill:none;stroke:#7a93b8;stroke-width:0.02}"
    ".obs{stroke:none;opacity:0.85}"
    ".obs-shelf{fill:#b5895a}.obs-wall{fill:#555555}.obs-column{fill:#333333}.obs-other{fill:#888888}"
    ".refl{fill:#c62828;stroke:none}"
    ".ring{fill:none;stroke:#c62828;stroke-width:0.01}"
    ".extra{fill:#6a1b9a}"
    # solid, not dashed: a print engine expands every dash of a 100 m tie into its own segment
    ".dim{fill:none;stroke:#1565c0;stroke-width:0.008;opacity:0.35}"
    # a tie to an already-mounted reflector (no reference point on a clear line within reach)
    ".dim-refl{stroke:#ef6c00;opacity:0.6}.dimt-refl{fill:#e65100}"
    ".calib{fill:none;stroke:#2e7d32;stroke-width:0.015}"
    ".omit{fill:none;stroke:#ff6f00;stroke-width:0.02}"
    ".refpt{fill:#0d47a1;stroke:none}"
    ".nodept{fill:#0d47a1;stroke:none}"
    "text{font-family:DejaVu Sans,Arial,Helvetica,sans-serif;fill:#212121}"
    ".lbl{fill:#7f0000}.dimt{fill:#1565c0}.reft{fill:#0d47a1;font-weight:bold}"
    ".title{font-weight:bold}"
    ".bar0{fill:#212121;stroke:#212121}.bar1{fill:#ffffff;stroke:#212121}"
)


def nice_length(limit: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``limit`` (for a scale bar).

    >>> nice_length(7.3), nice_length(0.9), nice_length(25)
    (5.0, 0.5, 20.0)
    """
    if not (limit > 0 and math.isfinite(limit)):
        return 1.0
    k = math.floor(math.log10(limit))
    for m in (5.0, 2.0, 1.0):
        v = m * 10.0**k
        if v <= limit * (1 + 1e-12):
            return float(fmt_num(v))
    return float(fmt_num(10.0 ** (k - 1) * 5))


def _u(v: float) -> str:
    """A viewBox coordinate (cm) to the millimetre."""
    text = f"{v:.1f}"
    if text.endswith(".0"):
        text = text[:-2]
    return "0" if text == "-0" else text


def _m(v: float) -> str:
    return fmt_num(v)


class _Frame:
    """Map metres <-> viewBox units for one drawing window."""

    def __init__(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.x0, self.y0, self.x1, self.y1 = x0, y0, x1, y1

    def u(self, x: float) -> float:
        return (x - self.x0) * UNIT_PER_M

    def v(self, y: float) -> float:
        return (self.y1 - y) * UNIT_PER_M

    @property
    def width(self) -> float:
        return (self.x1 - self.x0) * UNIT_PER_M

    @property
    def height(self) -> float:
        return (self.y1 - self.y0) * UNIT_PER_M


def _in_box(xy: NDArray[np.float64], box: tuple[float, float, float, float]) -> NDArray[np.bool_]:
    x0, y0, x1, y1 = box
    return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)


def _overlaps(b: Sequence[float], box: tuple[float, float, float, float]) -> bool:
    return not (b[2] < box[0] or b[0] > box[2] or b[3] < box[1] or b[1] > box[3])


def _clip(x0: float, y0: float, x1: float, y1: float,
          box: tuple[float, float, float, float]) -> tuple[float, float, float, float] | None:
    """The part of segment (x0, y0)-(x1, y1) inside ``box`` (Liang-Barsky), or None.

    >>> _clip(0, 0, 10, 0, (-1, -1, 4, 1))
    (0.0, 0.0, 4.0, 0.0)
    >>> _clip(5, 5, 6, 6, (0, 0, 1, 1)) is None
    True
    """
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 - box[0]), (dx, box[2] - x0), (-dy, y0 - box[1]), (dy, box[3] - y0)):
        if p == 0:
            if q < 0:
                return None
            continue
        t = q / p
        if p < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    return (x0 + t0 * dx, y0 + t0 * dy, x0 + t1 * dx, y0 + t1 * dy)


def svg_drawing(plan: SurveyPlan, *, window: tuple[float, float, float, float] | None = None,
                rows: Iterable[int] | None = None, labels: bool = True, dimensions: bool = True,
                title: str | None = None, furniture: bool = True, id_prefix: str = "",
                zones: bool = False) -> str:
    """One ``<svg>`` element of the survey drawing.

    Parameters
    ----------
    plan
        The survey plan (walking order, ties, zones).
    window
        Map area ``(x0, y0, x1, y1)`` in metres to draw; default the whole plan with a margin.
        Roads and obstacles are clipped by the viewBox; reflectors outside are left out.
    rows
        Walking-order rows to draw as reflectors (default: every row inside the window).
    labels, dimensions
        Write reflector ids; draw tie lines with their lengths.
    title
        Text of the title line; default the map name and reflector count.
    furniture
        Draw the title, scale bar and north arrow in a band around the map area.
    id_prefix
        Prefix of every element id, so several drawings can share one HTML page.
    zones
        Outline the sheet zones (html pages) with their names, for an overview.
    """
    p = id_prefix
    topo = plan.topo
    spacing = topo.lattice.spacing
    if window is None:
        window = plan.bounds(margin=max(1.0, 2 * spacing))
    wx0, wy0, wx1, wy1 = (float(v) for v in window)
    size = max(wx1 - wx0, wy1 - wy0, 1.0)
    band = max(1.2 * spacing, 0.035 * size) if furniture else 0.0
    frame = _Frame(wx0, wy0 - band, wx1, wy1 + band)
    box = (wx0, wy0, wx1, wy1)
    font = 10.0 * spacing  # 0.1 grid spacing, in cm
    w_mm, h_mm = frame.width * _MM_PER_UNIT, frame.height * _MM_PER_UNIT
    parts: list[str] = [
        f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" viewBox="0 0 {_u(frame.width)} '
        f'{_u(frame.height)}" width="{_u(w_mm)}mm" height="{_u(h_mm)}mm" '
        f'data-map={quoteattr(plan.layout.map_name)} data-scale="1:{PRINT_SCALE}">',
        f"<style>{_STYLE}</style>",
        f'<clipPath id="{p}mapclip"><rect x="0" y="{_u(frame.v(wy1))}" width="{_u(frame.width)}" '
        f'height="{_u((wy1 - wy0) * UNIT_PER_M)}"/></clipPath>',
        f'<g clip-path="url(#{p}mapclip)">',
        f'<g id="{p}geometry" transform="matrix({_m(UNIT_PER_M)} 0 0 {_m(-UNIT_PER_M)} '
        f'{_u(-wx0 * UNIT_PER_M)} {_u(frame.y1 * UNIT_PER_M)})">',
    ]

    # roads: corridors under centre lines
    parts.append(f'<g id="{p}roads">')
    for seg in topo.segments:
        b = seg.corridor().bounds
        if _overlaps(b, box):
            parts.append(f'<rect class="corr" x="{_m(b[0])}" y="{_m(b[1])}" width="{_m(b[2] - b[0])}" '
                         f'height="{_m(b[3] - b[1])}"/>')
    for road in topo.roads:
        xs = [p[0] for p in road.points]
        ys = [p[1] for p in road.points]
        if _overlaps((min(xs), min(ys), max(xs), max(ys)), box):
            pts = " ".join(f"{_m(x)},{_m(y)}" for x, y in road.points)
            parts.append(f'<polyline class="cl" data-road={quoteattr(road.id)} points="{pts}"/>')
    parts.append("</g>")

    parts.append(f'<g id="{p}obstacles">')
    for ob in topo.obstacles:
        if _overlaps(ob.polygon.bounds, box):
            pts = " ".join(f"{_m(x)},{_m(y)}" for x, y in list(ob.polygon.exterior.coords)[:-1])
            parts.append(f'<polygon class="obs obs-{ob.kind}" data-id={quoteattr(ob.id)} points="{pts}"/>')
    parts.append("</g>")

    # which rows: every reflector inside the window unless told
    if rows is None:
        sel = np.flatnonzero(_in_box(plan.xy, box)) if len(plan) else np.zeros(0, dtype=np.int64)
    else:
        sel = np.asarray(sorted(set(int(r) for r in rows)), dtype=np.int64)
    xy = plan.xy
    radius = plan.layout.diameter / 2
    ring = max(0.12 * spacing, 2.5 * radius)
    r_txt, ring_txt = _m(radius), _m(ring)

    if dimensions and len(plan):
        parts.append(f'<g id="{p}dimensions">')
        for row in sel.tolist():
            x, y = xy[row]
            for j in range(2):
                rp = plan.tie_point(row, j)
                if rp is None:
                    continue
                tie = _clip(x, y, rp.x, rp.y, box)
                if tie is not None:  # the reflector is inside the window, so only the far end is cut
                    # a tie to a mounted reflector is dashed and names it with its sequence number
                    cls, extra = ("dim dim-refl", f' data-seq="{rp.seq}"') if rp.kind == "reflector" else ("dim", "")
                    parts.append(f'<line class="{cls}" x1="{_m(tie[0])}" y1="{_m(tie[1])}" x2="{_m(tie[2])}" '
                                 f'y2="{_m(tie[3])}" data-ref={quoteattr(rp.id)}{extra}/>')
        parts.append("</g>")

    omitted = [d for d in plan.layout.dropped if d.reason == "omit"]
    if omitted:
        parts.append(f'<g id="{p}omitted">')
        h = ring
        for d in omitted:
            if _in_box(np.array([[d.x, d.y]]), box)[0]:
                parts.append(f'<path class="omit" d="M{_m(d.x - h)},{_m(d.y - h)}L{_m(d.x + h)},{_m(d.y + h)}'
                             f'M{_m(d.x - h)},{_m(d.y + h)}L{_m(d.x + h)},{_m(d.y - h)}"/>')
        parts.append("</g>")

    cal = plan.calibration_xy
    if len(cal):
        parts.append(f'<g id="{p}calibration">')
        half = 0.15 * spacing
        for x, y in cal[_in_box(cal, box)].tolist():
            parts.append(f'<rect class="calib" x="{_m(x - half)}" y="{_m(y - half)}" width="{_m(2 * half)}" '
                         f'height="{_m(2 * half)}"/>')
        parts.append("</g>")

    parts.append(f'<g id="{p}reflectors">')
    layout = plan.layout
    for row in sel.tolist():
        k = int(plan.order[row])
        x, y = xy[row]
        cls = "refl extra" if layout.side[k] in ("extra", "surveyed") else "refl"
        parts.append(f'<circle class="ring" cx="{_m(x)}" cy="{_m(y)}" r="{ring_txt}"/>'
                     f'<circle class="{cls}" id="{p}refl-{row + 1}" data-id={quoteattr(layout.ids[k])} '
                     f'data-seq="{row + 1}" cx="{_m(x)}" cy="{_m(y)}" r="{r_txt}"/>')
    parts.append("</g>")

    refs_in = [r for r in plan.refs if wx0 <= r.x <= wx1 and wy0 <= r.y <= wy1]
    parts.append(f'<g id="{p}references">')
    tri = 0.2 * spacing
    for rp in refs_in:
        if rp.kind == "reference":
            parts.append(f'<path class="refpt" d="M{_m(rp.x)},{_m(rp.y + tri)}L{_m(rp.x - 0.87 * tri)},'
                         f'{_m(rp.y - 0.5 * tri)}L{_m(rp.x + 0.87 * tri)},{_m(rp.y - 0.5 * tri)}Z"/>')
        else:
            parts.append(f'<circle class="nodept" cx="{_m(rp.x)}" cy="{_m(rp.y)}" r="{_m(0.08 * spacing)}"/>')
    parts.append("</g>")
    parts.append("</g>")  # geometry

    # text, in the unflipped viewBox frame
    if labels and len(sel):
        parts.append(f'<g id="{p}ids" font-size="{_u(font)}">')
        off = ring + 0.02 * spacing
        for row in sel.tolist():
            k = int(plan.order[row])
            x, y = xy[row]
            parts.append(f'<text class="lbl" x="{_u(frame.u(x + off))}" y="{_u(frame.v(y + off))}">'
                         f"{escape(layout.ids[k])}</text>")
        parts.append("</g>")
    if dimensions and len(sel):
        parts.append(f'<g id="{p}dimension-text" font-size="{_u(0.7 * font)}" text-anchor="middle">')
        for row in sel.tolist():
            x, y = xy[row]
            for j in range(2):
                rp = plan.tie_point(row, j)
                if rp is None:
                    continue
                # a third of the way from the reflector, so labels of neighbours do not pile up on the reference
                mx, my = x + (rp.x - x) / 3, y + (rp.y - y) / 3
                if rp.kind == "reflector":  # measured from the reflector mounted as number seq
                    parts.append(f'<text class="dimt dimt-refl" x="{_u(frame.u(mx))}" y="{_u(frame.v(my))}">'
                                 f"#{rp.seq}: {plan.tie_dist[row, j]:.3f}</text>")
                else:
                    parts.append(f'<text class="dimt" x="{_u(frame.u(mx))}" y="{_u(frame.v(my))}">'
                                 f"{plan.tie_dist[row, j]:.3f}</text>")
        parts.append("</g>")
    if refs_in:
        parts.append(f'<g id="{p}reference-ids" font-size="{_u(1.3 * font)}">')
        for rp in refs_in:
            parts.append(f'<text class="reft" x="{_u(frame.u(rp.x + 0.25 * spacing))}" '
                         f'y="{_u(frame.v(rp.y - 0.1 * spacing))}">{escape(rp.id)}</text>')
        parts.append("</g>")
    if zones and plan.zones:
        parts.append(f'<g id="{p}zones" font-size="{_u(2.5 * font)}">')
        for z in plan.zones:
            zx0, zy0, zx1, zy1 = z.bounds
            parts.append(f'<rect x="{_u(frame.u(zx0))}" y="{_u(frame.v(zy1))}" width="{_u((zx1 - zx0) * UNIT_PER_M)}" '
                         f'height="{_u((zy1 - zy0) * UNIT_PER_M)}" fill="none" stroke="#6d4c41" '
                         f'stroke-width="{_u(0.2 * font)}" stroke-dasharray="{_u(2 * font)} {_u(font)}"/>'
                         f'<text x="{_u(frame.u(zx0) + font)}" y="{_u(frame.v(zy1) + 3 * font)}" fill="#6d4c41">'
                         f"{escape(z.name)}</text>")
        parts.append("</g>")
    parts.append("</g>")  # clip

    if furniture:
        parts += _furniture(plan, frame, box, band, len(sel), title, p)
    parts.append("</svg>")
    return "".join(parts)


def _furniture(plan: SurveyPlan, frame: _Frame, box: tuple[float, float, float, float], band: float,
               shown: int, title: str | None, p: str) -> list[str]:
    """Title above the map area; scale bar (left) and north arrow (right) below it."""
    wx0, wy0, wx1, wy1 = box
    bu = band * UNIT_PER_M
    if title is None:
        title = f"{plan.layout.map_name}: {len(plan):,} reflectors"
    rest = f" · {shown:,} shown · scale 1:{PRINT_SCALE} at 100 % · metres"
    # shrink the title until it fits the width (0.6 em per character is generous for sans fonts)
    fs = min(0.38 * bu, 0.92 * frame.width / (0.6 * (len(title) + len(rest))))
    small = min(0.3 * bu, 1.1 * fs)
    out = [f'<rect x="0" y="{_u(frame.v(wy1))}" width="{_u(frame.width)}" '
           f'height="{_u((wy1 - wy0) * UNIT_PER_M)}" fill="none" stroke="#9e9e9e" stroke-width="{_u(0.03 * bu)}"/>']
    out.append(f'<text class="title" x="{_u(0.02 * frame.width)}" y="{_u(0.62 * bu)}" '
               f'font-size="{_u(fs)}">{escape(title)}<tspan font-weight="normal">{escape(rest)}</tspan></text>')
    # scale bar: four equal parts, alternately filled, in the bottom band on the left
    length = nice_length((wx1 - wx0) / 4)
    y_bar = frame.v(wy0) + 0.2 * bu
    hb = 0.16 * bu
    x_bar = 0.02 * frame.width + 0.3 * small
    step = length / 4 * UNIT_PER_M
    out.append(f'<g id="{p}scale-bar" data-length-m="{fmt_num(length)}" font-size="{_u(small)}">')
    for i in range(4):
        out.append(f'<rect class="bar{i % 2}" x="{_u(x_bar + i * step)}" y="{_u(y_bar)}" width="{_u(step)}" '
                   f'height="{_u(hb)}" stroke-width="{_u(0.02 * bu)}"/>')
    for i, lab in ((0, "0"), (4, f"{fmt_num(length)} m")):
        out.append(f'<text x="{_u(x_bar + i * step)}" y="{_u(y_bar + hb + 1.1 * small)}" '
                   f'text-anchor="middle">{lab}</text>')
    out.append("</g>")
    # north arrow in the bottom band on the right, pointing to map +y
    top = frame.v(wy0) + 0.1 * bu
    bot = frame.v(wy0) + 0.9 * bu
    hw = 0.14 * bu
    ax = frame.width - 0.02 * frame.width - hw
    notch = top + 0.7 * (bot - top)
    out.append(f'<g id="{p}north-arrow" font-size="{_u(small)}">'
               f'<path d="M{_u(ax)},{_u(top)}L{_u(ax + hw)},{_u(bot)}L{_u(ax)},{_u(notch)}'
               f'L{_u(ax - hw)},{_u(bot)}Z" fill="#212121"/>'
               f'<text x="{_u(ax - 1.6 * hw)}" y="{_u(top + 0.65 * (bot - top))}" text-anchor="end">'
               f"N (map +y)</text></g>")
    return out


def survey_svg(plan: SurveyPlan) -> str:
    """The standalone survey drawing: an XML declaration and one ``<svg>`` of the whole site."""
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + svg_drawing(plan) + "\n"
