"""PID tuning: the gains written back into mission files, and the procedure in the simulator."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from reflectorcli.tuning import Gains, gains_yaml

ROOT = Path(__file__).resolve().parent.parent
G = Gains(2.5, 0.02, 5.0)


def _same_except(before: str, after: str, changed: dict) -> None:
    """``after`` reads as ``before`` with the given dotted paths set; nothing else changed."""
    a, b = yaml.safe_load(before) or {}, yaml.safe_load(after)
    for dotted, value in changed.items():
        cur = a
        *head, last = dotted.split(".")
        for k in head:
            cur = cur.setdefault(k, None) or cur.__setitem__(k, {}) or cur[k]
        cur[last] = value
    assert b == a


@pytest.mark.parametrize("text", [
    # block style, every key present, comments around
    "name: m  # the name\ncontrol:\n  scheme: auto\n  pid:\n    kp: 1.0   # hand-tuned\n    ki: 0.0\n    kd: 0.0\n"
    "    max_deflection_deg: 15\nsim:\n  dt_s: 0.02\n",
    # flow style, kd missing
    "name: m\ncontrol:\n  pid: {kp: 1.0, ki: 0.0, unit_deflection_deg_per_m: 10}\n",
    # block style, ki missing, last key of the file
    "name: m\ncontrol:\n  pid:\n    kp: 1\n    kd: 0",
    # control without pid
    "name: m\ncontrol:\n  scheme: pid\n  limit: {gain_deg_per_m: 10}\nsim: {dt_s: 0.02}\n",
    # no control at all
    "name: m\nsim:\n  dt_s: 0.02\n",
    # no control, no final newline
    "name: m",
    # empty pid
    "name: m\ncontrol:\n  pid:\nsim: {dt_s: 0.02}\n",
    # empty control
    "name: m\ncontrol: {}\nsim: {dt_s: 0.02}\n",
])
def test_gains_written_and_rest_kept(text):
    new = gains_yaml(text, G)
    _same_except(text, new, {"control.pid.kp": 2.5, "control.pid.ki": 0.02, "control.pid.kd": 5.0})
    # comment lines and untouched lines survive verbatim
    for line in text.splitlines():
        if "# the name" in line or line.startswith("sim"):
            assert line in new.splitlines()
    if "# hand-tuned" in text:
        assert "    kp: 2.5   # hand-tuned" in new.splitlines()


def test_scheme_and_paths():
    text = "name: m\nmap: ../maps/paper-1m.yaml  # the map\ncontrol:\n  scheme: auto\n"
    new = gains_yaml(text, G, scheme="pid", rebase=(ROOT / "missions", ROOT / "out" / "tuned"))
    data = yaml.safe_load(new)
    assert data["control"]["scheme"] == "pid"
    assert data["map"] == "../../maps/paper-1m.yaml"
    assert "# the map" in new
    assert (ROOT / "out" / "tuned" / data["map"]).resolve() == (ROOT / "maps" / "paper-1m.yaml").resolve()
    # scheme added when absent; paths unchanged in the same folder
    new = gains_yaml("name: m\nmap: ../maps/x.yaml\ncontrol:\n  pid: {kp: 1}\n", G, scheme="pid",
                     rebase=(ROOT / "missions", ROOT / "missions"))
    data = yaml.safe_load(new)
    assert data["control"]["scheme"] == "pid" and data["map"] == "../maps/x.yaml"


def test_gain_values_read_back_exactly():
    g = Gains(0.1 + 0.2, 1e-7, 12.0)
    data = yaml.safe_load(gains_yaml("name: m\n", g))
    assert (data["control"]["pid"]["kp"], data["control"]["pid"]["ki"], data["control"]["pid"]["kd"]) == (g.kp, g.ki, g.kd)
