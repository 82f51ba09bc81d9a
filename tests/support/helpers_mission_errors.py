"""Bad-mission cases for the mission-error tests (tests/cli/test_mission_errors.py and
test_world_errors.py): a mission file written from MISSION_LINES with lines replaced or added,
and the located messages that loading it and `run` give (exit 2, no traceback)."""

from __future__ import annotations

import json

import pytest

from helpers_cli import run_cli
from helpers_sim import LINE_MAP, MISSION_LINES, deep_merge
from reflectorcli.errors import InputError
from reflectorcli.sim import load_mission

MAP = deep_merge(LINE_MAP, {"reflectors": {"omit": [[4.5, 0.5]]}})
# a second road that touches nothing: its nodes cannot be reached from the first
MAP["roads"] = LINE_MAP["roads"] + [{"id": "island", "points": [[0, 5], [5, 5]]}]
MAP["nodes"] = LINE_MAP["nodes"] + [{"id": "ISL", "at": [5, 5], "tags": ["station"]}]



def case(tmp_path, replace: dict[int, str] | None = None, extra: list[str] | None = None, map_data=None):
    (tmp_path / "map.yaml").write_text(json.dumps(MAP if map_data is None else map_data), encoding="utf-8")
    lines = list(MISSION_LINES)
    for k, text in (replace or {}).items():
        lines[k - 1] = text
    lines += extra or []
    path = tmp_path / "mission.yaml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def messages(path) -> list[str]:
    with pytest.raises(InputError) as e:
        load_mission(path)
    res = run_cli("run", path)
    assert res.exit_code == 2
    assert "Traceback" not in res.stderr and res.stdout == ""
    for issue in e.value.issues:
        assert f"{issue.file}:{issue.line}: {issue.path}: {issue.message}" in res.stderr
    return [f"{i.line}: {i.path}: {i.message}" + (f" | {i.hint}" if i.hint else "") for i in e.value.issues]
