"""Estimator: convergence to the true lambda2 and Fiedler direction on fixed graphs; PI consensus."""

import numpy as np
import pytest
import scipy.linalg

from conn_maint.core import config, estimator

GAINS = estimator.EstimatorGains.from_config(config.Config().estimator)


def run_fixed(a, nu0, seconds, dt=1e-4, g=GAINS):
    nu, z, w = estimator.initial_state(nu0)
    for _ in range(int(seconds / dt)):
        nd, zd, wd = estimator.rates(
            nu, z, w, a, a, np.broadcast_to(nu[None, :], a.shape), z, w, g
        )
        nu, z, w = nu + dt * nd, z + dt * zd, w + dt * wd
    return nu, z, w


GRAPHS = {
    # weighted path, ring with a chord and a random geometric graph: lambda2 simple in each
    "path": np.array(
        [
            [0, 0.8, 0, 0, 0],
            [0.8, 0, 0.5, 0, 0],
            [0, 0.5, 0, 0.9, 0],
            [0, 0, 0.9, 0, 0.6],
            [0, 0, 0, 0.6, 0],
        ]
    ),
    "ring_chord": None,
    "geometric": None,
}
ring = np.zeros((6, 6))
for i in range(6):
    ring[i, (i + 1) % 6] = ring[(i + 1) % 6, i] = 0.7
ring[0, 3] = ring[3, 0] = 0.4
GRAPHS["ring_chord"] = ring
rng = np.random.default_rng(5)
pts = rng.uniform(0, 12, (5, 2))
d2 = ((pts[:, None] - pts[None]) ** 2).sum(-1)
geo = np.where((d2 > 0) & (d2 <= 256), np.exp(-d2 / (2 * 79.53)), 0.0)
GRAPHS["geometric"] = geo


WEAK = pytest.mark.xfail(
    strict=True,
    reason=(
        "known limit of the default gains: on this path graph (lambda2 = 0.25) the PI consensus disagreement "
        "decays at ~0.7/s, slower than nu's normalisation mode (~2*k3), so the timescale separation the "
        "estimator needs fails and it does not settle (docs/PARAMETERS.md)"
    ),
)


@pytest.mark.parametrize("name", [pytest.param("path", marks=WEAK), "ring_chord", "geometric"])
def test_converges_to_true_lambda2_and_fiedler_direction(name):
    a = GRAPHS[name]
    lap = np.diag(a.sum(1)) - a
    vals, vecs = scipy.linalg.eigh(lap)
    l2, v2 = vals[1], vecs[:, 1]
    nu0 = np.random.default_rng(0).uniform(-1, 1, len(a))
    # Convergence is slow on purpose-chosen weak graphs: nu aligns at rate k2*(lambda3 - lambda2) and the
    # PI consensus disagreement decays at about ki^2 lambda2^2 / (gamma + kp lambda2) (docs/PARAMETERS.md);
    # 30 s covers more than ten time constants of the slowest graph here.
    nu, z, _ = run_fixed(a, nu0, 30.0, dt=1e-3)
    est = estimator.lambda2_estimate(z, GAINS)
    assert est == pytest.approx(np.full(len(a), l2), rel=1e-3)
    cos = abs(nu @ v2) / np.linalg.norm(nu)
    assert cos > 0.999
    # equilibrium amplitude: Ave(nu^2) = 1 - k2 lambda2 / k3
    assert np.mean(nu**2) == pytest.approx(1 - GAINS.k2 * l2 / GAINS.k3, rel=1e-3)


def test_pi_consensus_tracks_the_average_of_constant_inputs():
    a = GRAPHS["ring_chord"]
    s = np.array([0.3, -1.0, 2.0, 0.5, 0.0, 1.1])
    z = np.zeros((6, 1))
    w = np.zeros((6, 1))
    g, kp, ki, dt = GAINS.gamma, GAINS.kp, GAINS.ki, 1e-4
    lap = np.diag(a.sum(1)) - a
    for _ in range(int(3.0 / dt)):
        zd = g * (s[:, None] - z) - kp * lap @ z + ki * lap @ w
        wd = -ki * lap @ z
        z, w = z + dt * zd, w + dt * wd
    # the same law through the estimator's own rates: nu frozen by zero nu gains
    frozen = estimator.EstimatorGains(0.0, 1.0, 0.0, g, kp, ki)
    nu = np.sqrt(np.abs(s)) * np.sign(s)
    zz, ww = estimator.consensus_inputs(nu) * 0, np.zeros((6, 2))
    for _ in range(int(3.0 / dt)):
        _, zd, wd = estimator.rates(nu, zz, ww, a, a * 0, np.zeros((6, 6)), zz, ww, frozen)
        zz, ww = zz + dt * zd, ww + dt * wd
    assert z[:, 0] == pytest.approx(np.full(6, s.mean()), abs=1e-6)
    assert zz[:, 0] == pytest.approx(np.full(6, nu.mean()), abs=1e-6)
    assert zz[:, 1] == pytest.approx(np.full(6, np.mean(nu**2)), abs=1e-6)


def test_one_row_call_equals_full_team_call():
    """A robot node passes its own row and its neighbours; the batch passes everything."""
    a = GRAPHS["geometric"]
    r = np.random.default_rng(2)
    nu, z, w = r.normal(size=5), r.normal(size=(5, 2)), r.normal(size=(5, 2))
    recv = np.broadcast_to(nu[None, :], (5, 5)) + r.normal(size=(5, 5)) * 0.1
    full = estimator.rates(nu, z, w, a, a, recv, z, w, GAINS)
    for i in range(5):
        nb = np.nonzero(a[i])[0]
        row = estimator.rates(
            nu[i : i + 1],
            z[i : i + 1],
            w[i : i + 1],
            a[i : i + 1, nb],
            a[i : i + 1, nb],
            recv[i : i + 1, nb],
            z[nb][None],
            w[nb][None],
            GAINS,
        )
        for f, rr in zip(full, row):
            assert rr[0] == pytest.approx(f[i], abs=1e-12)
