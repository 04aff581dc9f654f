"""Calibration of the parameters the paper does not give against the numbers it prints.

The paper (Battagello & Ribeiro) gives no gains, but it prints numbers read off two single runs,
one
with p_fail = 0.2 and one with eta = 0.5 (``PUBLISHED``). ``conn-maint calibrate`` searches the
unknown parameters (``SPACE``, with the reason for each range) with optuna's TPE sampler for the
parameter set whose runs, over many seeds, have medians closest to those numbers, in the paper's
literal setting (``config/paper.yaml``: no caps, dt = 1e-4, filter on). The paper's runs are single
draws, so the fit is to the distribution over seeds, not to one seed. Teams that split (or whose
numbers diverge) are penalised: the paper's runs stayed connected.

The study is resumable (an optuna journal file), shows progress on a terminal, evaluates candidates
in parallel on local processes or a Dask cluster (ask/tell), and writes the fitted preset
(``config/paper_fit.yaml``) and ``docs/CALIBRATION.md`` (each published number, ours with its
90 % range, the residual). Round 2's fit is the ``calibrated`` preset (docs/calibration/ROUND2.md).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .. import files
from ..core import config

PAPER_PRESET = "config/paper.yaml"
RECORD_EVERY = 10  # trace samples every 10 steps of dt = 1e-4: 1 ms, finer than any printed time
SCENARIOS = {"pfail0.2": {"channel.p_fail": 0.2}, "eta0.5": {"channel.noise_var": 0.5}}


@dataclass(frozen=True)
class Threshold:
    """The paper's threshold as a constraint on P(split) (finding: connected at p_fail 0.3, lost
    at 0.4): at most ``most`` or at least ``least`` of the teams split."""

    scenario: str
    p_fail: float
    least: float = 0.0
    most: float = 1.0

    def shortfall(self, split: float) -> float:
        return max(0.0, self.least - split) + max(0.0, split - self.most)


THRESHOLD = [Threshold("pfail0.3", 0.3, most=0.0), Threshold("pfail0.4", 0.4, least=0.5)]
THRESHOLD_WEIGHT = 50.0  # per squared shortfall of P(split): the paper's headline finding
SPREAD_WEIGHT = 3.0  # the eta = 0.5 spread of the final estimates, the estimator's sensitivity
SPREAD = ("est_final_min", "est_final_max")


@dataclass(frozen=True)
class Target:
    scenario: str
    name: str  # the feature (see ``features``)
    paper: float
    what: str  # the paper's words
    kind: str = "value"  # value (relative residual), time (seconds), log (decades)


PUBLISHED = [
    Target("pfail0.2", "l2_t0", 4.40, "lambda2 at t = 0"),
    Target("pfail0.2", "l2_plateau", 2.32, "plateau of lambda2 from 0.44 to 1.07 s"),
    Target("pfail0.2", "t_enter", 1.07, "agents start crossing the obstacles", "time"),
    Target("pfail0.2", "l2_enter", 2.27, "lambda2 entering the obstacles"),
    Target("pfail0.2", "t_leave", 3.91, "agents leave the obstacle region", "time"),
    Target("pfail0.2", "l2_leave", 1.68, "lambda2 leaving the obstacles"),
    Target("pfail0.2", "l2_min", 0.91, "minimum of lambda2"),
    Target("pfail0.2", "t_min", 2.53, "time of the minimum", "time"),
    Target("pfail0.2", "l2_final", 2.01, "lambda2 at t = 5 s"),
    Target("pfail0.2", "est_final", 2.26, "estimates at t = 5 s"),
    Target("pfail0.2", "est_t0", 10.17, "estimates at t = 0"),
    Target("pfail0.2", "est_peak", 14.9, "peak of the estimates"),
    Target("pfail0.2", "t_est_peak", 0.02, "time of the estimates' peak", "time"),
    Target("eta0.5", "l2_t0", 4.00, "lambda2 at t = 0"),
    Target("eta0.5", "l2_early_max", 4.52, "early maximum of lambda2"),
    Target("eta0.5", "t_early_max", 0.13, "time of the early maximum", "time"),
    Target("eta0.5", "t_enter", 1.04, "agents start crossing the obstacles", "time"),
    Target("eta0.5", "l2_enter", 3.32, "lambda2 entering the obstacles"),
    Target("eta0.5", "t_leave", 3.63, "agents finish crossing", "time"),
    Target("eta0.5", "l2_leave", 3.88, "lambda2 leaving the obstacles"),
    Target("eta0.5", "l2_final", 3.12, "lambda2 at t = 5 s"),
    Target("eta0.5", "est_final_min", 0.62, "lowest estimate at t = 5 s"),
    Target("eta0.5", "est_final_max", 6.89, "highest estimate at t = 5 s"),
    Target("eta0.5", "est_max", 9.05, "highest estimate over the run"),
    Target("eta0.5", "uc_early", 88.2, "local maximum of u^c near 0.07 s", "log"),
    Target("eta0.5", "uc_max", 3069.0, "global maximum of u^c (near 0.52 s)", "log"),
    Target("eta0.5", "uc_obstacles", 275.0, "local maximum of u^c near 3.13 s", "log"),
    Target("eta0.5", "uc_late", 50.4, "local maximum of u^c near 4.98 s", "log"),
]
TIME_SCALE = 0.25  # [s] a time off by this much weighs as a value off by 100 %
SPLIT_PENALTY = 50.0  # per unit of P(disconnect) of the traced runs: the paper's stayed connected


@dataclass(frozen=True)
class Param:
    key: str
    lo: float
    hi: float
    log: bool
    why: str


SPACE = [
    Param("estimator.k2", 1.0, 30.0, True, "Laplacian gain of nu: sets how fast nu aligns"),
    Param(
        "k3_over_k2", 14.9, 40.0, False, "estimates never exceed k3/k2; the paper's peak is 14.9"
    ),
    Param(
        "k1_over_k2n",
        0.2,
        20.0,
        True,
        "k1 / (k2 N): the mean-mode gain; failure sensitivity sets in near k1 = k2 N (measured "
        "onset between 1.04 and 1.31 of it on the calibrated preset)",
    ),
    Param(
        "estimator.gamma",
        50.0,
        2000.0,
        True,
        "consensus tracking rate; Euler at dt 1e-4 allows it",
    ),
    Param("estimator.kp", 1.0, 200.0, True, "PI consensus proportional gain"),
    Param("estimator.ki", 1.0, 300.0, True, "PI consensus integral gain"),
    Param("control.kappa", 0.05, 30.0, True, "gain of u^c (the paper's gamma_i, not printed)"),
    Param("control.epsilon", 0.05, 1.0, True, "connectivity threshold (related code: 0.2..0.25)"),
    Param("control.bias_k", 1.2, 5.0, False, "k > 1 of the frozen bias"),
    Param("control.u_max", 5.0, 100.0, True, "bound of u^d (the paper: bounded, no value)"),
    Param("formation.radius", 5.0, 9.0, False, "pentagon size: its lambda2 is the final lambda2"),
    Param("init.spread", 4.0, 12.0, False, "initial square: lambda2 at t = 0 is about 4.0..4.4"),
    Param("estimator.nu_init", 0.1, 2.0, True, "initial spread of nu: the estimates' first peak"),
    Param(
        "migration.vx",
        4.0,
        14.0,
        False,
        "migration speed: entering at ~1.05 s, leaving ~3.6..3.9 s",
    ),
    Param(
        "obstacles.x_min",
        4.0,
        20.0,
        False,
        "where the obstacle field starts (the team starts at x = 0)",
    ),
    Param("region_width", 15.0, 35.0, False, "length of the obstacle field along the migration"),
    Param("obstacles.gain", 1.0, 50.0, True, "peak repulsion of one obstacle"),
    Param("obstacles.sensing_radius", 0.5, 4.0, False, "avoidance radius"),
]


READING = "receiver.estimator_input"  # the reading of the failure model: a categorical dimension
READINGS = ("received", "clean", "own", "gradient_noise")
# searched, but written as estimator.k3, estimator.k1 and obstacles.x_max
DERIVED = ("k3_over_k2", "k1_over_k2n", "region_width")


def candidate_config(base: config.Config, params: dict) -> config.Config:
    """The preset with a candidate's values (k3 from its ratio to k2, k1 from its ratio to k2 N,
    the field's end from its start and length, the reading as given)."""
    sets = {k: v for k, v in params.items() if k not in DERIVED}
    sets["estimator.k3"] = params["k3_over_k2"] * params["estimator.k2"]
    if "k1_over_k2n" in params:
        sets["estimator.k1"] = params["k1_over_k2n"] * params["estimator.k2"] * base.robots
    if "region_width" in params:
        sets["obstacles.x_max"] = params["obstacles.x_min"] + params["region_width"]
    return base.replace(**sets)


