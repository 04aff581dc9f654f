"""conn-maint bench ros: the distributed system's speed, measured side by side in one invocation.

- realtime: missions paced by the wall clock (``--realtime``): the share of radio ticks released
  more than ros.late_tolerance after their deadline, and the worst lateness. Targets: N = 5 at a
  10 ms radio period and N = 10 at 20 ms with at most 1 % late ticks.
- scale: lockstep missions (as fast as they go) at one radio period for growing teams, robots
  several to a process beyond N = 10: steps and ticks per second, real-time factor, start-up time,
  and the CPU time of all the mission's processes per radio tick; N = 5 also with world, relay
  and monitor a process each (ros.compose_core false), which splits the core's CPU by role.
- per_dt: the old model, one radio message per dt (radio.period = dt), N = 5, for comparison.
- hop: the latency of one rclpy hop on loopback (a ping-pong through 3 processes), the floor
  under any lockstep tick.

Per mission, per role (world, relay, monitor, robots): DDS message events per tick (publishes and
takes, from each node's last /diagnostics, ros.bus) and process wake-ups per tick; CPU per tick per
process (the core process holds world, relay and monitor when composed); each process's memory at
the end. Prints figures, asserts nothing (these machines are noisy).
"""

from __future__ import annotations

import json
import os
import tempfile

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")

# The targets (N = 5 at 10 ms, N = 10 at 20 ms), and slower radios, to find what is real time here
REALTIME = (
    ("N5_10ms", 5, 0.010, 1),
    ("N10_20ms", 10, 0.020, 1),
    ("N5_20ms", 5, 0.020, 1),
    ("N10_30ms", 10, 0.030, 1),  # at 25 and 40 ms seed 0 diverges (the inbox held too long)
)
SCALE_PERIOD = 0.010
SCALE = (("N5", 5, 1), ("N10", 10, 1), ("N20", 20, 4), ("N50", 50, 10))
SEPARATE = ("N5_separate_core", 5, 1)  # world, relay, monitor a process each
# From N = 20 the default gains diverge on the dense graph the team makes at an 8 m formation
# (k3 < k2 lambda2, a warning of Config.validate), so larger teams fly a formation 1.6 N m wide.
WIDE_FROM = 20
PER_DT = ("N5_per_dt", 5, 0.001, 1)


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a live process (Linux /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime, stime


def role(child_name: str) -> str:
    """core (world, relay and monitor composed), world, relay, monitor or robots (every robot
    process together)."""
    return "robots" if child_name.startswith("robot") else child_name


class CpuSampler:
    """The mission's CPU time, per role, at its progress steps (``supervise(watch=...)``): the
    first sample once it has started stepping, the last before it ends."""

    def __init__(self):
        self.first: tuple[int, dict[str, float]] | None = None
        self.last: tuple[int, dict[str, float]] | None = None
        self.memory: dict[str, float] = {}

    def __call__(self, children, step: int) -> None:
        if step <= 0:
            return
        from .bench_memory import rss_mib

        for c in children:  # each process's largest resident set so far
            mib = rss_mib(c.pid) if c.alive() else None
            if mib is not None:
                self.memory[c.name] = max(self.memory.get(c.name, 0.0), mib)
        cpu = [(role(c.name), cpu_seconds(c.pid)) for c in children if c.alive()]
        if len(cpu) != len(children) or any(t is None for _, t in cpu):
            return  # a process is ending: the mission is over
        by_role: dict[str, float] = {}
        for name, t in cpu:
            by_role[name] = by_role.get(name, 0.0) + t
        sample = (step, by_role)
        if self.first is None:
            self.first = sample
        self.last = sample

    def per_tick_ms_by_role(self, radio_steps: int) -> dict[str, float] | None:
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return None
        ticks = (self.last[0] - self.first[0]) / radio_steps
        return {k: 1e3 * (self.last[1][k] - self.first[1][k]) / ticks for k in self.last[1]}

    def per_tick_ms(self, radio_steps: int) -> float | None:
        by_role = self.per_tick_ms_by_role(radio_steps)
        return None if by_role is None else sum(by_role.values())


def _geometry(robots: int) -> dict:
    """The formation and start spread of a bench team (wider for large teams, see WIDE_FROM)."""
    if robots < WIDE_FROM:
        return {}
    return {"formation.radius": 1.6 * robots, "init.spread": 1.6 * robots}


def events_per_tick(events: dict[str, dict[str, int]], ticks: int) -> dict[str, dict]:
    """Per role (world, relay, monitor, robots): DDS publishes + takes per tick, and the wake-ups
    per tick of the processes that role's nodes report for (``summary.message_events``)."""
    out: dict[str, dict] = {}
    for node, counts in events.items():
        who = "robots" if node.startswith("robot_") else node
        row = out.setdefault(who, {"messages": 0.0, "wakeups": 0.0})
        row["messages"] += (counts.get("dds_published", 0) + counts.get("dds_taken", 0)) / ticks
        row["wakeups"] += counts.get("process_wakeups", 0) / ticks
    return out


def _mission(
    tmp: str, key: str, robots: int, period: float, k: int, duration: float, mode: str, **sets
):
    from ..core import config
    from ..recording import summary
    from ..ros import supervisor

    ticks = int(duration / period + 1e-9)  # a distributed run ends on a radio tick
    cfg = config.load(
        None,
        {
            "robots": robots,
            "duration": ticks * period,
            "radio.period": period,
            "ros.mode": mode,
            **_geometry(robots),
            **sets,
        },
    )
    sampler = CpuSampler()
    path = os.path.join(tmp, f"bench_{key}.mcap")
    res = supervisor.supervise(cfg, path, log=lambda s: None, watch=sampler, robots_per_process=k)
    if res.code != 0:
        raise RuntimeError(f"bench mission {key} failed with exit code {res.code}")
    out = dict(
        robots=robots,
        geometry=_geometry(robots),
        radio_period_s=period,
        robots_per_process=k,
        compose_core=cfg.ros.compose_core,
        processes=(1 if cfg.ros.compose_core else 3) + -(-robots // k),
        mode=mode,
        steps=cfg.steps,
        ticks=cfg.steps // cfg.radio_steps,
        steps_per_s=res.lockstep_steps_per_s,
        ticks_per_s=res.lockstep_steps_per_s / cfg.radio_steps,
        real_time_factor=res.lockstep_steps_per_s * cfg.dt,
        startup_s=res.startup_s,
        cpu_ms_per_tick=sampler.per_tick_ms(cfg.radio_steps),
        cpu_ms_per_tick_by_role=sampler.per_tick_ms_by_role(cfg.radio_steps),
    )
    summ = summary.from_bag(path)
    out["events_per_tick"] = events_per_tick(summ["message_events"], out["ticks"] + 1)
    out["memory_mib"] = sampler.memory
    if mode == "realtime":
        out["realtime"] = summ["realtime"]
    os.unlink(path)
    return out


def hop_latency_ms(hops: int = 3, rounds: int = 1000) -> float:
    """Mean time of one message hop, from ``conn_maint.ros.pingpong`` round trips, over the
    transport a mission uses (ros/dds.py)."""
    import io
    import re
    import sys

    from ..processes.children import ProcessGroup
    from ..processes.domains import DomainLease
    from ..ros import dds

    lease = DomainLease()
    group = ProcessGroup(out=io.StringIO())
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id))
        env.update(dds.write_profile(tmp, hops, 1, localhost=True))
        try:
            for i in range(hops):
                argv = [sys.executable, "-m", "conn_maint.ros.pingpong", "--index", str(i)]
                argv += ["--hops", str(hops), "--rounds", str(rounds)]
                group.start(f"pp{i}", argv, env=env)
            group.children[0].proc.wait(timeout=300)
        finally:
            group.shutdown()
            lease.release()
    for line in group.children[0].lines:
        m = re.search(r"pingpong: ([\d.]+) round trips/s", line)
        if m:
            return 1e3 / (float(m.group(1)) * hops)
    raise RuntimeError("pingpong did not report: " + " | ".join(group.children[0].lines[-5:]))


