"""Open a drawing and walk its modelspace, block references exploded.

:func:`read_drawing` turns every way a file can fail to be a DXF into one located
:class:`~reflectorcli.errors.InputError`. :func:`walk` yields the modelspace's entities with the
layer they count on: a block reference (INSERT) is replaced by its parts, transformed into the
drawing's coordinates, recursively; a part drawn on layer ``0`` takes the layer of the INSERT
that placed it (as CAD tools draw it). Block references on the layers given in ``keep_inserts``
(survey marks) are yielded whole.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Container, Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError
from .model import Source

__all__ = ["read_drawing", "walk", "layer_names", "xdata_strings", "XDATA_APPID", "ANNOTATIONS"]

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
        return readfile(p)
    except Exception as exc:  # ezdxf's parser raises many types on malformed input; all mean "not DXF"
        reason = str(exc).strip() or type(exc).__name__
        raise InputError.single(file, f"cannot read as DXF: {reason}",
                                hint="check that this is a DXF file; open it in the CAD tool and save it "
                                     "again as DXF (R12 or later)") from None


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
    for e in doc.modelspace():
        layer = e.dxf.get("layer", "0")
        dxftype = e.dxftype()
        src = Source(str(e.dxf.handle), layer, dxftype)
        if dxftype == "INSERT" and layer.upper() not in keep_inserts:
            yield from _explode(e, layer, src.handle, (), keep_inserts, on_skip, 0)
        else:
            yield e, src


def _explode(insert: Any, layer: str, handle: str, chain: tuple[str, ...], keep_inserts: Container[str],
             on_skip: Callable[[Source, str], None], depth: int) -> Iterator[tuple[Any, Source]]:
    name = str(insert.dxf.get("name", "?"))
    chain = (*chain, name)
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
            if part.dxftype() == "INSERT" and eff.upper() not in keep_inserts:
                yield from _explode(part, eff, handle, chain, keep_inserts, on_skip, depth + 1)
            else:
                yield part, Source(handle, eff, part.dxftype(), chain)
