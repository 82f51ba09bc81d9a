"""Open a drawing and walk its modelspace, block references exploded.

:func:`read_drawing` turns every way a file can fail to be a DXF into one located
:class:`~reflectorcli.errors.InputError`. :func:`walk` yields the modelspace's entities with the
layer they count on: a block reference (INSERT) is replaced by its parts, transformed into the
drawing's coordinates, recursively; a part drawn on layer ``0`` takes the layer of the INSERT
that placed it (as CAD tools draw it). Block references on the layers given in ``keep_inserts``
(survey marks) are yielded whole.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Callable, Container, Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError
from .model import Source

__all__ = ["read_drawing", "walk", "refuse_expansion", "block_sizes", "bad_number", "MAX_DRAWING_UNITS", "layer_names", "xdata_strings", "XDATA_APPID", "ANNOTATIONS"]

#: The application id of the XDATA that ``survey --format dxf`` writes (kind and id of each entity).
XDATA_APPID = "REFLECTORCLI"
#: Entity types that annotate a drawing; never geometry of the warehouse.
ANNOTATIONS = frozenset({"TEXT", "MTEXT", "ATTRIB", "ATTDEF", "DIMENSION", "ARC_DIMENSION", "LEADER",
                         "MLEADER", "MULTILEADER", "TOLERANCE", "ACAD_TABLE", "VIEWPORT", "IMAGE",
                         "WIPEOUT", "XLINE", "RAY"})
#: Nesting deeper than this is a block that contains itself (a broken file).
MAX_BLOCK_DEPTH = 32


def read_drawing(path: str | os.PathLike[str]) -> Any:
    """The ezdxf document at ``path``; :class:`InputError` (exit 2) when it cannot be read as DXF."""
    from ezdxf.filemanagement import readfile

    file = str(path)
    p = Path(path)
    from ..io.files import check_size

    if p.exists() and not p.is_dir() and not p.is_file():  # /dev/zero, a pipe: would read without end
        raise InputError.single(file, "not a regular file (a device or a pipe), not a DXF drawing",
                                hint="give the path of a .dxf file")
    if p.is_file():
        check_size(p, "DXF drawing")  # the cap on bytes read (README), before ezdxf reads any
        _refuse_records(p, file)
    try:
        with p.open("rb") as fh:
            head = fh.read(22)
    except FileNotFoundError:
        raise InputError.single(file, "DXF file not found", hint="check the path") from None
    except IsADirectoryError:
        raise InputError.single(file, "is a directory, not a DXF file") from None
    except OSError as exc:
        raise InputError.single(file, f"cannot read: {exc.strerror or exc}") from None
    from ..io.kinds import refuse_other_kind

    refuse_other_kind(p, "dxf", takes="import-dxf takes PLAN.dxf")
    if not head.strip():
        raise InputError.single(file, "file is empty, not a DXF drawing",
                                hint="export the drawing from the CAD tool as DXF (ASCII or binary)")
    if head[:4] == b"AC10" or head[:2] == b"AC" and head[2:6].isdigit():
        raise InputError.single(file, f"a DWG file ({head[:6].decode('ascii', 'replace')}), not DXF",
                                hint="save or export the drawing as DXF in the CAD tool (File > Save As > DXF)")
    try:
        with warnings.catch_warnings():  # ezdxf's parser warns with its source lines on odd files
            warnings.simplefilter("ignore")
            doc = readfile(p)
    except Exception as exc:  # ezdxf's parser raises many types on malformed input; all mean "not DXF"
        reason = str(exc).strip() or type(exc).__name__
        raise InputError.single(file, f"cannot read as DXF: {reason}",
                                hint="check that this is a DXF file; open it in the CAD tool and save it "
                                     "again as DXF (R12 or later)") from None
    refuse_expansion(doc, file)
    return doc


def layer_names(doc: Any) -> dict[str, str]:
    """Upper-case name -> name as the drawing spells it, for every layer in the table or in use."""
    names: dict[str, str] = {}
    for layer in doc.layers:
        if layer.dxf.name.upper() != "DEFPOINTS":  # CAD tools' own layer for dimension points: listed if used
            names.setdefault(layer.dxf.name.upper(), layer.dxf.name)
    for e in doc.modelspace():
        name = e.dxf.get("layer", "0")
        names.setdefault(name.upper(), name)
    return names


def xdata_strings(entity: Any) -> list[str]:
    """The text values of this tool's XDATA on ``entity`` (``[kind, id]`` from a survey DXF), or []."""
    try:
        if not entity.has_xdata(XDATA_APPID):
            return []
        return [str(v) for code, v in entity.get_xdata(XDATA_APPID) if code == 1000]
    except Exception:  # virtual entities and odd files may carry no usable XDATA
        return []


