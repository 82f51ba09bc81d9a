"""errors: the same mistake repeated is grouped in what the user reads; the docstring examples run."""

from __future__ import annotations

import doctest
import importlib

import pytest

from reflectorcli.errors import InputError, Issue, format_issues, group_lines


@pytest.mark.parametrize("name", ["reflectorcli.errors", "reflectorcli.io.kinds", "reflectorcli.report.console"])
def test_docstring_examples_run(name):
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0 and res.attempted > 0, name


def test_repeats_are_grouped_other_mistakes_are_not():
    same = [Issue("l.yaml", 8, f"calibration_nodes[{k}]", f"calibration node 'n_{k}.5_0' is not a node of map 'p'",
                  "another map?") for k in range(20)]
    other = Issue("l.yaml", 9, "reflectors[0].x", "must be a number", None)
    err = InputError([*same, other])
    text = str(err)
    assert text.count("is not a node of map") == 3 and text.count("hint: another map?") == 1
    assert "  ... and 17 more like it (line 8)" in text
    assert "l.yaml:9: reflectors[0].x: must be a number" in text
    assert len(err.issues) == 21  # the library keeps every one
    assert format_issues(same[:3]).count("\n") == 3  # three and a hint: nothing to group


def test_group_lines_keeps_distinct_warnings():
    lines = ["reflector 'a' has no tie", "reflector 'b' has no tie", "layout has 3 drops"]
    assert group_lines(lines) == lines
