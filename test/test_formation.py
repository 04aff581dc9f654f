"""The formation law as the paper writes it (seed eqs. 13-16): p_dot = -L_bar p + u^d, u^d = -L* p
+ b.

In exact formation, with ideal agents, no migration and no obstacles, the bias cancels u^c while
every estimate is above k*epsilon, so the team is at rest; below k*epsilon the bias freezes at
a_bar(k*epsilon). Expected values are written from the equations here, not taken from the code
under test.
"""

import math

import numpy as np
import pytest
from law_api import team_law

from conn_maint.core import config, scenario

AT_REST = {
    "migration.vx": 0.0,
    "migration.vy": 0.0,
    "obstacles.count": 0,
    "control.lowpass": False,
    "control.uc_max": 1e9,
    "control.u_max": 1e9,
    "formation.radius": 6.0,
}


def formation_team(n, rng):
    """Offsets of a regular n-gon turned by a random angle, and the team placed on them,
    shifted."""
    theta = rng.uniform(0.0, 2.0 * np.pi)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    offsets = scenario.ngon_offsets(n, AT_REST["formation.radius"]) @ rot.T
    return offsets, offsets + rng.uniform(-50.0, 50.0, 2)


def estimator_state(cfg, n, lam, rng):
    """nu random; z2 chosen so that each robot's estimate (k3/k2)(1 - z2) is ``lam``."""
    e = cfg.estimator
    nu = rng.uniform(-1.0, 1.0, n)
    z = np.column_stack([rng.normal(scale=0.1, size=n), 1.0 - np.asarray(lam) * e.k2 / e.k3])
    return nu, z, rng.normal(size=(n, 2))


def abar_expected(cfg, p, nu, lam_hat):
    """a_bar_ij(lam_hat_i) = kappa csch^2(lam_hat_i - eps) (nu_i - nu_j)^2 a_ij / sigma^2, in
    range."""
    c, s2 = cfg.control, cfg.sigma2
    d2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(-1)
    a = np.where((d2 > 0) & (d2 <= cfg.radio.range**2), np.exp(-d2 / (2 * s2)), 0.0)
    gain = 1.0 / np.sinh(np.asarray(lam_hat) - c.epsilon) ** 2
    return c.kappa * gain[:, None] * (nu[:, None] - nu[None, :]) ** 2 * a / s2, a > 0


@pytest.mark.parametrize("n", [3, 4, 5, 6, 8])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_formation_is_at_rest_while_estimates_exceed_k_epsilon(n, seed):
    rng = np.random.default_rng(100 * n + seed)
    cfg = config.load(None, {**AT_REST, "robots": n})
    k_eps = cfg.control.bias_k * cfg.control.epsilon
    offsets, p = formation_team(n, rng)
    lam = k_eps + rng.uniform(0.02, 1.0, n)
    nu, z, w = estimator_state(cfg, n, lam, rng)
    out = team_law(cfg, p, nu, z, w, offsets)
    assert np.max(np.abs(out.u_c)) > 1e-2  # u^c is really there, and cancelled
    np.testing.assert_allclose(out.velocity, 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [3, 5, 7])
def test_bias_freezes_at_k_epsilon_below_it(n):
    rng = np.random.default_rng(n)
    cfg = config.load(None, {**AT_REST, "robots": n, "control.gain_cap": 1e12})
    c = cfg.control
    k_eps = c.bias_k * c.epsilon
    offsets, p = formation_team(n, rng)
    nu, z, w = estimator_state(cfg, n, np.full(n, 1.0), rng)
    p = p + rng.normal(scale=0.3, size=p.shape)  # off the formation: the consensus part acts too
    e = p - offsets
    results = []
    for lam_low in (0.3 * k_eps, 0.9 * k_eps, -2.0):  # every estimate at or below k*epsilon
        lam = np.full(n, lam_low)
        nu_l, z_l, w_l = (
            nu,
            np.column_stack([z[:, 0], 1.0 - lam * cfg.estimator.k2 / cfg.estimator.k3]),
            w,
        )
        out = team_law(cfg, p, nu_l, z_l, w_l, offsets)
        abar, nbr = abar_expected(cfg, p, nu, np.full(n, k_eps))
        consensus = np.einsum("ij,ijk->ik", nbr.astype(float), e[:, None, :] - e[None, :, :])
        bias = np.einsum("ij,ijk->ik", abar, offsets[:, None, :] - offsets[None, :, :])
        expected_ud = cfg.formation.gain * (bias - consensus)
        np.testing.assert_allclose(out.u_d, expected_ud, rtol=1e-12, atol=1e-12)
        results.append(out.u_d)
    np.testing.assert_allclose(results[0], results[1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(results[0], results[2], rtol=0, atol=1e-12)


def test_formation_gain_scales_the_whole_formation_behaviour():
    rng = np.random.default_rng(7)
    n = 5
    offsets, p = formation_team(n, rng)
    p = p + rng.normal(scale=0.5, size=p.shape)
    base = config.load(None, {**AT_REST, "robots": n})
    nu, z, w = estimator_state(base, n, np.full(n, 2.0), rng)
    u1 = team_law(base, p, nu, z, w, offsets).u_d
    u2 = team_law(base.replace(**{"formation.gain": 2.5}), p, nu, z, w, offsets).u_d
    np.testing.assert_allclose(u2, 2.5 * u1, rtol=1e-12, atol=1e-12)
    u0 = team_law(base.replace(**{"formation.gain": 0.0}), p, nu, z, w, offsets).u_d
    np.testing.assert_allclose(u0, 0.0, atol=0)
    assert math.isfinite(float(np.sum(u1)))