def params_of(cfg: config.Config) -> dict:
    """A configuration as a point of the search space (the warm start from a fitted preset)."""
    flat = config.flatten(cfg)
    out = {p.key: float(flat[p.key]) for p in SPACE if p.key not in DERIVED}
    out["k3_over_k2"] = flat["estimator.k3"] / flat["estimator.k2"]
    out["k1_over_k2n"] = flat["estimator.k1"] / (flat["estimator.k2"] * cfg.robots)
    out["region_width"] = flat["obstacles.x_max"] - flat["obstacles.x_min"]
    out[READING] = flat[READING]
    for p in SPACE:  # a fitted value at the edge of a range that moved stays inside it
        out[p.key] = min(max(out[p.key], p.lo), p.hi)
    return out


def _first(mask: np.ndarray, t: np.ndarray) -> float:
    idx = np.nonzero(mask)[0]
    return float(t[idx[0]]) if len(idx) else math.nan


def _at(t: np.ndarray, x: np.ndarray, when: float) -> float:
    return float(x[np.argmin(np.abs(t - when))]) if math.isfinite(when) else math.nan


def _window_max(t, x, lo, hi) -> float:
    sel = (t >= lo) & (t <= hi)
    return float(np.max(x[sel])) if np.any(sel) else math.nan


