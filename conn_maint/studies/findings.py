"""The paper's findings measured per preset, with verdicts computed from the numbers, and the
sections of REPRODUCTION.md built from the study's tables (``studies.plan``).

Every section names its preset(s) and its seeds; every verdict is a function of the numbers shown
beside it, never written by hand.
"""

from __future__ import annotations

from ..core import presets
from . import plan
from .stats import (
    Runs,
    estimation_error,
    median,
    negative_first,
    paired,
    pattern,
    proportion,
    sign_test,
    tolerated,
)

ALPHA = 0.05  # significance of a paired sign test
SPREAD_FACTOR = 1.5  # "estimates spread widely": the robots' spread grows at least this much
VALLEY_TOL = 0.05  # "no valley": the median minimum of lambda2 rises by more than this
REPRODUCED, PARTLY, NOT = "reproduced", "partly reproduced", "not reproduced"
FINDINGS = (
    "no disturbance: connected throughout, ideal and filtered agents",
    "p_fail = 0.2 and 0.3: connected; estimates slightly worse than undisturbed",
    "p_fail = 0.4: connectivity lost, estimates go negative first",
    "eta = 0.5: connected; no lambda2 valley while crossing obstacles; estimates spread widely",
    "every eta tried (0.1 ... 5.0): connected",
    "noise adds high-frequency (> 10 Hz) content to u^c",
    "ideal agents keep connectivity where filtered ones may lose it",
)


def splits_more(step) -> bool:
    """A ``paired`` comparison where significantly more seeds split in its first case."""
    return step.more > step.fewer and step.p < ALPHA


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def verdict(full: bool, part: bool = False) -> str:
    return REPRODUCED if full else PARTLY if part else NOT


class PresetFindings:
    """The seven findings measured on one preset's headline and noise tables."""

    def __init__(self, preset: str, head: Runs, noise: Runs):
        self.preset, self.head, self.noise = preset, head, noise

    def curve(self, lowpass: bool = True) -> list[tuple[float, object]]:
        return [
            (p, proportion(self.head.select(control__lowpass=lowpass, channel__p_fail=p)))
            for p in self.head.values("channel.p_fail")
        ]

    def at(self, p_fail: float, lowpass: bool = True) -> list[dict]:
        return self.head.select(control__lowpass=lowpass, channel__p_fail=p_fail)

    def eta(self, eta: float) -> list[dict]:
        return self.noise.select(channel__noise_var=eta)

    def f1(self) -> tuple[str, str]:
        f, i = proportion(self.at(0.0)), proportion(self.at(0.0, False))
        ok = f.k == 0 and i.k == 0
        return f"filtered {f.text()}; ideal {i.text()}", verdict(ok, f.k == 0 or i.k == 0)

    def f2(self) -> tuple[str, str]:
        base, runs = self.at(0.0), [self.at(0.2), self.at(0.3)]
        props = [proportion(r) for r in runs]
        worse = all(estimation_error(r) > estimation_error(base) for r in runs)
        connected = all(p.k == 0 for p in props)
        text = (
            f"P = {props[0].text()} / {props[1].text()}; est. error "
            f"{estimation_error(runs[0]):.3f} / {estimation_error(runs[1]):.3f} against "
            f"{estimation_error(base):.3f} undisturbed"
        )
        return text, verdict(connected and worse, connected)

    def f3(self) -> tuple[str, str]:
        p3, p4 = self.at(0.3), self.at(0.4)
        step = paired(p4, p3)
        neg, splits = negative_first(p4)
        shown, n = pattern(p3, p4)
        threshold = splits_more(step)
        mostly_negative = splits > 0 and neg > splits / 2
        text = (
            f"P(0.4) = {proportion(p4).text()}; 0.4 against 0.3: {step.text()}; {neg} of "
            f"{splits} splits follow a negative estimate; one run shows the paper's pattern "
            f"(connected at 0.3, lost at 0.4) in {shown} of {n} seeds"
        )
        return text, verdict(threshold and mostly_negative, threshold or mostly_negative)

    def f4(self) -> tuple[str, str]:
        e0, e5 = self.eta(0.0), self.eta(0.5)
        prop = proportion(e5)
        lift = median(e5, "min_lambda2") - median(e0, "min_lambda2")
        ratio = median(e5, "estimate_spread_mean") / max(median(e0, "estimate_spread_mean"), 1e-12)
        no_valley, spread = lift > VALLEY_TOL, ratio >= SPREAD_FACTOR
        text = (
            f"P = {prop.text()}; median min lambda2 {median(e5, 'min_lambda2'):.3f} against "
            f"{median(e0, 'min_lambda2'):.3f} undisturbed; spread x{ratio:.2f}"
        )
        ok = prop.k == 0
        return text, verdict(ok and no_valley and spread, ok and (no_valley or spread))

    def f5(self) -> tuple[str, str]:
        props = [(e, proportion(self.eta(e))) for e in self.noise.values("channel.noise_var") if e]
        text = "; ".join(f"eta {e:g}: {p.text()}" for e, p in props)
        clean = sum(p.k == 0 for _, p in props)
        return text, verdict(clean == len(props), clean > 0)

    def f6(self) -> tuple[str, str]:
        etas = self.noise.values("channel.noise_var")
        hf = {e: median(self.eta(e), "hf_power_ratio") for e in etas}
        rises = [hf[e] > hf[0.0] for e in etas if e]
        text = ", ".join(f"{hf[e]:.3f} (eta {e:g})" for e in etas)
        return f"HF share of raw u^c {text}", verdict(all(rises), any(rises))

    def f7(self) -> tuple[str, str]:
        ps = self.head.values("channel.p_fail")
        pairs = [paired(self.at(p), self.at(p, False)) for p in ps]
        more, fewer = sum(x.more for x in pairs), sum(x.fewer for x in pairs)
        p = sign_test(more, fewer)
        text = (
            f"over every p_fail, seeds split only filtered {more}, only ideal {fewer} "
            f"(sign test p = {p:.3g})"
        )
        return text, verdict(more > fewer and p < ALPHA, more > fewer)

    def all(self) -> list[tuple[str, str]]:
        return [self.f1(), self.f2(), self.f3(), self.f4(), self.f5(), self.f6(), self.f7()]


