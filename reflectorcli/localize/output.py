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
from reflectorcli.localize.globalloc import GlobalResult
from reflectorcli.localize.localizer import REASONS, FixBatch, Localizer
from reflectorcli.units import json_float

__all__ = ["CHUNK", "locate_scan_set", "fix_json", "global_fix_json", "locate_json"]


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


def fix_json(fix: Any, ids_of: Any, mode: str = "tracking") -> dict[str, Any]:
    """One ``locate --json`` fix object (CONTRACT.md), plus ``chi2``/``dof`` and ``mode``."""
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
        "mode": mode,
    }


def global_fix_json(res: GlobalResult, n_det: int, ids_of: Any) -> dict[str, Any]:
    """A global localization's ``locate --json`` fix object: :func:`fix_json`'s keys with
    ``mode: "global"``, ``reason`` one of ``"ambiguous"``, ``"no_match"``, ``"too_few"`` (``""``
    when ok) and, when ambiguous, ``alike: [[x, y, heading_deg], ...]`` best first."""
    ok = bool(res.ok)
    best = res.hypotheses[0] if ok and res.hypotheses else None
    pose = res.pose if ok and res.pose is not None else (math.nan, math.nan, math.nan)
    chi2 = best.chi2 if best is not None else math.nan
    out: dict[str, Any] = {
        "ok": ok,
        "x": _r6(pose[0]) if ok else None,
        "y": _r6(pose[1]) if ok else None,
        "heading_deg": _r6(math.degrees(pose[2])) if ok else None,
        "std_m": _g6(res.std_m) if ok and res.std_m is not None else None,
        "used": ids_of(list(res.used)),
        "rejected": int(n_det - len(res.used)),
        "reason": res.reason or "",
        "chi2": _g6(chi2) if math.isfinite(chi2) else None,
        "dof": max(2 * len(res.used) - 3, 0),
        "mode": "global",
    }
    if res.reason == "ambiguous":
        out["alike"] = [[_r6(x), _r6(y), _r6(math.degrees(h))] for x, y, h in res.alike]
    return out


class _FixOut(msgspec.Struct):
    """One fix as ``locate --json`` writes it: :func:`fix_json`'s keys, in its order (``alike``
    only where set)."""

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
    mode: str
    alike: list[list[float | msgspec.Raw | None]] | msgspec.UnsetType = msgspec.UNSET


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


def locate_json(batches: Sequence[FixBatch], ids_of: Any,
                global_fixes: dict[int, dict[str, Any]] | None = None) -> str:
    """The ``locate --json`` document of the fixes of ``batches``, byte for byte
    ``json.dumps({"fixes": [fix_json(f, ids_of) for f in fixes]}, ensure_ascii=False) + "\\n"``,
    built from the batches' arrays and encoded by msgspec.

    Parameters
    ----------
    batches : sequence of FixBatch
        Fixes of consecutive batches of scans (:func:`locate_scan_set`).
    ids_of : callable
        Reflector indices -> ids (:meth:`~reflectorcli.localize.Localizer.ids_of`).
    global_fixes : dict, optional
        Scan index -> :func:`global_fix_json` object, written in place of the batch's entry.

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
                     [REASONS[c] for c in fb.code.tolist()], _numbers(fb.chi2, None), fb.dof.tolist(),
                     ["tracking"] * len(fb))
    for k, g in (global_fixes or {}).items():
        num = {key: _numbers(np.array([g[key]], float), 6 if key in ("x", "y", "heading_deg") else None)[0]
               for key in ("x", "y", "heading_deg", "std_m", "chi2")}
        alike: Any = msgspec.UNSET
        if "alike" in g:
            alike = [_numbers(np.array(a, float), 6) for a in g["alike"]]
        fixes[k] = _FixOut(g["ok"], num["x"], num["y"], num["heading_deg"], num["std_m"], g["used"],
                           g["rejected"], g["reason"], num["chi2"], g["dof"], "global", alike)
    # msgspec writes no spaces; format(indent=0) puts json.dumps's ", " and ": " in
    return msgspec.json.format(_ENCODER.encode(_Fixes(fixes)), indent=0).decode() + "\n"
