"""The paper's study in one command: findings with verdicts, the paper's figures from single runs,
and what the paper could not show, P(disconnect) over (p_fail, eta) for N = 3..10 by Monte Carlo.

Writes into one directory: REPRODUCTION.md, the figures, grid.csv (one row per run; resumable) and
grid_summary.csv (one row per cell).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import files
from ..core import config, metrics
from ..sim import batch
from . import paper_table, sweep

FULL = dict(
    seeds=100,
    dt_check_seeds=100,
    paired_seeds=1000,
    p_fail=[round(0.05 * i, 2) for i in range(15)],
    noise=[0, 0.1, 0.3, 0.5, 1, 5],
    robots=list(range(3, 11)),
)
QUICK = dict(
    seeds=4, dt_check_seeds=2, paired_seeds=4, p_fail=[0.0, 0.4], noise=[0, 0.5], robots=[3, 5]
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _single(sets):
    cfg = config.load(None, sets)
    return cfg, batch.simulate(cfg, [cfg.seed], record_runs=[0], record_every=1).trace.arrays()


def paper_figures(out: Path) -> list[str]:
    """The paper's figures, from seed 0 of the reference scenario (N = 5, 150 obstacles)."""
    plt = _plt()
    cfg0, undisturbed = _single({})
    names = []
    traces = {}
    for label, sets in (
        ("pfail0.2", {"channel.p_fail": 0.2}),
        ("eta0.5", {"channel.noise_var": 0.5}),
    ):
        cfg, tr = _single(sets)
        traces[label] = tr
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
        ax.set(
            xlabel="t [s]",
            ylabel="lambda2",
            title=f"lambda2, lambda2_i and undisturbed lambda2, {label}",
        )
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        name = f"lambda2_{label}.png"
        files.save_figure(fig, out / name, dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(tr["t"], np.linalg.norm(tr["u_c"][:, 0], axis=-1), lw=0.7)
        ax.set(xlabel="t [s]", ylabel="|u^c| [m/s]", title=f"u^c per robot, {label}")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        files.save_figure(fig, out / f"u_c_{label}.png", dpi=110)
        plt.close(fig)
        names += [name, f"u_c_{label}.png"]
    fig, ax = plt.subplots(figsize=(8, 4))
    for label, tr in (("eta = 0", undisturbed), ("eta = 0.5", traces["eta0.5"])):
        f, power = metrics.power_spectrum(tr["u_c"][:-1, 0], cfg0.dt)
        ax.loglog(f[1:], power[1:] + 1e-300, lw=0.8, label=label)
    ax.axvline(10, color="r", ls="--", lw=1, label="10 Hz")
    ax.set(xlabel="f [Hz]", ylabel="power of u^c", title="Spectrum of u^c with and without noise")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    files.save_figure(fig, out / "spectrum_u_c.png", dpi=110)
    plt.close(fig)
    return names + ["spectrum_u_c.png"]


def grid_figures(summary_rows: list[dict], out: Path, prefix: str, title: str) -> list[str]:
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
    # more axes than teams: the rest stay empty
    for ax, n in zip(axes.flat, robots, strict=False):
        grid = np.full((len(eta), len(pf)), np.nan)
        for r in summary_rows:
            if int(r["robots"]) == n:
                grid[
                    eta.index(float(r["channel.noise_var"])), pf.index(float(r["channel.p_fail"]))
                ] = np.nan if r["p_disconnect"] is None else r["p_disconnect"]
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
    heat = f"{prefix}heatmap_p_disconnect.png"
    # constrained layout keeps titles and labels inside the canvas
    files.save_figure(fig, out / heat, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4))
    for n in robots:
        pts = sorted(
            (float(r["channel.p_fail"]), r)
            for r in summary_rows
            if int(r["robots"]) == n and float(r["channel.noise_var"]) == 0.0
        )
        x = [p for p, _ in pts]
        y = np.array([r["p_disconnect"] for _, r in pts], dtype=float)
        lo = np.array([r["ci95_lo"] for _, r in pts], dtype=float)
        hi = np.array([r["ci95_hi"] for _, r in pts], dtype=float)
        ax.errorbar(x, y, yerr=[y - lo, hi - y], capsize=2, marker="o", ms=3, label=f"N = {n}")
    ax.set(
        xlabel="p_fail",
        ylabel="P(disconnect), 95 % Wilson",
        title=f"{title} (eta = 0)",
        ylim=(-0.02, 1.02),
    )
    ax.legend(fontsize=7, ncol=4)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    line = f"{prefix}p_disconnect_vs_p_fail.png"
    files.save_figure(fig, out / line, dpi=110)
    plt.close(fig)
    return [heat, line]


