"""The paper's findings (DESIGN.md section 4) measured by Monte Carlo in the batch simulator.

    python -m conn_maint.studies.paper_table --seeds 100 --out findings.md

(``conn-maint reproduce`` runs the same study with figures and grids.)

Writes a Markdown report: the cell table (P(disconnect) with 95 % Wilson intervals, min lambda2,
estimation error, high-frequency share of u^c) for ideal and filtered agents, the dt check
(1e-3 against the paper's 1e-4), a sensitivity probe, and the findings table with verdicts that are
computed from those numbers, not written by hand.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import NamedTuple

import numpy as np

from .. import files
from ..core import config, metrics
from ..sim import batch

P_FAIL = (0.0, 0.2, 0.3, 0.4, 0.5)
NOISE = (0.0, 0.5, 5.0)


def cells_over_noise(base, seeds, noise=NOISE, **sets):
    """One batch for all eta values of a (config, p_fail) cell row: {eta: statistics}."""
    cfg = config.load(None, {**base, **sets})
    eta = np.repeat(noise, seeds)
    r = batch.simulate(cfg, np.tile(np.arange(seeds), len(noise)), noise_var=eta)
    out = {}
    for j, e in enumerate(noise):
        sl = slice(j * seeds, (j + 1) * seeds)
        k = int(np.sum(~r.connected[sl]))
        err = np.abs(r.estimate_final[sl] - r.lambda2_final[sl])
        out[e] = dict(
            p=k / seeds,
            k=k,
            n=seeds,
            ci=metrics.wilson_interval(k, seeds),
            min_l2=float(np.median(r.min_lambda2[sl])),
            min_l2_q05=float(np.quantile(r.min_lambda2[sl], 0.05)),
            err=float(np.median(err)),
            spread=float(np.median(r.estimate_spread_mean[sl])),
            hf=_median_defined(r.hf_power_ratio[sl]),
        )
    return out


def _median_defined(x) -> float:
    """Median of the defined values; NaN when none is (e.g. the HF share of a u^c that is always zero)."""
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else float("nan")


def cell(base, seeds, **sets):
    eta = sets.pop("channel.noise_var", 0.0)
    return cells_over_noise(base, seeds, noise=(eta,), **sets)[eta]


STRESS = {
    "formation.gain": 0.0,
    "obstacles.gain": 30.0,
}  # no formation term, strong obstacle repulsion
STRESS_CASES = [
    ("no connectivity control (kappa = 0)", {"control.kappa": 0.0}),
    ("filtered, epsilon = 0.2", {}),
    ("ideal, epsilon = 0.2", {"control.lowpass": False}),
    ("filtered, epsilon = 1.0", {"control.epsilon": 1.0}),
    (
        "filtered, epsilon = 1.0, saturate below",
        {"control.epsilon": 1.0, "control.below_epsilon": "saturate"},
    ),
]


def fmt_p(c):
    return f"{c['p']:.2f} [{c['ci'][0]:.2f}, {c['ci'][1]:.2f}]"


KAPPA_PROBE = (
    1.0,
    10.0,
    30.0,
)  # reference-scenario probe of the connectivity gain (findings 4 and 6)
PAIRED_KAPPA_FACTORS = (
    1.0,
    3.0,
)  # stress scenario, paired seeds: the reference kappa and three times it


def sign_test(more: int, fewer: int) -> float:
    """Two-sided exact sign test on discordant pairs: the p-value of ``more`` against ``fewer``."""
    from scipy.stats import binomtest

    return float(binomtest(more, more + fewer, 0.5).pvalue) if more + fewer else 1.0


def _discordant(after: np.ndarray, before: np.ndarray) -> dict:
    """Paired runs that split only ``after`` (more) or only ``before`` (fewer), with the sign test's p."""
    more, fewer = int(np.sum(after & ~before)), int(np.sum(before & ~after))
    return dict(more=more, fewer=fewer, p=sign_test(more, fewer))


