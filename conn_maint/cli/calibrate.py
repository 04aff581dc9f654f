"""conn-maint calibrate: fit the parameters the paper does not give to the numbers it prints."""

from __future__ import annotations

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
        default="config/paper_calibrated.yaml",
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
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampler")
    common.add_allow_large(parser)


def main(args) -> int:
    from ..studies import calibrate

    preset_text, base = _check(args)
    study = calibrate.open_study(args.study, args.seed)
    executor = (
        calibrate.DaskExecutor(args.scheduler, args.workers)
        if args.executor == "dask"
        else calibrate.LocalExecutor(args.workers)
    )
    t0 = time.monotonic()
    before = len([t for t in study.trials if t.state.is_finished()])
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
        f"calibrate: {len(study.trials) - before} evaluations this time ({elapsed:.0f} s); best "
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
    try:
        preset_text = config.read_scenario_text(files.check_regular(args.preset, "preset"))
        base = config.load(args.preset)
    except (config.ConfigError, files.InputFileError) as exc:
        raise common.UsageError(str(exc)) from None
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


def _check_budget(args, base) -> None:
    """The study's memory per evaluation and its work in all, before any work (common's bounds):
    trials x seeds of every scenario, then the final evaluation."""
    from ..studies import calibrate

    cfgs = [base.replace(**sets) for sets in calibrate.SCENARIOS.values()]
    seeds = max(args.seeds, args.eval_seeds)
    for cfg in cfgs:  # an evaluation records every run it makes
        samples = cfg.steps // calibrate.RECORD_EVERY + 1
        common.check_memory(
            cfg, seeds, seeds, samples, args.allow_large, "--seeds / --eval-seeds (one evaluation)"
        )
    runs = args.trials * args.seeds + args.eval_seeds
    common.check_work("calibrate", [(runs, c) for c in cfgs], allow_large=args.allow_large)


def _fit(args, study, base, executor):
    """Run the study to its budget; then the best candidate on the evaluation seeds."""
    from ..studies import calibrate

    calibrate.run_study(
        study, base, args.trials, list(range(args.seeds)), executor, calibrate.progress_line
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
        f"# Fitted by `{command}` ({len(study.trials)} evaluations; docs/CALIBRATION.md).\n"
        f"# The paper's literal law ({args.preset}) with the values the paper does not give.\n"
    )
    calibrate.write_config(args.out_config, preset_text, best, header)
    doc = calibrate.report(
        rows, best, study, elapsed, command, args.seeds, args.eval_seeds, splits
    )
    files.write_text(args.out_doc, doc)


def _command(args) -> str:
    if args.quick:
        return (
            f"conn-maint calibrate --quick --out-config {args.out_config} --out-doc {args.out_doc}"
        )
    parts = [
        "conn-maint calibrate",
        f"--trials {args.trials}",
        f"--seeds {args.seeds}",
        f"--eval-seeds {args.eval_seeds}",
        f"--study {Path(args.study).name}",
    ]
    return " ".join(parts)
