"""The named settings every study states it used.

- ``reference``: ``config/default.yaml``, our gains with caps on the connectivity law, dt = 1e-3;
- ``paper``: ``config/paper.yaml``, the paper's literal law (no caps, dt = 1e-4, kappa = 1, one
  common first estimate, filter on) with our values for what the paper does not give;
- ``calibrated``: ``config/paper_calibrated.yaml``, the paper's law with the unknowns fitted to
  its published numbers (round 2, docs/calibration/ROUND2.md);
- ``paper_fit``: ``config/paper_fit.yaml``, the same law fitted again with the threshold asked and
  the reading of the failure model searched (round 3, docs/CALIBRATION.md);
- ``stress``: the reference with no formation behaviour and strong obstacles (teams clump and
  split, so the disturbances have something to break).
"""

from __future__ import annotations

from pathlib import Path

from . import config

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
FILES = {
    "reference": "default.yaml",
    "paper": "paper.yaml",
    "calibrated": "paper_calibrated.yaml",
    "paper_fit": "paper_fit.yaml",
}
STRESS = {"formation.gain": 0.0, "obstacles.gain": 30.0}
NAMES = ("reference", "paper", "calibrated", "paper_fit", "stress")


def config_dir() -> Path:
    """The presets beside the package (a source checkout) or in the ament share of an install."""
    if CONFIG_DIR.is_dir():
        return CONFIG_DIR
    from ament_index_python.packages import get_package_share_directory  # a colcon install

    return Path(get_package_share_directory("conn_maint")) / "config"


def load(name: str, **sets) -> config.Config:
    """Preset ``name`` with dotted ``sets`` on top."""
    if name == "stress":
        return load("reference", **{**STRESS, **sets})
    return config.load(config_dir() / FILES[name], sets)


def text(name: str) -> str | None:
    """The YAML text of the preset's file (None for stress, which is the reference plus sets)."""
    if name == "stress":
        return None
    return config.read_scenario_text(str(config_dir() / FILES[name]))


def describe(name: str) -> str:
    cfg = load(name)
    law = "capped" if cfg.control.gain_cap != float("inf") else "uncapped"
    where = "reference + " + ", ".join(f"{k} = {v:g}" for k, v in STRESS.items())
    source = where if name == "stress" else f"`config/{FILES[name]}`"
    return (
        f"{source}: {law} law, dt = {cfg.dt:g} s, kappa = {cfg.control.kappa:g}, "
        f"epsilon = {cfg.control.epsilon:g}, initial z {cfg.estimator.init}, "
        f"reading {cfg.receiver.estimator_input}"
    )