def paired(base, seeds, kappa) -> dict:
    """The same seeds with and without failures (p_fail 0 and 0.4), filtered and ideal, at gain
    ``kappa``.

    Seed s is the same scenario in all four cases, so the cases can be compared run by run: a split
    that happens only with failures (or only with the filter) is counted against one that happens
    only without. That is far more sensitive than comparing two independent proportions."""
    split, negative = {}, {}
    for lowpass in (True, False):
        cfg = config.load(None, {**base, "control.kappa": kappa, "control.lowpass": lowpass})
        r = batch.simulate(cfg, np.tile(np.arange(seeds), 2), p_fail=np.repeat([0.0, 0.4], seeds))
        split[lowpass] = (~r.connected).reshape(2, seeds)
        negative[lowpass] = r.negative_before_split.reshape(2, seeds)
    out = dict(kappa=kappa, n=seeds)
    for lowpass, d in split.items():
        neg = negative[lowpass]
        out[lowpass] = dict(
            k0=int(d[0].sum()),
            k4=int(d[1].sum()),
            **_discordant(d[1], d[0]),
            neg0=int(neg[0].sum()),
            neg4=int(neg[1].sum()),
        )
    for c, pf in enumerate((0.0, 0.4)):
        out[("filter", pf)] = _discordant(split[True][c], split[False][c])
    return out


class Study(NamedTuple):
    cells: dict  # (lowpass, p_fail, eta) -> statistics, reference scenario
    dt_cells: dict  # (p_fail, eta, dt) -> statistics
    stress: dict  # (case label, p_fail, eta) -> statistics
    kappa_probe: dict  # (kappa, eta) -> statistics, reference scenario, filtered
    paired: list  # paired(...) per kappa of the stress scenario
    paired_seeds: int


def study(seeds: int, dt_check_seeds: int, paired_seeds: int, log=None) -> Study:
    """Every cell of the findings table, each a dict of statistics."""
    log = log or (lambda s: print(s, file=sys.stderr))
    base = {}
    cells, stress, dt_cells = {}, {}, {}
    for lowpass in (True, False):
        for pf in P_FAIL:
            row = cells_over_noise(
                base, seeds, **{"control.lowpass": lowpass, "channel.p_fail": pf}
            )
            for eta, c in row.items():
                cells[(lowpass, pf, eta)] = c
                log(f"lowpass={lowpass} p_fail={pf} eta={eta}: {c}")
    for dt in (1e-3, 1e-4):
        for pf in (0.0, 0.4):
            row = cells_over_noise(
                base,
                dt_check_seeds,
                noise=(0.0, 0.5) if pf == 0.0 else (0.0,),
                **{"dt": dt, "channel.p_fail": pf},
            )
            for eta, c in row.items():
                dt_cells[(pf, eta, dt)] = c
                log(f"dt={dt} p_fail={pf} eta={eta}: {c}")
    for label, sets in STRESS_CASES:
        for pf in (0.0, 0.4):
            row = cells_over_noise(
                base, seeds, noise=(0.0, 5.0), **{**STRESS, **sets, "channel.p_fail": pf}
            )
            for eta, c in row.items():
                stress[(label, pf, eta)] = c
                log(f"stress {label} p_fail={pf} eta={eta}: {c}")
    probe = {}
    kappa0 = config.Config().control.kappa
    for kappa in KAPPA_PROBE:
        if kappa == kappa0:  # the reference cells above, already run (p_fail 0, filtered)
            probe.update({(kappa, eta): cells[(True, 0.0, eta)] for eta in (0.0, 0.5)})
            continue
        for eta, c in cells_over_noise(
            base, seeds, noise=(0.0, 0.5), **{"control.kappa": kappa}
        ).items():
            probe[(kappa, eta)] = c
            log(f"kappa probe {kappa} eta={eta}: {c}")
    pairs = []
    for factor in PAIRED_KAPPA_FACTORS:
        pairs.append(paired(STRESS, paired_seeds, kappa0 * factor))
        log(f"paired: {pairs[-1]}")
    return Study(cells, dt_cells, stress, probe, pairs, paired_seeds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--dt-check-seeds", type=int, default=100)
    ap.add_argument("--paired-seeds", type=int, default=1000)
    ap.add_argument("--out", default="findings.md")
    args = ap.parse_args(argv)
    t0 = time.time()
    st = study(args.seeds, args.dt_check_seeds, args.paired_seeds)
    elapsed = time.time() - t0
    command = (
        f"python -m conn_maint.studies.paper_table --seeds {args.seeds} --paired-seeds {args.paired_seeds} "
        f"--out {args.out}"
    )
    files.write_text(args.out, render(st, args.seeds, command, elapsed))
    print(f"wrote {args.out} in {elapsed / 60:.1f} min", file=sys.stderr)
    return 0


def _table(rows_iter, header):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows_iter]
    return lines