def findings_section(found: dict[str, PresetFindings], seeds: int, duration: float) -> list[str]:
    names = list(found)
    rows = []
    measured = {n: f.all() for n, f in found.items()}
    for k, claim in enumerate(FINDINGS):
        cells = [f"**{measured[n][k][1]}**: {measured[n][k][0]}" for n in names]
        rows.append([str(k + 1), claim, *cells])
    lines = [
        "## Findings",
        "",
        f"Each cell: {seeds} seeds per p_fail or eta, N = 5, 150 obstacles, T = {duration:g} "
        "s; "
        "the same "
        "seeds in every cell of a preset. Verdicts are computed (reproduced: every part of "
        "the "
        "claim holds; partly: some part). Paired comparisons count the seeds whose outcome "
        f"differs and apply an exact two-sided sign test (significant below {ALPHA}).",
        "",
    ]
    return lines + _table(["#", "the paper", *names], rows) + [""] + threshold_answer(found)


def threshold_answer(found: dict[str, PresetFindings]) -> list[str]:
    """The headline question, in words computed from the numbers: is there a failure threshold
    near p_fail = 0.3 -> 0.4, and if not, why not."""
    lines = ["### The failure threshold", ""]
    for name, f in found.items():
        base = proportion(f.at(0.0))
        step = paired(f.at(0.4), f.at(0.3))
        if splits_more(step):
            why = f"failures cost teams from 0.3 to 0.4 ({step.text()})"
        elif base.k > base.n / 4:
            why = (
                f"does not reproduce, because the team already splits undisturbed in "
                f"{base.text()} of runs: an estimate crosses epsilon, the uncapped "
                "csch^2 throws the robots apart, and failures add nothing measurable"
            )
        else:
            top = proportion(f.at(max(f.head.values("channel.p_fail"))))
            why = (
                f"does not reproduce, because failures barely move the outcome: P(disconnect) "
                f"{base.text()} undisturbed against {top.text()} at the largest p_fail, and "
                f"0.4 against 0.3 gives {step.text()}"
            )
        lines.append(f"- **{name}**: {why}.")
    return lines + [""]


