"""``reflectorcli check``: exit codes, the CONTRACT ``--json`` object, --layout, --plot, errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from helpers_cli import MAPS, ROOT, run_cli, write

DATA = ROOT / "tests" / "data" / "coverage"
PAPER = ROOT / "maps" / "paper-1m.yaml"


def check_shape(obj: dict) -> None:
    """The CONTRACT.md ``check --json`` object, field by field."""
    for key, typ in (("pass", bool), ("reflectors", int), ("samples", int), ("gaps", list),
                     ("calibration_nodes", list), ("worst_position_std_m", float), ("association_margin_m", float)):
        assert key in obj, key
        assert isinstance(obj[key], typ), (key, obj[key])
    for g in obj["gaps"]:
        assert set(g) >= {"road", "direction", "from", "to", "length_m", "reason"}
        assert g["direction"] in ("+", "-")
        assert g["reason"] in ("ahead", "total", "geometry", "ambiguous")
        assert len(g["from"]) == 2 and len(g["to"]) == 2 and g["length_m"] >= 0
    for c in obj["calibration_nodes"]:
        assert set(c) >= {"node", "visible", "ok"}
        assert isinstance(c["visible"], int) and isinstance(c["ok"], bool)


@pytest.mark.parametrize("path", [p for p in MAPS if p.stem != "distribution-centre"], ids=lambda p: p.stem)
def test_examples_pass(path):
    res = run_cli("check", path, "--json")
    assert res.exit_code == 0, res.stderr
    obj = res.json()
    check_shape(obj)
    assert obj["pass"] is True and obj["gaps"] == []
    assert obj["samples"] > 0 and obj["reflectors"] > 0
    assert all(c["ok"] for c in obj["calibration_nodes"])


def test_large_example_whole_process_json_only_on_stdout():
    # a real process: the progress bar (if any) goes to stderr, stdout holds one JSON object
    proc = subprocess.run([sys.executable, "-c", "from reflectorcli.cli import main; main()", "check",
                           str(ROOT / "maps" / "distribution-centre.yaml"), "--json"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    obj = json.loads(proc.stdout)
    check_shape(obj)
    assert obj["reflectors"] >= 15000 and obj["pass"] is True


def test_gap_exits_1_with_located_gaps():
    res = run_cli("check", DATA / "column-gap.yaml", "--json")
    assert res.exit_code == 1
    obj = res.json()
    check_shape(obj)
    assert obj["pass"] is False
    reasons = {(g["direction"], g["reason"]) for g in obj["gaps"]}
    assert {("+", "ahead"), ("-", "ahead"), ("+", "total"), ("-", "total")} <= reasons
    for g in obj["gaps"]:
        assert g["road"] == "main" and 4.0 <= min(g["from"][0], g["to"][0]) <= max(g["from"][0], g["to"][0]) <= 6.0
        # "from" is where the vehicle enters the gap in its travel direction
        if g["direction"] == "+":
            assert g["from"][0] <= g["to"][0]
        else:
            assert g["from"][0] >= g["to"][0]
    bad = [c for c in obj["calibration_nodes"] if not c["ok"]]
    assert [c["node"] for c in bad] == ["n_5_0"] and bad[0]["visible"] == 3


def test_table_output_and_exit_1():
    res = run_cli("check", DATA / "omitted.yaml")
    assert res.exit_code == 1
    assert "FAIL" in res.stdout and "ahead" in res.stdout and "main" in res.stdout
    assert "Association margin" in res.stdout


def test_calibration_failure_alone_fails(tmp_path):
    # a column right beside one node hides one corner from one pose, nothing else is short
    text = (DATA / "column-gap.yaml").read_text().replace("max_range_m: 1.6", "max_range_m: 30")
    text = text.replace("rect: [4.6, 0.6, 5.4, 0.85]", "rect: [5.1, 0.7, 5.3, 0.8]")
    res = run_cli("check", write(tmp_path, "m.yaml", text), "--json")
    obj = res.json()
    assert obj["gaps"] == []
    assert [c["node"] for c in obj["calibration_nodes"] if not c["ok"]] == ["n_5_0"]
    assert res.exit_code == 1 and obj["pass"] is False


def test_max_std_flags_geometry(tmp_path):
    res = run_cli("check", PAPER, "--json", "--max-std-m", "0.0005")
    assert res.exit_code == 1
    obj = res.json()
    assert obj["gaps"] and all(g["reason"] == "geometry" for g in obj["gaps"])
    assert obj["worst_position_std_m"] > 0.0005


def test_layout_file_roundtrip_and_as_built(tmp_path):
    lay = tmp_path / "paper.layout.yaml"
    assert run_cli("layout", PAPER, "-o", lay).exit_code == 0
    direct = run_cli("check", PAPER, "--json").json()
    via = run_cli("check", PAPER, "--layout", lay, "--json").json()
    assert via == direct
    # an as-built layout with reflectors removed re-runs coverage on what was really mounted
    lines = lay.read_text().splitlines()
    kept = [ln for ln in lines if not ('"R_3.5_' in ln or '"R_4.5_' in ln or '"R_5.5_' in ln or '"R_6.5_' in ln
                                       or '"R_7.5_' in ln)]
    built = write(tmp_path, "as-built.yaml", "\n".join(kept) + "\n")
    res = run_cli("check", PAPER, "--layout", built, "--json")
    obj = res.json()
    assert obj["reflectors"] == direct["reflectors"] - 5 * 10  # 10 rows of reflectors
    # the layout still lists the nodes between x = 3 and 8 as calibration nodes: they fail now
    failing = {c["node"] for c in obj["calibration_nodes"] if not c["ok"]}
    assert {"n_4_0", "n_5_3", "n_7_12"} <= failing
    assert all(3 <= float(n.split("_")[1]) <= 8 for n in failing if n.startswith("n_"))
    assert res.exit_code == 1 and obj["pass"] is False


def test_plot_files(tmp_path):
    for name in ("gaps.svg", "gaps.png"):
        res = run_cli("check", DATA / "column-gap.yaml", "--plot", tmp_path / name)
        assert res.exit_code == 1
        assert (tmp_path / name).stat().st_size > 1000
    a = (tmp_path / "gaps.svg").read_bytes()
    run_cli("check", DATA / "column-gap.yaml", "--plot", tmp_path / "again.svg")
    assert (tmp_path / "again.svg").read_bytes() == a  # deterministic


def test_bad_inputs_exit_2(tmp_path):
    res = run_cli("check", tmp_path / "missing.yaml")
    assert res.exit_code == 2 and "Traceback" not in res.stderr
    bad = write(tmp_path, "bad.yaml", "name: x\ngrid: {spacing_m: 1}\nroads:\n  - {id: a, points: [[0, 0], [3, 0.5]]}\n")
    res = run_cli("check", bad)
    assert res.exit_code == 2 and "bad.yaml:4" in res.stderr
    res = run_cli("check", PAPER, "--plot", tmp_path / "x.bmp")
    assert res.exit_code == 2 and "format" in res.stderr
    res = run_cli("check", PAPER, "--layout", PAPER)
    assert res.exit_code == 2 and "not a layout file" in res.stderr
    res = run_cli("check", PAPER, "--max-std-m", "-1")
    assert res.exit_code == 2
    res = run_cli("check", PAPER, "--step-m", "0")
    assert res.exit_code == 2


def test_help_has_example():
    res = run_cli("check", "--help")
    assert res.exit_code == 0
    assert "Example:" in res.stdout and "reflectorcli check maps/" in res.stdout
    for opt in ("--layout", "--json", "--plot", "--max-std-m", "--step-m"):
        assert opt in res.stdout


def test_layout_of_another_map_is_refused_with_location(tmp_path):
    lay = tmp_path / "paper.layout.yaml"
    assert run_cli("layout", PAPER, "-o", lay).exit_code == 0
    text = lay.read_text().replace('"CHG1", "n_1_0"', '"CHG1", "n_99_99", "n_1_0"', 1)
    bad = write(tmp_path, "other.layout.yaml", text)
    res = run_cli("check", PAPER, "--layout", bad)
    assert res.exit_code == 2
    assert res.stderr.startswith(f"{bad}:") and "calibration_nodes[1]" in res.stderr and "n_99_99" in res.stderr


def test_empty_layout_fails_everywhere(tmp_path):
    lay = tmp_path / "paper.layout.yaml"
    assert run_cli("layout", PAPER, "-o", lay).exit_code == 0
    lines = lay.read_text().splitlines()
    head = [ln for ln in lines if not ln.startswith("  - {\"id\"")]
    empty = write(tmp_path, "empty.layout.yaml", "\n".join(head).replace("calibration_nodes: [", "calibration_nodes: [] #[")
                  .replace("reflectors:", "reflectors: []") + "\n")
    res = run_cli("check", PAPER, "--layout", empty, "--json")
    assert res.exit_code == 1, res.stderr
    obj = res.json()
    assert obj["reflectors"] == 0 and not obj["pass"]
    assert obj["worst_position_std_m"] is None and obj["association_margin_m"] is None
    assert {g["reason"] for g in obj["gaps"]} == {"ahead", "total"}


def test_progress_bar_goes_to_stderr_only(monkeypatch):
    from reflectorcli.cli import progress as progress_mod

    calls = []
    real = progress_mod.StageProgress.__call__

    def spy(self, stage, fraction):
        self.delay_s = 0.0  # show it at once, as on a map that takes more than a second
        calls.append(stage)
        real(self, stage, fraction)

    monkeypatch.setattr(progress_mod.StageProgress, "__call__", spy)
    res = run_cli("check", DATA / "column-gap.yaml", "--json")
    assert res.exit_code == 1
    check_shape(json.loads(res.stdout))  # stdout is still exactly one JSON object
    assert {"layout", "visibility", "geometry"} <= set(calls)


# --- the uniqueness proof (issue 25 part B)


def test_unique_keys_always_there():
    obj = run_cli("check", PAPER, "--json").json()
    u = obj["unique"]
    assert u["step_m"] == 0.25 and u["tol_m"] == 0.05
    # the figure: 72 % of paper-1m's road poses have a look-alike under the paper rule
    assert u["share"] == pytest.approx(0.72, abs=0.005)
    assert u["stretches"]
    for s in u["stretches"]:
        assert set(s) >= {"road", "direction", "from", "to", "alike"}
        assert s["direction"] in ("+", "-") and s["alike"]
        assert all(len(a) == 3 for a in s["alike"])
    for r in obj["roads"]:
        a = r["ambiguous_share"]
        assert len(a) == 2 and all(0.0 <= v <= 1.0 for v in a)
    assert obj["pass"] is True  # reported, not required


def test_require_unique_fails_with_ambiguous_gaps():
    res = run_cli("check", PAPER, "--json", "--require-unique")
    assert res.exit_code == 1, res.stderr
    obj = res.json()
    assert obj["pass"] is False
    amb = [g for g in obj["gaps"] if g["reason"] == "ambiguous"]
    assert len(amb) == len(obj["unique"]["stretches"]) > 0
    assert {g["reason"] for g in obj["gaps"]} == {"ambiguous"}


def test_map_key_requires_unique(tmp_path):
    text = PAPER.read_text() + "\nlocalization: {require_unique: true}\n"
    m = write(tmp_path, "paper-unique.yaml", text)
    assert run_cli("check", m, "--json").exit_code == 1
    bad = write(tmp_path, "bad.yaml", PAPER.read_text() + "\nlocalization: {require_unique: 3}\n")
    res = run_cli("check", bad)
    assert res.exit_code == 2
    assert "require_unique" in res.stderr


def test_unique_options_and_table():
    res = run_cli("check", PAPER, "--unique-step-m", "0.5", "--unique-tol-m", "0.02")
    assert res.exit_code == 0, res.stderr
    assert "Uniqueness:" in res.stdout and "ambiguous" in res.stdout
    obj = run_cli("check", PAPER, "--json", "--unique-step-m", "0.5").json()
    assert obj["unique"]["step_m"] == 0.5
    assert run_cli("check", PAPER, "--unique-step-m", "0").exit_code == 2
