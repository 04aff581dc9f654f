"""Graph: Laplacian properties (hypothesis), lambda2 against analytic values and scipy, the
gradient."""

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from oracles import lambda2_gradient_fd

from conn_maint.core import graph, spectrum


def sym_weights(n, draw_vals, mask):
    a = np.triu(draw_vals * mask, 1)
    return a + a.T


@st.composite
def weighted_graphs(draw, min_n=2, max_n=8):
    n = draw(st.integers(min_n, max_n))
    vals = draw(arrays(float, (n, n), elements=st.floats(0.05, 1.0)))
    mask = draw(arrays(bool, (n, n)))
    return sym_weights(n, vals, mask)


def connected(a):
    n = len(a)
    seen, todo = {0}, [0]
    while todo:
        i = todo.pop()
        for j in np.nonzero(a[i] > 0)[0]:
            if j not in seen:
                seen.add(j)
                todo.append(j)
    return len(seen) == n


@settings(max_examples=60, deadline=None)
@given(weighted_graphs())
def test_laplacian_is_symmetric_with_zero_row_sums(a):
    lap = graph.laplacian(a)
    assert np.allclose(lap, lap.T)
    assert np.allclose(lap.sum(axis=1), 0.0)


@settings(max_examples=60, deadline=None)
@given(weighted_graphs())
def test_lambda2_nonnegative_and_positive_iff_connected(a):
    l2 = graph.lambda2(a)
    assert l2 >= -1e-12
    assert (l2 > 1e-9) == connected(a)


@settings(max_examples=60, deadline=None)
@given(weighted_graphs(), st.data())
def test_adding_an_edge_never_lowers_lambda2(a, data):
    n = len(a)
    i = data.draw(st.integers(0, n - 1))
    j = data.draw(st.integers(0, n - 1).filter(lambda x: x != i))
    w = data.draw(st.floats(0.01, 1.0))
    b = a.copy()
    b[i, j] += w
    b[j, i] += w
    assert graph.lambda2(b) >= graph.lambda2(a) - 1e-10


@settings(max_examples=40, deadline=None)
@given(weighted_graphs(), st.randoms())
def test_permutation_changes_nothing(a, rnd):
    perm = list(range(len(a)))
    rnd.shuffle(perm)
    assert graph.lambda2(a[np.ix_(perm, perm)]) == pytest.approx(graph.lambda2(a), abs=1e-10)


def unit(n, edges):
    a = np.zeros((n, n))
    for i, j in edges:
        a[i, j] = a[j, i] = 1.0
    return a


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_analytic_lambda2(n):
    path = unit(n, [(i, i + 1) for i in range(n - 1)])
    assert graph.lambda2(path) == pytest.approx(2 * (1 - math.cos(math.pi / n)))
    complete = unit(n, [(i, j) for i in range(n) for j in range(i + 1, n)])
    assert graph.lambda2(complete) == pytest.approx(n)
    star = unit(n, [(0, j) for j in range(1, n)])
    assert graph.lambda2(star) == pytest.approx(1.0 if n > 2 else 2.0)
    if n >= 3:
        ring = unit(n, [(i, (i + 1) % n) for i in range(n)])
        assert graph.lambda2(ring) == pytest.approx(2 * (1 - math.cos(2 * math.pi / n)))


def test_lambda2_matches_scipy_on_random_batches():
    rng = np.random.default_rng(1)
    p = rng.uniform(-10, 10, (50, 6, 2))
    a = graph.weights(p, 16.0, graph.sigma2(16.0, 0.2))
    for k in range(50):
        lap = np.diag(a[k].sum(1)) - a[k]
        assert graph.lambda2(a)[k] == pytest.approx(
            scipy.linalg.eigh(lap, eigvals_only=True)[1], abs=1e-12
        )


@pytest.mark.parametrize("n", [2, 3, 6, 12])
def test_deflated_laplacian_holds_the_spectrum_orthogonal_to_one(n):
    """The (N-1) x (N-1) block of H L H has eigenvalues lambda2..lambdaN of L (scipy on L
    itself)."""
    rng = np.random.default_rng(n)
    a = graph.weights(rng.uniform(-8, 8, (30, n, 2)), 16.0, graph.sigma2(16.0, 0.2))
    b = np.zeros((n - 1, n - 1))
    for k in range(30):
        spectrum.deflated_laplacian(a[k], b, np.zeros(n))
        lap = np.diag(a[k].sum(1)) - a[k]
        np.testing.assert_allclose(
            np.linalg.eigvalsh(b), scipy.linalg.eigvalsh(lap)[1:], atol=1e-12
        )


@pytest.mark.parametrize("n, seed", [(2, 1), (3, 2), (5, 3), (5, 4), (8, 5), (12, 6)])
def test_tracked_lambda2_equals_solving_every_step(n, seed):
    """Smooth motion, as in a mission, plus turns, crossings and starts on a regular polygon
    (lambda2 = lambda3): the tracker's value equals scipy's at every step, and a full eigensolve is
    rarely needed."""
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(n) / n
    p = 6.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    s2 = graph.sigma2(16.0, 0.2)
    x, m, y, b = (
        np.zeros(n - 1),
        np.zeros((n - 1, n - 1)),
        np.zeros(n - 1),
        np.zeros((n - 1, n - 1)),
    )
    trend = rng.normal(scale=0.01, size=(n, 2))
    solves = 0
    for k in range(600):
        a = graph.weights(p, 16.0, s2)
        spectrum.deflated_laplacian(a, b, np.zeros(n))
        l2, solved = spectrum.track_lambda2(b, x, m, y)
        solves += solved
        exact = scipy.linalg.eigvalsh(np.diag(a.sum(1)) - a)[1]
        assert l2 == pytest.approx(exact, abs=1e-12), k
        if k % 100 == 50:
            trend = rng.normal(scale=0.01, size=(n, 2))  # a turn: lambda2 changes direction
        p = p + trend + rng.normal(scale=0.002, size=p.shape)
    assert solves < 0.05 * 600


