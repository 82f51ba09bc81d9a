"""Reading layout files: the msgspec fast path against the YAML path it falls back to.

The 16,244-reflector distribution-centre layout, as ``layout`` writes it and with a tenth of its
reflectors turned into ``optimize``'s mount spots (``side: mount``, which the fast path used to
refuse, sending such a file the slow way). Median of repeats, one process.

Run: .venv/bin/python benchmarks/bench_layout_read.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from reflectorcli.model import layout as layout_mod
from reflectorcli.model.layout import load_layout, write_layout
from reflectorcli.model.topology import load_map
from reflectorcli.planning.placement import generate_layout

ROOT = Path(__file__).resolve().parent.parent


def _median_s(path: Path, repeats: int, *, fast: bool) -> float:
    keep = layout_mod._decode_written
    if not fast:
        layout_mod._decode_written = lambda text: None  # type: ignore[assignment]
    try:
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            load_layout(path)
            times.append(time.perf_counter() - t0)
    finally:
        layout_mod._decode_written = keep  # type: ignore[assignment]
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    plan = generate_layout(load_map(ROOT / "maps" / "distribution-centre.yaml"))
    mounted = replace(plan, side=tuple("mount" if k % 10 == 0 else s for k, s in enumerate(plan.side)))
    print(f"{'layout file':<34} {'reflectors':>10} {'fast path':>9} {'fast s':>8} {'YAML s':>8} {'x':>6}"
          f"  (median of {args.repeats})")
    with tempfile.TemporaryDirectory() as tmp:
        for name, lay in (("distribution-centre", plan), ("distribution-centre, 10 % mount", mounted)):
            path = Path(tmp) / f"{name}.layout.yaml"
            write_layout(lay, path)
            decoded = layout_mod._decode_written(path.read_text(encoding="utf-8")) is not None
            fast = _median_s(path, args.repeats, fast=True)
            slow = _median_s(path, args.repeats, fast=False)
            print(f"{name:<34} {len(lay):>10,} {'yes' if decoded else 'NO':>9} {fast:>8.3f} {slow:>8.3f} "
                  f"{slow / fast:>6.1f}")


if __name__ == "__main__":
    main()
