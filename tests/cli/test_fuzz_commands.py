"""Fuzz every command with mutated copies of its input files (issue 8).

Each input kind — maps, layout files, missions, SCANS.json, as-built CSV, CSV lidar logs — is
taken from the examples (or written by the tool itself), mutated the way hand-edited files are
(tests/support/fuzz_mutations.py: deleted and duplicated lines, broken indentation, truncation, swapped
lines, wrong, NaN and huge values) and fed to the commands that read it. The outcome must always
be exit 0, 1 or 2; exit 2 must start with a located ``file:line: path: message`` naming the file
that was given; never a traceback, never an internal error (exit 3), never a hang.

Case counts scale with ``FUZZ_CASES`` (default below; CI runs the default, thousands in all).
"""

from __future__ import annotations

import json
import math
import os
import re
import zlib
from pathlib import Path

import pytest
from helpers_cli import MAPS, MISSIONS, ROOT, run_cli
from fuzz_mutations import mutations

LOCATED = re.compile(r"^\S.*:\d+: \S.*: .+")
PROGRESS_LINE = re.compile(r"^.+: \d+ %( \(.*\))? · \d+ s$")
SCALE = float(os.environ.get("FUZZ_CASES", "500")) / 500
SMALL_MAPS = [m for m in MAPS if "distribution" not in m.name]


def n_cases(base: int) -> int:
    return max(1, int(base * SCALE))


def check_outcome(res, path: Path, ok_codes=(0, 1, 2), own_file=False) -> None:
    """Exit code allowed, no traceback; exit 2 starts with a located message naming the given file
    (``own_file``) or a file beside it (a layout's map, a mission's layout)."""
    assert res.exit_code in ok_codes, (res.exit_code, res.stderr[-2000:])
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr, res.stderr[-2000:]
    if res.exit_code == 2:
        # progress lines (off a terminal, on a slow machine) may come before the message
        lines = [ln for ln in res.stderr.splitlines() if not PROGRESS_LINE.match(ln)]
        first = lines[0] if lines else ""
        assert LOCATED.match(first), res.stderr[-2000:]
        prefixes = (str(path),) if own_file else (str(path), str(path.parent))
        assert first.startswith(prefixes), res.stderr[-2000:]


def fuzz(src_text: str, path: Path, n: int, args_for, name: str, ok_codes=(0, 1, 2), own_file=False) -> None:
    for k, mutated in enumerate(mutations(src_text, n, seed=zlib.crc32(name.encode()))):
        path.write_text(mutated)
        res = run_cli(*args_for(path))
        try:
            check_outcome(res, path, ok_codes, own_file)
        except AssertionError:
            print(f"--- {name} case {k}:\n{mutated}")
            raise


# ------------------------------------------------------------------------------------------ maps
@pytest.mark.parametrize("src", SMALL_MAPS, ids=[m.stem for m in SMALL_MAPS])
def test_fuzz_layout(tmp_path, src):
    fuzz(src.read_text(), tmp_path / src.name, n_cases(500), lambda p: ("layout", p, "--json"), src.name,
         own_file=True)


@pytest.mark.parametrize("src", SMALL_MAPS, ids=[m.stem for m in SMALL_MAPS])
def test_fuzz_check_on_mutated_maps(tmp_path, src):
    path = tmp_path / src.name
    fuzz(src.read_text(), path, n_cases(150), lambda p: ("check", p, "--json"), f"check-{src.name}")


@pytest.mark.parametrize("src", SMALL_MAPS, ids=[m.stem for m in SMALL_MAPS])
def test_fuzz_survey_on_mutated_maps(tmp_path, src):
    path = tmp_path / src.name
    outdir = tmp_path / "sheets"
    fuzz(src.read_text(), path, n_cases(150),
         lambda p: ("survey", p, "--format", "csv,imk", "-o", outdir), f"survey-{src.name}")


