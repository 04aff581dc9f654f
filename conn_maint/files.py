"""Files a reader can trust, and outputs that never destroy anything.

Every output that is a file is written under a temporary name beside it and renamed into place: a
full disk, a kill or an interrupt leaves either the previous file intact or a clearly partial one
(``PARTIAL_SUFFIX``, or a hidden temporary that is removed on error), never a truncated file under
the final name. Recordings are written to ``<name>.partial`` while they grow (so a monitor killed
mid-run leaves a readable, clearly partial record) and renamed when finished.

An output path that exists and is not a regular file is never renamed over (as root, a rename
onto /dev/null replaces the device): a character device or a FIFO (/dev/null, /dev/stdout, a pipe)
is written in place where a stream can be (``atomic_open``), and refused where the output must be
a file (``require_file``: a recording, a results table); a directory, a block device or a socket
is refused. A symbolic link is followed: the file it points to is replaced, the link stays.
Inputs are checked to be regular files before they are read. Lock and state files live in a
private directory of the user's (``state_dir``) and are opened without following links.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import BadInput

PARTIAL_SUFFIX = ".partial"


class InputFileError(BadInput):
    """An input path cannot be read as the regular file it must be."""


class OutputFileError(BadInput):
    """An output path that cannot be written without destroying what is there, or two outputs of
    one command that are the same file."""


FILE, STREAM = "file", "stream"


def _quote(path) -> str:
    from .core.config import quote

    return quote(str(path))


def output_kind(path: str | Path) -> str:
    """How an output at ``path`` is written: FILE (a regular file, or nothing there yet: temporary
    and rename) or STREAM (a character device or FIFO: in place). OutputFileError for anything
    that must not be written to (a directory, a block device, a socket)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return FILE
    if stat.S_ISREG(st.st_mode):
        return FILE
    if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
        return STREAM
    if stat.S_ISDIR(st.st_mode):
        what = "is a directory"
    elif stat.S_ISBLK(st.st_mode):
        what = "is a block device (writing it would overwrite the device)"
    else:
        what = "is a socket or another special file"
    raise OutputFileError(f"output {_quote(path)}: {what}; give a file name")


def require_file(path: str | Path, what: str) -> Path:
    """``path`` for an output that must be a regular file (``what``: why, e.g. a recording that
    is renamed into place when complete); OutputFileError for a device, FIFO or other special
    file, which would otherwise be renamed over or could not hold it."""
    if output_kind(path) != FILE:
        raise OutputFileError(
            f"output {_quote(path)}: not a regular file (a device or FIFO); {what} must be a file"
        )
    return Path(path)


def final_path(path: str | Path) -> Path:
    """Where an output at ``path`` lands: a symbolic link's target (renaming onto the link would
    replace the link with a file and leave its target as it was)."""
    return Path(os.path.realpath(path))


def _identity(path: str | Path):
    """What makes two paths one file: (device, inode) of an existing file, else its real path."""
    try:
        st = os.stat(path)
        return (st.st_dev, st.st_ino)
    except OSError:
        return os.path.realpath(path)


def check_distinct(outputs: dict[str, str | Path]) -> None:
    """OutputFileError when two of a command's outputs (label -> path) are one file: the second
    would overwrite the first."""
    seen: dict = {}
    for label, path in outputs.items():
        if path is None:
            continue
        key = _identity(path)
        if key in seen:
            raise OutputFileError(
                f"{label} {_quote(path)} and {seen[key]} are the same file: one would overwrite "
                "the other; give each its own name"
            )
        seen[key] = f"{label} {_quote(path)}"


def create_new(path: str | Path, what: str) -> IO[bytes]:
    """A binary file at ``path`` made now, exclusively and without following a link
    (O_CREAT | O_EXCL | O_NOFOLLOW); OutputFileError naming what is there otherwise: an earlier
    run's partial record (kept: it may be the only record of that run), one a run is writing now,
    or a link planted at the name."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        fd = os.open(path, flags, _CREATE_MODE)
    except FileExistsError:
        kind = "a symbolic link" if os.path.islink(path) else "a file"
        raise OutputFileError(
            f"{_quote(path)} exists ({kind}): the record of a run that did not finish, or of one "
            f"running now; it is kept: move it away or record elsewhere ({what} is made new)"
        ) from None
    return os.fdopen(fd, "wb")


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
    any error it is removed and ``path`` keeps its previous content. A character device or FIFO
    at ``path`` is written in place instead (``output_kind``); anything else that is not a
    regular file is refused (OutputFileError)."""
    if output_kind(path) == STREAM:
        with open(path, mode, **kwargs) as fh:
            yield fh
            fh.flush()  # /dev/full says ENOSPC here, as a shell redirection would
        return
    final = final_path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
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