def headline_section(found: dict[str, PresetFindings], figure: str) -> list[str]:
    lines = [
        "## P(disconnect) against p_fail",
        "",
        "Filtered agents, N = 5; 95 % Wilson intervals. Paired: the same seeds at this "
        "p_fail "
        "and the previous one (seeds that split only here vs only there).",
        "",
        f"![{figure}]({figure})",
        "",
    ]
    for name, f in found.items():
        curve = f.curve()
        rows = []
        for idx, (p, prop) in enumerate(curve):
            prev = paired(f.at(p), f.at(curve[idx - 1][0])).text() if idx else "-"
            neg, splits = negative_first(f.at(p))
            rows.append(
                [f"{p:g}", prop.text(), proportion(f.at(p, False)).text(), prev, f"{neg}/{splits}"]
            )
        lines += [f"### {name}: {presets.describe(name)}", ""]
        lines += _table(
            [
                "p_fail",
                "filtered",
                "ideal",
                "paired with the previous p_fail",
                "splits after a negative estimate",
            ],
            rows,
        )
        lines.append("")
    return lines


def deviations_section(tables: dict[str, Runs]) -> list[str]:
    """The one table of every deviation of ours from the paper, with its measured effect."""
    rows = []
    for name, key, paper_v, ours_v, says in plan.DEVIATIONS:
        runs = tables[f"deviation_{key.split('.')[-1]}"]
        effect = []
        for p in (0.0, 0.4):
            a = runs.select(**{key.replace(".", "__"): paper_v, "channel__p_fail": p})
            b = runs.select(**{key.replace(".", "__"): ours_v, "channel__p_fail": p})
            effect.append(
                f"p_fail {p:g}: {proportion(a).text()} -> {proportion(b).text()}, "
                f"{paired(b, a).text()}"
            )
        rows.append([name, says, f"`{key} = {paper_v}`", f"`{key} = {ours_v}`", "; ".join(effect)])
    lines = [
        "## Deviations from the paper, and what each changes",
        "",
        "Measured on the calibrated preset (the paper's law with the fitted unknowns), "
        "switching one value between the paper's reading and ours; P(disconnect) with 95 % "
        "intervals, paired by seed (seeds that split only with our value vs only with the "
        "paper's). The formation law itself is the paper's (seed eqs. 15-16); an earlier "
        "version counted the connectivity pull twice (docs/PARAMETERS.md).",
        "",
    ]
    return (
        lines
        + _table(
            [
                "deviation",
                "the paper",
                "its reading",
                "ours (reference)",
                "measured effect (paper -> ours)",
            ],
            rows,
        )
        + [""]
    )


def mitigation_section(tables: dict[str, Runs], spec: plan.Spec) -> list[str]:
    lines = [
        "## What the mitigations buy",
        "",
        'Receiver policies (README, "Receiver policies"): paper = upsilon* + noise for a '
        "lost "
        "value, hold = the last value received, drop = the link left out, lqe = a Kalman "
        "filter per link. Paired against the paper's policy on the same seeds. Tolerated "
        "p_fail: the largest p_fail up to which every upper 95 % bound stays within the "
        "undisturbed one.",
        "",
    ]
    for name in plan.MITIGATION_PRESETS:
        runs, noisy = tables[f"mitigation_{name}"], tables[f"mitigation_noise_{name}"]
        lines += [f"### {name}: {presets.describe(name)}", ""]
        rows, tol = [], {}
        for pol in plan.POLICIES:
            curve = [
                (p, proportion(runs.select(receiver__policy=pol, channel__p_fail=p)))
                for p in spec.coarse_p_fail
            ]
            tol[pol] = tolerated(curve)
            cells = [prop.text() for _, prop in curve]
            vs = paired(runs.select(receiver__policy=pol), runs.select(receiver__policy="paper"))
            rows.append([pol, *cells, f"{tol[pol]:g}", "-" if pol == "paper" else vs.text()])
        header = [
            "policy",
            *[f"p_fail {p:g}" for p in spec.coarse_p_fail],
            "tolerated p_fail",
            "paired against paper (all p_fail)",
        ]
        lines += _table(header, rows) + [""]
        lines += noise_per_policy(noisy) + [""] + mitigation_targets(name, tol, noisy) + [""]
    return lines


