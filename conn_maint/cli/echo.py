"""conn-maint echo: print recorded messages of one topic as ros2 topic echo lays them out."""

from __future__ import annotations

import sys

from . import common

HELP = "print messages of a topic from a recording (ros2 topic echo's YAML layout)"


def add_arguments(parser) -> None:
    parser.add_argument("bag", help="an MCAP recorded by conn-maint run or sim --out")
    parser.add_argument("topic")
    parser.add_argument(
        "--first", type=common.non_negative_int, default=0, help="index of the first message"
    )
    parser.add_argument("--count", type=common.positive_int, default=1, help="how many messages")


EXIT_DAMAGED = 1  # printed what could be read of a corrupt or cut file


def main(args) -> int:
    from ..recording import echo

    try:
        text, status = echo.echo(args.bag, args.topic, args.first, args.count)
    except (echo.EchoError, OSError) as exc:
        raise common.UsageError(str(exc)) from None
    print(text)
    verdict = status.verdict()
    if verdict == "complete":
        return 0
    shown = ": shown as far as it reads" if verdict in ("corrupt", "truncated") else ""
    print(f"conn-maint echo: {args.bag} is {status.describe()}{shown}", file=sys.stderr)
    return EXIT_DAMAGED if shown else 0