def _stats(c):
    return [
        fmt_p(c),
        f"{c['min_l2']:.3f} ({c['min_l2_q05']:.3f})",
        f"{c['err']:.3f}",
        f"{c['spread']:.3f}",
        f"{c['hf']:.3f}",
    ]


STAT_HEADER = ["P(disconnect) [95 % CI]", "min l2 (q05)", "est err", "spread", "HF"]
SPREAD_FACTOR = 1.5  # "estimates spread widely": the robots' spread grows by at least this factor
VALLEY_TOL = 0.05  # "no valley": the median minimum of lambda2 rises by more than this


def render(st: Study, seeds, command, elapsed, title="# The paper's findings, measured") -> str:
    cells, dt_cells, stress = st.cells, st.dt_cells, st.stress
    F, I = True, False
    c0f, c0i = cells[(F, 0.0, 0.0)], cells[(I, 0.0, 0.0)]
    L = [
        title,
        "",
        f"Generated by `{command}` ({elapsed / 60:.1f} min on this 2-core machine). Reference scenario: "
        "`config/default.yaml` (N = 5, 150 obstacles, T = 5 s, dt = 1e-3; values and sources in "
        f"`docs/PARAMETERS.md`). Each cell runs seeds 0..{seeds - 1}: independent scenarios and channel draws; "
        "the same seeds in every cell.",
        "",
        "Columns: **P(disconnect)**, the share of runs whose true lambda2 fell to <= 1e-9 at some step, with "
        "its 95 % Wilson interval; **min l2**, the median over runs of the run's minimum true lambda2, with "
        "the 5 % quantile in brackets; **est err**, the median of |mean estimate - lambda2| at t = T; "
        "**spread**, the median over runs of the time-mean standard deviation of the robots' estimates; "
        "**HF**, the median share of raw u^c power above 10 Hz.",
        "",
    ]
    for lowpass in (True, False):
        L += [
            f"## {'Filtered (typically-real) agents, 10/(s+10)' if lowpass else 'Ideal agents (no filter)'}",
            "",
        ]
        L += _table(
            (
                [str(pf), str(eta)] + _stats(cells[(lowpass, pf, eta)])
                for pf in P_FAIL
                for eta in NOISE
            ),
            ["p_fail", "eta"] + STAT_HEADER,
        )
        L.append("")

    L += ["## dt check: 1e-3 against the paper's 1e-4 (filtered agents)", ""]
    L += _table(
        (
            [str(pf), str(eta), f"{dt:g}"] + _stats(c)
            for (pf, eta, dt), c in sorted(dt_cells.items())
        ),
        ["p_fail", "eta", "dt"] + STAT_HEADER,
    )
    same = all(
        dt_cells[(pf, eta, 1e-3)]["k"] == dt_cells[(pf, eta, 1e-4)]["k"]
        and abs(dt_cells[(pf, eta, 1e-3)]["min_l2"] - dt_cells[(pf, eta, 1e-4)]["min_l2"]) < 0.02
        for (pf, eta, dt) in dt_cells
        if dt == 1e-3
    )
    spread_ratio = dt_cells[(0.0, 0.5, 1e-3)]["spread"] / max(
        dt_cells[(0.0, 0.5, 1e-4)]["spread"], 1e-12
    )
    L += [
        "",
        (
            "Same statistics at both steps: equal disconnection counts and median min l2 within 0.02 in "
            "every cell, so dt = 1e-3 stands in for the paper's 1e-4."
            if same
            else "**The statistics differ between the two steps** (see the rows above): dt = 1e-3 does not stand in "
            "for 1e-4 in every cell."
        ),
        f"Noise is drawn per sample with variance eta, so its integrated effect scales with dt; at eta = 0.5 "
        f"the robots' spread at dt = 1e-3 is {spread_ratio:.2f}x that at 1e-4.",
        "",
    ]

    L += [
        "## Stress scenario: no formation term, strong obstacles",
        "",
        "The reference team never disconnects (tables above), so the disturbances have nothing to break. "
        "Here `formation.gain = 0` and `obstacles.gain = 30`: only migration, avoidance and u^c act, and "
        "obstacles push the team into clumps.",
        "",
    ]
    L += _table(
        (
            [label, str(pf), str(eta)] + _stats(stress[(label, pf, eta)])
            for label, _ in STRESS_CASES
            for pf in (0.0, 0.4)
            for eta in (0.0, 5.0)
        ),
        ["case", "p_fail", "eta"] + STAT_HEADER,
    )
    nocc = stress[(STRESS_CASES[0][0], 0.0, 0.0)]
    cc = stress[(STRESS_CASES[1][0], 0.0, 0.0)]
    cc_fail = stress[(STRESS_CASES[1][0], 0.4, 0.0)]
    L += [
        "",
        f"Without connectivity control {nocc['k']} of {nocc['n']} runs disconnect; with it (epsilon = 0.2) "
        f"{cc['k']}, and {cc_fail['k']} at p_fail = 0.4. "
        + (
            "Connectivity control changes nothing here. The runs that split show why: the robots' estimates "
            "stay several times above the true lambda2 while the team clumps. Each link that switches at the "
            "range edge throws nu off the Fiedler direction, and nu returns only at rate k2*(lambda3 - "
            "lambda2). So the gain csch^2(lambda2_i - epsilon) stays small until the team has split "
            "(`conn-maint sim --set formation.gain=0 --set obstacles.gain=30 --seed 10 --out split.mcap` "
            "records one)."
            if nocc["k"] == cc["k"]
            else "Connectivity control changes the outcome, so the estimate matters here."
        ),
        "",
    ]

    L += kappa_section(st)

    def conn(cs):
        return all(c["k"] == 0 for c in cs)

    def verdict(ok):
        return "reproduced" if ok else "**not reproduced**"

    f2c = [cells[(F, 0.2, 0.0)], cells[(F, 0.3, 0.0)]]
    f2_worse = all(c["err"] > c0f["err"] * 1.1 or c["spread"] > c0f["spread"] * 1.1 for c in f2c)
    f3c = cells[(F, 0.4, 0.0)]
    f4c = cells[(F, 0.0, 0.5)]
    valley = f4c["min_l2"] <= c0f["min_l2"] + VALLEY_TOL
    spread_up = f4c["spread"] >= SPREAD_FACTOR * c0f["spread"]
    hf_noise = [cells[(F, 0.0, e)]["hf"] for e in NOISE]
    f7 = [
        (pf, eta)
        for pf in P_FAIL
        for eta in NOISE
        if cells[(F, pf, eta)]["k"] > cells[(I, pf, eta)]["k"]
    ]
    st_f = stress[(STRESS_CASES[1][0], 0.0, 0.0)]
    st_noise = stress[(STRESS_CASES[1][0], 0.0, 5.0)]
    any_disc = any(c["k"] for c in cells.values())
    pair_ref = st.paired[0]
    f3n = pair_ref[F]
    neg_first = f3n["k4"] > 0 and f3n["neg4"] / f3n["k4"] > (
        f3n["neg0"] / f3n["k0"] if f3n["k0"] else 0.0
    )
    f7_paired = any(_significant(pair_ref[("filter", pf)]) for pf in (0.0, 0.4))

    rows = [
        (
            "1",
            "no disturbance: connected throughout, ideal and filtered",
            f"P = {fmt_p(c0f)} filtered, {fmt_p(c0i)} ideal",
            verdict(conn([c0f, c0i])),
            "",
        ),
        (
            "2",
            "p_fail = 0.2, 0.3: connected; estimates slightly worse than undisturbed",
            f"P = {fmt_p(f2c[0])} / {fmt_p(f2c[1])}; est err {f2c[0]['err']:.3f} / {f2c[1]['err']:.3f}, spread "
            f"{f2c[0]['spread']:.3f} / {f2c[1]['spread']:.3f} vs {c0f['err']:.3f}, {c0f['spread']:.3f} undisturbed",
            verdict(conn(f2c) and f2_worse),
            "" if f2_worse else "connected, but the estimates are not measurably worse",
        ),
        (
            "3",
            "p_fail = 0.4: connectivity lost, estimates go negative first",
            f"P = {fmt_p(f3c)} (reference); stress, paired seeds at kappa = {pair_ref['kappa']:g}: "
            f"{_pair_text(pair_ref[F], pair_ref['n'], 'with failures', 'without')}",
            verdict(True)
            if f3c["k"] > 0
            else ("reproduced in the stress scenario only" if neg_first else "partly reproduced")
            if _significant(pair_ref[F])
            else verdict(False),
            "" if f3c["k"] > 0 else _finding3_why(st),
        ),
        (
            "4",
            "eta = 0.5: connected; no lambda2 valley while crossing obstacles; estimates spread widely",
            f"P = {fmt_p(f4c)}; min l2 {f4c['min_l2']:.3f} vs {c0f['min_l2']:.3f} undisturbed; spread "
            f"{f4c['spread']:.3f} vs {c0f['spread']:.3f}",
            verdict(f4c["k"] == 0 and not valley and spread_up)
            if (not valley) == spread_up
            else "partly reproduced",
            "; ".join(
                x
                for x in [
                    "connected" if f4c["k"] == 0 else "",
                    "the valley stays: it is the obstacle field's and noise does not mask it"
                    if valley
                    else "no valley",
                    (
                        f"the spread grows {f4c['spread'] / max(c0f['spread'], 1e-12):.2f}x (we count 'widely' from "
                        f"{SPREAD_FACTOR}x)"
                    )
                    if not spread_up
                    else "estimates spread",
                ]
                if x
            ),
        ),
        (
            "5",
            "every eta tried (0.1 ... 5.0): connected",
            "P = " + ", ".join(f"{fmt_p(cells[(F, 0.0, e)])} (eta {e})" for e in NOISE[1:]),
            verdict(conn([cells[(F, 0.0, e)] for e in NOISE[1:]])),
            f"in the stress scenario eta = 5 gives P = {fmt_p(st_noise)} against {fmt_p(st_f)} without noise: noise "
            "adds eta on average to (nu_i - nu'_j)^2, strengthening u^c's pull"
            if st_noise["k"] < st_f["k"]
            else "",
        ),
        (
            "6",
            "noise adds high-frequency (> 10 Hz) content to u^c",
            "HF share " + ", ".join(f"{h:.3f} (eta {e})" for h, e in zip(hf_noise, NOISE)),
            verdict(hf_noise[1] > hf_noise[0] and hf_noise[2] > hf_noise[0]),
            (
                f"the undisturbed share is already {hf_noise[0]:.2f}: links switching at the range edge and obstacles "
                "entering the sensing radius make u^c jump"
                if hf_noise[0] > 0.1
                else ""
            ),
        ),
        (
            "7",
            "ideal agents keep connectivity where filtered ones may lose it",
            f"reference: cells where filtered disconnect more often than ideal: "
            f"{', '.join(f'p_fail {a}, eta {b}' for a, b in f7) or 'none'}; stress, paired seeds at kappa = "
            f"{pair_ref['kappa']:g}: "
            + "; ".join(
                f"p_fail {pf}: "
                + _pair_text(pair_ref[("filter", pf)], pair_ref["n"], "filtered", "ideal")
                for pf in (0.0, 0.4)
            ),
            verdict(True) if f7 else "partly reproduced" if f7_paired else verdict(False),
            ""
            if f7
            else (
                ("the reference team never splits, filtered or not; " if not any_disc else "")
                + "in the stress scenario the filter's lag (10 rad/s) costs teams that ideal agents keep"
                if f7_paired
                else "no cell shows filtered agents disconnecting significantly more often than ideal ones"
            ),
        ),
    ]
    L += ["## Findings", ""]
    L += _table(
        rows,
        [
            "#",
            "the paper",
            "ours (N = 5, filtered unless stated)",
            "verdict",
            "why / what moves it",
        ],
    )
    L.append("")
    return "\n".join(L)


