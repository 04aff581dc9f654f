"""Write a batch-simulator run as a ROS 2 MCAP bag in the layout the distributed system records."""

from __future__ import annotations

from pathlib import Path

import yaml

from . import bag, topics


def write_run(
    path: str | Path, result, index: int, scenario_text: str | None = None
) -> dict[str, int]:
    """Record run ``index`` of ``result.trace`` (a recorded run) to ``path``; returns messages per
    topic."""
    tr = result.trace.arrays()
    r = result.trace.runs.index(index)
    cfg = result.cfg.replace(seed=int(result.seeds[index]))
    n = cfg.robots
    with bag.BagWriter(path) as w:
        for topic, typename, reliable in topics.layout(n):
            w.add_topic(topic, typename, reliable, topics.QUEUE_DEPTH)
        resolved = yaml.safe_dump(cfg.to_dict(), sort_keys=False)
        w.add_run_info(
            cfg.to_json(),
            resolved,
            source="conn-maint sim",
            **({"scenario_source": scenario_text} if scenario_text else {}),
        )
        for k, t in enumerate(tr["t"]):
            t_ns = int(round(t * 1e9))
            w.write(topics.CLOCK, topics.clock_msg(t_ns), t_ns)
            w.write(
                topics.qualify(topics.POSES), topics.poses_msg(t_ns, tr["positions"][k, r]), t_ns
            )
            w.write(topics.qualify(topics.LAMBDA2), topics.float_msg(tr["lambda2"][k, r]), t_ns)
            for i in range(n):
                telemetry = topics.telemetry_msg(
                    t_ns,
                    i,
                    tr["estimates"][k, r, i],
                    tr["u_c"][k, r, i],
                    tr["u_c_filtered"][k, r, i],
                    tr["positions"][k, r, i],  # a recorded sample: its position alone
                )
                w.write(topics.qualify(topics.robot_topic(i, "telemetry")), telemetry, t_ns)
        return dict(w.counts)
