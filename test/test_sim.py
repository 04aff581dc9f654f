"""Batch simulator: equal to the per-robot reference, deterministic per seed, streaming spectrum
exact."""

import json
import math
import os
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest

from conn_maint.core import channel, config, metrics, receivers
from conn_maint.sim import batch, kernel, reference

CASES = [
    {},
    {"channel.p_fail": 0.3, "channel.noise_var": 0.5},
    {
        "channel.p_fail": 0.4,
        "channel.scope": "link",
        "receiver.policy": "hold",
        "channel.noise_var": 0.1,
    },
    {
        "channel.p_fail": 0.5,
        "receiver.policy": "drop",
        "control.lowpass": False,
        "control.below_epsilon": "saturate",
    },
    {"channel.p_fail": 0.3, "channel.noise_var": 0.3, "receiver.policy": "lqe"},
    {
        "channel.p_fail": 0.3,
        "channel.noise_var": 0.3,
        "receiver.policy": "lqe",
        "receiver.lqe_r": 0.1,
        "receiver.lqe_model": "constant_velocity",
    },
    {"robots": 4, "channel.p_fail": 0.2, "channel.noise_var": 1.0, "obstacles.count": 400},
    {"obstacles.count": 0},
    # obstacles from the start and long enough for the robots to outrun their candidate lists
    {"duration": 0.6, "obstacles.x_min": -6.0, "obstacles.count": 300, "channel.p_fail": 0.2},
    # the paper's literal law: no caps, one common first estimate
    {
        "control.gain_cap": "none",
        "control.uc_max": "none",
        "estimator.init": "common",
        "channel.p_fail": 0.2,
    },
    # radios beyond the coin flip: loss rising with distance, bursts, delays (fixed and random)
    {
        "channel.loss": "distance",
        "channel.p_fail": 0.1,
        "channel.loss_mid": 0.5,
        "channel.noise_var": 0.2,
        "formation.radius": 9.0,
    },
    {
        "channel.loss": "burst",
        "channel.p_fail": 0.3,
        "channel.burst_length": 8.0,
        "receiver.policy": "hold",
    },
    {
        "channel.loss": "burst",
        "channel.p_fail": 0.4,
        "channel.scope": "link",
        "channel.burst_length": 3.0,
    },
    {"channel.delay": 3, "channel.p_fail": 0.2, "channel.noise_var": 0.1},
    {
        "channel.delay": 4,
        "channel.delay_mode": "uniform",
        "channel.scope": "link",
        "channel.p_fail": 0.3,
        "receiver.policy": "lqe",
    },
    {
        "channel.delay": 2,
        "channel.delay_mode": "uniform",
        "radio.period": 0.003,
        "channel.noise_var": 0.3,
    },
    {"control.lowpass_discretisation": "euler", "channel.p_fail": 0.2},
    # the paper's block diagram: the estimator exchanges clean nu, only u^c's gradient gets nu'
    {"receiver.estimator_input": "clean", "channel.p_fail": 0.4, "channel.noise_var": 0.5},
    {
        "receiver.estimator_input": "clean",
        "channel.delay": 2,
        "receiver.policy": "drop",
        "channel.p_fail": 0.3,
    },
    # eq. 17's "estimate made by agent i": the agent's own corrupted nu in its consensus inputs
    {"receiver.estimator_input": "own", "channel.p_fail": 0.3, "channel.noise_var": 0.5},
    {
        "receiver.estimator_input": "own",
        "radio.period": 0.004,
        "receiver.policy": "lqe",
        "channel.p_fail": 0.4,
        "channel.noise_var": 0.1,
    },
    # Fig. 2 to the letter: upsilon* only in the gradient, the noise on the gradient's output
    {
        "receiver.estimator_input": "gradient_noise",
        "channel.p_fail": 0.3,
        "channel.noise_var": 0.5,
    },
    {
        "receiver.estimator_input": "gradient_noise",
        "radio.period": 0.003,
        "channel.loss": "burst",
        "channel.p_fail": 0.3,
        "channel.noise_var": 0.2,
        "receiver.policy": "hold",
    },
    # a radio that ticks every 7 steps: neighbours' values held in between
    {"radio.period": 0.007, "channel.p_fail": 0.3, "channel.noise_var": 0.2},
    {"radio.period": 0.005, "receiver.policy": "hold", "channel.p_fail": 0.4, "robots": 6},
]


