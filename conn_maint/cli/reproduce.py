"""conn-maint reproduce: the paper's study, with figures and the Monte Carlo grid, into one
directory."""

from __future__ import annotations

import os
import sys

from . import common

HELP = (
    "run the paper's study: findings with verdicts, its figures, P(disconnect) grids (resumable)"
)


def add_arguments(parser) -> None:
    parser.add_argument(
        "--out",
        default="reproduction",
        metavar="DIR",
        help="the folder of the study: results files, tables, figures and REPRODUCTION.md",
    )
    parser.add_argument(
        "--quick", action="store_true", help="a reduced study (few seeds, a small grid): minutes"
    )
    parser.add_argument(
        "--workers",
        type=common.positive_int,
        default=1,
        help="sweep processes (1: this process, the kernel on every core)",
    )


def main(args) -> int:
    from ..studies import reproduce

    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        raise common.UsageError(f"--out {args.out!r}: {exc.strerror}") from None
    if not os.access(args.out, os.W_OK):
        raise common.UsageError(f"--out {args.out!r}: not writable")
    try:
        path = reproduce.reproduce(
            args.out,
            quick=args.quick,
            workers=args.workers,
            log=lambda s: print(s, file=sys.stderr, flush=True),
        )
    except KeyboardInterrupt:
        print("conn-maint reproduce: interrupted; rerun to resume the grids", file=sys.stderr)
        return 130
    print(path)
    return 0
