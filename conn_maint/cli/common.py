"""Arguments and checks shared by the verbs that take a scenario."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import sys
import time
from pathlib import Path

from .. import files
from ..core import config, presets, scenario
from ..errors import BadInput

EXIT_USAGE = 2


class UsageError(BadInput):
    """Bad input: reported on one line, exit code 2."""


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("scenario")
    source = g.add_mutually_exclusive_group()
    source.add_argument(
        "--scenario",
        metavar="FILE",
        help="YAML scenario (default: built-in reference scenario, "
        "identical to config/default.yaml)",
    )
    source.add_argument(
        "--preset",
        choices=presets.NAMES,
        help="a named setting (docs/PARAMETERS.md): reference (config/default.yaml), paper "
        "(config/paper.yaml: the paper's law, no caps, dt 1e-4), calibrated "
        "(config/paper_calibrated.yaml: its unknowns fitted, round 2), paper_fit "
        "(config/paper_fit.yaml: fitted again with the threshold asked, round 3) or stress",
    )
    g.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a dotted key, e.g. --set channel.p_fail=0.3 (repeatable)",
    )
    g.add_argument("--robots", type=int, help="= --set robots=N")
    g.add_argument("--p-fail", type=float, help="= --set channel.p_fail=P")
    g.add_argument("--noise-var", type=float, help="= --set channel.noise_var=ETA (a variance)")
    g.add_argument("--obstacles", type=int, help="= --set obstacles.count=K")
    g.add_argument("--duration", type=float, help="= --set duration=T [s]")
    g.add_argument("--dt", type=float, help="= --set dt=DT [s]")
    g.add_argument("--seed", type=int, help="= --set seed=S")
    g.add_argument("--ideal", action="store_true", help="ideal agents: no low-pass filter on u^c")


_FLAGS = {
    "robots": "robots",
    "p_fail": "channel.p_fail",
    "noise_var": "channel.noise_var",
    "obstacles": "obstacles.count",
    "duration": "duration",
    "dt": "dt",
    "seed": "seed",
}


def resolve_config(args) -> tuple[config.Config, str | None]:
    """The validated configuration and the scenario file's text (if any); raises UsageError."""
    try:
        overrides = dict(config.parse_set(s) for s in args.sets)
        for attr, key in _FLAGS.items():
            if getattr(args, attr) is not None:
                if key in overrides and overrides[key] != getattr(args, attr):
                    flag = "--" + attr.replace("_", "-")
                    print(
                        f"warning: {flag} {getattr(args, attr)} overrides --set "
                        f"{key}={overrides[key]}",
                        file=sys.stderr,
                    )
                overrides[key] = getattr(args, attr)
        if args.ideal:
            overrides["control.lowpass"] = False
        if getattr(args, "preset", None):
            cfg, text = presets.load(args.preset, **overrides), presets.text(args.preset)
        else:
            text = config.read_scenario_text(args.scenario) if args.scenario else None
            cfg = config.load(args.scenario, overrides)
        scenario.generate(
            cfg
        )  # a placement that cannot be drawn is bad input, found before any work
    except (config.ConfigError, scenario.ScenarioError) as exc:
        raise UsageError(str(exc)) from None
    for warning in cfg.warnings():
        print(f"warning: {warning}", file=sys.stderr)
    return cfg, text


