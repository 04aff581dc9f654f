"""conn-maint bench async: does a team whose nodes each run on their own wall-clock timer (``run
--async``, latest values, nobody waits) behave as the model at the same radio period says?

The same seeds go through ``run --async`` and through the batch simulator; a larger batch gives
the model's P(disconnect) with a tight interval. Compared: P(disconnect) (Wilson 95 % intervals,
Fisher's exact test), and per seed the minimum lambda2 and the final estimate (means with 95 % t
intervals, and the paired differences). Also the ages of the pose and the inbox each async robot
tick used. The setting is one where failures matter: the stress preset (teams that clump and
split) with p_fail = 0.3. Prints (and with --out writes) a Markdown report; asserts nothing.
"""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np
from scipy import stats as sps

from .. import files
from ..core import metrics

PRESET = "stress"
SETTING = {"radio.period": 0.01, "channel.p_fail": 0.3}
MODEL_SEEDS = 1000


def _async_runs(cfg, seeds, log) -> list[dict]:
    from ..recording import summary
    from ..ros import supervisor

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            path = os.path.join(tmp, f"async_{seed}.mcap")
            res = supervisor.supervise(cfg.replace(seed=int(seed)), path, log=lambda s: None)
            if res.code != 0:
                raise RuntimeError(f"async mission of seed {seed} failed with exit {res.code}")
            s = summary.from_bag(path)
            rows.append(dict(s["runs"][0], ages=s["message_ages"], realtime=s["realtime"]))
            os.unlink(path)
            log(f"bench async: seed {seed}: connected {rows[-1]['connected']}")
    return rows


def _periods_old(ages: dict, cfg) -> float:
    """The mean age of the inputs an async tick used, in radio periods."""
    return 0.5 * (ages["pose_age_mean_s"] + ages["inbox_age_mean_s"]) / cfg.radio_tick


def _mean_ci(x) -> tuple[float, float, float]:
    x = np.asarray(x, dtype=float)
    half = sps.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)) if len(x) > 1 else np.nan
    return float(x.mean()), float(x.mean() - half), float(x.mean() + half)


def _proportion(runs) -> dict:
    k = sum(not r["connected"] for r in runs)
    lo, hi = metrics.wilson_interval(k, len(runs))
    return dict(disconnected=k, runs=len(runs), estimate=k / len(runs), ci95=[lo, hi])


def compare(async_runs: list[dict], same_seeds: list[dict], model: list[dict]) -> dict:
    pa, pb, pm = (_proportion(r) for r in (async_runs, same_seeds, model))
    table = [
        [pa["disconnected"], pa["runs"] - pa["disconnected"]],
        [pm["disconnected"], pm["runs"] - pm["disconnected"]],
    ]
    out = dict(
        p_disconnect=dict(
            async_=pa,
            batch_same_seeds=pb,
            batch_model=pm,
            fisher_p=float(sps.fisher_exact(table)[1]),
        )
    )
    for key in ("min_lambda2", "estimate_final"):
        a = [r[key] for r in async_runs]
        b = [r[key] for r in same_seeds]
        diff = np.subtract(a, b)
        out[key] = dict(
            async_=_mean_ci(a),
            batch=_mean_ci(b),
            paired_difference=_mean_ci(diff),
            paired_t_p=float(sps.ttest_rel(a, b).pvalue) if np.any(diff) else 1.0,
        )
    ages = [r["ages"] for r in async_runs]
    out["message_ages"] = {
        f"{kind}_age_{stat}_s": float(np.mean([g[f"{kind}_age_{stat}_s"] for g in ages]))
        if stat == "mean"
        else float(max(g[f"{kind}_age_{stat}_s"] for g in ages))
        for kind in ("pose", "inbox")
        for stat in ("mean", "max")
    }
    out["late_ticks"] = sum(r["realtime"]["late_ticks"] for r in async_runs)
    out["ticks"] = sum(r["realtime"]["ticks"] for r in async_runs)
    return out


