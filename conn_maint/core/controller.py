"""The complete per-robot law, composed once from the core equations.

``law`` updates the given rows (the whole team in the batch simulator, one robot in a robot node)
from what those rows know: their own state and pose, their neighbours' poses and clean consensus
variables, the nu values received through the channel, and the obstacles near them.
Total command: p_dot_i = u^c_i (low-pass filtered or not) + u^d_i, with
u^d_i = sat(u^f_i + v_ref + u^obs_i, u_max).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import control, estimator, graph


@dataclass(frozen=True)
class LawParams:
    gains: estimator.EstimatorGains
    radio_range: float
    s2: float
    kappa: float
    epsilon: float
    gain_cap: float
    below_epsilon: str
    uc_max: float
    bias_k: float
    u_max: float
    formation_gain: float
    v_ref: np.ndarray
    sensing_radius: float
    obstacle_gain: float
    alpha: float  # low-pass coefficient 1 - e^(-b dt); 1.0 for ideal agents (no filter)

    @classmethod
    def from_config(cls, cfg) -> LawParams:
        c = cfg.control
        alpha = control.lowpass_coefficient(c.lowpass_bandwidth, cfg.dt) if c.lowpass else 1.0
        return cls(
            estimator.EstimatorGains.from_config(cfg.estimator),
            cfg.radio.range,
            cfg.sigma2,
            c.kappa,
            c.epsilon,
            c.gain_cap,
            c.below_epsilon,
            c.uc_max,
            c.bias_k,
            c.u_max,
            cfg.formation.gain,
            np.array([cfg.migration.vx, cfg.migration.vy]),
            cfg.obstacles.sensing_radius,
            cfg.obstacles.gain,
            alpha,
        )

    @property
    def speed_bound(self) -> float:
        """No robot moves faster than this: |u^c| <= uc_max (and so its filtered value), |u^d| <= u_max."""
        return self.uc_max + self.u_max


class LawOutput(NamedTuple):
    a: np.ndarray  # (..., n, m) link weights
    in_range: np.ndarray  # (..., n, m) neighbour mask
    lam_est: np.ndarray  # (..., n) lambda2 estimates (at the start of the step)
    nu_dot: np.ndarray
    z_dot: np.ndarray
    w_dot: np.ndarray
    u_c: np.ndarray  # (..., n, 2) raw connectivity command
    uf: np.ndarray  # (..., n, 2) filter output after this step (= u_c for ideal agents)
    u_d: np.ndarray  # (..., n, 2) saturated desired behaviour
    velocity: np.ndarray  # (..., n, 2) p_dot = uf + u_d


def law(
    prm: LawParams,
    p_self,
    p_nb,
    nu,
    z,
    w,
    nu_recv,
    usable,
    z_nb,
    w_nb,
    off_self,
    off_nb,
    obstacles,
    uf,
) -> LawOutput:
    """Rates and commands of the rows. Neighbour arrays are ``(..., n, m, ...)`` or, for the full
    team, ``(..., m, ...)`` without the row axis. ``usable`` marks links whose nu value arrived."""
    a = graph.weights_from_sq_distances(
        graph.pair_sq_distances(p_self, p_nb), prm.radio_range, prm.s2
    )
    in_range = a > 0.0
    a_nu = np.where(usable, a, 0.0)
    lam = estimator.lambda2_estimate(z, prm.gains)
    nu_dot, z_dot, w_dot = estimator.rates(nu, z, w, a, a_nu, nu_recv, z_nb, w_nb, prm.gains)
    gain = control.connectivity_gain(lam, prm.epsilon, prm.gain_cap, prm.below_epsilon)
    u_c = control.connectivity_control(
        p_self, p_nb, a_nu, nu, nu_recv, gain, prm.kappa, prm.s2, prm.uc_max
    )
    abar = control.bias_weights(lam, a_nu, nu, nu_recv, prm.kappa, prm.epsilon, prm.bias_k, prm.s2)
    u_f = control.formation_control(
        p_self - off_self, p_nb - off_nb, off_self, off_nb, in_range, abar, prm.formation_gain
    )
    u_obs = control.obstacle_avoidance(p_self, obstacles, prm.sensing_radius, prm.obstacle_gain)
    u_d = control.cap_norm(u_f + prm.v_ref + u_obs, prm.u_max)
    uf_next = control.lowpass_step(uf, u_c, prm.alpha) if prm.alpha < 1.0 else u_c
    return LawOutput(a, in_range, lam, nu_dot, z_dot, w_dot, u_c, uf_next, u_d, uf_next + u_d)
