"""Survey sheet export time per format for the example maps, median of repeats (one process).

Times the survey plan (walking order, ties, zones) and the rendering of each sheet format to
bytes; writing to disk is excluded. Also times the as-built check of a full MEASURED.csv.

Run: .venv/bin/python benchmarks/bench_survey.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from reflectorcli.asbuilt import compare_as_built
from reflectorcli.io.measured import parse_measured
from reflectorcli.planning.placement import generate_layout
from reflectorcli.survey.formats import SURVEY_FORMATS, render_survey
from reflectorcli.survey.csvsheet import survey_csv
from reflectorcli.survey.plan import survey_plan
from reflectorcli.model.topology import load_map

ROOT = Path(__file__).resolve().parent.parent


def _median_ms(fn, repeats: int) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cols = ["plan", *SURVEY_FORMATS, "check"]
    print(f"{'map':<22} {'reflectors':>10} " + " ".join(f"{c + ' ms':>9}" for c in cols)
          + f"  (median of {args.repeats})")
    for path in sorted((ROOT / "maps").glob("*.yaml")):
        topo = load_map(path)
        lay = generate_layout(topo)
        t_plan, plan = _median_ms(lambda: survey_plan(topo, lay), args.repeats)
        row = [t_plan]
        for fmt in SURVEY_FORMATS:
            row.append(_median_ms(lambda: render_survey(plan, fmt), args.repeats)[0])  # noqa: B023
        text = survey_csv(plan)
        row.append(_median_ms(lambda: compare_as_built(lay, parse_measured(text)), args.repeats)[0])
        print(f"{path.stem:<22} {len(lay):>10,} " + " ".join(f"{v:>9.0f}" for v in row))


if __name__ == "__main__":
    main()