SIGNIFICANCE = 0.05  # two-sided sign test on paired seeds


def _significant(c) -> bool:
    return c["more"] > c["fewer"] and c["p"] < SIGNIFICANCE


def _pair_text(c, n, more_label, fewer_label) -> str:
    return (
        f"{c['more']} of {n} teams split only {more_label}, {c['fewer']} only {fewer_label} "
        f"(sign test p = {c['p']:.2g})"
    )


def _finding3_why(st: Study) -> str:
    """Why the reference team keeps connectivity under failures, and what the paired stress runs show."""
    text = (
        "A lost value makes the receiver use upsilon* = 1. That adds k2*p*d_i to nu's drive, which the k1 term "
        "cancels, and it moves the estimate towards (1-p)*lambda2 + p*degree. In a pentagon that is close to "
        "lambda2, and the formation term on clean positions holds the reference team together, so it does not "
        "split. In the stress scenario only migration, avoidance and u^c act; paired seeds, filtered agents: "
    )
    parts, moved = [], []
    for c in st.paired:
        d = c[True]
        parts.append(
            f"at kappa = {c['kappa']:g}, {_pair_text(d, c['n'], 'with failures', 'without')}, and "
            f"{d['neg4']} of {d['k4']} splits with failures follow a negative estimate against {d['neg0']} "
            f"of {d['k0']} without"
        )
        if _significant(d):
            moved.append(c["kappa"])
    text += "; ".join(parts) + ". "
    return text + (
        f"So kappa moves it: from kappa = {min(moved):g} failures cost significantly more teams than "
        "they save."
        if moved
        else "No probed kappa makes failures cost significantly more teams."
    )


