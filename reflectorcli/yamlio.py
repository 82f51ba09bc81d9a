"""YAML in with line marks, files out atomically.

:func:`load_marked` reads a YAML mapping and remembers the line of every value, keyed by its
path (``("roads", 2, "points")``), so that validation errors found later, by pydantic or by the
topology checks, can point at the line the user has to change.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .errors import InputError, Issue

__all__ = ["Marked", "load_marked", "atomic_write", "dump_flow_yaml"]

_Loader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_constructor = yaml.SafeLoader("")  # only its scalar constructors are used

Path_ = tuple[str | int, ...]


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
        from .errors import format_path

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
                from .errors import format_path

                issues.append(
                    Issue(file, key_node.start_mark.line + 1, format_path((*loc, str(key))),
                          "duplicate key", "each key may appear once in a mapping")
                )
            out[key] = _build(value_node, (*loc, str(key)), lines, issues, file)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(item, (*loc, i), lines, issues, file) for i, item in enumerate(node.value)]
    return _constructor.construct_object(node)


def load_marked(path: str | os.PathLike[str], *, what: str = "file", example_key: str = "name") -> Marked:
    """Read a YAML mapping from ``path`` with line marks.

    Raises :class:`InputError` for a missing or unreadable file, YAML syntax errors, an empty
    document, or a document that is not a mapping.
    """
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError.single(file, f"{what} not found", hint="check the path") from None
    except IsADirectoryError:
        raise InputError.single(file, f"is a directory, not a {what}") from None
    except UnicodeDecodeError as exc:
        raise InputError.single(file, f"not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise InputError.single(file, f"cannot read: {exc.strerror}") from None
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


def atomic_write(path: str | os.PathLike[str], content: str | bytes) -> None:
    """Write ``content`` to ``path`` so that readers see the old file or the whole new one.

    The data goes to a temporary file in the same directory, is flushed to disk, then renamed
    over the target; on any failure the temporary file is removed and the target is untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    data = content.encode("utf-8") if isinstance(content, str) else content
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        os.fchmod(fd, _file_mode(target))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _file_mode(target: Path) -> int:
    """The existing file's mode, else 0666 less the process umask."""
    try:
        return target.stat().st_mode & 0o777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def dump_flow_yaml(value: Any) -> str:
    """One value as YAML flow text (JSON is valid YAML); fast and byte-stable."""
    import json

    return json.dumps(value, ensure_ascii=False, separators=(", ", ": "))
