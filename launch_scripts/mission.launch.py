"""A conn_maint mission under ros2 launch: the nodes the supervisor of `conn-maint run` starts.

    ros2 launch conn_maint mission.launch.py robots:=5 namespace:=team1 out:=team1.mcap

Arguments (`ros2 launch conn_maint mission.launch.py --show-args` lists them): scenario or preset,
robots, duration, seed, set, mode (lockstep, realtime, async), out, namespace, run_id,
robots_per_process, localhost, rosbag2. The core (world, relay and monitor in one process), one
process per robot (or per group of robots) and mission_start, which sends the start once every
node is ready, run as launch_ros Nodes; the launch ends when the core exits: with the recording
committed to `out` when the mission completed (and, with rosbag2:=true, metadata.yaml beside it),
else left under `<out>.partial`. The ROS domain is the environment's ROS_DOMAIN_ID. What the
supervisor adds beyond this (a private domain lease, a summary, graded shutdown, robot failures
reported): `conn-maint run`.
"""

import shutil

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
)
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from conn_maint.ros import launch_plan


def _mission(context):
    values = {k: LaunchConfiguration(k).perform(context) for k in launch_plan.ARGUMENTS}
    plan = launch_plan.plan(values)
    actions = [SetEnvironmentVariable(k, v) for k, v in plan.env.items()]
    nodes = {}
    for p in plan.processes:
        nodes[p.name] = Node(
            package="conn_maint",
            executable=p.executable,
            name=None,
            arguments=p.arguments,
            ros_arguments=p.ros_arguments,
            output="screen",
        )
    core = nodes[plan.core]

    def _core_exited(event, _context):
        verdict = "complete" if event.returncode == 0 else f"ended with exit {event.returncode}"
        where = plan.finish(event.returncode)
        said = f"conn_maint: run {plan.run_id} {verdict}; record {where}"
        if event.returncode != 0:  # an exception is what makes `ros2 launch` exit non-zero
            return [OpaqueFunction(function=_fail, args=[said])]
        return [LogInfo(msg=said), EmitEvent(event=Shutdown(reason="the mission is complete"))]

    def _start_failed(event, _context):
        if event.returncode == 0:
            return []
        return [EmitEvent(event=Shutdown(reason="mission_start failed: the mission never began"))]

    actions += [
        LogInfo(
            msg=f"conn_maint: run {plan.run_id}, {plan.cfg.robots} robots, {plan.cfg.steps} "
            f"steps, {plan.cfg.ros.mode}, recording {plan.out}"
        ),
        RegisterEventHandler(OnProcessExit(target_action=core, on_exit=_core_exited)),
        RegisterEventHandler(
            OnProcessExit(target_action=nodes["mission_start"], on_exit=_start_failed)
        ),
        RegisterEventHandler(
            OnShutdown(on_shutdown=lambda *_: shutil.rmtree(plan.rundir, ignore_errors=True))
        ),
        *nodes.values(),
    ]
    return actions


def _fail(_context, said):
    raise RuntimeError(said)


def generate_launch_description():
    args = [
        DeclareLaunchArgument(name, default_value=default, description=text)
        for name, (default, text) in launch_plan.ARGUMENTS.items()
    ]
    return LaunchDescription([*args, OpaqueFunction(function=_mission)])
