"""YAML in with line marks (and a cap on what aliases may expand to).

:func:`load_marked` reads a YAML mapping and remembers the line of every value, keyed by its
path (``("roads", 2, "points")``), so that validation errors found later, by pydantic or by the
topology checks, can point at the line the user has to change.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from reflectorcli.errors import InputError, Issue
from reflectorcli.io.files import read_text

__all__ = ["Marked", "load_marked", "dump_flow_yaml", "MAX_YAML_VALUES"]

_Loader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_constructor = yaml.SafeLoader("")  # only its scalar constructors are used

Path_ = tuple[str | int, ...]

#: Most values a YAML document may hold once its aliases are expanded. A real map or mission
#: holds thousands; nine lines of nested aliases ("billion laughs") would expand to 10**9 and
#: eat all memory, so expansion is counted on the node graph before anything is built.
MAX_YAML_VALUES = 1_000_000


@dataclass(frozen=True)
class Marked:
    """A parsed YAML document and the line (1-based) of each of its values."""

    file: str
    data: dict[str, Any]
    lines: dict[Path_, int]

    def line(self, loc: Sequence[str | int]) -> int:
        """Line of the value at ``loc``, or of its nearest ancestor that has one."""
        loc = tuple(loc)
        while loc:
            if loc in self.lines:
                return self.lines[loc]
            loc = loc[:-1]
        return self.lines.get((), 1)

    def issue(self, loc: Sequence[str | int], message: str, hint: str | None = None) -> Issue:
        from reflectorcli.errors import format_path

        return Issue(self.file, self.line(loc), format_path(loc), message, hint)


def _build(node: yaml.Node, loc: Path_, lines: dict[Path_, int], issues: list[Issue], file: str) -> Any:
    lines[loc] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = _constructor.construct_object(key_node)
            if not isinstance(key, (str, int, float, bool)) or isinstance(key, bool):
                key = str(key)
            if key in out:
                from reflectorcli.errors import format_path

                issues.append(
                    Issue(file, key_node.start_mark.line + 1, format_path((*loc, str(key))),
                          "duplicate key", "each key may appear once in a mapping")
                )
            out[key] = _build(value_node, (*loc, str(key)), lines, issues, file)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(item, (*loc, i), lines, issues, file) for i, item in enumerate(node.value)]
    return _constructor.construct_object(node)


def _check_expansion(root: yaml.Node, file: str) -> None:
    """Refuse a document whose aliases expand to more than :data:`MAX_YAML_VALUES` values, or
    refer to themselves (``roads: &a [*a]`` would expand without end).

    The size of every node is counted once (memoised by identity), so the check costs the size
    of the document as written, not as expanded.
    """
    size: dict[int, int] = {}
    open_: set[int] = set()  # nodes whose children are being counted: meeting one again is a cycle
    first_alias: list[yaml.Node] = []
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            children = _children(node)
            size[key] = min(1 + sum(size[id(c)] for c in children), MAX_YAML_VALUES + 1)
            open_.discard(key)
            continue
        if key in size:
            continue
        open_.add(key)
        stack.append((node, True))
        for c in _children(node):
            if id(c) in open_:
                raise InputError.single(
                    file, "YAML alias refers to the value that holds it (a recursive alias expands without end)",
                    line=c.start_mark.line + 1,
                    hint="an alias (*name) may only repeat a value defined before and outside it (&name)")
            if id(c) in size:
                first_alias.append(c)
            else:
                stack.append((c, False))
    total = size[id(root)]
    if total > MAX_YAML_VALUES:
        where = min(first_alias, key=lambda n: n.start_mark.line) if first_alias else root
        raise InputError.single(
            file, f"YAML aliases expand to more than the {MAX_YAML_VALUES:,} values a file may hold "
                  "(the anchor on this line is the first one repeated)",
            line=where.start_mark.line + 1,
            hint="write the values out, or use fewer nested aliases (&anchor / *alias)")


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for kv in node.value for n in kv]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def load_marked(path: str | os.PathLike[str], *, what: str = "file", example_key: str = "name") -> Marked:
    """Read a YAML mapping from ``path`` with line marks.

    Raises :class:`InputError` for a missing or unreadable file, YAML syntax errors, an empty
    document, or a document that is not a mapping.
    """
    file = str(path)
    expected = {"map file": "map", "mission file": "mission", "layout file": "layout"}.get(what)
    if expected is not None:  # a scans file, a DXF, a bag... where a map is expected: say so, not 12 schema errors
        from reflectorcli.io.kinds import refuse_other_kind

        refuse_other_kind(path, expected)
    text = read_text(path, what)
    try:
        root = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        problem = exc.problem or "YAML syntax error"
        ctx = ""
        if exc.context:
            ctx = f" ({exc.context}"
            if exc.context_mark is not None and mark is not None and exc.context_mark.line != mark.line:
                ctx += f" that starts on line {exc.context_mark.line + 1}"
            ctx += ")"
        raise InputError.single(
            file, f"YAML syntax error: {problem}{ctx}", line=line,
            hint="check indentation, colons and brackets on this line and the one above",
        ) from None
    except yaml.YAMLError as exc:
        raise InputError.single(file, f"YAML error: {exc}") from None
    if root is None:
        raise InputError.single(
            file, f"{what} is empty", hint=f"a {what} is a YAML mapping, starting e.g. with '{example_key}: ...'"
        )
    if not isinstance(root, yaml.MappingNode):
        kind = "a list" if isinstance(root, yaml.SequenceNode) else "a single value"
        raise InputError.single(
            file, f"{what} must be a mapping of keys to values, not {kind}",
            line=root.start_mark.line + 1,
            hint=f"start the {what} with '{example_key}: ...'",
        )
    if "&" in text:  # without an anchor there is no alias: the document is as large as written
        _check_expansion(root, file)
    lines: dict[Path_, int] = {}
    issues: list[Issue] = []
    try:
        data = _build(root, (), lines, issues, file)
    except yaml.YAMLError as exc:  # e.g. an unknown tag
        line = getattr(getattr(exc, "problem_mark", None), "line", 0) + 1
        raise InputError.single(file, f"YAML error: {getattr(exc, 'problem', exc)}", line=line) from None
    if issues:
        raise InputError(issues)
    return Marked(file, data, lines)


def dump_flow_yaml(value: Any) -> str:
    """One value as YAML flow text (JSON is valid YAML); fast and byte-stable."""
    import json

    return json.dumps(value, ensure_ascii=False, separators=(", ", ": "))
