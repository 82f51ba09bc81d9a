"""``reflectorcli locate``: pose fixes from reflector detections, many scans per call."""

from __future__ import annotations

import json
import math
import re
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from .common import EXIT_FAIL, app, err, handled, out

__all__ = ["locate_cmd", "fix_json", "fixes_json"]

#: Scans per vectorised batch: bounds memory (a few kB per scan) while keeping numpy busy.
CHUNK = 4096


def _r6(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 6)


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


#: What json.dumps(ensure_ascii=False) escapes in a string; ids without any are quoted as they are.
_JSON_ESCAPE = re.compile(r'[\x00-\x1f\\"]')


def _json_str(s: str) -> str:
    return f'"{s}"' if _JSON_ESCAPE.search(s) is None else json.dumps(s, ensure_ascii=False)


def _r6_text(v: float) -> str:
    """``json.dumps(_r6(v))``."""
    return repr(round(v, 6)) if math.isfinite(v) else "null"


def _g6_text(v: float) -> str:
    """``json.dumps(_g6(v))``."""
    return repr(float(f"{v:.6g}")) if math.isfinite(v) else "null"


def fixes_json(fb: Any, ids_of: Any) -> list[str]:
    """The JSON text of every fix of a :class:`~reflectorcli.localize.FixBatch`, byte for byte
    ``json.dumps(fix_json(fb.fix(i), ids_of))``, built from the batch's arrays.

    Making a :class:`~reflectorcli.localize.Fix` and a dict per scan and letting ``json.dumps``
    walk them cost as much as the fixes themselves; here each reflector used is encoded once and
    each scan is one format of columns already turned to text.

    Parameters
    ----------
    fb : FixBatch
        Fixes of a batch of scans.
    ids_of : callable
        Reflector indices -> ids (:meth:`~reflectorcli.localize.Localizer.ids_of`).

    Returns
    -------
    list of str
        One JSON object per scan, in order (join with ``", "`` inside ``{"fixes": [...]}``).
    """
    import numpy as np

    from ..localize import REASONS

    S = len(fb)
    if not S:
        return []
    assoc = fb.assoc
    mask = (assoc >= 0) & (np.arange(assoc.shape[1])[None, :] < fb.n_det[:, None])
    flat = assoc[mask]  # row-major: each scan's reflectors in detection order, as Fix.used
    ends = np.cumsum(mask.sum(1)).tolist()
    if len(flat):
        seen = np.zeros(int(flat.max()) + 1, bool)
        seen[flat] = True
        uniq = np.flatnonzero(seen)
        enc = np.array([_json_str(s) for s in ids_of(uniq)], dtype=object)
        used = enc[(np.cumsum(seen) - 1)[flat]].tolist()
    else:
        used = []
    starts = [0, *ends[:-1]]
    ids = [", ".join(used[s:e]) for s, e in zip(starts, ends)]
    reasons = [json.dumps(r, ensure_ascii=False) for r in REASONS]
    x = [_r6_text(v) for v in fb.pose[:, 0].tolist()]
    y = [_r6_text(v) for v in fb.pose[:, 1].tolist()]
    h = [_r6_text(math.degrees(v)) for v in fb.pose[:, 2].tolist()]
    std = [_g6_text(v) for v in fb.std_m.tolist()]
    chi2 = [_g6_text(v) for v in fb.chi2.tolist()]
    head_fail = '{"ok": false, "x": null, "y": null, "heading_deg": null, "std_m": null, '
    return [(f'{{"ok": true, "x": {x[i]}, "y": {y[i]}, "heading_deg": {h[i]}, "std_m": {std[i]}, ' if ok
             else head_fail)
            + f'"used": [{ids[i]}], "rejected": {rej}, "reason": {reasons[code]}, "chi2": {chi2[i]}, "dof": {dof}}}'
            for i, (ok, rej, code, dof) in enumerate(zip(fb.ok.tolist(), fb.rejected.tolist(), fb.code.tolist(),
                                                          fb.dof.tolist()))]