def features(cfg: config.Config, t: np.ndarray, tr: dict, s: int) -> dict:
    """The published quantities of run ``s`` of a trace (arrays of ``batch.Trace``)."""
    l2 = tr["lambda2"][:, s]
    est = tr["estimates"][:, s]
    x = tr["positions"][:, s, :, 0]
    uc = np.linalg.norm(tr["u_c"][:, s], axis=-1).max(axis=1)  # the largest robot's |u^c|
    ob = cfg.obstacles
    t_enter = _first(x.max(axis=1) >= ob.x_min, t)
    t_leave = _first(x.min(axis=1) >= ob.x_max, t)
    early = t <= 0.5
    i_min = int(np.argmin(l2))
    i_peak = int(np.argmax(est.max(axis=1)))
    i_early = int(np.argmax(np.where(early, l2, -np.inf)))
    return dict(
        l2_t0=float(l2[0]),
        l2_plateau=float(np.median(l2[(t >= 0.44) & (t <= 1.07)])),
        t_enter=t_enter,
        l2_enter=_at(t, l2, t_enter),
        t_leave=t_leave,
        l2_leave=_at(t, l2, t_leave),
        l2_min=float(l2[i_min]),
        t_min=float(t[i_min]),
        l2_final=float(l2[-1]),
        est_final=float(est[-1].mean()),
        est_t0=float(est[0].mean()),
        est_peak=float(est[i_peak].max()),
        t_est_peak=float(t[i_peak]),
        l2_early_max=float(l2[i_early]),
        t_early_max=float(t[i_early]),
        est_final_min=float(est[-1].min()),
        est_final_max=float(est[-1].max()),
        est_max=float(est.max()),
        uc_early=_window_max(t, uc, 0.02, 0.2),
        uc_max=float(uc.max()),
        uc_obstacles=_window_max(t, uc, 2.8, 3.5),
        uc_late=_window_max(t, uc, 4.7, 5.0),
    )


