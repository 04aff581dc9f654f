"""conn-maint calibrate: fit the parameters the paper does not give to the numbers it prints."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import common

HELP = "fit the unknown parameters to the paper's published numbers (optuna, resumable, parallel)"
QUICK = dict(trials=3, seeds=2, eval_seeds=2)


def add_arguments(parser) -> None:
    parser.add_argument(
        "--trials",
        type=common.positive_int,
        default=300,
        help="evaluations in the study (a resumed study runs up to this many)",
    )
    parser.add_argument(
        "--seeds",
        type=common.positive_int,
        default=12,
        help="seeds per evaluation (the fit is to the median over them)",
    )
    parser.add_argument(
        "--eval-seeds",
        type=common.positive_int,
        default=64,
        help="seeds of the final evaluation of the best parameters",
    )
    parser.add_argument(
        "--study",
        default="calibration.journal",
        metavar="FILE",
        help="optuna journal of the study: rerunning resumes it",
    )
    parser.add_argument(
        "--preset",
        default="config/paper.yaml",
        metavar="FILE",
        help="the preset whose unknown values are fitted",
    )
    parser.add_argument(
        "--out-config",
        default="config/paper_fit.yaml",
        metavar="FILE",
        help="where the fitted preset is written (the preset's YAML with the fitted values)",
    )
    parser.add_argument(
        "--out-doc",
        default="docs/CALIBRATION.md",
        metavar="FILE",
        help="where the fit's report is written (command, budget, objective terms, residuals)",
    )
    parser.add_argument(
        "--warm-start",
        default="config/paper_calibrated.yaml",
        metavar="FILE",
        help="a fitted preset a new study evaluates first, under every reading ('none': no warm "
        "start; a resumed study has its own history)",
    )
    parser.add_argument(
        "--readings",
        type=_readings,
        default=None,
        metavar="R,R",
        help="the readings of the failure model searched (receiver.estimator_input; default: "
        "all of received, clean, own, gradient_noise)",
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"a tiny budget ({QUICK}) to check that it runs"
    )
    parser.add_argument(
        "--workers",
        type=common.positive_int,
        default=1,
        help="candidates evaluated at once (each uses its share of the cores)",
    )
    parser.add_argument(
        "--executor",
        choices=["local", "dask"],
        default="local",
        help="where the candidates run: local processes, or a Dask cluster (--scheduler)",
    )
    parser.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (--executor dask)")
    parser.add_argument(
        "--sampler",
        choices=["tpe", "cmaes"],
        default="tpe",
        help="optuna's TPE (the reading a categorical dimension) or CMA-ES (one reading, given "
        "by --readings; its mean starts at the warm start); each has its own study in the journal",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampler")
    common.add_allow_large(parser)


def _readings(text: str) -> tuple[str, ...]:
    from ..studies import calibrate

    got = tuple(r.strip() for r in text.split(",") if r.strip())
    bad = [r for r in got if r not in calibrate.READINGS]
    if bad or not got:
        raise argparse.ArgumentTypeError(
            f"{text!r}: readings are {', '.join(calibrate.READINGS)} (comma-separated)"
        )
    return got


def main(args) -> int:
    from ..studies import calibrate

    preset_text, base = _check(args)
    args.readings = args.readings or calibrate.READINGS
    start = None if args.start is None else calibrate.params_of(args.start)
    study = calibrate.open_study(args.study, args.seed, args.sampler, start)
    if args.start is not None:
        queued = calibrate.warm_start(study, args.start, args.readings, args.warm_start)
        if queued:
            print(
                f"calibrate: warm start from {args.warm_start} ({queued} readings)",
                file=sys.stderr,
            )
    executor = (
        calibrate.DaskExecutor(args.scheduler, args.workers)
        if args.executor == "dask"
        else calibrate.LocalExecutor(args.workers)
    )
    t0 = time.monotonic()
    before = _finished(study)
    interrupted = True
    try:
        best, final = _fit(args, study, base, executor)
        interrupted = False
    except KeyboardInterrupt:
        print(
            f"\ncalibrate: interrupted; the study is in {args.study} (rerun to resume)",
            file=sys.stderr,
        )
        return 130
    finally:
        executor.close(now=interrupted)  # an interrupt ends the evaluations in flight at once
    elapsed = time.monotonic() - t0
    _write(args, study, preset_text, best, final, elapsed)
    print(
        f"calibrate: {_finished(study) - before} evaluations this time ({elapsed:.0f} s); best "
        f"{study.best_value:.3f}; wrote {args.out_config} and {args.out_doc}",
        file=sys.stderr,
    )
    return 0


def _check(args):
    """The preset's text and configuration, every output writable; raises UsageError."""
    from .. import files
    from ..core import config

    if args.quick:
        args.trials, args.seeds, args.eval_seeds = (
            QUICK["trials"],
            QUICK["seeds"],
            QUICK["eval_seeds"],
        )
    if args.executor == "dask" and not args.scheduler:
        raise common.UsageError("--executor dask needs --scheduler ADDRESS")
    if args.sampler == "cmaes" and (args.readings is None or len(args.readings) != 1):
        raise common.UsageError(
            "--sampler cmaes searches continuous dimensions only: name one reading with "
            "--readings R"
        )
    try:
        preset_text = config.read_scenario_text(files.check_regular(args.preset, "preset"))
        base = config.load(args.preset)
    except (config.ConfigError, files.InputFileError) as exc:
        raise common.UsageError(str(exc)) from None
    args.start = _warm_start(args, base)
    _check_budget(args, base)
    common.check_writable(args.out_config)
    common.check_writable(args.out_doc)
    common.check_writable(args.study, "the optuna study (a journal it appends to)")
    common.check_distinct(
        {
            "--out-config": args.out_config,
            "--out-doc": args.out_doc,
            "--study": args.study,
        }
    )
    return preset_text, base


