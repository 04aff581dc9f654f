"""The compiled per-robot law: gradient direction, gains, saturation, filter, obstacles, and the
same answer whether one robot calls it on its inbox (a robot node) or the batch kernel on the whole
run."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import lambda2_gradient_fd

from conn_maint.core import channel, config, graph, law, receivers, scenario
from conn_maint.sim import batch

S2 = graph.sigma2(16.0, 0.2)
QUIET = {
    "migration.vx": 0.0,
    "obstacles.count": 0,
    "control.lowpass": False,
    "formation.gain": 0.0,
    "control.uc_max": "none",
    "control.gain_cap": "none",
    "control.u_max": 1e9,
}


def prm_of(**sets):
    return law.LawParams.from_config(config.load(None, {**QUIET, **sets}))


def z_for_estimate(prm, lam, n):
    """z rows whose estimate (k3/k2)(1 - z2) is ``lam``."""
    return np.column_stack([np.zeros(n), np.full(n, 1.0 - lam * prm.k2 / prm.k3)])


def test_connectivity_control_is_kappa_gain_times_lambda2_gradient():
    rng = np.random.default_rng(4)
    p = rng.uniform(-6, 6, (5, 2))
    _, v = graph.fiedler(graph.weights(p, 16.0, S2))
    prm = prm_of(**{"control.kappa": 0.5})
    lam = prm.epsilon + math.asinh(1 / math.sqrt(2.0))  # csch^2(lambda2_i - eps) = 2
    out = law.team_law(
        prm,
        p,
        v,
        z_for_estimate(prm, lam, 5),
        np.zeros((5, 2)),
        np.zeros((5, 2)),
        np.zeros((5, 2)),
    )
    u_c = out[:, [law.UC_X, law.UC_Y]]
    assert u_c == pytest.approx(0.5 * 2.0 * lambda2_gradient_fd(p, 16.0, S2), rel=1e-5, abs=1e-9)


def gain(prm, lam):
    return law.gains(prm, lam)[0]


def test_gain_is_capped_at_epsilon_and_follows_csch2_elsewhere():
    prm = prm_of(**{"control.gain_cap": 100.0})
    eps = prm.epsilon
    assert gain(prm, eps) == 100.0 and gain(prm, eps + 1e-12) == 100.0
    assert gain(prm, eps + 0.5) == pytest.approx(1 / math.sinh(0.5) ** 2)
    assert gain(prm, eps + 3.0) == pytest.approx(1 / math.sinh(3.0) ** 2)
    assert gain(prm, eps - 0.5) == pytest.approx(gain(prm, eps + 0.5))  # even: weakens below eps
    assert gain(prm, 1e6) == pytest.approx(0.0) and gain(prm, -1e6) == pytest.approx(0.0)
    sat = prm_of(**{"control.gain_cap": 100.0, "control.below_epsilon": "saturate"})
    assert gain(sat, eps - 0.5) == 100.0 and gain(sat, eps - 3.0) == 100.0
    x_cap = math.asinh(1 / math.sqrt(100.0))
    assert gain(sat, eps + x_cap - 1e-9) == pytest.approx(gain(sat, eps + x_cap + 1e-9), rel=1e-6)


def test_csch2_is_one_over_sinh_squared_to_a_few_ulps_on_both_sides_of_its_exp_form():
    xs = np.concatenate([np.geomspace(1e-6, 300.0, 4001), [law.EXP_FORM, 1e3, np.inf]])
    for x in np.concatenate([xs, -xs]):
        want = 1.0 / math.sinh(min(abs(x), law.X_LIMIT)) ** 2
        assert law.csch2(x) == pytest.approx(want, rel=4e-15, abs=0.0), x
    assert math.isinf(law.csch2(0.0)) and math.isnan(law.csch2(math.nan))


def test_uncapped_gain_is_the_papers_csch2_and_infinite_at_epsilon():
    prm = prm_of()
    assert math.isinf(prm.gain_cap) and math.isinf(prm.uc_max)
    assert gain(prm, prm.epsilon) == math.inf
    assert gain(prm, prm.epsilon + 1e-3) == pytest.approx(1 / math.sinh(1e-3) ** 2, rel=1e-12)


def test_bias_gain_is_frozen_below_k_epsilon():
    prm = prm_of()
    k_eps = prm.bias_k * prm.epsilon
    frozen = law.gains(prm, k_eps)[1]
    for lam in (k_eps - 1e-9, 0.1, -5.0):
        assert law.gains(prm, lam)[1] == frozen
    assert law.gains(prm, k_eps + 0.3)[1] == pytest.approx(1 / math.sinh(k_eps + 0.3 - 0.2) ** 2)


def test_saturation_keeps_direction():
    assert law.saturate(30.0, 40.0, 5.0) == pytest.approx((3.0, 4.0))
    assert law.saturate(0.3, 0.4, 5.0) == pytest.approx((0.3, 0.4))
    assert law.saturate(0.0, 0.0, 5.0) == (0.0, 0.0)


def test_lowpass_step_response_is_exact():
    """u^c held constant (robots fixed, nu' fixed): the filter output is 1 - e^(-b t) of it."""
    cfg = config.load(None, {**QUIET, "control.lowpass": True})
    prm = law.LawParams.from_config(cfg)
    rng = np.random.default_rng(2)
    p, nu = rng.uniform(-4, 4, (3, 2)), rng.normal(size=3)
    z, w, off = z_for_estimate(prm, 2.0, 3), np.zeros((3, 2)), np.zeros((3, 2))
    uf = np.zeros((3, 2))
    target = None
    for k in range(1, 2001):
        out = law.team_law(prm, p, nu, z, w, uf, off)
        target = out[:, [law.UC_X, law.UC_Y]]
        uf = out[:, [law.UF_X, law.UF_Y]]
        if k in (1, 100, 2000):
            expected = (1 - math.exp(-cfg.control.lowpass_bandwidth * k * cfg.dt)) * target
            np.testing.assert_allclose(uf, expected, rtol=1e-12, atol=1e-15)
    assert np.abs(target).max() > 1e-3


def repulsion(prm, p, obstacles):
    out = law.row_law(
        prm,
        law.Row(
            np.array([p], float),
            np.zeros(1),
            z_for_estimate(prm, 2, 1),
            np.zeros((1, 2)),
            np.zeros((1, 2)),
            np.zeros((1, 2)),
            np.zeros((1, law.DRAWS)),
        ),
        law.Inbox(
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0, bool),
        ),
        np.asarray(obstacles, float),
    )
    return out[[law.UD_X, law.UD_Y]]


