"""One mission over three machines, emulated with Linux network namespaces: a bridge, a veth pair
into each namespace, an address of a private subnet each. The first namespace runs the core
(world, relay, monitor), the other two run robots; the parts find each other by DDS discovery
over the bridge (--network) and join by run id and domain. The mission must complete and equal
the batch simulator.

Needs root and ``ip netns`` (CI runs as root: there it must run, not skip). Every namespace, veth
and the bridge are removed afterwards, and every process is ended by PID.
"""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conn_maint.core import config
from conn_maint.processes.domains import DomainLease
from conn_maint.recording import summary
from conn_maint.sim import batch

pytestmark = pytest.mark.timeout(600)

SETS = {"robots": 3, "duration": 0.5, "radio.period": 0.01}
PARTS = ("core", "robots:0-1", "robots:2")


def _ip(*args):
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@pytest.fixture
def hosts():
    """Three namespaces on one bridge; yields their names."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("CI=true: the network-namespace test needs root and iproute2")
        pytest.skip("needs root and iproute2 (ip netns)")
    tag = f"{os.getpid() % 100000}"
    bridge, names = f"cmb{tag}", [f"cm{tag}h{h}" for h in (1, 2, 3)]
    subnet = f"10.{200 + os.getpid() % 50}.{os.getpid() // 50 % 250}"
    made = []
    try:
        _ip("link", "add", bridge, "type", "bridge")
        made.append(("link", bridge))
        _ip("link", "set", bridge, "up")
        for h, ns in enumerate(names, start=1):
            _ip("netns", "add", ns)
            made.append(("netns", ns))
            veth = f"cmv{tag}{h}"
            _ip("link", "add", veth, "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("link", "set", veth, "master", bridge, "up")
            _ip("-n", ns, "addr", "add", f"{subnet}.{h}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "route", "add", "default", "dev", "eth0")  # multicast discovery
        yield names
    finally:
        for kind, name in reversed(made):  # a namespace takes its veth end with it
            subprocess.run(["ip", kind, "del", name], capture_output=True)


def test_a_mission_over_three_hosts_equals_the_batch_simulator(tmp_path, hosts):
    lease = DomainLease()  # a domain no other test on this machine uses now
    sets = [x for k, v in SETS.items() for x in ("--set", f"{k}={v}")]
    common = ["--domain-id", str(lease.domain_id), "--run-id", f"hosts-{os.getpid()}"]
    procs = []
    try:
        for ns, part in reversed(list(zip(hosts, PARTS, strict=True))):  # robots first
            locks = tmp_path / f"locks-{ns}"  # each emulated host its own domain lock folder
            out = ["--out", str(tmp_path / "core.mcap"), "--json"] if part == "core" else []
            env = [
                "env",
                "-u",
                "ROS_AUTOMATIC_DISCOVERY_RANGE",
                f"CONN_MAINT_DOMAIN_LOCK_DIR={locks}",
            ]
            procs.append(
                subprocess.Popen(
                    ["ip", "netns", "exec", ns, *env, sys.executable, "-m", "conn_maint.cli.main"]
                    + ["run", "--part", part, "--network", *common, *sets, *out],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    cwd=tmp_path,
                )
            )
        results = [p.communicate(timeout=400) for p in procs]
    finally:
        lease.release()
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, (_, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err[-3000:]
    robots_err = results[0][1] + results[1][1]
    assert robots_err.count("the core ended run") == 2
    cfg = config.load(None, SETS)
    ref = batch.simulate(cfg, [cfg.seed], record_runs=[0], record_every=1).trace.arrays()
    ros = summary.series(tmp_path / "core.mcap", cfg.robots)
    for key in ("positions", "lambda2"):
        np.testing.assert_allclose(ros[key], ref[key][:, 0], rtol=0, atol=1e-9, err_msg=key)
    ticks = slice(None, None, cfg.radio_steps)
    np.testing.assert_allclose(ros["estimates"], ref["estimates"][ticks, 0], rtol=0, atol=1e-9)
