"""Detection files for ``locate`` (``SCANS.json``, CONTRACT.md)::

    {"scans": [{"prior": [x, y, heading_deg], "detections": [[range_m, bearing_deg], ...]}, ...]}

A scan whose ``prior`` is absent or ``null`` is to be localized globally (issue 25): its row of
:attr:`ScanSet.priors` is NaN.

:func:`load_scans` reads one into padded arrays (SI radians): decoded by msgspec into a typed
schema, or, when that fails, read again value by value for located errors
(``file:line: scans[3].detections[2]: ...``) on JSON syntax errors and wrong shapes.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from dataclasses import dataclass
from typing import Any, Union

import msgspec
import numpy as np
from numpy.typing import NDArray

from reflectorcli.errors import InputError, Issue, did_you_mean, format_path
from reflectorcli.io.files import read_bytes
from reflectorcli.units import MAX_COORD_M

__all__ = [
    "COORD_LIMIT",
    "ScanSet",
    "load_scans",
]


COORD_LIMIT = MAX_COORD_M  # m or degrees


# ============================================================================= SCANS.json


@dataclass(frozen=True, eq=False)
class ScanSet:
    """Scans of a detection file: ``priors (S, 3)`` (heading in radians; NaN rows for scans
    without a prior), ``ranges``/``bearings`` ``(S, N)`` padded with NaN (bearings in radians),
    ``counts (S,)`` detections per scan."""

    file: str
    priors: NDArray[np.float64]
    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    counts: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.priors)

    @property
    def has_prior(self) -> NDArray[np.bool_]:
        """Per scan: True when it has a prior (tracking), False when it is localized globally."""
        out: NDArray[np.bool_] = np.asarray(np.isfinite(self.priors).all(1), dtype=bool)
        return out


def _json_lines(text: str) -> dict[tuple[str | int, ...], int]:
    """Line (1-based) of every value of a valid JSON document, keyed by its path.

    A small scanner that only runs when a problem has to be located (JSON libraries keep no
    lines), so the fast path can decode with msgspec.
    """
    lines: dict[tuple[str | int, ...], int] = {}
    i, n, line = 0, len(text), 1

    def ws() -> None:
        nonlocal i, line
        while i < n and text[i] in " \t\r\n":
            if text[i] == "\n":
                line += 1
            i += 1

    def string() -> str:
        nonlocal i
        j = i + 1
        while j < n:
            ch = text[j]
            if ch == "\\":
                j += 2
                continue
            if ch == '"':
                break
            j += 1
        s = json.loads(text[i: j + 1])
        i = j + 1
        return str(s)

    def value(loc: tuple[str | int, ...]) -> None:
        nonlocal i
        ws()
        lines[loc] = line
        if i >= n:
            return
        ch = text[i]
        if ch == "{":
            i += 1
            ws()
            if i < n and text[i] == "}":
                i += 1
                return
            while i < n:
                ws()
                key = string()
                ws()
                i += 1  # ':'
                value((*loc, key))
                ws()
                if i < n and text[i] == ",":
                    i += 1
                    continue
                i += 1  # '}'
                return
        elif ch == "[":
            i += 1
            ws()
            if i < n and text[i] == "]":
                i += 1
                return
            k = 0
            while i < n:
                value((*loc, k))
                k += 1
                ws()
                if i < n and text[i] == ",":
                    i += 1
                    continue
                i += 1  # ']'
                return
        elif ch == '"':
            string()
        else:
            while i < n and text[i] not in ",]} \t\r\n":
                i += 1

    value(())
    return lines


# ----------------------------------------------------------------------------- typed decoding
# The fast path: msgspec decodes the file straight into this schema (C speed, correctly rounded
# floats); the value checks then run on the arrays at once. Only a file that fails either goes to
# the slow second pass (json.loads, value by value), which says where.

#: ``int | float``: an integer comes back as an int, as from json.loads, so ``-0`` is ``0.0`` once
#: in an array (a float field would keep its sign) and a 30-digit integer is ``float(int)``.
_Number = Union[int, float]


class _Scan(msgspec.Struct, forbid_unknown_fields=True, gc=False):  # numbers only: no cycles to collect
    detections: list[tuple[_Number, _Number]]
    prior: Union[tuple[_Number, _Number, _Number], None] = None


class _ScansFile(msgspec.Struct, forbid_unknown_fields=True):
    scans: list[_Scan]


_DECODER = msgspec.json.Decoder(_ScansFile)


def _decode_typed(data: bytes) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]] | None:
    """``(priors (S, 3) in degrees, NaN rows where absent or null; detections (M, 2), counts (S,))``
    of a SCANS.json decoded by msgspec into :class:`_ScansFile`, the floats json.loads gives; None
    when it does not decode."""
    try:
        scans = _DECODER.decode(data).scans
    except msgspec.MsgspecError:
        return None
    chain = itertools.chain.from_iterable
    counts = np.fromiter(map(len, (s.detections for s in scans)), np.int64, len(scans))
    try:
        nan3 = (math.nan, math.nan, math.nan)
        priors = np.fromiter(chain(s.prior if s.prior is not None else nan3 for s in scans), float,
                             3 * len(scans)).reshape(-1, 3)
        flat = np.fromiter(chain(chain(s.detections for s in scans)), float, 2 * int(counts.sum())).reshape(-1, 2)
    except OverflowError:  # an integer of 309+ digits: the second pass says which
        return None
    return priors, flat, counts


def _is_num(v: Any) -> bool:
    return type(v) in (int, float) and math.isfinite(v)


def load_scans(path: str | os.PathLike[str]) -> ScanSet:
    """Read a ``locate`` detection file; every problem as a located :class:`InputError` issue."""
    file = str(path)
    raw = read_bytes(path, "scans file")
    typed = _decode_typed(raw)
    if typed is not None:
        pdeg, flat, counts = typed
        # the checks of the json.loads path, at once; any failure goes there to be located
        have = ~np.isnan(pdeg).all(1)  # scans without a prior: NaN rows, localized globally
        with np.errstate(invalid="ignore"):
            fine = (np.isfinite(pdeg[have]).all() and np.isfinite(flat).all() and bool((flat[:, 0] > 0).all())
                    and bool((np.abs(pdeg[have]) <= COORD_LIMIT).all()) and bool((np.abs(flat) <= COORD_LIMIT).all()))
        if fine:
            priors = pdeg.copy()
            priors[:, 2] = np.radians(pdeg[:, 2])  # the same product as math.radians
            return _scan_set(file, priors, flat, counts)
    # anything that does not decode or check: the slow second pass, json.loads value by value, to say where;
    # first, a map, layout, bag... given here is named as what it is
    from reflectorcli.io.kinds import refuse_other_kind

    refuse_other_kind(path, "scans", takes="locate takes LAYOUT SCANS.json")
    try:
        text = raw.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")  # as read_text() would
    except UnicodeDecodeError as exc:
        raise InputError.single(file, f"not UTF-8 text ({exc.reason})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError.single(file, f"JSON syntax error: {exc.msg} (column {exc.colno})", line=exc.lineno,
                                hint="check brackets, commas and quotes on this line and the one above") from None
    except RecursionError:
        raise InputError.single(file, "JSON nested too deeply") from None
    problems: list[tuple[tuple[str | int, ...], str, str | None]] = []
    example = 'e.g. {"scans": [{"prior": [1.0, 0.0, 90], "detections": [[2.5, 30.0], [2.7, -28.5]]}]}'
    scans: list[Any] = []
    if not isinstance(data, dict):
        problems.append(((), "the scans file must be a JSON object with a 'scans' list", example))
    elif "scans" not in data:
        problems.append(((), "missing key 'scans'", example))
    elif not isinstance(data["scans"], list):
        problems.append((("scans",), "'scans' must be a list of scans", example))
    else:
        scans = data["scans"]
        for key in data:
            if key != "scans":
                problems.append(((key,), f"unknown key '{key}'", "the file holds one key, 'scans'"))
    S = len(scans)
    priors = np.zeros((S, 3))
    counts = np.zeros(S, np.int64)
    dets: list[list[Any]] = []
    for k, sc in enumerate(scans):
        loc: tuple[str | int, ...] = ("scans", k)
        if not isinstance(sc, dict):
            problems.append((loc, "a scan must be an object with 'prior' and 'detections'", example))
            dets.append([])
            continue
        for key in sc:
            if key not in ("prior", "detections"):
                guess = did_you_mean(str(key), ("prior", "detections"))
                problems.append(((*loc, key), f"unknown key '{key}'",
                                 f"did you mean '{guess}'?" if guess else "a scan has 'prior' and 'detections'"))
        pr = sc.get("prior")
        if pr is None:  # absent or null: localized globally
            priors[k] = math.nan
        elif not (isinstance(pr, list) and len(pr) == 3 and all(_is_num(v) for v in pr)):
            problems.append(((*loc, "prior"), "'prior' must be three finite numbers [x_m, y_m, heading_deg]", None))
        elif max(abs(pr[0]), abs(pr[1]), abs(pr[2])) > COORD_LIMIT:
            problems.append(((*loc, "prior"), f"'prior' beyond {COORD_LIMIT:g} (m or degrees): not a real pose", None))
        else:
            priors[k] = (pr[0], pr[1], math.radians(pr[2]))
        dl = sc.get("detections")
        if dl is None:
            problems.append((loc, "missing 'detections'", "a list of [range_m, bearing_deg] pairs (may be empty)"))
            dets.append([])
            continue
        if not isinstance(dl, list):
            problems.append(((*loc, "detections"), "'detections' must be a list of [range_m, bearing_deg]", None))
            dets.append([])
            continue
        counts[k] = len(dl)
        dets.append(dl)
    # the detections of all scans checked at once (set comprehensions run at C speed); only when
    # something is off are they walked one by one to say where
    pairs = [d for dl in dets for d in dl]
    if pairs and not ({type(d) for d in pairs} == {list} and {len(d) for d in pairs} == {2}
                      and {type(v) for d in pairs for v in d} <= {int, float}):
        flat_ok = False
    else:
        flat = np.array(pairs, float).reshape(-1, 2)
        flat_ok = bool(np.isfinite(flat).all() and (flat[:, 0] > 0).all() and (np.abs(flat) <= COORD_LIMIT).all())
    if not flat_ok:
        for k, dl in enumerate(dets):
            for j, d in enumerate(dl):
                loc = ("scans", k, "detections", j)
                if type(d) is not list or len(d) != 2 or not (_is_num(d[0]) and _is_num(d[1])):
                    problems.append((loc, "a detection is [range_m, bearing_deg]: two finite numbers", None))
                elif d[0] <= 0:
                    problems.append(((*loc, 0), f"range must be positive, got {d[0]}", None))
                elif max(abs(d[0]), abs(d[1])) > COORD_LIMIT:
                    problems.append((loc, f"detection beyond {COORD_LIMIT:g} (m or degrees): not a real reading", None))
    if problems:
        lines = _json_lines(text)

        def line_of(loc: tuple[str | int, ...]) -> int:
            while loc and loc not in lines:
                loc = loc[:-1]
            return lines.get(loc, 1)

        raise InputError(Issue(file, line_of(loc), format_path(loc), msg, hint) for loc, msg, hint in problems[:200])
    return _scan_set(file, priors, flat, counts)


def _scan_set(file: str, priors: NDArray[np.float64], flat: NDArray[np.float64], counts: NDArray[np.int64]) -> ScanSet:
    """Pad the detections ``flat (M, 2)`` (range m, bearing deg), ``counts`` per scan, into a :class:`ScanSet`."""
    S = len(priors)
    N = int(counts.max()) if S else 0
    ranges = np.full((S, max(N, 1)), np.nan)
    bearings = np.full((S, max(N, 1)), np.nan)
    if N:
        rows = np.repeat(np.arange(S), counts)
        cols = np.arange(len(flat)) - np.repeat(np.cumsum(counts) - counts, counts)
        ranges[rows, cols] = flat[:, 0]
        bearings[rows, cols] = np.radians(flat[:, 1])
    return ScanSet(file, priors, ranges, bearings, counts)


# ============================================================================= lidar logs


