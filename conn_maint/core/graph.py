"""The communication graph for analysis: weight matrices, Laplacian, lambda2, Fiedler vector,
gradient.

The edge weight is ``core.law.edge_weight`` (the compiled equation the robots and the batch use);
these are numpy conveniences around it for the monitor node, the relay, reports and tests.
Shapes: positions ``(..., N, 2)``; weight matrices ``(..., N, N)``. A leading run axis is optional.
"""

from __future__ import annotations

import math

import numpy as np

from . import spectrum


def sigma2(radio_range: float, delta: float) -> float:
    """sigma^2 = R^2 / (2 ln(1/Delta)), chosen so that a weight at distance R equals Delta."""
    return radio_range**2 / (2.0 * math.log(1.0 / delta))


def weights(p: np.ndarray, radio_range: float, s2: float) -> np.ndarray:
    """Full weighted adjacency ``(..., N, N)`` of positions ``(..., N, 2)`` (zero diagonal)."""
    p = np.asarray(p, dtype=float)
    flat = np.ascontiguousarray(p.reshape(-1, *p.shape[-2:]))
    out = np.empty(flat.shape[:-1] + (flat.shape[-2],))
    for r in range(len(flat)):
        spectrum.weight_matrix(flat[r], radio_range, s2, out[r])
    return out.reshape(p.shape[:-1] + (p.shape[-2],))


def in_range(p: np.ndarray, radio_range: float, s2: float) -> np.ndarray:
    """``(..., N, N)`` True where robot j is within radio range of robot i (i != j)."""
    return weights(p, radio_range, s2) > 0.0


def laplacian(a: np.ndarray) -> np.ndarray:
    """L = D - A for adjacency ``(..., N, N)``."""
    deg = a.sum(axis=-1)
    lap = -a.copy()
    idx = np.arange(a.shape[-1])
    lap[..., idx, idx] += deg
    return lap


def lambda2(a: np.ndarray) -> np.ndarray:
    """Algebraic connectivity (second smallest Laplacian eigenvalue) of ``(..., N, N)``; > 0 iff
    connected."""
    return np.linalg.eigvalsh(laplacian(a))[..., 1]


def fiedler(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lambda2, unit Fiedler vector) of ``(..., N, N)``; the vector's sign is arbitrary."""
    vals, vecs = np.linalg.eigh(laplacian(a))
    return vals[..., 1], vecs[..., :, 1]


def lambda2_gradient(p: np.ndarray, a: np.ndarray, v2: np.ndarray, s2: float) -> np.ndarray:
    """d lambda2 / d p_i = -sum_j a_ij (v_i - v_j)^2 (p_i - p_j) / sigma^2 for a unit Fiedler
    vector.

    Valid where lambda2 is simple and no pair sits exactly at the range edge.
    """
    dv2 = (v2[..., :, None] - v2[..., None, :]) ** 2
    diff = p[..., :, None, :] - p[..., None, :, :]
    return -np.einsum("...ij,...ijk->...ik", a * dv2, diff) / s2
