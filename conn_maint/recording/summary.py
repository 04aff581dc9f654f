"""The ``sim --json`` summary computed from a recording (the monitor's MCAP or ``sim --out``).

Same definitions as the batch simulator: connected = true lambda2 > 1e-9 at every recorded step;
estimate_final = mean of the robots' estimates at the last recorded step; hf_power_ratio from the
raw u^c of every recorded tick but the last (the last step's command is never applied). The
monitor records lambda2 at every step of dt and the robots' telemetry (conn_maint_interfaces/
Telemetry, with each robot's path to the next tick) once per radio tick (every radio.period), so
connectivity is judged at every step and the telemetry figures (HF share, estimate spread) are
those of the tick samples. A recording of ``sim --out`` is decimated
(``--record-every``): its figures are those of the recorded samples.

A robot the world declared failed has NaN estimates and u^c from the tick it stopped; the figures
at the end (estimate, formation error) are over the robots still in the graph, the HF share over
those that never failed. ``robot_failures`` lists who left when, ``rejected`` each node's dropped
messages, ``realtime`` the world's late ticks in ``ros.mode = realtime``.
"""

from __future__ import annotations

import struct

import numpy as np
from rosbags.serde import SerdeError

from ..core import config, metrics, scenario
from . import bag, cdr, health, topics, wire

REJECTED = "rejected_"  # the prefix of a node's rejection counters in /diagnostics
# what decoding a message that is not laid out as ours raises (its bytes, or its type, differ)
DECODE_ERRORS = (
    SerdeError,
    KeyError,
    ValueError,
    IndexError,
    AttributeError,
    TypeError,
    struct.error,
    cdr.BadLayout,
    health.BadHealth,
)


def series(
    path,
    n_robots: int,
    status: bag.BagStatus | None = None,
    linear: bool = False,
    namespace: str = topics.ROOT,
) -> dict:
    """Arrays: t (T,) the steps lambda2 was recorded at, lambda2 (T,), positions (T, N, 2) at those
    steps (from world/poses at the ticks and the robots' paths between, in their telemetry;
    ``linear``: straight between ticks, as the world moves robots in ros.mode = async); t_tick (K,)
    the ticks, estimates (K, N), u_c and u_c_filtered (K, N, 2) from each robot's telemetry.
    Truncated files give what was recorded before the cut (see ``status``)."""
    scan = _Scan(n_robots, namespace)
    scan.read(path, status)
    alive = [v for i, v in enumerate(scan.per_robot) if i not in scan.failures]
    ticks = min([len(scan.tick_times), *map(len, alive)])
    if ticks == 0 or not scan.lambda_t:
        raise ValueError(f"{path}: no complete step recorded")
    tick_t = np.asarray(scan.tick_times[:ticks])
    tick_p = np.asarray(scan.tick_poses[:ticks])
    # the steps of the ticks recorded whole: up to the next tick's
    end = tick_t[-1] + (tick_t[1] - tick_t[0] if ticks > 1 else 0)
    t = np.asarray([x for x in scan.lambda_t if x <= tick_t[-1] or x < end])
    values = np.full((ticks, n_robots, TELEMETRY_VALUES), np.nan)
    for i, rows in enumerate(scan.per_robot):  # a failed robot has nothing from its failure on
        if rows:
            values[: min(len(rows), ticks), i] = np.stack(rows[:ticks])
    return dict(
        t=t * 1e-9,
        positions=_positions_between(t, tick_t, tick_p, {} if linear else scan.paths, linear),
        lambda2=np.asarray(scan.lambda_v[: len(t)]),
        t_tick=tick_t * 1e-9,
        estimates=values[:, :, 0],
        u_c=values[:, :, 1:3],
        u_c_filtered=values[:, :, 3:5],
        counts={
            scan.poses: len(scan.tick_times),
            **{t: len(scan.per_robot[i]) for t, i in scan.telemetry.items()},
        },
        failures=scan.failures,
        counters=scan.counters,
    )