STATE_DIR_ENV = "CONN_MAINT_STATE_DIR"


def state_dir() -> Path:
    """A private directory of this user's for lock and state files: ``$CONN_MAINT_STATE_DIR``,
    else ``$XDG_RUNTIME_DIR/conn_maint``, else ``<tmp>/conn_maint-<uid>``; created 0700 and
    refused unless it is a real directory (not a link), owned by this user, closed to others."""
    given = os.environ.get(STATE_DIR_ENV)
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if given:
        d = Path(given)
    elif runtime and os.path.isdir(runtime):
        _check_private(Path(runtime), "XDG_RUNTIME_DIR")
        d = Path(runtime) / "conn_maint"
    else:
        d = Path(tempfile.gettempdir()) / f"conn_maint-{os.getuid()}"
    return private_dir(d)


def _check_private(d: Path, what: str) -> None:
    """OutputFileError unless ``d`` is a real directory owned by this user and closed to others
    (what the XDG base directory specification asks of XDG_RUNTIME_DIR: one open to others, or
    another user's, would let them replace what we keep in it)."""
    st = os.lstat(d)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise OutputFileError(
            f"{what} {_quote(d)}: not a private directory of this user's (mode "
            f"{stat.S_IMODE(st.st_mode):o}, owner uid {st.st_uid}); fix or unset it, or set "
            f"{STATE_DIR_ENV} to a directory of your own"
        )


def private_dir(d: str | Path) -> Path:
    """``d``, created 0700 if missing (its parents too); OutputFileError unless it is a real
    directory (not a link), owned by this user and closed to others."""
    d = Path(d)
    with contextlib.suppress(FileExistsError):
        os.makedirs(d, mode=0o700)
    st = os.lstat(d)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise OutputFileError(
            f"state directory {_quote(d)}: not a private directory of this user's (a link, "
            f"another owner, or open to others); remove it or set {STATE_DIR_ENV} to one"
        )
    return d


def shared_dir(d: str | Path) -> Path:
    """``d``, a directory every user may create files in but nobody may remove or replace another's
    (mode 1777, as /tmp), created so if missing; OutputFileError unless it is a real directory (not
    a link) with the sticky bit, owned by root or this user."""
    d = Path(d)
    with contextlib.suppress(FileExistsError):
        os.mkdir(d)
        os.chmod(d, 0o1777)
    st = os.lstat(d)
    sticky = stat.S_ISDIR(st.st_mode) and st.st_mode & stat.S_ISVTX
    if not sticky or st.st_uid not in (0, os.getuid()):
        raise OutputFileError(
            f"shared lock directory {_quote(d)}: not a sticky directory of root's or this user's "
            "(a link, or another user's, who could remove the locks in it)"
        )
    return d


class OutputLock:
    """An output's exclusive lock for the life of a command: one per file, whatever the path it is
    named by (a link's target, and for an existing file its inode, so two hard-linked names are
    one file). ``add`` locks a file made later by the same holder too."""

    def __init__(self, path: str | Path, what: str):
        self.what, self._fds, self._held = what, [], set()
        self.add(path)

    @staticmethod
    def keys(path: str | Path) -> list[str]:
        """What names the file: its directory entry (the real directory's device and inode, and
        the name) and, if it exists, its own device and inode."""
        final = final_path(path)
        d = os.stat(final.parent)
        keys = [f"entry-{d.st_dev}-{d.st_ino}-{final.name}"]
        with contextlib.suppress(FileNotFoundError):
            st = os.stat(final)
            if stat.S_ISREG(st.st_mode):
                keys.append(f"inode-{st.st_dev}-{st.st_ino}")
        return keys

    def add(self, path: str | Path) -> None:
        import fcntl
        import hashlib

        locks = private_dir(state_dir() / "output_locks")
        for key in self.keys(path):
            if key in self._held:  # (a second descriptor of this process would not get it)
                continue
            name = hashlib.sha256(key.encode()).hexdigest()[:24]
            fd = open_private(locks / f"{name}.lock")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                self.release()
                raise OutputFileError(
                    f"{self.what} {_quote(path)}: another conn-maint command is writing this file "
                    "now; wait for it or write elsewhere"
                ) from None
            self._fds.append(fd)
            self._held.add(key)

    def release(self) -> None:
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds, self._held = [], set()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def open_private(path: str | Path, flags: int = os.O_RDWR) -> int:
    """A descriptor of the file at ``path``, created 0600 if missing, never through a symbolic
    link (a link planted there cannot make us open, let alone truncate, another file)."""
    return os.open(path, flags | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
