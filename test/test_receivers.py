"""Receiver policies: what a robot makes of what its radio delivered, each against its
definition."""

import math

import numpy as np
import pytest

from conn_maint.core import config, receivers


def params(policy, **sets):
    cfg = config.load(
        None, {"receiver.policy": policy, **{f"receiver.{k}": v for k, v in sets.items()}}
    )
    return receivers.ReceiverParams.from_config(cfg)


def link_state(rp, n=2):
    st = np.zeros((1, n, receivers.STATE_WIDTH))
    receivers.reset_all(rp, st)
    return st


def test_paper_assumes_upsilon_star_plus_the_links_noise_for_a_lost_value():
    rp = params("paper")
    st = link_state(rp)
    assert receivers.receive(rp, st, 0, 1, True, 0.4, 0.1, 0.25) == (0.4, True)
    assert receivers.receive(rp, st, 0, 1, False, 0.0, -0.3, 0.25) == (1.0 - 0.3, True)


def test_hold_reuses_the_last_value_received_on_that_link():
    rp = params("hold")
    st = link_state(rp)
    assert receivers.receive(rp, st, 0, 1, False, 0.0, 0.0, 0.0) == (1.0, True)  # upsilon* first
    assert receivers.receive(rp, st, 0, 1, True, -0.6, 0.0, 0.0) == (-0.6, True)
    assert receivers.receive(rp, st, 0, 1, False, 9.0, 0.0, 0.0) == (-0.6, True)
    assert receivers.receive(rp, st, 0, 0, False, 9.0, 0.0, 0.0) == (1.0, True)  # its own link


def test_drop_leaves_a_lost_link_out():
    rp = params("drop")
    st = link_state(rp)
    assert receivers.receive(rp, st, 0, 1, False, 0.3, 0.0, 0.0)[1] is False
    assert receivers.receive(rp, st, 0, 1, True, 0.3, 0.0, 0.0) == (0.3, True)


def test_lqe_random_walk_is_the_scalar_kalman_filter():
    """Prediction P += q tau, gain K = P / (P + r), update x += K (y - x), P = (1 - K) P, written
    out."""
    q, r, tau = 50.0, 0.2, 1e-3
    rp = params("lqe", lqe_q=q, lqe_r=r)._replace(tick=tau)
    st = link_state(rp)
    assert receivers.receive(rp, st, 0, 1, False, 0.0, 0.0, 0.5)[1] is False  # nothing yet
    rng = np.random.default_rng(0)
    x, p = None, None
    for k in range(300):
        arrived = rng.uniform() > 0.3
        y = math.sin(k * 0.01) + rng.normal(scale=math.sqrt(r))
        got = receivers.receive(rp, st, 0, 1, arrived, y, 0.0, 0.5)
        if x is not None:
            p += q * tau
        if arrived:
            if x is None:
                x, p = y, r
            else:
                g = p / (p + r)
                x, p = x + g * (y - x), (1 - g) * p
        if x is not None:
            assert got[0] == pytest.approx(x, abs=1e-15) and got[1]


def test_lqe_with_auto_noise_takes_the_channels_eta_and_passes_clean_values_through():
    rp = params("lqe")
    assert math.isnan(rp.lqe_r)
    st = link_state(rp)
    for y in (0.3, -0.7, 1.2):  # eta = 0: r = 0, the gain is 1, the filter is the identity
        assert receivers.receive(rp, st, 0, 1, True, y, 0.0, 0.0) == (y, True)


def test_lqe_constant_velocity_extrapolates_through_losses():
    rp = params("lqe", lqe_model="constant_velocity", lqe_q=1e-6, lqe_r=1e-6)._replace(tick=0.01)
    st = link_state(rp)
    for k in range(200):  # a ramp of slope 2 per second, received
        receivers.receive(rp, st, 0, 1, True, 2.0 * k * 0.01, 0.0, 0.0)
    x, ok = receivers.receive(rp, st, 0, 1, False, 0.0, 0.0, 0.0)  # lost: predicted
    assert ok and x == pytest.approx(2.0 * 200 * 0.01, abs=1e-3)
