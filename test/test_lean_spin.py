"""lean_spin serves what rclpy.spin would for our nodes: here, a node's parameter services (so
``ros2 param get`` and ``ros2 param describe`` work) and its clean exit on SIGINT."""

import os
import signal
import subprocess
import sys
import time

import pytest

from conn_maint.processes.domains import DomainLease

pytestmark = pytest.mark.timeout(120)


def test_parameter_service_answers_and_sigint_ends_the_node(tmp_path):
    import rclpy
    from rcl_interfaces.srv import DescribeParameters, GetParameters
    from rclpy.node import Node

    from conn_maint.ros import dds

    lease = DomainLease()
    # the missions' transport (ros/dds.py) on both sides: with shared memory the client once saw
    # the service but never got its answer (CI); rclpy.init below reads os.environ
    saved = dict(os.environ)
    os.environ.update(dds.write_profile(tmp_path, 1, 1, localhost=True))
    env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "conn_maint.ros.world_node",
            "--ros-args",
            "-p",
            "channel.p_fail:=0.25",
            "-p",
            "ros.compose_core:=false",  # alone in its process
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        rclpy.init(domain_id=lease.domain_id)
        node = Node("param_client")
        client = node.create_client(GetParameters, "/world/get_parameters")
        assert client.wait_for_service(timeout_sec=60)
        future = client.call_async(GetParameters.Request(names=["channel.p_fail", "robots"]))
        end = time.monotonic() + 30
        while not future.done() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
        values = future.result().values
        assert values[0].double_value == 0.25 and values[1].integer_value == 5
        describe = node.create_client(DescribeParameters, "/world/describe_parameters")
        assert describe.wait_for_service(timeout_sec=30)
        future = describe.call_async(DescribeParameters.Request(names=["radio.delta"]))
        while not future.done() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
        d = future.result().descriptors[0]
        assert (
            d.read_only
            and d.additional_constraints == "(0.0, 1.0)"
            and "edge weight at the range edge" in d.description
        )
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        lease.release()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        os.environ.clear()
        os.environ.update(saved)
    assert proc.returncode == 0, out  # Ctrl-C is a clean exit


def test_an_untested_rclpy_is_served_by_the_stock_executor(monkeypatch, capsys):
    import rclpy
    from rclpy.node import Node

    from conn_maint.ros import lean_spin

    monkeypatch.setattr(lean_spin, "TESTED_RCLPY", ())
    monkeypatch.setattr(lean_spin, "_warned", [])
    lease = DomainLease()
    rclpy.init(domain_id=lease.domain_id)
    try:
        node = Node("stock_spin_probe")
        ticks = []
        node.create_timer(0.01, lambda: ticks.append(1))
        lean_spin.spin([node], until=lambda: len(ticks) >= 3)
        assert len(ticks) >= 3
        assert "using rclpy's SingleThreadedExecutor" in capsys.readouterr().err
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        lease.release()
