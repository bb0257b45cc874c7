"""Progress of a long command: a bar on a terminal, plain lines on stdout without one.

A run of a real log takes minutes. On a terminal, rich's bar on stderr shows it; without
one (a pipe, a CI log, `nohup`) the bar is off, and a command would print nothing until
its summary. There :class:`LineProgress` prints one plain line on stdout at the first
step and then at most every :data:`PERIOD` seconds. stdout, not stderr: stderr holds only
a failure's one line and warnings.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

PERIOD = 5.0  # seconds between two progress lines without a terminal


class LineProgress:
    """The part of rich's ``Progress`` the commands use (``add_task``, ``update``,
    ``advance``, a context manager), as plain lines: ``lidarslam: slam: 500 of 1742 scans
    (29%), 5 s``."""

    def __init__(self, console: Console, period: float = PERIOD, clock: Callable[[], float] = time.monotonic):
        self._console, self._period, self._clock = console, period, clock
        self._tasks: list[dict[str, Any]] = []

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, description: str, total: int | None = None) -> int:
        self._tasks.append({"description": description, "total": total, "completed": 0,
                            "start": self._clock(), "printed": None})
        return len(self._tasks) - 1

    def update(self, task: int, completed: int) -> None:
        self._tasks[task]["completed"] = completed
        self._maybe_print(self._tasks[task])

    def advance(self, task: int, advance: int = 1) -> None:
        self.update(task, self._tasks[task]["completed"] + advance)

    def _maybe_print(self, t: dict[str, Any]) -> None:
        now = self._clock()
        if t["printed"] is not None and now - t["printed"] < self._period:
            return
        t["printed"] = now
        done, total = t["completed"], t["total"]
        share = f" ({100.0 * done / total:.0f}%)" if total else ""
        of = f" of {total}" if total is not None else ""
        self._console.print(f"lidarslam: {t['description']}: {done}{of} scans{share}, {now - t['start']:.0f} s",
                            highlight=False, markup=False, soft_wrap=True)


def progress(err: Console, out: Console) -> Progress | LineProgress:
    """A bar on ``err`` when it is a terminal, else plain lines on ``out``."""
    if not err.is_terminal:
        return LineProgress(out)
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err,
        transient=True,
    )
