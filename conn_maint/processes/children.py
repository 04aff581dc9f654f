"""Start child processes, prefix their output with their names, stop them gracefully.

Each child runs in its own session (its own process group), so a Ctrl-C at the terminal reaches
only the supervisor, which then shuts the children down in order: SIGINT, SIGTERM after a grace
period, SIGKILL after another. Children are addressed by PID only. Each child also gets SIGKILL
from the kernel when the supervisor dies without shutting it down (``orphans``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from . import orphans


@dataclass
class Child:
    name: str
    argv: list[str]
    env: dict | None = None
    proc: subprocess.Popen | None = None
    lines: list[str] = field(default_factory=list)  # last lines of output, for error reports
    _reader: threading.Thread | None = None

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self.proc is None else self.proc.poll()


class ProcessGroup:
    def __init__(self, out=None, keep_lines: int = 50):
        self.children: list[Child] = []
        self.out = out or sys.stdout
        self.keep = keep_lines
        self._lock = threading.Lock()

    def start(self, name: str, argv: list[str], env: dict | None = None) -> Child:
        env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
        env[orphans.PARENT_ENV] = str(os.getpid())  # the child asks to die with us (orphans)
        child = Child(name, list(argv), env)
        child.proc = subprocess.Popen(
            argv,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            text=True,
            bufsize=1,
        )
        child._reader = threading.Thread(target=self._pump, args=(child,), daemon=True)
        child._reader.start()
        self.children.append(child)
        return child

    def _pump(self, child: Child) -> None:
        for line in child.proc.stdout:
            line = line.rstrip("\n")
            child.lines.append(line)
            del child.lines[: -self.keep]
            self.write(f"[{child.name}] {line}")

    def write(self, text: str) -> None:
        with self._lock:
            self.out.write(text + "\n")
            self.out.flush()

    def failed(self) -> list[Child]:
        """Children that have exited with a non-zero code."""
        return [c for c in self.children if c.returncode not in (None, 0)]

    def exited(self) -> list[Child]:
        return [c for c in self.children if c.returncode is not None]

    def signal_all(self, sig: int) -> None:
        for c in self.children:
            if c.alive():
                with contextlib.suppress(ProcessLookupError):  # it ended in between
                    os.kill(c.pid, sig)

    def wait_all(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        for c in self.children:
            if c.proc is None:
                continue
            try:
                c.proc.wait(max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                return False
        return True

    def shutdown(self, grace_int: float = 5.0, grace_term: float = 3.0) -> None:
        """SIGINT, then SIGTERM, then SIGKILL; returns when every child is gone."""
        for sig, grace in ((signal.SIGINT, grace_int), (signal.SIGTERM, grace_term)):
            if not any(c.alive() for c in self.children):
                break
            self.signal_all(sig)
            if self.wait_all(grace):
                break
            stuck = [f"{c.name} (pid {c.pid})" for c in self.children if c.alive()]
            self.write(
                f"supervisor: still running {grace:g} s after {signal.Signals(sig).name}: "
                f"{', '.join(stuck)}"
            )
        if any(c.alive() for c in self.children):
            self.signal_all(signal.SIGKILL)
            self.wait_all(5.0)
        for c in self.children:
            if c._reader is not None:
                c._reader.join(timeout=2.0)

    def worst_exit(self, ignore_signal_exits: bool = True, ignore: set[str] = frozenset()) -> int:
        """The worst exit code, shell style (a death by signal s is 128 + s). Ends by the SIGINT or
        SIGTERM of a graded shutdown count as clean; having to SIGKILL does not. Children named in
        ``ignore`` (whose end the caller has already accounted for) do not count."""
        return max((code for _, code in self.unclean(ignore_signal_exits, ignore)), default=0)

    def unclean(
        self, ignore_signal_exits: bool = True, ignore: set[str] = frozenset()
    ) -> list[tuple[Child, int]]:
        """(child, shell-style exit code) of each child that did not end cleanly (see
        ``worst_exit``)."""
        out = []
        for c in self.children:
            rc = c.returncode
            if c.name in ignore or rc is None or rc == 0:
                continue
            code = 128 - rc if rc < 0 else rc
            if ignore_signal_exits and code in (128 + signal.SIGINT, 128 + signal.SIGTERM):
                continue
            out.append((c, code))
        return out