def check_writable(path: str, file_needed: str | None = None) -> Path:
    """Fail before the work starts if an output cannot be written, or could only be written by
    destroying what is there (``files.output_kind``). ``file_needed``: the output must be a
    regular file, and why (e.g. "a recording"); else a device or FIFO is written in place."""
    try:
        kind = files.output_kind(path)
        if file_needed:
            files.require_file(path, file_needed)
    except files.OutputFileError as exc:
        raise UsageError(str(exc)) from None
    p = Path(path)
    if kind == files.STREAM:
        if not os.access(p, os.W_OK):
            raise UsageError(f"output {path!r}: not writable")
        return p
    parent = files.final_path(p).parent
    if not parent.is_dir():
        raise UsageError(f"output {path!r}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UsageError(f"output {path!r}: not writable")
    return p


def check_no_partial(path) -> None:
    """Fail before the work starts if a recording at ``path`` would grow where an earlier one was
    cut (``<path>.partial``): that file may be the only record of its run, and is never
    overwritten."""
    partial = files.partial_path(files.final_path(path))
    if os.path.lexists(partial):
        raise UsageError(
            f"{partial} exists: the record of a run that did not finish, or of one running now; "
            "it is kept: move it away or record elsewhere"
        )


def lock_outputs(outputs: dict[str, str | Path | None]):
    """Every file output (flag -> path) locked for the command's life, each on the file it names
    (``files.OutputLock``): another command writing one of them now is refused. Returns the
    context (an ExitStack) that holds them."""
    import contextlib

    stack = contextlib.ExitStack()
    try:
        for what, path in outputs.items():
            if path is not None and files.output_kind(path) == files.FILE:
                stack.enter_context(files.OutputLock(path, what))
    except files.OutputFileError as exc:
        stack.close()
        raise UsageError(str(exc)) from None
    return stack


def check_distinct(outputs: dict[str, str | Path | None]) -> None:
    """Fail before the work starts if two outputs of the command (flag -> path) are one file."""
    try:
        files.check_distinct(outputs)
    except files.OutputFileError as exc:
        raise UsageError(str(exc)) from None


def check_space(path: Path, needed: int) -> None:
    """Fail before the work starts if the output's file system cannot hold about ``needed``
    bytes."""
    parent = path.parent if str(path.parent) else Path(".")
    # an earlier file at the final name is only replaced once the new one is complete (files.py),
    # so its space does not count as free
    free = shutil.disk_usage(parent).free
    if free < needed:
        raise UsageError(
            f"output {str(path)!r}: the recording needs about {needed / 2**20:.1f} MiB and only "
            f"{free / 2**20:.1f} MiB are free on that file system"
        )


LARGE_BYTES = 4 << 30  # more memory than this for one batch is asked for with --allow-large
LONG_S = 600.0  # work estimated longer than this is announced up front
# [ns of CPU] the compiled kernel's cost, for up-front estimates only: a conservative fit of the
# figures measured on this kind of machine (docs/BENCHMARKS.md, "Work estimates"). Per robot-step
# (the law, radio, monitor; each robot's law sums over its neighbours, hence a term per robot):
STEP_NS = 150.0
STEP_NS_PER_ROBOT = 40.0
# per chunk of the spectrum of u^c and low DFT bin (kernel.Spectrum's flush; a term per channel)
BIN_NS = 40.0
BIN_NS_PER_ROBOT = 15.0


def add_rosbag2(parser) -> None:
    parser.add_argument(
        "--rosbag2",
        action="store_true",
        help="write the recording as a rosbag2 folder, as `ros2 bag record -s mcap -o OUT` lays "
        "it out: OUT/OUT_0.mcap and OUT/metadata.yaml (OUT: --out without .mcap; a new folder)",
    )


def make_bag_folder(out: str) -> tuple[Path, Path]:
    """--rosbag2: (the new bag folder, the MCAP inside it) for ``--out``; the folder must not
    exist (UsageError), its parent must be writable."""
    from ..recording import rosbag2

    folder, inner = rosbag2.layout(out)
    try:
        rosbag2.make_folder(folder)
    except files.OutputFileError as exc:
        raise UsageError(str(exc)) from None
    check_writable(str(inner))  # in the new folder
    return folder, inner


def remove_if_empty(folder: Path | None) -> None:
    """Undo ``make_bag_folder`` when a later check refuses the run (nothing was written)."""
    if folder is not None:
        with contextlib.suppress(OSError):
            folder.rmdir()


def add_foxglove(parser, who: str) -> None:
    parser.add_argument(
        "--foxglove",
        type=port_number,
        nargs="?",
        const=8765,
        default=None,
        metavar="PORT",
        help=f"a live view for the Foxglove app: {who} over the Foxglove WebSocket protocol on "
        "ws://127.0.0.1:PORT (default 8765; 0: a free port, printed; every interface with "
        "--network)",
    )


def port_number(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port}: a port is 0..65535")
    return port


def add_allow_large(parser) -> None:
    parser.add_argument(
        "--allow-large",
        action="store_true",
        help=f"run work past the up-front bounds (a batch needing over {LARGE_BYTES >> 30} GiB, "
        "a grid of more cells than sweep allows)",
    )


def check_memory(
    cfg,
    runs: int,
    recorded: int = 0,
    samples: int = 0,
    allow_large: bool = False,
    fewer: str = "--seeds (a sweep batches them)",
) -> None:
    """Fail before the work starts if a batch of ``runs`` would not fit in the memory available,
    or needs more than LARGE_BYTES without ``allow_large``; ``fewer`` names what to lower."""
    from ..sim import batch

    needed = batch.memory_bytes(cfg, runs, recorded, samples)
    available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    what = (
        f"{runs} run(s) of {cfg.robots} robots x {cfg.steps} steps need about "
        f"{needed / 2**30:.1f} GiB"
    )
    if needed > 0.8 * available:
        raise UsageError(
            f"{what} and {available / 2**30:.1f} GiB are available: give fewer {fewer}, a larger "
            "--dt or a shorter --duration"
        )
    if needed > LARGE_BYTES and not allow_large:
        raise UsageError(
            f"{what} (more than {LARGE_BYTES >> 30} GiB): pass --allow-large to run it anyway, or "
            f"give fewer {fewer}, a larger --dt or a shorter --duration"
        )


HUGE_S = 24 * 3600.0  # work estimated longer than this needs --allow-large


def work_seconds(runs_and_configs, cores: int | None = None) -> tuple[float, float]:
    """(robot-steps, estimated wall seconds) of ``[(runs, cfg), ...]`` on ``cores`` (this
    machine's by default): STEP_NS + STEP_NS_PER_ROBOT N per robot-step, and BIN_NS +
    BIN_NS_PER_ROBOT N per chunk and low bin of the spectrum of u^c. Its chunks are short enough
    for the highest bin below the cut-off (``kernel.spectrum_chunk``) and the bins grow with the
    mission's length, so that term grows with the square of the duration."""
    from ..core import metrics
    from ..sim import kernel

    cores = cores or usable_cores()
    robot_steps = cpu_ns = 0.0
    for runs, cfg in runs_and_configs:
        n, steps = cfg.robots, cfg.steps
        bins = metrics.low_bins(steps, cfg.dt) + 1
        flushes = math.ceil(steps / kernel.spectrum_chunk(steps, bins)) * bins
        robot_steps += float(runs) * n * steps
        per_run = n * steps * (STEP_NS + STEP_NS_PER_ROBOT * n)
        cpu_ns += float(runs) * (per_run + flushes * (BIN_NS + BIN_NS_PER_ROBOT * n))
    return robot_steps, cpu_ns * 1e-9 / cores


def usable_cores() -> int:
    """The cores this process may run on (its affinity, which a container or taskset narrows)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_work(verb: str, runs_and_configs, allow_large: bool = False) -> None:
    """Refuse work estimated at over HUGE_S unless ``allow_large``; announce on stderr any over
    LONG_S (``work_seconds``)."""
    cores = usable_cores()
    robot_steps, seconds = work_seconds(runs_and_configs, cores)
    rate = robot_steps / seconds if seconds > 0 else float("inf")
    what = (
        f"{robot_steps:.3g} robot-steps, about {_duration(seconds)} at ~{rate / 1e6:.2g} M "
        f"robot-steps/s on {cores} core{'' if cores == 1 else 's'}"
    )
    if seconds > HUGE_S and not allow_large:
        raise UsageError(
            f"{verb}: {what}: pass --allow-large to run it anyway, or give fewer seeds or trials, "
            "a larger --dt or a shorter --duration"
        )
    if seconds > LONG_S:
        print(f"{verb}: {what}; progress follows on stderr", file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    if seconds < 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 10 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.3g} days"


def non_negative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{config.quote(text)} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} must be >= 0")
    return v


DOMAIN_IDS = range(0, 233)  # the ROS 2 domain ids Fast DDS maps to valid ports


def domain_id(text: str) -> int:
    v = non_negative_int(text)
    if v not in DOMAIN_IDS:
        raise argparse.ArgumentTypeError(f"{v} must be in 0..{DOMAIN_IDS[-1]}")
    return v


def env_domain_id() -> int | None:
    """ROS_DOMAIN_ID from the environment, validated (None when unset)."""
    text = os.environ.get("ROS_DOMAIN_ID")
    if text is None or text == "":
        return None
    try:
        return domain_id(text)
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"ROS_DOMAIN_ID={config.quote(text)}: {exc}") from None


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be >= 1")
    return v


PROGRESS_EVERY_S = 10.0  # a line this often where stderr is not a terminal


def progress_printer(label: str):
    """A progress callback ``show(done, total)``: one updating line on a terminal's stderr;
    elsewhere (a log, CI) a line every PROGRESS_EVERY_S, so long work is never silent."""
    tty = sys.stderr.isatty()
    last = [time.monotonic()]

    def show(done, total):
        now = time.monotonic()
        if tty:
            sys.stderr.write(f"\r{label}: step {done}/{total} ({100 * done / total:.0f} %)")
            if done == total:
                sys.stderr.write("\n")
        elif now - last[0] >= PROGRESS_EVERY_S and done < total:
            last[0] = now
            sys.stderr.write(f"{label}: step {done}/{total} ({100 * done / total:.0f} %)\n")
        sys.stderr.flush()

    return show
