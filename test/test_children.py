"""Process group: output prefixed, graded shutdown (SIGINT, SIGTERM, SIGKILL), worst exit code, by
PID."""

import io
import os
import sys
import time

from conn_maint.processes.children import ProcessGroup

IGNORE_INT = (
    "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
    "print('up', flush=True); time.sleep(60)"
)
IGNORE_BOTH = (
    "import signal, time; [signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, "
    "signal.SIGTERM)]; "
    "print('up', flush=True); time.sleep(60)"
)
POLITE = (
    "import time\ntry:\n    print('up', flush=True); time.sleep(60)\n"
    "except KeyboardInterrupt:\n    print('bye')\n"
)


def wait_up(group, n):
    end = time.monotonic() + 10
    while time.monotonic() < end and sum("up" in c.lines for c in group.children) < n:
        time.sleep(0.02)


def gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_output_is_prefixed_and_exit_codes_reported():
    out = io.StringIO()
    g = ProcessGroup(out=out)
    g.start("a", [sys.executable, "-c", "print('hello')"])
    g.start("b", [sys.executable, "-c", "import sys; print('oops'); sys.exit(3)"])
    g.wait_all(10)
    g.shutdown()
    text = out.getvalue()
    assert "[a] hello" in text and "[b] oops" in text
    assert g.worst_exit() == 3
    assert [c.name for c in g.failed()] == ["b"]


def test_graded_shutdown_leaves_nothing_behind():
    g = ProcessGroup(out=io.StringIO())
    polite = g.start("polite", [sys.executable, "-c", POLITE])
    stubborn = g.start("stubborn", [sys.executable, "-c", IGNORE_INT])
    deaf = g.start("deaf", [sys.executable, "-c", IGNORE_BOTH])
    wait_up(g, 3)
    t = time.monotonic()
    g.shutdown(grace_int=1.0, grace_term=1.0)
    assert time.monotonic() - t < 8
    assert polite.returncode == 0 and "bye" in polite.lines
    assert stubborn.returncode == -15  # SIGTERM
    assert deaf.returncode == -9  # SIGKILL
    assert all(gone(c.pid) for c in g.children)
    assert g.worst_exit() == 137  # having to SIGKILL is a failure (128 + 9)