# Runs one mission of another checkout of conn_maint (``--baseline``) and prints its result: the
# same _mission(tmp, key, robots, period, k, duration, mode) every version of this module has.
BASELINE_DRIVER = """
import json, sys, tempfile
import conn_maint
from conn_maint.cli import bench_ros
spec = json.loads(sys.argv[1])
with tempfile.TemporaryDirectory() as tmp:
    print(json.dumps(dict(bench_ros._mission(tmp, *spec), code=conn_maint.__file__)))
"""


def baseline_mission(code_dir: str, *spec) -> dict:
    """``_mission(tmp, *spec)`` as the conn_maint at ``code_dir`` runs it (its own processes,
    its own compiled cache beside its sources): today's code against another, in one invocation."""
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=code_dir)
    with tempfile.TemporaryDirectory() as cwd:  # not this checkout's folder: it would come first
        done = subprocess.run(
            [sys.executable, "-c", BASELINE_DRIVER, json.dumps(spec)],
            capture_output=True,
            text=True,
            env=env,
            cwd=cwd,
            timeout=3600,
        )
    if done.returncode != 0:
        raise RuntimeError(f"baseline mission {spec[0]} failed: {done.stderr[-1500:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if not result["code"].startswith(os.path.realpath(code_dir)):
        raise RuntimeError(f"the baseline ran {result['code']}, not the code in {code_dir}")
    return result


def _measure(out: dict, key: str, tmp: str, baseline: str | None, *spec, **sets) -> None:
    """One mission of today's code, and before it the same of ``baseline`` (if given and the
    mission exists there: ``sets`` do not), interleaved so that the machine's drift falls on
    both."""
    if baseline and not sets:
        old = baseline_mission(baseline, *spec)
    new = _mission(tmp, *spec, **sets)
    if baseline and not sets:
        new["baseline"] = old
    out[key] = new


def main(args) -> int:
    cores = os.cpu_count()
    out: dict = {"cores": cores, "duration_s": args.ros_duration, "hop_ms": hop_latency_ms()}
    base = getattr(args, "baseline", None)
    if base:
        out["baseline"] = base
    with tempfile.TemporaryDirectory() as tmp:
        for key, n, period, k in REALTIME:
            spec = (key, n, period, k, args.ros_duration, "realtime")
            _measure(out, f"realtime_{key}", tmp, base, *spec)
        for key, n, k in SCALE:
            spec = (key, n, SCALE_PERIOD, k, args.ros_duration, "lockstep")
            _measure(out, f"scale_{key}", tmp, base, *spec)
        key, n, k = SEPARATE
        out[f"scale_{key}"] = _mission(
            tmp,
            key,
            n,
            SCALE_PERIOD,
            k,
            args.ros_duration,
            "lockstep",
            **{"ros.compose_core": False},
        )
        key, n, period, k = PER_DT
        out[key] = _mission(tmp, key, n, period, k, min(args.ros_duration, 2.0), "lockstep")
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"{cores} cores; missions of {args.ros_duration:g} s; one rclpy hop on loopback "
        f"{out['hop_ms']:.3f} ms"
    )
    for key, *_ in REALTIME:
        r = out[f"realtime_{key}"]
        rt = r["realtime"]
        print(
            f"realtime N={r['robots']} at {1e3 * r['radio_period_s']:g} ms: {rt['late_ticks']} of "
            f"{rt['ticks']} ticks late ({100 * rt['late_share']:.2f} %, tolerance "
            f"{1e3 * rt['late_tolerance_s']:g} ms), worst {1e3 * rt['worst_lateness_s']:.2f} ms; "
            f"CPU {_cpu(r)}"
        )
    for key, *_ in (*SCALE, SEPARATE):
        _print_lockstep(out[f"scale_{key}"])
    _print_lockstep(out[PER_DT[0]])
    for key in [f"realtime_{k}" for k, *_ in REALTIME] + [f"scale_{k}" for k, *_ in SCALE]:
        _print_events(key, out[key])
        if "baseline" in out[key]:
            _print_against(key, out[key])
    return 0


