"""SIGTERM at random moments while a node takes messages, as the supervisor spins: how each signal
came out. ``python test/signal_probe.py gate|raise TRIALS`` prints one JSON line.

``gate``: the supervisor's handler (``supervisor._InterruptGate``); ``raise``: a handler that
raises at once, as the supervisor's did before it. The node publishes to itself between spins so
that rclpy is converting a message when many of the signals land. The signals come from another
process, as a user's do: a thread of this one starved for the GIL behind the publish-and-spin loop
(a trial's 20 ms grew to seconds, and the run ended at the watchdog in ``publish``). Run in the
domain and transport the caller sets (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, a Fast DDS
profile)."""

import faulthandler
import json
import os
import random
import signal
import sys
import time

TRIAL_S = 5.0  # a trial whose signal has not come out by then is counted, not waited for
NOT_SEEN = f"no signal within {TRIAL_S:g} s"


def publish_and_spin(rclpy, node, pub, msg) -> None:
    for _ in range(5):
        pub.publish(msg)
    rclpy.spin_once(node, timeout_sec=0.05)


def start_sender(target: int) -> tuple[int, int]:
    """A child process that sends ``target`` one SIGTERM, 0-20 ms after each byte it reads from the
    pipe, and ends when the pipe closes; returns (the pipe's write end, the child's pid). Forked
    before rclpy starts any thread."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child never returns into the caller's code, whatever happens here
        try:
            os.close(write_end)
            while os.read(read_end, 1):
                time.sleep(random.uniform(0.0, 0.02))
                os.kill(target, signal.SIGTERM)
        finally:  # (the probe gone: the pipe closes, or the kill finds no process)
            os._exit(0)
    os.close(read_end)
    return write_end, pid


def main() -> None:
    mode, trials = sys.argv[1], int(sys.argv[2])
    sender, sender_pid = start_sender(os.getpid())
    # a hang (a signal that never comes out) shows where it waits, on stderr
    faulthandler.dump_traceback_later(float(os.environ.get("PROBE_WATCHDOG_S", "120")), exit=True)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from conn_maint.ros import supervisor

    gate = supervisor._InterruptGate()

    def raise_now(signum, _frame):
        raise supervisor._Interrupted(signum)

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node("signal_probe")
    pub = node.create_publisher(DiagnosticArray, "probe", 100)
    node.create_subscription(DiagnosticArray, "probe", lambda _m: None, 100)
    # nested messages: their conversion to Python runs Python code (every field's setter), where
    # a handler can run; the supervisor takes diagnostics like these
    values = [KeyValue(key=f"k{i}", value=str(i)) for i in range(10)]
    msg = DiagnosticArray(status=[DiagnosticStatus(name="s", values=values)] * 20)
    signal.signal(signal.SIGTERM, gate if mode == "gate" else raise_now)
    seen: dict[str, int] = {}
    for _ in range(trials):
        try:  # the signal can come before write() returns
            os.write(sender, b"x")
            deadline = time.monotonic() + TRIAL_S
            while time.monotonic() < deadline:
                if mode == "gate":  # as the supervisor calls rclpy: every call in the gate
                    with gate.rclpy_call():
                        publish_and_spin(rclpy, node, pub, msg)
                else:
                    publish_and_spin(rclpy, node, pub, msg)
            seen[NOT_SEEN] = seen.get(NOT_SEEN, 0) + 1  # (a late one ends a later trial)
        except supervisor._Interrupted:
            seen["interrupted"] = seen.get("interrupted", 0) + 1
        except Exception as exc:  # what the supervisor used to die of
            key = f"{type(exc).__name__}: {str(exc)[:60]}"
            seen[key] = seen.get(key, 0) + 1
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a late one must not end the report
    os.close(sender)
    os.waitpid(sender_pid, 0)
    print(json.dumps(seen))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
