"""``reflectorcli doctor``: versions, optional parts, examples."""

from __future__ import annotations

import shutil

from helpers_cli import ROOT, run_cli


def test_doctor_json_lists_dependencies_and_optional_parts(tmp_path):
    (tmp_path / "maps").mkdir()
    shutil.copy(ROOT / "maps" / "paper-1m.yaml", tmp_path / "maps")
    res = run_cli("doctor", "--examples", tmp_path, "--json")
    assert res.exit_code == 0, res.stdout + res.stderr
    rep = res.json()
    assert rep["ok"] is True
    names = {c["name"] for c in rep["dependencies"]}
    assert {"numpy", "shapely", "pydantic", "typer", "rosbags", "ezdxf", "msgspec", "ruamel.yaml", "numba"} <= names
    numba = next(c for c in rep["dependencies"] if c["name"] == "numba")
    assert "the simulator's kernels" in numba["detail"]
    assert all(c["ok"] for c in rep["dependencies"])
    assert {c["name"] for c in rep["optional"]} == {"dask.distributed", "chromium"}
    (example,) = rep["examples"]
    assert example["ok"] and "336 reflectors" in example["detail"]


def test_doctor_flags_a_broken_example_and_exits_1(tmp_path):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "broken.yaml").write_text("name: x\ngrid: {spacing_m: -1}\nroads: []\n")
    res = run_cli("doctor", "--examples", tmp_path)
    assert res.exit_code == 1
    assert "broken.yaml" in res.stdout and "spacing_m" in res.stdout


def test_doctor_without_examples_folder_says_where_it_looked(tmp_path):
    res = run_cli("doctor", "--examples", tmp_path, "--json")
    assert res.exit_code == 1
    (example,) = res.json()["examples"]
    assert not example["ok"] and "no maps/ folder" in example["detail"]
