"""The true lambda2 of a team, step after step, exact and cheap (compiled): the monitor's equation.

lambda2 of L = D - A is the smallest eigenvalue of L on the subspace orthogonal to 1. A Householder
reflection H that maps 1/sqrt(N) to e_0 turns L into H L H, whose first row and column are zero;
its trailing (N-1) x (N-1) block B holds lambda2..lambdaN. Each step:

1. one Rayleigh-quotient-iteration step refines the unit vector x carried from the previous step
   (solve (B - rho0 I) y = x, x <- y / |y|), and rho = x'Bx, an upper bound of lambda2
   (Courant-Fischer);
2. a Cholesky factorisation of B - (rho - tol) I that succeeds proves lambda2 >= rho - tol
   (Cholesky is backward stable, so success means B - (rho - tol) I + E > 0 with |E| well below
   tol);
3. where it fails (first step, a crossing of lambda2 and lambda3, a disconnection), a full
   symmetric eigensolve gives lambda2 and restarts the vector.

So every step's lambda2 is known to within ``tol`` (1e-13 relative, plus rounding of B) and the
minimum over a run and the first step with lambda2 <= CONNECTED_TOL equal solving every step.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import allocating_jit, inline_jit, jit
from .law import edge_weight
from .metrics import CONNECTED_TOL

REL_TOL = 1e-13  # certified width of the interval of lambda2, relative to max(1, lambda2)
EPS = 2.220446049250313e-16
RQI_STEPS = 2  # refinements tried before a full eigensolve


@jit
def weight_matrix(p, radio_range, s2, a):
    """Fill ``a (N, N)`` with the weights of positions ``p (N, 2)`` (zero diagonal)."""
    n = p.shape[0]
    for i in range(n):
        a[i, i] = 0.0
        for j in range(i + 1, n):
            dx = p[i, 0] - p[j, 0]
            dy = p[i, 1] - p[j, 1]
            w = edge_weight(dx * dx + dy * dy, radio_range, s2)
            a[i, j] = w
            a[j, i] = w


@jit
def deflated_laplacian(a, b, work):
    """Fill ``b (N-1, N-1)`` with the block of H L H orthogonal to 1 (see the module docstring).
    ``work`` is a scratch vector of length N."""
    n = a.shape[0]
    # v = 1/sqrt(n) - e_0, beta = 2 / v'v; Lv = L 1/sqrt(n) - L e_0 = -L e_0 (since L 1 = 0)
    q = 1.0 / math.sqrt(n)
    vv = (q - 1.0) ** 2 + (n - 1) * q * q
    beta = 2.0 / vv
    deg0 = 0.0
    for j in range(n):
        deg0 += a[0, j]
    for i in range(n):  # work = L v = -(column 0 of L)
        work[i] = a[i, 0] if i else -deg0
    c = (q - 1.0) * work[0]
    for i in range(1, n):
        c += q * work[i]
    for i in range(1, n):
        deg = 0.0
        for j in range(n):
            deg += a[i, j]
        for j in range(1, n):
            lij = deg if i == j else -a[i, j]
            # M = L - beta w v' - beta v w' + beta^2 c v v', with v_i = q for i >= 1
            b[i - 1, j - 1] = lij - beta * q * (work[i] + work[j]) + beta * beta * c * q * q


@inline_jit
def _rayleigh(b, x):
    rho = 0.0
    n = b.shape[0]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += b[i, j] * x[j]
        rho += x[i] * s
    return rho


@jit
def _rqi_step(b, x, rho, m, y):
    """x <- (B - rho I)^-1 x / norm, by Gaussian elimination with partial pivoting. False (x kept)
    where the system is exactly singular or the result is not finite."""
    n = b.shape[0]
    for i in range(n):
        for j in range(n):
            m[i, j] = b[i, j]
        m[i, i] -= rho
        y[i] = x[i]
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(m[i, c]) > abs(m[piv, c]):
                piv = i
        if m[piv, c] == 0.0:
            return False
        if piv != c:
            for j in range(n):
                m[c, j], m[piv, j] = m[piv, j], m[c, j]
            y[c], y[piv] = y[piv], y[c]
        for i in range(c + 1, n):
            f = m[i, c] / m[c, c]
            for j in range(c, n):
                m[i, j] -= f * m[c, j]
            y[i] -= f * y[c]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for j in range(i + 1, n):
            s -= m[i, j] * y[j]
        y[i] = s / m[i, i]
    norm = 0.0
    for i in range(n):
        norm += y[i] * y[i]
    norm = math.sqrt(norm)
    if not (norm > 0.0 and math.isfinite(norm)):
        return False
    for i in range(n):
        x[i] = y[i] / norm
    return True


@jit
def positive_definite(b, sigma, m):
    """True when the Cholesky factorisation of B - sigma I succeeds (all pivots > 0)."""
    n = b.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = b[i, j] - (sigma if i == j else 0.0)
            for q in range(j):
                s -= m[i, q] * m[j, q]
            if i == j:
                if not s > 0.0:
                    return False
                m[i, i] = math.sqrt(s)
            else:
                m[i, j] = s / m[j, j]
    return True


@jit
def _tolerance(b, rho):
    """Width of the certified interval: REL_TOL relative, plus a bound on the rounding of B."""
    n = b.shape[0]
    norm = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += abs(b[i, j])
        norm = max(norm, s)
    return REL_TOL * max(1.0, abs(rho)) + 4.0 * (n + 1) * EPS * norm


@allocating_jit
def smallest_eigenpair(b, x):
    """The smallest eigenvalue of symmetric ``b`` by a full eigensolve; its unit vector into
    ``x``. (LAPACK's arrays are made and freed here: the callers, compiled without reference
    counting, get a float.)"""
    vals, vecs = np.linalg.eigh(b)
    for i in range(b.shape[0]):
        x[i] = vecs[i, 0]
    return vals[0]


@jit
def track_lambda2(b, x, m, y):
    """(lambda2, solved): lambda2 of the deflated Laplacian ``b`` to within the certified
    tolerance, refining the carried unit vector ``x`` (length N-1; all zeros = none yet).
    ``solved`` says whether a full eigensolve was needed. ``m (N-1, N-1)``, ``y (N-1,)`` are
    scratch."""
    n = b.shape[0]
    if n == 1:
        x[0] = 1.0
        return b[0, 0], False
    norm = 0.0
    for i in range(n):
        norm += x[i] * x[i]
    if norm == 0.0:
        return smallest_eigenpair(b, x), True
    rho = _rayleigh(b, x)
    for _ in range(RQI_STEPS):
        _rqi_step(b, x, rho, m, y)
        rho = _rayleigh(b, x)
        if (
            rho <= CONNECTED_TOL
        ):  # an upper bound at the tolerance: disconnected; its exact value next
            break
        if positive_definite(b, rho - _tolerance(b, rho), m):
            return rho, False
    return smallest_eigenpair(b, x), True
