"""A report of one recording: figures, a Markdown and an HTML page, and summary.json.

Works on any MCAP of ours (the monitor's or ``sim --out``); a truncated file is reported as such,
from what it holds before the cut.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import yaml

from .. import files
from ..core import config, graph, metrics, scenario
from ..recording import bag, summary

FIGURES = ("lambda2.png", "u_c.png", "trajectories.png", "spectrum.png")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def build(path: str | Path, out_dir: str | Path, instants=None) -> dict:
    """Write the report into ``out_dir``; returns the summary (with ``complete`` and
    ``status``)."""
    info = bag.read_run_info(path)
    cfg = config.from_dict(info["config"]).validate()
    status = bag.BagStatus()
    s = summary.series(path, cfg.robots, status)
    summ = summary.from_series(cfg, s)
    summ["complete"] = bool(status["complete"])
    summ["verdict"] = status.verdict()
    summ["status"] = dict(status)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = scenario.generate(cfg)
    plt = _plt()
    _lambda2(plt, s, cfg, out / FIGURES[0])
    _u_c(plt, s, out / FIGURES[1])
    _trajectories(plt, s, cfg, sc, out / FIGURES[2], instants)
    _spectrum(plt, s, out / FIGURES[3])
    files.write_text(out / "summary.json", json.dumps(summ, indent=2) + "\n")
    _pages(path, cfg, summ, out)
    return summ


def _lambda2(plt, s, cfg, dest):
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(s["t_tick"], s["estimates"], lw=0.8, alpha=0.8)  # telemetry: once per radio tick
    ax.plot(s["t"], s["lambda2"], "k", lw=2, label="true lambda2")
    ax.axhline(
        cfg.control.epsilon, color="r", ls="--", lw=1, label=f"epsilon = {cfg.control.epsilon:g}"
    )
    ax.plot([], [], lw=0.8, color="C0", label="robots' estimates lambda2_i")
    ax.set(
        xlabel="t [s]", ylabel="lambda2", title="Algebraic connectivity and the robots' estimates"
    )
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    files.save_figure(fig, dest, dpi=110)
    plt.close(fig)


def _u_c(plt, s, dest):
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, key, title in (
        (axes[0], "u_c", "raw u^c"),
        (axes[1], "u_c_filtered", "applied (filtered) u^c"),
    ):
        ax.plot(s["t_tick"], np.linalg.norm(s[key], axis=-1), lw=0.8)
        ax.set(ylabel="|u^c| [m/s]", title=title)
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("t [s]")
    fig.tight_layout()
    files.save_figure(fig, dest, dpi=110)
    plt.close(fig)


def _trajectories(plt, s, cfg, sc, dest, instants=None):
    t = s["t"]
    picks = instants if instants is not None else np.linspace(t[0], t[-1], 4)
    idx = [int(np.argmin(np.abs(t - x))) for x in picks]
    fig, ax = plt.subplots(figsize=(9, 6))
    if len(sc.obstacles):
        ax.plot(sc.obstacles[:, 0], sc.obstacles[:, 1], ".", color="0.5", ms=3, label="obstacles")
    p = s["positions"]
    for i in range(cfg.robots):
        ax.plot(p[:, i, 0], p[:, i, 1], lw=0.7, alpha=0.6)
    for k in idx:
        a = graph.weights(p[k], cfg.radio.range, cfg.sigma2)
        for i, j in zip(*np.nonzero(np.triu(a)), strict=True):
            ax.plot(p[k, [i, j], 0], p[k, [i, j], 1], color="g", lw=0.3 + 2 * a[i, j], alpha=0.6)
        ax.plot(p[k, :, 0], p[k, :, 1], "o", color="C3", ms=4)
        target = p[k].mean(axis=0) - sc.offsets.mean(axis=0) + sc.offsets
        ax.plot(target[:, 0], target[:, 1], "x", color="C1", ms=5)
        ax.annotate(f"t={t[k]:.2f}s", p[k].max(axis=0), fontsize=7)
    ax.plot([], [], "o", color="C3", label="robots")
    ax.plot([], [], "x", color="C1", label="formation targets")
    ax.plot([], [], color="g", label="radio links (width ~ weight)")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Trajectories", aspect="equal")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    files.save_figure(fig, dest, dpi=110)
    plt.close(fig)


def _spectrum(plt, s, dest):
    tick = float(np.median(np.diff(s["t_tick"])))
    f, power = metrics.power_spectrum(s["u_c"][:-1], tick)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.loglog(f[1:], power[1:] + 1e-300, lw=0.8)
    ax.axvline(10.0, color="r", ls="--", lw=1, label="10 Hz")
    ax.set(
        xlabel="f [Hz]", ylabel="power (sum over robots and axes)", title="Spectrum of the raw u^c"
    )
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    files.save_figure(fig, dest, dpi=110)
    plt.close(fig)


DAMAGE = {
    "truncated": "This recording was cut short",
    "corrupt": "This recording is corrupt",
    "incomplete": "This recording is incomplete (its recorder says topics are short)",
}


def damage_line(summ: dict) -> str:
    """What is wrong with a recording that is not complete, and what the report shows of it."""
    st = summ["status"]
    last = st["last_log_time"] * 1e-9 if st["last_log_time"] else 0.0
    why = f" ({st['error']})" if st.get("error") else ""
    return (
        f"{DAMAGE[summ['verdict']]}{why}: shown is what it holds, up to t = {last:.3f} s, "
        f"{summ['steps_recorded']} of {summ['steps_expected']} steps"
    )


def _pages(path, cfg, summ, out):
    run = summ["runs"][0]
    warn = "" if summ["complete"] else f"**{damage_line(summ)}**\n\n"
    rows = "\n".join(f"| {k} | {v} |" for k, v in run.items())
    md = (
        f"# Report: {Path(path).name}\n\n{warn}| metric | value |\n|---|---|\n{rows}\n\n"
        + "".join(f"![{f}]({f})\n\n" for f in FIGURES)
        + "## Configuration\n\n```yaml\n"
        + yaml.safe_dump(cfg.to_dict(), sort_keys=False)
        + "```\n"
    )
    files.write_text(out / "report.md", md)
    body = "".join(f'<p><img src="{f}" alt="{f}"></p>' for f in FIGURES)
    table = "".join(
        f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(v))}</td></tr>"
        for k, v in run.items()
    )
    files.write_text(
        out / "index.html",
        "<!doctype html><html><head><meta "
        f"charset='utf-8'><title>{html.escape(Path(path).name)}</title></head>"
        "<body><h1>Report: "
        f"{html.escape(Path(path).name)}</h1><p>{html.escape(warn)}</p><table>{table}</table>"
        f"{body}<h2>Configuration</h2>"
        f"<pre>{html.escape(json.dumps(cfg.to_dict(), indent=2))}</pre></body></html>",
    )