def walk(doc: Any, keep_inserts: Container[str],
         on_skip: Callable[[Source, str], None]) -> Iterator[tuple[Any, Source]]:
    """(entity, source) for every modelspace entity, block references replaced by their parts.

    ``keep_inserts`` holds upper-case layer names whose INSERTs are yielded whole. ``on_skip``
    hears of parts that cannot be placed (a missing block, a transformation ezdxf cannot do).
    """
    sizes = block_sizes(doc)
    for e in doc.modelspace():
        layer = e.dxf.get("layer", "0")
        dxftype = e.dxftype()
        src = Source(str(e.dxf.handle), layer, dxftype)
        bad = bad_number(e)
        if bad is not None:
            on_skip(src, bad)
            continue
        if dxftype == "INSERT" and layer.upper() not in keep_inserts:
            yield from _explode(e, layer, src.handle, (), keep_inserts, on_skip, 0, sizes)
        else:
            yield e, src


def _explode(insert: Any, layer: str, handle: str, chain: tuple[str, ...], keep_inserts: Container[str],
             on_skip: Callable[[Source, str], None], depth: int,
             sizes: dict[str, float]) -> Iterator[tuple[Any, Source]]:
    name = str(insert.dxf.get("name", "?"))
    chain = (*chain, name)
    if math.isinf(sizes.get(name.upper(), 0.0)):
        on_skip(Source(handle, layer, "INSERT", chain), f"block '{name}' inserts itself: exploding it would never end")
        return
    if depth >= MAX_BLOCK_DEPTH:
        on_skip(Source(handle, layer, "INSERT", chain), f"blocks nested more than {MAX_BLOCK_DEPTH} deep")
        return
    copies = list(insert.multi_insert()) if insert.mcount > 1 else [insert]
    for ref in copies:
        skipped: list[tuple[str, str]] = []
        try:
            parts = list(ref.virtual_entities(skipped_entity_callback=lambda ent, why: skipped.append(
                (ent.dxftype(), why))))
        except Exception as exc:  # e.g. a block definition that is missing from the file
            on_skip(Source(handle, layer, "INSERT", chain), f"cannot explode the block: {exc}")
            continue
        for dxftype, why in skipped:
            on_skip(Source(handle, layer, dxftype, chain), f"part of the block cannot be placed ({why})")
        for part in parts:
            own = part.dxf.get("layer", "0")
            eff = layer if own == "0" else own
            bad = bad_number(part)
            if bad is not None:
                on_skip(Source(handle, eff, part.dxftype(), chain), bad)
                continue
            if part.dxftype() == "INSERT" and eff.upper() not in keep_inserts:
                yield from _explode(part, eff, handle, chain, keep_inserts, on_skip, depth + 1, sizes)
            else:
                yield part, Source(handle, eff, part.dxftype(), chain)


#: Coordinates, radii and lengths beyond this many drawing units (1,000 km in millimetres) are not
#: a floor plan: such an entity is left out, as one with a NaN or infinite number.
MAX_DRAWING_UNITS = 1e9
#: Scale factors of a block reference beyond this are left out (1e300 would overflow).
_MAX_SCALE = 1e6