def test_obstacle_repulsion_bounded_and_local():
    prm = prm_of(**{"obstacles.sensing_radius": 2.0, "obstacles.gain": 10.0})
    obs = [[0.5, 0.0], [0.0, -1.0], [5.0, 5.0], [0.0, 0.0]]
    expect = 10.0 * (1 - 0.25) ** 2 * np.array([-1.0, 0.0]) + 10.0 * 0.5**2 * np.array([0.0, 1.0])
    assert repulsion(prm, [0.0, 0.0], obs) == pytest.approx(expect)
    for d in np.linspace(1e-6, 3.0, 50):
        assert np.linalg.norm(repulsion(prm, [0.0, 0.0], [[d, 0.0]])) <= 10.0 + 1e-12


def test_candidate_lists_give_the_same_repulsion():
    """A robot counts the obstacles within its sensing radius; any superset in index order (the
    batch's candidate lists, the world's sensed list) adds exact zeros."""
    prm = prm_of(**{"obstacles.sensing_radius": 2.0, "obstacles.gain": 10.0})
    rng = np.random.default_rng(9)
    obs = rng.uniform(0, 20, (150, 2))
    cand = np.zeros((1, 150), np.int64)
    for p in rng.uniform(0, 20, (20, 2)):
        count = law.sense_obstacles(p[0], p[1], obs, 2.5, cand, 0)
        near = np.nonzero(np.hypot(*(obs - p).T) < 2.5)[0]
        np.testing.assert_array_equal(cand[0, :count], near)
        np.testing.assert_array_equal(repulsion(prm, p, obs[near]), repulsion(prm, p, obs))


