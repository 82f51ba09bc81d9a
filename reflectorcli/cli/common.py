"""What every command shares: the app, error handling, JSON output, consoles.

The CLI is a thin layer: parse, call the library, render. Only here do errors become exit
codes (0 ok, 1 a check failed, 2 bad usage or input, 3 internal error, 130 interrupted).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from ..errors import ExitCode, InputError, Issue, UsageError

__all__ = ["app", "out", "err", "handled", "warn_issues", "emit_json", "check_writable", "EXIT_OK", "EXIT_FAIL",
           "EXIT_INPUT", "EXIT_BUG", "EXIT_INTERRUPT", "parse_levels", "refuse_clobber", "output_kind", "plan_of"]

EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_BUG, EXIT_INTERRUPT = ExitCode.OK, ExitCode.FAIL, ExitCode.INPUT, ExitCode.BUG, ExitCode.INTERRUPT

app = typer.Typer(
    name="reflectorcli",
    help="Plan, check and dry-run reflector-based laser navigation for warehouse AGVs.\n\n"
    "Maps are YAML files (see maps/); every command reads one and reports on the terminal, "
    "or as one JSON object with --json.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
    rich_markup_mode="markdown",
)

if TYPE_CHECKING:
    from rich.console import Console


class _LazyConsole:
    """A rich Console made on first use.

    Importing rich.console costs ~40 ms on a quiet machine (a sixth of the `layout --json` budget)
    and ``--json`` output never prints through it; ``.console`` is the real Console, for APIs that
    want one (``Progress(console=...)``); every other attribute is the Console's.
    """

    def __init__(self, **settings: Any) -> None:
        self._settings = settings
        self._console: Console | None = None
        self._columns: str | None = None

    @property
    def console(self) -> Console:
        columns = os.environ.get("REFLECTORCLI_WIDTH")
        if self._console is None or columns != self._columns:  # a changed width takes effect
            from rich.console import Console

            self._columns = columns
            settings = dict(self._settings)
            piped_width = settings.pop("width_when_piped", None)
            if columns is not None and columns.isdigit() and int(columns) > 0:
                # REFLECTORCLI_WIDTH: the width of what a person reads, on a terminal or not
                settings["width"] = int(columns)
            elif piped_width is not None and not sys.stdout.isatty():
                settings["width"] = piped_width
            self._console = Console(**settings)
        return self._console

    def __getattr__(self, name: str) -> Any:
        return getattr(self.console, name)


#: Terminal output; wide enough that tables are not squeezed when piped.
out: Console = _LazyConsole(highlight=False, soft_wrap=False, width_when_piped=120)  # type: ignore[assignment]
#: Messages, progress and warnings go to stderr so stdout stays clean for --json.
err: Console = _LazyConsole(stderr=True, highlight=False)  # type: ignore[assignment]


def _print_error(text: str) -> None:
    text = text.encode("utf-8", "replace").decode("utf-8")
    sys.stderr.write(text.rstrip("\n") + "\n")
    sys.stderr.flush()


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A library's warning (numpy, ezdxf, scipy) as one line on stderr: never the package's
    source line, each text once."""
    text = str(message).strip().splitlines()[0] if str(message).strip() else category.__name__
    if text in _warned:
        return
    _warned.add(text)
    _print_error(f"warning: {text}")


_warned: set[str] = set()


def warn_issues(issues: Iterable[Issue]) -> None:
    """Located warnings (a deprecated key, ...) on stderr, in the errors' form: the run goes on."""
    for issue in issues:
        _print_error(f"{issue.file}:{issue.line}: {issue.path}: warning: {issue.message}"
                     + (f"\n    hint: {issue.hint}" if issue.hint else ""))