def _rtol(overrides, key) -> float:
    """Reading own drives estimates below epsilon within 0.1 s, where u^c's saturated csch^2 gain
    turns rounding of the estimate into ~100 ulps of u^c (|u^c| ~ 50: 1.3e-12 absolute): there
    u^c is compared to 1e-13 relative; everything else, and every other case, to 1e-12 alone."""
    ill = overrides.get("receiver.estimator_input") in ("own", "gradient_noise")
    return 1e-13 if key == "u_c" and ill else 0.0


@pytest.mark.parametrize("overrides", CASES)
def test_batch_equals_reference(overrides):
    cfg = config.load(None, {"duration": 0.25, **overrides})
    seeds = [11, 12]
    res = batch.simulate(cfg, seeds, record_runs=[0, 1], record_every=1)
    tr = res.trace.arrays()
    summary = res.summary()["runs"]
    for r, seed in enumerate(seeds):
        ref_metrics, ref = reference.simulate(cfg, seed)
        assert len(tr["t"]) == len(ref["lambda2"]) + 1  # the batch also records the final state
        for key in ("positions", "lambda2", "estimates", "u_c", "u_c_filtered"):
            np.testing.assert_allclose(
                tr[key][:-1, r], ref[key], rtol=_rtol(overrides, key), atol=1e-12, err_msg=key
            )
        for key in (
            "min_lambda2",
            "lambda2_final",
            "estimate_final",
            "formation_error_final",
            "hf_power_ratio",
            "estimate_spread_mean",
        ):
            assert summary[r][key] == pytest.approx(ref_metrics[key], abs=1e-12), key
        assert summary[r]["diverged"] is ref_metrics["diverged"] is False
        assert summary[r]["connected"] == ref_metrics["connected"]


def test_reading_own_without_disturbance_is_reading_received_exactly():
    base = {"duration": 0.2, "robots": 4}
    a = batch.simulate(config.load(None, base), [3], record_runs=[0], record_every=1)
    own = config.load(None, {**base, "receiver.estimator_input": "own"})
    b = batch.simulate(own, [3], record_runs=[0], record_every=1)
    for key in ("positions", "estimates", "u_c"):
        np.testing.assert_array_equal(a.trace.arrays()[key], b.trace.arrays()[key], err_msg=key)


@pytest.mark.parametrize(
    "channel", [{"channel.scope": "link"}, {"channel.loss": "burst"}, {"channel.delay": 1}]
)
def test_reading_own_needs_one_corrupted_nu_per_agent(channel):
    with pytest.raises(config.ConfigError, match="estimator_input = 'own'"):
        config.load(None, {"receiver.estimator_input": "own", **channel})


