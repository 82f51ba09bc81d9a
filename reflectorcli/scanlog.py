"""Scan inputs: detection files for ``locate`` and real lidar logs for ``scan``.

Detection files (``SCANS.json``, CONTRACT.md)::

    {"scans": [{"prior": [x, y, heading_deg], "detections": [[range_m, bearing_deg], ...]}, ...]}

:func:`load_scans` reads one into padded arrays (SI radians) with located errors
(``file:line: scans[3].detections[2]: ...``) for JSON syntax errors and wrong shapes. A file in
the plain shape is read in bulk with numpy on its bytes (the same floats as ``json.loads``, bit
for bit); anything else, and every file with a bad value, goes through ``json.loads`` and checks
value by value, which say where.

Lidar logs (:func:`read_log`):

- **ROS 1 bags** (``*.bag``) and **ROS 2 bags** (a directory with ``metadata.yaml``, or its
  ``*.db3``/``*.mcap`` file), read with ``rosbags.highlevel.AnyReader`` (no ROS install):
  ``sensor_msgs/msg/LaserScan`` messages of one topic (``topic=`` picks it when there are several).
- **CSV** with the header ``angle_deg,range_m,intensity`` (one beam per row). Frames are told
  apart by an optional integer ``frame`` column, or, without it, by blank lines between frames.
  An optional ``t_s`` column gives each frame's time (the first row of the frame counts);
  otherwise the frame's time is its index. ``#`` starts a comment line. Beams without a return
  may have an empty, ``nan`` or ``inf`` range.

Reflector extraction (:func:`extract_reflectors`), per frame:

1. **Threshold** on intensity: given, or chosen from the whole log (:func:`choose_threshold`):
   when almost no beam carries any intensity (under ``SEGMENTED_FRACTION``) the log was
   thresholded upstream and every return counts; otherwise Kittler-Illingworth minimum-error
   thresholding on the log intensities of the returns, which, unlike Otsu, copes with a bright
   class of a few beams against a thousand of ordinary surfaces (Otsu only when the classes are
   too clean for it). The split counts only when its bright class is clearly brighter
   (``BRIGHT_RATIO``); without one, a log where most beams are empty is taken as thresholded
   upstream (many reflectors in view), any other has no reflectors.
2. **Clusters** of neighbouring beams above it (a gap of one beam is bridged; a range jump larger
   than the reflector's radius starts a new cluster); clusters wider than the cylinder could be
   are rejected.
3. **Centre** of a cylinder of known radius: least-squares circle fit with the radius fixed
   (Gauss-Newton on the centre), started behind the surface so it converges to the centre
   farther from the lidar. The detection's range is the distance to the centre, not the surface.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError, Issue, did_you_mean, format_path

__all__ = [
    "ScanSet",
    "load_scans",
    "LaserFrame",
    "read_log",
    "read_bag",
    "read_csv",
    "Detections",
    "ScanResult",
    "choose_threshold",
    "kittler_illingworth",
    "otsu",
    "extract_reflectors",
    "fit_cylinder",
    "scan_log",
    "CSV_COLUMNS",
]

CSV_COLUMNS = ("angle_deg", "range_m", "intensity")
#: Largest magnitude of a coordinate, range or angle in a SCANS.json (1,000 km / degrees): beyond it
#: a value is a typo, and squares of it would overflow.
COORD_LIMIT = 1e6
#: A log in which fewer beams than this fraction carry any intensity was thresholded upstream.
SEGMENTED_FRACTION = 0.1
#: The bright class must be this many times brighter (median) than the rest to count as reflectors.
BRIGHT_RATIO = 3.0
_LASERSCAN = "sensor_msgs/msg/LaserScan"


# ============================================================================= SCANS.json


@dataclass(frozen=True, eq=False)
class ScanSet:
    """Scans of a detection file: ``priors (S, 3)`` (heading in radians), ``ranges``/``bearings``
    ``(S, N)`` padded with NaN (bearings in radians), ``counts (S,)`` detections per scan."""

    file: str
    priors: NDArray[np.float64]
    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    counts: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.priors)


def _json_lines(text: str) -> dict[tuple[str | int, ...], int]:
    """Line (1-based) of every value of a valid JSON document, keyed by its path.

    A small scanner that only runs when a problem has to be located, so the fast path can use
    :func:`json.loads`.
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