TELEMETRY_VALUES = 5  # the estimate, u^c (x, y) and filtered u^c (x, y) of a robot at a tick


class OldRecording(ValueError):
    """A recording made before the mission's own message types (conn_maint_interfaces)."""


class _Scan:
    """What ``series`` collects from one pass over a recording, topic by topic."""

    def __init__(self, n_robots: int, namespace: str):
        self.n = n_robots
        q = lambda name: topics.qualify(name, namespace)  # noqa: E731
        self.poses, self.lambda2 = q(topics.POSES), q(topics.LAMBDA2)
        self.status, self.diagnostics = q(health.ROBOT_STATUS), health.DIAGNOSTICS
        self.telemetry = {q(topics.robot_topic(i, "telemetry")): i for i in range(n_robots)}
        self.per_robot: list[list] = [[] for _ in range(n_robots)]
        self.tick_times, self.tick_poses, self.lambda_t, self.lambda_v = [], [], [], []
        self.paths: dict[tuple[int, int], np.ndarray] = {}
        self.failures: dict[int, health.Failure] = {}
        self.counters: dict[str, dict[str, int]] = {}

    def read(self, path, status) -> None:
        want = [self.poses, self.lambda2, self.status, self.diagnostics, *self.telemetry]
        for schema, topic, t_ns, raw in bag.scan_messages(path, topics=want, status=status):
            if topic in self.telemetry and schema != topics.TELEMETRY:
                raise OldRecording(
                    f"{path}: {topic} holds {schema or 'untyped'} messages, not "
                    f"{topics.TELEMETRY}: a recording made before the mission's own message "
                    "types (conn_maint 0.1 before the conn_maint_interfaces package); this "
                    "version cannot read it"
                )
            try:
                if topic in self.telemetry:  # the bulk: read straight from CDR
                    self._telemetry(self.telemetry[topic], t_ns, wire.decode_telemetry(raw))
                elif topic == self.poses:
                    self.tick_poses.append(cdr.pose_array(raw)[:, :2])
                    self.tick_times.append(t_ns)
                else:
                    self._take(topic, t_ns, bag.TYPESTORE.deserialize_cdr(raw, schema))
            except DECODE_ERRORS as exc:
                raise ValueError(
                    f"{path}: a message on {topic} (t = {t_ns * 1e-9:.4f} s, type {schema!r}) "
                    f"is not laid out as conn_maint records it ({type(exc).__name__}); a "
                    "recording made by another tool, or damaged"
                ) from None

    def _telemetry(self, i: int, t_ns: int, m: wire.Telemetry) -> None:
        self.per_robot[i].append(
            np.array([m.lambda2_estimate, *m.u_c[:2], *m.u_c_filtered[:2]], dtype=float)
        )
        self.paths[(t_ns, i)] = m.path[:, :2]

    def _take(self, topic: str, t_ns: int, msg) -> None:
        if topic == self.status:
            self.failures.update(health.failures_of(msg, self.n, None))
        elif topic == self.diagnostics:
            node, _, values = health.counters_of(msg, None)
            self.counters[node] = values
        elif topic == self.lambda2:
            self.lambda_t.append(t_ns)
            self.lambda_v.append(msg.data)


def _positions_between(t, tick_t, tick_p, paths, linear=False) -> np.ndarray:
    """Positions at the steps ``t`` (ns): the tick's /world/poses, then each robot's path
    (``paths[(tick ns, robot)]``: its pose at the tick, then its position after each step); a
    robot without one stood still."""
    out = np.empty((len(t), tick_p.shape[1], 2))
    j, since = -1, 0
    for q, x in enumerate(t):
        if j + 1 < len(tick_t) and x >= tick_t[j + 1]:
            j, since = j + 1, 0
        out[q] = tick_p[j]
        if since and linear and j + 1 < len(tick_t):
            out[q] += (tick_p[j + 1] - tick_p[j]) * ((x - tick_t[j]) / (tick_t[j + 1] - tick_t[j]))
        elif since:
            for i in range(tick_p.shape[1]):
                path = paths.get((int(tick_t[j]), i))
                if path is not None and len(path) > since:
                    out[q, i] = path[since]
        since += 1
    return out