@contextmanager
def handled() -> Iterator[None]:
    """Turn library errors into located messages and exit codes; no tracebacks for users; library
    warnings as one line each (:func:`_show_warning`), never with source lines."""
    import warnings

    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        yield
    except InputError as exc:
        _print_error(str(exc))
        n = len(exc.issues)
        if n > 1:
            _print_error(f"{n} problems found")
        raise typer.Exit(EXIT_INPUT) from None
    except UsageError as exc:
        _print_error(f"error: {exc}" + (f"\n    hint: {exc.hint}" if exc.hint else ""))
        raise typer.Exit(EXIT_INPUT) from None
    except KeyboardInterrupt:
        _print_error("interrupted")
        raise typer.Exit(EXIT_INTERRUPT) from None
    except (typer.Exit, typer.Abort):
        raise
    except BrokenPipeError:
        raise typer.Exit(EXIT_OK) from None
    except Exception as exc:  # a bug: say so plainly, keep the traceback for developers
        if os.environ.get("REFLECTORCLI_DEBUG"):
            raise
        _print_error(f"internal error: {type(exc).__name__}: {exc}\n"
                     "    this is a bug in reflectorcli; rerun with REFLECTORCLI_DEBUG=1 for the traceback")
        raise typer.Exit(EXIT_BUG) from None
    finally:
        warnings.showwarning = shown


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout, nothing else; keys in the order built (byte-stable)."""
    text = json.dumps(obj, ensure_ascii=False, allow_nan=False)
    # a name read from a file in another encoding (a DXF layer) may hold undecodable bytes as lone
    # surrogates: printed as U+FFFD, so that stdout is always valid UTF-8
    sys.stdout.write(text.encode("utf-8", "replace").decode("utf-8") + "\n")
    sys.stdout.flush()


def refuse_clobber(outputs: list[tuple[str, Path | None]], inputs: list[Path | str | None], *,
                   final: bool = True) -> None:
    """Exit 2 before any work when an output is one of the command's inputs (symlinks and hard
    links included) or a file inside an input folder (a bag), or two outputs are the same file
    or one lies inside the other (a trace inside the bag folder being written); with ``final``
    (the inputs are all known), also when an output exists as a file of another kind."""
    from ..io.files import check_input_path, check_kind, inside, refuse_overwrite, same_file

    for src in inputs:
        if src is not None:
            check_input_path(src)
    refuse_overwrite(outputs, inputs)
    given = [(w, p) for w, p in outputs if p is not None]
    for i, (w1, p1) in enumerate(given):
        for w2, p2 in given[i + 1:]:
            if same_file(p1, p2):
                raise UsageError(f"the {w1} and the {w2} are the same file '{p1}'", hint="give each output its own name")
            for (wa, pa), (wb, pb) in (((w1, p1), (w2, p2)), ((w2, p2), (w1, p1))):
                if inside(pa, pb):
                    raise UsageError(f"the {wa} '{pa}' is inside the {wb} '{pb}'", hint="give each output its own place")
    for what, path in given if final else ():  # last: an input named as an output is told as such, not as a file of another kind
        kind = output_kind(Path(path), what)
        if kind is not None:
            check_kind(path, what, kind)


def check_plot(plot: Path | None) -> None:
    """A ``--plot`` file's format and folder checked before any work (matplotlib only when drawing)."""
    if plot is None:
        return
    from ..report.plots import check_plot_path

    check_plot_path(plot)
    check_writable(plot, "plot")


#: The kind of file (:data:`reflectorcli.io.files.OUTPUT_KINDS`) each output is, by its name in
#: messages, else by its suffix: an existing file of another kind is never replaced.
_KIND_BY_WHAT = {"trace": "csv", "run table": "csv", "run log": "csv", "map file": "map", "tuned mission": "mission",
                 "layout file": "layout", "as-built layout": "layout"}
_KIND_BY_SUFFIX = {".csv": "csv", ".svg": "svg", ".png": "png", ".pdf": "pdf", ".html": "html", ".htm": "html",
                   ".dxf": "dxf", ".imk": "text", ".json": "json", ".geojson": "json", ".xml": "text", ".bag": "ros1 bag"}


def output_kind(path: Path, what: str) -> str | None:
    """The kind of file the output ``what`` at ``path`` is (None: not checked)."""
    return _KIND_BY_WHAT.get(what) or _KIND_BY_SUFFIX.get(path.suffix.lower())


def check_writable(path: Path | None, what: str = "output", kind: str | None = None, *, folder: bool = False) -> None:
    """The output rule, before any work (exit 2 otherwise): ``path`` can be written as ``what``;
    a missing parent folder is created by the write (every output alike); over-long names,
    symlink loops are refused (:func:`reflectorcli.io.files.check_output`); an existing file of
    another kind by :func:`refuse_clobber`, after the inputs (or here when ``kind`` is given)."""
    if path is None:
        return
    from ..io.files import check_output

    check_output(path, what, kind, folder=folder)


def parse_levels(text: str | None, option: str = "--levels") -> list[float] | None:
    """``"0,1,2.5"`` -> ``[0.0, 1.0, 2.5]``; UsageError on anything else."""
    import math

    from ..errors import UsageError

    if text is None:
        return None
    try:
        levels = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"{option} '{text}' is not a comma-separated list of numbers",
                         hint=f"e.g. {option} 0,1,2,4") from None
    if not levels:
        raise UsageError(f"{option} is empty", hint=f"e.g. {option} 0,1,2,4")
    if not all(math.isfinite(v) for v in levels):
        raise UsageError(f"{option} '{text}' holds a value that is not a finite number")
    return levels


def note_first_compile() -> None:
    """Say so before the simulator compiles its kernels (the first run on a machine), so that a
    quiet 10–20 s does not look like a hang."""
    from reflectorcli.sim.truth.lidar_kernel import kernels_cached

    if not kernels_cached():
        # one whole line, written before any progress display starts: never wrapped at the console's
        # width nor cut by a bar's redraw
        _print_error("compiling the simulator's kernels (the first run on this machine; cached afterwards, 10–20 s) ...")


def plan_of(topo: Any, layout_file: Path | None) -> Any:
    """The layout a command works on: ``layout_file`` when given (refused when it was made for
    another map), else the paper rule's layout of ``topo``."""
    if layout_file is None:
        from reflectorcli.planning.placement import generate_layout

        return generate_layout(topo)
    from reflectorcli.model.layout import load_layout

    plan = load_layout(layout_file)
    if plan.map_name != topo.name:
        raise UsageError(f"layout '{layout_file}' is for map '{plan.map_name}', not '{topo.name}'",
                         hint="give the map the layout was made from")
    return plan