@pytest.mark.parametrize("policy", ["paper", "hold", "drop", "lqe"])
@pytest.mark.parametrize(
    "p_fail, eta, scope",
    [(0.4, 0.5, "sender"), (0.0, 0.5, "sender"), (0.4, 0.0, "sender"), (1.0, 0.0, "sender")]
    + [(0.0, 0.0, "sender"), (0.0, 0.0, "link")],  # clean: no draws, whatever the scope
)
def test_a_radio_that_broadcasts_gives_the_inboxes_of_the_link_by_link_radio(
    policy, p_fail, eta, scope
):
    """The kernel's inboxes where the radio broadcasts (per sender, ``channel.sender_tick``, or
    on a clean radio ``kernel._clean_inbox``) against link by link (``channel.radio_tick``): the
    same slots, values and policy states, tick after tick, on a team whose links come and go."""
    n = 6
    cfg = config.load(
        None,
        {
            "robots": n,
            "duration": 0.01,
            "channel.p_fail": p_fail,
            "channel.noise_var": eta,
            "receiver.policy": policy,
            "channel.scope": scope,
        },
    )
    pf, nv = batch._channel_per_run(cfg, 1, None, None)
    radio, team, links, sensing, *_ = batch._initial_state(
        cfg, [4], [batch.scenario.generate(cfg, 4)], pf, nv, [], 10
    )
    rp = receivers.ReceiverParams.from_config(cfg)
    chp = channel.ChannelParams.from_config(cfg)
    assert channel.broadcasts(chp, p_fail, math.sqrt(eta))
    run = kernel._radio_run(radio, 0, False)
    copies = [kernel.Links(*(x.copy() for x in links)) for _ in range(2)]
    views = [kernel._law_views(0, True, team, c, radio, sensing)[:2] for c in copies]
    states = [c.state[0] for c in copies]
    rng = np.random.default_rng(1)
    for k in range(40):
        a = np.where(rng.random((n, n)) < 0.3, 0.0, 0.5)
        a = np.triu(a, 1) + np.triu(a, 1).T
        team.nu[0] = rng.normal(size=n)
        for (own, nb), state, tick in zip(
            views, states, (kernel._radio_tick, kernel._link_inbox), strict=True
        ):
            tick(k, 1, a, rp, chp, run, True, own, nb, state, kernel._radio_scratch(n))
        (_, broadcast), (_, per_link) = views
        np.testing.assert_array_equal(broadcast.count, per_link.count)
        for i in range(n):
            for field in ("sender", "src", "nu", "usable"):
                got = getattr(broadcast, field)[i, : broadcast.count[i]]
                want = getattr(per_link, field)[i, : per_link.count[i]]
                np.testing.assert_array_equal(got, want, err_msg=f"{field}, tick {k}")
        np.testing.assert_array_equal(states[0], states[1])


def test_same_seed_same_result_whatever_the_batch():
    cfg = config.load(None, {"duration": 0.5, "channel.p_fail": 0.3, "channel.noise_var": 0.5})
    a = batch.simulate(cfg, [5, 6, 7]).summary()["runs"]
    b = batch.simulate(cfg, [5, 6, 7]).summary()["runs"]
    assert a == b
    c = batch.simulate(cfg, [7]).summary()["runs"][0]
    for key in ("min_lambda2", "lambda2_final", "estimate_final"):
        assert c[key] == pytest.approx(a[2][key], abs=1e-9)


def test_hf_ratio_of_pure_tones():
    dt, n = 1e-3, 5000
    t = np.arange(n) * dt
    assert metrics.hf_ratio_from_fft(np.sin(2 * np.pi * 2 * t)[:, None], dt) == pytest.approx(
        0.0, abs=1e-9
    )
    assert metrics.hf_ratio_from_fft(np.sin(2 * np.pi * 50 * t)[:, None], dt) == pytest.approx(
        1.0, abs=1e-9
    )


def test_hf_bins_equal_the_fft_of_the_series():
    """The kernel's accumulated low DFT bins give hf_ratio_from_fft's value (here from a known
    series)."""
    rng = np.random.default_rng(0)
    steps, dt = 1234, 1e-3
    u = (
        rng.normal(size=(steps, 3, 4, 2))
        + np.sin(2 * np.pi * 3 * np.arange(steps) * dt)[:, None, None, None]
    )
    bins = metrics.low_bins(steps, dt) + 1
    ang = 2 * np.pi * np.outer(np.arange(steps), np.arange(bins)) / steps
    re = np.einsum("trnc,tb->rncb", u, np.cos(ang))
    im = -np.einsum("trnc,tb->rncb", u, np.sin(ang))
    got = metrics.hf_ratio_from_bins(re, im, (u * u).sum(axis=0), steps, dt)
    for r in range(3):
        assert got[r] == pytest.approx(metrics.hf_ratio_from_fft(u[:, r], dt), abs=1e-12)


