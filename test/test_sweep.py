"""conn-maint sweep: grid parsing, equality with sim, resume, Dask, bad input."""

import csv
import json
import os
import subprocess
import sys

import pytest

from conn_maint.studies import sweep

pytestmark = pytest.mark.timeout(300)


def cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=280,
        cwd=cwd,
    )


def test_parse_grid():
    assert sweep.parse_grid("channel.p_fail=0:0.7:0.05")[1] == pytest.approx(
        [round(0.05 * i, 12) for i in range(15)]
    )
    assert sweep.parse_grid("robots=3:10") == ("robots", [3, 4, 5, 6, 7, 8, 9, 10])
    assert sweep.parse_grid("channel.noise_var=0,0.1,5") == ("channel.noise_var", [0, 0.1, 5])
    assert sweep.parse_grid("channel.scope=sender,link")[1] == ["sender", "link"]
    for bad in ("robots", "robots=5:3", "robots=a:b", "x=0:1:0"):
        with pytest.raises(sweep.GridError):
            sweep.parse_grid(bad)


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_sweep_rows_equal_sim_and_resume_skips_finished_cells(tmp_path):
    out = tmp_path / "s.csv"
    common = ["--seeds", "3", "--duration", "0.2", "--out", str(out), "--workers", "2"]
    r1 = cli("sweep", "--grid", "channel.p_fail=0,0.3", "--grid", "robots=3,4", *common)
    assert r1.returncode == 0, r1.stderr
    first = rows(out)
    assert len(first) == 4 * 3
    # the same cell through sim gives the same numbers
    sim = json.loads(
        cli(
            "sim",
            "--duration",
            "0.2",
            "--seeds",
            "3",
            "--p-fail",
            "0.3",
            "--robots",
            "4",
            "--json",
        ).stdout
    )
    cell = [r for r in first if r["channel.p_fail"] == "0.3" and r["robots"] == "4"]
    for r, s in zip(sorted(cell, key=lambda r: int(r["seed"])), sim["runs"], strict=True):
        assert float(r["min_lambda2"]) == pytest.approx(s["min_lambda2"], abs=1e-9)
        assert float(r["estimate_final"]) == pytest.approx(s["estimate_final"], abs=1e-9)
    # a wider grid over the same keys runs only the new cells
    r2 = cli(
        "sweep", "--grid", "channel.p_fail=0,0.3,0.6", "--grid", "robots=3,4", *common, "--summary"
    )
    assert r2.returncode == 0, r2.stderr
    assert "4 already in" in r2.stderr
    assert len(rows(out)) == 6 * 3
    assert rows(out)[:12] == first
    summary = rows(tmp_path / "s_summary.csv")
    assert len(summary) == 6 and all(int(s["runs"]) == 3 for s in summary)


def test_dask_executor_on_a_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        r = cli(
            "sweep",
            "--grid",
            "channel.p_fail=0,0.3",
            "--seeds",
            "2",
            "--duration",
            "0.1",
            "--out",
            str(tmp_path / "d.csv"),
            "--executor",
            "dask",
            "--scheduler",
            c.scheduler_address,
        )
    assert r.returncode == 0, r.stderr
    assert len(rows(tmp_path / "d.csv")) == 4


@pytest.mark.parametrize(
    "args,fragment",
    [
        (
            ["--grid", "channel.p_fail=0,1.5"],
            "grid cell {'channel.p_fail': 1.5}: channel.p_fail = 1.5: must be [0.0, 1.0]",
        ),
        (["--grid", "radio.rnage=1,2"], "radio.rnage: unknown key"),
        ([], "--grid: give at least one swept key"),
        (["--grid", "robots=3", "--executor", "dask"], "--executor dask needs --scheduler"),
    ],
)
def test_bad_sweeps_exit_2(tmp_path, args, fragment):
    r = cli("sweep", "--duration", "0.05", "--out", str(tmp_path / "x.csv"), *args)
    assert r.returncode == 2 and fragment in r.stderr, r.stderr


