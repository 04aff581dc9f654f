"""monitor: ground truth and the record. Computes the true lambda2 at every step of dt with the
core function, publishes it on monitor/lambda2 once per radio tick, publishes viz/markers, and
writes every topic of the run into one MCAP file (a ROS 2 bag: the CDR bytes as sent, each channel
with its offered QoS).

Between two radio ticks (every M = radio.period / dt steps) the robots move along the paths of
their telemetry; the monitor judges connectivity at each of those steps, from world/poses at the
tick and the paths after it, and records lambda2 at every step (log time k dt) while the run's
topics carry one message per tick.

What it records it reads as the other nodes do: composed with the world and the relay (the
default), what they send stays in the process and the monitor takes the robots' messages from the
same DDS reads as they do (``ros.bus``); alone, it subscribes to everything. Only this run's
messages, in lockstep order, go into the record: each is checked as the nodes check it (layout,
finite values, run id, the tick it must carry) and anything else is dropped and counted
(``/diagnostics``). Log times are sim time (every run topic is stamped). world/poses and /clock
carry no run id: /clock is written here, and world/poses must put every robot at the end of the
path it sent (``_accept_next_poses``).

The true lambda2 is that of the robots still in the graph: one the world declared failed
(``world/robot_status``) stands still from the tick it failed and leaves the graph from the step
given there; the monitor acknowledges each failure on monitor/progress before the world publishes
that tick. Every second of sim time the current chunk is sealed and synced to disk, so a monitor
killed mid-run leaves a file readable up to the last such second. The monitor ends itself (exit 0)
once every per-tick topic of the live robots holds one message per tick, lambda2 one per step, and
every live node has sent its last /diagnostics; it publishes monitor/progress at the tick of every
qos.PROGRESS_EVERY steps (and again as a topic far behind catches up), which the world uses as
backpressure and the supervisor as its progress line.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from .. import warmup
from ..core import graph, scenario
from ..recording import bag, cdr, health, wire
from . import frames, live_view, markers, messages, qos
from . import graph_topics as gt
from .node_base import ALONE_HELP, EXIT_FAILED, LockstepNode, help_requested, run

NEVER = np.iinfo(np.int64).max
MAX_CANDIDATES = 8  # world/poses of one tick kept until one is told apart from the others
# The record's chunks are compressed as they fill: small ones spread that work over the ticks (a
# second's 1 MB chunk compressed at once held the composed world back ~15 ms in realtime)
CHUNK_BYTES = 64 << 10
ROBOT_TOPICS = ("perception", "inbox", "packet", "telemetry")  # one per robot and tick


def _robot_step(kind: str, data, n: int, run_id: str, i: int, dt_ns: int):
    """(step, telemetry or None) of robot i's ``kind`` message, checked as its reader checks it."""
    if kind == "perception":
        return messages.parse_perception(data, n, run_id, i, dt_ns)[0], None
    if kind == "inbox":
        return messages.parse_inbox(data, n, run_id, i, dt_ns)[0], None
    if kind == "packet":
        return messages.parse_packet(data, n, run_id, i, dt_ns).seq, None
    return messages.parse_telemetry(data, n, run_id, i, dt_ns)


def _agree(candidate: np.ndarray, want: np.ndarray) -> bool:
    """Poses equal to ``want`` where it is known (NaN: any position)."""
    known = ~np.isnan(want[:, 0])
    return np.array_equal(candidate[known], want[known])


