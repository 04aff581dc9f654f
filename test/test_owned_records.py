"""A record belongs to one run: a run never overwrites or follows what is at its record's names,
two runs never write one file, a summary is only ever of the run's own record, and a mission that
is stopped still writes its summary. (Issue 32's severe cases, each checked as a user met it.)"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from missions import alive, read_until, start_mission

from conn_maint import files

pytestmark = pytest.mark.timeout(600)
CLI = [sys.executable, "-m", "conn_maint.cli.main"]


def _run(tmp_path, *args, timeout=300):
    return subprocess.run(
        [*CLI, "run", *args], capture_output=True, text=True, timeout=timeout, cwd=tmp_path
    )


@pytest.mark.parametrize("verb", ["run", "sim"])
def test_an_earlier_runs_partial_record_is_kept_and_the_run_refused(tmp_path, verb, reliability):
    out = tmp_path / "r.mcap"
    partial = files.partial_path(out)
    partial.write_bytes(b"the only record of a mission that was killed")
    extra = ["--robots", "2", "--duration", "0.05"]
    r = subprocess.run(
        [*CLI, verb, "--out", str(out), *extra], capture_output=True, text=True, cwd=tmp_path
    )
    assert r.returncode == 2 and f"{partial} exists" in r.stderr, r.stderr
    assert partial.read_bytes() == b"the only record of a mission that was killed"
    assert "started" not in r.stderr and not out.exists()
    reliability(
        f"conn-maint {verb} --out r.mcap where r.mcap.partial is an earlier run's cut record",
        "refused up front, naming the file; the file is kept as it was",
        f"exit 2: `{r.stderr.strip().splitlines()[-1][:110]}`; r.mcap.partial unchanged",
    )


def test_a_link_planted_at_the_partial_record_is_never_followed(tmp_path, reliability):
    out = tmp_path / "r.mcap"
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    files.partial_path(out).symlink_to(victim)
    r = _run(tmp_path, "--out", str(out), "--robots", "2", "--duration", "0.05")
    assert r.returncode == 2 and "exists" in r.stderr, r.stderr
    assert victim.read_text() == "precious\n"
    from conn_maint.recording import bag

    with pytest.raises(files.OutputFileError, match="a symbolic link"):  # and the writer itself
        bag.BagWriter(out)
    assert victim.read_text() == "precious\n"
    reliability(
        "a symbolic link planted at <out>.partial (fs.protected_symlinks = 0)",
        "never followed: refused up front, and the recorder makes its file exclusively "
        "(O_CREAT | O_EXCL | O_NOFOLLOW)",
        "exit 2 naming the link; the file it points to untouched; BagWriter refuses it too",
    )


def test_two_runs_on_one_record_the_second_is_refused_and_the_first_completes(
    tmp_path, reliability
):
    out, summ = tmp_path / "same.mcap", tmp_path / "same.json"
    args = ["--robots", "2", "--duration", "3", "--summary-out", str(summ)]
    first = subprocess.Popen(
        [*CLI, "run", "--out", str(out), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    lines, pids = read_until(first, "starting")
    second = _run(tmp_path, "--out", str(out), *args)
    stdout, rest = first.communicate(timeout=400)
    assert second.returncode == 2, second.stderr
    # refused by the lock on the outputs, or by the record the first is growing: either says so
    said = ("another conn-maint command is writing this file", "of one running now")
    assert any(s in second.stderr for s in said), second.stderr
    assert first.returncode == 0, ("".join(lines) + rest)[-3000:]
    assert json.loads(summ.read_text())["complete"] is True
    assert not any(alive(p) for p in pids.values())
    reliability(
        "two conn-maint run at once with the same --out and --summary-out",
        "the second is refused at once (the outputs are locked for the run's life, on the "
        "files); the first completes",
        f"second: exit 2 `{second.stderr.strip().splitlines()[-1][:100]}`; first: exit 0, "
        "complete",
    )


def test_a_summary_is_never_made_of_another_runs_record(tmp_path):
    """The record at --out is not this run's (its run id differs): no summary claims it."""
    from conn_maint.cli import run
    from conn_maint.core import config
    from conn_maint.ros.supervisor import MissionResult

    out = tmp_path / "old.mcap"
    made = _run(tmp_path, "--out", str(out), "--robots", "2", "--duration", "0.05")
    assert made.returncode == 0, made.stderr
    cfg = config.load(None, {"robots": 2, "duration": 0.05})
    s = run.mission_summary(cfg, out, MissionResult(0, run_id="run-other"))
    assert s["complete"] is False and s["record"] is None
    assert "is the record of run 'run-" in s["cause"] and "not of this run" in s["cause"]


def _chattr(path, flag) -> bool:
    return subprocess.run(["chattr", flag, str(path)], capture_output=True).returncode == 0


def test_a_record_that_cannot_be_finalised_fails_the_run_with_its_own_summary(
    tmp_path, reliability
):
    """--out a link into a directory made immutable during the mission, an older recording there:
    the monitor cannot rename its record into place; the run fails (never exit 0) and its summary
    is of its own record, not of the older one."""
    if os.getuid() != 0:
        pytest.skip("chattr +i needs root")
    d = tmp_path / "locked"
    d.mkdir()
    old = d / "r.mcap"
    made = _run(tmp_path, "--out", str(old), "--robots", "2", "--duration", "0.05", "--seed", "0")
    assert made.returncode == 0, made.stderr
    link = tmp_path / "link.mcap"
    link.symlink_to(old)
    summ = tmp_path / "s.json"
    proc = subprocess.Popen(
        [*CLI, "run", "--out", str(link), "--summary-out", str(summ), "--seed", "9"]
        + ["--robots", "2", "--duration", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        read_until(proc, "starting")
        if not _chattr(d, "+i"):
            proc.kill()
            pytest.skip("this file system has no immutable attribute")
        _, err = proc.communicate(timeout=400)
    finally:
        _chattr(d, "-i")
    assert proc.returncode not in (0, None), err[-2000:]
    s = json.loads(summ.read_text())
    assert s["complete"] is False and s["config"]["seed"] == 9
    assert s["record"] in (None, str(files.partial_path(old)))
    reliability(
        "--out a link into a directory made immutable mid-mission, an older recording there",
        "the run fails (the monitor cannot finalise: its exit says so); its summary is its own "
        "(complete: false), never the older record's",
        f"exit {proc.returncode}; summary seed 9, complete false, record {s['record']}",
    )


@pytest.mark.parametrize("twice", [False, True], ids=["once", "twice"])
def test_a_stopped_mission_still_writes_its_summary(tmp_path, twice, reliability):
    summ = tmp_path / "s.json"
    proc, out = start_mission(tmp_path, "--summary-out", str(summ), "--json", duration="60")
    lines, pids = read_until(proc, "starting")
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    if twice:
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)  # a second Ctrl-C while the nodes are being stopped
    stdout, rest = proc.communicate(timeout=120)
    assert proc.returncode == 130, ("".join(lines) + rest)[-2000:]
    assert not any(alive(p) for p in pids.values())
    s = json.loads(summ.read_text())
    assert s["complete"] is False and s["cause"] == "SIGINT received"
    assert s["record"] == str(files.partial_path(out)) and files.partial_path(out).exists()
    assert json.loads(stdout)["cause"] == "SIGINT received"  # --json too
    reliability(
        f"SIGINT {'twice' if twice else 'once'} to a mission run with --json and --summary-out",
        "a summary is still written: complete false, the cause, the partial record's name",
        f"exit 130; summary complete false, cause `{s['cause']}`, record {out.name}.partial",
    )
