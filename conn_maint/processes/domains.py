"""ROS_DOMAIN_ID leases: the domain a mission uses on this machine, held for its duration.

A domain is the host's, not a user's: two users' missions in one domain would hear each other. So
each domain has lock files in one directory of the host's, ``<tmp>/conn_maint-domains`` (sticky and
open to all, like /tmp itself: nobody can remove or replace another's files there), or in
``CONN_MAINT_DOMAIN_LOCK_DIR`` (private: emulated hosts sharing one file system set theirs apart),
opened without following links and readable and writable by every user, so that anyone's lease
excludes everyone else's. Every part of the run that holds a domain holds ``<d>.lock`` shared, and
``<d>.run`` names that run, so the parts of one mission (``--part core`` and ``--part robots:..``
with one run id) share a domain on one host while another run is refused; ``<d>.core`` is held by
the run's one core part. ``<d>.guard`` serialises the taking of a lease.

A run under a namespace (``--namespace team1``) leases the domain for that namespace only
(``<d>.team1.lock`` and so on): its topics and nodes are apart from every other team's, so several
teams share a domain, each run its own lease, while two runs of one team in one domain are still
refused.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import tempfile
from pathlib import Path

from .. import files
from ..errors import ConnMaintError

LOCK_DIR_ENV = "CONN_MAINT_DOMAIN_LOCK_DIR"
DOMAIN_RANGE = range(1, 101)  # 0 is everybody's default; Fast DDS ports stay valid up to 232


class DomainError(ConnMaintError, RuntimeError):
    """No domain can be leased: in use by another run, or a second core part of this run."""


HOST_LOCK_DIR = "conn_maint-domains"  # in the temporary directory: one for every user


def lock_dir() -> Path:
    given = os.environ.get(LOCK_DIR_ENV)
    if given:
        return files.private_dir(given)
    return files.shared_dir(Path(tempfile.gettempdir()) / HOST_LOCK_DIR)


def _open(path: Path) -> int:
    """The lock file at ``path``, read-write for every user (a lease must exclude anyone's), never
    through a link."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:  # ELOOP: a link planted there; EACCES: a file another user locked down
        raise DomainError(
            f"lock file {path}: cannot be opened ({exc.strerror}); a symbolic link is never "
            "followed there, and a lock file must be open to every user"
        ) from None
    with contextlib.suppress(OSError):
        if os.fstat(fd).st_uid == os.getuid():
            os.fchmod(fd, 0o666)  # whatever the umask: another user's lease must take it too
    return fd


def _read(path: Path) -> str:
    fd = _open(path)
    try:
        return os.read(fd, 256).decode(errors="replace").strip()
    finally:
        os.close(fd)


def _write(path: Path, text: str) -> None:
    fd = _open(path)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, text.encode())
    finally:
        os.close(fd)


class DomainLease:
    """Hold a ROS_DOMAIN_ID for run ``run_id`` (``domain_id`` None: a free one at random);
    ``core``: this part steps the world, and a run has one such part."""

    def __init__(
        self,
        domain_id: int | None = None,
        run_id: str = "",
        core: bool = True,
        namespace: str = "",
    ):
        self.run_id, self.core = run_id, core
        # the lease's name within a domain: the team's namespace, a.b for /a/b
        self.slot = namespace.strip("/").replace("/", ".")
        self._fds: list[int] = []
        anywhere = random.sample(DOMAIN_RANGE, len(DOMAIN_RANGE))
        ids = [domain_id] if domain_id is not None else anywhere
        holders = {}
        for d in ids:
            holder = self._take(lock_dir(), d)
            if holder is None:
                self.domain_id = d
                return
            holders[d] = holder
        team = f" for namespace /{namespace.strip('/')}" if self.slot else ""
        if domain_id is None:
            raise DomainError(
                f"no free ROS_DOMAIN_ID in {ids[0]}..{ids[-1]}{team}: all held by runs"
            )
        raise DomainError(f"ROS_DOMAIN_ID {domain_id}{team} {holders[domain_id]}")

    def _name(self, d: int, kind: str) -> str:
        return f"{d}.{self.slot}.{kind}" if self.slot else f"{d}.{kind}"

    def _take(self, where: Path, d: int) -> str | None:
        """Lease domain d: None, or why not (in use by whom)."""
        guard = _open(where / self._name(d, "guard"))
        try:
            fcntl.flock(guard, fcntl.LOCK_EX)
            lock = _open(where / self._name(d, "lock"))
            why = self._share(where, d, lock)
            if why is None and self.core:
                why = self._hold_core(where, d)
            if why is not None:
                os.close(lock)
                self.release()
                return why
            self._fds.insert(0, lock)
            return None
        finally:
            os.close(guard)  # closing the descriptor releases the guard

    def _share(self, where: Path, d: int, lock: int) -> str | None:
        try:  # free: nobody holds it, the lease is ours to name
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            _write(where / self._name(d, "run"), self.run_id)
            fcntl.flock(lock, fcntl.LOCK_SH)  # under the guard: nobody can come in between
            return None
        except BlockingIOError:
            holder = _read(where / self._name(d, "run"))
        if holder != self.run_id or not self.run_id:
            return f"is in use on this host by another run ({holder or 'unnamed'})"
        fcntl.flock(lock, fcntl.LOCK_SH | fcntl.LOCK_NB)  # another part of our own run
        return None

    def _hold_core(self, where: Path, d: int) -> str | None:
        core = _open(where / self._name(d, "core"))
        try:
            fcntl.flock(core, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(core)
            return (
                f"already has a core part of run {self.run_id} on this host: a run has one "
                "(world, relay, monitor); start the others with --part robots:A-B"
            )
        self._fds.append(core)
        return None

    def release(self) -> None:
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)  # the flocks go with the descriptors
        self._fds = []

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
