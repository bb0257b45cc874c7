"""A command's output folder, written as one transaction.

Every file of a run goes into a fresh hidden folder beside the target
(``.NAME.<hex>.tmp``), which replaces the target only once every file is complete.
An interruption (Ctrl-C, SIGTERM, SIGHUP, a full disk, an error) at any point leaves
the previous complete set of files or the new one, never a mix, and no stray
temporary file. The swap itself (two renames, then the old folder's removal) defers
any terminating signal until it is done.

The target is checked before any work starts: it must be a folder (or not exist yet)
that holds nothing but what this kind of command writes, since the whole folder is
replaced; the hidden folder is created then, so an unwritable place fails at once.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path

from lidarslam import interrupt
from lidarslam.errors import InputError

# What `run` and `demo` write, in the order a user reads them (the summary lists them so).
RUN_FILES_IN_ORDER = ("trajectory.tum", "ground_truth.tum", "map.yaml", "map.pgm", "map.png", "graph.g2o", "metrics.json")
RUN_FILES = frozenset(RUN_FILES_IN_ORDER)
SIMULATE_FILES = frozenset({"scans.log", "ground_truth.tum"})
SWEEP_FILES = frozenset({"sweep.csv", "precision_vs_resolution.png", "runtime_vs_resolution.png"})


def _describe(e: OSError) -> str:
    return e.strerror or str(e)


class OutputFolder:
    """The folder ``target`` being written: files go into :attr:`path`, and
    :meth:`commit` puts them in place. Use as a context manager (see :func:`output_folder`)."""

    def __init__(self, target: Path, command: str, files: frozenset[str], option: str = "--out"):
        self.target = target
        self.files = files
        if str(target) in ("", "."):
            # Path("") is ".": the current directory would be replaced as a whole.
            raise InputError(f"{option} must name a folder to write (not the current directory)")
        if target.is_symlink() and not target.exists():
            raise InputError(f"{option} {target}: is a symbolic link to nothing ({os.readlink(target)})")
        if target.is_symlink():  # the folder it points to is the one replaced
            target = self.target = Path(os.path.realpath(target))
        if target.exists():
            if not target.is_dir():
                raise InputError(f"{option} {target}: exists and is not a folder")
            try:
                present = sorted(p.name for p in target.iterdir())
            except OSError as e:
                raise InputError(f"{option} {target}: cannot list the folder: {_describe(e)}") from None
            foreign = [n for n in present if n not in files]
            if foreign:
                shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
                raise InputError(
                    f"{option} {target}: the folder holds files that `{command}` does not write ({shown}); "
                    "it would be replaced as a whole: choose a new or empty folder"
                )
        parent = target.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.path = self._fresh(parent, "tmp")
            self.path.mkdir()
        except OSError as e:
            raise InputError(f"{option} {target}: cannot write there: {_describe(e)}") from None

    def _fresh(self, parent: Path, kind: str) -> Path:
        for _ in range(100):
            p = parent / f".{self.target.name}.{secrets.token_hex(4)}.{kind}"
            if not p.exists() and not p.is_symlink():
                return p
        raise OSError(errno.EEXIST, f"no free temporary name beside {self.target}")

    def commit(self) -> None:
        """Replaces the target by the new files (the old folder is removed). A signal
        waits until the swap is done and the old folder gone."""
        old = self._fresh(self.target.parent, "old")
        with interrupt.deferred():
            moved = False
            if self.target.exists():
                os.replace(self.target, old)
                moved = True
            try:
                os.replace(self.path, self.target)
            except BaseException:
                if moved:  # put the previous set back
                    os.replace(old, self.target)
                raise
            shutil.rmtree(old, ignore_errors=True)

    def abort(self) -> None:
        """Removes the new files; the target is left as it was. A second Ctrl-C waits
        until they are gone."""
        with interrupt.deferred():
            shutil.rmtree(self.path, ignore_errors=True)

    def output_error(self, e: OSError) -> InputError | None:
        """``e``, raised while writing a file into :attr:`path`, naming the file as the
        user knows it; None for an error about another file (an input's)."""
        if e.filename is None:
            return None
        p = Path(os.fsdecode(e.filename))
        if p == self.path:
            return InputError(f"cannot write: {_describe(e)}", self.target)
        if p.parent != self.path:
            return None
        real = p.name
        if real.startswith(".") and real.endswith(".tmp"):  # atomic_write's own temporary file
            real = real[1:].rsplit(".", 2)[0]
        return InputError(f"cannot write: {_describe(e)}", self.target / real)


@contextlib.contextmanager
def output_folder(target: Path, command: str, files: frozenset[str], option: str = "--out") -> Iterator[Path]:
    """Checks ``target`` and yields the folder to write into; on a normal exit the new
    files replace ``target``'s, on any exception they are discarded (``target`` untouched).
    An OSError while writing becomes an InputError naming the file in ``target``."""
    folder = OutputFolder(target, command, files, option)
    try:
        yield folder.path
        extra = sorted(p.name for p in folder.path.iterdir() if p.name not in files)
        if extra:  # a writer this module does not know of: a bug, caught by the tests
            raise RuntimeError(f"{command} wrote files not listed as its outputs: {', '.join(extra)}")
        folder.commit()
    except OSError as e:
        folder.abort()
        error = folder.output_error(e)
        if error is None:
            raise
        raise error from None
    except BaseException:
        folder.abort()
        raise
