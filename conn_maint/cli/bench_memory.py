"""conn-maint bench memory: resident memory of every process of a long lockstep mission.

Samples each child's VmRSS while the mission runs; growth is measured from the end of warm-up (the
first WARMUP share of the steps: imports done, DDS matched, queues and the recorder's buffers at
their working size) to the end. Target: no process grows by more than 10 %. Prints figures, asserts
nothing.
"""

from __future__ import annotations

import json
import os
import tempfile
import time

WARMUP = 0.1
SAMPLE_EVERY_S = 2.0


def rss_mib(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


class Sampler:
    """RSS of every child, at most every SAMPLE_EVERY_S: ``samples[name] = [(step, MiB), ...]``."""

    def __init__(self):
        self.samples: dict[str, list[tuple[int, float]]] = {}
        self._last = 0.0

    def __call__(self, children, step: int) -> None:
        now = time.monotonic()
        if now - self._last < SAMPLE_EVERY_S:
            return
        self._last = now
        for name, pid in [("supervisor", os.getpid())] + [
            (c.name, c.pid) for c in children if c.alive()
        ]:
            mib = rss_mib(pid)
            if mib is not None:
                self.samples.setdefault(name, []).append((step, mib))


def growth(samples: list[tuple[int, float]], warm_step: int) -> dict:
    """Growth after warm-up, and over its second half alone: a leak keeps growing there, while DDS
    sample pools that have reached their high-water mark (bounded by the QoS depth) do not."""
    warm = [m for k, m in samples if k >= warm_step]
    if len(warm) < 3:
        return dict(
            warm_mib=None,
            mid_mib=None,
            end_mib=None,
            peak_mib=None,
            growth=None,
            growth_second_half=None,
        )
    mid = warm[len(warm) // 2]
    return dict(
        warm_mib=warm[0],
        mid_mib=mid,
        end_mib=warm[-1],
        peak_mib=max(warm),
        growth=warm[-1] / warm[0] - 1.0,
        growth_second_half=warm[-1] / mid - 1.0,
    )


def main(args) -> int:
    from ..core import config
    from ..ros import supervisor

    steps, robots = args.memory_steps, args.memory_robots
    base = config.Config()
    cfg = config.load(None, {"robots": robots, "duration": steps * base.dt})
    sampler = Sampler()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "memory.mcap")
        res = supervisor.supervise(cfg, path, log=lambda s: None, watch=sampler)
        record_mib = os.path.getsize(path) / 2**20 if os.path.exists(path) else None
    if res.code != 0:
        raise RuntimeError(f"memory mission failed with exit code {res.code}")
    warm_step = int(WARMUP * cfg.steps)
    per_process = {name: growth(s, warm_step) for name, s in sorted(sampler.samples.items())}
    worst = max(
        (g["growth"] for g in per_process.values() if g["growth"] is not None), default=None
    )
    out = dict(
        steps=cfg.steps,
        robots=robots,
        dt=cfg.dt,
        wall_s=res.wall_s,
        warmup_steps=warm_step,
        sample_every_s=SAMPLE_EVERY_S,
        record_mib=record_mib,
        worst_growth=worst,
        target_growth=0.10,
        per_process=per_process,
    )
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{cfg.steps} lockstep steps, N = {robots}, {res.wall_s:.0f} s; RSS after warm-up "
            f"(step {warm_step}) "
            f"-> midway -> end:"
        )
        for name, g in per_process.items():
            if g["growth"] is not None:
                print(
                    f"  {name:10s} {g['warm_mib']:7.1f} -> {g['mid_mib']:7.1f} -> "
                    f"{g['end_mib']:7.1f} MiB "
                    f"({100 * g['growth']:+.1f} %; second half "
                    f"{100 * g['growth_second_half']:+.1f} %)"
                )
        print(
            f"worst growth {100 * worst:+.1f} % (target <= +10 %)"
            if worst is not None
            else "too few samples"
        )
    return 0