def test_other_columns_in_the_results_file_are_refused(tmp_path):
    out = tmp_path / "s.csv"
    assert (
        cli(
            "sweep", "--grid", "robots=3", "--seeds", "1", "--duration", "0.05", "--out", str(out)
        ).returncode
        == 0
    )
    r = cli(
        "sweep",
        "--grid",
        "channel.p_fail=0",
        "--seeds",
        "1",
        "--duration",
        "0.05",
        "--out",
        str(out),
    )
    assert r.returncode == 2 and "are not this sweep's" in r.stderr


# 16 cells of 50 runs on two workers: long enough to interrupt mid-way (of 1 s missions, the whole
# sweep took 2.5 s on a warm cache, and once ended before the interrupt reached it)
INTERRUPTED_SWEEP = (
    *("--grid", "robots=3:10", "--grid", "channel.p_fail=0,0.2", "--seeds", "50"),
    *("--duration", "5.0", "--workers", "2", "--out"),
)


def test_interrupt_loses_only_batches_in_flight(tmp_path):
    import signal
    import time

    out = tmp_path / "i.csv"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "conn_maint.cli.main",
            "sweep",
            *INTERRUPTED_SWEEP,
            str(out),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    end = time.monotonic() + 120
    while time.monotonic() < end and len(rows(out) if out.exists() else []) < 100:
        time.sleep(0.2)
    t = time.monotonic()
    proc.send_signal(signal.SIGINT)  # to the sweep only, not its workers (as `kill -INT <pid>`)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and time.monotonic() - t < 15, err
    done = rows(out)
    counts = {}
    for r in done:
        counts[r["config_hash"]] = counts.get(r["config_hash"], 0) + 1
    assert counts and set(counts.values()) == {50}  # whole cells only
    r = cli("sweep", *INTERRUPTED_SWEEP, str(out))
    assert r.returncode == 0 and f"{len(counts)} already in" in r.stderr
    assert len(rows(out)) == 16 * 50


def sweep_cli(out, *extra):
    return cli(
        "sweep",
        "--grid",
        "channel.p_fail=0,0.3",
        "--seeds",
        "3",
        "--duration",
        "0.05",
        "--out",
        str(out),
        "--workers",
        "1",
        *extra,
    )


def test_a_torn_last_line_and_a_short_cell_are_repaired_and_rerun(tmp_path, reliability):
    out = tmp_path / "s.csv"
    assert sweep_cli(out).returncode == 0
    good = out.read_text()
    lines = good.splitlines(keepends=True)
    # a crash in the middle of the second cell's block: two of its rows, the second cut mid-line
    out.write_text("".join(lines[:5]) + lines[5][:17])
    r = sweep_cli(out)
    assert r.returncode == 0, r.stderr
    assert "dropped a torn last line" in r.stderr and "1 cell(s) left short" in r.stderr
    assert sorted(out.read_text().splitlines()) == sorted(good.splitlines())
    reliability(
        "a sweep killed in the middle of writing a cell's rows (torn last line, cell short)",
        "resume repairs the file (temporary + rename) and reruns the short cell",
        "the torn line is dropped, the short cell rerun; the file equals an uninterrupted sweep's",
    )


def test_a_malformed_row_is_refused_with_its_line(tmp_path):
    out = tmp_path / "s.csv"
    assert sweep_cli(out).returncode == 0
    lines = out.read_text().splitlines(keepends=True)
    lines[2] = lines[2].replace(",False,", ",maybe,", 1)
    out.write_text("".join(lines))
    r = sweep_cli(out)
    assert r.returncode == 2 and "line 3 does not parse" in r.stderr, r.stderr