@app.command("locate")
def locate_cmd(
    layout_file: Annotated[Path, typer.Argument(metavar="LAYOUT",
                                                help="Layout file from `layout -o`, or a map file (laid out on the fly).")],
    scans_file: Annotated[Path, typer.Argument(metavar="SCANS.json",
                                               help='{"scans": [{"prior": [x_m, y_m, heading_deg], '
                                                    '"detections": [[range_m, bearing_deg], ...]}]}')],
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
    range_noise_m: Annotated[Optional[float], typer.Option(
        "--range-noise-m", min=0.0, help="Lidar range noise (1 sigma, m); default from the map's lidar section.")] = None,
    bearing_noise_deg: Annotated[Optional[float], typer.Option(
        "--bearing-noise-deg", min=0.0, help="Lidar bearing noise (1 sigma, degrees); default from the map.")] = None,
    max_range_m: Annotated[Optional[float], typer.Option(
        "--max-range-m", min=0.0, help="Ignore detections farther than this; default the map's max_range_m.")] = None,
    gate_m: Annotated[Optional[float], typer.Option(
        "--gate-m", min=0.0, help="Largest position error of the priors that association tolerates "
                                  "(default 0.3 x reflector spacing).")] = None,
    heading_gate_deg: Annotated[float, typer.Option(
        "--heading-gate-deg", min=0.0, help="Largest heading error of the priors that association tolerates.")] = 3.0,
    max_rows: Annotated[int, typer.Option("--rows", min=1, help="Rows of the table (without --json).")] = 30,
) -> None:
    """Fix the lidar's pose from reflector detections: association with the prior through a
    KD-tree (near reflectors first), weighted least squares on ranges and bearings, and refusal
    with a reason when fewer than two reflectors associate, the association is ambiguous, the
    residuals do not fit the lidar's noise or the fix contradicts the prior. Exit 0 when every
    scan is fixed, 1 when some are refused.

    Example:

        reflectorcli locate out/paper.layout.yaml scans.json --json
    """
    with handled():
        import numpy as np

        from ..layout import load_reflector_source
        from ..localize import Localizer
        from ..scanlog import load_scans

        t0 = time.perf_counter()
        lay, lidar, warning = load_reflector_source(layout_file)
        if warning and range_noise_m is None and bearing_noise_deg is None:
            err.print(warning, markup=False)
        if range_noise_m is not None:
            lidar = replace(lidar, range_noise=range_noise_m)
        if bearing_noise_deg is not None:
            lidar = replace(lidar, bearing_noise=math.radians(bearing_noise_deg))
        if max_range_m is not None:
            lidar = replace(lidar, max_range=max_range_m)
        scans = load_scans(scans_file)
        loc = Localizer.from_layout(lay, lidar, prior_position_gate_m=gate_m,
                                    prior_heading_gate_rad=math.radians(heading_gate_deg))
        t1 = time.perf_counter()
        batches = []
        for s in range(0, len(scans), CHUNK):
            e = min(s + CHUNK, len(scans))
            n = int(scans.counts[s:e].max()) if e > s else 0
            batches.append(loc.locate_batch(scans.priors[s:e], scans.ranges[s:e, : max(n, 1)],
                                            scans.bearings[s:e, : max(n, 1)]))
        t2 = time.perf_counter()
        n_ok = sum(int(fb.ok.sum()) for fb in batches)
        code = 0 if n_ok == len(scans) else EXIT_FAIL
        if json_out:
            # emit_json's bytes ({"fixes": [...]} through json.dumps), assembled from per-fix texts
            sys.stdout.write('{"fixes": [' + ", ".join(t for fb in batches for t in fixes_json(fb, loc.ids_of)) + "]}\n")
            sys.stdout.flush()
            raise typer.Exit(code)
        from rich.table import Table

        from ..localize import REASONS

        S = len(scans)
        ok_all = np.concatenate([fb.ok for fb in batches]) if batches else np.zeros(0, bool)
        code_all = np.concatenate([fb.code for fb in batches]) if batches else np.zeros(0, np.int64)
        std_all = np.concatenate([fb.std_m for fb in batches]) if batches else np.zeros(0)
        shown = [fb.fix(i) for fb in batches for i in range(min(len(fb), max_rows))][:max_rows]
        tab = Table(title=f"{S:,} scans · {n_ok:,} fixed · {S - n_ok:,} refused · "
                          f"{len(lay):,} reflectors · {(t2 - t1) * 1e3:.1f} ms to fix (load {(t1 - t0) * 1e3:.0f} ms)",
                    title_justify="left", show_edge=False)
        for col in ("scan", "ok", "x m", "y m", "heading °", "std mm", "used", "rejected", "reason"):
            tab.add_column(col, justify="left" if col in ("ok", "reason") else "right")
        for k, f in enumerate(shown):
            if f.ok:
                tab.add_row(str(k), "[green]yes[/]", f"{f.x:.4f}", f"{f.y:.4f}", f"{math.degrees(f.heading):.3f}",
                            f"{f.std_m * 1e3:.2f}", str(len(f.used)), str(f.rejected), "")
            else:
                tab.add_row(str(k), "[red]no[/]", "", "", "", "", str(len(f.used)), str(f.rejected), f.reason)
        out.print(tab)
        if S > max_rows:
            out.print(f"… {S - max_rows:,} more scans (see --json or --rows)")
        if S:
            n_code = np.bincount(code_all[~ok_all], minlength=len(REASONS))
            # most frequent first; ties in order of first occurrence, as the per-fix count did
            refused = [c for c in range(len(REASONS)) if n_code[c]]
            for c in sorted(refused, key=lambda c: (-n_code[c], int(np.argmax(code_all == c)))):
                out.print(f"refused {int(n_code[c]):,}: {REASONS[c]}", markup=False)
            std = std_all[ok_all]
            if len(std):
                out.print(f"position std: median {np.median(std) * 1e3:.2f} mm, max {std.max() * 1e3:.2f} mm")
        raise typer.Exit(code)