def evaluate(cfg_dict: dict, seeds: list[int]) -> dict:
    """Every scenario of a candidate over ``seeds``: per feature the values over seeds, and the
    share
    of runs that split or diverged. Picklable (a worker process or a Dask task runs it)."""
    from ..sim import batch

    cfg = config.from_dict(cfg_dict).validate()
    out = {}
    for name, sets in SCENARIOS.items():
        c = cfg.replace(**sets)
        res = batch.simulate(c, seeds, record_runs=range(len(seeds)), record_every=RECORD_EVERY)
        tr = res.trace.arrays()
        feats = [features(c, tr["t"], tr, s) for s in range(len(seeds))]
        bad = ~res.connected | res.diverged
        out[name] = dict(
            values={k: [f[k] for f in feats] for k in feats[0]}, split=float(np.mean(bad))
        )
    for th in THRESHOLD:  # only whether teams split: no trace
        res = batch.simulate(cfg.replace(**{"channel.p_fail": th.p_fail}), seeds)
        out[th.scenario] = dict(split=float(np.mean(~res.connected | res.diverged)))
    return out


def residual(target: Target, ours: float) -> float:
    if not math.isfinite(ours):
        return 10.0
    if target.kind == "time":
        return (ours - target.paper) / TIME_SCALE
    if target.kind == "log":
        return math.log10(max(ours, 1e-6) / target.paper)
    return (ours - target.paper) / max(abs(target.paper), 1.0)


def median(values) -> float:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if len(a) else math.nan


def terms(evaluation: dict) -> dict[str, float]:
    """The objective's parts: the published numbers (squared residuals of the seeds' medians,
    the eta = 0.5 spread weighted SPREAD_WEIGHT), the traced runs' splits (SPLIT_PENALTY per unit
    of P(split)) and the threshold (THRESHOLD_WEIGHT per squared shortfall)."""
    numbers = spread = 0.0
    for tg in PUBLISHED:
        r2 = residual(tg, median(evaluation[tg.scenario]["values"][tg.name])) ** 2
        if tg.scenario == "eta0.5" and tg.name in SPREAD:
            spread += SPREAD_WEIGHT * r2
        else:
            numbers += r2
    splits = SPLIT_PENALTY * sum(evaluation[name]["split"] for name in SCENARIOS)
    threshold = 0.0
    for th in THRESHOLD:
        if th.scenario in evaluation:
            threshold += THRESHOLD_WEIGHT * th.shortfall(evaluation[th.scenario]["split"]) ** 2
    return dict(numbers=numbers, spread=spread, splits=splits, threshold=threshold)


def loss(evaluation: dict) -> float:
    """The objective: the sum of ``terms``."""
    return sum(terms(evaluation).values())


def _distributions(readings=READINGS):
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    dists = {p.key: FloatDistribution(p.lo, p.hi, log=p.log) for p in SPACE}
    dists[READING] = CategoricalDistribution(list(readings))
    return dists


def warm_start(study, start: config.Config, readings=READINGS, source: str = "") -> int:
    """An empty study first evaluates ``start`` (a fitted preset, from file ``source``) under
    every reading searched, and keeps where it came from for its report; returns how many
    trials were queued."""
    if study.trials:
        return 0
    point = params_of(start)
    for reading in readings:
        study.enqueue_trial({**point, READING: reading})
    if source:
        study.set_user_attr("warm_start", source)
    return len(readings)


