"""conn-maint replay: republish a recording on its original topics (timing, QoS) for echo,
Foxglove, RViz."""

from __future__ import annotations

import math
import os
import sys
import tempfile

from . import common

HELP = "republish a recording onto its original topics with its timing and QoS"


def add_arguments(parser) -> None:
    parser.add_argument(
        "bag", help="a recording of conn-maint run or sim --out (an MCAP or a rosbag2 folder)"
    )
    parser.add_argument(
        "--rate", type=float, default=1.0, help="speed factor of sim time (0: as fast as possible)"
    )
    parser.add_argument("--start", type=float, help="first sim time to replay [s]")
    parser.add_argument("--end", type=float, help="last sim time to replay [s]")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    parser.add_argument(
        "--loop", action="store_true", help="start again at the end (until Ctrl-C)"
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for every replayed topic to have a subscriber",
    )
    parser.add_argument(
        "--delay",
        type=float,
        default=0.5,
        metavar="S",
        help="settle this long after discovery before the first message",
    )
    parser.add_argument(
        "--domain-id", type=common.domain_id, help="ROS_DOMAIN_ID (default: the environment's)"
    )
    parser.add_argument(
        "--damaged-ok",
        action="store_true",
        help="replay a corrupt recording as far as it reads (default: refuse; a recording cut "
        "short is replayed up to the cut, as report reads it)",
    )
    common.add_foxglove(parser, "the replay serves what it publishes")


EXIT_DAMAGED = 1  # the recording is corrupt and --damaged-ok was not given


def _check_recording(args) -> int:
    """0 to go on (a cut file is replayed up to the cut, with one line saying so); EXIT_DAMAGED
    for a corrupt file without --damaged-ok."""
    from ..recording import bag

    status = bag.check(args.bag)
    verdict = status.verdict()
    if verdict == "complete":
        return 0
    refuse = verdict == "corrupt" and not args.damaged_ok
    action = {
        "truncated": ": replaying it up to the cut",
        "corrupt": ": not replayed (--damaged-ok replays what reads)" if refuse else "",
    }.get(verdict, "")
    print(f"conn-maint replay: {args.bag} is {status.describe()}{action}", file=sys.stderr)
    return EXIT_DAMAGED if refuse else 0


def main(args) -> int:
    from .. import files
    from ..recording import rosbag2

    if not math.isfinite(args.rate) or args.rate < 0:
        raise common.UsageError(f"--rate {args.rate}: must be a finite number >= 0")
    for flag, value in (("--start", args.start), ("--end", args.end)):
        if value is not None and not math.isfinite(value):
            raise common.UsageError(f"{flag} {value}: must be a finite time [s]")
    try:
        # a rosbag2 folder: the MCAP it lists
        args.bag = str(files.check_regular(rosbag2.record_file(args.bag), "recording"))
    except files.InputFileError as exc:
        raise common.UsageError(str(exc)) from None
    domain = args.domain_id if args.domain_id is not None else common.env_domain_id()
    refused = _check_recording(args)
    if refused:
        return refused
    with tempfile.TemporaryDirectory(prefix="conn_maint_replay_") as tmp:
        return _play(args, domain, tmp)


def _play(args, domain, tmp: str) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from ..ros import dds, replay

    os.environ.update(dds.tool_profile_env(tmp))  # this process only; read by rclpy.init
    if domain is None:
        rclpy.init()
    else:
        rclpy.init(domain_id=domain)
    node = rclpy.create_node("replay")
    live = _live_view(args)
    try:
        n = replay.replay(
            node,
            args.bag,
            rate=args.rate,
            start=args.start,
            end=args.end,
            topics=args.topics,
            loop=args.loop,
            wait_for_subscribers=args.wait_for_subscribers,
            delay=args.delay,
            spin=lambda: rclpy.spin_once(node, timeout_sec=0),
            log=lambda line: print(line, file=sys.stderr),
            live=live,
        )
        print(f"replay: published {n} messages from {args.bag}", file=sys.stderr)
        return 0
    except ValueError as exc:
        raise common.UsageError(str(exc)) from None
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if live is not None:
            live.close()
        node.destroy_node()
        rclpy.try_shutdown()


def _live_view(args):
    """--foxglove: a Foxglove server over the recording's channels (localhost)."""
    if args.foxglove is None:
        return None
    from ..recording import bag
    from ..ros import live_view

    topics = {t: bag.full_typename(c.schema) for t, c in bag.channel_info(args.bag).items()}
    return live_view.start(topics, args.foxglove, "127.0.0.1", "replay")