def test_tracker_certifies_a_disconnection_at_its_first_step():
    s2 = graph.sigma2(16.0, 0.2)
    p = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    x, m, y, b = np.zeros(2), np.zeros((2, 2)), np.zeros(2), np.zeros((2, 2))
    first = None
    for k in range(100):
        a = graph.weights(p, 16.0, s2)
        spectrum.deflated_laplacian(a, b, np.zeros(3))
        l2, _ = spectrum.track_lambda2(b, x, m, y)
        exact = graph.lambda2(a)
        assert l2 == pytest.approx(exact, abs=1e-12)
        if first is None and exact <= 1e-9:
            first = k
            assert l2 <= spectrum.CONNECTED_TOL
        p[2, 0] += 0.1  # robot 2 drifts out of range of robot 1 at x = 26
    assert first is not None


def test_weights_meet_delta_at_range_and_vanish_beyond():
    s2 = graph.sigma2(16.0, 0.2)
    p = np.array([[0.0, 0.0], [16.0, 0.0], [0.0, 16.0 + 1e-9], [3.0, 4.0]])
    a = graph.weights(p, 16.0, s2)
    assert a[0, 1] == pytest.approx(0.2)
    assert a[0, 2] == 0.0
    assert a[0, 3] == pytest.approx(math.exp(-25 / (2 * s2)))
    assert np.all(np.diag(a) == 0.0)


def test_lambda2_gradient_matches_finite_differences():
    rng = np.random.default_rng(3)
    s2 = graph.sigma2(16.0, 0.2)
    p = rng.uniform(-5, 5, (5, 2))
    l2, v = graph.fiedler(graph.weights(p, 16.0, s2))
    grad = graph.lambda2_gradient(p, graph.weights(p, 16.0, s2), v, s2)
    assert grad == pytest.approx(lambda2_gradient_fd(p, 16.0, s2), rel=1e-5, abs=1e-8)


def _run_monitor(frames, exact_every=0):
    """Feed weight matrices to the kernel's monitor step by step: (min, t_split step, counts)."""
    from conn_maint.sim import kernel

    n = frames[0].shape[0]
    mon = (
        np.zeros(n - 1),
        np.full(1, np.inf),
        np.full(1, np.nan),
        np.zeros(1, np.int64),
        np.zeros(1, np.int64),
        np.zeros((n - 1, n - 1)),
        np.zeros(n - 1),
        np.zeros(1, np.int64),
    )
    b, work = np.zeros((n - 1, n - 1)), np.zeros(n)
    for k, a in enumerate(frames):
        if not np.isnan(mon[2][0]):
            break
        exact = exact_every > 0 and k % exact_every == 0
        spectrum.deflated_laplacian(a, b, work)
        kernel._monitor_step(k, b, 1.0, exact, mon)
    return mon[1][0], mon[2][0], int(mon[4][0]), int(mon[7][0])


@pytest.mark.parametrize("n, seed", [(3, 1), (5, 2), (5, 3), (8, 4), (12, 5)])
def test_the_monitor_equals_solving_every_step(n, seed):
    """Smooth motion with turns, then a drift apart until the graph splits: the kernel monitor's
    minimum and first split step equal scipy's on every step, though many steps are only
    certified above the minimum (no eigenvalue computed)."""
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(n) / n
    p = 6.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    s2 = graph.sigma2(16.0, 0.2)
    trend = rng.normal(scale=0.01, size=(n, 2))
    frames = []
    for k in range(1500):
        frames.append(graph.weights(p, 16.0, s2))
        if k % 100 == 50:
            trend = rng.normal(scale=0.01, size=(n, 2))
        if k > 1000:
            trend[0] = (0.08, 0.0)  # robot 0 leaves: the team splits
        p = p + trend + rng.normal(scale=0.002, size=p.shape)
    exact = np.array([scipy.linalg.eigvalsh(graph.laplacian(a[None])[0])[1] for a in frames])
    split = np.nonzero(exact <= spectrum.CONNECTED_TOL)[0]
    assert len(split), "the scenario must split"
    lowest, t_split, tracked, certified = _run_monitor(frames)
    assert t_split == split[0]
    assert lowest == pytest.approx(exact[: split[0] + 1].min(), abs=1e-12)
    assert tracked + certified == split[0] + 1
    assert certified > 0.2 * (split[0] + 1), (tracked, certified)


def test_a_step_asked_exact_is_solved_and_the_rest_still_agree():
    rng = np.random.default_rng(9)
    p = rng.uniform(-5, 5, (6, 2))
    frames = []
    for _ in range(300):
        frames.append(graph.weights(p, 16.0, graph.sigma2(16.0, 0.2)))
        p = p + rng.normal(scale=0.02, size=p.shape)
    exact = [scipy.linalg.eigvalsh(graph.laplacian(a[None])[0])[1] for a in frames]
    lowest, _, tracked, _ = _run_monitor(frames, exact_every=10)
    assert tracked >= 30
    assert lowest == pytest.approx(min(exact), abs=1e-12)
