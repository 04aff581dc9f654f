"""Distributed estimator of lambda2 and of the Fiedler vector (Yang et al. 2010) with the PI
average-consensus estimator of Freeman, Yang & Lynch (2006).

State per robot i: nu_i (its Fiedler component), z_i = (z1_i, z2_i) consensus estimates of Ave(nu)
and Ave(nu^2), w_i the PI integral states.

Rows and neighbours: every function takes the rows it updates, ``(..., n)``, and their neighbours'
values ``(..., n, m)`` with weights ``a (..., n, m)``. The batch simulator passes the whole team
(n = m = N, a_ii = 0); a robot node passes its own row (n = 1, m = its neighbours). One function,
two callers.

Equilibrium: nu is a Fiedler vector scaled so that Ave(nu^2) = 1 - k2*lambda2/k3; a unit vector is
nu / sqrt(N * z2_i) (each robot knows N and its own z2_i).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import graph


@dataclass(frozen=True)
class EstimatorGains:
    k1: float
    k2: float
    k3: float
    gamma: float
    kp: float
    ki: float

    @classmethod
    def from_config(cls, est) -> EstimatorGains:
        return cls(est.k1, est.k2, est.k3, est.gamma, est.kp, est.ki)


def consensus_inputs(nu: np.ndarray) -> np.ndarray:
    """s_i = (nu_i, nu_i^2), the local quantities whose team averages the consensus tracks."""
    return np.stack([nu, nu * nu], axis=-1)


def initial_state(nu0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(nu, z, w) at t = 0: each z starts at its own input, integral states at zero."""
    z = consensus_inputs(nu0)
    return nu0.copy(), z, np.zeros_like(z)


def lambda2_estimate(z: np.ndarray, g: EstimatorGains) -> np.ndarray:
    """lambda2_i = (k3 / k2) (1 - z2_i), robot i's estimate of lambda2."""
    return (g.k3 / g.k2) * (1.0 - z[..., 1])


def rates(nu, z, w, a, a_nu, nu_recv, z_nb, w_nb, g: EstimatorGains):
    """Time derivatives (nu_dot, z_dot, w_dot) of the estimator.

    nu ``(..., n)``, z/w ``(..., n, 2)``: the rows being updated.
    a ``(..., n, m)``: link weights, used for the clean consensus exchange of z and w.
    a_nu ``(..., n, m)``: link weights for the nu exchange (a with dropped links zeroed).
    nu_recv ``(..., n, m)``: nu of the neighbours as received through the channel (nu'_j).
    z_nb/w_nb ``(..., n, m, 2)`` or ``(..., m, 2)`` (full team): the neighbours' z and w.
    """
    lap_nu = np.einsum("...ij,...ij->...i", a_nu, nu[..., :, None] - nu_recv)
    lap_z = graph.diff_sum(a, z, z_nb)
    lap_w = graph.diff_sum(a, w, w_nb)
    nu_dot = -g.k1 * z[..., 0] - g.k2 * lap_nu - g.k3 * (z[..., 1] - 1.0) * nu
    z_dot = g.gamma * (consensus_inputs(nu) - z) - g.kp * lap_z + g.ki * lap_w
    w_dot = -g.ki * lap_z
    return nu_dot, z_dot, w_dot
