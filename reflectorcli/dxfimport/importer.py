"""One drawing to the pieces of a map: obstacles, roads, references, and what was left out.

:func:`import_drawing` reads the DXF, sorts its entities by the role of their layer and turns
each into map geometry (see :mod:`.shapes`, :mod:`.roads`). Nothing on a layer that has a role
is dropped silently: it is in the map or in :attr:`DxfImport.left_out` with its handle, layer and
reason. Entities on other layers, and annotations (texts, dimensions), are counted only.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import shapely

from ..errors import InputError, Issue
from .model import DxfImport, LayerUse, LeftOut, Note, Outline, RefMark, RoadLine, Source
from .options import KINDS, ImportOptions, Roles, drawing_scale, resolve_roles
from .reader import ANNOTATIONS, layer_names, read_drawing, walk, xdata_strings
from .repeats import find_runs
from .roads import corridor_width, snap_road
from .shapes import Frame, as_rect, chain_pieces, clean_ring, entity_shape, ring_problem

__all__ = ["DxfInputError", "import_drawing"]

Pt = tuple[float, float]

_ID_OK = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")
#: A label (TEXT) names the nearest survey mark within this many metres.
LABEL_RADIUS_M = 1.0
#: Entity types that mark a survey point on the references layer.
_MARKS = ("POINT", "INSERT", "CIRCLE")
_ROAD_TYPES = ("LINE", "LWPOLYLINE", "POLYLINE")


class DxfInputError(InputError):
    """The drawing cannot make a map (nothing usable, no road): one message, then the entities it is about."""

    def __init__(self, file: str, message: str, hint: str | None = None,
                 left_out: Sequence[LeftOut] = ()) -> None:
        self.file, self.message, self.hint, self.left_out = file, message, hint, tuple(left_out)
        self.issues = (Issue(file, 1, "<file>", message, hint),)
        lines = [f"{file}: {message}"] + ([f"    hint: {hint}"] if hint else [])
        lines += [lo.located(file) for lo in self.left_out]
        Exception.__init__(self, "\n".join(lines))


def _valid_id(text: str | None) -> str | None:
    if not text:
        return None
    t = re.sub(r"[^A-Za-z0-9_.\-]+", "-", text.strip()).strip("-.")[:64]
    return t if t and _ID_OK.match(t) else None


def import_drawing(path: str | os.PathLike[str], opts: ImportOptions) -> DxfImport:
    """Read the drawing at ``path`` into map pieces.

    Raises :class:`~reflectorcli.errors.InputError` when the file is not a readable DXF or
    gives no map (no entities, no usable road), :class:`~reflectorcli.errors.UsageError` when
    the options name layers the drawing does not have.
    """
    file = str(path)
    doc = read_drawing(path)
    names = layer_names(doc)
    msp = doc.modelspace()
    used = Counter(str(e.dxf.get("layer", "0")).upper() for e in msp)
    for block in doc.blocks:  # layers drawn on only inside blocks are in use too
        if not block.is_any_layout:
            used.update(str(e.dxf.get("layer", "0")).upper() for e in block)
    if not len(msp):
        raise DxfInputError(file, "nothing to import: the drawing's modelspace has no entities",
                            hint="check that the floor plan is in modelspace, not only on a paper-space sheet")
    roles = resolve_roles(opts, names, used)
    insunits = int(doc.header.get("$INSUNITS", 0) or 0)
    unit, scale, unit_warning = drawing_scale(insunits, opts.units)
    frame = Frame(scale, opts.origin)
    notes: list[Note] = [Note(g) for g in roles.guessed]
    if unit_warning:
        notes.append(Note(unit_warning))
    spacing = float(opts.grid_m)

    role_of: dict[str, str] = {roles.roads.upper(): "roads"}
    kind_of: dict[str, str] = {}
    if roles.references:
        role_of[roles.references.upper()] = "references"
    for layer, kind in roles.obstacles:
        role_of[layer.upper()] = "obstacles"
        kind_of[layer.upper()] = kind

    left: list[LeftOut] = []
    entities = Counter[str]()
    ignored = Counter[str]()
    annotations = Counter[str]()  # per layer (upper case)
    outlines: list[Outline] = []
    pieces: dict[str, list[tuple[Source, tuple[Pt, ...]]]] = {}
    road_raw: list[tuple[Source, tuple[Pt, ...], str | None]] = []
    corridors: list[tuple[Source, tuple[float, float, float, float]]] = []
    marks: list[tuple[Source, Pt, str | None, str | None]] = []
    labels: list[tuple[Pt, str, Source]] = []

    def skip(src: Source, why: str) -> None:
        entities[src.layer.upper()] += 1
        if src.layer.upper() in role_of:
            left.append(LeftOut(src, why))

    keep = {roles.references.upper()} if roles.references else set()
    for entity, src in walk(doc, keep, skip):
        lay = src.layer.upper()
        entities[lay] += 1
        role = role_of.get(lay)
        t = src.dxftype
        if role is None:
            continue
        if t in ANNOTATIONS and not (role == "references" and t in ("TEXT", "MTEXT")):
            ignored[t] += 1
            annotations[lay] += 1
            continue
        xd = xdata_strings(entity)
        if role == "obstacles":
            kind = kind_of[lay]
            name = None
            if len(xd) >= 2 and xd[0] in KINDS:
                kind, name = xd[0], _valid_id(xd[1])
            shape = entity_shape(entity, frame)
            if shape.reason is not None:
                left.append(LeftOut(src, shape.reason, shape.hint))
                continue
            if shape.piece:
                pieces.setdefault(src.layer, []).append((src, shape.piece))
            for ring in shape.rings:
                _add_outline(outlines, left, (src,), ring, kind, src.layer, name, shape.how)
        elif role == "roads":
            _road_entity(entity, src, frame, xd, road_raw, corridors, left)
        else:
            _reference_entity(entity, src, frame, xd, marks, labels, left)

    # outlines drawn as separate lines and arcs
    for layer, group in pieces.items():
        closed, loose = chain_pieces(group)
        kind = kind_of[layer.upper()]
        for srcs, ring in closed:
            how = None if len(srcs) == 1 else f"outline of {len(srcs)} pieces"
            _add_outline(outlines, left, srcs, ring, kind, layer, None, how)
        for srcs, a, b in loose:
            what = ("an open polyline" if srcs[0].dxftype in ("LWPOLYLINE", "POLYLINE") and len(srcs) == 1
                    else "an open outline" if len(srcs) > 1 else f"a lone {srcs[0].dxftype.lower()}")
            others = f" (with {len(srcs) - 1} more piece(s))" if len(srcs) > 1 else ""
            for s in srcs:
                left.append(LeftOut(s, f"{what} on an obstacle layer{others}: its ends ({_f(a)}) and ({_f(b)}) do "
                                       "not meet, so it encloses no area",
                                    "close the outline in the drawing (a closed polyline, or lines whose ends meet); "
                                    "a wall drawn as two parallel lines needs its ends closed, or draw it as a "
                                    "wide polyline"))

    outlines = _dedupe(outlines)
    _refuse_budget(file, road_raw, outlines, spacing)
    roads, road_width, width_from = _roads(road_raw, corridors, spacing, opts, left, notes)
    refs, label_srcs = _references(marks, labels, roads, spacing)
    named_by = {id(src) for src in label_srcs}
    for _at, _text, src in labels:
        if id(src) not in named_by:  # a text beside no mark: an annotation like any other
            ignored[src.dxftype] += 1
            annotations[src.layer.upper()] += 1

    kinds_in_order = {layer.upper(): i for i, (layer, _k) in enumerate(roles.obstacles)}
    outlines.sort(key=lambda o: (kinds_in_order.get(o.layer.upper(), 0), _first(o.sources)))
    outlines = _group_outlines(outlines, opts.repeat)
    roads = _group_roads(roads, opts.repeat)
    refs = _group_refs(refs, opts.repeat)
    _assign_ids(outlines, roads, refs)
    outlines_t, roads_t, refs_t = tuple(outlines), tuple(roads), tuple(refs)

    used_sources = Counter(s.layer.upper() for o in outlines for s in o.sources)
    used_sources.update(s.layer.upper() for r in roads for s in r.sources)
    used_sources.update(s.layer.upper() for r in refs for s in r.sources)
    used_sources.update(s.layer.upper() for s in label_srcs)
    lo_count = Counter(lo.source.layer.upper() for lo in left)
    layers = []
    for upper, name in sorted(names.items()):
        role = role_of.get(upper, "ignored")
        layers.append(LayerUse(name, role, kind_of.get(upper), entities[upper], used_sources[upper],
                               lo_count[upper], annotations[upper]))
        if role == "obstacles" and annotations[upper]:
            notes.append(Note(f"layer {name}: {annotations[upper]:,} annotation(s) (TEXT, MTEXT, dimensions) counted, "
                              "not imported: texts are not outlines"))
    unroled = {u: c for u, c in entities.items() if u not in role_of and c}
    for upper, count in sorted(unroled.items()):
        ignored[f"layer {names.get(upper, upper)}"] += count

    if not roads:
        on_roles = sum(entities[u] for u in role_of)
        if not on_roles:
            listed = ", ".join(f"{names.get(u, u)} ({c})" for u, c in sorted(entities.items()))
            raise DxfInputError(file, f"nothing to import: no entities on the roads, obstacle or references layers "
                                      f"({', '.join(sorted(n for n in (roles.roads, roles.references, *(l for l, _ in roles.obstacles)) if n))})",
                                hint=f"entities per layer: {listed}; name the layers with --roads, --obstacles, --references")
        on_roads = [lo for lo in left if lo.source.layer.upper() == roles.roads.upper()]
        raise DxfInputError(file, f"no usable road centre line on layer {roles.roads}: a map needs at least one road",
                            hint="draw road centre lines as LINEs or open polylines along x or y, through lattice "
                                 f"points (multiples of --grid-m {spacing:g} m)"
                                 + ("; left out from the roads layer:" if on_roads else ""),
                            left_out=on_roads)
    stem = Path(file).stem
    # a survey drawing (MAP.survey.dxf) names the map it was drawn from
    name = opts.name or (stem[: -len(".survey")] if stem.endswith(".survey") else stem) or "imported"
    return DxfImport(
        file=file, name=name, units=unit, scale=scale, origin=opts.origin, spacing=spacing,
        road_width=road_width, road_width_from=width_from, obstacles=outlines_t, roads=roads_t,
        references=refs_t, layers=tuple(layers), left_out=tuple(left), notes=tuple(notes),
        ignored=tuple(sorted(ignored.items())),
    )


def _f(p: Pt) -> str:
    from reflectorcli.model.topology import fmt_num

    return f"{fmt_num(p[0])}, {fmt_num(p[1])}"


def _first(sources: Sequence[Source]) -> tuple[int, str]:
    h = sources[0].handle
    try:
        return (int(h, 16), h)
    except ValueError:
        return (1 << 62, h)


def _add_outline(out: list[Outline], left: list[LeftOut], srcs: tuple[Source, ...], ring: Sequence[Pt],
                 kind: str, layer: str, name: str | None, how: str | None) -> None:
    pts = clean_ring(ring)
    problem = ring_problem(pts)
    if problem is not None:
        for s in srcs:
            left.append(LeftOut(s, problem, "an obstacle is a closed outline around an area"))
        return
    poly = shapely.Polygon(pts)
    if not poly.exterior.is_ccw:  # one orientation for every polygon: shapes compare equal when equal
        pts = pts[::-1]
    rect = as_rect(pts)
    out.append(Outline(kind=kind, layer=layer, sources=srcs, points=tuple(pts), rect=rect, name=name, how=how))


def _shape_key(o: Outline) -> tuple[Any, ...]:
    """Kind and shape up to a shift, to 0.1 mm; and the anchor the shift is measured from."""
    if o.rect is not None:
        x0, y0, x1, y1 = o.rect
        return ("rect", o.kind, round(x1 - x0, 4), round(y1 - y0, 4))
    a = _anchor(o)
    k = o.points.index(a)
    rel = tuple((round(p[0] - a[0], 4) + 0.0, round(p[1] - a[1], 4) + 0.0) for p in o.points[k:] + o.points[:k])
    return ("polygon", o.kind, rel)


def _anchor(o: Outline) -> Pt:
    if o.rect is not None:
        return (o.rect[0], o.rect[1])
    return min(o.points, key=lambda p: (round(p[0], 4), round(p[1], 4), p))


def _dedupe(outlines: list[Outline]) -> list[Outline]:
    """One obstacle where the drawing has the same outline twice on one layer (a rack drawn and hatched)."""
    seen: dict[tuple[Any, ...], int] = {}
    out: list[Outline] = []
    for o in outlines:
        a = _anchor(o)
        key = (o.layer.upper(), _shape_key(o), round(a[0], 4), round(a[1], 4))
        if key in seen:
            k = seen[key]
            out[k] = replace(out[k], sources=out[k].sources + o.sources, name=out[k].name or o.name)
            continue
        seen[key] = len(out)
        out.append(o)
    return out


def _group_outlines(outlines: list[Outline], repeat: bool) -> list[Outline]:
    if not repeat:
        return outlines
    groups: list[Outline] = []
    by_layer: dict[str, list[int]] = {}
    for i, o in enumerate(outlines):
        by_layer.setdefault(o.layer.upper(), []).append(i)
    for idx in by_layer.values():
        items = [outlines[i] for i in idx]
        runs = find_runs([_anchor(o) for o in items], [_shape_key(o) for o in items], [o.name for o in items])
        for run in runs:
            first = items[run.members[0]]
            if run.step is None:
                groups.append(first)
                continue
            srcs = tuple(s for m in run.members for s in items[m].sources)
            hows = {items[m].how for m in run.members}
            groups.append(replace(first, sources=srcs, count=len(run.members), step=run.step,
                                  how=first.how if len(hows) == 1 else "mixed: " + ", ".join(sorted(h or "polyline" for h in hows))))
    return groups


def _road_entity(entity: Any, src: Source, frame: Frame, xd: list[str],
                 raw: list[tuple[Source, tuple[Pt, ...], str | None]],
                 corridors: list[tuple[Source, tuple[float, float, float, float]]], left: list[LeftOut]) -> None:
    from ezdxf import path as dxfpath

    t = src.dxftype
    if t not in _ROAD_TYPES:
        left.append(LeftOut(src, f"{t} is not a road centre line; roads are straight LINEs or open polylines",
                            "draw the road's centre line with LINE or PLINE along x or y"))
        return
    try:
        p = dxfpath.make_path(entity)
    except Exception as exc:
        left.append(LeftOut(src, f"cannot read its geometry ({exc})"))
        return
    pts = [frame.to_map(v.x, v.y) for v in p.control_vertices()]
    closed = t == "LWPOLYLINE" and entity.closed or t == "POLYLINE" and entity.is_closed
    if closed:
        rect = as_rect(clean_ring(pts))
        if rect is not None:
            corridors.append((src, rect))
        else:
            left.append(LeftOut(src, "a closed outline on the roads layer that is not a road corridor (a rectangle)",
                                "roads are centre lines; put outlines of other things on their own layers"))
        return
    if p.has_curves:
        left.append(LeftOut(src, "the centre line has arcs; roads run straight along x or y",
                            "draw the road with straight pieces meeting at right angles"))
        return
    name = _valid_id(xd[1]) if len(xd) >= 2 and xd[0] == "road" else None
    raw.append((src, tuple(pts), name))


def _roads(raw: list[tuple[Source, tuple[Pt, ...], str | None]],
           corridors: list[tuple[Source, tuple[float, float, float, float]]], spacing: float,
           opts: ImportOptions, left: list[LeftOut], notes: list[Note]) -> tuple[list[RoadLine], float, str]:
    roads: list[RoadLine] = []
    for src, pts, name in raw:
        sn = snap_road(pts, spacing)
        if sn.reason is not None:
            left.append(LeftOut(src, sn.reason, sn.hint))
            continue
        if sn.moved_m > 1e-6:
            notes.append(Note(f"snapped to the lattice (moved up to {sn.moved_m * 1000:.1f} mm)", src))
        roads.append(RoadLine(src.layer, (src,), sn.points, None, name, sn.moved_m))
    widths: dict[int, list[float]] = {}
    corridor_srcs: dict[int, list[Source]] = {}
    for src, rect in corridors:
        hit = corridor_width(rect, [r.points for r in roads])
        if hit is None:
            left.append(LeftOut(src, "a rectangle on the roads layer that is not centred on a road centre line",
                                "corridor outlines must span a straight piece of a road, centred on it"))
            continue
        widths.setdefault(hit[0], []).append(hit[1])
        corridor_srcs.setdefault(hit[0], []).append(src)
    per_road: dict[int, float] = {}
    for ri, ws in widths.items():
        if len(set(ws)) == 1:
            per_road[ri] = ws[0]
        else:
            notes.append(Note(f"corridors of one road have different widths ({', '.join(f'{w:g}' for w in sorted(set(ws)))} m): "
                              f"the widest, {max(ws):g} m, is used", roads[ri].sources[0]))
            per_road[ri] = max(ws)
    if opts.road_width_m is not None:
        default, width_from = float(opts.road_width_m), "--road-width-m"
    elif per_road:
        counts = Counter(per_road.values())
        default = min(counts, key=lambda w: (-counts[w], w))
        width_from = "corridor outlines on the roads layer"
    else:
        default, width_from = 1.0, "default"
    out = []
    for ri, r in enumerate(roads):
        w = per_road.get(ri)
        srcs = r.sources + tuple(corridor_srcs.get(ri, ()))
        out.append(replace(r, width=None if w is None or w == default else w, sources=srcs))
    return out, default, width_from


def _group_roads(roads: list[RoadLine], repeat: bool) -> list[RoadLine]:
    if not repeat or not roads:
        return roads
    anchors = [r.points[0] for r in roads]
    keys = [(r.width, tuple((round(p[0] - r.points[0][0], 6), round(p[1] - r.points[0][1], 6)) for p in r.points))
            for r in roads]
    out = []
    for run in find_runs(anchors, keys, [r.name for r in roads]):
        first = roads[run.members[0]]
        if run.step is None:
            out.append(first)
        else:
            srcs = tuple(s for m in run.members for s in roads[m].sources)
            out.append(replace(first, sources=srcs, count=len(run.members), step=run.step,
                               snapped_m=max(roads[m].snapped_m for m in run.members)))
    return out


def _group_refs(refs: list[RefMark], repeat: bool) -> list[RefMark]:
    """Rows of survey marks (rack uprights) as one entry with ``repeat``; named nodes stay single."""
    if not repeat or not refs:
        return refs
    keys = [("node", i) if r.node else "mark" for i, r in enumerate(refs)]
    out = []
    for run in find_runs([r.at for r in refs], keys, [r.name for r in refs]):
        first = refs[run.members[0]]
        out.append(first if run.step is None else replace(
            first, count=len(run.members), step=run.step, row=tuple(refs[m].source for m in run.members)))
    return out


def _reference_entity(entity: Any, src: Source, frame: Frame, xd: list[str],
                      marks: list[tuple[Source, Pt, str | None, str | None]], labels: list[tuple[Pt, str, Source]],
                      left: list[LeftOut]) -> None:
    t = src.dxftype
    if t in ("TEXT", "MTEXT"):
        try:
            text = entity.plain_text() if t == "MTEXT" else entity.dxf.text
            ins = entity.dxf.insert
            labels.append((frame.to_map(ins.x, ins.y), str(text).strip(), src))
        except Exception:
            pass
        return
    if t not in _MARKS:
        left.append(LeftOut(src, f"{t} does not mark a point; survey marks are POINTs, block references or circles",
                            "mark each reference with a POINT (or a block) at the surveyed spot"))
        return
    if t == "POINT":
        v = entity.dxf.location
    elif t == "CIRCLE":
        v = entity.ocs().to_wcs(entity.dxf.center)
    else:
        v = entity.ocs().to_wcs(entity.dxf.insert)
    at = frame.to_map(v.x, v.y)
    name, kind = None, None
    if len(xd) >= 2 and xd[0] in ("reference", "node"):
        kind, name = xd[0], xd[1]
    elif t == "INSERT":
        name = _attrib_name(entity)
    marks.append((src, at, name, kind))


def _attrib_name(insert: Any) -> str | None:
    attribs = {a.dxf.tag.upper(): a.dxf.text for a in getattr(insert, "attribs", [])}
    for tag in ("ID", "NAME", "TAG", "REF", "LABEL", "MARK"):
        if attribs.get(tag):
            return str(attribs[tag])
    if len(attribs) == 1:
        return str(next(iter(attribs.values())))
    return None


def _references(marks: list[tuple[Source, Pt, str | None, str | None]], labels: list[tuple[Pt, str, Source]],
                roads: Sequence[RoadLine], spacing: float) -> tuple[list[RefMark], list[Source]]:
    names: list[str | None] = [m[2] for m in marks]
    # labels name the nearest unnamed mark (nearest pairs first)
    pairs = sorted((math.hypot(lp[0] - m[1][0], lp[1] - m[1][1]), mi, li)
                   for li, (lp, _t, _s) in enumerate(labels) for mi, m in enumerate(marks) if names[mi] is None)
    taken_l: set[int] = set()
    for d, mi, li in pairs:
        if d > LABEL_RADIUS_M:
            break
        if names[mi] is None and li not in taken_l:
            names[mi] = labels[li][1]
            taken_l.add(li)
    on_road = _road_points(roads, spacing)
    out = []
    for (src, at, _n, kind), nm in zip(marks, names):
        node = kind == "node" and (round(at[0], 6), round(at[1], 6)) in on_road
        out.append(RefMark(src.layer, src, at, _valid_id(nm), node))
    return out, [labels[li][2] for li in sorted(taken_l)]


def _road_points(roads: Sequence[RoadLine], spacing: float) -> set[Pt]:
    pts: set[Pt] = set()
    for r in roads:
        for k in range(r.count):
            dx, dy = (k * r.step[0], k * r.step[1]) if r.step else (0.0, 0.0)
            for a, b in zip(r.points, r.points[1:]):
                n = round(max(abs(b[0] - a[0]), abs(b[1] - a[1])) / spacing)
                for t in range(n + 1):
                    x = a[0] + (b[0] - a[0]) * t / n + dx
                    y = a[1] + (b[1] - a[1]) * t / n + dy
                    pts.add((round(x, 6) + 0.0, round(y, 6) + 0.0))
    return pts


def _expanded(ident: str, count: int) -> list[str]:
    return [ident] + [f"{ident}.{k}" for k in range(1, count)]


_T = TypeVar("_T", Outline, RoadLine, RefMark)


def _with_ids(items: list[_T], base_of: Callable[[_T], str]) -> list[_T]:
    taken: set[str] = set()
    wanted: list[str | None] = []
    for it in items:
        nm = it.name
        if nm is not None and not (set(_expanded(nm, it.count)) & taken):
            taken.update(_expanded(nm, it.count))
            wanted.append(nm)
        else:
            wanted.append(None)
    counters: Counter[str] = Counter()
    out: list[_T] = []
    for it, ident in zip(items, wanted):
        if ident is None:
            base = base_of(it)
            while True:
                counters[base] += 1
                ident = f"{base}-{counters[base]}"
                if not (set(_expanded(ident, it.count)) & taken):
                    break
            taken.update(_expanded(ident, it.count))
        out.append(replace(it, id=ident))
    return out


def _assign_ids(outlines: list[Outline], roads: list[RoadLine], refs: list[RefMark]) -> None:
    """Ids the drawing gives (XDATA, labels, attributes) where unique, else ``<kind>-<n>``, ``road-<n>``, ``ref-<n>``."""
    outlines[:] = _with_ids(outlines, lambda o: o.kind)
    roads[:] = _with_ids(roads, lambda r: "road")
    refs[:] = _with_ids(refs, lambda r: "ref")


def _refuse_budget(file: str, road_raw: Sequence[tuple[Source, tuple[Pt, ...], str | None]],
                   outlines: Sequence[Any], spacing: float) -> None:
    """Lattice nodes of the roads (length / grid) and obstacle parts, against the map's caps
    (:mod:`reflectorcli.model.budget`), before the roads are put on the lattice."""
    import math

    from reflectorcli.model.budget import refuse_at

    nodes = 0.0
    for src, pts, _name in road_raw:
        nodes += sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts, pts[1:])) / spacing + 1.0
        refuse_at(file, 1, f"handle {src.handle}", "lattice nodes", nodes,
                  hint="check --grid-m and --units (a drawing in mm read as m is 1000 times larger)")
    refuse_at(file, 1, "<drawing>", "obstacle parts", float(len(outlines)))
