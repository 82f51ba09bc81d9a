"""What every command shares: the app, error handling, JSON output, consoles.

The CLI is a thin layer: parse, call the library, render. Only here do errors become exit
codes (0 ok, 1 a check failed, 2 bad usage or input, 3 internal error, 130 interrupted).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from ..errors import ExitCode, InputError, UsageError

__all__ = ["app", "out", "err", "handled", "emit_json", "check_writable", "EXIT_OK", "EXIT_FAIL",
           "EXIT_INPUT", "EXIT_BUG", "EXIT_INTERRUPT", "parse_levels", "refuse_clobber"]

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

    @property
    def console(self) -> Console:
        if self._console is None:
            from rich.console import Console

            settings = dict(self._settings)
            if settings.pop("width_when_piped", None) is not None and not sys.stdout.isatty():
                settings["width"] = 120
            self._console = Console(**settings)
        return self._console

    def __getattr__(self, name: str) -> Any:
        return getattr(self.console, name)


#: Terminal output; wide enough that tables are not squeezed when piped.
out: Console = _LazyConsole(highlight=False, soft_wrap=False, width_when_piped=120)  # type: ignore[assignment]
#: Messages, progress and warnings go to stderr so stdout stays clean for --json.
err: Console = _LazyConsole(stderr=True, highlight=False)  # type: ignore[assignment]


def _print_error(text: str) -> None:
    sys.stderr.write(text.rstrip("\n") + "\n")
    sys.stderr.flush()


@contextmanager
def handled() -> Iterator[None]:
    """Turn library errors into located messages and exit codes; no tracebacks for users."""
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


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout, nothing else; keys in the order built (byte-stable)."""
    sys.stdout.write(json.dumps(obj, ensure_ascii=False, allow_nan=False) + "\n")
    sys.stdout.flush()


def refuse_clobber(outputs: list[tuple[str, Path | None]], inputs: list[Path | str | None]) -> None:
    """Exit 2 before any work when an output is one of the command's inputs (symlinks and hard
    links included) or two outputs are the same file."""
    from ..io.files import refuse_overwrite, same_file

    refuse_overwrite(outputs, inputs)
    given = [(w, p) for w, p in outputs if p is not None]
    for i, (w1, p1) in enumerate(given):
        for w2, p2 in given[i + 1:]:
            if same_file(p1, p2):
                raise UsageError(f"the {w1} and the {w2} are the same file '{p1}'", hint="give each output its own name")


def check_plot(plot: Path | None) -> None:
    """A ``--plot`` file's format and folder checked before any work (matplotlib only when drawing)."""
    if plot is None:
        return
    from ..report.plots import check_plot_path

    check_plot_path(plot)
    check_writable(plot, "plot")


def check_writable(path: Path | None, what: str = "output") -> None:
    """Fail with exit 2 before any work when ``path`` cannot be written."""
    if path is None:
        return
    if path.exists() and path.is_dir():
        raise UsageError(f"{what} '{path}' is a directory", hint="give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK):
        raise UsageError(f"cannot write {what} '{path}': '{probe}' is not a writable directory")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"cannot write {what} '{path}': permission denied")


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
        err.print("compiling the simulator's kernels (the first run on this machine; cached afterwards, "
                  "10–20 s) ...", markup=False)
