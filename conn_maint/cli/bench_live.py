"""conn-maint bench live: what the Foxglove live view (run --foxglove) costs a lockstep mission.

The same mission (N = 5, a 10 ms radio) three ways, interleaved over --live-rounds rounds so that
the machine's drift hits all three alike: without a live view, with the server up and no client,
and with a client subscribed to every channel and reading everything (what a Foxglove app showing
every topic costs). Prints the world's lockstep steps/s of each and the ratios to the first.
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import tempfile
import threading
import time

MODES = ("off", "idle", "subscribed")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _client(port: int, done: threading.Event, seen: dict) -> None:
    """Connect as soon as the monitor's server is up, then read everything until the end."""
    from ..ros import foxglove_client

    url = f"ws://127.0.0.1:{port}"
    while not done.is_set():
        got = foxglove_client.drain(url, done.is_set)
        if got["messages"]:
            seen.update(got)
            return
        time.sleep(0.2)  # not up yet: the monitor starts its server with the mission


def _mission(tmp: str, mode: str, duration: float) -> tuple[float, dict]:
    from ..core import config
    from ..ros import supervisor

    cfg = config.load(None, {"robots": 5, "radio.period": 0.01, "duration": duration})
    path = os.path.join(tmp, f"live_{mode}.mcap")
    done, seen = threading.Event(), {}
    port = None if mode == "off" else _free_port()
    reader = None
    if mode == "subscribed":
        reader = threading.Thread(target=_client, args=(port, done, seen), daemon=True)
        reader.start()
    res = supervisor.supervise(cfg, path, log=lambda s: None, foxglove_port=port)
    done.set()
    if reader is not None:
        reader.join(timeout=10)
    os.unlink(path)
    if res.code != 0:
        raise RuntimeError(f"bench live mission ({mode}) failed with exit code {res.code}")
    return res.lockstep_steps_per_s, seen


def main(args) -> int:
    rates = {m: [] for m in MODES}
    received = []
    with tempfile.TemporaryDirectory(prefix="conn_maint_bench_live_") as tmp:
        for _ in range(args.live_rounds):
            for mode in MODES:
                rate, seen = _mission(tmp, mode, args.ros_duration)
                rates[mode].append(rate)
                if seen:
                    received.append(seen)
    med = {m: statistics.median(v) for m, v in rates.items()}
    out = {
        "mission": "N = 5, radio.period = 0.01 s, lockstep",
        "duration_s": args.ros_duration,
        "rounds": args.live_rounds,
        "steps_per_s": rates,
        "median_steps_per_s": med,
        "ratio_to_off": {m: med[m] / med["off"] for m in MODES},
        "client_received": received,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"bench live: {out['mission']}, {args.ros_duration:g} s, {args.live_rounds} rounds")
    for m in MODES:
        runs = " ".join(f"{r:.0f}" for r in rates[m])
        print(f"  {m:>10}: median {med[m]:7.0f} steps/s  x{med[m] / med['off']:.3f}  ({runs})")
    for r in received:
        print(f"  the client read {r['messages']} messages, {r['bytes'] / 2**20:.1f} MiB")
    return 0