# ----------------------------------------------------------------------------- bulk reader
# ``json.loads`` builds a Python object per number, list and dict, and the checks then walk them:
# about 1 s for 12,000 scans of 45 detections. A file in the plain shape (only the keys "scans",
# "prior" and "detections", no escapes, numbers) is instead read with numpy on its bytes at once:
# byte classes -> a token stream checked against the shape with one regular expression -> every
# number stepped through a JSON-number automaton together. Anything else (and any bad value) goes
# to the json.loads path, which gives the located errors; both paths give the same arrays.


def _table(chars: bytes) -> NDArray[np.bool_]:
    """Byte-class lookup table: True for the bytes in ``chars``."""
    t = np.zeros(256, bool)
    t[list(chars)] = True
    return t


_STRUCT = _table(b"{}[],:")
_NUMC = _table(b"0123456789+-.eE")
#: Byte classes in one lookup: 0 white space, 1 number character, a structural character itself,
#: 255 anything else.
_CLASS = np.where(_STRUCT, np.arange(256), np.where(_NUMC, 1, np.where(_table(b" \t\n\r"), 0, 255))).astype(np.uint8)
#: Keys and their one-letter tokens.
_KEYS = ((b"scans", ord("s")), (b"prior", ord("p")), (b"detections", ord("d")))
# the token stream: structural characters as themselves, "n" a number, "s"/"p"/"d" a key, and
# "D" for "[n,n]" (one detection; it occurs nowhere else in the shape)
_SCAN_TOK = rb"\{(?:p:\[n,n,n\],d:\[(?:D(?:,D)*)?\]|d:\[(?:D(?:,D)*)?\],p:\[n,n,n\])\}"
_DOC_TOK = re.compile(rb"\{s:\[(?:" + _SCAN_TOK + rb"(?:," + _SCAN_TOK + rb")*)?\]\}")
_POW10 = 10.0 ** np.arange(23)


