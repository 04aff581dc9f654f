"""monitor: ground truth and the record. Computes the true lambda2 at every step of dt with the
core function, publishes it on /monitor/lambda2 once per radio tick, publishes /viz/markers, and
writes every topic of the run into one MCAP file (a ROS 2 bag: the CDR bytes as received, each
channel with its offered QoS).

Between two radio ticks (every M = radio.period / dt steps) the robots move along the paths they
published; the monitor judges connectivity at each of those steps, from /world/poses at the tick
and the paths after it, and records lambda2 at every step (log time k dt) while the run's topics
carry one message per tick.

Only this run's messages, in lockstep order, go into the record: each is checked as the nodes check
it (layout, finite values, run id, the tick it must carry) and anything else is dropped and counted
(``/diagnostics``). Log times are sim time: the header stamp of stamped messages, and tick index x
M dt for the per-tick unstamped ones (std_msgs/Float64).

The true lambda2 is that of the robots still in the graph: one the world declared failed
(``/world/robot_status``) stands still from the tick it failed and leaves the graph from the step
given there; the monitor acknowledges each failure on /monitor/progress before the world publishes
that tick. Every second of sim time the current chunk is sealed and synced to disk, so a monitor
killed mid-run leaves a file readable up to the last such second. The monitor ends itself (exit 0)
once every per-tick topic of the live robots holds one message per tick, lambda2 one per step, and
every live node has sent its last /diagnostics; it publishes /monitor/progress at the tick of every
qos.PROGRESS_EVERY steps, which the world uses as backpressure and the supervisor as its progress
line.
"""

from __future__ import annotations

import json
import struct
import sys

import numpy as np
import yaml
from geometry_msgs.msg import PoseArray, PoseStamped, Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from .. import warmup
from ..core import graph, scenario
from ..recording import bag, cdr, health
from . import graph_topics as gt
from . import markers, messages, qos
from .node_base import LockstepNode, run

PER_TICK = (
    "/clock",
    "/world/poses",
    "pose",
    "obstacles",
    "packet",
    "inbox",
    "path",
    "lambda2_estimate",
    "u_c",
    "u_c_filtered",
)
NEVER = np.iinfo(np.int64).max


# doubles after the header of the fixed-layout stamped types
FIXED_DOUBLES = {Vector3Stamped: 3, PoseStamped: 7}


def numbers(msg) -> list[float]:
    """Every floating-point value a deserialised run message carries (all must be finite to be
    recorded): sensor_msgs/JointState's arrays; DiagnosticArray carries none."""
    if isinstance(msg, JointState):
        return [*msg.position, *msg.velocity, *msg.effort]
    return []


