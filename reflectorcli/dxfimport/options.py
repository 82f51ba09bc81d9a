"""What the user asks of an import: layers and their roles, units, origin; parsed and checked.

Layer names compare case-insensitively, as in CAD tools. Without ``--obstacles`` the layers
whose names read as racks, walls, columns or obstacles are taken (``RACKS``, ``A-WALL``,
``S-COLS``, ``OBSTACLES``, …), each with the kind its name suggests; German names too
(``Wand``/``Wände``/``Waende``/``Mauer``, ``Regal``, ``Stütze``/``Stuetze``/``Säule``/``Pfeiler``,
``Hindernis``), umlauts read as ``ae``/``oe``/``ue``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..errors import UsageError, did_you_mean

__all__ = ["KINDS", "UNITS", "INSUNITS", "ImportOptions", "parse_obstacles", "parse_origin", "guess_kind",
           "Roles", "resolve_roles", "drawing_scale"]

Pt = tuple[float, float]

KINDS = ("shelf", "wall", "column", "other")
#: ``--units`` name -> metres per unit.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
#: ``$INSUNITS`` code -> unit name, for the codes a warehouse drawing uses.
INSUNITS = {1: "in", 2: "ft", 4: "mm", 5: "cm", 6: "m"}
_EXTRA_INSUNITS = {10: ("yd", 0.9144), 14: ("dm", 0.1)}

DEFAULT_ROADS = "ROADS"
DEFAULT_REFERENCES = "REFERENCES"
#: word at the start of a layer-name token -> obstacle kind
_KIND_WORDS = (("RACK", "shelf"), ("SHELF", "shelf"), ("SHELV", "shelf"), ("WALL", "wall"),
               ("COLUMN", "column"), ("COLS", "column"), ("PILLAR", "column"), ("OBSTACLE", "other"),
               # German (DIN 1356 plans, Werkplanung): Wand/Wände, Mauer; Regal; Stütze, Säule, Pfeiler; Hindernis
               ("WAND", "wall"), ("WAENDE", "wall"), ("MAUER", "wall"), ("REGAL", "shelf"),
               ("STUETZ", "column"), ("SAEUL", "column"), ("PFEILER", "column"), ("HINDERNIS", "other"))
#: umlauts and sharp s as CAD users type them without a German keyboard
_FOLD = str.maketrans({"Ä": "AE", "Ö": "OE", "Ü": "UE", "ä": "AE", "ö": "OE", "ü": "UE", "ß": "SS", "ẞ": "SS"})


@dataclass(frozen=True)
class ImportOptions:
    """The command line of ``import-dxf`` as data; layer names as the user typed them."""

    grid_m: float
    #: (layer, kind) pairs; None: take the layers whose names read as obstacles
    obstacles: tuple[tuple[str, str], ...] | None = None
    roads: str | None = None
    references: str | None = None
    #: ``m``, ``cm``, ``mm``, ``in``, ``ft``; None: from the drawing's ``$INSUNITS``
    units: str | None = None
    #: drawing point, in drawing units, that becomes the map's (0, 0)
    origin: Pt = (0.0, 0.0)
    road_width_m: float | None = None
    name: str | None = None
    repeat: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.grid_m, (int, float)) and math.isfinite(self.grid_m) and 0.01 <= self.grid_m <= 100):
            raise UsageError(f"--grid-m must be a positive number of metres, from 0.01 to 100, got {self.grid_m}",
                             hint="the node interval along roads, e.g. --grid-m 1.0")
        if self.units is not None and self.units not in UNITS:
            guess = did_you_mean(self.units, UNITS)
            raise UsageError(f"--units must be one of {', '.join(UNITS)}, got '{self.units}'"
                             + (f" (did you mean '{guess}'?)" if guess else ""))
        if self.road_width_m is not None and not (math.isfinite(self.road_width_m) and 0 < self.road_width_m <= 100):
            raise UsageError(f"--road-width-m must be a positive number of metres, at most 100, got {self.road_width_m}")
        for layer, kind in self.obstacles or ():
            if kind not in KINDS:
                guess = did_you_mean(kind, KINDS)
                raise UsageError(f"--obstacles {layer}={kind}: the kind must be one of {', '.join(KINDS)}"
                                 + (f" (did you mean '{guess}'?)" if guess else ""))


def parse_obstacles(values: Sequence[str]) -> tuple[tuple[str, str], ...]:
    """``["RACKS=shelf,WALLS=wall", "COLS"]`` -> pairs; a layer without ``=kind`` gets the kind its name suggests.

    >>> parse_obstacles(["RACKS=shelf,A-WALL", "misc"])
    (('RACKS', 'shelf'), ('A-WALL', 'wall'), ('misc', 'other'))
    """
    out: list[tuple[str, str]] = []
    for value in values:
        for item in value.split(","):
            item = item.strip()
            if not item:
                continue
            layer, sep, kind = item.partition("=")
            layer, kind = layer.strip(), kind.strip().lower()
            if not layer:
                raise UsageError(f"--obstacles '{item}': no layer name before '='", hint="write LAYER=kind, e.g. RACKS=shelf")
            if sep and not kind:
                raise UsageError(f"--obstacles '{item}': no kind after '='", hint=f"kinds: {', '.join(KINDS)}")
            out.append((layer, kind if sep else (guess_kind(layer) or "other")))
    return tuple(out)


def parse_origin(text: str) -> Pt:
    """``"1200,-300"`` -> ``(1200.0, -300.0)``."""
    parts = text.replace(";", ",").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError
    except ValueError:
        raise UsageError(f"--origin must be X,Y (two numbers in drawing units), got '{text}'",
                         hint="e.g. --origin 12500,4000 for a drawing in millimetres") from None
    return (x, y)


def _tokens(layer: str) -> list[str]:
    """Upper-case words of a layer name, umlauts folded (``Säule`` -> ``SAEULE``).

    >>> _tokens("A-Wände_Bestand"), _tokens("Stütze 30x30")
    (['A', 'WAENDE', 'BESTAND'], ['STUETZE', '30X30'])
    """
    return [t for t in re.split(r"[^A-Z0-9]+", layer.translate(_FOLD).upper()) if t]


def guess_kind(layer: str) -> str | None:
    """The obstacle kind a layer name suggests, or None.

    >>> guess_kind("RACKS"), guess_kind("A-WALL"), guess_kind("S-COLS"), guess_kind("TEXT")
    ('shelf', 'wall', 'column', None)
    >>> guess_kind("Wand"), guess_kind("WAENDE"), guess_kind("Regale"), guess_kind("Säulen"), guess_kind("Stuetzen")
    ('wall', 'wall', 'shelf', 'column', 'column')
    """
    for tok in _tokens(layer):
        for word, kind in _KIND_WORDS:
            if tok.startswith(word):
                return kind
    return None


@dataclass(frozen=True)
class Roles:
    """Layers (as the drawing spells them) and what each is for."""

    obstacles: tuple[tuple[str, str], ...]
    roads: str
    references: str | None
    #: notes on layers taken by name, for the user
    guessed: tuple[str, ...] = ()


def _find(wanted: str, names: Mapping[str, str], option: str) -> str:
    got = names.get(wanted.upper())
    if got is not None:
        return got
    guess = did_you_mean(wanted.upper(), list(names))
    listed = ", ".join(sorted(names.values(), key=str.upper))
    raise UsageError(f"{option} {wanted}: the drawing has no layer '{wanted}'"
                     + (f" (did you mean '{names[guess]}'?)" if guess else ""),
                     hint=f"its layers are: {listed}")


def resolve_roles(opts: ImportOptions, names: Mapping[str, str], used: Mapping[str, int]) -> Roles:
    """Match the options to the drawing's layers (``names``: upper-case -> as spelt; ``used``: entities per layer).

    Layers named on the command line must exist; layers taken by default need not.
    """
    guessed: list[str] = []
    listed = ", ".join(sorted(names.values(), key=str.upper))
    if opts.roads is not None:
        roads = _find(opts.roads, names, "--roads")
    elif DEFAULT_ROADS in names:
        roads = names[DEFAULT_ROADS]
    else:
        cands = sorted((n for u, n in names.items() if any(t.startswith("ROAD") for t in _tokens(u))), key=str.upper)
        if not cands:
            raise UsageError(f"the drawing has no roads layer (looked for '{DEFAULT_ROADS}')",
                             hint=f"give the layer of the road centre lines with --roads LAYER; its layers are: {listed}")
        roads = cands[0]
        guessed.append(f"roads from layer {roads}")
    if opts.references is not None:
        refs: str | None = _find(opts.references, names, "--references")
    elif DEFAULT_REFERENCES in names:
        refs = names[DEFAULT_REFERENCES]
    else:
        cands = sorted((n for u, n in names.items()
                        if any(t.startswith(("REF", "SURVEY", "MARK")) for t in _tokens(u))), key=str.upper)
        refs = cands[0] if cands else None
        if refs is not None:
            guessed.append(f"references from layer {refs}")
    if opts.obstacles is not None:
        obstacles = tuple((_find(layer, names, "--obstacles"), kind) for layer, kind in opts.obstacles)
    else:
        picked = []
        for upper, name in sorted(names.items()):
            kind = guess_kind(name)
            if kind is not None and name not in (roads, refs) and used.get(upper, 0):
                picked.append((name, kind))
        obstacles = tuple(picked)
        if picked:
            guessed.append("obstacles from layers " + ", ".join(f"{n} ({k})" for n, k in picked))
        else:
            guessed.append("no layer's name reads as racks, walls, columns or obstacles, so the map has no "
                           f"obstacles; name the layers with --obstacles LAYER=kind (the drawing's layers: {listed})")
    seen: dict[str, str] = {}
    for layer, what in [(roads, "--roads"), *((refs, "--references") for _ in [0] if refs),
                        *((layer, "--obstacles") for layer, _k in obstacles)]:
        assert layer is not None
        if layer.upper() in seen:
            raise UsageError(f"layer {layer} is given to both {seen[layer.upper()]} and {what}",
                             hint="each layer has one role: roads, references or obstacles")
        seen[layer.upper()] = what
    return Roles(obstacles, roads, refs, tuple(guessed))


def drawing_scale(insunits: int, units: str | None) -> tuple[str, float, str | None]:
    """(unit name, metres per drawing unit, a warning or None) from ``--units`` or ``$INSUNITS``."""
    if units is not None:
        return units, UNITS[units], None
    if insunits in INSUNITS:
        name = INSUNITS[insunits]
        return name, UNITS[name], None
    if insunits in _EXTRA_INSUNITS:
        name, scale = _EXTRA_INSUNITS[insunits]
        return name, scale, None
    if insunits == 0:
        return "m", 1.0, ("the drawing does not say its units ($INSUNITS 0): read as metres; "
                          "give --units mm (or cm, in, ft) if it is drawn in another unit")
    raise UsageError(f"the drawing's units ($INSUNITS {insunits}) are not ones a floor plan uses",
                     hint=f"give the units with --units ({', '.join(UNITS)})")
