"""Isolation: a rogue node inside a mission's domain, and two missions at once on one machine.

Both compare the recorded trajectory with the batch simulator's for the same scenario: any foreign
or malformed message that got into a node's computation would break the 1e-9 agreement.
"""

import json
import re
import signal

import pytest
from missions import (
    alive,
    assert_equals_batch,
    child_pids,
    read_until,
    start_mission,
    start_rogue,
)

pytestmark = pytest.mark.timeout(600)
ALL_NODES = {"world", "relay", "monitor", "robot_0", "robot_1", "robot_2"}


def test_rogue_publisher_is_dropped_counted_and_changes_nothing(tmp_path, reliability):
    proc, out = start_mission(tmp_path, "--json", robots="3", duration="3")
    lines, pids = read_until(proc, "nodes ready")
    rogue = start_rogue(lines, "3", "0.001")
    try:
        stdout, rest = proc.communicate(timeout=400)
    finally:
        rogue.send_signal(signal.SIGINT)
        rogue_out, _ = rogue.communicate(timeout=30)
    err = "".join(lines) + rest
    assert proc.returncode == 0, err[-3000:]
    assert not any(alive(p) for p in pids.values())
    sent = int(re.findall(r"rogue: sent (\d+)", rogue_out)[-1])
    s = json.loads(stdout)
    assert (
        s["complete"] and s["robot_failures"] == []
    )  # another run's "everyone failed" was not believed
    rejected = s["rejected"]  # read back from the /diagnostics recorded in the MCAP
    assert set(rejected) == ALL_NODES, rejected
    reasons = {r for per_node in rejected.values() for r in per_node}
    assert {
        "non_finite",
        "malformed",
        "unknown_robot",
        "foreign_run",
        "off_grid_stamp",
        "stale",
        "future",
    } <= reasons, reasons
    # nothing the rogue sent reached a computation or the record
    assert s["equal_to_batch"] is True
    assert_equals_batch(out, {"robots": 3, "duration": 3.0})
    total = sum(v for per_node in rejected.values() for v in per_node.values())
    reliability(
        "a rogue node in the mission's domain publishes NaN/inf, wrong lengths, unknown robot "
        "ids, "
        "another run's id, stale, future and off-grid stamps on every subscribed topic",
        "every node drops and counts them (MCAP and summary), never crashes, no non-finite value "
        "reaches the estimator or controller; inboxes only from this run's relay",
        f"rogue sent {sent} messages; {total} rejections counted by all 6 nodes under "
        f"{len(reasons)} reasons; exit 0; trajectory equal to the batch simulator (1e-9)",
    )


def test_two_missions_at_once_never_see_each_other(tmp_path, reliability):
    runs = []
    for seed in (1, 2):
        d = tmp_path / f"seed{seed}"
        d.mkdir()
        runs.append(start_mission(d, "--json", "--seed", str(seed), robots="3", duration="1"))
    results = [(proc, out, *proc.communicate(timeout=400)) for proc, out in runs]
    domains = []
    for (proc, out, stdout, err), seed in zip(results, (1, 2), strict=True):
        assert proc.returncode == 0, err[-3000:]
        assert not any(alive(p) for p in child_pids(err))
        domains.append(re.search(r"ROS_DOMAIN_ID=(\d+)", err).group(1))
        s = json.loads(stdout)
        assert s["rejected"] == {}, s["rejected"]  # not even a foreign message to drop
        # each file holds its own run, step by step
        assert_equals_batch(out, {"robots": 3, "duration": 1.0, "seed": seed})
    assert domains[0] != domains[1]
    reliability(
        "two missions started at once (automatic domain selection)",
        "neither sees the other's messages; each MCAP holds only its own run",
        f"domains {domains[0]} and {domains[1]}; no message rejected in either; each recording "
        "equals "
        "the batch simulator of its own seed (1e-9)",
    )
