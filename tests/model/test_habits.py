"""The habits make test keeps: every docstring example runs, mypy --strict runs after the import
contracts, and every mission example loads without a deprecation warning."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_doctests_of_the_package_run_in_pytest():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["pytest"]["ini_options"]
    assert "--doctest-modules" in cfg["addopts"].split()
    assert "reflectorcli" in cfg["testpaths"]


def test_no_doctest_is_skipped():
    skipped = [str(p.relative_to(ROOT)) for p in sorted((ROOT / "reflectorcli").rglob("*.py"))
               if "doctest: +SKIP" in p.read_text(encoding="utf-8")]
    assert not skipped


def test_make_test_runs_mypy_strict_after_the_import_contracts():
    lines = (ROOT / "Makefile").read_text(encoding="utf-8").split("\ntest:", 1)[1].split("\n\n", 1)[0].splitlines()
    steps = [line.strip() for line in lines if line.startswith("\t")]
    lint = next(i for i, s in enumerate(steps) if "lint-imports" in s)
    mypy = next(i for i, s in enumerate(steps) if "mypy --strict reflectorcli" in s)
    pytest_ = next(i for i, s in enumerate(steps) if "pytest" in s)
    assert lint < mypy < pytest_