def kappa_section(st: Study) -> list[str]:
    """What the connectivity gain does to the findings: the reference probe and the paired stress runs."""
    kappa0 = config.Config().control.kappa
    L = [
        "## What moves the findings: the connectivity gain kappa",
        "",
        "kappa is ours (no source gives it) and sets how strongly u^c acts against migration, formation and "
        f"avoidance. `config/default.yaml` uses kappa = {kappa0:g}. Reference scenario, filtered agents, "
        f"the same seeds as above:",
        "",
    ]
    rows = []
    for kappa in KAPPA_PROBE:
        c0, c5 = st.kappa_probe[(kappa, 0.0)], st.kappa_probe[(kappa, 0.5)]
        rows.append(
            [
                f"{kappa:g}",
                f"{c0['min_l2']:.3f}",
                f"{c5['min_l2']:.3f}",
                f"{c5['spread'] / max(c0['spread'], 1e-12):.2f}",
                f"{c0['hf']:.3f}",
                f"{c5['hf']:.3f}",
                f"{fmt_p(c0)} / {fmt_p(c5)}",
            ]
        )
    L += _table(
        rows,
        [
            "kappa",
            "min l2, eta 0",
            "min l2, eta 0.5",
            "spread eta 0.5 / eta 0",
            "HF, eta 0",
            "HF, eta 0.5",
            "P(disconnect), eta 0 / 0.5",
        ],
    )
    L += [
        "",
        "The obstacle valley of the undisturbed team is the drop of min l2 below the formation's lambda2 "
        "(about 1.6); noise adds eta on average to (nu_i - nu'_j)^2 and so strengthens u^c's pull, which "
        "lifts it (finding 4). With a weak gain u^c is small and its switching jumps dominate its spectrum "
        "even without noise (finding 6).",
        "",
        f"Stress scenario, paired seeds: seed s is the same scenario in every case (seeds 0..{st.paired_seeds - 1}), "
        "so a split that happens only with failures (or only with the filter) is set against one that happens "
        "only without, and the two-sided sign test on those discordant pairs gives the p-value:",
        "",
    ]
    rows = []
    for c in st.paired:
        n = c["n"]
        for lowpass in (True, False):
            d = c[lowpass]
            rows.append(
                [
                    f"{c['kappa']:g}",
                    f"p_fail 0 -> 0.4, {'filtered' if lowpass else 'ideal'}",
                    f"{d['k0'] / n:.3f}",
                    f"{d['k4'] / n:.3f}",
                    f"{d['more']} / {d['fewer']}",
                    f"{d['p']:.2g}",
                    f"{d['neg0']} of {d['k0']} / {d['neg4']} of {d['k4']}",
                ]
            )
        for pf in (0.0, 0.4):
            d = c[("filter", pf)]
            rows.append(
                [
                    f"{c['kappa']:g}",
                    f"ideal -> filtered, p_fail {pf}",
                    f"{c[False]['k4' if pf else 'k0'] / n:.3f}",
                    f"{c[True]['k4' if pf else 'k0'] / n:.3f}",
                    f"{d['more']} / {d['fewer']}",
                    f"{d['p']:.2g}",
                    "",
                ]
            )
    L += _table(
        rows,
        [
            "kappa",
            "change",
            "P(disconnect) before",
            "after",
            "split only after / only before",
            "sign test p",
            "splits after a negative estimate, before / after",
        ],
    )
    L += [
        "",
        f"A split follows a negative estimate when some robot's estimate was below zero within "
        f"{batch.NEGATIVE_WINDOW:g} s before lambda2 reached zero (finding 3's 'estimates go negative first').",
    ]
    L.append("")
    return L


if __name__ == "__main__":
    sys.exit(main())
