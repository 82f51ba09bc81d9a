"""Shared test helpers: example paths and an in-process CLI runner (a plain module, imported by tests)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from typer.testing import CliRunner

from reflectorcli.cli import app

ROOT = Path(__file__).resolve().parents[2]
MAPS = sorted((ROOT / "maps").glob("*.yaml"))
MISSIONS = sorted((ROOT / "missions").glob("*.yaml"))
SHARED_DATA = ROOT.parent / "shared" / "data"


@dataclass
class Result:
    exit_code: int
    stdout: str
    stderr: str

    def json(self) -> Any:
        return json.loads(self.stdout)


def run_cli(*args: str | Path) -> Result:
    """Invoke ``reflectorcli ARGS`` in-process; stdout and stderr kept apart."""
    runner = CliRunner()
    res = runner.invoke(app, [str(a) for a in args], catch_exceptions=False)
    return Result(res.exit_code, res.stdout, res.stderr)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path
