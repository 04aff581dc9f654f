"""Control laws: connectivity (Sabattini et al.), formation with bounded bias, obstacle avoidance,
saturation and the exactly discretised low-pass filter.

Rows/neighbours convention as in ``estimator``: ``diff (..., n, m, 2)`` holds p_i - p_j.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import graph

_X_LIMIT = (
    300.0  # |x| beyond which csch^2(x) underflows to 0 anyway; clipping avoids sinh overflow
)


def csch2(x: np.ndarray) -> np.ndarray:
    """csch^2(x) = 1/sinh^2(x), infinite at 0."""
    s = np.sinh(np.clip(x, -_X_LIMIT, _X_LIMIT))
    with np.errstate(divide="ignore"):
        return 1.0 / (s * s)


def connectivity_gain(
    lam_est: np.ndarray, epsilon: float, gain_cap: float, below: str
) -> np.ndarray:
    """The scalar gain csch^2(lambda2_i - epsilon) of the connectivity law, kept finite.

    The potential coth(lambda2 - eps) is singular at lambda2_i = eps, so the gain is capped at
    ``gain_cap`` (reached where |lambda2_i - eps| <= asinh(1/sqrt(gain_cap))).
    Below eps: ``even`` evaluates csch^2 as is; csch^2 is even, so the gain *weakens* as the estimate
    falls further below eps (the paper's law and its failure mechanism). ``saturate`` holds the cap
    for every estimate below the point where the cap is reached, so a low estimate pulls hardest.
    """
    x = np.asarray(lam_est, dtype=float) - epsilon
    g = np.minimum(csch2(x), gain_cap)
    if below == "saturate":
        x_cap = math.asinh(1.0 / math.sqrt(gain_cap))
        g = np.where(x <= x_cap, gain_cap, g)
    elif below != "even":
        raise ValueError(f"control.below_epsilon = {below!r}: must be even or saturate")
    return g


def cap_norm(u: np.ndarray, limit: float) -> np.ndarray:
    """Scale each 2-vector of ``u (..., 2)`` down to norm <= limit (direction kept)."""
    norm = np.sqrt(np.einsum("...k,...k->...", u, u))
    scale = np.where(norm > limit, limit / np.where(norm > 0.0, norm, 1.0), 1.0)
    return u * scale[..., None]


def connectivity_control(
    p_self, p_nb, a_nu, nu, nu_recv, gain, kappa: float, s2: float, uc_max: float
):
    """u^c_i = -(kappa/sigma^2) g_i sum_j a_ij (nu_i - nu'_j)^2 (p_i - p_j), norm capped at uc_max."""
    wgt = a_nu * (nu[..., :, None] - nu_recv) ** 2
    pull = graph.diff_sum(wgt, p_self, p_nb)
    return cap_norm(-(kappa / s2) * gain[..., None] * pull, uc_max)


def bias_weights(
    lam_est, a_nu, nu, nu_recv, kappa: float, epsilon: float, bias_k: float, s2: float
):
    """a_bar_ij = kappa csch^2(lambda_hat_i - eps) (nu_i - nu'_j)^2 a_ij / sigma^2 with
    lambda_hat_i = max(lambda2_i, k*eps): bounded by csch^2((k-1) eps) whatever the estimate does."""
    lam_hat = np.maximum(lam_est, bias_k * epsilon)
    g = csch2(lam_hat - epsilon)
    return kappa * g[..., None] * (nu[..., :, None] - nu_recv) ** 2 * a_nu / s2


def formation_control(e_self, e_nb, off_self, off_nb, in_range, abar, gain: float):
    """u^f_i = gain [-sum_{j in N_i} (e_i - e_j) + sum_{j in N_i} a_bar_ij (pbar_i - pbar_j)], e = p - pbar.

    The paper's u^d = -L* p + b with b_i = sum_{j in N_i} (1 + a_bar_ij) (pbar_i - pbar_j) (seed eqs. 15-16):
    the consensus part -L* (p - pbar), plus the a_bar part of the bias, which cancels u^c = -L_bar p in
    exact formation while a_bar is evaluated at the robot's own estimate (above k*epsilon).
    ``e_nb``/``off_nb`` as for ``graph.diff_sum``; ``in_range`` marks the neighbours N_i; ``abar`` is zero
    outside them.
    """
    consensus = graph.diff_sum(np.where(in_range, 1.0, 0.0), e_self, e_nb)
    bias = graph.diff_sum(abar, off_self, off_nb)
    return gain * (bias - consensus)


class ObstaclePairs(NamedTuple):
    """Candidate obstacles as a flat list of (row, obstacle) pairs, for rows whose lists differ in length.

    ``row`` indexes the rows of the positions flattened to ``(rows, 2)``; ``xy (P, 2)`` is each pair's
    obstacle. Pairs are sorted by row and, within a row, by obstacle index.
    """

    row: np.ndarray
    xy: np.ndarray


def _repulsion(dx, dy, radius: float, gain: float):
    """Per robot-obstacle pair, the factor m with u = m (p - o): gain (1 - d/radius)^2 / d for 0 < d < radius."""
    dist = np.sqrt(dx * dx + dy * dy)
    near = (dist < radius) & (dist > 0.0)
    return np.where(near, gain * (1.0 - dist / radius) ** 2 / np.where(near, dist, 1.0), 0.0)


def obstacle_avoidance(p, obstacles, radius: float, gain: float):
    """Bounded repulsion from point obstacles closer than ``radius``.

    u_i = gain sum_o (1 - d_io/radius)^2 (p_i - o)/d_io for d_io < radius: at most ``gain`` per obstacle,
    zero at the sensing edge with zero slope (no jump when an obstacle comes into view).
    ``obstacles`` is ``(..., K, 2)`` (shared by the rows), ``(..., n, K, 2)`` (per row, e.g. a robot's
    sensed list or a candidate list padded with far-away points) or ``ObstaclePairs``.
    """
    if isinstance(obstacles, ObstaclePairs):
        px, py = p[..., 0].ravel()[obstacles.row], p[..., 1].ravel()[obstacles.row]
        dx, dy = px - obstacles.xy[:, 0], py - obstacles.xy[:, 1]
        mag = _repulsion(dx, dy, radius, gain)
        rows = p.size // 2
        u = np.stack(
            [
                np.bincount(obstacles.row, mag * dx, rows),
                np.bincount(obstacles.row, mag * dy, rows),
            ],
            axis=-1,
        )
        return u.reshape(p.shape)
    if obstacles.ndim == p.ndim:
        obstacles = obstacles[..., None, :, :]
    dx = p[..., :, None, 0] - obstacles[..., 0]
    dy = p[..., :, None, 1] - obstacles[..., 1]
    mag = _repulsion(dx, dy, radius, gain)
    return np.stack([np.sum(mag * dx, axis=-1), np.sum(mag * dy, axis=-1)], axis=-1)


FAR_AWAY = 1e12  # padding for candidate lists: never within any sensing radius


def _near(p, obstacles, radius: float) -> np.ndarray:
    """(..., n, K) mask: obstacle k closer than ``radius`` to row i."""
    dx = p[..., :, None, 0] - obstacles[..., None, :, 0]
    dy = p[..., :, None, 1] - obstacles[..., None, :, 1]
    return dx * dx + dy * dy < radius * radius


def obstacle_candidates(p, obstacles, radius: float):
    """Per row, the obstacles closer than ``radius``: ``(..., n, C, 2)``, padded with far-away points.

    ``p (..., n, 2)``, ``obstacles (..., K, 2)``. Obstacles keep their index order, so a sum over the
    candidates adds the same terms in the same order as a sum over all obstacles (plus exact zeros).
    The world uses it for what robot i senses.
    """
    near = _near(p, obstacles, radius)
    rank = np.cumsum(near, axis=-1) - 1  # slot of each near obstacle in its row's list
    c = max(int(rank[..., -1].max(initial=-1)) + 1, 1) if near.shape[-1] else 1
    cand = np.full(near.shape[:-1] + (c, 2), FAR_AWAY)
    hit = np.nonzero(near)
    full = np.broadcast_to(obstacles[..., None, :, :], near.shape + (2,))
    cand[hit[:-1] + (rank[hit],)] = full[hit]
    return cand


def obstacle_pairs(p, obstacles, radius: float) -> ObstaclePairs:
    """The obstacles closer than ``radius`` to each row as ``ObstaclePairs`` (no padding: the batch
    simulator's candidate lists, valid for several steps when ``radius`` includes the travel meanwhile).

    ``p (..., n, 2)``, ``obstacles (..., K, 2)`` with the same leading axes as ``p``.
    """
    near = _near(p, obstacles, radius)
    rows, per_row = (
        p.size // 2,
        p.shape[-2],
    )  # explicit sizes: -1 cannot be inferred with zero obstacles
    row, k = np.nonzero(near.reshape(rows, near.shape[-1]))
    per_set = obstacles.reshape(rows // per_row, *obstacles.shape[-2:])
    return ObstaclePairs(row, per_set[row // per_row, k])


def lowpass_coefficient(bandwidth: float, dt: float) -> float:
    """Exact zero-order-hold discretisation of H(s) = b/(s+b): u_f <- u_f + (1 - e^(-b dt)) (u - u_f)."""
    return 1.0 - math.exp(-bandwidth * dt)


def lowpass_step(uf: np.ndarray, u: np.ndarray, alpha: float) -> np.ndarray:
    return uf + alpha * (u - uf)