def noise_per_policy(noisy: Runs) -> list[str]:
    etas = noisy.values("channel.noise_var")
    rows = []
    for pol in plan.POLICIES:
        cells = []
        for e in etas:
            r = noisy.select(receiver__policy=pol, channel__noise_var=e)
            cells.append(
                f"{estimation_error(r):.3f} / {median(r, 'hf_power_ratio'):.3f} / "
                f"{proportion(r).p:.2f}"
            )
        rows.append([pol, *cells])
    return ["Against eta (estimation error / HF share of u^c / P(disconnect)):", ""] + _table(
        ["policy", *[f"eta {e:g}" for e in etas]], rows
    )


def mitigation_targets(name: str, tol: dict, noisy: Runs) -> list[str]:
    """The issue's two targets, answered from the numbers."""
    best = max(tol, key=tol.get)
    hf_paper = median(
        noisy.select(receiver__policy="paper", channel__noise_var=0.5), "hf_power_ratio"
    )
    halves = [
        p
        for p in plan.POLICIES
        if p != "paper"
        and median(noisy.select(receiver__policy=p, channel__noise_var=0.5), "hf_power_ratio")
        <= hf_paper / 2
    ]
    keeps = tol[best] >= 0.6 and tol["paper"] < tol[best]
    return [
        f"- Targets, {name}: the policy that tolerates the most failures is **{best}** "
        f"(p_fail {tol[best]:g}, paper's: {tol['paper']:g}) - "
        + (
            "keeps P(disconnect) at its undisturbed level up to p_fail >= 0.6: reached."
            if keeps
            else "p_fail >= 0.6 where the paper's policy fails earlier: not reached."
        )
        + (
            f" Halving the HF share of u^c at eta 0.5 ({hf_paper:.3f}): "
            + (", ".join(halves) + " reach it." if halves else "no policy reaches it.")
        )
    ]


def radios_section(tables: dict[str, Runs]) -> list[str]:
    lines = [
        "## Radios beyond the coin flip",
        "",
        "P(disconnect) per receiver policy under bursts (Gilbert-Elliott, mean length 10 "
        "ticks, lost share p_fail), loss rising with distance (p_fail 0 up close, logistic "
        "around loss_mid * R) and delay (uniform up to channel.delay ticks, p_fail 0.2).",
        "",
    ]
    for name in ("calibrated", "stress"):
        for model, _sets, key, values in plan.RADIO_MODELS:
            runs = tables[f"radio_{model}_{name}"]
            rows = [
                [
                    pol,
                    *[
                        proportion(
                            runs.select(**{"receiver__policy": pol, key.replace(".", "__"): v})
                        ).text()
                        for v in values
                    ],
                ]
                for pol in plan.POLICIES
            ]
            lines += [f"### {model}, {name}", ""]
            lines += _table(["policy", *[f"{key} = {v:g}" for v in values]], rows) + [""]
    return lines


def radio_rate_section(tables: dict[str, Runs], figure: str) -> list[str]:
    lines = [
        "## What radio rate does the algorithm need?",
        "",
        "Every robot radios once per period and integrates its own controller in between, "
        "holding its neighbours' values (zero-order hold); connectivity is judged at every "
        "dt. "
        "P(disconnect) and the median final estimation error |estimate - lambda2|.",
        "",
        f"![{figure}]({figure})",
        "",
    ]
    for name in ("reference", "calibrated"):
        runs = tables[f"radio_rate_{name}"]
        rows = []
        for period in runs.values("radio.period"):
            cells = []
            for p in (0.0, 0.3):
                r = runs.select(radio__period=period, channel__p_fail=p)
                cells += [proportion(r).text(), f"{estimation_error(r):.3f}"]
            rows.append([f"{period * 1e3:g} ms", *cells])
        lines += [f"### {name}: {presets.describe(name)}", ""]
        lines += _table(
            ["radio period", "P, no failures", "est. error", "P, p_fail 0.3", "est. error"], rows
        ) + [""]
    return lines