def from_series(cfg, s: dict) -> dict:
    """The summary of ``sim --json`` for one recorded run (``series``), plus what only a
    distributed run has: failures, rejections, radio counts, pacing and message ages."""
    t, t_tick = s["t"], s.get("t_tick", s["t"])
    step = float(np.median(np.diff(t))) if len(t) > 1 else cfg.dt
    tick = float(np.median(np.diff(t_tick))) if len(t_tick) > 1 else step
    run = _run_metrics(cfg, s, tick)
    k = int(not run["connected"])
    lo, hi = metrics.wilson_interval(k, 1)
    counters = s.get("counters", {})
    return dict(
        runs=[run],
        p_disconnect=dict(estimate=float(k), ci95=[lo, hi], disconnected=k, runs=1, diverged=0),
        steps_recorded=int(len(s["lambda2"])),
        steps_expected=cfg.steps + 1,
        sample_interval_s=step,
        telemetry_interval_s=tick,
        robot_failures=[
            dict(
                robot=f.robot,
                step=f.left_graph_at_step,
                t=f.left_graph_at_step * cfg.dt,
                reason=f.reason,
            )
            for f in sorted(s.get("failures", {}).values(), key=lambda f: f.robot)
        ],
        rejected=_rejected(counters),
        radio={k: v for k, v in counters.get("relay", {}).items() if not k.startswith(REJECTED)},
        realtime=_realtime(counters.get("world", {}), cfg),
        message_ages=_ages(counters, cfg),
        message_events=_events(counters),
    )


def _run_metrics(cfg, s: dict, tick: float) -> dict:
    """The per-run metrics of ``sim --json``, over the robots still in the graph at the end."""
    l2, t, t_tick = s["lambda2"], s["t"], s.get("t_tick", s["t"])
    bad = np.nonzero(l2 <= metrics.CONNECTED_TOL)[0]
    offsets = scenario.ngon_offsets(cfg.robots, cfg.formation.radius)
    failures = s.get("failures", {})
    last_step = int(round(t[-1] / cfg.dt))
    in_graph = np.array(
        [
            i not in failures or failures[i].left_graph_at_step > last_step
            for i in range(cfg.robots)
        ]
    )
    never_failed = np.array([i not in failures for i in range(cfg.robots)])
    split_at = float(t[bad[0]]) if len(bad) else None
    return dict(
        seed=cfg.seed,
        diverged=False,
        t_diverged=None,
        connected=len(bad) == 0,
        min_lambda2=float(l2.min()),
        t_disconnect=split_at,
        lambda2_final=float(l2[-1]),
        estimate_final=float(s["estimates"][-1, in_graph].mean()),
        formation_error_final=float(
            metrics.formation_error(s["positions"][-1, in_graph], offsets[in_graph])
        ),
        hf_power_ratio=metrics.finite_or_none(
            metrics.hf_ratio_from_fft(s["u_c"][:-1, never_failed], tick)
        )
        if len(t_tick) > 2
        else None,
        estimate_spread_mean=float(np.mean(np.nanstd(s["estimates"][:-1], axis=1)))
        if len(t_tick) > 1
        else None,
        negative_before_split=_negative_before(s["estimates"], t_tick, split_at),
    )


def _negative_before(estimates: np.ndarray, t_tick: np.ndarray, split_at: float | None) -> bool:
    """Some robot's estimate went negative within metrics.NEGATIVE_WINDOW before the split."""
    if split_at is None:
        return False
    negative = np.nanmin(estimates, axis=1) < 0.0
    window = (t_tick <= split_at + 1e-12) & (t_tick >= split_at - metrics.NEGATIVE_WINDOW - 1e-12)
    return bool(np.any(negative & window))


