"""conn-maint report: figures, pages and summary from a recording; truncated and foreign files."""

import json
import subprocess
import sys

import pytest
from oracles import write_foreign_mcap


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "sim.mcap"
    r = cli(
        "sim",
        "--duration",
        "0.5",
        "--record-every",
        "1",
        "--p-fail",
        "0.2",
        "--out",
        str(path),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    return path, json.loads(r.stdout)


def test_report_of_a_complete_recording(tmp_path, recording):
    path, sim = recording
    out = tmp_path / "rep"
    r = cli("report", str(path), "--out", str(out))
    assert r.returncode == 0, r.stderr
    for f in (
        "lambda2.png",
        "u_c.png",
        "trajectories.png",
        "spectrum.png",
        "index.html",
        "report.md",
        "summary.json",
    ):
        assert (out / f).stat().st_size > 0, f
    summ = json.loads((out / "summary.json").read_text())
    assert summ["complete"] is True
    run, ref = summ["runs"][0], sim["runs"][0]
    # recorded every step: the report's figures are the simulator's
    for key in ("min_lambda2", "estimate_final", "formation_error_final"):
        assert run[key] == pytest.approx(ref[key], abs=1e-9), key
    assert "lambda2.png" in (out / "index.html").read_text()


def test_report_of_a_truncated_recording_says_so(tmp_path):
    path = tmp_path / "long.mcap"  # several 1 MiB chunks, so that a cut falls inside the data
    assert (
        cli("sim", "--duration", "2.0", "--record-every", "1", "--out", str(path)).returncode == 0
    )
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.5)])
    r = cli("report", str(cut), "--out", str(tmp_path / "rep"))
    assert r.returncode == 0, r.stderr
    assert "was cut short" in r.stderr
    summ = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert summ["complete"] is False and 0 < summ["steps_recorded"] < summ["steps_expected"]
    assert "cut short" in (tmp_path / "rep" / "report.md").read_text()


def test_report_refuses_files_that_are_not_ours(tmp_path):
    other = write_foreign_mcap(tmp_path / "x.mcap")
    r = cli("report", str(other), "--out", str(tmp_path / "rep"))
    assert r.returncode == 2 and "not a conn_maint recording" in r.stderr
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello, not an mcap file")
    r = cli("report", str(junk), "--out", str(tmp_path / "rep2"))
    assert (
        r.returncode == 2
        and "not a conn_maint recording" in r.stderr
        and "Traceback" not in r.stderr
    )
    r = cli("report", str(tmp_path / "missing.mcap"))
    assert r.returncode == 2 and "cannot be read" in r.stderr