def test_a_second_writer_is_refused_while_the_first_holds_the_file(tmp_path):
    out = tmp_path / "s.csv"
    first = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "conn_maint.cli.main",
            "sweep",
            "--grid",
            "channel.p_fail=0,0.1,0.2,0.3",
            "--seeds",
            "100",
            "--duration",
            "60",  # minutes of work: it still holds the lock when the second sweep starts
            "--out",
            str(out),
            "--workers",
            "1",
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = __import__("time").monotonic() + 60
        # the header is written once the first holds the lock
        while __import__("time").monotonic() < deadline and not (
            out.exists() and out.stat().st_size
        ):
            __import__("time").sleep(0.05)
        r = sweep_cli(out)
        assert r.returncode == 2 and "another sweep is writing it" in r.stderr, r.stderr
    finally:
        first.kill()
        first.wait()


def test_cells_made_with_other_fixed_settings_are_refused(tmp_path):
    out = tmp_path / "s.csv"
    assert sweep_cli(out).returncode == 0
    r = cli(
        "sweep",
        "--grid",
        "channel.p_fail=0,0.3",
        "--seeds",
        "3",
        "--duration",
        "0.06",
        "--out",
        str(out),
    )
    assert r.returncode == 2 and "other fixed settings" in r.stderr, r.stderr


def test_a_grid_key_given_twice_is_refused(tmp_path):
    r = cli("sweep", "--grid", "robots=3", "--grid", "robots=4", "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "--grid robots: given more than once" in r.stderr


def test_diverged_runs_keep_their_rows_and_are_counted_apart(tmp_path):
    out = tmp_path / "d.csv"
    r = cli(
        "sweep",
        "--grid",
        "channel.noise_var=0,1e6",
        "--seeds",
        "2",
        "--duration",
        "0.05",
        "--out",
        str(out),
        "--summary",
    )
    assert r.returncode == 0, r.stderr
    table = {float(s["channel.noise_var"]): s for s in rows(tmp_path / "d_summary.csv")}
    assert table[1e6]["diverged"] == "2" and table[1e6]["p_disconnect"] == ""
    assert table[0.0]["diverged"] == "0" and float(table[0.0]["p_disconnect"]) == 0.0
    assert [x["connected"] for x in rows(out) if x["diverged"] == "True"] == ["", ""]


def test_a_binary_file_as_results_is_refused_and_nothing_is_left_beside_it(tmp_path, reliability):
    out = tmp_path / "s.csv"
    out.write_bytes(bytes(range(256)) * 8)
    r = sweep_cli(out)
    assert r.returncode == 2 and "not a results table" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]
    assert out.read_bytes() == bytes(range(256)) * 8
    reliability(
        "sweep --out a binary file",
        "refused with the cause, the file untouched, nothing left beside it",
        "exit 2, 'not a results table (not CSV text ...)'; no .lock beside it (locks live in "
        "the user's state directory)",
    )


@pytest.mark.parametrize("damage", ["nan", "duplicate"])
def test_a_finished_row_with_a_non_finite_metric_or_a_repeated_run_is_refused(
    tmp_path, damage, reliability
):
    out = tmp_path / "s.csv"
    assert sweep_cli(out).returncode == 0
    lines = out.read_text().splitlines(keepends=True)
    if damage == "nan":
        fields = lines[2].split(",")
        fields[-3] = "nan"  # a metric of a finished run
        lines[2] = ",".join(fields)
    else:
        lines.append(lines[2])
    out.write_text("".join(lines))
    for args in ((), ("--summary",)):
        r = sweep_cli(out, *args)
        want = "is not a finite number" if damage == "nan" else "repeats the run of seed"
        assert r.returncode == 2 and want in r.stderr, r.stderr
    from conn_maint.studies import results

    with pytest.raises(results.ResultsError, match=want):
        results.summarize(out, ["channel.p_fail"])
    reliability(
        f"a results file with a finished row {'holding nan' if damage == 'nan' else 'twice'}",
        "refused on resume and by the summary, naming the line",
        f"exit 2, '{want} ...'",
    )


