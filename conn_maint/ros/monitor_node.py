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
(``/diagnostics``). Log times are sim time: the header stamp (every run topic is stamped).
Messages without a run id (the geometry ones and /clock) are told apart by content: /world/poses
must put every robot at the end of the path it sent (see _accept_poses).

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
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from .. import warmup
from ..core import graph, law, scenario
from ..recording import bag, cdr, health
from ..roles.robot import sense_horizon
from . import graph_topics as gt
from . import markers, messages, qos
from .node_base import LockstepNode, run

PER_TICK = (
    gt.CLOCK,
    gt.POSES,
    "pose",
    "obstacles",
    "packet",
    "inbox",
    "path",
    "telemetry",
)
NEVER = np.iinfo(np.int64).max
MAX_CANDIDATES = 8  # /world/poses of one tick kept until one is told apart from the others
# Geometry messages carry no run id: these are recorded once they agree with /world/poses.
CHECKED_BY_CONTENT = ("pose", "obstacles", "path")


def numbers(msg) -> list[float]:
    """Every floating-point value a deserialised run message carries (all must be finite to be
    recorded): sensor_msgs/JointState's arrays; DiagnosticArray carries none."""
    if isinstance(msg, JointState):
        return [*msg.position, *msg.velocity, *msg.effort]
    return []


