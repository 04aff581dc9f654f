"""Channel: Philox known answers, order independence, failure and noise statistics, policies."""

import numpy as np
import pytest
from scipy import stats

from conn_maint.core import channel, config
from conn_maint.sim import reference

# Random123 kat_vectors, philox4x32 10: counter, key -> output
KAT = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    (
        (0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344),
        (0xA4093822, 0x299F31D0),
        (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1),
    ),
]


@pytest.mark.parametrize("ctr,key,want", KAT)
def test_philox_known_answers_vectorised_and_scalar(ctr, key, want):
    got = channel.philox4x32(*ctr, *key)
    assert tuple(int(x) for x in got) == want
    assert reference.philox4x32_scalar(ctr, key) == want


def test_draws_do_not_depend_on_evaluation_order():
    key = channel.run_key(42)
    steps = np.arange(100)
    senders = np.arange(7)
    u, g = channel.draws(key, steps[:, None], senders[None, :], channel.SENDER_SCOPE)
    perm_s, perm_j = (
        np.random.default_rng(0).permutation(100),
        np.random.default_rng(1).permutation(7),
    )
    u2, g2 = channel.draws(
        key, steps[perm_s][:, None], senders[perm_j][None, :], channel.SENDER_SCOPE
    )
    assert np.array_equal(u[np.ix_(perm_s, perm_j)], u2) and np.array_equal(
        g[np.ix_(perm_s, perm_j)], g2
    )
    # one at a time, as a relay handling packets in arrival order would
    for k, j in [(5, 3), (99, 0), (17, 6)]:
        uk, gk = channel.draws(key, k, j, channel.SENDER_SCOPE)
        assert uk == u[k, j] and gk == g[k, j]
        assert reference.draw(
            (int(key[0]), int(key[1])), k, j, channel.SENDER_SCOPE
        ) == pytest.approx((u[k, j], g[k, j]), abs=0)


def test_failure_rate_inside_binomial_interval():
    key = channel.run_key(7)
    n = 200_000
    u, _ = channel.draws(key, np.arange(n), 2, channel.SENDER_SCOPE)
    for p in (0.05, 0.3, 0.7):
        k = int(np.sum(u < p))
        lo, hi = stats.binom.ppf([0.0005, 0.9995], n, p)
        assert lo <= k <= hi, (p, k, lo, hi)


def test_noise_mean_and_variance_within_bounds():
    key = channel.run_key(11)
    n = 200_000
    _, g = channel.draws(key, np.arange(n), 1, 3)
    assert abs(g.mean()) < 4.0 / np.sqrt(n)
    chi2 = (n - 1) * g.var(ddof=1)  # ~ chi-square(n-1) for unit variance
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], n - 1)
    assert lo <= chi2 <= hi
    assert stats.kstest(g[:20000], "norm").pvalue > 1e-4


def deliver(scope_link, nu, p_fail, eta, step=10, seed=1):
    cfg = config.load(None, {"channel.scope": "link" if scope_link else "sender"})
    chp = channel.ChannelParams.from_config(cfg)
    n = len(nu)
    packets = np.zeros((n, channel.PACKET))
    packets[:, channel.NU] = nu
    a = np.ones((n, n)) - np.eye(n)
    d = channel.deliver(
        chp,
        channel.run_key(seed),
        step,
        1,
        p_fail,
        np.sqrt(eta),
        packets,
        a,
        channel.radio_state(n, chp),
    )
    return d.arrived, d.value, d.noise


def test_sender_scope_every_receiver_sees_the_same_value_link_scope_does_not():
    nu = [0.3, -0.2, 0.5, 0.1]
    arrived, value, noise = deliver(False, nu, 0.3, 0.5)
    for j in range(4):
        col = [i for i in range(4) if i != j]
        assert len(set(value[col, j])) == 1 and len(set(arrived[col, j])) == 1
    _, value, _ = deliver(True, nu, 0.3, 0.5)
    assert any(len(set(value[[i for i in range(4) if i != j], j])) > 1 for j in range(4))


def test_the_radio_flags_a_loss_and_the_noise_is_the_links():
    """A lost value is reported as not arrived, never replaced; its value still carries the link's
    noise (seed eq. 18), which is what the paper's receiver adds to upsilon* (eq. 20)."""
    nu = np.array([0.3, -0.2, 0.5])
    arrived, value, noise = deliver(True, nu, 0.5, 0.25, step=3)
    off = ~np.eye(3, dtype=bool)
    np.testing.assert_allclose(value[off], (nu[None, :] + noise)[off])
    assert 0 < arrived[off].sum() < 6
    key = tuple(np.uint64(x) for x in channel.run_key(1))
    for i, j in (map(int, ij) for ij in zip(*np.nonzero(off), strict=True)):
        assert channel.link_noise(*key, 3, j, i, 0.5) == noise[i, j]
        u, g = reference.draw((int(key[0]), int(key[1])), 3, j, i)
        assert arrived[i, j] == (not u < 0.5) and noise[i, j] == pytest.approx(0.5 * g, abs=0)


def test_an_undisturbed_channel_draws_nothing_and_delivers_every_value():
    arrived, value, noise = deliver(False, [0.3, -0.2], 0.0, 0.0)
    assert arrived[0, 1] and arrived[1, 0] and value[0, 1] == -0.2 and noise[0, 1] == 0.0
