"""Lines a reader skips as unreadable, counted so that a run can report them at its end
(or, with ``strict``, refuse the first one)."""

from __future__ import annotations

from dataclasses import dataclass

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike


@dataclass
class Skipped:
    """The count of skipped lines and the first one (``path:line: reason``).
    ``strict``: the first skip raises InputError instead."""

    strict: bool = False
    count: int = 0
    first: str | None = None

    def skip(self, path: PathLike, lineno: int, reason: str) -> None:
        if self.strict:
            raise InputError(f"{reason} (skipped without --strict)", path, lineno)
        self.count += 1
        if self.first is None:
            self.first = f"{path}:{lineno}: {reason}"

    def summary(self) -> str | None:
        """One line for the end of a run, or None if nothing was skipped."""
        if not self.count:
            return None
        lines = "line" if self.count == 1 else "lines"
        return f"skipped {self.count} unreadable {lines} (first: {self.first}); --strict makes this an error"