def _kernel_bins(u, steps, bins, stop=None):
    """The kernel's spectrum (``kernel.Spectrum``) of ``u (T, N, 2)``, step after step as
    ``_integrate`` feeds it, flushed at each chunk's end and at ``stop`` (the last step taken)."""
    from conn_maint.core import law
    from conn_maint.sim import kernel

    n = u.shape[1]
    sp = kernel.spectrum_plan(steps, bins)
    spec = (
        np.zeros((n, 2, bins)),
        np.zeros((n, 2, bins)),
        np.zeros((n, 2)),
        np.zeros((n, 2, kernel.MOMENTS)),
    )
    out = np.zeros((n, law.OUT_LEN))
    last = steps - 1 if stop is None else stop
    for k in range(last + 1):
        out[:, law.UC_X : law.UC_Y + 1] = u[k]
        kernel._spectrum_add(k % sp.chunk, out, spec, sp)
        if k % sp.chunk == sp.chunk - 1 or k == last:
            kernel._spectrum_flush(k // sp.chunk, spec, sp)
    return spec, sp


@pytest.mark.parametrize(
    "steps, dt, stop",
    [(5000, 1e-3, None), (50001, 1e-4, None), (1234, 1e-3, 777), (37, 1e-3, None)],
)
def test_the_kernels_moment_spectrum_equals_the_direct_dft(steps, dt, stop):
    """Bins by moments per chunk (``kernel.Spectrum``) equal X_b = sum_k u_k e^(-2 pi i b k /
    steps) summed directly, to 1e-13 of sum |u|, for missions whose chunks do and do not divide
    the steps, and a run that stops mid-chunk (a divergence)."""
    rng = np.random.default_rng(steps)
    u = (
        rng.normal(size=(steps, 2, 2))
        + 3.0 * np.sin(2 * np.pi * 4 * np.arange(steps) * dt)[:, None, None]
    )
    bins = metrics.low_bins(steps, dt) + 1
    (re, im, energy, _), sp = _kernel_bins(u, steps, bins, stop)
    taken = u[: (steps if stop is None else stop + 1)]
    k = np.arange(len(taken))
    ang = 2 * np.pi * np.outer(k, np.arange(bins)) / steps
    want = np.einsum("tnc,tb->ncb", taken, np.exp(-1j * ang))
    scale = np.abs(taken).sum(axis=0)[..., None]
    assert np.all(np.abs(re + 1j * im - want) <= 1e-13 * scale)
    np.testing.assert_allclose(energy, (taken * taken).sum(axis=0), rtol=1e-14)
    assert sp.chunk < steps or steps < 100  # chunks, not one series over the whole mission


def test_summary_fields_and_wilson_interval():
    cfg = config.load(None, {"duration": 0.05})
    s = batch.simulate(cfg, [0, 1, 2]).summary()
    assert set(s["runs"][0]) == {
        "seed",
        "diverged",
        "t_diverged",
        "connected",
        "min_lambda2",
        "t_disconnect",
        "lambda2_final",
        "estimate_final",
        "formation_error_final",
        "hf_power_ratio",
        "estimate_spread_mean",
        "negative_before_split",
    }
    assert s["p_disconnect"]["runs"] == 3 and s["p_disconnect"]["diverged"] == 0
    lo, hi = metrics.wilson_interval(0, 3)
    assert lo == 0.0 and hi == pytest.approx(0.5614970317550454)
    lo, hi = metrics.wilson_interval(50, 100)
    assert (lo, hi) == pytest.approx((0.4038, 0.5962), abs=1e-4)


def test_mixed_channel_batch_equals_separate_runs():
    cfg = config.load(None, {"duration": 0.4})
    cells = [(0.0, 0.0), (0.3, 0.5), (0.6, 0.0), (0.0, 5.0)]
    pf = [c[0] for c in cells for _ in range(2)]
    nv = [c[1] for c in cells for _ in range(2)]
    seeds = [1, 2] * len(cells)
    mixed = batch.simulate(cfg, seeds, p_fail=pf, noise_var=nv).summary()["runs"]
    for i, (p, eta) in enumerate(cells):
        alone = batch.simulate(
            cfg.replace(**{"channel.p_fail": p, "channel.noise_var": eta}), [1, 2]
        ).summary()["runs"]
        for j in range(2):
            for key in (
                "min_lambda2",
                "lambda2_final",
                "estimate_final",
                "formation_error_final",
                "hf_power_ratio",
            ):
                assert mixed[2 * i + j][key] == pytest.approx(alone[j][key], abs=1e-9), (
                    p,
                    eta,
                    key,
                )


def test_negative_before_split_matches_the_recorded_estimates():
    """batch.negative_before_split, kept on the fly, equals what the full trace shows: some robot's
    estimate below zero within NEGATIVE_WINDOW before (and including) the step at which lambda2
    reached zero."""
    cfg = config.load(None, {"formation.gain": 0.0, "obstacles.gain": 30.0})
    seeds = [
        10,
        19,
        27,
        28,
        43,
    ]  # 10, 19: split without a negative estimate; 28, 43: after one; 27 holds
    r = batch.simulate(cfg, seeds, record_runs=range(len(seeds)), record_every=1)
    tr = r.trace.arrays()
    assert list(r.connected) == [False, False, True, False, False]
    assert list(r.negative_before_split) == [False, False, False, True, True]
    for i in range(len(seeds)):
        if r.connected[i]:
            assert not r.negative_before_split[i]
            continue
        td = r.t_disconnect[i]
        window = (tr["t"] >= td - batch.NEGATIVE_WINDOW - 1e-12) & (tr["t"] <= td + 1e-12)
        assert r.negative_before_split[i] == bool(np.any(tr["estimates"][window, i] < 0.0))


READINGS = next(
    f.metadata["choices"] for f in fields(config.ReceiverConfig) if f.name == "estimator_input"
)


@pytest.mark.parametrize("reading", READINGS)
def test_every_reading_runs_on_the_calibrated_preset(reading, tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "sim", "--preset", "calibrated", "--json"]
        + ["--set", f"receiver.estimator_input={reading}", "--p-fail", "0.3"]
        + ["--noise-var", "0.5", "--seeds", "2", "--duration", "0.2"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    s = json.loads(done.stdout)
    assert s["config"]["receiver"]["estimator_input"] == reading and len(s["runs"]) == 2


def test_the_monitors_shares_cover_every_monitored_step():
    """bench sim's monitor figures: every step of a run still connected is computed or
    certified, and some are certified."""
    from conn_maint.cli import bench

    cfg = config.load(None, {"duration": 0.5})
    shares = bench._monitor_shares(cfg, runs=3)
    assert shares["computed"] + shares["certified"] == pytest.approx(1.0)
    assert 0.0 <= shares["eigensolves"] <= shares["computed"] < 1.0


_COUNTING = """
import re
from numba.core import types
from conn_maint import warmup
from conn_maint.core import jit
from conn_maint.sim import kernel
warmup.main()  # every compiled function the nodes and the batch call
current = None
for line in "\\n".join(kernel._run_steps.inspect_llvm().values()).splitlines():
    defined = re.match(r"define [^@]*@(\\S+)\\(", line)
    if defined:
        current = defined.group(1)
    elif re.search(r"call void @NRT_(incref|decref)", line) and "conn_maint" in current:
        print("counts", current)
def arrays_in(t):
    return isinstance(t, types.Array) or (
        isinstance(t, types.BaseTuple) and any(arrays_in(x) for x in t.types)
    )
for d in jit.dispatchers():
    for sig in d.nopython_signatures if d.targetoptions.get("_nrt") is False else ():
        if arrays_in(sig.return_type):
            print("returns", d.py_func.__qualname__)
"""


BAD = ("counts", "returns")


def test_the_step_loop_counts_no_references(tmp_path):
    """Reference counting cost about a third of a robot-step (docs/BENCHMARKS.md, issue 31 round
    4): the kernel's step loop and every function of the package it calls count none, but the
    full eigensolve, which makes LAPACK's arrays and frees them itself. And no function compiled
    without counting returns an array: its caller would count a reference never taken, and free
    the array while it is in use. (Compiled afresh: code from numba's cache has no IR to read.)"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    run = subprocess.run(
        [sys.executable, "-c", _COUNTING], env=env, capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 0, run.stderr[-2000:]
    found = [line.split() for line in run.stdout.splitlines() if line.startswith(BAD)]
    assert [name for kind, name in found if kind == "returns"] == []
    counting = {name for kind, name in found if kind == "counts"}
    assert len(counting) == 1 and "smallest_eigenpair" in counting.pop()
