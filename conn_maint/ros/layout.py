"""The Foxglove layout shipped with the package (foxglove/conn_maint_layout.json), made with
foxglove-sdk's layout API: a 3D view in ``map`` of the markers (robots, links shaded by weight,
obstacles, formation targets), the robots' frames from ``/tf`` and their trails; beside it
lambda2 (the monitor's true value) and each robot's estimate over time, and the world's robot
status. Topics are those of a mission without a namespace (``conn-maint run`` default); a team
under ``--namespace team1`` shows with the topics renamed in the app.

    .venv/bin/python -m conn_maint.ros.layout > foxglove/conn_maint_layout.json
"""

from __future__ import annotations

import json

ROBOTS = 10  # trails and estimates of robots 0..9 (a topic absent from a mission is ignored)


def layout(robots: int = ROBOTS):
    import foxglove.layouts as fl

    topics = {"/viz/markers": fl.BaseRendererRosMarkerTopicSettings(visible=True)}
    for i in range(robots):
        topics[f"/robot_{i}/trail"] = fl.BaseRendererPosesTopicSettings(
            visible=True, type="line", line_width=0.05
        )
    scene = fl.ThreeDeePanel(
        title="team in map",
        config=fl.ThreeDeeConfig(
            follow_tf="map",
            topics=topics,
            camera_state=fl.ThreeDeeCameraState(perspective=False, distance=60.0, phi=0.0),
        ),
    )
    truth = fl.PlotSeries(value="/monitor/lambda2.data", label="true lambda2", enabled=True)
    estimates = [
        fl.PlotSeries(
            value=f"/robot_{i}/telemetry.lambda2_estimate", label=f"robot {i}", enabled=True
        )
        for i in range(robots)
    ]
    plot = fl.PlotPanel(
        title="lambda2: true and estimated",
        config=fl.PlotConfig(paths=[truth, *estimates], show_legend=True),
    )
    status = fl.DiagnosticsSummaryPanel(
        title="robots", config=fl.DiagnosticsSummaryConfig(topic_to_render="/world/robot_status")
    )
    side = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(proportion=2, content=plot), fl.SplitItem(content=status)],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=scene),
                fl.SplitItem(proportion=2, content=side),
            ],
        )
    )


def layout_json(robots: int = ROBOTS) -> str:
    """The layout as the file holds it (indented, one trailing newline)."""
    return json.dumps(json.loads(layout(robots).to_json()), indent=1, sort_keys=True) + "\n"


if __name__ == "__main__":
    print(layout_json(), end="")