def _number_automaton() -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Tables of a JSON-number automaton indexed by ``256 * state + byte``: the next state
    (times 256), and the mantissa's multiplier and added digit.

    States: 0 start, 1 '-', 2 leading 0, 3 integer digits, 4 '.', 5 fraction digits, 6 'e',
    7 exponent sign, 8 exponent digits, 9 error; ``10 + s`` is ``s`` after the number ended
    (absorbing), so all numbers step together past their ends. 12, 13, 15 and 18 accept.
    """
    t = np.full((20, 256), 9, np.int64)
    d = list(b"0123456789")
    t[0, 45] = 1
    for s in (0, 1):
        t[s, 48] = 2
        t[s, d[1:]] = 3
    t[3, d] = 3
    for s in (2, 3):
        t[s, 46] = 4
    for s in (4, 5):
        t[s, d] = 5
    for s in (2, 3, 5):
        t[s, list(b"eE")] = 6
    t[6, list(b"+-")] = 7
    for s in (6, 7, 8):
        t[s, d] = 8
    for s in range(10):
        t[s, ~_NUMC] = s + 10
        t[s + 10, :] = s + 10
    mant = np.isin(t, (2, 3, 5)) & _table(b"0123456789")[None, :]
    mul = np.where(mant, 10.0, 1.0)
    dig = np.where(mant, np.arange(256.0)[None, :] - 48.0, 0.0)
    return (t * 256).ravel(), mul.ravel(), dig.ravel()


_NUM_NEXT, _NUM_MUL, _NUM_DIG = _number_automaton()
_NUM_RE = re.compile(rb"-?(?:0|[1-9][0-9]*)(\.[0-9]+)?([eE][-+]?[0-9]+)?")
#: Longest number the automaton steps through; longer ones (rare) are checked one by one.
_NUM_WIDTH = 24


def _parse_numbers(data: bytes, b: NDArray[np.uint8], ns: NDArray[np.int64],
                   ne: NDArray[np.int64]) -> NDArray[np.float64] | None:
    """Values of the JSON numbers ``data[ns[i]:ne[i]]``, exactly the floats ``json.loads`` gives
    (an integer as ``float(int)``: ``-0`` is ``0.0``), or None when one is not a JSON number."""
    ln = ne - ns
    long = ln > _NUM_WIDTH
    v = np.empty(len(ns))
    for i in np.flatnonzero(long).tolist():
        tok = data[ns[i]: ne[i]]
        match = _NUM_RE.fullmatch(tok)
        if not match:
            return None
        v[i] = float(tok) if match.group(1) or match.group(2) else float(int(tok))
    short = ~long
    st, en = ns[short], ne[short]
    W = int((en - st).max()) + 1 if len(st) else 0
    bp = np.concatenate([b, np.full(W, 32, np.uint8)])
    s = np.zeros(len(st), np.int64)
    m = np.zeros(len(st))
    for j in range(W):  # one step of every number per column: W ~ 10 steps, not 10^6
        k = s + bp.take(st + j)
        s = _NUM_NEXT.take(k)
        m *= _NUM_MUL.take(k)
        m += _NUM_DIG.take(k)
    s >>= 8
    if not np.isin(s, (12, 13, 15, 18)).all():
        return None
    # fraction digits: from the number's '.' (at most one, the automaton saw to it) to its end;
    # with an exponent the count is wrong, but those numbers go through float() below
    nfrac = np.zeros(len(ns), np.int64)
    dots = np.flatnonzero(b == 46)  # each inside a number: outside them a '.' is no JSON
    if len(dots):
        at = np.searchsorted(ns, dots, side="right") - 1
        nfrac[at] = ne[at] - dots - 1
    nfrac = nfrac[short]
    # m / 10**k with m < 2**53 and k <= 22 divides two exact doubles: correctly rounded, as
    # float() is; anything else (exponents, 16+ digits) goes through float() one by one
    val = m / _POW10[np.minimum(nfrac, 22)]
    isint = s <= 13  # json.loads gives an int for these, and int -0 is 0
    val = np.where((b[st] == 45) & ~(isint & (m == 0)), -val, val)
    for i in np.flatnonzero((m >= 2.0 ** 53) | (nfrac > 22) | (s == 18)).tolist():
        tok = data[st[i]: en[i]]
        val[i] = float(tok) if isint[i] == 0 else float(int(tok))
    v[short] = val
    return v


def _bulk_scans(data: bytes) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]] | None:
    """``(priors (S, 3) in degrees, detections (M, 2), counts (S,))`` of a SCANS.json in the plain
    shape, as ``json.loads`` would read it; None when the file is anything else."""
    a = np.frombuffer(data, np.uint8)
    L = len(a)
    if L < 2:
        return None
    q = np.flatnonzero(a == 34)
    if len(q) % 2:
        return None
    qo, qc = q[0::2], q[1::2]
    ln = qc - qo - 1
    first = a[np.minimum(qo + 1, L - 1)]
    code = np.zeros(len(qo), np.uint8)
    for key, c in _KEYS:
        sel = (ln == len(key)) & (first == key[0])
        o = qo[sel]
        if len(o) and not (a[o[:, None] + np.arange(1, len(key) + 1)] == np.frombuffer(key, np.uint8)).all():
            return None
        code[sel] = c
    if not code.all():  # another string, an escape (backslash) or a non-ASCII byte in one
        return None
    b = a.copy()
    w = ln + 2
    b[np.repeat(qo - np.cumsum(w) + w, w) + np.arange(int(w.sum()))] = 32  # keys blanked: 'e' is numeric
    kind = _CLASS.take(b)
    if (kind == 255).any():  # true, null, NaN, non-ASCII, ...
        return None
    num = kind == 1
    if num[0] or num[-1]:
        return None
    edge = np.flatnonzero(num[1:] != num[:-1]) + 1
    ns, ne = edge[0::2], edge[1::2]
    kind[ns] = 110  # "n"; the number's other bytes stay 1 and drop out below
    kind[qo] = code
    tok = kind[kind > 1].tobytes().replace(b"[n,n]", b"D")
    if not _DOC_TOK.fullmatch(tok):
        return None
    vals = _parse_numbers(data, b, ns, ne)
    if vals is None:
        return None
    t = np.frombuffer(tok, np.uint8)
    is_n, is_d = t == 110, t == 68
    is_prior = np.repeat(is_n, is_n + 2 * is_d)  # the numbers in file order: prior or detection
    opens = t == 123
    counts = np.bincount((np.cumsum(opens) - 2)[is_d], minlength=int(opens.sum()) - 1).astype(np.int64)
    return vals[is_prior].reshape(-1, 3), vals[~is_prior].reshape(-1, 2), counts


def _is_num(v: Any) -> bool:
    return type(v) in (int, float) and math.isfinite(v)


def load_scans(path: str | os.PathLike[str]) -> ScanSet:
    """Read a ``locate`` detection file; every problem as a located :class:`InputError` issue."""
    file = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError.single(file, "scans file not found", hint="check the path") from None
    except IsADirectoryError:
        raise InputError.single(file, "is a directory, not a scans file") from None
    except OSError as exc:
        raise InputError.single(file, f"cannot read: {exc.strerror}") from None
    bulk = _bulk_scans(raw)
    if bulk is not None:
        pdeg, flat, counts = bulk
        # the checks of the json.loads path, at once; any failure goes there to be located
        with np.errstate(invalid="ignore"):
            fine = (np.isfinite(pdeg).all() and np.isfinite(flat).all() and bool((flat[:, 0] > 0).all())
                    and bool((np.abs(pdeg) <= COORD_LIMIT).all()) and bool((np.abs(flat) <= COORD_LIMIT).all()))
        if fine:
            priors = pdeg.copy()
            priors[:, 2] = np.radians(pdeg[:, 2])  # the same product as math.radians
            return _scan_set(file, priors, flat, counts)
    # anything unusual or wrong: json.loads, value by value, to say where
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
        if pr is None:
            problems.append((loc, "missing 'prior'", "the dead-reckoned pose [x_m, y_m, heading_deg]"))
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


@dataclass(frozen=True, eq=False)
class LaserFrame:
    """One lidar sweep: beam angles (rad, CCW from forward), ranges (m, NaN = no return),
    intensities (NaN when the log has none), time ``t`` (s)."""

    t: float
    angles: NDArray[np.float64]
    ranges: NDArray[np.float64]
    intensities: NDArray[np.float64]
    range_min: float = 0.0
    range_max: float = math.inf


def _ros2_bag_dir(path: Path) -> Path | None:
    if path.is_dir() and (path / "metadata.yaml").exists():
        return path
    if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
        return path.parent
    return None


def read_log(path: str | os.PathLike[str], *, topic: str | None = None) -> list[LaserFrame]:
    """Frames of a lidar log: ROS 1 bag, ROS 2 bag (directory, ``.db3`` or ``.mcap``) or CSV."""
    p = Path(path)
    if not p.exists():
        raise InputError.single(str(p), "log not found", hint="check the path")
    if p.suffix.lower() == ".csv":
        return read_csv(p)
    if p.suffix == ".bag" or _ros2_bag_dir(p) is not None:
        return read_bag(p, topic=topic)
    if p.is_dir():
        raise InputError.single(str(p), "directory is not a ROS 2 bag (no metadata.yaml)",
                                hint="give a ROS 2 bag directory, a ROS 1 .bag file or a .csv log")
    raise InputError.single(str(p), f"unknown log format '{p.suffix or p.name}'",
                            hint="supported: ROS 1 .bag, ROS 2 bag directory (.db3/.mcap), .csv")


def read_bag(path: str | os.PathLike[str], *, topic: str | None = None) -> list[LaserFrame]:
    """``LaserScan`` frames of one topic of a ROS 1 or ROS 2 bag, in recording order."""
    from rosbags.highlevel import AnyReader

    p = Path(path)
    bag = _ros2_bag_dir(p) or p
    file = str(p)
    frames: list[LaserFrame] = []
    try:
        with AnyReader([bag]) as reader:
            scans = [c for c in reader.connections if c.msgtype == _LASERSCAN]
            topics = sorted({c.topic for c in scans})
            if not topics:
                have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise InputError.single(file, "no sensor_msgs/LaserScan topic in the bag",
                                        hint="topics: " + (", ".join(have) or "none"))
            if topic is None:
                if len(topics) > 1:
                    raise InputError.single(file, f"{len(topics)} LaserScan topics: " + ", ".join(topics),
                                            hint="choose one with --topic")
                topic = topics[0]
            elif topic not in topics:
                guess = did_you_mean(topic, topics)
                raise InputError.single(file, f"no LaserScan topic '{topic}'",
                                        hint=f"did you mean '{guess}'?" if guess else "topics: " + ", ".join(topics))
            conns = [c for c in scans if c.topic == topic]
            for conn, stamp, raw in reader.messages(connections=conns):
                m: Any = reader.deserialize(raw, conn.msgtype)
                rng = np.asarray(m.ranges, np.float64)
                n = len(rng)
                ang = float(m.angle_min) + float(m.angle_increment) * np.arange(n, dtype=np.float64)
                inten = np.asarray(m.intensities, np.float64)
                if len(inten) != n:
                    inten = np.full(n, np.nan)
                hs = m.header.stamp
                t = hs.sec + hs.nanosec * 1e-9 if (hs.sec or hs.nanosec) else stamp * 1e-9
                rmin, rmax = float(m.range_min), float(m.range_max)
                bad = ~np.isfinite(rng) | (rng < rmin) | (rng > rmax)
                frames.append(LaserFrame(float(t), ang, np.where(bad, np.nan, rng), inten, rmin, rmax))
    except InputError:
        raise
    except Exception as exc:  # rosbags raises its own error types for damaged bags
        raise InputError.single(file, f"cannot read the bag: {type(exc).__name__}: {exc}",
                                hint="is it a complete ROS 1 .bag or ROS 2 bag directory?") from None
    return frames


def read_csv(path: str | os.PathLike[str]) -> list[LaserFrame]:
    """Frames of a CSV log (see the module docstring for the framing)."""
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError.single(file, f"not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise InputError.single(file, f"cannot read: {exc.strerror}") from None
    lines = text.splitlines()
    head_no = next((k for k, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")), None)
    hint = "the first line names the columns: angle_deg,range_m,intensity[,frame][,t_s]"
    if head_no is None:
        raise InputError.single(file, "CSV log is empty", hint=hint)
    header = [h.strip() for h in next(csv.reader([lines[head_no]]))]
    issues: list[Issue] = []
    for name in CSV_COLUMNS:
        if name not in header:
            guess = did_you_mean(name, header)
            issues.append(Issue(file, head_no + 1, "header", f"missing column '{name}'",
                                f"did you mean to name '{guess}' '{name}'?" if guess else hint))
    for h in header:
        if h not in (*CSV_COLUMNS, "frame", "t_s"):
            guess = did_you_mean(h, (*CSV_COLUMNS, "frame", "t_s"))
            issues.append(Issue(file, head_no + 1, "header", f"unknown column '{h}'",
                                f"did you mean '{guess}'?" if guess else hint))
    if issues:
        raise InputError(issues)
    col = {h: k for k, h in enumerate(header)}
    has_frame = "frame" in col
    rows: list[tuple[int, float, float, float, float]] = []  # frame key, angle, range, intensity, t
    frame_key = 0
    gap = False
    for ln_no in range(head_no + 1, len(lines)):
        raw = lines[ln_no]
        if not raw.strip():
            gap = True
            continue
        if raw.lstrip().startswith("#"):
            continue
        if gap and not has_frame and rows:
            frame_key += 1
        gap = False
        cells = next(csv.reader([raw]))
        if len(cells) != len(header):
            issues.append(Issue(file, ln_no + 1, f"row {ln_no + 1}", f"{len(cells)} cells, header has {len(header)}"))
            continue
        vals: dict[str, float] = {}
        for name, k in col.items():
            cell = cells[k].strip()
            if name == "range_m" and cell.lower() in ("", "nan", "inf", "+inf"):
                vals[name] = math.nan
                continue
            try:
                vals[name] = float(cell)
            except ValueError:
                issues.append(Issue(file, ln_no + 1, name, f"not a number: {cell!r}"))
                continue
            if not math.isfinite(vals[name]):
                issues.append(Issue(file, ln_no + 1, name, f"must be finite, got {cell!r}"))
        if len(vals) != len(col):
            continue
        if has_frame:
            if vals["frame"] != int(vals["frame"]):
                issues.append(Issue(file, ln_no + 1, "frame", f"frame must be an integer, got {cells[col['frame']]!r}"))
                continue
            key = int(vals["frame"])
        else:
            key = frame_key
        if not math.isnan(vals["range_m"]) and vals["range_m"] < 0:
            issues.append(Issue(file, ln_no + 1, "range_m", f"range must not be negative, got {vals['range_m']}"))
            continue
        rows.append((key, vals["angle_deg"], vals["range_m"], vals["intensity"], vals.get("t_s", math.nan)))
        if len(issues) > 200:
            break
    if issues:
        raise InputError(issues)
    if not rows:
        raise InputError.single(file, "CSV log has no beams", line=head_no + 1, hint=hint)
    arr = np.array(rows, float)
    keys = arr[:, 0].astype(np.int64)
    frames: list[LaserFrame] = []
    # frames in order of first appearance; beams of a frame sorted by angle
    _, first = np.unique(keys, return_index=True)
    for fi, start in enumerate(np.sort(first)):
        sel = keys == keys[start]
        a = arr[sel]
        a = a[np.argsort(a[:, 1], kind="stable")]
        t = float(a[0, 4]) if "t_s" in col else float(fi)
        frames.append(LaserFrame(t, np.radians(a[:, 1]), a[:, 2], a[:, 3]))
    return frames


# ============================================================================= extraction


@dataclass(frozen=True, eq=False)
class Detections:
    """Reflectors found in one frame: centre ``ranges`` (m), ``bearings`` (rad), beams per
    reflector (``hits``), peak intensity and nearest surface range."""

    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    hits: NDArray[np.int64]
    intensity: NDArray[np.float64]
    surface: NDArray[np.float64]
    #: clusters above the threshold that could not be a cylinder of the given radius
    rejected: int = 0

    def __len__(self) -> int:
        return len(self.ranges)


@dataclass(frozen=True, eq=False)
class ScanResult:
    """Every frame's detections and how they were found."""

    frames: tuple[LaserFrame, ...]
    detections: tuple[Detections, ...]
    threshold: float
    threshold_method: str
    radius: float
    warnings: tuple[str, ...] = field(default=())