def test_line_endings_converted_twice_read_the_same(tmp_path):
    out = tmp_path / "s.csv"
    assert sweep_cli(out).returncode == 0
    want = sweep.summarize(out, ["channel.p_fail"])
    out.write_bytes(out.read_bytes().replace(b"\r\n", b"\r\r\n"))
    assert sweep.summarize(out, ["channel.p_fail"]) == want
    r = sweep_cli(out)
    assert r.returncode == 0 and "2 already in" in r.stderr, r.stderr


def test_grids_beyond_the_bound_and_a_seed_grid_are_refused(tmp_path):
    big = ["--grid", "channel.p_fail=0:0.99:0.01", "--grid", "channel.noise_var=0:1:0.001"]
    r = cli("sweep", *big, "--out", str(tmp_path / "s.csv"))
    assert r.returncode == 2 and "--allow-large" in r.stderr and "100100 cells" in r.stderr
    r = cli("sweep", "--grid", "seed=0,1", "--out", str(tmp_path / "s.csv"))
    assert r.returncode == 2 and "not a grid key" in r.stderr
    assert not (tmp_path / "s.csv").exists()


def test_a_batch_past_the_memory_bound_is_refused_with_the_override(tmp_path, reliability):
    r = cli("sim", "--seeds", "400000")  # about 6 GiB of per-run state
    assert r.returncode == 2 and "GiB" in r.stderr and "--allow-large" in r.stderr, r.stderr
    reliability(
        "sim --seeds 400000 (a batch of about 7 GiB)",
        "refused up front with the memory it needs and how to override",
        f"exit 2: `{r.stderr.strip()}`",
    )


def test_a_billion_steps_are_announced_up_front_with_their_estimate(reliability):
    # the batch's memory no longer grows with the steps (the DFT's twiddles are made per chunk),
    # so 10^9 steps fit; what the user learns at once is how long they take (on one core here, so
    # that the estimate is over the announcement's 10 minutes on any machine)
    one_core = {min(os.sched_getaffinity(0))}
    proc = subprocess.Popen(
        [sys.executable, "-m", "conn_maint.cli.main", "sim", "--dt", "1e-9", "--duration", "1"],
        preexec_fn=lambda: os.sched_setaffinity(0, one_core),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = proc.stderr.readline()
    finally:
        proc.kill()
        proc.communicate(timeout=60)
    assert "5e+09 robot-steps, about" in first and "progress follows" in first, first
    from conn_maint.core import config
    from conn_maint.sim import batch

    needed = batch.memory_bytes(config.load(None, {"dt": 1e-9, "duration": 1.0}), 1)
    assert needed < 1 << 30
    reliability(
        "sim --dt 1e-9 --duration 1 (10^9 steps)",
        "announced up front with its estimate, then progress; its memory does not grow with the "
        "steps",
        f"first line: `{first.strip()}`; memory estimate {needed / 2**20:.0f} MiB",
    )


def test_two_sweeps_on_one_file_under_two_hard_linked_names_the_second_is_refused(
    tmp_path, reliability
):
    import time

    out = tmp_path / "a.csv"
    assert sweep_cli(out).returncode == 0  # the file exists, with one finished sweep
    other = tmp_path / "b.csv"
    os.link(out, other)  # one file, two names
    first = subprocess.Popen(
        [sys.executable, "-m", "conn_maint.cli.main", "sweep", "--grid"]
        + ["channel.p_fail=0.1,0.2,0.4,0.5", "--seeds", "100", "--duration", "60"]
        + ["--out", str(out), "--workers", "1"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(8)  # it holds the file's lock (and computes for minutes)
        r = sweep_cli(other)
        assert r.returncode == 2 and "another sweep is writing it" in r.stderr, r.stderr
    finally:
        first.kill()
        first.wait()
    lines = out.read_text().splitlines()
    assert len(lines) == len(set(lines))  # no row written twice
    reliability(
        "two sweeps on one results file under two hard-linked names",
        "the second is refused (the lock is on the file, not the path)",
        f"exit 2: `{r.stderr.strip().splitlines()[-1][:100]}`; no row written twice",
    )