def _warm_start(args, base):
    """The warm start's configuration (the preset's keys from the file over ``base``), or None."""
    from .. import files
    from ..core import config

    if args.warm_start == "none":
        return None
    try:
        text = config.read_scenario_text(files.check_regular(args.warm_start, "warm start"))
        return config.from_dict(config.parse_scenario_text(text)).validate()
    except (config.ConfigError, files.InputFileError) as exc:
        raise common.UsageError(f"--warm-start: {exc}") from None


def _check_budget(args, base) -> None:
    """The study's memory per evaluation and its work in all, before any work (common's bounds):
    trials x seeds of every scenario, then the final evaluation."""
    from ..studies import calibrate

    cfgs = [base.replace(**sets) for sets in calibrate.SCENARIOS.values()]
    seeds = max(args.seeds, args.eval_seeds)
    for cfg in cfgs:  # an evaluation records every run of the fit's runs
        samples = cfg.steps // calibrate.RECORD_EVERY + 1
        common.check_memory(
            cfg, seeds, seeds, samples, args.allow_large, "--seeds / --eval-seeds (one evaluation)"
        )
    cfgs += [base.replace(**{"channel.p_fail": th.p_fail}) for th in calibrate.THRESHOLD]
    runs = args.trials * args.seeds + args.eval_seeds
    common.check_work("calibrate", [(runs, c) for c in cfgs], allow_large=args.allow_large)


def _fit(args, study, base, executor):
    """Run the study to its budget; then the best candidate on the evaluation seeds."""
    from ..studies import calibrate

    calibrate.run_study(
        study,
        base,
        args.trials,
        list(range(args.seeds)),
        executor,
        calibrate.progress_line,
        args.readings,
    )
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    best = study.best_params
    final = executor(
        calibrate.candidate_config(base, best).to_dict(), list(range(args.eval_seeds))
    ).result()
    return best, final


def _write(args, study, preset_text, best, final, elapsed) -> None:
    """The fitted preset and CALIBRATION.md, each saying the command that made it."""
    from .. import files
    from ..studies import calibrate

    command = _command(args)
    rows = calibrate.final_table(final)
    splits = {k: v["split"] for k, v in final.items()}
    header = (
        f"# Fitted by `{command}` ({_finished(study)} evaluations; {args.out_doc}).\n"
        f"# The paper's literal law ({args.preset}) with the values the paper does not give.\n"
    )
    calibrate.write_config(args.out_config, preset_text, best, header)
    doc = calibrate.report(
        rows,
        best,
        study,
        elapsed,
        command,
        args.seeds,
        args.eval_seeds,
        splits,
        args.out_config,
        args.sampler,
    )
    files.write_text(args.out_doc, doc)


def _finished(study) -> int:
    return len([t for t in study.trials if t.state.is_finished()])


def _command(args) -> str:
    from ..studies.calibrate import READINGS

    if args.quick:
        parts = ["conn-maint calibrate --quick", f"--out-config {args.out_config}"]
        parts.append(f"--out-doc {args.out_doc}")
    else:
        parts = [
            "conn-maint calibrate",
            f"--trials {args.trials}",
            f"--seeds {args.seeds}",
            f"--eval-seeds {args.eval_seeds}",
            f"--study {Path(args.study).name}",
        ]
    if args.readings is not None and tuple(args.readings) != READINGS:
        parts.append(f"--readings {','.join(args.readings)}")
    if args.sampler != "tpe":
        parts.append(f"--sampler {args.sampler}")
    return " ".join(parts)
