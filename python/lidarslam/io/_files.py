"""File plumbing shared by the readers and writers: atomic writes, opening text input.

Every writer goes through :func:`atomic_write`: the data goes to a temporary file in
the target's directory, which replaces the target only once it is complete, so an
interrupted run never leaves a half-written file behind. Readers open input with
:func:`open_text`, which turns the usual OS errors into :class:`InputError`.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import os
import secrets
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from lidarslam.errors import InputError

PathLike = str | os.PathLike[str]


def _temp_open(target: Path) -> tuple[Path, int]:
    """Create a fresh temporary file next to ``target``; the umask applies as for open()."""
    for _ in range(100):
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        return tmp, fd
    raise OSError(f"could not create a temporary file next to {target}")


@contextlib.contextmanager
def atomic_write(path: PathLike, *, binary: bool = False, gz: bool | None = None) -> Iterator[IO]:
    """Open ``path`` for writing, atomically.

    Yields a text (UTF-8, ``\\n`` newlines) or binary file object. ``gz`` compresses
    with gzip; ``None`` means "if the name ends with ``.gz``". On an exception the
    temporary file is removed and the target is left untouched.
    """
    target = Path(path)
    if gz is None:
        gz = target.name.endswith(".gz")
    if not target.parent.is_dir():
        raise InputError("the output directory does not exist", target.parent)
    tmp, fd = _temp_open(target)
    try:
        with open(fd, "wb") as raw:
            stream: IO[bytes] = raw
            gzf = None
            if gz:
                inner = target.name[: -len(".gz")] if target.name.endswith(".gz") else target.name
                gzf = gzip.GzipFile(filename=inner, mode="wb", fileobj=raw, mtime=0)
                stream = gzf
            if binary:
                yield stream
            else:
                text = io.TextIOWrapper(stream, encoding="utf-8", newline="\n")
                yield text
                text.flush()
                text.detach()
            if gzf is not None:
                gzf.close()
            raw.flush()
            os.fsync(raw.fileno())
        os.replace(tmp, target)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError) and (e.filename is None or Path(os.fsdecode(e.filename)) == tmp):
            # A failed write names no file (or our temporary one): name the target.
            raise OSError(e.errno, e.strerror or str(e), str(target)) from None
        raise


def write_bytes_atomic(path: PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (never gzip-compressed)."""
    with atomic_write(path, binary=True, gz=False) as f:
        f.write(data)


def check_readable(path: PathLike) -> Path:
    """Return ``path`` as a Path, or raise InputError if it is not a readable file."""
    p = Path(path)
    if not p.exists():
        raise InputError("no such file", p)
    if p.is_dir():
        raise InputError("is a directory, not a file", p)
    return p


def open_text(path: PathLike) -> IO[str]:
    """Open a text file for reading (gzip-decompressed if the name ends with ``.gz``)."""
    p = check_readable(path)
    try:
        if p.name.endswith(".gz"):
            return gzip.open(p, "rt", encoding="utf-8", errors="strict", newline=None)
        return open(p, encoding="utf-8", errors="strict", newline=None)
    except OSError as e:
        raise InputError(f"cannot open: {e.strerror or e}", p) from e


def read_text(path: PathLike) -> str:
    """The whole of a (small) UTF-8 text file; OS and decoding failures become InputError."""
    p = check_readable(path)
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read: {e}", p) from None


def iter_lines(path: PathLike) -> Iterator[tuple[int, str]]:
    """Yield ``(line_number, line)`` (1-based, line without its newline) of a text file.

    Decoding and decompression failures become InputError naming the file.
    """
    p = Path(path)
    with open_text(p) as f:
        lineno = 0
        try:
            for lineno, line in enumerate(f, start=1):  # noqa: B007
                yield lineno, line.rstrip("\r\n")
        except UnicodeDecodeError as e:
            raise InputError(f"not a text file (cannot decode as UTF-8 after line {lineno})", p) from e
        except (OSError, EOFError, zlib.error) as e:
            raise InputError(f"cannot read: {e}", p) from e


def iter_records(path: PathLike, names: tuple[str, ...]) -> Iterator[tuple[int, list[str]]]:
    """Yield ``(line_number, fields)`` of each line that is not blank or a ``#`` comment.

    The fields are the line split on whitespace, one per name in ``names``; a line
    with another count raises InputError naming the file and line.
    """
    for lineno, line in iter_lines(path):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        fields = s.split()
        if len(fields) != len(names):
            raise InputError(f"expected {len(names)} fields ({' '.join(names)}), got {len(fields)}", path, lineno)
        yield lineno, fields


def check_output_file(path: PathLike, option: str = "--out") -> Path:
    """Checks, before any work, that ``path`` can be written as a file: its folder
    exists and it is not a folder or a dangling link."""
    p = Path(path)
    if str(path) == "":
        raise InputError(f"{option} must name a file")
    if p.is_dir():
        raise InputError(f"{option} {p}: is a folder, not a file")
    if p.is_symlink() and not p.exists():
        raise InputError(f"{option} {p}: is a symbolic link to nothing ({os.readlink(p)})")
    if not p.parent.is_dir():
        raise InputError(f"{option} {p}: the folder {p.parent} does not exist")
    if not os.access(p.parent, os.W_OK):
        raise InputError(f"{option} {p}: the folder {p.parent} is not writable")
    return p