def _rejected(counters: dict) -> dict:
    """Each node's rejected messages by reason (only the reasons with some)."""
    out = {}
    for node, values in sorted(counters.items()):
        r = {k[len(REJECTED) :]: v for k, v in values.items() if k.startswith(REJECTED) and v}
        if r:
            out[node] = r
    return out


def _realtime(world: dict[str, int], cfg) -> dict | None:
    """The world's pacing figures (``ros.mode = realtime``), or None."""
    if "ticks_released" not in world:
        return None
    return dict(
        radio_period_s=cfg.radio_tick,
        ticks=world["ticks_released"],
        late_ticks=world["late_ticks"],
        late_share=world["late_ticks"] / max(world["ticks_released"], 1),
        worst_lateness_s=world["worst_lateness_us"] * 1e-6,
        late_tolerance_s=cfg.ros.late_tolerance,
    )


# What each ros.mode promises about the result (README, "What lockstep guarantees").
PROMISES = {
    "lockstep": "equal to conn-maint sim of the same scenario (1e-9): every node waits for the "
    "data the batch uses, however slow the others are",
    "realtime": "equal to conn-maint sim (1e-9), as lockstep; ticks are released on the wall "
    "clock, and late ones are counted under realtime",
    "async": "not equal to conn-maint sim by nature: every node uses the latest values it has "
    "on its own wall clock; compare statistically (conn-maint bench async)",
}


def exactness(cfg, out: dict, record_complete: bool) -> dict:
    """``mode``, its ``promise``, ``equal_to_batch`` (lockstep and realtime: true only when the
    record is complete and every step used the data the batch simulator uses, i.e. no robot was
    declared failed; async: None, no such promise) and ``deviations`` (what made it false)."""
    mode = cfg.ros.mode
    deviations = {}
    if out["robot_failures"]:
        deviations["robots_declared_failed"] = len(out["robot_failures"])
    if not record_complete:
        deviations["record_incomplete"] = 1
    equal = None if mode == "async" else not deviations
    return dict(mode=mode, promise=PROMISES[mode], equal_to_batch=equal, deviations=deviations)


def from_bag(path) -> dict:
    """The summary of a recording. ``record_complete``: the record holds every message the
    mission's live nodes sent; ``complete``: that, and (lockstep, realtime) a result equal to the
    batch simulator's, so no summary calls complete a run that differs from the batch."""
    info = bag.read_run_info(path)
    cfg = config.from_dict(info["config"]).validate()
    status = bag.BagStatus()
    linear = cfg.ros.mode == "async"
    ns = info["metadata"].get("namespace", topics.ROOT)
    out = from_series(cfg, series(path, cfg.robots, status, linear=linear, namespace=ns))
    out["record_complete"] = bool(status["complete"])
    out.update(exactness(cfg, out, out["record_complete"]))
    out["complete"] = out["record_complete"] and out["equal_to_batch"] is not False
    return out


EVENTS = ("dds_published", "dds_taken", "process_wakeups")


def _events(counters: dict[str, dict[str, int]]) -> dict:
    """Each node's DDS publishes and takes over the mission, and its process's wake-ups (counted
    by the node that reports them for its process: ros.bus), from its last /diagnostics."""
    return {
        node: {k: values[k] for k in EVENTS if k in values}
        for node, values in sorted(counters.items())
        if any(k in values for k in EVENTS)
    }


def _ages(counters: dict[str, dict[str, int]], cfg) -> dict | None:
    """How old the pose and the inbox each robot tick used were (``ros.mode = async``; in
    lockstep both are always of the tick itself): mean and worst over the robots, in seconds."""
    robots = [c for node, c in counters.items() if node.startswith("robot_") and "ticks" in c]
    ticks = sum(c["ticks"] for c in robots)
    if not ticks:
        return None
    out = dict(robot_ticks=ticks)
    for kind in ("pose", "inbox"):
        out[f"{kind}_age_mean_s"] = sum(c[f"{kind}_age_sum"] for c in robots) / ticks * cfg.dt
        out[f"{kind}_age_max_s"] = max(c[f"{kind}_age_max"] for c in robots) * cfg.dt
    return out