def _agree(candidate: np.ndarray, want: np.ndarray) -> bool:
    """Poses equal to ``want`` where it is known (NaN: any position)."""
    known = ~np.isnan(want[:, 0])
    return np.array_equal(candidate[known], want[known])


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
        self._open_record(path)
        self.last_poses_k = -self.ticks.period  # the last tick of /world/poses recorded
        self.judged = 0  # the next tick whose steps get their lambda2
        self.tick_poses: dict[int, np.ndarray] = {}
        self.pose_candidates: dict[int, list] = {}  # (bytes, positions) of the next tick
        self.held: dict[int, list] = {}  # pose, obstacles, path messages per tick, see _release
        self.obstacles = np.ascontiguousarray(self.sc.obstacles, dtype=float).reshape(-1, 2)
        self._cand = np.zeros((1, max(len(self.obstacles), 1)), np.int64)
        self.sense_radius = sense_horizon(cfg)
        self.tick_paths: dict[int, dict[int, np.ndarray]] = {}
        self.linear = cfg.ros.mode == "async"  # positions between ticks: see _between
        # async robots run on their own clocks: their paths are not the world's motion
        self.checked_by_content = CHECKED_BY_CONTENT[:2] if self.linear else CHECKED_BY_CONTENT
        self.content_topics = [
            gt.robot(i, kind) for i in range(self.n) for kind in self.checked_by_content
        ]
        self.forgotten = 0  # tick poses and paths below this tick are dropped (_forget)
        self.nodes = {"world", "relay"} | {f"robot_{i}" for i in range(self.n)}
        self.final_diagnostics: set[str] = set()
        self.left_graph_at = np.full(self.n, NEVER)
        self.failures: dict[int, health.Failure] = {}
        self.lambda2_pub = self.create_publisher(Float64, gt.LAMBDA2, qos.CONTROL)
        self.marker_pub = self.create_publisher(gt.MONITOR_TOPICS[1].type, gt.MARKERS, qos.CONTROL)
        self.progress_pub = self.expect(
            self.create_publisher(JointState, gt.PROGRESS, qos.CONTROL), 2
        )
        for t in gt.run_topics(cfg.robots):
            if t.name != gt.CLOCK:  # written here, at each recorded tick (see _accept_next_poses)
                sub = self.create_subscription(t.type, t.name, self._recorder(t), t.qos, raw=True)
                self.expect(sub, 1)  # its publisher (/diagnostics: every node) has matched
        self.last_lambda2 = float("nan")
        self.closed = False
        self.mission_complete = False  # every per-step topic and final diagnostics recorded
        self.write_error = None
        self.synced_ns = 0
        self.recorded_at = None  # wall clock of the last message recorded
        self.create_timer(1.0, self._watchdog, clock=self.steady)

    # --- checking
    # ------------------------------------------------------------------------------------

    def _open_record(self, path: str) -> None:
        """The bag with every run topic declared, and how many messages each must get."""
        cfg = self.cfg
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
        # Completion waits for one message per tick on each (the radio's too: its writers are
        # reliable, and so is this reader, see qos.RADIO_OUT), and lambda2 at every step.
        self.expected = {t.name: self.ticks.count() for t in per_tick}
        self.expected[gt.LAMBDA2] = self.steps + 1

    def _recorder(self, topic):
        name, kind, msg_type = topic.name, topic.name.rsplit("/", 1)[-1], topic.type
        owner = name.split("/")[1] if name.startswith("/robot_") else None
        per_tick = name in self.expected
        # the senders of the messages that carry a run id in their frame
        radio_sender = {"inbox": "relay", "packet": owner}.get(kind)

        def on_message(data: bytes) -> None:
            if self.closed:
                return
            try:
                msg, values, stamp_ns = self._read(name, msg_type, data)
                if not np.all(np.isfinite(values)):
                    raise messages.BadMessage("non_finite", name)
                period = self.ticks.period
                k = messages.step_of_ns(stamp_ns, self.dt_ns)
                self._check_shape(name, kind, k, values)
                if radio_sender:
                    messages.check_frame(msg.header.frame_id, radio_sender, self.run_id)
                if kind == "telemetry":
                    messages.parse_telemetry(msg, owner, self.run_id)
                if name == gt.POSES:
                    self._check_pose_candidate(k)
                elif kind in self.checked_by_content:
                    self._check_held(name, k)
                elif per_tick:
                    messages.check_step(k, self.writer.counts[name] * period)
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
            if name == gt.POSES:  # written once told apart from another run's
                self.pose_candidates.setdefault(k, []).append((data, values[:, :2]))
                self._accept_poses()
                self._maybe_finish()
                return
            if kind in self.checked_by_content:  # held until /world/poses of the tick is in
                self.held.setdefault(k, []).append((name, kind, int(owner[6:]), data, values))
                self._accept_poses()
                self._maybe_finish()
                return
            self._write(name, data, k * self.dt_ns)
            self._maybe_finish()

        return on_message

    def _check_shape(self, name: str, kind: str, k: int, values: np.ndarray) -> None:
        if name == gt.POSES and values.shape != (self.n, cdr.POSE_DOUBLES):
            raise messages.BadMessage("malformed", f"{len(values)} poses, expected {self.n}")
        if kind == "path" and len(values) != self.ticks.substeps(k) + 1:
            raise messages.BadMessage(
                "malformed", f"{name}: {len(values)} poses, expected {self.ticks.substeps(k) + 1}"
            )

    @staticmethod
    def _read(name: str, msg_type, data: bytes):
        """(message or None, every float it carries, stamp in ns). The per-tick geometry topics
        are read straight from their bytes: building message objects for each was half the
        recorder's CPU. The rest (radio, telemetry, health) is deserialised."""
        if msg_type is PoseStamped:
            return None, cdr.stamped_doubles(data, cdr.POSE_DOUBLES), cdr.stamp_ns(data)
        if msg_type is PoseArray:
            return None, cdr.pose_array(data), cdr.stamp_ns(data)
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
            self._accept_poses()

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

    def _watchdog(self) -> None:
        """Every wait has a deadline: a record that stops growing before it is complete (a message
        lost for good, a node that went silent) is closed as incomplete, with what it lacks."""
        if self.recorded_at is None or self.closed:
            return
        waited = (self.steady.now() - self.recorded_at).nanoseconds * 1e-9
        limit = 2 * self.cfg.ros.step_timeout + self.cfg.radio_tick
        if waited > limit:
            counts = self.writer.counts
            short = {n: want - counts[n] for n, want in self.expected.items() if counts[n] < want}
            self.fail(
                f"nothing recorded for {waited:.0f} s (limit 2 x ros.step_timeout + a radio "
                f"tick); still missing, per topic: {dict(list(short.items())[:8])}"
            )

    def _write(self, topic: str, data: bytes, t_ns: int, flush: bool = False) -> None:
        self.recorded_at = self.steady.now()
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

    def _check_pose_candidate(self, k: int) -> None:
        """A /world/poses of a tick not yet recorded, at most as far ahead as the world can be
        (it holds while this record is qos.BACKLOG steps behind), a few per tick."""
        period = self.ticks.period
        if k <= self.last_poses_k:
            raise messages.BadMessage("stale", f"/world/poses step {k}")
        ahead = qos.BACKLOG + qos.PROGRESS_EVERY + period
        if k % period or k > min(self.last_poses_k + ahead, self.steps):
            raise messages.BadMessage("future", f"/world/poses step {k}")
        if len(self.pose_candidates.get(k, ())) >= MAX_CANDIDATES:
            raise messages.BadMessage("duplicate", f"/world/poses step {k}")

    def _check_held(self, name: str, k: int) -> None:
        """A pose, obstacles or path of a tick not yet recorded for its topic, within reach."""
        if k < self.writer.counts[name] * self.ticks.period:
            raise messages.BadMessage("stale", f"{name} step {k}")
        if k % self.ticks.period or k > self.last_poses_k + self._reach():
            raise messages.BadMessage("future", f"{name} step {k}")
        if len(self.held.get(k, ())) >= MAX_CANDIDATES * 3 * self.n:
            raise messages.BadMessage("duplicate", f"{name} step {k}")

    def _reach(self) -> int:
        """How far ahead of the last recorded /world/poses a message of the run can be: the world
        holds while this record is qos.BACKLOG steps behind."""
        return qos.BACKLOG + qos.PROGRESS_EVERY + 2 * self.ticks.period

    def _release_held(self, k: int) -> None:
        """Record the pose, obstacles and path messages of tick k that agree with /world/poses
        there (once it is recorded): robot i's pose is its entry, its obstacles those the world
        senses for it (the same function, the same inputs), its path starts there (lockstep).
        Others, of another run, are dropped as foreign_run; one per topic and tick is kept."""
        p = self.tick_poses.get(k)
        for name, kind, i, data, values in self.held.pop(k, ()):
            if p is None:  # its tick is judged and gone: too late to be this run's
                self.reject(messages.BadMessage("stale", f"{name} step {k}"))
            elif self.writer.counts[name] * self.ticks.period != k:
                self.reject(messages.BadMessage("duplicate", f"{name} step {k}"))
            elif not self._agrees(kind, p[i], values):
                self.reject(messages.BadMessage("foreign_run", f"{name} step {k}"))
            else:
                self._write(name, data, k * self.dt_ns)
                if kind == "path":
                    self.tick_paths.setdefault(k, {})[i] = values[:, :2]

    def _agrees(self, kind: str, pose: np.ndarray, values: np.ndarray) -> bool:
        if kind == "pose":
            return np.array_equal(values[:2], pose)
        if kind == "path":
            return self.linear or np.array_equal(values[0, :2], pose)
        count = law.sense_obstacles(*pose, self.obstacles, self.sense_radius, self._cand, 0)
        return np.array_equal(values[:, :2], self.obstacles[self._cand[0, :count]])

    def _accept_poses(self) -> None:
        """Record what can be recorded now: held messages of recorded ticks, then the next ticks'
        /world/poses as far as they can be told apart; then judge."""
        while True:
            for k in sorted(k for k in self.held if k <= self.last_poses_k):
                self._release_held(k)
            if not self._accept_next_poses():
                break
        self._judge()

    def _accept_next_poses(self) -> bool:
        """Record the next tick's /world/poses, which carries no run id, once told apart from
        another run's: at tick 0 the team stands where the scenario puts it, then each robot is at
        the end of the path it sent (a failed one where it stopped). Candidates that disagree are
        dropped as foreign_run; ros.mode = async moves robots at their velocity, so there the
        first is taken. A robot declared failed may have sent paths that the world got and this
        reader never will (a reliable writer's unacknowledged samples die with its process): its
        entry is then taken as the world gives it."""
        k, period = self.last_poses_k + self.ticks.period, self.ticks.period
        candidates = self.pose_candidates.get(k)
        if not candidates:
            return False
        if self.linear:
            want = None
        elif k == 0:
            want = self.sc.positions
        else:
            paths = self.tick_paths.get(k - period, {})
            movers = [i for i in range(self.n) if self.left_graph_at[i] > k]
            if any(self._path_awaited(i, paths) for i in movers):
                return False  # told apart when the paths are in
            want = self.tick_poses[k - period].copy()
            for i in movers:
                want[i] = paths[i][-1] if i in paths else np.nan
        chosen = next((c for c in candidates if want is None or _agree(c[1], want)), None)
        if chosen is None:
            for _ in candidates:
                self.reject(messages.BadMessage("foreign_run", f"/world/poses step {k}"))
            del self.pose_candidates[k]
            return False
        for _ in range(len(candidates) - 1):
            self.reject(messages.BadMessage("foreign_run", f"/world/poses step {k}"))
        del self.pose_candidates[k]
        self._write(gt.POSES, chosen[0], k * self.dt_ns)
        # /clock carries nothing but the tick's time: recording the world's would let a flood of
        # stale clocks displace one from this reader's queue and leave the record short forever
        clock = serialize_message(Clock(clock=messages.step_time(k, self.dt_ns)))
        self._write(gt.CLOCK, clock, k * self.dt_ns)
        self.last_poses_k = k
        self.tick_poses[k] = chosen[1]
        return True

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
                or (not self.linear and any(self._path_awaited(i, paths) for i in movers))
            ):
                return
            p = self.tick_poses[j]
            for s in range(1 if last else period):
                self._record_lambda2(j + s, self._between(p, j, s, movers, paths), s == 0)
            self._after_tick(j, p)
            self.judged = j + period
            self._forget()

    def _forget(self) -> None:
        """Drop the tick poses and paths nothing can still need: those before the last judged
        tick (the next tick's poses are checked against it) and before the oldest tick whose pose,
        obstacles or path a live robot's topic is still to record (this node may take many
        messages of one topic before another's: in async nobody waits, and in lockstep the world
        runs up to qos.BACKLOG steps ahead)."""
        period = self.ticks.period
        waiting = [
            self.writer.counts[t] * period for t in self.content_topics if t in self.expected
        ]
        limit = min(min(waiting, default=self.judged), self.judged - period)
        while self.forgotten < limit:
            self.tick_poses.pop(self.forgotten, None)
            self.tick_paths.pop(self.forgotten, None)
            self.forgotten += period

    def _between(self, p: np.ndarray, j: int, s: int, movers: list[int], paths) -> np.ndarray:
        """Positions s steps after tick j."""
        if not s:
            return p
        q = p.copy()
        line = (self.tick_poses[j + self.ticks.period] - p) * (s / self.ticks.period)
        if self.linear:  # async: each robot at constant velocity from tick to tick
            return q + line
        for i in movers:
            # a failed robot's lost path: the straight line between its tick poses
            q[i] = paths[i][s] if i in paths else q[i] + line[i]
        return q

    def _path_awaited(self, i: int, paths: dict) -> bool:
        """Robot i's path of a tick is still to come (a failed robot's may never come)."""
        return i not in paths and i not in self.failures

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
        self._write(gt.LAMBDA2, serialize_message(out), k * self.dt_ns)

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
        """Progress as the world's backpressure: tick k judged, and no further than the oldest
        tick some per-tick topic has yet to record. Judging needs only poses and paths; were the
        world held by judging alone, a sample of another topic that DDS has to resend (after this
        node was stopped, say) could fall out of its writer's history (qos.DEPTH) before it
        came, and the record would never be complete."""
        period = self.ticks.period
        per_tick = [t for t in self.expected if t != gt.LAMBDA2]
        oldest = min((self.writer.counts[t] * period for t in per_tick), default=k + period)
        progress = gt.Progress(
            min(k, oldest - period), self.steps, self.last_lambda2, len(self.failures)
        )
        self.progress_pub.publish(gt.progress_msg(progress, self.dt_ns, self.run_id))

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
                f"monitor: record incomplete (per-tick topics, got/expected): {short}", flush=True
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
