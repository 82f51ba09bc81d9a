"""The simulator's two sides (issue 20): the truth and the AGV's software import nothing of each
other (import-linter holds it too), and the modules' old names still import."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

SIM = Path(__file__).resolve().parents[2] / "reflectorcli" / "sim"


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            out.add("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


@pytest.mark.parametrize("side, other", [("agv", "truth"), ("truth", "agv")])
def test_one_side_does_not_import_the_other(side, other):
    for path in sorted((SIM / side).glob("*.py")):
        bad = {m for m in _imports(path) if m.startswith(f"..{other}") or f"sim.{other}" in m}
        assert not bad, f"{path.name} imports {bad}"


@pytest.mark.parametrize("old, new", [
    ("sensors", "truth.sensors"), ("world", "truth.world"), ("lidar_kernel", "truth.lidar_kernel"),
    ("vehicle", "truth.vehicle"), ("estimator", "agv.estimator"), ("ekf", "agv.ekf"), ("scan", "agv.scan"),
    ("control", "agv.control"), ("drive", "agv.drive"),
])
def test_the_old_module_names_are_the_same_modules(old, new):
    a = importlib.import_module(f"reflectorcli.sim.{old}")
    b = importlib.import_module(f"reflectorcli.sim.{new}")
    assert a is b and a.__spec__.name == f"reflectorcli.sim.{new}"
