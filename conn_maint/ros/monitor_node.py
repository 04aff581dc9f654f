"""monitor: ground truth and the record. Computes the true lambda2 of every /world/poses with the core
function, publishes it on /monitor/lambda2, publishes /viz/markers, and writes every topic of the run
into one MCAP file (a ROS 2 bag: the CDR bytes as received, each channel with its offered QoS).

Log times are sim time: read from the header stamp of stamped messages, and step index x dt for the
per-step unstamped ones (std_msgs/Float64). Every second of sim time the current chunk is sealed and
synced to disk, so a monitor killed mid-run leaves a file readable up to the last such second. The monitor ends itself (exit 0) once every per-step
topic holds one message per step, 0..steps; it publishes /monitor/progress every 100 steps, which the
world uses as backpressure and the supervisor as its progress line.
"""

from __future__ import annotations

import json
import struct
import sys

import yaml
from geometry_msgs.msg import PoseArray
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ..core import graph, scenario
from ..recording import bag
from . import graph_topics as gt, markers, messages, qos
from .node_base import LockstepNode, run

PER_STEP = ("/clock", "/world/poses", "pose", "obstacles", "packet", "inbox", "cmd_vel", "lambda2_estimate",
            "u_c", "u_c_filtered")


class MonitorNode(LockstepNode):
    def __init__(self):
        super().__init__("monitor")
        self.declare_parameter("out", "run.mcap")
        path = self.get_parameter("out").value
        cfg = self.cfg
        self.steps = cfg.steps
        self.sc = scenario.generate(cfg)
        self.writer = bag.BagWriter(path)
        self.writer.add_run_info(cfg.to_json(), yaml.safe_dump(cfg.to_dict(), sort_keys=False), source="monitor_node")
        self.topics = gt.run_topics(cfg.robots) + gt.MONITOR_TOPICS
        for t in self.topics:
            self.writer.add_topic(t.name, t.typename, qos.is_reliable(t.qos), qos.DEPTH)
        per_step = [t for t in self.topics if t.name.rsplit("/", 1)[-1] in PER_STEP or t.name in PER_STEP]
        # Completion waits for the reliable topics; best-effort (radio) ones may lose messages on the way to
        # the recorder, which is counted (record_counts in the bag's metadata), never waited for.
        self.expected = {t.name: self.steps + 1 for t in per_step if qos.is_reliable(t.qos)}
        self.expected["/monitor/lambda2"] = self.steps + 1
        self.best_effort = {t.name: self.steps + 1 for t in per_step if not qos.is_reliable(t.qos)}
        self.lambda2_pub = self.create_publisher(type(messages.scalar(0.0)), "/monitor/lambda2", qos.CONTROL)
        self.marker_pub = self.create_publisher(gt.MONITOR_TOPICS[1].type, gt.MARKERS, qos.CONTROL)
        self.progress_pub = self.expect(self.create_publisher(JointState, gt.PROGRESS, qos.CONTROL), 2)
        for t in gt.run_topics(cfg.robots):
            self.create_subscription(t.type, t.name, self._recorder(t), t.qos, raw=True)
        self.last_lambda2 = float("nan")
        self.flush_every = max(1, int(round(1.0 / cfg.dt)))  # steps per second of sim time
        self.closed = False

    def _recorder(self, topic):
        name, stamped = topic.name, topic.stamped
        is_poses = name == "/world/poses"

        def on_message(data: bytes) -> None:
            if self.closed:
                return
            if stamped:
                sec, nsec = struct.unpack_from("<iI", data, 4)  # after the 4-byte CDR encapsulation header
                t_ns = sec * 1_000_000_000 + nsec
            else:
                t_ns = self.writer.counts[name] * self.dt_ns
            self.writer.write_raw(name, data, t_ns)
            if is_poses:
                self._on_poses(deserialize_message(data, PoseArray), t_ns)
            self._maybe_finish()
        return on_message

    def _on_poses(self, msg: PoseArray, t_ns: int) -> None:
        p = messages.points_of(msg)
        k = t_ns // self.dt_ns
        l2 = float(graph.lambda2(graph.weights(p, self.cfg.radio.range, self.cfg.sigma2)))
        self.last_lambda2 = l2
        out = messages.scalar(l2)
        self.lambda2_pub.publish(out)
        self.writer.write_raw("/monitor/lambda2", serialize_message(out), t_ns)
        if k % self.cfg.ros.viz_every == 0 or k == self.steps:
            arr = markers.scene(msg.header, p, self.sc, self.cfg)
            self.marker_pub.publish(arr)
            self.writer.write_raw(gt.MARKERS, serialize_message(arr), t_ns)
        if k % self.flush_every == 0:
            self.writer.flush()  # a killed monitor leaves a file readable up to the last second of sim time
        if k % 100 == 0 or k == self.steps:
            prog = JointState()
            prog.header = msg.header
            prog.name = ["step", "steps", "lambda2"]
            prog.position = [float(k), float(self.steps), l2]
            self.progress_pub.publish(prog)

    def _maybe_finish(self) -> None:
        counts = self.writer.counts
        if all(counts[name] >= n for name, n in self.expected.items()):
            self.done()

    def finish(self) -> None:
        if self.closed:
            return
        self.closed = True
        counts = self.writer.counts
        short = {n: (counts[n], want) for n, want in self.expected.items() if counts[n] < want}
        lost = {n: want - counts[n] for n, want in self.best_effort.items() if counts[n] < want}
        self.writer.add_metadata("record_counts", {
            "complete": str(not short).lower(), "expected_per_step": str(self.steps + 1),
            "missing_reliable": json.dumps({n: want - got for n, (got, want) in short.items()}),
            "lost_best_effort": json.dumps(lost)})
        self.writer.close()
        if short:
            print(f"monitor: record incomplete (reliable topics, got/expected): {short}", flush=True)
        if lost:
            print(f"monitor: best-effort messages that never reached the recorder: {lost}", flush=True)
        print(f"monitor: wrote {self.writer.path} ({sum(self.writer.counts.values())} messages)", flush=True)


def main(args=None) -> int:
    return run(MonitorNode, args)


if __name__ == "__main__":
    sys.exit(main())
