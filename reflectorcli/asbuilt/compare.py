"""The as-built comparison: measured reflector positions against the plan, by id.

Reflectors are matched **by id** (the measured file is read by :mod:`reflectorcli.io.measured`):

- a planned reflector with a measured position is *checked*; its deviation ``(dx, dy)`` is
  measured minus planned, and it is *out of tolerance* when ``hypot(dx, dy) > tolerance``;
- a planned reflector absent from the file, or present with both ``x`` and ``y`` blank
  ("not found on site"), is *missing*;
- a measured id that is not in the plan is *unexpected* (an extra pole, or a mistyped id: the
  nearest planned reflector is reported to tell which).

The positions come from a survey sheet (``survey --check``) or from a drive (``map-reflectors``);
both judge a deviation by :func:`within_tolerance`. :mod:`reflectorcli.asbuilt.layout` turns
either result into the as-built layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from reflectorcli.errors import InputError, Issue, UsageError
from reflectorcli.io.measured import Measured
from numpy.typing import ArrayLike, NDArray

from reflectorcli.model.layout import Layout
from reflectorcli.units import json_float

__all__ = [
    "DEFAULT_TOLERANCE_M",
    "Deviation",
    "Unexpected",
    "AsBuiltCheck",
    "within_tolerance",
    "compare_as_built",
]


#: Default tolerance of the as-built check (CONTRACT.md), metres.
DEFAULT_TOLERANCE_M = 0.02


@dataclass(frozen=True)
class Deviation:
    """One checked reflector: planned and measured position, in metres."""

    id: str
    x_plan: float
    y_plan: float
    x: float
    y: float
    line: int
    ok: bool

    @property
    def dx(self) -> float:
        return self.x - self.x_plan

    @property
    def dy(self) -> float:
        return self.y - self.y_plan

    @property
    def error_m(self) -> float:
        return math.hypot(self.dx, self.dy)


@dataclass(frozen=True)
class Unexpected:
    """A measured reflector whose id is not in the plan, and the planned reflector nearest to it."""

    id: str
    x: float
    y: float
    line: int
    nearest: str | None
    nearest_m: float | None


@dataclass(frozen=True, eq=False)
class AsBuiltCheck:
    """The result of :func:`compare_as_built`."""

    plan: Layout
    measured: Measured
    tolerance: float
    #: one per planned reflector with a measured position, in plan order
    deviations: tuple[Deviation, ...]
    #: planned ids with no measured position, in plan order
    missing: tuple[str, ...]
    #: measured ids not in the plan, in file order
    unexpected: tuple[Unexpected, ...]

    @property
    def checked(self) -> int:
        return len(self.deviations)

    @cached_property
    def out_of_tolerance(self) -> tuple[Deviation, ...]:
        return tuple(d for d in self.deviations if not d.ok)

    @property
    def passed(self) -> bool:
        """True when nothing is missing and every checked reflector is within tolerance."""
        return not self.missing and not self.out_of_tolerance

    @cached_property
    def max_error_m(self) -> float:
        return max((d.error_m for d in self.deviations), default=0.0)

    @cached_property
    def rms_error_m(self) -> float:
        if not self.deviations:
            return 0.0
        return math.sqrt(sum(d.error_m**2 for d in self.deviations) / len(self.deviations))

    def to_json_dict(self) -> dict[str, Any]:
        """The ``survey --check --json`` object of CONTRACT.md, plus ``unexpected`` and statistics."""
        return {
            "pass": self.passed,
            "checked": self.checked,
            "missing": list(self.missing),
            "out_of_tolerance": [{"id": d.id, "dx": _r(d.dx), "dy": _r(d.dy), "error_m": _r(d.error_m)}
                                 for d in self.out_of_tolerance],
            "unexpected": [{"id": u.id, "x": _r(u.x), "y": _r(u.y), "nearest": u.nearest,
                            "nearest_m": None if u.nearest_m is None else _r(u.nearest_m)} for u in self.unexpected],
            "tolerance_m": _r(self.tolerance),
            "planned": len(self.plan),
            "max_error_m": _r(self.max_error_m),
            "rms_error_m": _r(self.rms_error_m),
        }


_r = json_float





# ----------------------------------------------------------------------------- comparing


#: a deviation written as exactly the tolerance passes (a hair of slack for the decimal digits)
TOLERANCE_SLACK_M = 1e-9


def within_tolerance(planned: ArrayLike, measured: ArrayLike, tolerance: float) -> NDArray[np.bool_]:
    """Whether each measured position is within ``tolerance`` metres of its planned one: the one
    judgement of ``survey --check`` and ``map-reflectors``.

    >>> within_tolerance([[0.0, 0.0], [1.0, 1.0]], [[0.02, 0.0], [1.0, 1.03]], 0.02).tolist()
    [True, False]
    """
    p = np.asarray(planned, dtype=float).reshape(-1, 2)
    m = np.asarray(measured, dtype=float).reshape(-1, 2)
    return np.asarray(np.hypot(m[:, 0] - p[:, 0], m[:, 1] - p[:, 1]) <= tolerance + TOLERANCE_SLACK_M)


def compare_as_built(plan: Layout, measured: Measured, *, tolerance: float = DEFAULT_TOLERANCE_M) -> AsBuiltCheck:
    """Match ``measured`` to ``plan`` by id; deviations, missing and unexpected reflectors.

    Raises :class:`~reflectorcli.errors.UsageError` for a negative or non-finite tolerance.
    """
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise UsageError(f"tolerance must be a non-negative number of metres, got {tolerance}")
    index = plan.index
    where = {rid: k for k, rid in enumerate(measured.ids)}
    found = np.array([not np.isnan(measured.xy[k, 0]) for k in range(len(measured))], dtype=bool)
    deviations: list[Deviation] = []
    missing: list[str] = []
    for k, rid in enumerate(plan.ids):
        m = where.get(rid)
        if m is None or not found[m]:
            missing.append(rid)
            continue
        px, py = plan.xy[k]
        mx, my = measured.xy[m]
        ok = bool(within_tolerance((px, py), (mx, my), tolerance)[0])
        deviations.append(Deviation(rid, float(px), float(py), float(mx), float(my), measured.lines[m], ok=ok))
    unexpected: list[Unexpected] = []
    tree = plan.tree if len(plan) else None
    for m, rid in enumerate(measured.ids):
        if rid in index:
            continue
        x, y = measured.xy[m]
        if not found[m]:
            unexpected.append(Unexpected(rid, math.nan, math.nan, measured.lines[m], None, None))
            continue
        near, dist = None, None
        if tree is not None:
            d, j = tree.query((x, y))
            near, dist = plan.ids[int(j)], float(d)
        unexpected.append(Unexpected(rid, float(x), float(y), measured.lines[m], near, dist))
    bad_blank = [u for u in unexpected if math.isnan(u.x)]
    if bad_blank:
        raise InputError(Issue(measured.file, u.line, "id", f"'{u.id}' is not a planned reflector and has no position",
                               "a row for an unplanned reflector needs its measured x and y") for u in bad_blank)
    return AsBuiltCheck(plan=plan, measured=measured, tolerance=float(tolerance), deviations=tuple(deviations),
                        missing=tuple(missing), unexpected=tuple(unexpected))
