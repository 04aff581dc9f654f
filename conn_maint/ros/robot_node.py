"""robot_<i>: one robot. Holds its nu, z, w and low-pass filter state and its receiver policy's
state per link; sees only its own pose, the obstacles the world says it senses, and the inbox the
relay delivers.

Per step k, once pose(k), obstacles(k) and inbox(k) are in: its receiver policy
(``core.receivers.receive``) turns what arrived into the nu values it uses, then
``core.law.robot_law`` on its own row (the function the batch kernel calls for every robot) ->
publish cmd_vel(k), lambda2_estimate(k), u_c(k), u_c_filtered(k) -> forward-Euler update of nu, z,
w -> publish its radio packet for step k+1. Sending packet(k+1) in the same callback as cmd_vel(k)
keeps the radio off the world's critical path.
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped, Vector3Stamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .. import warmup
from ..core import channel, law, receivers, scenario
from . import messages, params, qos
from .node_base import LockstepNode, run


class RobotNode(LockstepNode):
    def __init__(self):
        super().__init__("robot")
        warmup.warm_up_robot(
            self.cfg
        )  # compiled code loaded (or compiled) before ready, not mid-step
        cfg = self.cfg
        self.i = params.declare_robot_id(self, cfg)
        sc = scenario.generate(cfg)
        self.offsets = sc.offsets  # the formation is common knowledge
        self.prm = law.LawParams.from_config(cfg)
        self.rp = receivers.ReceiverParams.from_config(cfg)
        nu, z, w = law.initial_state(cfg, sc.nu0[self.i : self.i + 1])
        self.row = law.Row(
            sc.positions[self.i : self.i + 1].copy(),
            nu,
            z,
            w,
            np.zeros((1, 2)),
            sc.offsets[self.i : self.i + 1].copy(),
        )
        self.links = np.zeros((1, cfg.robots, receivers.STATE_WIDTH))
        receivers.reset_all(self.rp, self.links)
        self.key = tuple(np.uint64(x) for x in channel.run_key(cfg.seed))
        self.noise_sd = float(np.sqrt(cfg.channel.noise_var))
        self.received = dict(lost=0, substituted=0, dropped=0)
        self.k = 0
        self.pose: dict[int, np.ndarray] = {}
        self.sensed: dict[int, np.ndarray] = {}
        self.inbox: dict[int, tuple] = {}
        self.lost_inboxes = 0
        self.pose_since = None
        self.create_timer(0.1, self._radio_deadline, clock=self.steady)
        # relative names: the supervisor starts each robot in namespace /robot_<i>
        self.packet_pub = self.expect(self.create_publisher(JointState, "packet", qos.RADIO), 2)
        self.cmd_pub = self.expect(self.create_publisher(TwistStamped, "cmd_vel", qos.CONTROL), 2)
        self.est_pub = self.expect(
            self.create_publisher(Float64, "lambda2_estimate", qos.CONTROL), 1
        )
        self.uc_pub = self.expect(self.create_publisher(Vector3Stamped, "u_c", qos.CONTROL), 1)
        self.ucf_pub = self.expect(
            self.create_publisher(Vector3Stamped, "u_c_filtered", qos.CONTROL), 1
        )
        self.create_subscription(PoseStamped, "pose", self._on_pose, qos.CONTROL, raw=True)
        self.create_subscription(PoseArray, "obstacles", self._on_obstacles, qos.CONTROL, raw=True)
        self.create_subscription(JointState, "inbox", self._on_inbox, qos.RADIO)
        if self.get_namespace() != f"/robot_{self.i}":
            raise params.ParameterError(
                f"robot_id = {self.i} runs in namespace {self.get_namespace()!r}; "
                f"expected /robot_{self.i}"
            )

    def on_start(self) -> None:
        self._send_packet()

    def _send_packet(self) -> None:
        r = self.row
        self.packet_pub.publish(
            messages.packet(self.i, self.k, self.dt_ns, r.nu[0], r.z[0], r.w[0], self.run_id)
        )

    def _current_step(self, k: int, store: dict) -> int:
        """The step of a (well-formed) message, which must be the one this robot is on and not yet
        seen."""
        messages.check_step(k, self.k)
        if k in store:
            raise messages.BadMessage("duplicate", f"step {k}")
        return k

    def _on_pose(self, data: bytes) -> None:
        try:
            k, xy = messages.raw_stamped_xy(data, 7, self.dt_ns)
            k = self._current_step(k, self.pose)
        except messages.BadMessage as exc:
            self.reject(exc)
            return
        self.pose[k] = xy
        self.pose_since = self.steady.now()
        self._try_step()

    def _on_obstacles(self, data: bytes) -> None:
        try:
            k, pts = messages.raw_points(data, self.dt_ns)
            k = self._current_step(k, self.sensed)
        except messages.BadMessage as exc:
            self.reject(exc)
            return
        self.sensed[k] = pts
        self._try_step()

    def _on_inbox(self, msg: JointState) -> None:
        try:
            senders, rows = messages.parse_inbox(msg, self.cfg.robots, self.run_id)
            k = self._current_step(messages.step_of(msg.header.stamp, self.dt_ns), self.inbox)
            seq = rows[:, 0]
            if np.any(seq > k) or np.any(seq < 0) or np.any(seq != np.floor(seq)):
                raise messages.BadMessage("malformed", "inbox seq after its stamp, or not a step")
            if np.any(senders == self.i):
                raise messages.BadMessage("malformed", "inbox lists the receiver")
        except messages.BadMessage as exc:
            self.reject(exc)
            return
        self.inbox[k] = (senders, rows)
        self._try_step()

    def _radio_deadline(self) -> None:
        """An inbox DDS lost (best effort): after ros.radio_timeout, step as a robot that heard
        nobody."""
        k = self.k
        if (
            self.pose_since is None
            or k not in self.pose
            or k not in self.sensed
            or k in self.inbox
        ):
            return
        if (self.steady.now() - self.pose_since).nanoseconds * 1e-9 > self.cfg.ros.radio_timeout:
            self.lost_inboxes += 1
            self.get_logger().warn(
                f"step {k}: inbox lost in transport; stepping without neighbours"
            )
            self.inbox[k] = (np.zeros(0, dtype=int), np.zeros((0, len(messages.INBOX_FIELDS))))
            self._try_step()

    def _try_step(self) -> None:
        k = self.k
        if k > self.cfg.steps or k not in self.pose or k not in self.sensed or k not in self.inbox:
            return
        self.pose_since = None
        self.row.p[0] = self.pose.pop(k)
        sensed = self.sensed.pop(k)
        senders, rows = self.inbox.pop(k)
        out = law.row_law(self.prm, self.row, self._apply_policy(k, senders, rows), sensed)
        dt_ns = self.dt_ns
        if self.diagnostics_due(k):
            self.publish_diagnostics(k, lost_inboxes=self.lost_inboxes, **self.received)
        self.cmd_pub.publish(messages.twist(k, dt_ns, out[[law.V_X, law.V_Y]]))
        self.est_pub.publish(messages.scalar(out[law.LAM]))
        self.uc_pub.publish(messages.vector(k, dt_ns, out[[law.UC_X, law.UC_Y]]))
        self.ucf_pub.publish(messages.vector(k, dt_ns, out[[law.UF_X, law.UF_Y]]))
        r = self.row
        law.euler_step(0, r.p, r.nu, r.z, r.w, r.uf, out[None], self.cfg.dt)
        self.k += 1
        if self.k <= self.cfg.steps:
            self._send_packet()

    def _apply_policy(self, k: int, senders: np.ndarray, rows: np.ndarray) -> law.Inbox:
        """The receiver policy on what the radio delivered; counts what was lost, substituted and
        dropped (/diagnostics)."""
        f = messages.INBOX_FIELD_INDEX
        ch = self.cfg.channel
        rx = channel.receiver_word(ch.scope == "link", self.i)
        nu = np.zeros(len(senders))
        usable = np.zeros(len(senders), np.bool_)
        for q, j in enumerate(senders):
            arrived = rows[q, f["arrived"]] > 0.5
            seq = int(rows[q, f["seq"]])  # the send step of the packet held (earlier with a delay)
            noise = (
                0.0 if arrived else channel.link_noise(*self.key, seq, int(j), rx, self.noise_sd)
            )
            nu[q], usable[q] = receivers.receive(
                self.rp, self.links, 0, int(j), arrived, rows[q, f["nu"]], noise, ch.noise_var
            )
            if not arrived:
                self.received["lost"] += 1
                self.received["substituted" if usable[q] else "dropped"] += 1
        return law.Inbox(
            p=np.ascontiguousarray(rows[:, [f["x"], f["y"]]]),
            z=np.ascontiguousarray(rows[:, [f["z1"], f["z2"]]]),
            w=np.ascontiguousarray(rows[:, [f["w1"], f["w2"]]]),
            nu_sent=np.ascontiguousarray(rows[:, f["nu_sent"]]),
            off=np.ascontiguousarray(self.offsets[senders]),
            nu=nu,
            usable=usable,
        )

    def finish(self) -> None:
        print(
            f"robot_{self.i}: stopped at step {self.k}; rejected {self.rejected_so_far()}, "
            f"{self.lost_inboxes} inboxes lost in transport",
            flush=True,
        )


def main(args=None) -> int:
    return run(RobotNode, args)


if __name__ == "__main__":
    sys.exit(main())
