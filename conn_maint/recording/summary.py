"""The ``sim --json`` summary computed from a recording (the monitor's MCAP or ``sim --out``).

Same definitions as the batch simulator: connected = true lambda2 > 1e-9 at every recorded step;
estimate_final = mean of the robots' estimates at the last recorded step; hf_power_ratio from the
raw u^c of every recorded step but the last (the last step's command is never applied). A recording
of ``sim --out`` is decimated (``--record-every``): its figures are those of the recorded samples.

A robot the world declared failed has NaN estimates and u^c from the step it left the graph; the
figures at the end (estimate, formation error) are over the robots still in the graph, the HF share
over those that never failed. ``robot_failures`` lists who left when, ``rejected`` each node's
dropped messages.
"""

from __future__ import annotations

import numpy as np

from ..core import config, metrics, scenario
from . import bag, health

SERIES_TOPICS = ("lambda2_estimate", "u_c", "u_c_filtered")


def series(path, n_robots: int, status: bag.BagStatus | None = None) -> dict:
    """Per-step arrays: t (T,), positions (T, N, 2), lambda2 (T,), estimates (T, N), u_c and
    u_c_filtered (T, N, 2). Truncated files give what was recorded before the cut (see
    ``status``)."""
    robot = {f"/robot_{i}/{k}": (i, k) for i in range(n_robots) for k in SERIES_TOPICS}
    want = ["/world/poses", "/monitor/lambda2", *robot]
    data = {t: [] for t in want}
    times = []
    failures: dict[int, health.Failure] = {}
    counters: dict[str, dict[str, int]] = {}
    for schema, topic, t_ns, raw in bag.scan_messages(
        path, topics=want + [health.ROBOT_STATUS, health.DIAGNOSTICS], status=status
    ):
        msg = bag.TYPESTORE.deserialize_cdr(raw, schema)
        if topic == health.ROBOT_STATUS:
            failures.update(health.failures_of(msg, n_robots, None))
        elif topic == health.DIAGNOSTICS:
            node, _, values = health.counters_of(msg, None)
            counters[node] = values
        elif topic == "/world/poses":
            data[topic].append([[p.position.x, p.position.y] for p in msg.poses])
            times.append(t_ns)
        elif topic.endswith("u_c") or topic.endswith("u_c_filtered"):
            data[topic].append([msg.vector.x, msg.vector.y])
        else:
            data[topic].append(msg.data)
    steps = min(len(v) for t, v in data.items() if t not in robot or robot[t][0] not in failures)
    if steps == 0:
        raise ValueError(f"{path}: no complete step recorded")

    def per_robot(kind):
        cols, tail = [], (2,) if kind.startswith("u_c") else ()
        for i in range(n_robots):
            v = np.asarray(data[f"/robot_{i}/{kind}"][:steps], dtype=float).reshape(-1, *tail)
            if i in failures:  # nothing from the step it left the graph
                keep = min(len(v), failures[i].left_graph_at_step)
                v = np.concatenate([v[:keep], np.full((steps - keep, *tail), np.nan)])
            cols.append(v)
        return np.stack(cols, 1)

    return dict(
        t=np.asarray(times[:steps]) * 1e-9,
        positions=np.asarray(data["/world/poses"][:steps]),
        lambda2=np.asarray(data["/monitor/lambda2"][:steps]),
        estimates=per_robot("lambda2_estimate"),
        u_c=per_robot("u_c"),
        u_c_filtered=per_robot("u_c_filtered"),
        counts={k: len(v) for k, v in data.items()},
        failures=failures,
        counters=counters,
    )


def from_series(cfg, s: dict) -> dict:
    l2 = s["lambda2"]
    t = s["t"]
    step = float(np.median(np.diff(t))) if len(t) > 1 else cfg.dt
    bad = np.nonzero(l2 <= metrics.CONNECTED_TOL)[0]
    offsets = scenario.ngon_offsets(cfg.robots, cfg.formation.radius)
    failures = s.get("failures", {})
    in_graph = np.array(
        [i not in failures or failures[i].left_graph_at_step >= len(t) for i in range(cfg.robots)]
    )
    never_failed = np.array([i not in failures for i in range(cfg.robots)])
    split_at = float(t[bad[0]]) if len(bad) else None
    negative = np.nanmin(s["estimates"], axis=1) < 0.0
    before = split_at is not None and bool(
        np.any(
            negative & (t <= split_at + 1e-12) & (t >= split_at - metrics.NEGATIVE_WINDOW - 1e-12)
        )
    )
    run = dict(
        seed=cfg.seed,
        diverged=False,
        t_diverged=None,
        connected=len(bad) == 0,
        min_lambda2=float(l2.min()),
        t_disconnect=float(t[bad[0]]) if len(bad) else None,
        lambda2_final=float(l2[-1]),
        estimate_final=float(s["estimates"][-1, in_graph].mean()),
        formation_error_final=float(
            metrics.formation_error(s["positions"][-1, in_graph], offsets[in_graph])
        ),
        hf_power_ratio=metrics.finite_or_none(
            metrics.hf_ratio_from_fft(s["u_c"][:-1, never_failed], step)
        )
        if len(t) > 2
        else None,
        estimate_spread_mean=float(np.mean(np.nanstd(s["estimates"][:-1], axis=1)))
        if len(t) > 1
        else None,
        negative_before_split=before,
    )
    k = int(not run["connected"])
    lo, hi = metrics.wilson_interval(k, 1)
    rejected = {
        node: {
            key[len("rejected_") :]: v
            for key, v in values.items()
            if key.startswith("rejected_") and v
        }
        for node, values in sorted(s.get("counters", {}).items())
    }
    return dict(
        runs=[run],
        p_disconnect=dict(estimate=float(k), ci95=[lo, hi], disconnected=k, runs=1, diverged=0),
        steps_recorded=int(len(l2)),
        steps_expected=cfg.steps + 1,
        sample_interval_s=step,
        robot_failures=[
            dict(
                robot=f.robot,
                step=f.left_graph_at_step,
                t=f.left_graph_at_step * cfg.dt,
                reason=f.reason,
            )
            for f in sorted(failures.values(), key=lambda f: f.robot)
        ],
        rejected={node: r for node, r in rejected.items() if r},
        radio={
            k: v
            for k, v in s.get("counters", {}).get("relay", {}).items()
            if not k.startswith("rejected_")
        },
    )


def from_bag(path) -> dict:
    info = bag.read_run_info(path)
    cfg = config.from_dict(info["config"]).validate()
    status = bag.BagStatus()
    out = from_series(cfg, series(path, cfg.robots, status))
    out["complete"] = bool(status["complete"])
    return out
