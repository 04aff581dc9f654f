"""Files a reader can trust: every output is written under a temporary name and renamed into place,
and inputs are checked to be regular files before they are read.

A full disk, a kill or an interrupt therefore leaves either the previous file intact or a clearly
partial one (``PARTIAL_SUFFIX``, or a hidden temporary that is removed on error), never a truncated
file under the final name. Recordings are written to ``<name>.partial`` while they grow (so a
monitor killed mid-run leaves a readable, clearly partial record) and renamed when finished.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import ConnMaintError

PARTIAL_SUFFIX = ".partial"


class InputFileError(ConnMaintError):
    """An input path cannot be read as the regular file it must be."""


def partial_path(path: str | Path) -> Path:
    """Where a file grows before it is complete: ``<path>.partial`` in the same directory."""
    p = Path(path)
    return p.with_name(p.name + PARTIAL_SUFFIX)


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system syncs directories
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


_CREATE_MODE = 0o666


def _umask() -> int:
    """The process's umask, read without changing it where Linux shows it (setting and restoring
    it would race other threads' file creation)."""
    with contextlib.suppress(OSError, ValueError), open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def commit(tmp: str | Path, final: str | Path) -> None:
    """Rename a finished file into place (atomic within one file system) and sync the directory."""
    os.replace(tmp, final)
    _fsync_dir(Path(final).resolve().parent)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it is synced and renamed to ``path``, on
    any error it is removed and ``path`` keeps its previous content."""
    final = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent or ".")
    try:
        # mkstemp makes the file private (0600); a result file gets the mode open() would give it
        os.fchmod(fd, _CREATE_MODE & ~_umask())
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        commit(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text(path: str | Path, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def save_figure(fig, path: str | Path, **kwargs) -> None:
    """matplotlib's savefig, through a temporary file (the format from the final name)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **kwargs)


def check_regular(path: str | Path, what: str = "input") -> Path:
    """``path`` as a Path if it is a regular file that can be opened; InputFileError naming the
    problem otherwise (missing, a directory, a device, a FIFO or socket, unreadable)."""
    from .core.config import quote

    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise InputFileError(
            f"{what} {quote(str(p))}: cannot be read ({exc.strerror or exc})"
        ) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(f"{what} {quote(str(p))}: is a directory")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(
            f"{what} {quote(str(p))}: not a regular file (device, FIFO or socket)"
        )
    if not os.access(p, os.R_OK):
        raise InputFileError(f"{what} {quote(str(p))}: not readable")
    return p
