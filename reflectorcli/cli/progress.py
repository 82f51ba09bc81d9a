"""The one progress helper of every command: a rich bar on stderr, never on stdout.

Two ways of reporting, one bar: :func:`progress_bar` counts finished items (batch runs, tuning
runs) and :class:`StageProgress` follows a fraction of the work through named stages (the
coverage check). A bar shows only on a terminal, so ``--json`` output and logs stay clean, and a
stage bar appears only once the work has taken longer than ``delay_s``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from .common import err

__all__ = ["progress_bar", "StageProgress"]


def _bar(*columns: Any) -> Any:
    from rich.progress import Progress

    # err is the lazy console; Progress wants the real one behind it
    return Progress(*columns, console=getattr(err, "console", err), transient=True, disable=not err.is_terminal)


@contextmanager
def progress_bar(total: int, description: str) -> Iterator[Callable[..., None]]:
    """Count ``total`` items; yields ``advance(n=1)``."""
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
    """``progress(stage, fraction)`` callback for library code; the bar appears after ``delay_s``."""

    def __init__(self, label: str, *, enabled: bool = True, delay_s: float = 1.0) -> None:
        self.label = label
        self.enabled = enabled
        self.delay_s = delay_s
        self.t0 = time.perf_counter()
        self.bar: Any = None
        self.task: Any = None

    def __call__(self, stage: str, fraction: float) -> None:
        if not self.enabled:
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
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
