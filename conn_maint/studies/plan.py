"""What ``conn-maint reproduce`` runs: every table is a resumable sweep of one preset.

Each ``Table`` is a grid over config keys on a preset (``core.presets``), with the same seeds in
every cell, so cells can be compared seed by seed. ``FULL`` and ``QUICK`` set the seeds and the
grids; QUICK also shortens the missions so that CI runs the whole study in a few minutes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .calibrate import READINGS  # receiver.estimator_input: every reading

P_FAIL = tuple(round(0.05 * i, 2) for i in range(15))  # the paper's 0, 0.05, ..., 0.70
NOISE = (0.0, 0.1, 0.3, 0.5, 1.0, 5.0)  # the paper's eta
POLICIES = ("paper", "hold", "drop", "lqe")
PERIODS_MS = (1, 2, 5, 10, 20, 50, 100)  # radio periods of the radio-rate study


@dataclass(frozen=True)
class Spec:
    seeds: int  # headline, noise, mitigation, deviations, radio rate
    radio_seeds: int  # radio models
    grid_seeds: int  # the team-size grids
    p_fail: tuple = P_FAIL
    coarse_p_fail: tuple = tuple(round(0.1 * i, 1) for i in range(8))
    noise: tuple = NOISE
    robots: tuple = tuple(range(3, 11))
    periods_ms: tuple = PERIODS_MS
    sets: dict = field(default_factory=dict)  # applied to every table (QUICK: shorter missions)


FULL = Spec(seeds=200, radio_seeds=100, grid_seeds=100)
QUICK = Spec(
    seeds=3,
    radio_seeds=2,
    grid_seeds=2,
    p_fail=(0.0, 0.2, 0.3, 0.4),
    coarse_p_fail=(0.0, 0.4),
    noise=(0.0, 0.5),
    robots=(3, 5),
    periods_ms=(1, 10),
    sets={"duration": 0.3},
)
STUDY_PRESETS = ("reference", "paper", "calibrated", "paper_fit", "stress")
READING_P_FAIL = (0.0, 0.3, 0.4)  # undisturbed, and the two sides of the paper's threshold
FIT_PRESET = "paper_fit"  # calibration round 3's fit (docs/CALIBRATION.md)
# Calibration round 3's studies (optuna journals beside the presets' docs), whose per-reading
# results the answer quotes: (what was searched, journal, sampler).
CALIBRATION_STUDIES = (
    ("every reading, TPE, 300 evaluations", "docs/calibration/round3.journal", "tpe"),
    ("reading own alone, TPE", "docs/calibration/round3_own_tpe.journal", "tpe"),
    ("reading own alone, CMA-ES", "docs/calibration/round3_own_cmaes.journal", "cmaes"),
)
MITIGATION_PRESETS = ("paper", "calibrated", "stress")


@dataclass(frozen=True)
class Table:
    name: str  # the results file is <name>.csv
    preset: str
    grid: tuple  # ((dotted key, values), ...)
    seeds: int
    sets: tuple = ()  # ((dotted key, value), ...) fixed for every cell

    @property
    def keys(self) -> list[str]:
        return [k for k, _ in self.grid]


# Each deviation of ours from the paper: (name, key, the paper's value, ours, what the paper says)
DEVIATIONS = (
    (
        "cap on csch^2",
        "control.gain_cap",
        "none",
        100.0,
        "u^c = csch^2(lambda2 - eps) ..., no cap",
    ),
    ("cap on |u^c|", "control.uc_max", "none", 50.0, "no bound on u^c (its peak near 3069)"),
    ("u^d saturation", "control.u_max", 1e6, 20.0, "u^d bounded, no value given"),
    ("kappa", "control.kappa", 1.0, 10.0, "u^c has no gain (kappa = gamma_i = 1)"),
    (
        "filter step",
        "control.lowpass_discretisation",
        "euler",
        "zoh",
        "H(s) = 10/(s+10); its discretisation is not given",
    ),
    (
        "initial estimator state",
        "estimator.init",
        "common",
        "own",
        "one common first estimate (10.17)",
    ),
    ("integration step", "dt", 1e-4, 1e-3, "10 kHz sampling"),
    (
        "nu' into the estimator",
        "receiver.estimator_input",
        "clean",
        "received",
        "the block diagram corrupts nu' only on its way into f (the gradient)",
    ),
)


def _t(name, preset, grid, seeds, spec, **sets) -> Table:
    fixed = {**spec.sets, **sets}
    return Table(
        name, preset, tuple((k, tuple(v)) for k, v in grid), seeds, tuple(sorted(fixed.items()))
    )


def headline(spec: Spec) -> list[Table]:
    """P(disconnect) against p_fail, filtered and ideal, per preset (findings 1-3 and 7)."""
    grid = [("control.lowpass", (True, False)), ("channel.p_fail", spec.p_fail)]
    return [_t(f"headline_{p}", p, grid, spec.seeds, spec) for p in STUDY_PRESETS]


def noise(spec: Spec) -> list[Table]:
    """Every eta of the paper, filtered, per preset (findings 4-6)."""
    return [
        _t(f"noise_{p}", p, [("channel.noise_var", spec.noise)], spec.seeds, spec)
        for p in STUDY_PRESETS
    ]


def deviations(spec: Spec) -> list[Table]:
    """Each deviation switched between the paper's value and ours on the calibrated preset, with
    and without failures."""
    out = []
    for name, key, paper, ours, _ in DEVIATIONS:
        grid = [(key, (paper, ours)), ("channel.p_fail", (0.0, 0.4))]
        out.append(_t(f"deviation_{key.split('.')[-1]}", "calibrated", grid, spec.seeds, spec))
        del name
    return out


def mitigation(spec: Spec) -> list[Table]:
    """Each receiver policy against p_fail and against eta, per preset."""
    out = []
    for p in MITIGATION_PRESETS:
        out.append(
            _t(
                f"mitigation_{p}",
                p,
                [("receiver.policy", POLICIES), ("channel.p_fail", spec.coarse_p_fail)],
                spec.seeds,
                spec,
            )
        )
        out.append(
            _t(
                f"mitigation_noise_{p}",
                p,
                [("receiver.policy", POLICIES), ("channel.noise_var", (0.0, 0.5, 1.0, 5.0))],
                spec.seeds,
                spec,
            )
        )
    return out


RADIO_MODELS = (
    (
        "burst",
        {"channel.loss": "burst", "channel.burst_length": 10.0},
        "channel.p_fail",
        (0.1, 0.3, 0.5),
    ),
    (
        "distance",
        {"channel.loss": "distance", "channel.p_fail": 0.0},
        "channel.loss_mid",
        (0.5, 0.7, 0.9),
    ),
    (
        "delay",
        {"channel.delay_mode": "uniform", "channel.p_fail": 0.2},
        "channel.delay",
        (1, 5, 20),
    ),
)


def radios(spec: Spec) -> list[Table]:
    """The receiver policies under bursts, distance loss and delay (calibrated and stress)."""
    out = []
    for p in ("calibrated", "stress"):
        for model, sets, key, values in RADIO_MODELS:
            grid = [("receiver.policy", POLICIES), (key, values)]
            out.append(_t(f"radio_{model}_{p}", p, grid, spec.radio_seeds, spec, **sets))
    return out


def radio_rate(spec: Spec) -> list[Table]:
    """P(disconnect) and estimation error against the radio period, with and without failures."""
    periods = tuple(ms * 1e-3 for ms in spec.periods_ms)
    grid = [("radio.period", periods), ("channel.p_fail", (0.0, 0.3))]
    return [_t(f"radio_rate_{p}", p, grid, spec.seeds, spec) for p in ("reference", "calibrated")]


def readings(spec: Spec) -> list[Table]:
    """Each reading of the failure model on the round-3 fit, either side of the threshold."""
    grid = [("receiver.estimator_input", READINGS), ("channel.p_fail", READING_P_FAIL)]
    return [_t(f"readings_{FIT_PRESET}", FIT_PRESET, grid, spec.seeds, spec)]


def grids(spec: Spec) -> list[Table]:
    """Beyond the paper: P(disconnect) over (p_fail, eta) for every team size."""
    full = [
        ("channel.p_fail", spec.p_fail),
        ("channel.noise_var", spec.noise),
        ("robots", spec.robots),
    ]
    coarse = [
        ("channel.p_fail", spec.coarse_p_fail),
        ("channel.noise_var", (0.0, 0.5)),
        ("robots", spec.robots),
    ]
    return [
        _t("grid_reference", "reference", full, spec.grid_seeds, spec),
        _t("grid_calibrated", "calibrated", coarse, max(spec.grid_seeds // 2, 2), spec),
    ]


def tables(spec: Spec) -> list[Table]:
    return (
        headline(spec)
        + noise(spec)
        + deviations(spec)
        + mitigation(spec)
        + radios(spec)
        + radio_rate(spec)
        + readings(spec)
        + grids(spec)
    )