SAMPLERS = ("tpe", "cmaes")
SAMPLER_TEXT = {
    "tpe": "optuna TPE (multivariate, seed 0)",
    "cmaes": "optuna CMA-ES (seed 0) on one reading, its mean starting at the warm start",
}


def sampler_text(study, sampler: str) -> str:
    """The report's sentence on the search: the sampler and the study's warm start."""
    warm = study.user_attrs.get("warm_start")
    where = f", warm-started from {warm} under each reading searched" if warm else ""
    return SAMPLER_TEXT[sampler] + where


def open_study(path: str | Path, seed: int = 0, sampler: str = "tpe", start: dict | None = None):
    """The optuna study journalled in ``path`` (created, or resumed where it stopped), searched by
    ``sampler``: TPE (multivariate; the reading a categorical dimension) or CMA-ES (continuous
    dimensions only: one reading at a time, its mean starting at ``start``, a point of the space,
    where given). Each sampler has a study of its own in the file."""
    import optuna

    return optuna.create_study(
        study_name=study_name(sampler),
        storage=_journal(path),
        sampler=_sampler(sampler, seed, start),
        direction="minimize",
        load_if_exists=True,
    )


def study_name(sampler: str) -> str:
    """Round 3's study of ``sampler`` in a journal (round 2's journals use other names)."""
    return "paper_calibration_round3" + ("" if sampler == "tpe" else f"_{sampler}")


def _sampler(name: str, seed: int, start: dict | None):
    import warnings

    import optuna

    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=20)
    x0 = None if start is None else {k: v for k, v in start.items() if k != READING}
    with warnings.catch_warnings():  # x0 is deprecated from optuna 4.9 (removal planned for 6)
        warnings.simplefilter("ignore", FutureWarning)
        return optuna.samplers.CmaEsSampler(x0=x0, seed=seed, n_startup_trials=0)


def run_study(
    study,
    base: config.Config,
    trials: int,
    seeds: list[int],
    submit,
    progress=None,
    readings=READINGS,
):
    """Ask, evaluate (``submit(cfg_dict, seeds) -> future``) and tell until ``trials`` trials are
    complete; candidates in flight at once = the executor's workers."""
    dists = _distributions(readings)
    done = len([t for t in study.trials if t.state.is_finished()])
    t0 = time.monotonic()
    while done < trials:
        batch_size = min(submit.width, trials - done)
        asked = [study.ask(dists) for _ in range(batch_size)]
        futures = [submit(candidate_config(base, t.params).to_dict(), seeds) for t in asked]
        for trial, fut in zip(asked, futures, strict=True):
            ev = fut.result()
            trial.set_user_attr("split", {k: v["split"] for k, v in ev.items()})
            trial.set_user_attr("terms", terms(ev))
            study.tell(trial, loss(ev))
            done += 1
            if progress:
                progress(done, trials, study.best_value, (time.monotonic() - t0))
    return study


