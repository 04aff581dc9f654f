"""Building the health messages ``recording.health`` reads: /diagnostics counters and the robot
status."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ..recording import health
from . import messages


def counters(
    node: str, k: int, dt_ns: int, counts: dict[str, int], run_id: str, warn: bool
) -> DiagnosticArray:
    m = DiagnosticArray()
    m.header.stamp = messages.step_time(k, dt_ns)
    values = [KeyValue(key="run_id", value=run_id), KeyValue(key="step", value=str(k))]
    values += [KeyValue(key=key, value=str(int(v))) for key, v in counts.items()]
    m.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
            name=node,
            message="rejected messages (see values)" if warn else "ok",
            hardware_id=node,
            values=values,
        )
    ]
    return m


def robot_status(
    k: int, dt_ns: int, n: int, failed: dict[int, health.Failure], run_id: str
) -> DiagnosticArray:
    m = DiagnosticArray()
    m.header.stamp = messages.step_time(k, dt_ns)
    for i in range(n):
        name = f"robot_{i}"
        values = [KeyValue(key="run_id", value=run_id)]
        level, message = DiagnosticStatus.OK, "alive"
        if i in failed:
            level, message = DiagnosticStatus.ERROR, failed[i].reason
            values.append(
                KeyValue(key="left_graph_at_step", value=str(failed[i].left_graph_at_step))
            )
        m.status.append(
            DiagnosticStatus(
                level=level, name=name, message=message, hardware_id=name, values=values
            )
        )
    return m
