"""What an import is made of: where each piece came from, what it became, what was left out.

Plain frozen dataclasses; coordinates are map metres (after units and ``--origin``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Source", "LeftOut", "Note", "Outline", "RoadLine", "RefMark", "LayerUse", "DxfImport"]

Pt = tuple[float, float]


@dataclass(frozen=True)
class Source:
    """One DXF entity: its handle, layer and type; for a piece of a block, the INSERT that placed it."""

    handle: str
    layer: str
    dxftype: str
    #: block names from the outermost INSERT inwards, when the entity is part of a block
    block: tuple[str, ...] = ()

    def label(self) -> str:
        """``LWPOLYLINE 2A`` or ``CIRCLE in block COL (INSERT 5C)``."""
        if self.block:
            return f"{self.dxftype} in block {'/'.join(self.block)} (INSERT {self.handle})"
        return f"{self.dxftype} {self.handle}"


@dataclass(frozen=True)
class LeftOut:
    """An entity on an imported layer that could not go into the map, and why."""

    source: Source
    reason: str
    hint: str | None = None

    def located(self, file: str, suffix: str = "") -> str:
        """``plan.dxf:handle 2A: layer RACKS: LWPOLYLINE 2A: reason`` (the ``file:line: path: message`` form)."""
        text = (f"{file}:handle {self.source.handle}: layer {self.source.layer}: {self.source.label()}: "
                f"{self.reason}{suffix}")
        if self.hint:
            text += f"\n    hint: {self.hint}"
        return text

    def to_json_dict(self) -> dict[str, object]:
        return {"handle": self.source.handle, "layer": self.source.layer, "type": self.source.dxftype,
                "block": "/".join(self.source.block) or None, "reason": self.reason, "hint": self.hint}


@dataclass(frozen=True)
class Note:
    """Something the user should know that did not cost an entity (a snapped road, assumed units)."""

    message: str
    source: Source | None = None

    def located(self, file: str) -> str:
        if self.source is None:
            return f"{file}: {self.message}"
        return f"{file}:handle {self.source.handle}: layer {self.source.layer}: {self.source.label()}: {self.message}"


@dataclass(frozen=True)
class Outline:
    """An obstacle outline: a rectangle ``rect`` (xmin, ymin, xmax, ymax) or a polygon ``points``."""

    kind: str
    layer: str
    sources: tuple[Source, ...]
    points: tuple[Pt, ...]
    rect: tuple[float, float, float, float] | None = None
    #: an id the drawing names (XDATA written by ``survey --format dxf``), else None
    name: str | None = None
    #: how the outline was made when it is not a plain closed polyline (``circle``, ``hatch``, …)
    how: str | None = None
    #: the map id, and the repeat (count, step) when the drawing repeats this outline
    id: str = ""
    count: int = 1
    step: Pt | None = None


@dataclass(frozen=True)
class RoadLine:
    """A road centre line on the lattice (points already snapped)."""

    layer: str
    sources: tuple[Source, ...]
    points: tuple[Pt, ...]
    width: float | None = None
    name: str | None = None
    #: largest distance a point moved to reach its lattice point, metres
    snapped_m: float = 0.0
    id: str = ""
    count: int = 1
    step: Pt | None = None


@dataclass(frozen=True)
class RefMark:
    """A survey mark (``references``) or, from a survey DXF, a named node."""

    layer: str
    source: Source
    at: Pt
    name: str | None = None
    node: bool = False
    id: str = ""
    count: int = 1
    step: Pt | None = None
    #: every mark of a row (``repeat``); empty for a single mark (then ``source``)
    row: tuple[Source, ...] = ()

    @property
    def sources(self) -> tuple[Source, ...]:
        return self.row or (self.source,)


@dataclass(frozen=True)
class LayerUse:
    """A layer of the drawing and what the import did with it."""

    name: str
    #: ``obstacles`` / ``roads`` / ``references`` / ``ignored``
    role: str
    kind: str | None
    entities: int
    imported: int = 0
    left_out: int = 0
    #: texts, dimensions and other annotations on the layer: counted, neither imported nor left out
    annotations: int = 0


@dataclass(frozen=True)
class DxfImport:
    """The result of reading one drawing: map pieces, left-out entities, notes, settings used."""

    file: str
    name: str
    units: str
    #: metres per drawing unit
    scale: float
    #: drawing point (drawing units) that became the map's (0, 0)
    origin: Pt
    spacing: float
    road_width: float
    road_width_from: str
    obstacles: tuple[Outline, ...]
    roads: tuple[RoadLine, ...]
    references: tuple[RefMark, ...]
    layers: tuple[LayerUse, ...]
    left_out: tuple[LeftOut, ...]
    notes: tuple[Note, ...] = field(default=())
    #: entity type -> count of annotations (TEXT, DIMENSION, …) and entities on other layers, not imported
    ignored: tuple[tuple[str, int], ...] = field(default=())