def readings_section(tables: dict[str, Runs], found: dict[str, PresetFindings]) -> list[str]:
    """The round-3 answer: each reading of the failure model on the fit, either side of the
    threshold, with the verdict computed as in finding 3 (0.4 against 0.3, paired seeds), and
    the fit's held-out predictions."""
    runs = tables[f"readings_{plan.FIT_PRESET}"]
    rows, shown = [], []
    for reading in plan.READINGS:
        cells = [
            runs.select(receiver__estimator_input=reading, channel__p_fail=p)
            for p in plan.READING_P_FAIL
        ]
        step = paired(cells[2], cells[1])
        neg, splits = negative_first(cells[2])
        threshold = splits_more(step) and proportion(cells[1]).k == 0
        if threshold:
            shown.append(reading)
        rows.append(
            [reading, *[proportion(c).text() for c in cells], step.text(), f"{neg}/{splits}"]
        )
    answer = (
        "the threshold reproduces under " + ", ".join(f"**{r}**" for r in shown)
        if shown
        else "**no reading shows the threshold** with these gains: no reading keeps p_fail 0.3 "
        "connected and loses a significant share more at 0.4"
    )
    lines = [
        "## The readings of the failure model on the round-3 fit",
        "",
        f"Preset {plan.FIT_PRESET}: {presets.describe(plan.FIT_PRESET)}; its gains fitted with "
        "the threshold in the objective and the reading searched (docs/CALIBRATION.md gives the "
        "best point and objective of each reading over the search). Here every reading runs "
        "with those gains (receiver.estimator_input switched, docs/PARAMETERS.md); "
        "P(disconnect) with 95 % intervals; 0.4 against 0.3 paired by seed. Threshold: none "
        f"split at 0.3 and significantly more at 0.4 (sign test below {ALPHA}). Measured: "
        f"{answer}.",
        "",
    ]
    header = [
        "reading",
        *[f"p_fail {p:g}" for p in plan.READING_P_FAIL],
        "0.4 against 0.3",
        "splits at 0.4 after a negative estimate",
    ]
    return (
        lines
        + _table(header, rows)
        + [""]
        + held_out(found[plan.FIT_PRESET])
        + calibration_evidence(presets.config_dir().parent)
    )


def calibration_evidence(root) -> list[str]:
    """The round-3 studies' best point and threshold per reading (``studies.calibrate``'s tables,
    read from their journals under ``root``), and how many evaluations met the threshold."""
    from . import calibrate

    lines = ["### The calibration's evidence, per reading", ""]
    met = evaluated = 0
    for label, rel, sampler in plan.CALIBRATION_STUDIES:
        study = calibrate.load_study(root / rel, sampler)
        if study is None:
            lines += [f"{label}: `{rel}` is not in this installation.", ""]
            continue
        splits = calibrate.splits_by_trial(study)
        evaluated += len(splits)
        met += sum(calibrate.meets_threshold(s) for s in splits)
        lines += [f"**{label}** (`{rel}`):", ""]
        lines += calibrate.reading_table(study) + [""] + calibrate.threshold_table(study) + [""]
    lines += [
        f"Of {evaluated} evaluations (20 seeds each), **{met}** kept every team connected at "
        "p_fail 0.3 and lost at least half at 0.4. Which published statements cannot hold "
        "together under which reading, and why: docs/CALIBRATION.md, last section.",
        "",
    ]
    return lines


def held_out(fit: PresetFindings) -> list[str]:
    """What the round-3 fit never saw, as predictions: findings 5 and 7, the other p_fail."""
    (t5, v5), (t7, v7) = fit.f5(), fit.f7()
    seen = {0.2, 0.3, 0.4}  # the traced run (0.2) and the threshold's two cells
    rest = [(p, prop) for p, prop in fit.curve() if round(p, 2) not in seen]
    cells = "; ".join(f"{p:g}: {prop.text()}" for p, prop in rest)
    return [
        f"Held out of the fit (predictions of {fit.preset}): finding 5, every eta connected: "
        f"**{v5}** ({t5}); finding 7, ideal agents keep connectivity where filtered ones may "
        f"lose it: **{v7}** ({t7}); P(disconnect), filtered, at the p_fail the fit never ran: "
        f"{cells or 'none in this study'}.",
        "",
    ]


def headline_numbers(found: dict[str, PresetFindings]) -> dict[str, list]:
    """(p_fail, P, lo, hi) per preset, filtered, for the figure."""
    return {n: [(p, prop.p, *prop.ci) for p, prop in f.curve()] for n, f in found.items()}
