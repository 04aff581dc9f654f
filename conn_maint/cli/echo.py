"""conn-maint echo: print recorded messages of one topic as ros2 topic echo lays them out."""

from __future__ import annotations

from . import common

HELP = "print messages of a topic from a recording (ros2 topic echo's YAML layout)"


def add_arguments(parser) -> None:
    parser.add_argument("bag", help="an MCAP recorded by conn-maint run or sim --out")
    parser.add_argument("topic")
    parser.add_argument("--first", type=int, default=0, help="index of the first message")
    parser.add_argument("--count", type=common.positive_int, default=1, help="how many messages")


def main(args) -> int:
    from ..recording import echo

    try:
        print(echo.echo(args.bag, args.topic, args.first, args.count))
    except (OSError, ValueError) as exc:
        raise common.UsageError(str(exc)) from None
    return 0
