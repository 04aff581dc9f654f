"""Loopback limit of the lockstep: a message passed around a ring of processes, one rclpy participant
each, through as many sequential hops as one lockstep step has (world -> relay -> robot -> world), with
the same QoS per hop and a packet-sized sensor_msgs/JointState.

    python -m conn_maint.ros.pingpong --index I --hops 3 --rounds 2000

Index 0 starts the ring and prints ``pingpong: <round trips/s>``; the others forward.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import qos

HOP_QOS = (qos.CONTROL, qos.RADIO, qos.CONTROL)  # poses to the relay, inbox to a robot, cmd_vel to the world


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--index", type=int, required=True)
    ap.add_argument("--hops", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2000)
    args = ap.parse_args(argv)
    i, hops = args.index, args.hops
    rclpy.init()
    node = Node(f"pingpong_{i}")
    q_out, q_in = HOP_QOS[i % len(HOP_QOS)], HOP_QOS[(i - 1) % hops % len(HOP_QOS)]
    pub = node.create_publisher(JointState, f"/pingpong/hop_{i}", q_out)
    state = {"rounds": 0, "lost": 0, "last": time.monotonic()}
    msg = JointState(name=["seq", "nu", "z1", "z2", "w1", "w2"], position=[0.0] * 6)

    def on_msg(m: JointState) -> None:
        if i == 0:
            state["rounds"] += 1
            state["last"] = time.monotonic()
            if state["rounds"] >= args.rounds:
                return
        pub.publish(m)

    node.create_subscription(JointState, f"/pingpong/hop_{(i - 1) % hops}", on_msg, q_in)
    try:
        while pub.get_subscription_count() < 1:
            rclpy.spin_once(node, timeout_sec=0.01)
        if i == 0:
            time.sleep(1.0)  # let the rest of the ring match
            t0 = time.monotonic()
            pub.publish(msg)
            while state["rounds"] < args.rounds:
                rclpy.spin_once(node, timeout_sec=0.1)
                if time.monotonic() - state["last"] > 1.0:  # a best-effort hop lost it: resend
                    state["lost"] += 1
                    state["last"] = time.monotonic()
                    pub.publish(msg)
            rate = args.rounds / (time.monotonic() - t0)
            print(f"pingpong: {rate:.1f} round trips/s ({hops} hops, {state['lost']} resent)", flush=True)
        else:
            rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