def _grid(out: Path, name: str, spec: dict, base: config.Config, workers: int, log) -> list[dict]:
    grid = [
        ("channel.p_fail", spec["p_fail"]),
        ("channel.noise_var", spec["noise"]),
        ("robots", spec["robots"]),
    ]
    path = str(out / f"{name}.csv")
    keys = [k for k, _ in grid]
    t = time.time()
    allcells = sweep.cells(base, grid, spec["seeds"])
    runs = sweep.run(allcells, keys, path, workers)
    log(f"reproduce: {name}: {len(allcells)} cells, {runs} runs run now ({time.time() - t:.0f} s)")
    return sweep.write_summary(path, keys)[0]


def reproduce(out_dir: str | Path, quick: bool = False, workers: int = 2, log=print) -> Path:
    spec = QUICK if quick else FULL
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    st = paper_table.study(
        spec["seeds"], spec["dt_check_seeds"], spec["paired_seeds"], log=lambda s: None
    )
    t_findings = time.time() - t0
    log(f"reproduce: findings in {t_findings:.0f} s")
    figs = paper_figures(out)
    rows = _grid(out, "grid", spec, config.Config(), workers, log)
    stress_spec = dict(spec, robots=[5])
    stress_rows = _grid(
        out,
        "stress_grid",
        stress_spec,
        config.Config().replace(**paper_table.STRESS),
        workers,
        log,
    )
    grid_figs = grid_figures(rows, out, "", "Reference scenario")
    stress_figs = grid_figures(
        stress_rows, out, "stress_", "Stress scenario (no formation term, obstacles.gain 30)"
    )
    elapsed = time.time() - t0
    command = f"conn-maint reproduce --out {out}{' --quick' if quick else ''}"
    text = paper_table.render(
        st,
        spec["seeds"],
        command,
        t_findings,
        title="# Reproduction of Battagello & Ribeiro, measured",
    )
    n_any = sum((r["p_disconnect"] or 0) > 0 for r in rows)
    n_stress = sum((r["p_disconnect"] or 0) > 0 for r in stress_rows)
    text += "\n".join(
        [
            "",
            f"Whole command: {elapsed / 60:.1f} min ({'quick' if quick else 'full'} settings: "
            f"{spec['seeds']} seeds per "
            f"cell, p_fail {spec['p_fail']}, eta {spec['noise']}, N {spec['robots']}).",
            "",
            "## The paper's figures (seed 0, N = 5, 150 obstacles)",
            "",
            *[f"![{f}]({f})" for f in figs],
            "",
            "## Beyond single runs: P(disconnect) over (p_fail, eta) and team size",
            "",
            f"Reference scenario: {n_any} of {len(rows)} cells have any disconnection "
            f"({spec['seeds']} seeds each; `grid.csv`, one row per run; `grid_summary.csv`, one "
            "row per cell).",
            "",
            *[f"![{f}]({f})" for f in grid_figs],
            "",
            f"Stress scenario (N = 5): {n_stress} of {len(stress_rows)} cells have any "
            "disconnection "
            "(`stress_grid.csv`, `stress_grid_summary.csv`).",
            "",
            *[f"![{f}]({f})" for f in stress_figs],
            "",
        ]
    )
    files.write_text(out / "REPRODUCTION.md", text)
    log(f"reproduce: {out / 'REPRODUCTION.md'} ({elapsed / 60:.1f} min)")
    return out / "REPRODUCTION.md"