# ---------------------------------------------------------------------------------- layout files
@pytest.fixture(scope="module")
def paper_layout(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("layout") / "paper.layout.yaml"
    res = run_cli("layout", ROOT / "maps" / "paper-1m.yaml", "-o", out)
    assert res.exit_code == 0, res.stderr
    return out


def test_fuzz_check_on_mutated_layout_files(tmp_path, paper_layout):
    # keep the map reference valid from the new place: an absolute path
    text = paper_layout.read_text()
    text = re.sub(r'^map: .*$', f'map: "{(ROOT / "maps" / "paper-1m.yaml").as_posix()}"', text, flags=re.M)
    fuzz(text, tmp_path / "edited.layout.yaml", n_cases(200),
         lambda p: ("check", ROOT / "maps" / "paper-1m.yaml", "--layout", p, "--json"), "layout-file")


# -------------------------------------------------------------------------------------- missions
def _mission_text(src: Path) -> str:
    """The mission with its map path made absolute, so the mutated copy can live elsewhere."""
    text = src.read_text()
    m = re.search(r"^map:\s*(\S+)", text, flags=re.M)
    assert m, src
    absolute = (src.parent / m.group(1).strip("'\"")).resolve().as_posix()
    return text[: m.start(1)] + f'"{absolute}"' + text[m.end(1):]


@pytest.mark.parametrize("src", MISSIONS, ids=[m.stem for m in MISSIONS])
def test_fuzz_run_on_mutated_missions(tmp_path, src):
    fuzz(_mission_text(src), tmp_path / src.name, n_cases(40), lambda p: ("run", p, "--json"), f"run-{src.name}")


# ------------------------------------------------------------------------------------- SCANS.json
def _scans_json(layout_path: Path) -> str:
    """Exact detections of the reflectors within 8 m of a few poses, one scan per line."""
    import numpy as np

    from reflectorcli.model.layout import load_layout

    lay = load_layout(layout_path)
    scans = []
    for x, y, hd in [(1.0, 0.0, 0.0), (5.0, 3.0, 0.0), (20.0, 6.0, 180.0), (0.0, 4.0, 90.0)]:
        d = lay.xy - np.array([x, y])
        r = np.hypot(d[:, 0], d[:, 1])
        near = np.flatnonzero((r < 8) & (r > 0.2))[:12]
        b = np.degrees(np.arctan2(d[near, 1], d[near, 0])) - hd
        b = (b + 180) % 360 - 180
        scans.append({"prior": [x, y, hd], "detections": [[round(float(r[i]), 4), round(float(bb), 3)]
                                                          for i, bb in zip(near, b)]})
    lines = ",\n".join("  " + json.dumps(s) for s in scans)
    return '{"scans": [\n' + lines + "\n]}\n"


def test_fuzz_locate_on_mutated_scans(tmp_path, paper_layout):
    text = _scans_json(paper_layout)
    src = tmp_path / "scans.json"
    src.write_text(text)
    assert run_cli("locate", paper_layout, src, "--json").exit_code == 0
    fuzz(text, tmp_path / "edited.json", n_cases(400),
         lambda p: ("locate", paper_layout, p, "--json"), "locate")


# ------------------------------------------------------------------------------ as-built surveys
def test_fuzz_survey_check_on_mutated_measurements(tmp_path):
    src = ROOT / "maps" / "paper-1m.yaml"
    res = run_cli("survey", src, "--format", "csv", "-o", tmp_path / "sheets")
    assert res.exit_code == 0, res.stderr
    (sheet,) = (tmp_path / "sheets").glob("*.csv")
    rows = sheet.read_text().splitlines()
    head = rows[0].split(",")
    ix, iy, ii = head.index("x"), head.index("y"), head.index("id")
    measured = ["id,x,y"] + [",".join((r.split(",")[ii], r.split(",")[ix], r.split(",")[iy])) for r in rows[1:40]]
    fuzz("\n".join(measured) + "\n", tmp_path / "measured.csv", n_cases(300),
         lambda p: ("survey", src, "--check", p, "--json"), "survey-check")


# ------------------------------------------------------------------------------- CSV lidar logs
def _csv_log() -> str:
    """Two frames of a 180-beam scan with one reflector-like bright cluster."""
    lines = ["frame,angle_deg,range_m,intensity"]
    for frame in range(2):
        for k in range(180):
            ang = -90 + k
            rng, inten = 3.0, 400
            if 10 <= ang <= 12:
                rng, inten = 1.5 - 0.045 * math.cos(math.radians((ang - 11) * 20)), 9000
            lines.append(f"{frame},{ang:.2f},{rng:.4f},{inten}")
    return "\n".join(lines) + "\n"


def test_fuzz_scan_on_mutated_csv_logs(tmp_path):
    text = _csv_log()
    (tmp_path / "log.csv").write_text(text)
    base = run_cli("scan", tmp_path / "log.csv", "--json")
    assert base.exit_code == 0, base.stderr
    fuzz(text, tmp_path / "edited.csv", n_cases(200), lambda p: ("scan", p, "--json"), "scan-csv")


# ------------------------------------------------------------------ missions through batch/tune
SHORT_MISSIONS = [m for m in MISSIONS if m.stem in ("fine-shuttle", "tune-poor-gains")]


@pytest.mark.parametrize("src", SHORT_MISSIONS, ids=[m.stem for m in SHORT_MISSIONS])
def test_fuzz_batch_on_mutated_missions(tmp_path, src):
    fuzz(_mission_text(src), tmp_path / src.name, n_cases(20),
         lambda p: ("batch", p, "--runs", "2", "--workers", "1", "--json"), f"batch-{src.name}")


def test_fuzz_tune_on_mutated_missions(tmp_path):
    src = ROOT / "missions" / "tune-poor-gains.yaml"
    fuzz(_mission_text(src), tmp_path / src.name, n_cases(12),
         lambda p: ("tune", p, "--seeds", "1", "--check-seeds", "1", "--kp-values", "1,2",
                    "--ki-values", "0.01", "--kd-values", "0.1", "--workers", "1", "--json"), "tune")