def _print_against(key: str, r: dict) -> None:
    """Today's figures beside the baseline's, same mission, same unit."""
    b = r["baseline"]
    line = (
        f"{key} against the baseline: {r['steps_per_s']:.0f} / {b['steps_per_s']:.0f} steps/s "
        f"= {r['steps_per_s'] / b['steps_per_s']:.2f}x; CPU {_ms(r['cpu_ms_per_tick'])} / "
        f"{_ms(b['cpu_ms_per_tick'])} per tick"
    )
    if "realtime" in r:
        line += (
            f"; late {100 * r['realtime']['late_share']:.1f} % / "
            f"{100 * b['realtime']['late_share']:.1f} % of ticks"
        )
    print(line)


def _print_events(key: str, r: dict) -> None:
    parts = ", ".join(
        f"{who} {v['messages']:.1f} msg + {v['wakeups']:.1f} wake-ups"
        for who, v in sorted(r["events_per_tick"].items())
    )
    total = sum(v["messages"] for v in r["events_per_tick"].values())
    memory = ", ".join(f"{name} {mib:.0f}" for name, mib in sorted(r["memory_mib"].items()))
    print(f"{key}: per tick {total:.1f} DDS message events ({parts}); memory MiB: {memory}")


def _ms(x) -> str:
    return "n/a" if x is None else f"{x:.2f} ms"


def _cpu(r: dict) -> str:
    """CPU per tick, in all and per role."""
    roles = r.get("cpu_ms_per_tick_by_role") or {}
    parts = ", ".join(f"{k} {v:.2f}" for k, v in sorted(roles.items()))
    return f"{_ms(r['cpu_ms_per_tick'])} per tick ({parts})" if roles else "CPU n/a"


def _print_lockstep(r: dict) -> None:
    print(
        f"lockstep N={r['robots']} at {1e3 * r['radio_period_s']:g} ms ({r['processes']} "
        f"processes, {r['robots_per_process']} robot(s) each): {r['ticks_per_s']:.0f} ticks/s = "
        f"{r['steps_per_s']:.0f} steps/s, real-time factor {r['real_time_factor']:.2f}, CPU "
        f"{_cpu(r)}, start-up {r['startup_s']:.1f} s"
    )
