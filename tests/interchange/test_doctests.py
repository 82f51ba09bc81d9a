"""The docstring examples of the interchange modules run."""

from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["graph_import", "lif", "opentcs"])
def test_docstring_examples_run(name: str) -> None:
    mod = importlib.import_module(f"reflectorcli.interchange.{name}")
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0 and res.attempted > 0, mod.__name__