def kittler_illingworth(values: NDArray[np.float64], bins: int = 256) -> float | None:
    """Minimum-error threshold (Kittler & Illingworth 1986) of a sample; None when it has no two classes."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) < 4 or v.max() <= v.min():
        return None
    h, e = np.histogram(v, bins=bins)
    c = (e[:-1] + e[1:]) / 2
    p = h / h.sum()
    P0 = np.cumsum(p)
    P1 = 1 - P0
    m0 = np.cumsum(p * c)
    s0 = np.cumsum(p * c * c)
    with np.errstate(all="ignore"):
        mu0, mu1 = m0 / P0, (m0[-1] - m0) / P1
        v0 = s0 / P0 - mu0**2
        v1 = (s0[-1] - s0) / P1 - mu1**2
        J = 1 + P0 * np.log(v0) + P1 * np.log(v1) - 2 * (P0 * np.log(P0) + P1 * np.log(P1))
    # a class narrower than one bin is a histogram artefact, not a Gaussian
    width2 = (e[1] - e[0]) ** 2
    ok = (P0 > 0) & (P1 > 1e-12) & (v0 > width2) & (v1 > width2)
    if not ok.any():
        return None
    J = np.where(ok, J, np.inf)
    return float(e[int(np.argmin(J)) + 1])


def choose_threshold(frames: Sequence[LaserFrame]) -> tuple[float, str]:
    """An intensity threshold for reflector beams, from the whole log: ``(threshold, method)``."""
    inten = np.concatenate([f.intensities for f in frames]) if frames else np.zeros(0)
    inten = inten[np.isfinite(inten)]
    if len(inten) == 0:
        return math.nan, "none (the log has no intensities)"
    returns = inten[inten > 0]
    if len(returns) == 0:
        return math.inf, "none (no beam has any intensity)"
    segmented = (float(returns.min()), "segmented log (background zeroed): every return")
    frac = len(returns) / len(inten)
    if frac < SEGMENTED_FRACTION:
        # almost every beam carries nothing: the log was thresholded upstream
        return segmented
    logs = np.log(returns)
    t = kittler_illingworth(logs)
    method = "minimum-error (Kittler-Illingworth) on log intensity"
    if t is None:  # classes narrower than a histogram bin (clean synthetic levels): Otsu copes
        t = otsu(logs)
        method = "Otsu on log intensity"
    if t is not None:
        lo, hi = logs[logs < t], logs[logs >= t]
        # a retro-reflector returns several times what a diffuse surface does; a split of one
        # broad class is not a reflector class
        if len(lo) and len(hi) and float(np.median(hi) - np.median(lo)) >= math.log(BRIGHT_RATIO):
            return float(math.exp(t)), method
    if frac < 0.5:
        # no bright class among the returns, and most beams carry nothing: thresholded upstream
        # in view of many reflectors
        return segmented
    return math.inf, f"none (no intensity class {BRIGHT_RATIO:g}x brighter than the rest)"


def otsu(values: NDArray[np.float64], bins: int = 256) -> float | None:
    """Otsu's threshold (maximum between-class variance); the middle of the best plateau."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) < 2 or v.max() <= v.min():
        return None
    h, e = np.histogram(v, bins=bins)
    c = (e[:-1] + e[1:]) / 2
    w0 = np.cumsum(h).astype(float)
    w1 = w0[-1] - w0
    m0 = np.cumsum(h * c)
    with np.errstate(all="ignore"):
        sb = np.nan_to_num((m0[-1] * w0 / w0[-1] - m0) ** 2 / (w0 * w1))
    best = np.flatnonzero(sb >= sb.max() * (1 - 1e-12))
    return float((e[best[0] + 1] + e[best[-1] + 1]) / 2)


