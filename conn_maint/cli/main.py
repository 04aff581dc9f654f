"""Entry point of ``conn-maint``: dispatches to one module per verb."""

from __future__ import annotations

import argparse
import importlib
import sys

from . import common

VERBS = ("sim", "run", "sweep", "reproduce", "report", "replay", "echo", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="conn-maint",
        description="Connectivity maintenance of a robot team "
        "under communication failure and noise.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name in VERBS:
        mod = importlib.import_module(f"{__package__}.{name}")
        p = sub.add_parser(
            name,
            help=mod.HELP,
            description=mod.HELP,
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(_main=mod.main)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args._main(args)
    except common.UsageError as exc:
        print(f"conn-maint {args.verb}: error: {exc}", file=sys.stderr)
        return common.EXIT_USAGE
    except KeyboardInterrupt:
        print(f"conn-maint {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