class MonitorNode(LockstepNode):
    def __init__(self, **node_kwargs):
        super().__init__("monitor", role="monitor", **node_kwargs)
        # compiled code loaded (or compiled) before ready, not mid-step
        warmup.warm_up_world(self.cfg)
        self.declare_parameter(
            "out", "run.mcap", ParameterDescriptor(description="the recording this monitor writes")
        )
        path = self.get_parameter("out").value
        self.declare_parameter(
            "foxglove_port",
            -1,
            ParameterDescriptor(
                description="serve the recorded topics over the Foxglove WebSocket protocol on "
                "this port (0: any free port; -1: no live view)",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "foxglove_host",
            "127.0.0.1",
            ParameterDescriptor(
                description="where the live view listens (0.0.0.0: every interface)",
                read_only=True,
            ),
        )
        cfg = self.cfg
        self.n = cfg.robots
        self.steps = cfg.steps
        self.sc = scenario.generate(cfg)
        self.scene = markers.Scene(self.sc, cfg)
        self.progress_k = self.progress_step = 0  # the last progress: tick judged, step sent
        self._open_record(path)
        self.last_poses_k = -self.ticks.period  # the last tick of world/poses recorded
        self.judged = 0  # the next tick whose steps get their lambda2
        self.tick_poses: dict[int, np.ndarray] = {}
        self.pose_candidates: dict[int, list] = {}  # (bytes, positions) of the next ticks
        self.tick_paths: dict[int, dict[int, np.ndarray]] = {}
        self.held: dict[int, list] = {}  # telemetry per tick, until its world/poses is in
        self.linear = cfg.ros.mode == "async"  # positions between ticks: see _steps_of
        self.forgotten = 0  # tick poses and paths below this tick are dropped (_forget)
        self.nodes = {"world", "relay"} | {f"robot_{i}" for i in range(self.n)}
        self.final_diagnostics: set[str] = set()
        self.left_graph_at = np.full(self.n, NEVER)
        self.failures: dict[int, health.Failure] = {}
        self.lambda2_pub = self.publisher(self.topic(gt.LAMBDA2))
        self.marker_pub = self.publisher(self.topic(gt.MARKERS))
        self.frames = frames.Frames(self.n, cfg.ros.trail_points, self.get_namespace())
        self.tf_pub = self.publisher(self.topic(gt.TF))
        self.trail_pubs = [self.publisher(self.topic(gt.robot(i, "trail"))) for i in range(self.n)]
        self.progress_pub = self.publisher(self.topic(gt.PROGRESS))
        self.subscribe(self.topic(gt.POSES), self._on_poses)
        self.subscribe(self.topic(gt.ROBOT_STATUS), self._on_status)
        self.subscribe(self.topic(gt.DIAGNOSTICS), self._on_diagnostics)
        for i in range(self.n):
            for kind in ROBOT_TOPICS:
                self.subscribe(self.topic(gt.robot(i, kind)), self._robot_recorder(i, kind))
        self.last_lambda2 = float("nan")
        self.closed = False
        self.mission_complete = False  # every per-step topic and final diagnostics recorded
        self.write_error = None
        self.recorded_at = None  # wall clock of the last message recorded
        self.create_timer(1.0, self._watchdog, clock=self.steady)

    # --- the record and what it must hold
    # ----------------------------------------------------------------------------

    def _open_record(self, path: str) -> None:
        """The bag with every recorded topic declared under its full name, and how many messages
        each must get."""
        cfg = self.cfg
        self.writer = bag.BagWriter(path, chunk_size=CHUNK_BYTES)
        self.writer.add_run_info(
            cfg.to_json(),
            yaml.safe_dump(cfg.to_dict(), sort_keys=False),
            source="monitor_node",
            run_id=self.run_id,
            namespace=self.get_namespace(),
        )
        every = gt.run_topics(cfg.robots) + gt.monitor_topics(cfg.robots)
        recorded = [t for t in every if t.recorded]
        self.names = {t.name: self.resolve_topic_name(t.name) for t in recorded}
        for t in recorded:
            self.writer.add_topic(
                self.names[t.name],
                t.typename,
                qos.is_reliable(t.qos),
                qos.DEPTH,
                qos.is_transient_local(t.qos),
            )
        # Completion waits for one message per tick on each (the radio's too: its writers are
        # reliable, and so is this reader, see qos.RADIO_OUT), and lambda2 at every step.
        self.expected = {self.names[t.name]: self.ticks.count() for t in recorded if t.per_tick}
        self.expected[self.names[gt.CLOCK]] = self.ticks.count()
        self.live = self._live_view({self.names[t.name]: t.typename for t in recorded})

    def _live_view(self, topics: dict[str, str]):
        """The Foxglove server, when asked for (foxglove_port >= 0)."""
        port = self.get_parameter("foxglove_port").value
        if port < 0:
            return None
        host = self.get_parameter("foxglove_host").value
        return live_view.start(topics, port, host, "monitor")
        self.expected[self.names[gt.LAMBDA2]] = self.steps + 1

    def _write(self, topic: str, data: bytes, t_ns: int, flush: bool = False) -> None:
        """Record ``data`` on ``topic`` (a name as in graph_topics) at sim time ``t_ns``."""
        self.recorded_at = time.monotonic()
        if self.live is not None:
            self.live.log(self.names[topic], data, t_ns)
        try:
            self.writer.write_raw(self.names[topic], data, t_ns)
            if flush:
                self.writer.flush(t_ns)
        except OSError as exc:
            self.write_error = exc
            self.fail(
                f"cannot write {self.writer.path}: {exc.strerror or exc}; the file keeps "
                f"{self.writer.kept_text()}; stopping the run"
            )
            return
        if self.progress_k - self.progress_step > qos.PROGRESS_EVERY:
            self._progress_caught_up()  # a topic far behind held the last progress down

    def _count(self, topic: str) -> int:
        return self.writer.counts[self.names[topic]]

    # --- what comes in
    # ----------------------------------------------------------------------------

    def _robot_recorder(self, i: int, kind: str):
        """Robot i's ``kind`` topic: checked as its reader checks it, then recorded in tick
        order; telemetry is held until world/poses of its tick is in (see _hold_telemetry)."""
        topic = gt.robot(i, kind)
        # what the world and the relay send from this process they checked as they made it
        trusted = self.bus.from_here(self.topic(topic))

        def on_message(data: bytes) -> None:
            if self.closed:
                return
            try:
                if trusted:
                    k, telemetry = cdr.stamp_ns(data) // self.dt_ns, None
                else:
                    k, telemetry = _robot_step(kind, data, self.n, self.run_id, i, self.dt_ns)
                if telemetry is not None:
                    self._hold_telemetry(i, k, data, telemetry.path[:, :2])
                    return
                messages.check_step(k, self._count(topic) * self.ticks.period)
            except messages.BadMessage as exc:
                self.reject(exc)
                return
            self._write(topic, data, k * self.dt_ns)
            self._maybe_finish()

        return on_message

    def _hold_telemetry(self, i: int, k: int, data: bytes, path: np.ndarray) -> None:
        """Telemetry of a tick not yet recorded, within reach, held until world/poses of its tick
        is recorded: then it is recorded if its path starts where the world had the robot (what
        the world checks before it moves the robot along it), one per robot and tick."""
        topic, period = gt.robot(i, "telemetry"), self.ticks.period
        if k < self._count(topic) * period:
            raise messages.BadMessage("stale", f"{topic} step {k}")
        if k % period or k > self.last_poses_k + self._reach():
            raise messages.BadMessage("future", f"{topic} step {k}")
        if len(path) != self.ticks.substeps(k) + 1:
            raise messages.BadMessage("malformed", f"{topic}: a path of {len(path)} at step {k}")
        held = self.held.setdefault(k, [])
        if len(held) >= MAX_CANDIDATES * self.n:
            raise messages.BadMessage("duplicate", f"{topic} step {k}")
        held.append((i, data, path))
        self._accept_poses()
        self._maybe_finish()

    def _reach(self) -> int:
        """How far ahead of the last recorded world/poses a message of the run can be: the world
        holds while this record is qos.BACKLOG steps behind."""
        return qos.BACKLOG + qos.PROGRESS_EVERY + 2 * self.ticks.period

    def _release_held(self, k: int) -> None:
        """Record the telemetry of tick k that agrees with world/poses there (lockstep: each
        path starts at its robot's pose; async robots dead-reckon, so any); others, of another
        run, are dropped as foreign_run, and a second one per robot as duplicate."""
        p = self.tick_poses.get(k)
        for i, data, path in self.held.pop(k, ()):
            topic = gt.robot(i, "telemetry")
            if p is None:  # its tick is judged and gone: too late to be this run's
                self.reject(messages.BadMessage("stale", f"{topic} step {k}"))
            elif self._count(topic) * self.ticks.period != k:
                self.reject(messages.BadMessage("duplicate", f"{topic} step {k}"))
            elif not (self.linear or np.array_equal(path[0], p[i])):
                self.reject(messages.BadMessage("foreign_run", f"{topic} step {k}"))
            else:
                self._write(topic, data, k * self.dt_ns)
                self.tick_paths.setdefault(k, {})[i] = path

    def _on_poses(self, data: bytes) -> None:
        """world/poses: held as a candidate of its tick until told apart (_accept_next_poses)."""
        if self.closed:
            return
        try:
            k, p = messages.raw_points(data, self.dt_ns, self.n)
            self._check_pose_candidate(k)
        except messages.BadMessage as exc:
            self.reject(exc)
            return
        self.pose_candidates.setdefault(k, []).append((data, p))
        self._accept_poses()
        self._maybe_finish()

    def _on_status(self, data: bytes) -> None:
        if self.closed:
            return
        try:
            msg = deserialize_message(data, DiagnosticArray)
            failed = health.failures_of(msg, self.n, self.run_id)
            k = messages.step_of_ns(messages.stamp_ns(msg.header.stamp), self.dt_ns)
        except (health.BadHealth, messages.BadMessage):
            self.reject(messages.BadMessage("foreign_run", "robot status"))
            return
        self._write(gt.ROBOT_STATUS, data, k * self.dt_ns)
        new = [f for i, f in failed.items() if i not in self.failures]
        for f in new:
            self.failures[f.robot] = f
            self.left_graph_at[f.robot] = f.left_graph_at_step
            self.nodes.discard(f"robot_{f.robot}")
            for kind in ROBOT_TOPICS:
                self.expected.pop(self.names[gt.robot(f.robot, kind)], None)
            self.get_logger().warn(
                f"robot_{f.robot} left the graph at step {f.left_graph_at_step}: {f.reason}"
            )
        if new:
            self._publish_progress(self.last_poses_k)  # acknowledge to the world
            self._accept_poses()

    def _on_diagnostics(self, data: bytes) -> None:
        if self.closed:
            return
        try:
            msg = deserialize_message(data, DiagnosticArray)
            node, step, _ = health.counters_of(msg, self.run_id)
            if node == "monitor":
                return  # its own: the monitor writes them as it publishes them
            k = messages.step_of_ns(messages.stamp_ns(msg.header.stamp), self.dt_ns)
            if node not in self.nodes or step != k or k > self.steps:
                raise messages.BadMessage(
                    "unknown_robot" if node not in self.nodes else "malformed", "diagnostics"
                )
        except health.BadHealth:
            self.reject(messages.BadMessage("foreign_run", "diagnostics"))
            return
        except messages.BadMessage as exc:
            self.reject(exc)
            return
        if k == self.steps:
            self.final_diagnostics.add(node)
        self._write(health.DIAGNOSTICS, data, k * self.dt_ns)
        self._maybe_finish()

    def _watchdog(self) -> None:
        """Every wait has a deadline: a record that stops growing before it is complete (a message
        lost for good, a node that went silent) is closed as incomplete, with what it lacks."""
        if self.recorded_at is None or self.closed:
            return
        waited = time.monotonic() - self.recorded_at
        limit = 2 * self.cfg.ros.step_timeout + self.cfg.radio_tick
        if waited > limit:
            self.fail(
                f"nothing recorded for {waited:.0f} s (limit 2 x ros.step_timeout + a radio "
                f"tick); still missing, per topic: {dict(list(self._short().items())[:8])}"
            )

    def _short(self) -> dict[str, int]:
        counts = self.writer.counts
        return {n: want - counts[n] for n, want in self.expected.items() if counts[n] < want}

    # --- ground truth
    # ----------------------------------------------------------------------------

    def _check_pose_candidate(self, k: int) -> None:
        """A world/poses of a tick not yet recorded, at most as far ahead as the world can be (it
        holds while this record is qos.BACKLOG steps behind), a few per tick."""
        period = self.ticks.period
        if k <= self.last_poses_k:
            raise messages.BadMessage("stale", f"world/poses step {k}")
        ahead = qos.BACKLOG + qos.PROGRESS_EVERY + period
        if k % period or k > min(self.last_poses_k + ahead, self.steps):
            raise messages.BadMessage("future", f"world/poses step {k}")
        if len(self.pose_candidates.get(k, ())) >= MAX_CANDIDATES:
            raise messages.BadMessage("duplicate", f"world/poses step {k}")

    def _accept_poses(self) -> None:
        """Record what can be recorded now: held telemetry of recorded ticks, then the next
        ticks' world/poses as far as they can be told apart; then judge."""
        while True:
            for k in sorted(k for k in self.held if k <= self.last_poses_k):
                self._release_held(k)
            if not self._accept_next_poses():
                break
        self._judge()

    def _accept_next_poses(self) -> bool:
        """Record the next tick's world/poses, which carries no run id, once told apart from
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
        del self.pose_candidates[k]
        rejected = len(candidates) - (chosen is not None)
        for _ in range(rejected):
            self.reject(messages.BadMessage("foreign_run", f"world/poses step {k}"))
        if chosen is None:
            return False
        self._write(gt.POSES, chosen[0], k * self.dt_ns)
        # /clock carries nothing but the tick's time: recording the world's would let a flood of
        # stale clocks displace one from this reader's queue and leave the record short forever
        clock = serialize_message(Clock(clock=messages.step_time(k, self.dt_ns)))
        self._write(gt.CLOCK, clock, k * self.dt_ns)
        self.last_poses_k = k
        self.tick_poses[k] = chosen[1]
        return True

    def _judge(self) -> None:
        """lambda2 at every step of each tick whose positions are all in: world/poses at the tick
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
            self._record_tick(j, self._steps_of(p, j, 1 if last else period, movers, paths))
            self._after_tick(j, p)
            self.judged = j + period
            self._forget()

    def _forget(self) -> None:
        """Drop the tick poses and paths nothing can still need: those before the last judged
        tick (the next tick's poses are checked against it) and before the oldest tick whose
        telemetry a live robot has yet to record (its path is checked against the poses of its
        tick; this node may take many messages of one topic before another's: in async nobody
        waits, and in lockstep the world runs up to qos.BACKLOG steps ahead)."""
        period = self.ticks.period
        waiting = [
            self._count(gt.robot(i, "telemetry")) * period
            for i in range(self.n)
            if self.names[gt.robot(i, "telemetry")] in self.expected
        ]
        limit = min(min(waiting, default=self.judged), self.judged - period)
        while self.forgotten < limit:
            self.tick_poses.pop(self.forgotten, None)
            self.tick_paths.pop(self.forgotten, None)
            self.forgotten += self.ticks.period

    def _steps_of(self, p: np.ndarray, j: int, steps: int, movers: list[int], paths) -> np.ndarray:
        """Positions (steps, N, 2) at each step of tick j: its poses ``p``, then each robot that
        moved along its path (a failed robot's lost path, and every robot in async: the straight
        line between its tick poses, as the world moves it)."""
        q = np.repeat(p[None], steps, axis=0)
        if steps == 1:
            return q
        fraction = (np.arange(steps) / self.ticks.period)[:, None, None]
        line = (self.tick_poses[j + steps] - p)[None] * fraction
        for i in range(self.n) if self.linear else movers:
            if i in paths and not self.linear:
                q[1:, i] = paths[i][1:steps]
            else:
                q[1:, i] = p[i] + line[1:, i]
        return q

    def _path_awaited(self, i: int, paths: dict) -> bool:
        """Robot i's path of a tick is still to come (a failed robot's may never come)."""
        return i not in paths and i not in self.failures

    def _record_tick(self, j: int, q: np.ndarray) -> None:
        """lambda2 at each step of tick j from the positions ``q (steps, N, 2)`` of the robots
        still in the graph (failures take effect at ticks, so one set for the whole tick);
        published at the tick, recorded at every step."""
        in_graph = j < self.left_graph_at
        if in_graph.sum() > 1:
            a = graph.weights(q[:, in_graph], self.cfg.radio.range, self.cfg.sigma2)
            l2 = graph.lambda2(a)
        else:
            l2 = np.zeros(len(q))
        self.last_lambda2 = float(l2[0])
        for s, value in enumerate(l2.tolist()):
            data = cdr.encode_float64(value)
            if s == 0:
                self.lambda2_pub.publish(data)
            self._write(gt.LAMBDA2, data, (j + s) * self.dt_ns)

    def _after_tick(self, k: int, p: np.ndarray) -> None:
        """Markers, diagnostics and progress at the ticks that reach their period."""
        t_ns = k * self.dt_ns
        if self.ticks.due(k, self.cfg.ros.viz_every):
            header = Header(stamp=messages.step_time(k, self.dt_ns), frame_id=messages.FRAME)
            arr = serialize_message(self.scene.markers(header, p, k < self.left_graph_at))
            self.marker_pub.publish(arr)
            self._write(gt.MARKERS, arr, t_ns)
            self._publish_frames(header, p, t_ns)
        if self.diagnostics_due(k):
            data = self.publish_diagnostics(k)
            if self.ticks.due(k, self.steps_per_second):
                # written here, flushed: a killed monitor's file reads up to here
                self._write(health.DIAGNOSTICS, data, t_ns, flush=True)
        if self.ticks.due(k, qos.PROGRESS_EVERY):
            self._publish_progress(k)

    def _publish_frames(self, header, p: np.ndarray, t_ns: int) -> None:
        """tf (map -> each robot) and each robot's trail, at the markers' cadence."""
        data = serialize_message(self.frames.tf(header, p))
        self.tf_pub.publish(data)
        self._write(gt.TF, data, t_ns)
        for i, pub in enumerate(self.trail_pubs):
            data = serialize_message(self.frames.trail(header, i))
            pub.publish(data)
            self._write(gt.robot(i, "trail"), data, t_ns)

    def _publish_progress(self, k: int) -> None:
        """Progress as the world's backpressure: tick k judged, and no further than the oldest
        tick some per-tick topic has yet to record. Judging needs only poses and paths; were the
        world held by judging alone, a sample of another topic that DDS has to resend (after this
        node was stopped, say) could fall out of its writer's history (qos.DEPTH) before it
        came, and the record would never be complete."""
        step = self._progress_step(k)
        self.progress_k, self.progress_step = k, step
        self.progress_pub.publish(
            wire.encode_progress(
                step * self.dt_ns,
                self.run_id,
                step,
                self.steps,
                self.last_lambda2,
                len(self.failures),
            )
        )

    def _progress_step(self, k: int) -> int:
        period = self.ticks.period
        lambda2 = self.names[gt.LAMBDA2]
        per_tick = [t for t in self.expected if t != lambda2]
        oldest = min((self.writer.counts[t] * period for t in per_tick), default=k + period)
        return max(min(k, oldest - period), 0)

    def _progress_caught_up(self) -> None:
        """Send the last progress again once the topics that held it far below its judged tick
        (DDS resending what this node missed while stopped) have recorded PROGRESS_EVERY more
        steps, or all of them. The world may be holding on it (qos.BACKLOG), and then no later
        tick comes whose progress would tell it: the run would wait out ros.step_timeout."""
        step = self._progress_step(self.progress_k)
        if step >= min(self.progress_step + qos.PROGRESS_EVERY, self.progress_k):
            self._publish_progress(self.progress_k)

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
        if self.live is not None:
            self.live.close()
        short = {n: (self.writer.counts[n], want) for n, want in self.expected.items()}
        short = {n: gw for n, gw in short.items() if gw[0] < gw[1]}
        if self.write_error is not None:
            self.exit_code = EXIT_FAILED
            self.writer.abandon()
            print(
                f"monitor: {self.writer.partial} cut short by a write error "
                f"({self.write_error.strerror or self.write_error}); it holds "
                f"{self.writer.kept_text()}",
                flush=True,
            )
            return
        complete = self.mission_complete and not short
        last = min(max(self.last_poses_k, 0), self.steps)
        data = serialize_message(self.diagnostics_msg(last, **self.bus.counts(self.role)))
        self._write(health.DIAGNOSTICS, data, last * self.dt_ns)
        self._close_record(complete, short)

    def _close_record(self, complete: bool, short: dict) -> None:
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
            self.exit_code = EXIT_FAILED  # the mission has no record of its own: it failed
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


MONITOR_HELP = "  out             the recording it writes (MCAP)\n" + ALONE_HELP


def main(args=None) -> int:
    if help_requested(args, __doc__, "monitor_node", MONITOR_HELP):
        return 0
    return run(MonitorNode, args)


if __name__ == "__main__":
    sys.exit(main())