def fit_cylinder(angles: NDArray[np.float64], ranges: NDArray[np.float64], radius: float,
                 iterations: int = 20) -> tuple[float, float]:
    """Centre ``(range, bearing)`` of a cylinder of known ``radius`` from surface points.

    Least squares on ``|p_i - c| - radius`` over the centre ``c`` (Gauss-Newton), started at the
    nearest surface range plus the radius along the mean bearing. One beam: its range plus the
    radius, on its bearing.

    Examples
    --------
    Three points on a 45 mm cylinder whose centre is 2 m straight ahead:

    >>> a = np.array([-0.01, 0.0, 0.01])
    >>> u = 2.0 * np.sin(a)                       # lateral offsets of the beams at the centre
    >>> r = 2.0 * np.cos(a) - np.sqrt(0.045**2 - u**2)
    >>> d, b = fit_cylinder(a, r, 0.045)
    >>> round(d, 9), abs(round(b, 9))
    (2.0, 0.0)
    """
    a = np.asarray(angles, float)
    r = np.asarray(ranges, float)
    if len(r) == 1:
        return float(r[0] + radius), float(a[0])
    x, y = r * np.cos(a), r * np.sin(a)
    b0 = math.atan2(float(np.sin(a).mean()), float(np.cos(a).mean()))
    d0 = float(r.min()) + radius
    c = np.array([d0 * math.cos(b0), d0 * math.sin(b0)])
    for _ in range(iterations):
        dx, dy = x - c[0], y - c[1]
        dist = np.maximum(np.hypot(dx, dy), 1e-12)
        res = dist - radius
        J = np.stack([-dx / dist, -dy / dist], 1)
        JTJ = J.T @ J
        if abs(np.linalg.det(JTJ)) < 1e-18:  # points on a line through c: keep the start
            break
        step = np.linalg.solve(JTJ, -J.T @ res)
        c = c + step
        if float(np.hypot(*step)) < 1e-9:
            break
    d = float(np.hypot(*c))
    if not math.isfinite(d) or d < float(r.min()):  # converged in front of the surface: refuse it
        d, bearing = float(np.median(r)) + radius, b0
    else:
        bearing = math.atan2(float(c[1]), float(c[0]))
    return d, bearing


