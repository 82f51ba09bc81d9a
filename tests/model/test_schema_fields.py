"""Every setting a file may hold does something: each schema field is read by the package's
code, or marked :class:`~reflectorcli.model.schema.Deprecated` (accepted, warned, never read).
And a deprecated key is warned about, located, with the way on."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest
from pydantic import BaseModel

from reflectorcli.model import schema
from reflectorcli.model.schema import MissionFile, deprecated_fields, deprecated_keys

PKG = Path(schema.__file__).resolve().parents[1]
ROOT = PKG.parent


def _models() -> list[type[BaseModel]]:
    found = {obj for obj in vars(schema).values()
             if isinstance(obj, type) and issubclass(obj, BaseModel) and obj.__module__ == schema.__name__
             and obj.model_fields}
    return sorted(found, key=lambda m: m.__name__)


@functools.cache
def _code() -> str:
    """The package's source outside the schema itself (where the fields are only declared)."""
    return "\n".join(p.read_text(encoding="utf-8") for p in sorted(PKG.rglob("*.py"))
                     if p.resolve() != Path(schema.__file__).resolve())


def _read(name: str, code: str) -> bool:
    # spec.lidar.fov_deg, getattr(x, "fov_deg"), a dotted override path "control.pid.kp", a
    # key looked up by name ("randomize"): each is a reading
    return re.search(rf"\.{name}\b|[\"']{name}[\"']|[\"'][\w.]*\.{name}[\"']", code) is not None


FIELDS = [(m.__name__, f) for m in _models() for f in m.model_fields]


@pytest.mark.parametrize("model,field", FIELDS, ids=[f"{m}.{f}" for m, f in FIELDS])
def test_every_field_is_read_or_deprecated(model, field):
    code = _code()
    cls = getattr(schema, model)
    if field in deprecated_fields(cls):
        assert not re.search(rf"\.{field}\b", code), f"{model}.{field} is deprecated but read"
    else:
        assert _read(field, code), f"{model}.{field} is never read: use it, or mark it Deprecated"


def test_the_meta_test_sees_an_unread_field():
    assert not _read("surely_not_a_field_m", _code())


def test_the_ekf_era_keys_are_deprecated():
    assert set(deprecated_fields(schema.LocalizationSpec)) == {"fix_gain", "compass_time_constant_s"}


def test_a_deprecated_key_is_warned_located_with_the_way_on(tmp_path, cli):
    src = (ROOT / "missions" / "pick-run.yaml").read_text(encoding="utf-8")
    old = "localization:\n  mismatch_threshold_m: 0.05\n"
    assert old in src
    text = src.replace("map: ../maps/", f"map: {ROOT / 'maps'}/").replace(
        old, old + "  fix_gain: 0.3\n  compass_time_constant_s: 4.0\n")
    line = text.splitlines().index("  fix_gain: 0.3") + 1
    mission = tmp_path / "old.yaml"
    mission.write_text(text, encoding="utf-8")
    from reflectorcli.io.yamlio import load_marked

    issues = deprecated_keys(MissionFile, load_marked(mission, what="mission file", example_key="name"))
    assert sorted(i.path for i in issues) == ["localization.compass_time_constant_s", "localization.fix_gain"]
    assert [(i.line, i.path) for i in issues] == [(line, "localization.fix_gain"),
                                                 (line + 1, "localization.compass_time_constant_s")]
    assert all(i.hint and "EKF" in i.message for i in issues)
    res = cli("run", mission, "--json")
    assert res.exit_code in (0, 1), res.stderr
    assert f"{mission}:{line}: localization.fix_gain: warning: 'fix_gain' is deprecated" in res.stderr
    assert "hint: delete the key" in res.stderr
    res.json()  # stdout stays one JSON object


def test_no_warning_without_deprecated_keys():
    from reflectorcli.io.yamlio import load_marked

    for path in sorted((ROOT / "missions").glob("*.yaml")):
        assert deprecated_keys(MissionFile, load_marked(path, what="mission file", example_key="name")) == ()
