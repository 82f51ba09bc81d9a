"""Test helpers moved out of test_batch.py (a plain module, imported by tests)."""

from __future__ import annotations
import subprocess
import sys
import time
from pathlib import Path

from helpers_cli import ROOT


FINE_MAP = ROOT / "maps" / "fine-0.5m.yaml"


def short_mission_text(extra: str = "") -> str:
    """A 6 m mission with one turn on the fine grid (a run takes well under 0.1 s)."""
    return f"""\
name: short
map: {FINE_MAP.as_posix()}
seed: 5
start: {{case: charger, node: CHG1}}
goals: [n_4_4]
vehicle: {{speed_mps: 0.8, slow_speed_mps: 0.25, wheel_radius_mismatch: 0.01, heading_bias_deg_per_m: 0.5}}
sensors: {{miss_prob: 0.05}}
control:
  scheme: pid
  pid: {{kp: 0.5, ki: 0.0, kd: 0.0}}
batch:
  randomize:
    vehicle.wheel_radius_mismatch: [0.0, 0.02]
    disturbance.sunlight_scale: [0.0, 2.0]
{extra}"""


def _stable(stats: dict) -> dict:
    return {k: v for k, v in stats.items() if k not in ("wall_time_s", "executor", "workers")}


def _cli_process(*args: str | Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "from reflectorcli.cli import main; main()", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)


def _wait_for_rows(path: Path, rows: int, proc: subprocess.Popen, timeout: float = 40.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().count("\n") >= rows + 1:
            return
        if proc.poll() is not None:
            raise AssertionError(f"finished before the interrupt: {proc.communicate()}")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("no rows appeared")