def report(cfg, seeds: int, result: dict) -> str:
    p = result["p_disconnect"]

    def prop(x):
        lo, hi = x["ci95"]
        return f"{x['disconnected']}/{x['runs']} = {x['estimate']:.3f} [{lo:.3f}, {hi:.3f}]"

    def mean(x):
        return f"{x[0]:.4f} [{x[1]:.4f}, {x[2]:.4f}]"

    setting = ", ".join(f"{k} = {v:g}" for k, v in SETTING.items())
    lines = [
        "# Asynchronous nodes against the model",
        "",
        "Made by `conn-maint bench async "
        f"--async-seeds {seeds} --out docs/ASYNC.md`: preset `{PRESET}` with {setting}, "
        f"N = {cfg.robots}, {cfg.duration:g} s missions, dt = {cfg.dt:g} s; seeds 0 .. "
        f"{seeds - 1} "
        "through `conn-maint run --async` (every node on its own wall-clock timer, the newest "
        "values, nobody waiting) and through the batch simulator at the same radio period; the "
        f"model's P(disconnect) from {MODEL_SEEDS} batch seeds. 95 % intervals.",
        "",
        f"| | async runs | batch, same seeds | batch, {MODEL_SEEDS} seeds |",
        "|---|---|---|---|",
        f"| P(disconnect) | {prop(p['async_'])} | {prop(p['batch_same_seeds'])} | "
        f"{prop(p['batch_model'])} |",
    ]
    for key, label in (("min_lambda2", "min lambda2"), ("estimate_final", "final estimate")):
        r = result[key]
        lines.append(f"| mean {label} | {mean(r['async_'])} | {mean(r['batch'])} | |")
    lines += [
        "",
        f"- P(disconnect), async against the model: Fisher's exact test p = {p['fisher_p']:.3f}.",
    ]
    for key, label in (("min_lambda2", "min lambda2"), ("estimate_final", "final estimate")):
        r = result[key]
        lines.append(
            f"- {label}, async minus batch on the same seed: {mean(r['paired_difference'])} "
            f"(paired t test p = {r['paired_t_p']:.3g})."
        )
    a = result["message_ages"]
    lines += [
        f"- Ages of what an async robot tick used: pose mean {1e3 * a['pose_age_mean_s']:.1f} ms "
        f"(worst {1e3 * a['pose_age_max_s']:.0f} ms), inbox mean "
        f"{1e3 * a['inbox_age_mean_s']:.1f} ms (worst {1e3 * a['inbox_age_max_s']:.0f} ms), at a "
        f"radio period of {1e3 * cfg.radio_tick:g} ms. The world's own ticks: "
        f"{result['late_ticks']} of {result['ticks']} released more than "
        f"{1e3 * cfg.ros.late_tolerance:g} ms after their wall-clock deadline.",
        "",
        "Reading: the async runs differ from lockstep by construction (inputs one tick old or "
        "fresh, depending on the phase of the timers); agreement means the model's statistics "
        "hold for a team run this way, within these intervals. "
        f"The inputs a robot used were on average {_periods_old(a, cfg):.1f} radio periods old "
        f"and {result['late_ticks'] / max(result['ticks'], 1):.0%} of the world's ticks were "
        "late: where that is far above one period, the nodes did not hold the radio rate on this "
        "machine, and the agreement is for a team running that far behind its nominal rate.",
    ]
    return "\n".join(lines) + "\n"


def main(args) -> int:
    import sys

    from ..core import presets
    from ..sim import batch

    cfg = presets.load(PRESET, **SETTING, **{"ros.mode": "async"})
    seeds = range(args.async_seeds)
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if not args.json else (lambda s: None)
    runs = _async_runs(cfg, seeds, log)
    res = batch.simulate(cfg, seeds)
    same = [batch.run_summary(res, i) for i in range(len(seeds))]
    model = batch.simulate(cfg, range(MODEL_SEEDS)).summary()["runs"]
    if any(r["diverged"] for r in same + model):
        raise RuntimeError("a batch run diverged in the async comparison's setting")
    result = compare(runs, same, model)
    text = report(cfg, args.async_seeds, result)
    if args.out:
        files.write_text(args.out, text)
    print(json.dumps(result) if args.json else text)
    return 0
