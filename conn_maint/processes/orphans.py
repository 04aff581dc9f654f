"""Children that end when their parent dies, even by SIGKILL (Linux's parent-death signal).

A supervisor or a sweep killed with kill -9 runs no cleanup, so its children must not rely on it:
each child asks the kernel for SIGKILL when its parent exits (``prctl(PR_SET_PDEATHSIG)``), and
checks once that the parent it was started by is still there (it may have died before the request
was made).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal

PR_SET_PDEATHSIG = 1


def die_with_parent(expected_parent: int | None = None, sig: int = signal.SIGKILL) -> bool:
    """Ask for ``sig`` when the parent exits; False where the kernel cannot do it (not Linux).
    Exits at once if the parent is already gone (reparented to another process)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        ok = libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        ok = False
    if expected_parent is not None and os.getppid() != expected_parent:
        os._exit(1)
    return ok


PARENT_ENV = (
    "CONN_MAINT_PARENT_PID"  # set by the process that starts a child that must die with it
)


def die_with_starter() -> bool:
    """``die_with_parent`` for a process started with PARENT_ENV in its environment (a supervisor's
    node, a sweep's worker); nothing for one started by hand."""
    text = os.environ.get(PARENT_ENV, "")
    return die_with_parent(int(text)) if text.isdigit() else False