def _clusters(above: NDArray[np.bool_], ranges: NDArray[np.float64], max_jump: float) -> Iterator[NDArray[np.int64]]:
    idx = np.flatnonzero(above)
    if len(idx) == 0:
        return
    # split where more than one beam is missing or the range jumps
    brk = (np.diff(idx) > 2) | (np.abs(np.diff(ranges[idx])) > max_jump)
    starts = np.r_[0, np.flatnonzero(brk) + 1]
    ends = np.r_[starts[1:], len(idx)]
    for s, e in zip(starts, ends):
        yield idx[s:e]


def extract_reflectors(frame: LaserFrame, *, radius: float, threshold: float) -> Detections:
    """Reflector centres in one frame (see the module docstring)."""
    r = frame.ranges
    inten = frame.intensities
    with np.errstate(invalid="ignore"):
        above = np.isfinite(r) & (inten >= threshold) & np.isfinite(inten)
    out_r, out_b, out_h, out_i, out_s = [], [], [], [], []
    rejected = 0
    step = float(np.median(np.abs(np.diff(frame.angles)))) if len(frame.angles) > 1 else 0.0
    for cl in _clusters(above, r, radius):
        rr, aa = r[cl], frame.angles[cl]
        span = float(aa.max() - aa.min())
        chord = float(rr.min()) * span
        # the cylinder shows at most its diameter, plus one beam's width of footprint at each edge
        if chord > 2.0 * radius + 2.0 * float(rr.max()) * step + 1e-9:
            rejected += 1
            continue
        d, b = fit_cylinder(aa, rr, radius)
        out_r.append(d)
        out_b.append(b)
        out_h.append(len(cl))
        out_i.append(float(np.max(inten[cl])))
        out_s.append(float(rr.min()))
    return Detections(np.array(out_r, float), np.array(out_b, float), np.array(out_h, np.int64),
                      np.array(out_i, float), np.array(out_s, float), rejected)


def scan_log(frames: Sequence[LaserFrame], *, radius: float, threshold: float | None = None) -> ScanResult:
    """Extract reflectors from every frame; threshold chosen from the log when not given."""
    warnings: list[str] = []
    if threshold is None:
        thr, method = choose_threshold(frames)
        if not math.isfinite(thr):
            warnings.append(f"no intensity threshold could be chosen: {method}; give one with --threshold")
    else:
        thr, method = float(threshold), "given"
    if frames and all(np.isnan(f.intensities).all() for f in frames):
        warnings.append("the log has no intensities: reflectors cannot be told from other surfaces")
    dets = tuple(extract_reflectors(f, radius=radius, threshold=thr) if math.isfinite(thr)
                 else Detections(*(np.zeros(0),) * 2, np.zeros(0, np.int64), *(np.zeros(0),) * 2)
                 for f in frames)
    return ScanResult(tuple(frames), dets, thr, method, radius, tuple(warnings))
