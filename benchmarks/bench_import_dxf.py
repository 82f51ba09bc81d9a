"""import-dxf time on the example drawing (maps/small-warehouse.dxf): in-process and whole process.

In-process: the command run through typer's CliRunner after one warm-up (read, convert, render,
the loader's check of the written map), median of ``--repeats``. Whole process: ``reflectorcli
import-dxf`` as a user starts it, median of ``--process-repeats``.

    .venv/bin/python benchmarks/bench_import_dxf.py [--repeats 7] [--process-repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DXF = ROOT / "maps" / "small-warehouse.dxf"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--process-repeats", type=int, default=3)
    args = ap.parse_args()
    from typer.testing import CliRunner

    from reflectorcli.cli import app

    runner = CliRunner()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "small-warehouse.yaml"
        argv = ["import-dxf", str(DXF), "-o", str(out), "--grid-m", "1", "--json"]
        warm = runner.invoke(app, argv)
        if warm.exit_code not in (0, 1):
            raise SystemExit(f"import-dxf exited {warm.exit_code}: {warm.output}")
        inproc = []
        for _ in range(args.repeats):
            out.unlink(missing_ok=True)
            t0 = time.perf_counter()
            runner.invoke(app, argv)
            inproc.append(time.perf_counter() - t0)
        whole = []
        for _ in range(args.process_repeats):
            out.unlink(missing_ok=True)
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", "from reflectorcli.cli import main; main()", *argv],
                           capture_output=True, cwd=ROOT, check=False)
            whole.append(time.perf_counter() - t0)
    print(f"import-dxf {DXF.name}: in-process {1000 * statistics.median(inproc):.0f} ms "
          f"(median of {len(inproc)}; {1000 * min(inproc):.0f}-{1000 * max(inproc):.0f} ms), whole process "
          f"{statistics.median(whole):.2f} s (median of {len(whole)})")


if __name__ == "__main__":
    main()