def _numbers(value: Any) -> Iterator[float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        yield float(value)
    elif hasattr(value, "x") and hasattr(value, "y"):  # ezdxf Vec2 / Vec3
        yield float(value.x)
        yield float(value.y)
        yield float(getattr(value, "z", 0.0))


def bad_number(entity: Any) -> str | None:
    """Why ``entity`` cannot be placed because of a number (NaN, infinite, beyond
    :data:`MAX_DRAWING_UNITS`; a block scale beyond 1e6), or None."""
    try:
        attribs = entity.dxf.all_existing_dxf_attribs()
    except Exception:
        return None
    for key, value in attribs.items():
        for v in _numbers(value):
            if not math.isfinite(v):
                return f"{key} is not a finite number ({v})"
            limit = _MAX_SCALE if key in ("xscale", "yscale", "zscale") else MAX_DRAWING_UNITS
            if abs(v) > limit:
                return f"{key} {v:g} is beyond the {limit:g} drawing units a floor plan may hold"
    t = entity.dxftype()
    pts: list[Any] = []
    try:
        if t == "LWPOLYLINE":
            pts = [p for row in entity.get_points("xy") for p in row]
        elif t == "POLYLINE":
            pts = [v.dxf.location for v in entity.vertices]
        elif t == "SPLINE":
            pts = [*entity.control_points, *entity.fit_points]
    except Exception:
        return None
    for value in pts:
        for v in _numbers(value):
            if not math.isfinite(v):
                return f"a vertex is not a finite number ({v})"
            if abs(v) > MAX_DRAWING_UNITS:
                return f"a vertex at {v:g} is beyond the {MAX_DRAWING_UNITS:g} drawing units a floor plan may hold"
    return None


#: A record of an ASCII DXF: group code 0 on its own line, then the record's type (a word).
_RECORD = re.compile(rb"(?m)^[ \t]*0[ \t]*\r?\n[ \t]*[A-Za-z][A-Za-z0-9_]*[ \t]*\r?$")


def _refuse_records(p: Path, file: str) -> None:
    """Count the records of an ASCII DXF (entities, table entries, blocks) from its bytes before
    ezdxf parses it (parsing takes about a millisecond per entity): a drawing past the ``DXF
    entities`` cap is refused in well under a second."""
    import mmap

    from reflectorcli.model.budget import refuse_at

    with open(p, "rb") as fh:
        if not fh.read(1):
            return
        fh.seek(0)
        if fh.read(18) == b"AutoCAD Binary DXF":
            return
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            n = sum(1 for _ in _RECORD.finditer(mm))
    refuse_at(file, 1, "<drawing>", "DXF entities", float(n),
              hint="the drawing holds more records than a floor plan needs: purge hatches, text and unused "
                   "blocks in the CAD tool, or export only the layers of the site")


def _copies(e: Any) -> float:
    """Copies a block reference places (MINSERT rows x columns)."""
    try:
        return float(max(int(e.dxf.get("row_count", 1)), 1)) * float(max(int(e.dxf.get("column_count", 1)), 1))
    except (TypeError, ValueError):
        return 1.0


def block_sizes(doc: Any) -> dict[str, float]:
    """Upper-case block name -> entities one reference to it makes once exploded (nested blocks
    and MINSERT arrays counted, memoised, nothing exploded); ``inf`` for a block that inserts
    itself, directly or through others."""
    sizes: dict[str, float] = {}
    open_: set[str] = set()

    def size(name: str, depth: int) -> float:
        key = name.upper()
        if key in sizes:
            return sizes[key]
        if key in open_ or depth > MAX_BLOCK_DEPTH:
            return math.inf
        block = doc.blocks.get(name)
        if block is None:
            return 0.0
        open_.add(key)
        total = 0.0
        for e in block:
            total += 1.0
            if e.dxftype() == "INSERT":
                total += _copies(e) * size(str(e.dxf.get("name", "")), depth + 1)
        open_.discard(key)
        sizes[key] = total
        return total

    for block in doc.blocks:
        size(block.name, 0)
    return sizes


def refuse_expansion(doc: Any, file: str) -> None:
    """Refuse (exit 2) a drawing whose block references would explode into more entities than
    the cap (``DXF entities``, :data:`reflectorcli.model.budget.CAPS`), counted before anything
    is exploded. References to a block that inserts itself are left out by :func:`walk`."""
    from reflectorcli.model.budget import refuse_at

    sizes = block_sizes(doc)
    total = 0.0
    for e in doc.modelspace():
        total += 1.0
        if e.dxftype() == "INSERT":
            inner = sizes.get(str(e.dxf.get("name", "")).upper(), 0.0)
            if not math.isinf(inner):
                total += _copies(e) * inner
    refuse_at(file, 1, "<drawing>", "DXF entities", total)
