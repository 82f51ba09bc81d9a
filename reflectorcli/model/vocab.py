"""The project's vocabulary: every choice a file, a command or an output may name, once.

Each choice is a :data:`typing.Literal` (what the schemas, pydantic's and msgspec's, take as a
field type) and a tuple of its names in that order (what code iterates, counts and indexes). The
tuple is read off the Literal, so the two cannot drift. No imports beyond :mod:`typing` and
:mod:`enum`: the command line can offer the choices without loading anything else.

>>> DROP_REASONS
('corridor', 'obstacle', 'omit')
>>> "mount" in SIDES
True
>>> Scheme("pid") is Scheme.PID
True
"""

from __future__ import annotations

from enum import StrEnum
from typing import Literal, get_args

__all__ = [
    "Side", "SIDES", "PLANNED_SIDES",
    "DropReason", "DROP_REASONS",
    "StartCase", "START_CASES",
    "Scheme", "SchemeName", "SCHEME_NAMES", "AUTO_LIMIT_SPACING_M", "scheme_for",
    "ReflectorType", "REFLECTOR_TYPES",
    "ObstacleKind", "OBSTACLE_KINDS",
    "MountKind", "MOUNT_KINDS",
    "FixKind", "FIX_KINDS",
    "GapReason", "GAP_REASONS",
    "LayoutKind", "LAYOUT_KIND", "LAYOUT_VERSION",
]

#: Where a layout's reflector came from: the placement rule's ``left``/``right`` of its road, the
#: map's ``extra`` list, a survey or a drive (``surveyed``), or an ``optimize`` mount spot.
Side = Literal["left", "right", "extra", "surveyed", "mount"]
SIDES: tuple[Side, ...] = get_args(Side)
#: The sides the placement rule itself produces (a reflector beside its road, at its node).
PLANNED_SIDES: tuple[Side, ...] = ("left", "right")

#: Why a planned spot holds no reflector, in the order they are tested.
DropReason = Literal["corridor", "obstacle", "omit"]
DROP_REASONS: tuple[DropReason, ...] = get_args(DropReason)

#: Start cases of a mission (CONTRACT.md): the node roles a layout's ``start_nodes`` list.
StartCase = Literal["charger", "previous_target", "return_path"]
START_CASES: tuple[StartCase, ...] = get_args(StartCase)

#: A road-centring scheme's name (a mission's ``control.scheme``, ``run --scheme``).
SchemeName = Literal["auto", "limit", "pid", "none"]
SCHEME_NAMES: tuple[SchemeName, ...] = get_args(SchemeName)


class Scheme(StrEnum):
    """A road-centring scheme; the value is the name in files and on the command line."""

    #: limit on a grid of 1 m or more, pid on finer grids
    AUTO = "auto"
    #: the paper's limit correction
    LIMIT = "limit"
    #: the paper's PID correction
    PID = "pid"
    #: heading hold only, no centring
    NONE = "none"


#: ``auto`` means the limit scheme on a grid this coarse or coarser, pid on finer grids (metres)
AUTO_LIMIT_SPACING_M = 1.0


def scheme_for(name: SchemeName, spacing_m: float) -> SchemeName:
    """The scheme ``name`` means on a grid of ``spacing_m``: ``auto`` resolved, the rest as named.

    >>> scheme_for("auto", 1.0), scheme_for("auto", 0.5), scheme_for("none", 0.5)
    ('limit', 'pid', 'none')
    """
    if name == "auto":
        return "limit" if spacing_m >= AUTO_LIMIT_SPACING_M else "pid"
    return name


#: A reflector's shape: a ``cylinder`` (diameter) or ``flat`` tape (width, facing).
ReflectorType = Literal["cylinder", "flat"]
REFLECTOR_TYPES: tuple[ReflectorType, ...] = get_args(ReflectorType)

#: An obstacle's kind in a map (drawing only; every kind blocks the laser).
ObstacleKind = Literal["shelf", "wall", "column", "other"]
OBSTACLE_KINDS: tuple[ObstacleKind, ...] = get_args(ObstacleKind)

#: A mount's kind (where ``optimize`` may put reflectors).
MountKind = Literal["wall", "column", "upright", "other"]
MOUNT_KINDS: tuple[MountKind, ...] = get_args(MountKind)

#: What the AGV navigates on: the full least-squares fix or the paper's two-reflector fix.
FixKind = Literal["full", "paper"]
FIX_KINDS: tuple[FixKind, ...] = get_args(FixKind)

#: Why a stretch of road is a coverage gap: too few reflectors ahead, too few in all, or a
#: geometry too poor for the position's standard deviation.
GapReason = Literal["ahead", "total", "geometry"]
GAP_REASONS: tuple[GapReason, ...] = get_args(GapReason)

#: The ``kind`` and ``version`` a layout file starts with.
LayoutKind = Literal["reflectorcli/layout"]
LAYOUT_KIND: LayoutKind = "reflectorcli/layout"
LAYOUT_VERSION: Literal[1] = 1
