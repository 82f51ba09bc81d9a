"""The one progress helper of every command, on stderr, never on stdout.

Two ways of reporting: :func:`progress_bar` counts finished items (batch runs, tuning runs,
scan frames) and :class:`StageProgress` follows a fraction of the work through named stages (the
coverage check, the optimizer, the survey, the as-built map). Where it shows:

- on a terminal, a rich bar (transient: it is gone when the work is done);
- off a terminal (a CI log, a pipe, ``2> file``), one whole line every :data:`LINE_EVERY_S`
  seconds with the share done, so that a long job is never silent for minutes; the first line
  comes only once the work has taken that long, so quick commands print nothing;
- with ``--quiet`` (:data:`Quiet`, on every command that reports progress), nowhere.

``--json`` output is unaffected: stdout holds the JSON object alone either way.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Annotated, Any

import typer

from .common import err

__all__ = ["progress_bar", "StageProgress", "Quiet", "set_quiet", "is_quiet", "LINE_EVERY_S", "FIRST_AFTER_S"]

#: Off a terminal: seconds between two progress lines.
LINE_EVERY_S = 5.0
#: Work shorter than this shows no progress at all (bar or line).
FIRST_AFTER_S = 2.0

_state = {"quiet": False}


def set_quiet(value: bool | None) -> bool:
    """Silence every progress display of this process (the ``--quiet`` option's callback)."""
    _state["quiet"] = bool(value)
    return bool(value)


def is_quiet() -> bool:
    return _state["quiet"]


#: ``--quiet`` / ``-q``: the option of every command that reports progress.
Quiet = Annotated[bool, typer.Option("--quiet", "-q", callback=set_quiet,
                                     help="No progress on stderr (neither the bar on a terminal nor the "
                                          "lines every few seconds elsewhere). Warnings and errors still show.")]


def _on_terminal() -> bool:
    return bool(err.is_terminal)


class _Lines:
    """Off a terminal: a whole line on stderr now and then, ``label: 42 % (what) · 12 s``.

    With ``ticker``, a daemon thread repeats the last state when the work has not reported for
    ``every_s`` (a stage without a callback of its own, e.g. the survey's tie search), so the log
    is never silent for longer; :meth:`close` stops it. Lines are written whole, under a lock.
    """

    def __init__(self, label: str, *, every_s: float | None = None, first_s: float | None = None,
                 t0: float | None = None, ticker: bool = False) -> None:
        self.label = label
        self.every_s = LINE_EVERY_S if every_s is None else every_s
        self.first_s = self.every_s if first_s is None else first_s
        self.t0 = time.perf_counter() if t0 is None else t0
        self.last: float | None = None
        self.state: tuple[float, str] = (0.0, "")
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread: threading.Thread | None = None
        if ticker:
            self.thread = threading.Thread(target=self._tick, name="progress-lines", daemon=True)
            self.thread.start()

    def _tick(self) -> None:
        while not self.stop.wait(min(max(self.every_s, 0.05), 1.0)):
            self(*self.state)

    def __call__(self, fraction: float, detail: str = "") -> None:
        with self.lock:
            self.state = (fraction, detail)
            now = time.perf_counter()
            if now - self.t0 < self.first_s or (self.last is not None and now - self.last < self.every_s):
                return
            self.last = now
            share = min(max(fraction, 0.0), 1.0)
            sys.stderr.write(f"{self.label}: {100 * share:.0f} %{f' ({detail})' if detail else ''} · "
                             f"{now - self.t0:.0f} s\n")
            sys.stderr.flush()

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join(timeout=2)
            self.thread = None


def _bar(*columns: Any) -> Any:
    from rich.progress import Progress

    return Progress(*columns, console=err.console, transient=True)  # type: ignore[attr-defined]


@contextmanager
def progress_bar(total: int, description: str) -> Iterator[Callable[..., None]]:
    """Count ``total`` items; yields ``advance(n=1)``."""
    if is_quiet() or total <= 0:
        yield lambda n=1: None
        return
    if not _on_terminal():
        lines = _Lines(description)
        done = [0]

        def advance(n: int = 1) -> None:
            done[0] += n
            lines(done[0] / total, f"{done[0]:,} of {total:,}")

        yield advance
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    progress = _bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with progress:
        task = progress.add_task(description, total=total)
        yield lambda n=1: progress.advance(task, n)


class StageProgress:
    """``progress(stage, fraction)`` callback for library code; shows after ``delay_s``."""

    def __init__(self, label: str, *, enabled: bool = True, delay_s: float | None = None,
                 ticker: bool = True) -> None:
        self.label = label
        self.enabled = enabled and not is_quiet()
        self.delay_s = FIRST_AFTER_S if delay_s is None else delay_s
        self.t0 = time.perf_counter()
        self.bar: Any = None
        self.task: Any = None
        self.lines: _Lines | None = None
        if self.enabled and not _on_terminal():
            self.lines = _Lines(label, first_s=max(self.delay_s, LINE_EVERY_S), t0=self.t0, ticker=ticker)

    def __call__(self, stage: str, fraction: float) -> None:
        if not self.enabled:
            return
        if self.lines is not None:
            self.lines(fraction, stage)
            return
        if self.bar is None:
            if time.perf_counter() - self.t0 < self.delay_s:
                return
            from rich.progress import BarColumn, TextColumn, TimeElapsedColumn

            self.bar = _bar(TextColumn(f"{self.label}: {{task.description}}"), BarColumn(), TimeElapsedColumn())
            self.bar.start()
            self.task = self.bar.add_task(stage, total=1.0)
        self.bar.update(self.task, completed=fraction, description=stage)

    def close(self) -> None:
        if self.lines is not None:
            self.lines.close()
        if self.bar is not None:
            self.bar.stop()
            self.bar = None

    def __enter__(self) -> StageProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
