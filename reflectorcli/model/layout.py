"""A reflector :class:`Layout` (struct of arrays with provenance) and its file format.

Layout files are what ``layout -o`` writes and every later command loads with ``--layout``;
they refer to their map by a path relative to themselves.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Optional, get_args, get_origin

import msgspec
import numpy as np
from numpy.typing import NDArray

from reflectorcli.errors import InputError
from reflectorcli.io.files import atomic_write, read_text
from reflectorcli.io.yamlio import dump_flow_yaml, load_marked
from reflectorcli.model.schema import LayoutFile, validate
from reflectorcli.model.topology import Topology, fmt_num
from reflectorcli.model.vocab import (
    DROP_REASONS,
    LAYOUT_KIND,
    LAYOUT_VERSION,
    START_CASES,
    DropReason,
    LayoutKind,
    Side,
    StartCase,
)
from reflectorcli.units import MAX_COORD_M, json_float

if TYPE_CHECKING:
    from reflectorcli.geometry.neighbours import PointTree

__all__ = [
    "MERGE_TOL",
    "DROP_REASONS",
    "START_CASES",
    "LAYOUT_KIND",
    "LAYOUT_VERSION",
    "reflector_id",
    "Dropped",
    "Layout",
    "layout_to_yaml",
    "write_layout",
    "load_layout",
]


#: Spots closer than this are one reflector (metres).
MERGE_TOL = 0.01



def reflector_id(x: float, y: float) -> str:
    """Stable id of the planned reflector at ``(x, y)``.

    >>> reflector_id(12.5, -0.5)
    'R_12.5_-0.5'
    """
    return f"R_{fmt_num(x)}_{fmt_num(y)}"


@dataclass(frozen=True)
class Dropped:
    """A planned spot that holds no reflector, and why."""

    x: float
    y: float
    reason: DropReason
    road: str
    node: str
    #: the road or obstacle id that caused a ``corridor`` or ``obstacle`` drop
    by: str | None = None


@dataclass(frozen=True, eq=False)
class Layout:
    """Reflector positions (struct of arrays) with their provenance and the calibration nodes."""

    map_name: str
    diameter: float
    height: float
    ids: tuple[str, ...]
    xy: NDArray[np.float64]
    road: tuple[str | None, ...]
    node: tuple[str | None, ...]
    side: tuple[Side, ...]
    calibration_nodes: tuple[str, ...]
    #: node id -> start cases it may serve (``charger``, ``previous_target``, ``return_path``)
    start_roles: tuple[tuple[str, tuple[StartCase, ...]], ...]
    dropped: tuple[Dropped, ...]
    #: things a planner should know that do not make the map wrong
    warnings: tuple[str, ...] = ()
    #: the map file this layout was generated from, when known
    map_path: str | None = None

    def __len__(self) -> int:
        return len(self.ids)

    @cached_property
    def index(self) -> dict[str, int]:
        return {rid: k for k, rid in enumerate(self.ids)}

    @cached_property
    def tree(self) -> PointTree:
        """Neighbour queries over reflector positions (the KD-tree's, without scipy.spatial: it
        costs more to import than a layout takes)."""
        from reflectorcli.geometry.neighbours import PointTree

        return PointTree(self.xy)

    def counts_per_road(self) -> dict[str, int]:
        """Reflectors credited to each road (a shared reflector counts for the first road)."""
        return dict(Counter(r if r is not None else "(extra)" for r in self.road))

    def dropped_by_reason(self) -> dict[str, int]:
        c = Counter(d.reason for d in self.dropped)
        return {r: c.get(r, 0) for r in DROP_REASONS}

    @cached_property
    def map_version(self) -> str:
        """A version of this layout derived from its content: the first 12 hex digits of the
        SHA-256 of the map name, reflector size and every reflector's id and position (mm).

        The fleet exports (``export``), the layout file and the imk sheet carry it beside the map
        name as the map id's version (VDA 5050 names a robot's map by id and version), so a
        changed layout is a new version and the same layout the same one.
        """
        import hashlib

        h = hashlib.sha256()
        h.update(f"{self.map_name}\n{fmt_num(self.diameter)} {fmt_num(self.height)}\n".encode())
        mm = np.rint(np.asarray(self.xy, dtype=float).reshape(-1, 2) * 1000.0).astype(np.int64).tolist()
        h.update("".join(f"{rid} {x} {y}\n" for rid, (x, y) in zip(self.ids, mm)).encode())
        return h.hexdigest()[:12]

    def roles_of(self, node: str) -> tuple[StartCase, ...]:
        return dict(self.start_roles).get(node, ())

    def to_json_dict(self, topo: Topology | None = None) -> dict[str, Any]:
        """The ``layout --json`` object of CONTRACT.md (plus ``start_nodes`` and ``warnings``)."""
        out: dict[str, Any] = {
            "map": self.map_name,
            "reflectors": [
                {"id": rid, "x": _r(x), "y": _r(y), "road": road, "node": node, "side": side}
                for rid, (x, y), road, node, side in zip(self.ids, self.xy.tolist(), self.road, self.node, self.side)
            ],
            "calibration_nodes": list(self.calibration_nodes),
            "start_nodes": [{"node": n, "roles": list(r)} for n, r in self.start_roles],
            "dropped": [
                {"x": _r(d.x), "y": _r(d.y), "reason": d.reason, "road": d.road, "node": d.node, "by": d.by}
                for d in self.dropped
            ],
            "warnings": list(self.warnings),
        }
        if topo is not None:
            out["nodes"] = [{"id": n.id, "x": _r(n.x), "y": _r(n.y), "tags": list(n.tags)} for n in topo.nodes]
        return out


_r = json_float




# ----------------------------------------------------------------------------- layout files


def layout_to_yaml(layout: Layout, *, map_ref: str | None = None,
                   origin: str = "generated by `reflectorcli layout`; edit the map, not this file") -> str:
    """The layout file text: a YAML mapping, one reflector per line, byte-stable.

    ``origin`` is the comment on the first line saying where the file came from.
    """
    lines = [
        f"# reflectorcli layout: {origin}",
        f"kind: {LAYOUT_KIND}",
        f"version: {LAYOUT_VERSION}",
        f"map_name: {dump_flow_yaml(layout.map_name)}",
        f"map_version: {dump_flow_yaml(layout.map_version)}",
    ]
    if map_ref is not None:
        lines.append(f"map: {dump_flow_yaml(map_ref)}")
    lines += [
        f"diameter_m: {dump_flow_yaml(_r(layout.diameter))}",
        f"height_m: {dump_flow_yaml(_r(layout.height))}",
        f"calibration_nodes: {dump_flow_yaml(list(layout.calibration_nodes))}",
        "start_nodes:" + ("" if layout.start_roles else " []"),
    ]
    lines += [f"  - {dump_flow_yaml({'node': n, 'roles': list(r)})}" for n, r in layout.start_roles]
    lines.append("reflectors:" + ("" if len(layout) else " []"))
    for rid, (x, y), road, node, side in zip(layout.ids, layout.xy.tolist(), layout.road, layout.node, layout.side):
        lines.append("  - " + dump_flow_yaml({"id": rid, "x": _r(x), "y": _r(y), "road": road, "node": node,
                                              "side": side}))
    lines.append("dropped:" + ("" if layout.dropped else " []"))
    for d in layout.dropped:
        lines.append("  - " + dump_flow_yaml({"x": _r(d.x), "y": _r(d.y), "reason": d.reason, "road": d.road,
                                              "node": d.node, "by": d.by}))
    return "\n".join(lines) + "\n"


def write_layout(layout: Layout, path: str | os.PathLike[str], *, origin: str | None = None) -> None:
    """Write the layout file atomically; the map is referenced relative to the file.

    ``origin`` replaces the first-line comment (e.g. for an as-built layout from a survey).
    """
    map_ref = None
    if layout.map_path is not None:
        map_ref = os.path.relpath(Path(layout.map_path).resolve(), Path(path).resolve().parent)
    text = layout_to_yaml(layout, map_ref=map_ref) if origin is None else layout_to_yaml(
        layout, map_ref=map_ref, origin=origin)
    atomic_write(path, text)


# ----------------------------------------------------------------------------- fast reading
# A general YAML parser needs seconds for a 16,000-reflector layout. The form layout_to_yaml
# writes is YAML whose values are all JSON (json.dumps through dump_flow_yaml): so each value is
# decoded by msgspec into this mirror of schema.LayoutFile, in
# milliseconds. Any other form (hand edits, other YAML styles) or any value the mirror refuses
# goes the YAML way, which validates with LayoutFile and says where.

_Coord = Annotated[float, msgspec.Meta(ge=-MAX_COORD_M, le=MAX_COORD_M)]  # JSON has no NaN


class _Reflector(msgspec.Struct, forbid_unknown_fields=True, frozen=True, gc=False):
    id: Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
    x: _Coord
    y: _Coord
    road: Optional[str] = None
    node: Optional[str] = None
    side: Side = "surveyed"


class _Dropped(msgspec.Struct, forbid_unknown_fields=True, frozen=True, gc=False):
    x: _Coord
    y: _Coord
    reason: DropReason
    road: str
    node: str
    by: Optional[str] = None


class _StartNode(msgspec.Struct, forbid_unknown_fields=True, frozen=True, gc=False):
    node: str
    roles: list[StartCase]


class _LayoutDoc(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    kind: LayoutKind
    version: Literal[1]
    map_name: str
    diameter_m: Annotated[float, msgspec.Meta(gt=0, le=2)]  # schema.ReflectorSize
    reflectors: list[_Reflector]
    map: Optional[str] = None
    map_version: Optional[str] = None
    height_m: Annotated[float, msgspec.Meta(ge=0, le=20)] = 0.2  # schema.Height
    calibration_nodes: list[str] = []
    start_nodes: list[_StartNode] = []
    dropped: list[_Dropped] = []
    provenance: Optional[dict[str, Any]] = None


_FIELDS = {f.name: f.type for f in msgspec.structs.fields(_LayoutDoc)}
#: Decoders of each key's value, and of the items of the keys that may hold a block sequence.
_VALUE = {key: msgspec.json.Decoder(t) for key, t in _FIELDS.items()}
_ITEM = {key: msgspec.json.Decoder(get_args(t)[0]) for key, t in _FIELDS.items() if get_origin(t) is list}


def _decode_written(text: str) -> _LayoutDoc | None:
    """The layout file ``text`` in the form :func:`layout_to_yaml` writes, decoded value by value
    by msgspec: ``key: <JSON>`` lines (``kind`` plain), block sequences of one ``  - <JSON>``
    item per line, comment lines. None for anything else."""
    values: dict[str, Any] = {}
    items: list[str] | None = None
    key = ""
    try:
        for line in text.splitlines():
            if items is not None and line.startswith("  - "):
                items.append(line[4:])
                continue
            if not line or line.startswith("#"):
                continue
            if items is not None:
                values[key] = [_ITEM[key].decode(item) for item in items]
                items = None
            key, sep, value = line.partition(":")
            value = value.strip()
            if not sep or key in values or key not in _VALUE:
                return None
            if key == "kind":
                values[key] = value  # the one plain (unquoted) scalar the writer emits
            elif value:
                values[key] = _VALUE[key].decode(value)
            elif key in _ITEM:
                items = []
            else:
                return None
        if items is not None:
            values[key] = [_ITEM[key].decode(item) for item in items]
        return _LayoutDoc(**values) if values.get("kind") == LAYOUT_KIND else None
    except (msgspec.MsgspecError, TypeError):  # a bad value; a key missing
        return None


def load_layout(path: str | os.PathLike[str]) -> Layout:
    """Read a layout file written by :func:`write_layout`; located errors as :class:`InputError`."""
    spec: LayoutFile | _LayoutDoc | None = None
    file = str(path)
    try:
        spec = _decode_written(read_text(path, "layout file"))
    except InputError:
        spec = None  # the slow path reports it with its location
    if spec is None:
        marked = load_marked(path, what="layout file", example_key="kind")
        if marked.data.get("kind") != LAYOUT_KIND:
            if "roads" in marked.data and "grid" in marked.data:
                raise InputError.single(marked.file, "this is a map file, not a layout file", line=1, path="kind",
                                        hint="make a layout with `reflectorcli layout MAP -o LAYOUT.yaml`")
        spec = validate(LayoutFile, marked)
        file = marked.file
    return _layout_from_spec(spec, file)


def _layout_from_spec(spec: LayoutFile | _LayoutDoc, file: str) -> Layout:
    seen: dict[str, int] = {}
    dups: list[tuple[int, str]] = []
    for k, rid in enumerate([r.id for r in spec.reflectors]):
        if rid in seen:
            dups.append((k, rid))
        seen.setdefault(rid, k)
    if dups:
        marked = load_marked(file, what="layout file", example_key="kind")
        raise InputError(marked.issue(("reflectors", k, "id"), f"duplicate reflector id '{rid}'",
                                      f"already used by reflectors[{seen[rid]}]") for k, rid in dups)
    map_path = None
    if spec.map is not None:
        map_path = str(Path(file).parent / spec.map)
    return Layout(
        map_name=spec.map_name,
        diameter=spec.diameter_m,
        height=spec.height_m,
        ids=tuple(r.id for r in spec.reflectors),
        xy=np.array([(r.x, r.y) for r in spec.reflectors], dtype=float).reshape(-1, 2),
        road=tuple(r.road for r in spec.reflectors),
        node=tuple(r.node for r in spec.reflectors),
        side=tuple(r.side for r in spec.reflectors),
        calibration_nodes=tuple(spec.calibration_nodes),
        start_roles=tuple((s.node, tuple(s.roles)) for s in spec.start_nodes),
        dropped=tuple(Dropped(d.x, d.y, d.reason, d.road, d.node, d.by) for d in spec.dropped),
        map_path=map_path,
    )
