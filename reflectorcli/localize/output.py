"""Fixes of many scans and their ``locate --json`` text (CONTRACT.md).

:func:`locate_scan_set` fixes a whole ``SCANS.json`` in vectorised chunks; :func:`fix_json` is one
fix as a JSON object; :func:`locate_json` is the whole ``--json`` document, encoded by msgspec.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import msgspec
import numpy as np
from numpy.typing import NDArray

from reflectorcli.io.scans import ScanSet
from reflectorcli.localize.localizer import REASONS, FixBatch, Localizer
from reflectorcli.units import json_float

__all__ = ["CHUNK", "locate_scan_set", "fix_json", "locate_json"]


def locate_scan_set(loc: Localizer, scans: ScanSet) -> list[FixBatch]:
    """Fix every scan of ``scans``, :data:`CHUNK` scans per vectorised call; one batch per chunk."""
    batches = []
    for s in range(0, len(scans), CHUNK):
        e = min(s + CHUNK, len(scans))
        n = int(scans.counts[s:e].max()) if e > s else 0
        batches.append(loc.locate_batch(scans.priors[s:e], scans.ranges[s:e, : max(n, 1)],
                                        scans.bearings[s:e, : max(n, 1)]))
    return batches


#: Scans per vectorised batch: bounds memory (a few kB per scan) while keeping numpy busy.
CHUNK = 4096


_r6 = json_float


def _g6(v: float) -> float | None:
    return None if not math.isfinite(v) else float(f"{v:.6g}")


def fix_json(fix: Any, ids_of: Any) -> dict[str, Any]:
    """One ``locate --json`` fix object (CONTRACT.md), plus ``chi2``/``dof``."""
    ok = bool(fix.ok)
    return {
        "ok": ok,
        "x": _r6(fix.x) if ok else None,
        "y": _r6(fix.y) if ok else None,
        "heading_deg": _r6(math.degrees(fix.heading)) if ok else None,
        "std_m": _g6(fix.std_m) if ok else None,
        "used": ids_of(fix.used),
        "rejected": int(fix.rejected),
        "reason": fix.reason,
        "chi2": _g6(fix.chi2) if math.isfinite(fix.chi2) else None,
        "dof": int(fix.dof),
    }


class _FixOut(msgspec.Struct):
    """One fix as ``locate --json`` writes it: :func:`fix_json`'s keys, in its order."""

    ok: bool
    x: float | msgspec.Raw | None
    y: float | msgspec.Raw | None
    heading_deg: float | msgspec.Raw | None
    std_m: float | msgspec.Raw | None
    used: list[str]
    rejected: int
    reason: str
    chi2: float | msgspec.Raw | None
    dof: int


class _Fixes(msgspec.Struct):
    fixes: list[_FixOut]


_ENCODER = msgspec.json.Encoder()


def _numbers(a: NDArray[np.float64], digits: int | None) -> list[Any]:
    """The numbers of ``a`` as :func:`fix_json` rounds them and :func:`json.dumps` writes them:
    ``round(v, digits)`` (``None``: six significant digits), NaN and infinity as null.

    msgspec writes a float below 1e-4 positionally and one from 1e16 up with a bare exponent
    (``0.000061``, ``1e16``) where Python's ``repr`` writes ``6.1e-05`` and ``1e+16``; otherwise the
    two are the same shortest text (checked on a million random doubles). Those few numbers (a
    coordinate within 0.1 mm of 0, a tiny chi-square) go in as their ``repr`` text.
    """
    # non-finite values stay NaN or infinity here, and msgspec writes null for them, as
    # json_float's None gives (so no per-value finiteness test)
    if digits is None:
        values = [float(f"{v:.6g}") for v in a.tolist()]
    else:
        values = [round(v, digits) + 0.0 for v in a.tolist()]
    m = np.abs(np.array(values))
    out: list[Any] = list(values)
    for i in np.flatnonzero((m > 0) & ((m < 1e-4) | (m >= 1e16)) & np.isfinite(m)).tolist():
        out[i] = msgspec.Raw(repr(values[i]).encode())
    return out


def locate_json(batches: Sequence[FixBatch], ids_of: Any) -> str:
    """The ``locate --json`` document of the fixes of ``batches``, byte for byte
    ``json.dumps({"fixes": [fix_json(f, ids_of) for f in fixes]}, ensure_ascii=False) + "\\n"``,
    built from the batches' arrays and encoded by msgspec.

    Parameters
    ----------
    batches : sequence of FixBatch
        Fixes of consecutive batches of scans (:func:`locate_scan_set`).
    ids_of : callable
        Reflector indices -> ids (:meth:`~reflectorcli.localize.Localizer.ids_of`).

    Returns
    -------
    str
        One JSON object, ``{"fixes": [...]}``, one entry per scan in order, and a newline.
    """
    fixes: list[_FixOut] = []
    for fb in batches:
        if not len(fb):
            continue
        assoc = fb.assoc
        mask = (assoc >= 0) & (np.arange(assoc.shape[1])[None, :] < fb.n_det[:, None])
        flat = assoc[mask]  # row-major: each scan's reflectors in detection order, as Fix.used
        ends = np.cumsum(mask.sum(1)).tolist()
        names: list[str] = []
        if len(flat):  # each reflector's id looked up once
            seen = np.zeros(int(flat.max()) + 1, bool)
            seen[flat] = True
            names = np.array(ids_of(np.flatnonzero(seen)), dtype=object)[(np.cumsum(seen) - 1)[flat]].tolist()
        used = [names[s:e] for s, e in zip([0, *ends[:-1]], ends)]
        ok = fb.ok[:, None]
        pose = np.where(ok, fb.pose, np.nan)  # null where refused
        pose[:, 2] = np.degrees(pose[:, 2])  # the same products as math.degrees
        x, y, h = (_numbers(pose[:, k], 6) for k in range(3))
        std = _numbers(np.where(fb.ok, fb.std_m, np.nan), None)
        fixes += map(_FixOut, fb.ok.tolist(), x, y, h, std, used, fb.rejected.tolist(),
                     [REASONS[c] for c in fb.code.tolist()], _numbers(fb.chi2, None), fb.dof.tolist())
    # msgspec writes no spaces; format(indent=0) puts json.dumps's ", " and ": " in
    return msgspec.json.format(_ENCODER.encode(_Fixes(fixes)), indent=0).decode() + "\n"
