"""Entry point of ``conn-maint``: dispatches to one module per verb."""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import BadInput, ConnMaintError
from . import common

VERBS = ("sim", "run", "sweep", "calibrate", "reproduce", "report", "replay", "echo", "bench")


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


EXIT_FAILED = 1  # a failure conn_maint reports (not bad input): a run stopped, a file not written


ROS_ARGS = "--ros-args"
ROS_VERBS = ("run",)  # the verbs that start nodes, and hand them ROS arguments


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(our arguments, the ROS arguments): everything from ``--ros-args`` up to a ``--`` that ends
    them (as rcl reads them), which argparse must not see."""
    if ROS_ARGS not in argv:
        return argv, []
    at = argv.index(ROS_ARGS)
    rest = argv[at + 1 :]
    end = rest.index("--") if "--" in rest else len(rest)
    return argv[:at] + rest[end + 1 :], rest[:end]


def main(argv=None) -> int:
    """Dispatch to the verb's module (``guarded``)."""
    parser = build_parser()
    ours, ros_args = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(ours)
    if ros_args and args.verb not in ROS_VERBS:
        parser.error(f"{ROS_ARGS}: only {', '.join(ROS_VERBS)} starts nodes to hand them to")
    args.ros_args = ros_args
    return guarded(f"conn-maint {args.verb}", args._main, args)


def guarded(prog: str, verb_main, args) -> int:
    """Every error conn_maint raises on purpose becomes one line and an exit code (2 for bad
    input, 1 otherwise); anything else is a bug and keeps its traceback."""
    try:
        return verb_main(args)
    except BadInput as exc:  # an argument, a path, a file or the environment the command can't use
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return common.EXIT_USAGE
    except ConnMaintError as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:  # a full disk, a vanished directory: what the OS said, on one line
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"{prog}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def _one_line(exc: Exception, limit: int = 500) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


if __name__ == "__main__":
    sys.exit(main())