class LocalExecutor:
    """Candidates evaluated in ``width`` worker processes (each with its share of the cores)."""

    def __init__(self, width: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        from .sweep import _worker_setup

        self.width = width
        threads = max(1, (os.cpu_count() or 1) // width)
        self.pool = ProcessPoolExecutor(
            max_workers=width,
            mp_context=mp.get_context("spawn"),
            initializer=_worker_setup,
            initargs=(os.getpid(), threads),
        )

    def __call__(self, cfg_dict, seeds):
        return self.pool.submit(evaluate, cfg_dict, seeds)

    def close(self, now: bool = False):
        """``now`` (interrupted): the evaluations in flight are ended, not waited for."""
        from .sweep import end_pool

        end_pool(self.pool, now)


class DaskExecutor:
    """Candidates evaluated on an existing Dask cluster, ``width`` at a time."""

    def __init__(self, scheduler: str, width: int):
        from distributed import Client

        self.client = Client(scheduler)
        self.width = width

    def __call__(self, cfg_dict, seeds):
        return self.client.submit(evaluate, cfg_dict, seeds, pure=False)

    def close(self, now: bool = False):
        if now:
            self.client.cancel(list(self.client.futures.values()), force=True)
        self.client.close()


def final_table(best_eval: dict) -> list[tuple]:
    """(target, paper, median, q05, q95, residual) of every published number."""
    rows = []
    for tg in PUBLISHED:
        v = np.asarray(best_eval[tg.scenario]["values"][tg.name], dtype=float)
        v = v[np.isfinite(v)]
        med = float(np.median(v)) if len(v) else math.nan
        lo, hi = np.quantile(v, [0.05, 0.95]) if len(v) else (math.nan, math.nan)
        rows.append((tg, tg.paper, med, float(lo), float(hi), residual(tg, med)))
    return rows


def write_config(path: str | Path, base_text: str, params: dict, header: str) -> None:
    """The paper preset with the fitted values, as YAML (the preset's own keys kept)."""
    data = yaml.safe_load(base_text) or {}
    cfg = candidate_config(config.from_dict(data).validate(), params)
    flat = config.flatten(cfg)
    keys = [p.key for p in SPACE if p.key not in DERIVED]
    for key in [*keys, "estimator.k3", "estimator.k1", "obstacles.x_max"]:
        group, name = key.split(".")
        data.setdefault(group, {})[name] = round(float(flat[key]), 6)
    data.setdefault("receiver", {})["estimator_input"] = flat[READING]
    text = header + yaml.safe_dump(data, sort_keys=False)
    config.from_dict(config.parse_scenario_text(text)).validate()  # what is written loads
    files.write_text(path, text)


def report(
    rows,
    best: dict,
    study,
    elapsed: float,
    command: str,
    seeds: int,
    eval_seeds: int,
    splits: dict,
    out_config: str = "config/paper_fit.yaml",
    sampler: str = "tpe",
) -> str:
    """docs/CALIBRATION.md."""
    n_trials = len([t for t in study.trials if t.state.is_finished()])
    lines = [
        "# Calibration of the unknown parameters against the paper's published numbers",
        "",
        f"Generated by `{command}` ({n_trials} evaluations of {seeds} seeds each, "
        f"{_study_span(study)}; this invocation {elapsed / 60:.1f} min on this 2-core machine; "
        f"the best re-evaluated over {eval_seeds} seeds below).",
        "Preset: `config/paper.yaml` (the paper's literal law: no caps, dt = 1e-4, filter on, one "
        f"common first estimate) with the fitted values; output `{out_config}`.",
        "",
        "Objective: the sum of squared residuals of the seeds' medians (values: relative to the "
        f"published number; times: in units of {TIME_SCALE} s; u^c peaks: in decades; the "
        f"eta = 0.5 spread of the final estimates weighted {SPREAD_WEIGHT:g}), plus "
        f"{SPLIT_PENALTY:g} per unit of the share of the two traced runs' teams that split or "
        "diverged (the paper's runs stayed connected), plus the threshold: "
        f"{THRESHOLD_WEIGHT:g} per squared shortfall of P(split) at p_fail 0.3 from 0 and at "
        "0.4 from at least 0.5 (the paper: connected at 0.3, lost at 0.4). The reading of the "
        f"failure model ({READING}) is a categorical dimension; k1 is searched as k1 / (k2 N). "
        "Held out of the fit: findings 5 and 7 and every other p_fail cell. Sampler: "
        f"{sampler_text(study, sampler)}; resumable journal.",
        "",
        "Features, as measured on a trace sampled every 1 ms: entering = the first robot reaches "
        "the obstacle region's x_min, leaving = the last robot passes its x_max; u^c = the "
        "largest "
        "robot's raw |u^c|; windows for the local maxima of u^c: 0.02-0.2 s, 2.8-3.5 s, 4.7-5.0 "
        "s.",
        "",
        f"Best objective {study.best_value:.3f}; share of runs that split: "
        + ", ".join(f"{k} {v:.2f}" for k, v in splits.items())
        + ".",
        "",
        *reading_table(study),
        "",
        *threshold_table(study),
        "",
        "| run | published number | paper | ours: median [5 %, 95 %] over seeds | residual |",
        "|---|---|---|---|---|",
    ]
    for tg, paper, med, lo, hi, res in rows:
        lines.append(
            f"| {tg.scenario} | {tg.what} | {paper:g} | {med:.3g} [{lo:.3g}, {hi:.3g}] "
            f"| {res:+.2f} |"
        )
    lines += [
        "",
        "## The fitted values and their ranges",
        "",
        "| key | fitted | range searched | why this range |",
        "|---|---|---|---|",
    ]
    for p in SPACE:
        lines.append(
            f"| {p.key} | {best[p.key]:.4g} | [{p.lo:g}, {p.hi:g}]{' (log)' if p.log else ''}"
            f" | {p.why} |"
        )
    lines.append(
        f"| {READING} | {best[READING]} | {', '.join(READINGS)} | the reading of the failure "
        "model (docs/PARAMETERS.md) |"
    )
    lines += ["", "## What does not match, and why", "", *mismatch_notes(rows), ""]
    return "\n".join(lines)


def _study_span(study) -> str:
    """How long the study's evaluations took, first start to last end, over its invocations."""
    times = [(t.datetime_start, t.datetime_complete) for t in study.trials if t.datetime_complete]
    if not times:
        return "no evaluation timed"
    span = max(b for _, b in times) - min(a for a, _ in times)
    return f"its evaluations spanning {span.total_seconds() / 60:.0f} min"


def reading_table(study) -> list[str]:
    """Per reading of the failure model: its evaluations and its best trial's objective, terms and
    splits (over the search seeds)."""
    lines = [
        "The best point of each reading (over the search seeds):",
        "",
        "| reading | evaluations | objective | numbers | spread | splits | threshold | P(split) "
        "p_fail 0.3 / 0.4 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    done = [t for t in study.trials if t.value is not None]
    for reading in READINGS:
        mine = [t for t in done if t.params.get(READING) == reading]
        if not mine:
            lines.append(f"| {reading} | 0 | - | - | - | - | - | - |")
            continue
        best = min(mine, key=lambda t: t.value)
        tm, sp = best.user_attrs.get("terms", {}), best.user_attrs.get("split", {})
        parts = " | ".join(f"{tm.get(k, math.nan):.3g}" for k in TERMS)
        at = " / ".join(f"{sp.get(th.scenario, math.nan):.2f}" for th in THRESHOLD)
        lines.append(f"| {reading} | {len(mine)} | {best.value:.3f} | {parts} | {at} |")
    return lines


TERMS = ("numbers", "spread", "splits", "threshold")


def load_study(path: str | Path, sampler: str = "tpe"):
    """The round-3 study journalled at ``path``, read and left as it is (``open_study`` would
    append to the journal); None where the file is absent."""
    import optuna

    if not Path(path).is_file():
        return None
    return optuna.load_study(study_name=study_name(sampler), storage=_journal(path))


def _journal(path: str | Path):
    """The optuna journal storage in file ``path`` (optuna's own logging kept to warnings)."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return JournalStorage(JournalFileBackend(str(path)))


def splits_by_trial(study) -> list[dict]:
    """P(split) per scenario of every finished evaluation."""
    return [t.user_attrs["split"] for t in study.trials if "split" in t.user_attrs]


def meets_threshold(split: dict) -> bool:
    """The paper's threshold: no split at p_fail 0.3, at least half at 0.4 (``THRESHOLD``)."""
    return all(th.shortfall(split[th.scenario]) == 0.0 for th in THRESHOLD)


def threshold_table(study) -> list[str]:
    """Per reading, over every evaluation (not only the best): how close any point came to the
    paper's threshold (P(split) 0 at p_fail 0.3, >= 0.5 at 0.4) and what the eta = 0.5 run's
    teams did meanwhile (the paper: connected), all over the search seeds."""
    lines = [
        "The threshold over every evaluation of each reading (P(split) over the search seeds):",
        "",
        "| reading | evaluations | largest P(0.4) where P(0.3) = 0 | largest P(0.4) - P(0.3) "
        "(P at 0.3, 0.4; eta 0.5 split share there) | lowest eta 0.5 split share | points "
        "with P(0.3) = 0 and P(0.4) >= 0.5 |",
        "|---|---|---|---|---|---|",
    ]
    done = [t for t in study.trials if t.value is not None and "split" in t.user_attrs]
    low, high = (th.scenario for th in THRESHOLD)
    for reading in READINGS:
        splits = [t.user_attrs["split"] for t in done if t.params.get(READING) == reading]
        if not splits:
            continue
        clean = [s[high] for s in splits if s[low] == 0.0]
        step = max(splits, key=lambda s: s[high] - s[low])
        hits = sum(meets_threshold(s) for s in splits)
        lines.append(
            f"| {reading} | {len(splits)} | {max(clean) if clean else math.nan:.2f} | "
            f"{step[high] - step[low]:.2f} ({step[low]:.2f}, {step[high]:.2f}; "
            f"{step['eta0.5']:.2f}) | {min(s['eta0.5'] for s in splits):.2f} | {hits} |"
        )
    return lines


# Why a published number resists the fit: analysis of this study's evaluations (the residuals
# themselves are computed; these sentences explain them and are kept beside the code they
# describe).
REASONS = {
    "uc_early": "the paper's u^c peaks need an estimate a hair above epsilon under the uncapped "
    "csch^2; in our evaluations that regime also splits teams (the first round of this study, "
    "with "
    "a split penalty of 20, reached peaks of 1e5 only in runs that split), and a split costs more "
    "than a missed peak because the paper's runs stayed connected",
    "est_peak": (
        "the estimates' first peak is bounded by k3/k2 and set by how fast z2 falls from its "
        "common start; fits that bring it down to 14.9 lose the plateau and the final estimate"
    ),
    "t_enter": (
        "one obstacle field and one migration speed serve both runs, whose crossings (1.07 to "
        "3.91 s and 1.04 to 3.63 s) differ; the fit trades the entering time against the leaving "
        "times"
    ),
    "l2_min": (
        "a valley as deep as 0.91 needs the obstacles to pull the team apart, and the gains that "
        "deepen it split teams under the uncapped law"
    ),
    "est_final_min": (
        "the spread of the final estimates under noise is set by the estimator gains, "
        "which the undisturbed numbers pin down"
    ),
}
REASONS.update(dict.fromkeys(("uc_max", "uc_obstacles", "uc_late"), REASONS["uc_early"]))
REASONS.update(
    est_max=REASONS["est_peak"],
    est_final_max=REASONS["est_final_min"],
    t_leave=REASONS["t_enter"],
    t_min=REASONS["l2_min"],
)


def mismatch_notes(rows) -> list[str]:
    """One line per published number the fit misses by more than half its scale, with the reason
    (REASONS) where one is known."""
    notes = []
    for tg, paper, med, _, _, res in rows:
        if abs(res) > 0.5:
            why = REASONS.get(tg.name)
            notes.append(
                f"- {tg.scenario}, {tg.what}: paper {paper:g}, ours {med:.3g} (residual "
                f"{res:+.2f})" + (f": {why}." if why else ".")
            )
    return notes or ["- every published number is matched within half of its scale."]


def progress_line(done, total, best, elapsed):
    if not sys.stderr.isatty():
        return
    rate = elapsed / max(done, 1)
    sys.stderr.write(f"\rcalibrate: trial {done}/{total}  best {best:.3f}  {rate:.1f} s/trial   ")
    sys.stderr.flush()
