"""Errors that reach the user: located problems in input files.

Every problem in an input file becomes an :class:`Issue` carrying the file, the line, the
dotted path of the field and a message. Loaders collect *all* issues of a file and raise one
:class:`InputError`, so the user fixes the file in one pass. Only the CLI turns these into exit
codes; the library never prints or exits.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum

__all__ = ["ExitCode", "Issue", "InputError", "UsageError", "did_you_mean", "format_path", "format_issues",
           "group_lines"]

#: How many problems of one kind are shown in full before "and N more like it".
SHOWN_PER_KIND = 3


def format_path(loc: Sequence[str | int]) -> str:
    """Dotted path of a field, list indices in brackets.

    >>> format_path(("roads", 2, "points", 0))
    'roads[2].points[0]'
    >>> format_path(())
    '<file>'
    """
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<file>"


def did_you_mean(word: str, choices: Iterable[str]) -> str | None:
    """The closest of ``choices`` to a misspelt ``word``, or None.

    >>> did_you_mean("spacing", ["spacing_m", "origin"])
    'spacing_m'
    """
    matches = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return matches[0] if matches else None


@dataclass(frozen=True, order=True)
class Issue:
    """One problem at one place in one file."""

    file: str
    line: int
    path: str
    message: str
    hint: str | None = field(default=None, compare=False)

    def __str__(self) -> str:
        text = f"{self.file}:{self.line}: {self.path}: {self.message}"
        if self.hint:
            text += f"\n    hint: {self.hint}"
        return text


def _kind(issue: Issue) -> tuple[str, str, str, str | None]:
    """What makes two issues "the same mistake": the file, the field's path without its list
    indices, the message without its quoted names and numbers, and the hint."""
    path = re.sub(r"\[\d+\]", "[]", issue.path)
    message = re.sub(r"'[^']*'|-?\d+(?:[.,]\d+)*", "#", issue.message)
    return issue.file, path, message, issue.hint


def format_issues(issues: Sequence[Issue], shown: int = SHOWN_PER_KIND) -> str:
    """The issues as the user reads them: the same mistake repeated is shown ``shown`` times, its
    hint once, then "and N more like it" with where they are.

    >>> same = [Issue("m.yaml", 3 + k, f"goals[{k}]", f"unknown node 'X{k}'", "see the map") for k in range(5)]
    >>> print(format_issues(same))
    m.yaml:3: goals[0]: unknown node 'X0'
    m.yaml:4: goals[1]: unknown node 'X1'
    m.yaml:5: goals[2]: unknown node 'X2'
        hint: see the map
      ... and 2 more like it (lines 6-7)
    """
    groups: dict[tuple[str, str, str, str | None], list[Issue]] = {}
    for issue in issues:
        groups.setdefault(_kind(issue), []).append(issue)
    out: list[str] = []
    for group in groups.values():
        head = group[:shown]
        out += [f"{i.file}:{i.line}: {i.path}: {i.message}" for i in head]
        if head[0].hint:
            out.append(f"    hint: {head[0].hint}")
        rest = group[shown:]
        if rest:
            lines = sorted({i.line for i in rest})
            where = f"line {lines[0]}" if len(lines) == 1 else f"lines {lines[0]}-{lines[-1]}"
            out.append(f"  ... and {len(rest)} more like it ({where})")
    return "\n".join(out)


def group_lines(lines: Sequence[str], shown: int = SHOWN_PER_KIND) -> list[str]:
    """Warnings (one line each) with the same wording but for names and numbers grouped: the first
    ``shown`` of a kind, then "and N more like it".

    >>> group_lines([f"reflector 'r{k}' has no tie" for k in range(5)] + ["other"])
    ["reflector 'r0' has no tie", "reflector 'r1' has no tie", "reflector 'r2' has no tie", '  ... and 2 more like it', 'other']
    """
    groups: dict[str, list[str]] = {}
    for line in lines:
        groups.setdefault(re.sub(r"'[^']*'|-?\d+(?:[.,]\d+)*", "#", line), []).append(line)
    out: list[str] = []
    for group in groups.values():
        out += group[:shown]
        if len(group) > shown:
            out.append(f"  ... and {len(group) - shown} more like it")
    return out


class InputError(Exception):
    """An input file is wrong; carries every issue found in it, sorted by line. Its text groups
    the same mistake repeated (:func:`format_issues`); ``issues`` keeps every one."""

    def __init__(self, issues: Iterable[Issue]) -> None:
        self.issues: tuple[Issue, ...] = tuple(sorted(set(issues)))
        super().__init__(format_issues(self.issues))

    @classmethod
    def single(
        cls, file: str, message: str, *, line: int = 1, path: str = "<file>", hint: str | None = None
    ) -> InputError:
        return cls([Issue(file, line, path, message, hint)])


class UsageError(Exception):
    """The command line asks for something impossible (not a file's content problem)."""

    def __init__(self, message: str, hint: str | None = None) -> None:
        self.hint = hint
        super().__init__(message)


class ExitCode(IntEnum):
    """Exit codes of every command (CONTRACT.md); only the CLI turns errors into them."""

    OK = 0
    #: a check failed: a coverage gap, a mission not reached, a fix refused, out of tolerance
    FAIL = 1
    #: bad usage or a bad input file (a located message on stderr, no traceback)
    INPUT = 2
    #: an internal error (a bug)
    BUG = 3
    #: interrupted (Ctrl-C); finished work is kept
    INTERRUPT = 130
