"""Control laws: the gradient direction, the finite gain at the singularity, the filter, obstacles."""

import math

import numpy as np
import pytest
from oracles import lambda2_gradient_fd

from conn_maint.core import control, graph

S2 = graph.sigma2(16.0, 0.2)


def test_connectivity_control_is_kappa_gain_times_lambda2_gradient():
    rng = np.random.default_rng(4)
    p = rng.uniform(-6, 6, (5, 2))
    a = graph.weights(p, 16.0, S2)
    l2, v = graph.fiedler(a)
    u = control.connectivity_control(
        p, p, a, v, np.broadcast_to(v[None, :], (5, 5)), np.full(5, 2.0), 0.5, S2, uc_max=1e9
    )
    assert u == pytest.approx(0.5 * 2.0 * lambda2_gradient_fd(p, 16.0, S2), rel=1e-5, abs=1e-9)


def test_gain_is_finite_at_epsilon_and_follows_csch2_elsewhere():
    eps, cap = 0.2, 100.0
    lam = np.array([eps, eps + 1e-12, eps + 0.5, eps + 3.0, eps - 0.5, eps - 3.0])
    g = control.connectivity_gain(lam, eps, cap, "even")
    assert np.all(np.isfinite(g))
    assert g[0] == cap and g[1] == cap
    assert g[2] == pytest.approx(1 / math.sinh(0.5) ** 2)
    assert g[3] == pytest.approx(1 / math.sinh(3.0) ** 2)
    assert g[4] == pytest.approx(g[2]) and g[5] == pytest.approx(
        g[3]
    )  # even: weakens below epsilon
    s = control.connectivity_gain(lam, eps, cap, "saturate")
    assert s[4] == cap and s[5] == cap and s[2] == pytest.approx(g[2])
    # continuous where the cap takes over
    x_cap = math.asinh(1 / math.sqrt(cap))
    near = control.connectivity_gain(
        np.array([eps + x_cap - 1e-9, eps + x_cap + 1e-9]), eps, cap, "saturate"
    )
    assert near[0] == pytest.approx(near[1], rel=1e-6)
    assert control.connectivity_gain(np.array([1e6, -1e6]), eps, cap, "even") == pytest.approx(
        [0.0, 0.0]
    )


def test_uc_norm_is_capped_direction_kept():
    u = control.cap_norm(np.array([[30.0, 40.0], [0.3, 0.4], [0.0, 0.0]]), 5.0)
    assert (
        u[0] == pytest.approx([3.0, 4.0])
        and u[1] == pytest.approx([0.3, 0.4])
        and np.all(u[2] == 0)
    )


def test_lowpass_step_response_is_exact():
    dt, b = 1e-3, 10.0
    alpha = control.lowpass_coefficient(b, dt)
    y = np.zeros(2)
    for k in range(1, 2001):
        y = control.lowpass_step(y, np.array([1.0, -2.0]), alpha)
        if k in (1, 100, 2000):
            t = k * dt
            assert y == pytest.approx(
                [1 - math.exp(-b * t), -2 * (1 - math.exp(-b * t))], abs=1e-12
            )


def test_obstacle_repulsion_bounded_and_local():
    p = np.array([[0.0, 0.0]])
    obs = np.array([[0.5, 0.0], [0.0, -1.0], [5.0, 5.0], [0.0, 0.0]])
    u = control.obstacle_avoidance(p, obs, 2.0, 10.0)
    expect = 10.0 * (1 - 0.25) ** 2 * np.array([-1.0, 0.0]) + 10.0 * (1 - 0.5) ** 2 * np.array(
        [0.0, 1.0]
    )
    assert u[0] == pytest.approx(expect)
    for d in np.linspace(1e-6, 3.0, 50):
        un = control.obstacle_avoidance(p, np.array([[d, 0.0]]), 2.0, 10.0)
        assert np.linalg.norm(un) <= 10.0 + 1e-12


def test_candidate_lists_give_the_same_repulsion():
    rng = np.random.default_rng(9)
    p = rng.uniform(0, 20, (3, 4, 2))
    obs = rng.uniform(0, 20, (3, 150, 2))
    cand = control.obstacle_candidates(p, obs, 2.5)
    full = control.obstacle_avoidance(p, obs, 2.0, 10.0)
    assert control.obstacle_avoidance(p, cand, 2.0, 10.0) == pytest.approx(full, abs=1e-13)
    pairs = control.obstacle_pairs(p, obs, 2.5)
    assert control.obstacle_avoidance(p, pairs, 2.0, 10.0) == pytest.approx(full, abs=1e-13)
    # the pairs are exactly the padded lists without their padding, row by row, in obstacle order
    real = cand[..., 0] < control.FAR_AWAY
    np.testing.assert_array_equal(pairs.xy, cand[real])
    np.testing.assert_array_equal(pairs.row, np.nonzero(real.reshape(-1, real.shape[-1]))[0])


def test_obstacle_pairs_without_obstacles():
    p = np.zeros((2, 3, 2))
    pairs = control.obstacle_pairs(p, np.zeros((2, 0, 2)), 3.0)
    assert len(pairs.row) == 0
    assert control.obstacle_avoidance(p, pairs, 2.0, 10.0) == pytest.approx(np.zeros((2, 3, 2)))


def test_formation_term_vanishes_in_formation():
    off = np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]])
    p = off + np.array([3.0, -2.0])
    u = control.formation_control(
        p - off,
        p - off,
        off,
        off,
        np.ones((3, 3), bool) & ~np.eye(3, dtype=bool),
        np.zeros((3, 3)),
        1.0,
    )
    assert u == pytest.approx(np.zeros((3, 2)), abs=1e-12)
