"""Communication graph: Gaussian edge weights with a hard range, Laplacian, lambda2, Fiedler vector.

Shapes: positions ``(..., N, 2)``; weight matrices ``(..., N, N)``. A leading run axis is optional.
"""

from __future__ import annotations

import math

import numpy as np


def sigma2(radio_range: float, delta: float) -> float:
    """sigma^2 = R^2 / (2 ln(1/Delta)), chosen so that a weight at distance R equals Delta."""
    return radio_range**2 / (2.0 * math.log(1.0 / delta))


def pair_offsets(p_self: np.ndarray, p_nb: np.ndarray) -> np.ndarray:
    """p_i - p_j for rows ``p_self (..., n, 2)`` against neighbours ``p_nb (..., n, m, 2)`` or ``(..., m, 2)``."""
    if p_nb.ndim == p_self.ndim:  # full team: every row sees every robot
        p_nb = p_nb[..., None, :, :]
    return p_self[..., :, None, :] - p_nb


def diff_sum(w: np.ndarray, x_self: np.ndarray, x_nb: np.ndarray) -> np.ndarray:
    """sum_j w_ij (x_i - x_j): the Laplacian-type sum every law here uses.

    ``w (..., n, m)``, ``x_self (..., n, k)``; ``x_nb (..., n, m, k)`` (each row its own neighbours) or
    ``(..., m, k)`` (the full team, where it is computed as deg_i x_i - (W x)_i with one matmul).
    """
    if x_nb.ndim == x_self.ndim:  # einsum's row sum is ~3x faster than .sum(axis=-1) on short rows
        return np.einsum("...ij->...i", w)[..., None] * x_self - w @ x_nb
    return np.einsum("...ij,...ijk->...ik", w, x_self[..., :, None, :] - x_nb)


def pair_sq_distances(p_self: np.ndarray, p_nb: np.ndarray) -> np.ndarray:
    """|p_i - p_j|^2 ``(..., n, m)``, neighbours as for ``pair_offsets``."""
    if (
        p_nb.ndim == p_self.ndim
    ):  # full team: one contiguous (n, m) block per coordinate is ~2x faster
        s = np.ascontiguousarray(np.moveaxis(p_self, -1, -2))
        t = s if p_nb is p_self else np.ascontiguousarray(np.moveaxis(p_nb, -1, -2))
        d = s[..., :, :, None] - t[..., :, None, :]
        return np.einsum("...kij,...kij->...ij", d, d)
    d = pair_offsets(p_self, p_nb)
    return np.einsum("...k,...k->...", d, d)


def weights_from_sq_distances(d2: np.ndarray, radio_range: float, s2: float) -> np.ndarray:
    """a_ij = exp(-|d|^2 / (2 sigma^2)) if |d| <= R else 0, from squared distances ``(..., n, m)``.

    Zero distances (a robot with itself) get weight 0, so the diagonal of a full matrix is 0.
    """
    a = np.exp(-d2 / (2.0 * s2))
    return np.where((d2 <= radio_range**2) & (d2 > 0.0), a, 0.0)


def weights(p: np.ndarray, radio_range: float, s2: float) -> np.ndarray:
    """Full weighted adjacency ``(..., N, N)`` of positions ``(..., N, 2)``."""
    return weights_from_sq_distances(pair_sq_distances(p, p), radio_range, s2)


def laplacian(a: np.ndarray) -> np.ndarray:
    """L = D - A for adjacency ``(..., N, N)``."""
    deg = a.sum(axis=-1)
    lap = -a.copy()
    idx = np.arange(a.shape[-1])
    lap[..., idx, idx] += deg
    return lap


def lambda2(a: np.ndarray) -> np.ndarray:
    """Algebraic connectivity (second smallest Laplacian eigenvalue) of ``(..., N, N)``; > 0 iff connected."""
    return np.linalg.eigvalsh(laplacian(a))[..., 1]


def low_spectrum(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lambda2, lambda3, unit Fiedler vector made exactly orthogonal to 1) of ``(..., N, N)``.

    For N = 2 there is no lambda3; it is reported as +inf (nothing else lives orthogonal to 1)."""
    vals, vecs = np.linalg.eigh(laplacian(a))
    l3 = vals[..., 2] if a.shape[-1] > 2 else np.full(vals.shape[:-1], np.inf)
    v = vecs[..., :, 1]
    v = v - v.mean(axis=-1, keepdims=True)
    return vals[..., 1], l3, v / np.linalg.norm(v, axis=-1, keepdims=True)


def fiedler(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lambda2, unit Fiedler vector) of ``(..., N, N)``; the vector's sign is arbitrary."""
    vals, vecs = np.linalg.eigh(laplacian(a))
    return vals[..., 1], vecs[..., :, 1]


def lambda2_gradient(p: np.ndarray, a: np.ndarray, v2: np.ndarray, s2: float) -> np.ndarray:
    """d lambda2 / d p_i = -sum_j a_ij (v_i - v_j)^2 (p_i - p_j) / sigma^2 for a unit Fiedler vector v2.

    Valid where lambda2 is simple and no pair sits exactly at the range edge.
    """
    dv2 = (v2[..., :, None] - v2[..., None, :]) ** 2
    diff = pair_offsets(p, p)
    return -np.einsum("...ij,...ijk->...ik", a * dv2, diff) / s2
