"""Loopback limit of the lockstep: a message passed around a ring of processes, one rclpy
participant each, through as many sequential hops as one lockstep step has (world -> relay -> robot
-> world), with the same QoS per hop, a packet-sized sensor_msgs/JointState, and the nodes' own
machinery (endpoints without QoS-event handlers, lean_spin).

    python -m conn_maint.ros.pingpong --index I --hops 3 --rounds 2000

Index 0 starts the ring and prints ``pingpong: <round trips/s>``; the others forward.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from . import lean_spin, qos

HOP_QOS = (
    qos.CONTROL,
    qos.RADIO,
    qos.CONTROL,
)  # poses to the relay, inbox to a robot, path to the world


class Hop(lean_spin.QuietEndpoints, Node):
    pass


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--index", type=int, required=True)
    ap.add_argument("--hops", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2000)
    args = ap.parse_args(argv)
    i, hops = args.index, args.hops
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stopped = lean_spin.stop_on_signals()
    node = Hop(f"pingpong_{i}")
    q_out, q_in = HOP_QOS[i % len(HOP_QOS)], HOP_QOS[(i - 1) % hops % len(HOP_QOS)]
    pub = node.create_publisher(JointState, f"/pingpong/hop_{i}", q_out)
    state = {"rounds": 0, "lost": 0, "last": time.monotonic(), "running": False}
    msg = JointState(name=["seq", "nu", "z1", "z2", "w1", "w2"], position=[0.0] * 6)

    def on_msg(m: JointState) -> None:
        if i == 0:
            state["rounds"] += 1
            state["last"] = time.monotonic()
            if state["rounds"] >= args.rounds:
                return
        pub.publish(m)

    node.create_subscription(JointState, f"/pingpong/hop_{(i - 1) % hops}", on_msg, q_in)

    def resend_if_lost() -> None:
        if (
            state["running"] and time.monotonic() - state["last"] > 1.0
        ):  # a best-effort hop lost it
            state["lost"] += 1
            state["last"] = time.monotonic()
            pub.publish(msg)

    node.create_timer(0.25, resend_if_lost)
    try:
        lean_spin.spin(node, until=lambda: stopped() or pub.get_subscription_count() >= 1)
        if i == 0:
            time.sleep(1.0)  # let the rest of the ring match
            t0 = state["last"] = time.monotonic()
            state["running"] = True
            pub.publish(msg)
            lean_spin.spin(node, until=lambda: stopped() or state["rounds"] >= args.rounds)
            rate = args.rounds / (time.monotonic() - t0)
            print(
                f"pingpong: {rate:.1f} round trips/s ({hops} hops, {state['lost']} resent)",
                flush=True,
            )
        else:
            lean_spin.spin(node, until=stopped)
    except ExternalShutdownException:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
