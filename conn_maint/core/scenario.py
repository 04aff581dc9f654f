"""Scenario generation from a run's seed: obstacles, the initial placement, the initial nu, the
N-gon.

Each quantity has its own child stream of the seed, so that changing (say) the obstacle count does
not move the robots' initial positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConnMaintError
from . import graph

SCENARIO_STREAM = 0x7363656E  # distinct from the channel's stream (see channel.CHANNEL_STREAM)


class ScenarioError(ConnMaintError, ValueError):
    """The scenario cannot be generated as configured (e.g. no connected placement found)."""


@dataclass(frozen=True)
class Scenario:
    positions: np.ndarray  # (N, 2) initial positions [m]
    nu0: np.ndarray  # (N,) initial Fiedler-component estimates
    obstacles: np.ndarray  # (K, 2) point obstacles [m]
    offsets: np.ndarray  # (N, 2) formation targets relative to the formation centre [m]


def ngon_offsets(n: int, radius: float) -> np.ndarray:
    """Vertices of a regular n-gon of circumradius ``radius``, robot 0 at the top,
    counter-clockwise."""
    ang = np.pi / 2 + 2.0 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def generate(cfg, seed: int | None = None) -> Scenario:
    """The scenario of run ``seed`` (default: cfg.seed)."""
    seed = cfg.seed if seed is None else int(seed)
    rng_obst, rng_nu, rng_place = (
        np.random.default_rng(s) for s in np.random.SeedSequence([seed, SCENARIO_STREAM]).spawn(3)
    )
    ob = cfg.obstacles
    obstacles = np.column_stack(
        [
            rng_obst.uniform(ob.x_min, ob.x_max, ob.count),
            rng_obst.uniform(ob.y_min, ob.y_max, ob.count),
        ]
    )
    nu0 = rng_nu.uniform(-cfg.estimator.nu_init, cfg.estimator.nu_init, cfg.robots)
    half = cfg.init.spread / 2.0
    s2 = cfg.sigma2
    for _ in range(cfg.init.max_tries):
        p0 = rng_place.uniform(-half, half, (cfg.robots, 2))
        if graph.lambda2(graph.weights(p0, cfg.radio.range, s2)) > 1e-9:
            break
    else:
        raise ScenarioError(
            f"init.spread = {cfg.init.spread}: no connected initial placement of "
            f"{cfg.robots} robots in {cfg.init.max_tries} draws with radio.range = "
            f"{cfg.radio.range}; reduce init.spread or raise radio.range"
        )
    return Scenario(p0, nu0, obstacles, ngon_offsets(cfg.robots, cfg.formation.radius))
