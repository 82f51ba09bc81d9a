"""The docs a clone has are true and whole: what README cites is in the repository, every
benchmark it quotes is one `make figures` runs, and docs/figures.md is what make figures writes."""

from __future__ import annotations

import importlib.util
import re
import tomllib
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _figures() -> ModuleType:
    spec = importlib.util.spec_from_file_location("figures", ROOT / "benchmarks" / "figures.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_contract_method_and_style_are_in_the_repository_where_readme_says():
    for name in ("CONTRACT.md", "METHOD.md", "STYLE.md"):
        assert (ROOT / "docs" / name).is_file()
        assert f"docs/{name}" in README
    # no citation of a shared folder a clone does not have
    assert "in the shared docs" not in README


def test_every_path_readme_cites_exists():
    # a path followed by ":LINE:" is an example error message about a made-up file, not a citation
    cited = set(re.findall(r"\b((?:docs|benchmarks|maps|missions|tests)/[\w./-]+\.(?:md|py|yaml|dxf))(?!:\d)",
                           README))
    assert cited
    missing = sorted(p for p in cited if not (ROOT / p).exists())
    assert not missing, missing


def test_every_benchmark_readme_quotes_is_run_by_make_figures():
    figures = _figures()
    quoted = set(re.findall(r"\b(bench_\w+)\.py", README))
    assert quoted
    assert quoted <= set(figures.SOURCES), sorted(quoted - set(figures.SOURCES))
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^figures:.*\n\t.*benchmarks/figures\.py -o docs/figures\.md", makefile, re.MULTILINE)
    assert "docs/figures.md" in README and figures.DEFAULT_OUT == ROOT / "docs" / "figures.md"


def test_the_generated_figures_file_has_one_section_per_source():
    figures = _figures()
    text = (ROOT / "docs" / "figures.md").read_text(encoding="utf-8")
    assert list(figures.sections(text)) == list(figures.SOURCES)
    for name, body in figures.sections(text).items():
        first = body.splitlines()[0]
        assert first.startswith((f"`python benchmarks/{name}.py", "not generated yet")), (name, first)


def test_every_row_of_the_measured_figures_table_names_its_benchmark():
    table = README.split("| what | figure |", 1)[1].split("\n\n", 1)[0]
    rows = [r for r in table.splitlines() if r.startswith("| ") and not r.startswith("|---")]
    assert len(rows) >= 10
    unnamed = [r[:60] for r in rows if not re.search(r"bench_\w+\.py", r)]
    assert not unnamed, unnamed


def test_license_matches_pyproject():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert meta["project"]["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License\n")
    assert "LICENSE" in README