def random_team(rng, n):
    p = rng.uniform(-9, 9, (n, 2))
    nu = rng.normal(size=n)
    z = rng.normal(size=(n, 2)) * 0.3 + [0.0, 0.8]
    recv = nu[None, :] + rng.normal(size=(n, n)) * 0.2
    usable = rng.uniform(size=(n, n)) > 0.2
    return p, nu, z, rng.normal(size=(n, 2)), rng.normal(size=(n, 2)), recv, usable


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 9), lowpass=st.booleans())
def test_a_robot_nodes_call_equals_the_team_call(seed, n, lowpass):
    """A robot node passes its own row and its inbox; the batch passes the run and sender
    indices."""
    rng = np.random.default_rng(seed)
    cfg = config.load(None, {"robots": n, "control.lowpass": lowpass})
    prm = law.LawParams.from_config(cfg)
    p, nu, z, w, uf, recv, usable = random_team(rng, n)
    off = scenario.ngon_offsets(n, 6.0)
    obstacles = rng.uniform(-9, 9, (40, 2))
    full = law.team_law(prm, p, nu, z, w, uf, off, recv, usable, obstacles)
    a = graph.weights(p, cfg.radio.range, cfg.sigma2)
    for i in range(n):
        nb = np.nonzero(a[i])[0]
        row = law.Row(
            p[i : i + 1].copy(),
            nu[i : i + 1].copy(),
            z[i : i + 1].copy(),
            w[i : i + 1].copy(),
            uf[i : i + 1].copy(),
            off[i : i + 1].copy(),
            np.zeros((1, law.DRAWS)),
        )
        inbox = law.Inbox(p[nb], z[nb], w[nb], off[nb], nu[nb], recv[i, nb], usable[i, nb])
        np.testing.assert_array_equal(law.row_law(prm, row, inbox, obstacles), full[i])


@settings(max_examples=10, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 8),
    policy=st.sampled_from(["paper", "hold", "drop", "lqe"]),
)
def test_the_batch_kernels_rows_equal_the_robot_nodes_call(seed, n, policy):
    """One step of the batch kernel on a random disturbed team: every robot's row of its output is
    what that robot's own call (inbox as the radio delivered it, its policy applied) gives."""
    cfg = config.load(
        None,
        {
            "robots": n,
            "channel.p_fail": 0.3,
            "channel.noise_var": 0.2,
            "receiver.policy": policy,
            "duration": 0.002,
        },
    )
    res = batch.simulate(cfg, [seed % 1000], record_runs=[0], record_every=1)
    sc = res.scenarios[0]
    prm = law.LawParams.from_config(cfg)
    p, nu0 = sc.positions, sc.nu0
    nu, z, w = law.initial_state(cfg, nu0)
    a = graph.weights(p, cfg.radio.range, cfg.sigma2)
    rp = receivers.ReceiverParams.from_config(cfg)
    chp = channel.ChannelParams.from_config(cfg)
    packets = np.zeros((n, channel.PACKET))
    channel.fill_packets(nu, z, w, p, packets)
    d = channel.deliver(
        chp,
        channel.run_key(int(res.seeds[0])),
        0,
        1,
        0.3,
        math.sqrt(0.2),
        packets,
        a,
        channel.radio_state(n, chp),
    )
    arrived, value, noise = d.arrived, d.value, d.noise
    for i in range(n):
        nb = np.nonzero(a[i])[0]
        links = np.zeros((1, n, receivers.STATE_WIDTH))
        receivers.reset_all(rp, links)
        used = [
            receivers.receive(rp, links, 0, int(j), arrived[i, j], value[i, j], noise[i, j], 0.2)
            for j in nb
        ]
        inbox = law.Inbox(
            p[nb],
            z[nb],
            w[nb],
            sc.offsets[nb],
            nu[nb],
            np.array([u for u, _ in used]),
            np.array([ok for _, ok in used], bool),
        )
        row = law.Row(
            p[i : i + 1].copy(),
            nu[i : i + 1],
            z[i : i + 1],
            w[i : i + 1],
            np.zeros((1, 2)),
            sc.offsets[i : i + 1],
            np.zeros((1, law.DRAWS)),
        )
        out = law.row_law(prm, row, inbox, sc.obstacles)
        assert res.trace.u_c[0, 0, i] == pytest.approx(out[[law.UC_X, law.UC_Y]], abs=0)
        assert res.trace.estimates[0, 0, i] == out[law.LAM]
        assert res.trace.u_c_filtered[0, 0, i] == pytest.approx(out[[law.UF_X, law.UF_Y]], abs=0)
