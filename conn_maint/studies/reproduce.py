"""The paper's study in one command: findings per preset with computed verdicts, the threshold
question answered by Monte Carlo, the deviations table, the mitigations, the radio rate, the
paper's figures from single runs, and P(disconnect) grids over team sizes.

Every table is a resumable sweep (``studies.plan``) written into the output directory as
``<table>.csv`` (one row per run) and ``<table>_summary.csv`` (one row per cell), so an interrupted
study continues where it stopped. REPRODUCTION.md is written last, through a temporary file.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import files
from ..core import metrics, presets
from ..sim import batch
from . import findings, plan, sweep
from .stats import Runs


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run_table(out: Path, table: plan.Table, workers: int, log) -> Runs:
    """The table's sweep (only the cells not yet complete in its file), then its runs."""
    base = presets.load(table.preset, **dict(table.sets))
    cells = sweep.cells(base, [(k, list(v)) for k, v in table.grid], table.seeds)
    path = out / f"{table.name}.csv"
    t0 = time.time()
    runs = sweep.run(cells, table.keys, str(path), workers, log=lambda s: None)
    sweep.write_summary(str(path), table.keys)
    log(
        f"reproduce: {table.name}: {len(cells)} cells, {runs} runs run now "
        f"({time.time() - t0:.0f} s)"
    )
    return Runs(path)


def _single(preset: str, sets: dict, spec: plan.Spec):
    cfg = presets.load(preset, **{**spec.sets, **sets})
    every = max(1, int(round(1e-3 / cfg.dt)))
    res = batch.simulate(cfg, [cfg.seed], record_runs=[0], record_every=every)
    return cfg, res.trace.arrays()


def paper_figures(out: Path, spec: plan.Spec, preset: str = "calibrated") -> list[str]:
    """The paper's figures, from seed 0 of a preset (N = 5, 150 obstacles)."""
    plt = _plt()
    cfg0, undisturbed = _single(preset, {}, spec)
    names, traces = [], {}
    for label, sets in (
        ("pfail0.2", {"channel.p_fail": 0.2}),
        ("eta0.5", {"channel.noise_var": 0.5}),
    ):
        cfg, tr = _single(preset, sets, spec)
        traces[label] = tr
        names += [
            _lambda2_figure(plt, out, label, cfg, tr, undisturbed, preset),
            _uc_figure(plt, out, label, tr, preset),
        ]
    names.append(_spectrum_figure(plt, out, cfg0, undisturbed, traces["eta0.5"], preset))
    return names


