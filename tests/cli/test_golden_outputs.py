"""The example commands' ``--json`` objects and terminal summaries against their golden files
(``tests/golden/commands/``), wall-clock values taken out. A change meant to show there is
regenerated on purpose, and reviewed as a diff:

    PYTHONPATH=. python tests/support/regen_golden.py
"""

from __future__ import annotations

import difflib

import pytest
from regen_golden import GOLDEN, cases, render, same

CASES = cases()


@pytest.mark.parametrize("name", list(CASES))
def test_output_is_the_golden_one(name):
    path = GOLDEN / name
    assert path.is_file(), f"no golden file {name}: run tests/support/regen_golden.py {name}"
    want = path.read_text(encoding="utf-8")
    got = render(name, CASES[name])
    if not same(want, got):
        diff = "".join(difflib.unified_diff(want.splitlines(True), got.splitlines(True), "golden", "now", n=2))
        pytest.fail(f"{name} differs from its golden file (regenerate on purpose if meant):\n{diff[:6000]}")


def test_every_golden_file_has_its_case():
    assert sorted(p.name for p in GOLDEN.iterdir()) == sorted(CASES)


def test_wall_time_is_scrubbed_and_nothing_else():
    from regen_golden import scrub

    text = "Layout x  3 reflectors · 0.05 s\nMission m · 84.0 m · 120.1 s simulated (5.43 s\nwall)\n"
    assert scrub("a.txt", text) == "Layout x  3 reflectors · <wall> s\nMission m · 84.0 m · 120.1 s simulated (<wall> s\nwall)\n"
    assert scrub("a.json", '{"wall_time_s": 1.5, "sim_time_s": 2.0}') == '{\n "sim_time_s": 2.0\n}\n'
