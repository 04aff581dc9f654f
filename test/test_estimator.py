"""Estimator: convergence to the true lambda2 and Fiedler direction on fixed graphs; PI
consensus."""

import numpy as np
import pytest
import scipy.linalg

from conn_maint.core import config, law

CFG = config.load(None, {"control.kappa": 0.0, "formation.gain": 0.0, "migration.vx": 0.0})
GAINS = law.LawParams.from_config(CFG)  # kappa = 0: nu never reaches the motion


def rates(a, nu, z, w, prm=GAINS, a_nu=None):
    """(nu_dot, z_dot, w_dot) of the law's estimator on the fixed weights ``a`` (clean nu)."""
    n = len(nu)
    sender = np.broadcast_to(np.arange(n), (n, n)).copy()
    nb_a = np.ascontiguousarray(a, dtype=float)
    use = np.ones((n, n), bool) if a_nu is None else a_nu > 0
    nb_nu = np.broadcast_to(nu[None, :], (n, n)).copy()
    zeros, out = np.zeros((n, 2)), np.zeros((n, law.OUT_LEN))
    own = law.Row(p=zeros, nu=nu, z=z, w=w, uf=zeros, off=zeros, draws=np.zeros((n, law.DRAWS)))
    count = np.full(n, n)
    nb = law.Neighbours(count=count, sender=sender, src=sender, a=nb_a, nu=nb_nu, usable=use)
    src = law.Sources(p=zeros, z=z, w=w, nu=nu, off=zeros)
    sensed = law.Sensed(
        obst=np.zeros((0, 2)), cand=np.zeros((n, 1), np.int64), count=np.zeros(n, np.int64)
    )
    for i in range(n):
        law.robot_law(prm, i, own, nb, src, sensed, out)
    return out[:, law.NU_DOT], out[:, [law.Z1_DOT, law.Z2_DOT]], out[:, [law.W1_DOT, law.W2_DOT]]


def lambda2_estimate(z, prm=GAINS):
    return (prm.k3 / prm.k2) * (1.0 - z[..., 1])


def run_fixed(a, nu0, seconds, dt=1e-4):
    nu, z, w = law.initial_state(CFG, nu0)
    for _ in range(int(seconds / dt)):
        nd, zd, wd = rates(a, nu, z, w)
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
        "known limit of the default gains: on this path graph (lambda2 = 0.25) the PI consensus "
        "disagreement "
        "decays at ~0.7/s, slower than nu's normalisation mode (~2*k3), so the timescale "
        "separation the "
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
    # Convergence is slow on purpose-chosen weak graphs: nu aligns at rate k2*(lambda3 - lambda2)
    # and the PI consensus disagreement decays at about ki^2 lambda2^2 / (gamma + kp lambda2)
    # (docs/PARAMETERS.md); 30 s covers more than ten time constants of the slowest graph here.
    nu, z, _ = run_fixed(a, nu0, 30.0, dt=1e-3)
    est = lambda2_estimate(z)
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
    # the same law through the compiled rates, nu frozen by zero nu gains
    frozen = GAINS._replace(k1=0.0, k3=0.0)
    nu = np.sqrt(np.abs(s)) * np.sign(s)
    zz, ww = np.zeros((6, 2)), np.zeros((6, 2))
    for _ in range(int(3.0 / dt)):
        _, zd, wd = rates(a, nu, zz, ww, prm=frozen, a_nu=np.zeros_like(a))
        zz, ww = zz + dt * zd, ww + dt * wd
    assert z[:, 0] == pytest.approx(np.full(6, s.mean()), abs=1e-6)
    assert zz[:, 0] == pytest.approx(np.full(6, nu.mean()), abs=1e-6)
    assert zz[:, 1] == pytest.approx(np.full(6, np.mean(nu**2)), abs=1e-6)
