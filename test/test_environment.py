"""The machine a mission needs, checked before anything starts: the middleware asked for, a
loopback that carries datagrams, a private state directory; and what a participant of the domain
can still do (a forged announcement of a robot's end), said as such."""

import json
import os
import shutil
import subprocess
import sys

import pytest
from missions import read_until, start_mission

pytestmark = pytest.mark.timeout(300)
RUN = [sys.executable, "-m", "conn_maint.cli.main", "run", "--robots", "2", "--duration", "0.05"]


def test_a_middleware_that_is_not_installed_is_named_up_front(tmp_path, reliability):
    env = dict(os.environ, RMW_IMPLEMENTATION="rmw_cyclonedds_cpp")
    r = subprocess.run(
        [*RUN, "--out", str(tmp_path / "r.mcap")], env=env, capture_output=True, text=True
    )
    assert r.returncode == 2, r.stderr
    assert "RMW_IMPLEMENTATION=rmw_cyclonedds_cpp: not installed here" in r.stderr
    assert "started" not in r.stderr
    reliability(
        "RMW_IMPLEMENTATION=rmw_cyclonedds_cpp, which is not installed",
        "refused before any process starts, naming the variable and what is installed",
        f"exit 2: `{r.stderr.strip().splitlines()[-1][:110]}`",
    )


def test_a_loopback_that_is_down_is_named_as_the_cause(tmp_path, reliability):
    """In a network namespace whose loopback is down, localhost-only discovery cannot work."""
    if os.getuid() != 0 or not shutil.which("ip"):
        pytest.skip("needs root and iproute2 for a network namespace")
    ns = f"cm_lo_{os.getpid()}"
    if subprocess.run(["ip", "netns", "add", ns], capture_output=True).returncode:
        pytest.skip("network namespaces are not available here")
    try:
        r = subprocess.run(
            ["ip", "netns", "exec", ns, *RUN, "--out", str(tmp_path / "r.mcap")],
            capture_output=True,
            text=True,
            timeout=120,
        )  # a new namespace's lo is down
    finally:
        subprocess.run(["ip", "netns", "delete", ns], capture_output=True)
    assert r.returncode == 2, r.stderr
    assert "the loopback interface does not carry datagrams" in r.stderr, r.stderr
    reliability(
        "a mission in a network namespace whose loopback is down",
        "refused at once, naming the loopback as the cause (not 'not ready after 60 s')",
        f"exit 2: `{r.stderr.strip().splitlines()[-1][:110]}`",
    )


def test_a_state_directory_open_to_others_is_bad_input(tmp_path):
    shared = tmp_path / "shared_state"
    shared.mkdir()
    os.chmod(shared, 0o777)
    env = dict(os.environ, CONN_MAINT_STATE_DIR=str(shared))
    r = subprocess.run(
        [*RUN, "--out", str(tmp_path / "r.mcap")], env=env, capture_output=True, text=True
    )
    assert r.returncode == 2 and "not a private directory" in r.stderr, r.stderr


def test_a_forged_end_of_a_robot_says_that_only_sros2_could_tell(tmp_path, reliability):
    """The run id is not secret: a participant of the domain can announce a robot's end; the
    mission believes it (README), and the failure it records says where it came from."""
    import re

    proc, out = start_mission(tmp_path, "--json", "--allow-robot-failures", duration="3")
    lines, _ = read_until(proc, "starting")
    text = "".join(lines)
    domain = re.search(r"ROS_DOMAIN_ID=(\d+)", text).group(1)
    run_id = re.search(r"run id (\S+)", text).group(1)
    env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    forge = (
        "import time, rclpy\n"
        "from std_msgs.msg import String\n"
        "from conn_maint.ros import graph_topics as gt, qos\n"
        "rclpy.init(); n = rclpy.create_node('forger')\n"
        "p = n.create_publisher(String, gt.GONE, qos.LATCHED)\n"
        f"p.publish(String(data=gt.gone_data({run_id!r}, [1], 'forged')))\n"
        "time.sleep(8)\n"
    )
    forger = subprocess.Popen([sys.executable, "-c", forge], env=env)
    try:
        stdout, _ = proc.communicate(timeout=200)
    finally:
        forger.kill()
        forger.wait()
    s = json.loads(stdout)
    reason = s["robot_failures"][0]["reason"]
    assert "forged" in reason and "only SROS 2 can tell who" in reason, reason
    reliability(
        "a participant of the domain forges the announcement of a robot's end (conn_maint/gone)",
        "believed (documented: only SROS 2 access control can stop it), and said so in the "
        "failure's reason",
        f"robot_1 failed with reason `{reason[:100]}`",
    )
