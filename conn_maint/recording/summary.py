"""The ``sim --json`` summary computed from a recording (the monitor's MCAP or ``sim --out``).

Same definitions as the batch simulator: connected = true lambda2 > 1e-9 at every recorded step;
estimate_final = mean of the robots' estimates at the last step; hf_power_ratio from the raw u^c of
every step but the last (the last step's command is never applied).
"""

from __future__ import annotations

import numpy as np
from mcap.reader import make_reader

from ..core import config, metrics, scenario
from . import bag


def series(path, n_robots: int) -> dict:
    """Per-step arrays from a bag: t, positions (T, N, 2), lambda2 (T,), estimates (T, N), u_c (T, N, 2)."""
    want = {"/world/poses", "/monitor/lambda2"} | {f"/robot_{i}/{k}" for i in range(n_robots)
                                                   for k in ("lambda2_estimate", "u_c")}
    data: dict[str, list] = {t: [] for t in want}
    times: list[int] = []
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(topics=sorted(want)):
            msg = bag.TYPESTORE.deserialize_cdr(message.data, schema.name)
            topic = channel.topic
            if topic == "/world/poses":
                data[topic].append([[p.position.x, p.position.y] for p in msg.poses])
                times.append(message.log_time)
            elif topic.endswith("/u_c"):
                data[topic].append([msg.vector.x, msg.vector.y])
            else:
                data[topic].append(msg.data)
    steps = min(len(v) for v in data.values())
    return dict(t=np.asarray(times[:steps]) * 1e-9,
                positions=np.asarray(data["/world/poses"][:steps]),
                lambda2=np.asarray(data["/monitor/lambda2"][:steps]),
                estimates=np.stack([data[f"/robot_{i}/lambda2_estimate"][:steps] for i in range(n_robots)], -1),
                u_c=np.stack([data[f"/robot_{i}/u_c"][:steps] for i in range(n_robots)], 1),
                counts={k: len(v) for k, v in data.items()})


def from_bag(path) -> dict:
    info = bag.read_run_info(path)
    cfg = config.from_dict(info["config"]).validate()
    s = series(path, cfg.robots)
    l2 = s["lambda2"]
    bad = np.nonzero(l2 <= metrics.CONNECTED_TOL)[0]
    offsets = scenario.ngon_offsets(cfg.robots, cfg.formation.radius)
    run = dict(seed=cfg.seed, connected=len(bad) == 0, min_lambda2=float(l2.min()),
               t_disconnect=float(bad[0] * cfg.dt) if len(bad) else None, lambda2_final=float(l2[-1]),
               estimate_final=float(s["estimates"][-1].mean()),
               formation_error_final=float(metrics.formation_error(s["positions"][-1], offsets)),
               hf_power_ratio=metrics.finite_or_none(metrics.hf_ratio_from_fft(s["u_c"][:-1], cfg.dt)),
               estimate_spread_mean=float(np.mean(np.std(s["estimates"][:-1], axis=1))))
    k = int(not run["connected"])
    lo, hi = metrics.wilson_interval(k, 1)
    return dict(runs=[run], p_disconnect=dict(estimate=float(k), ci95=[lo, hi], disconnected=k, runs=1),
                steps_recorded=int(len(l2)), steps_expected=cfg.steps + 1)
