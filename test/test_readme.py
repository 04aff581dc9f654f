"""The README's five-minute tour, steps 2 to 6 as written (step 1, `make run`, is CI's first
command; here a short mission stands for it), in a folder of its own whose `.venv` is this one,
on its own ROS_DOMAIN_ID with localhost discovery. Step 4 needs `make ros2` (the ``ros2``
fixture: it skips without it, except under CI=true)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from conn_maint.processes.domains import DomainLease

pytestmark = pytest.mark.timeout(900)

README = Path(__file__).resolve().parents[1] / "README.md"


def tour_commands() -> list[str]:
    """The tour's shell lines (continuations joined), without step 1."""
    text = README.read_text()
    block = re.search(r"## A five-minute tour\n\n```sh\n(.*?)```", text, re.S).group(1)
    lines = block.replace("\\\n", " ").splitlines()
    assert lines[0].startswith("make run")
    return lines[1:]


def stop_the_daemon(ros2, domain: int) -> None:
    """Step 4's `ros2 topic echo` starts the ros2cli daemon of the domain, as ros2cli does for a
    user; it outlives its parent, so the test ends it (through the daemon's own stop, which
    addresses that domain's daemon only) and checks it is gone."""
    ros2(["daemon", "stop"], domain)
    status = ros2(["daemon", "status"], domain)
    assert "not running" in status.stdout, status.stdout + status.stderr


def test_the_tour_runs_as_written(tmp_path, ros2):
    (tmp_path / ".venv").symlink_to(sys.prefix)
    (tmp_path / "out").mkdir()
    made = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--robots", "3", "--duration", "2"]
        + ["--out", "out/default.mcap"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert made.returncode == 0, made.stderr[-2000:]
    script = "set -euo pipefail\n" + "\n".join(tour_commands()) + "\n"
    with DomainLease() as lease:
        try:
            done = subprocess.run(
                ["bash", "-c", script],
                cwd=tmp_path,
                env=ros2.env(lease.domain_id),
                capture_output=True,
                text=True,
                timeout=800,
            )
        finally:
            stop_the_daemon(ros2, lease.domain_id)
    assert done.returncode == 0, (done.stdout[-2000:], done.stderr[-3000:])
    assert "stamp:" in done.stdout and "lambda2_estimate:" in done.stdout  # step 2
    assert (tmp_path / "out" / "report" / "index.html").exists()  # step 3
    assert re.search(r"^data: [-\d.e]+$", done.stdout, re.M)  # step 4: ros2 topic echo
    assert (tmp_path / "out" / "small.csv").exists()  # step 6