def _lambda2_figure(plt, out, label, cfg, tr, undisturbed, preset) -> str:
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(tr["t"], tr["estimates"][:, 0], lw=0.7, alpha=0.8)
    ax.plot(tr["t"], tr["lambda2"][:, 0], "k", lw=2, label="lambda2")
    ax.plot(
        undisturbed["t"],
        undisturbed["lambda2"][:, 0],
        "k--",
        lw=1.2,
        label="lambda2 without disturbance",
    )
    ax.axhline(cfg.control.epsilon, color="r", ls=":", label="epsilon")
    ax.plot([], [], lw=0.7, color="C0", label="estimates lambda2_i")
    ax.set(xlabel="t [s]", ylabel="lambda2", title=f"lambda2 and estimates, {label} ({preset})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(plt, fig, out, f"lambda2_{label}.png")


def _save(plt, fig, out: Path, name: str, tight: bool = True) -> str:
    """Write ``fig`` as ``out/name`` (laid out tight unless it places its own colour bar), close
    it, and return the name the page links to."""
    if tight:
        fig.tight_layout()
    files.save_figure(fig, out / name, dpi=110)
    plt.close(fig)
    return name


def _uc_figure(plt, out, label, tr, preset) -> str:
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.semilogy(tr["t"], np.linalg.norm(tr["u_c"][:, 0], axis=-1) + 1e-12, lw=0.7)
    ax.set(xlabel="t [s]", ylabel="|u^c| [m/s]", title=f"u^c per robot, {label} ({preset})")
    ax.grid(alpha=0.3)
    return _save(plt, fig, out, f"u_c_{label}.png")


def _spectrum_figure(plt, out, cfg, undisturbed, noisy, preset) -> str:
    fig, ax = plt.subplots(figsize=(8, 4))
    step = float(undisturbed["t"][1] - undisturbed["t"][0])
    for label, tr in (("eta = 0", undisturbed), ("eta = 0.5", noisy)):
        f, power = metrics.power_spectrum(tr["u_c"][:-1, 0], step)
        ax.loglog(f[1:], power[1:] + 1e-300, lw=0.8, label=label)
    ax.axvline(10, color="r", ls="--", lw=1, label="10 Hz")
    ax.set(xlabel="f [Hz]", ylabel="power of u^c", title=f"Spectrum of u^c ({preset})")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    return _save(plt, fig, out, "spectrum_u_c.png")


def headline_figure(out: Path, curves: dict) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, pts in curves.items():
        x, y, lo, hi = (np.array(v, dtype=float) for v in zip(*pts, strict=True))
        ax.errorbar(x, y, yerr=[y - lo, hi - y], capsize=2, marker="o", ms=3, label=name)
    ax.set(
        xlabel="p_fail",
        ylabel="P(disconnect), 95 % Wilson",
        ylim=(-0.02, 1.02),
        title="P(disconnect) against p_fail, N = 5, filtered agents",
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(plt, fig, out, "p_disconnect_vs_p_fail.png")


def radio_rate_figure(out: Path, tables: dict[str, Runs]) -> str:
    plt = _plt()
    from .stats import proportion

    fig, ax = plt.subplots(figsize=(8, 4))
    for name in ("reference", "calibrated"):
        runs = tables[f"radio_rate_{name}"]
        periods = runs.values("radio.period")
        for p_fail, style in ((0.0, "-"), (0.3, "--")):
            y = [
                proportion(runs.select(radio__period=t, channel__p_fail=p_fail)).p for t in periods
            ]
            ax.semilogx(
                np.array(periods) * 1e3,
                y,
                style,
                marker="o",
                ms=3,
                label=f"{name}, p_fail {p_fail:g}",
            )
    ax.set(
        xlabel="radio period [ms]",
        ylabel="P(disconnect)",
        ylim=(-0.02, 1.02),
        title="P(disconnect) against the radio period",
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return _save(plt, fig, out, "radio_rate.png")


def grid_figure(summary_rows: list[dict], out: Path, name: str, title: str) -> str:
    """Heat maps of P(disconnect) over (p_fail, eta), one per team size."""
    plt = _plt()
    robots = sorted({int(r["robots"]) for r in summary_rows})
    pf = sorted({float(r["channel.p_fail"]) for r in summary_rows})
    eta = sorted({float(r["channel.noise_var"]) for r in summary_rows})
    cols = min(4, len(robots))
    rows = int(np.ceil(len(robots) / cols))
    fig, axes = plt.subplots(
        rows,
        cols,
        figsize=(max(3.2 * cols, 6.0), max(2.8 * rows, 4.5)),
        squeeze=False,
        layout="constrained",
    )
    im = None
    # more axes than team sizes: the rest stay empty
    for ax, n in zip(axes.flat, robots, strict=False):
        grid = np.full((len(eta), len(pf)), np.nan)
        for r in summary_rows:
            if int(r["robots"]) == n and r["p_disconnect"] is not None:
                row, col = (
                    eta.index(float(r["channel.noise_var"])),
                    pf.index(float(r["channel.p_fail"])),
                )
                grid[row, col] = r["p_disconnect"]
        im = ax.imshow(grid, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="viridis")
        ax.set_xticks(range(len(pf)), [f"{x:g}" for x in pf], fontsize=6, rotation=90)
        ax.set_yticks(range(len(eta)), [f"{x:g}" for x in eta], fontsize=6)
        ax.set_title(f"N = {n} (max P = {np.nanmax(grid):.2f})", fontsize=9)
    for ax in axes.flat[len(robots) :]:
        ax.axis("off")
    fig.supxlabel("p_fail")
    fig.supylabel("eta")
    fig.colorbar(im, ax=axes, shrink=0.8, label="P(disconnect)")
    fig.suptitle(title, fontsize=10)
    return _save(plt, fig, out, f"{name}_heatmap.png", tight=False)


def reproduce(out_dir: str | Path, quick: bool = False, workers: int = 1, log=print) -> Path:
    spec = plan.QUICK if quick else plan.FULL
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    tables = {t.name: run_table(out, t, workers, log) for t in plan.tables(spec)}
    found = {
        p: findings.PresetFindings(p, tables[f"headline_{p}"], tables[f"noise_{p}"])
        for p in plan.STUDY_PRESETS
    }
    figures = dict(
        headline=headline_figure(out, findings.headline_numbers(found)),
        radio_rate=radio_rate_figure(out, tables),
        paper=paper_figures(out, spec),
        grids=[
            grid_figure(
                sweep.summarize(
                    out / f"{g}.csv", ["channel.p_fail", "channel.noise_var", "robots"]
                ),
                out,
                g,
                f"{g.split('_', 1)[1]} preset",
            )
            for g in ("grid_reference", "grid_calibrated")
        ],
    )
    text = render(found, tables, figures, spec, quick, time.time() - t0)
    files.write_text(out / "REPRODUCTION.md", text)
    log(f"reproduce: {out / 'REPRODUCTION.md'} ({(time.time() - t0) / 60:.1f} min)")
    return out / "REPRODUCTION.md"


def render(found, tables, figures, spec: plan.Spec, quick: bool, elapsed: float) -> str:
    command = f"conn-maint reproduce --out <dir>{' --quick' if quick else ''}"
    lines = [
        "# Reproduction of Battagello & Ribeiro, measured",
        "",
        f"Generated by `{command}` ({elapsed / 60:.1f} min on this 2-core machine). Every table "
        f"below is a sweep in this directory (`<table>.csv`, one row per run, resumable). Seeds: "
        f"{spec.seeds} per cell (radio models {spec.radio_seeds}, team-size grids "
        f"{spec.grid_seeds}); the same seeds in every cell of a table"
        + (f"; quick settings: {spec.sets}" if spec.sets else "")
        + ".",
        "",
        "## Presets",
        "",
        *[f"- **{name}**: {presets.describe(name)}" for name in presets.NAMES],
        "",
    ]
    duration = spec.sets.get("duration", presets.load("reference").duration)
    lines += findings.findings_section(found, spec.seeds, duration)
    lines += findings.headline_section(found, figures["headline"])
    lines += findings.deviations_section(tables)
    lines += findings.mitigation_section(tables, spec)
    lines += findings.radios_section(tables)
    lines += findings.radio_rate_section(tables, figures["radio_rate"])
    lines += findings.readings_section(tables, found)
    lines += [
        "## The paper's figures (calibrated preset, seed 0, single runs)",
        "",
        *[f"![{f}]({f})" for f in figures["paper"]],
        "",
        "## Beyond single runs: P(disconnect) over (p_fail, eta) and team size",
        "",
        "`grid_reference.csv` (reference preset, every p_fail and eta of the paper) and "
        "`grid_calibrated.csv` (calibrated preset, p_fail in steps of 0.1, eta 0 and 0.5); "
        "one row per run, `*_summary.csv` one row per cell.",
        "",
        *[f"![{f}]({f})" for f in figures["grids"]],
        "",
    ]
    return "\n".join(lines)
