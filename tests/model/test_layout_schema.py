"""The layout file's two readers agree: the pydantic schema (located errors) and the msgspec
mirror (the fast path) accept the same keys with the same types, bounds, choices and defaults,
and every value the writers can emit goes the fast way and reads the same as the slow way."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest

from reflectorcli.model import layout as layout_mod
from reflectorcli.model import schema, vocab
from reflectorcli.model.layout import Dropped, Layout, load_layout, write_layout

_FIELDS = ("map_name", "diameter", "height", "ids", "road", "node", "side", "calibration_nodes", "start_roles",
           "dropped", "warnings", "map_path")


def _normal(node: Any, defs: dict[str, Any]) -> Any:
    """A JSON schema with its references inlined and its decoration (titles, descriptions, the
    order of an enum, the ``type`` an enum implies) dropped: what it accepts, only."""
    if isinstance(node, list):
        return [_normal(n, defs) for n in node]
    if not isinstance(node, dict):
        return node
    if "$ref" in node:
        return _normal(defs[node["$ref"].rsplit("/", 1)[-1]], defs)
    out = {k: _normal(v, defs) for k, v in node.items() if k not in ("title", "description", "$defs")}
    if out.get("additionalProperties") is True:  # JSON schema's default, spelt out by pydantic
        del out["additionalProperties"]
    if "const" in out:  # a one-value Literal: pydantic says const, msgspec a one-item enum
        out["enum"] = [out.pop("const")]
    if "enum" in out:
        out["enum"] = sorted(out["enum"], key=repr)
        out.pop("type", None)
    return out


def _schema_of_pydantic() -> Any:
    s = schema.LayoutFile.model_json_schema()
    return _normal(s, s.get("$defs", {}))


def _schema_of_msgspec() -> Any:
    s = msgspec.json.schema(layout_mod._LayoutDoc)
    defs = s.get("$defs", {})
    return _normal(defs[s["$ref"].rsplit("/", 1)[-1]] if "$ref" in s else s, defs)


def test_fast_path_accepts_what_the_schema_accepts():
    """Every key, nested ones included: type, bounds, choices, required or default, the same."""
    slow, fast = _schema_of_pydantic(), _schema_of_msgspec()
    assert fast == slow


def test_schema_choices_are_the_vocabulary():
    """The layout schema's choices are the vocabulary's, not copies of it."""
    props = _schema_of_pydantic()["properties"]
    refl = props["reflectors"]["items"]["properties"]
    assert set(refl["side"]["enum"]) == set(vocab.SIDES)
    assert set(props["dropped"]["items"]["properties"]["reason"]["enum"]) == set(vocab.DROP_REASONS)
    assert set(props["start_nodes"]["items"]["properties"]["roles"]["items"]["enum"]) == set(vocab.START_CASES)
    assert props["kind"]["enum"] == [vocab.LAYOUT_KIND]


def _every_value_layout(n: int = 0) -> Layout:
    """A layout holding every side, drop reason and start case (and ``n`` more mount spots)."""
    sides = list(vocab.SIDES) + ["mount"] * n
    k = len(sides)
    road: list[str | None] = [None if s in ("extra", "surveyed", "mount") else "r1" for s in sides]
    return Layout(
        map_name="every value", diameter=0.08, height=0.2,
        ids=tuple(f"R{i}" for i in range(k)),
        xy=np.column_stack([np.arange(k) * 0.37 - 3.0, np.arange(k) * -0.11 + 1e-9]).astype(float),
        road=tuple(road), node=tuple(None if r is None else "n1" for r in road), side=tuple(sides),
        calibration_nodes=("n1", "n2"),
        start_roles=tuple((f"n{i}", (case,)) for i, case in enumerate(vocab.START_CASES)) + (("n9", vocab.START_CASES),),
        dropped=tuple(Dropped(1.5 + i, -2.5, reason, "r1", "n1", None if i == 0 else "o1")
                      for i, reason in enumerate(vocab.DROP_REASONS)),
    )


def _read_both(path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Layout, Layout]:
    fast = load_layout(path)
    with monkeypatch.context() as m:
        m.setattr(layout_mod, "_decode_written", lambda text: None)
        slow = load_layout(path)
    return fast, slow


def test_every_vocabulary_value_goes_the_fast_way(tmp_path, monkeypatch):
    """Mount spots (optimize), surveyed and extra reflectors, every drop reason and start case:
    the fast path decodes them and reads exactly what the schema reads."""
    out = tmp_path / "every.layout.yaml"
    write_layout(_every_value_layout(), out)
    assert layout_mod._decode_written(out.read_text()) is not None
    fast, slow = _read_both(out, monkeypatch)
    for f in _FIELDS:
        assert getattr(fast, f) == getattr(slow, f), f
    assert np.array_equal(fast.xy, slow.xy)
    assert set(fast.side) == set(vocab.SIDES)


def test_optimized_layout_with_mounts_reads_fast(tmp_path):
    """16,000 mount spots (an optimized layout) read in well under a second: the fast path, not
    the YAML fallback that took 5.8 s."""
    out = tmp_path / "big.layout.yaml"
    write_layout(_every_value_layout(16_000), out)
    assert layout_mod._decode_written(out.read_text()) is not None
    t0 = time.perf_counter()
    lay = load_layout(out)
    assert len(lay) == 16_000 + len(vocab.SIDES)
    assert time.perf_counter() - t0 < 2.0


@pytest.mark.parametrize("field,value", [("side", "mounted"), ("reason", "wall")])
def test_a_value_outside_the_vocabulary_is_a_located_error(tmp_path, field, value):
    from reflectorcli.errors import InputError

    out = tmp_path / "bad.layout.yaml"
    write_layout(_every_value_layout(), out)
    text = out.read_text()
    old = '"side": "mount"' if field == "side" else '"reason": "omit"'
    out.write_text(text.replace(old, f'"{field}": "{value}"', 1))
    assert layout_mod._decode_written(out.read_text()) is None
    with pytest.raises(InputError) as exc:
        load_layout(out)
    issue = exc.value.issues[0]
    assert issue.line > 1 and field in issue.path and "must be one of" in issue.message


def test_optimize_writes_what_the_fast_path_reads(tmp_path, monkeypatch):
    """optimize's own writer (with provenance and a column mount chosen): decoded the fast way,
    the same layout as the schema's reading."""
    from helpers_maps import topo_from

    from reflectorcli.optimize import Settings, optimize_layout
    from reflectorcli.optimize.output import write_optimized

    data = {"roads": [{"id": "r", "points": [[0, 0], [4, 0]]}], "reflectors": {"omit": [[4.5, 0.5]]},
            "mounts": [{"id": "c", "at": [5.5, 0.5]}]}
    res = optimize_layout(topo_from(data), Settings())
    assert res.passed and "mount" in res.layout.side
    out = tmp_path / "opt.layout.yaml"
    write_optimized(res, out)
    assert "provenance:" in out.read_text()
    assert layout_mod._decode_written(out.read_text()) is not None
    fast, slow = _read_both(out, monkeypatch)
    for f in _FIELDS:
        assert getattr(fast, f) == getattr(slow, f), f
    assert np.array_equal(fast.xy, slow.xy)


def test_as_built_layouts_read_the_fast_way(tmp_path, monkeypatch):
    """survey --check's as-built layout (surveyed reflectors, lost calibration nodes)."""
    from helpers_cli import ROOT

    from reflectorcli.asbuilt import compare_as_built, write_as_built_layout
    from reflectorcli.io.measured import parse_measured
    from reflectorcli.model.topology import load_map
    from reflectorcli.planning.placement import generate_layout

    topo = load_map(ROOT / "tests" / "golden" / "survey" / "mini.yaml")
    plan = generate_layout(topo)
    found = list(zip(plan.ids, plan.xy.tolist()))[1:]  # the first one missing on site
    rows = ["id,x,y"] + [f"{rid},{x!r},{y!r}" for rid, (x, y) in found] + ["NEW,2,-0.6"]
    out = tmp_path / "built.layout.yaml"
    write_as_built_layout(topo, compare_as_built(plan, parse_measured("\n".join(rows) + "\n")), out)
    assert layout_mod._decode_written(out.read_text()) is not None
    fast, slow = _read_both(out, monkeypatch)
    for f in _FIELDS:
        assert getattr(fast, f) == getattr(slow, f), f
    assert "surveyed" in fast.side