class MonitorNode(LockstepNode):
    def __init__(self, **node_kwargs):
        super().__init__("monitor", **node_kwargs)
        # compiled code loaded (or compiled) before ready, not mid-step
        warmup.warm_up_world(self.cfg)
        self.declare_parameter("out", "run.mcap")
        path = self.get_parameter("out").value
        cfg = self.cfg
        self.n = cfg.robots
        self.steps = cfg.steps
        self.sc = scenario.generate(cfg)
        self.writer = bag.BagWriter(path)
        self.writer.add_run_info(
            cfg.to_json(),
            yaml.safe_dump(cfg.to_dict(), sort_keys=False),
            source="monitor_node",
            run_id=self.run_id,
        )
        self.topics = gt.run_topics(cfg.robots) + gt.MONITOR_TOPICS
        for t in self.topics:
            self.writer.add_topic(
                t.name,
                t.typename,
                qos.is_reliable(t.qos),
                qos.DEPTH,
                qos.is_transient_local(t.qos),
            )
        per_tick = [
            t for t in self.topics if t.name.rsplit("/", 1)[-1] in PER_TICK or t.name in PER_TICK
        ]
        # Completion waits for the reliable topics; best-effort (radio) ones may lose messages on
        # the way to the recorder, which is counted (record_counts in the bag's metadata), never
        # waited for.
        ticks = self.ticks.count()
        self.expected = {t.name: ticks for t in per_tick if qos.is_reliable(t.qos)}
        self.expected["/monitor/lambda2"] = self.steps + 1  # every step
        self.best_effort = {t.name: ticks for t in per_tick if not qos.is_reliable(t.qos)}
        self.last_step = {t.name: -1 for t in per_tick if not qos.is_reliable(t.qos)}
        self.last_poses_k = -1  # the last tick of /world/poses recorded
        self.judged = 0  # the next tick whose steps get their lambda2
        self.tick_poses: dict[int, np.ndarray] = {}
        self.tick_paths: dict[int, dict[int, np.ndarray]] = {}
        self.linear = cfg.ros.mode == "async"  # positions between ticks: see _between
        self.nodes = {"world", "relay"} | {f"robot_{i}" for i in range(self.n)}
        self.final_diagnostics: set[str] = set()
        self.left_graph_at = np.full(self.n, NEVER)
        self.failures: dict[int, health.Failure] = {}
        self.lambda2_pub = self.create_publisher(Float64, "/monitor/lambda2", qos.CONTROL)
        self.marker_pub = self.create_publisher(gt.MONITOR_TOPICS[1].type, gt.MARKERS, qos.CONTROL)
        self.progress_pub = self.expect(
            self.create_publisher(JointState, gt.PROGRESS, qos.CONTROL), 2
        )
        for t in gt.run_topics(cfg.robots):
            self.create_subscription(t.type, t.name, self._recorder(t), t.qos, raw=True)
        self.last_lambda2 = float("nan")
        self.closed = False
        self.mission_complete = False  # every per-step topic and final diagnostics recorded
        self.write_error = None
        self.synced_ns = 0

    # --- checking
    # ------------------------------------------------------------------------------------

    def _recorder(self, topic):
        name, kind, msg_type = topic.name, topic.name.rsplit("/", 1)[-1], topic.type
        owner = name.split("/")[1] if name.startswith("/robot_") else None
        reliable_per_tick, radio = name in self.expected, name in self.best_effort
        radio_sender = ("relay" if kind == "inbox" else owner) if radio else None

        def on_message(data: bytes) -> None:
            if self.closed:
                return
            try:
                msg, values, stamp_ns = self._read(name, msg_type, data)
                if not np.all(np.isfinite(values)):
                    raise messages.BadMessage("non_finite", name)
                period = self.ticks.period
                if stamp_ns is None:  # per-tick Float64: its place in the sequence is its tick
                    k = self.writer.counts[name] * period
                else:
                    k = messages.step_of_ns(stamp_ns, self.dt_ns)
                self._check_shape(name, kind, k, values)
                if reliable_per_tick:
                    messages.check_step(k, self.writer.counts[name] * period)
                elif radio:
                    messages.check_frame(msg.header.frame_id, radio_sender, self.run_id)
                    if k <= self.last_step[name]:
                        raise messages.BadMessage("stale", f"{name} step {k}")
                    # a packet is one tick ahead of the world, which is at most MAX_LEAD ahead of
                    # this record
                    if k > self.last_poses_k + period + qos.MAX_LEAD or k > self.steps:
                        raise messages.BadMessage("future", f"{name} step {k}")
                    self.last_step[name] = k
                elif name == health.ROBOT_STATUS:
                    self._on_status(msg)
                elif name == health.DIAGNOSTICS:
                    self._on_diagnostics(msg, k)
            except (messages.BadMessage, health.BadHealth, cdr.BadLayout, struct.error) as exc:
                self.reject(
                    exc
                    if isinstance(exc, messages.BadMessage)
                    else messages.BadMessage(
                        "foreign_run" if isinstance(exc, health.BadHealth) else "malformed"
                    )
                )
                return
            if name == health.DIAGNOSTICS and msg.status[0].name == "monitor":
                return  # the monitor writes its own counters directly
            self._write(name, data, k * self.dt_ns)
            if name == "/world/poses":
                self.last_poses_k = k
                self.tick_poses[k] = values[:, :2]
                self._judge()
            elif kind == "path":
                self.tick_paths.setdefault(k, {})[int(owner[6:])] = values[:, :2]
                self._judge()
            self._maybe_finish()

        return on_message

    def _check_shape(self, name: str, kind: str, k: int, values: np.ndarray) -> None:
        if name == "/world/poses" and values.shape != (self.n, 7):
            raise messages.BadMessage("malformed", f"{len(values)} poses, expected {self.n}")
        if kind == "path" and len(values) != self.ticks.substeps(k) + 1:
            raise messages.BadMessage(
                "malformed", f"{name}: {len(values)} poses, expected {self.ticks.substeps(k) + 1}"
            )

    @staticmethod
    def _read(name: str, msg_type, data: bytes):
        """(message or None, every float it carries, stamp in ns or None). The per-step geometry
        and Float64 topics are read straight from their bytes: building message objects for each
        was half the recorder's CPU. The rest (radio, health) is deserialised."""
        if msg_type in FIXED_DOUBLES:
            return None, cdr.stamped_doubles(data, FIXED_DOUBLES[msg_type]), cdr.stamp_ns(data)
        if msg_type is PoseArray:
            return None, cdr.pose_array(data), cdr.stamp_ns(data)
        if msg_type is Float64:
            return None, np.array([cdr.float64(data)]), None
        if msg_type is Clock:
            return None, np.zeros(0), cdr.stamp_ns(data)
        msg = deserialize_message(data, msg_type)
        return msg, np.asarray(numbers(msg), dtype=float), messages.stamp_ns(msg.header.stamp)

    def _on_status(self, msg) -> None:
        failed = health.failures_of(msg, self.n, self.run_id)
        new = [f for i, f in failed.items() if i not in self.failures]
        for f in new:
            self.failures[f.robot] = f
            self.left_graph_at[f.robot] = f.left_graph_at_step
            self.nodes.discard(f"robot_{f.robot}")
            for t in list(self.expected):
                if t.startswith(f"/robot_{f.robot}/"):
                    del self.expected[t]
            self.get_logger().warn(
                f"robot_{f.robot} left the graph at step {f.left_graph_at_step}: {f.reason}"
            )
        if new:
            self._publish_progress(self.last_poses_k)  # acknowledge to the world
            self._judge()

    def _on_diagnostics(self, msg, k: int) -> None:
        node, step, _ = health.counters_of(msg, self.run_id)
        if node not in self.nodes | {"monitor"} or step != k or k > self.steps:
            raise messages.BadMessage(
                "unknown_robot" if node not in self.nodes else "malformed", "diagnostics"
            )
        if k == self.steps:
            self.final_diagnostics.add(node)

    # --- ground truth and the record
    # -------------------------------------------------------------------

    def _write(self, topic: str, data: bytes, t_ns: int, flush: bool = False) -> None:
        try:
            self.writer.write_raw(topic, data, t_ns)
            if flush:
                self.writer.flush()
        except OSError as exc:
            self.write_error = exc
            self.fail(
                f"cannot write {self.writer.path}: {exc.strerror or exc}; the file keeps what was "
                "synced "
                f"(sim time up to t = {self.synced_ns * 1e-9:.3f} s); stopping the run"
            )
        if flush:
            self.synced_ns = t_ns

    def _judge(self) -> None:
        """lambda2 at every step of each tick whose positions are all in: /world/poses at the tick
        and at the next (the failures declared in between are then known), and in between the
        path of each robot that moved (async: the straight line the world moved it along)."""
        while True:
            j, period = self.judged, self.ticks.period
            if j > self.steps or j not in self.tick_poses:
                return
            last = j == self.steps
            movers = [i for i in range(self.n) if self.left_graph_at[i] > j + period]
            paths = self.tick_paths.get(j, {})
            if not last and (
                j + period not in self.tick_poses
                or (not self.linear and any(i not in paths for i in movers))
            ):
                return
            p = self.tick_poses.pop(j)
            self.tick_paths.pop(j, None)
            for s in range(1 if last else period):
                self._record_lambda2(j + s, self._between(p, j, s, movers, paths), s == 0)
            self._after_tick(j, p)
            self.judged = j + period

    def _between(self, p: np.ndarray, j: int, s: int, movers: list[int], paths) -> np.ndarray:
        """Positions s steps after tick j."""
        if not s:
            return p
        q = p.copy()
        if self.linear:  # async: each robot at constant velocity from tick to tick
            q += (self.tick_poses[j + self.ticks.period] - p) * (s / self.ticks.period)
            return q
        for i in movers:
            q[i] = paths[i][s]
        return q

    def _record_lambda2(self, k: int, p: np.ndarray, publish: bool) -> None:
        in_graph = k < self.left_graph_at
        l2 = (
            float(graph.lambda2(graph.weights(p[in_graph], self.cfg.radio.range, self.cfg.sigma2)))
            if in_graph.sum() > 1
            else 0.0
        )
        out = messages.scalar(l2)
        if publish:
            self.last_lambda2 = l2
            self.lambda2_pub.publish(out)
        self._write("/monitor/lambda2", serialize_message(out), k * self.dt_ns)

    def _after_tick(self, k: int, p: np.ndarray) -> None:
        """Markers, diagnostics and progress at the ticks that reach their period."""
        t_ns = k * self.dt_ns
        if self.ticks.due(k, self.cfg.ros.viz_every):
            header = Header(stamp=messages.step_time(k, self.dt_ns), frame_id=messages.FRAME)
            arr = markers.scene(header, p, self.sc, self.cfg, k < self.left_graph_at)
            self.marker_pub.publish(arr)
            self._write(gt.MARKERS, serialize_message(arr), t_ns)
        if self.diagnostics_due(k):
            msg = self.publish_diagnostics(k)
            if self.ticks.due(k, self.steps_per_second):
                # written here, flushed: a killed monitor's file reads up to here
                self._write(health.DIAGNOSTICS, serialize_message(msg), t_ns, flush=True)
        if self.ticks.due(k, qos.PROGRESS_EVERY):
            self._publish_progress(k)

    def _publish_progress(self, k: int) -> None:
        progress = gt.Progress(k, self.steps, self.last_lambda2, len(self.failures))
        self.progress_pub.publish(gt.progress_msg(progress, self.dt_ns))

    def _maybe_finish(self) -> None:
        counts = self.writer.counts
        if self.nodes <= self.final_diagnostics and all(
            counts[name] >= n for name, n in self.expected.items()
        ):
            self.mission_complete = True
            self.done()

    def finish(self) -> None:
        if self.closed:
            return
        self.closed = True
        counts = self.writer.counts
        short = {n: (counts[n], want) for n, want in self.expected.items() if counts[n] < want}
        lost = {
            n: want - counts[n]
            for n, want in self.best_effort.items()
            if counts[n] < want and int(n.split("/")[1][6:]) not in self.failures
        }
        if self.write_error is not None:
            self.writer.abandon()
            print(
                f"monitor: {self.writer.partial} cut short by a write error "
                f"({self.write_error.strerror or self.write_error}); it holds what was synced, up "
                "to "
                f"t = {self.synced_ns * 1e-9:.3f} s",
                flush=True,
            )
            return
        complete = self.mission_complete and not short
        last = min(max(self.last_poses_k, 0), self.steps)
        self._write(
            health.DIAGNOSTICS, serialize_message(self.diagnostics_msg(last)), last * self.dt_ns
        )
        self.writer.add_metadata(
            "record_counts",
            {
                "complete": str(complete).lower(),
                "expected_per_step": str(self.ticks.count()),
                "missing_reliable": json.dumps(
                    {n: want - got for n, (got, want) in short.items()}
                ),
                "lost_best_effort": json.dumps(lost),
            },
        )
        self.writer.add_metadata(
            "robot_failures",
            {"failures": json.dumps([f.__dict__ for f in self.failures.values()])},
        )
        self.writer.add_metadata("monitor_rejected", {r: str(v) for r, v in self.rejected.items()})
        try:
            where = self.writer.close(commit=complete)
        except OSError as exc:
            print(
                f"monitor: cannot finalise {self.writer.partial}: {exc.strerror or exc}",
                flush=True,
            )
            return
        if short:
            print(
                f"monitor: record incomplete (reliable topics, got/expected): {short}", flush=True
            )
        if lost:
            print(
                f"monitor: best-effort messages that never reached the recorder: {lost}",
                flush=True,
            )
        state = "" if complete else " (incomplete: the mission did not finish; kept apart)"
        print(
            f"monitor: wrote {where}{state} ({sum(self.writer.counts.values())} messages); "
            f"rejected {self.rejected_so_far()}",
            flush=True,
        )


def main(args=None) -> int:
    return run(MonitorNode, args)


if __name__ == "__main__":
    sys.exit(main())
