"""conn-maint report: figures, a page and summary.json from one recording."""

from __future__ import annotations

import sys

from . import common

HELP = "make figures, an HTML/Markdown page and summary.json from a recording (MCAP)"


def add_arguments(parser) -> None:
    parser.add_argument("bag", help="an MCAP recorded by conn-maint run or sim --out")
    parser.add_argument("--out", default="report", metavar="DIR", help="output directory")
    parser.add_argument(
        "--at",
        type=float,
        action="append",
        metavar="T",
        help="instants [s] of the trajectory snapshots (repeatable; default: four evenly spaced)",
    )


def main(args) -> int:
    from .. import files
    from ..recording import rosbag2
    from ..studies import report

    try:
        record = files.check_regular(rosbag2.record_file(args.bag), "recording")
        summ = report.build(record, args.out, instants=args.at)
    except OSError as exc:
        raise common.UsageError(f"{args.bag}: cannot be read ({exc.strerror or exc})") from None
    except (ValueError, files.InputFileError) as exc:
        raise common.UsageError(str(exc)) from None
    if not summ["complete"]:
        print(
            f"conn-maint report: warning: {args.bag}: {report.damage_line(summ)}", file=sys.stderr
        )
    print(f"report: {args.out}/index.html, {args.out}/report.md, {args.out}/summary.json")
    return 0
