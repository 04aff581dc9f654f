"""The batch simulator's compiled kernel: every run's whole time loop, runs in parallel (numba
prange).

Per run and step k (t_k = k dt), with M = the radio period in steps:
1. the weights of the true positions p_k (also the monitor's);
2. at a radio tick (k % M == 0): for each receiver i and each sender j in range, the radio
   (``core.channel.radio_tick``, or per sender ``sender_tick`` where it broadcasts) decides
   whether nu_j arrived and how corrupted, and i's receiver policy (``core.receivers.receive``)
   decides the value it uses; i keeps that and j's position, z, w and formation target until the
   next tick (zero-order hold);
3. every robot's law (``core.law.robot_law``) on its own current state and what it holds;
4. the true lambda2, computed only where a Cholesky factorisation cannot show it is above the
   run's minimum (``_monitor_step``), the metrics, the recorded runs' trace;
5. the raw u^c into its low DFT bins (``Spectrum``: moments per chunk of steps), forward Euler
   for every robot (``core.law.euler_step``); a run whose state is no longer finite stops there
   and is marked diverged.
At k = steps the law is evaluated once more without integrating, so a recording ends with the final
state, as the distributed system's does (robots answer that step too).

The state lives in named tuples of arrays with a leading run axis, so a kernel call advances steps
[k0, k1) and the next call resumes (progress, interrupts).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..core import channel, law, metrics, receivers, spectrum
from ..core.jit import allocating_jit, inline_jit, jit, parallel_jit, prange

NEGATIVE_WINDOW = metrics.NEGATIVE_WINDOW


class Team(NamedTuple):
    p: np.ndarray  # (R, N, 2) positions [m]
    nu: np.ndarray  # (R, N)
    z: np.ndarray  # (R, N, 2) consensus estimates of Ave(nu), Ave(nu^2)
    w: np.ndarray  # (R, N, 2) PI integral states
    uf: np.ndarray  # (R, N, 2) low-pass filter state (applied u^c)
    off: np.ndarray  # (R, N, 2) formation targets [m]


class Links(NamedTuple):
    """What each receiver holds from the last radio tick, slot q < count[r, i] for sender[r, i, q]:
    the nu it uses, whether it is usable, and where the sender's position, z and w are read from
    (row ``src[r, i, q]`` of the team's arrays where packets are used the step they are sent, else
    of the per-link packets the radio holds, ``Radio.held``)."""

    count: np.ndarray  # (R, N)
    sender: np.ndarray  # (R, N, N)
    src: np.ndarray  # (R, N, N) row of the sender's position, z, w
    nu: np.ndarray  # (R, N, N) nu' as the policy made it
    usable: np.ndarray  # (R, N, N) bool
    state: np.ndarray  # (R, N, N, STATE_WIDTH) receiver policy state per (receiver, sender)


class Radio(NamedTuple):
    key0: np.ndarray  # (R,) uint64 channel key words
    key1: np.ndarray
    p_fail: np.ndarray  # (R,)
    noise_sd: np.ndarray  # (R,) sqrt(eta)
    noise_var: np.ndarray  # (R,) eta
    period: int  # M, steps between radio ticks
    ring: np.ndarray  # (R, D + 1, N, PACKET) the packets of the last D + 1 ticks
    last: np.ndarray  # (R, N, N) send tick of the packet last delivered per link
    bad: np.ndarray  # (R, N, N) burst state per link
    held: np.ndarray  # (R, N, N, PACKET) the packet held per link (with a period or a delay)


class Sensing(NamedTuple):
    """Per robot, the obstacles within sensing radius + reach of p_ref (exact while |p - p_ref| <=
    reach)."""

    obst: np.ndarray  # (R, K, 2)
    cand: np.ndarray  # (R, N, K) obstacle indices, ascending
    count: np.ndarray  # (R, N)
    p_ref: np.ndarray  # (R, N, 2)
    reach: float


class Monitor(NamedTuple):
    """The true lambda2 of each run, computed only where a Cholesky factorisation cannot show
    the step above the run's minimum (``_monitor_step``)."""

    x: np.ndarray  # (R, N-1) the tracked eigenvector (core.spectrum)
    min: np.ndarray  # (R,) minimum true lambda2 so far
    t_split: np.ndarray  # (R,) first time lambda2 <= CONNECTED_TOL; nan: never
    solves: np.ndarray  # (R,) full eigensolves
    tracked: np.ndarray  # (R,) steps whose lambda2 was computed (to the certified tolerance)
    certified: np.ndarray  # (R,) steps settled by a Cholesky factorisation (no eigenvalue)


class Stats(NamedTuple):
    re: np.ndarray  # (R, N, 2, B) DFT bins 0..B-1 of the raw u^c
    im: np.ndarray
    energy: np.ndarray  # (R, N, 2) sum of u^c^2
    moments: np.ndarray  # (R, N, 2, MOMENTS) of u^c over the chunk in progress (``Spectrum``)
    spread: np.ndarray  # (R,) sum over steps of the std over robots of the estimates
    last_negative: np.ndarray  # (R,) [s] last time an estimate was < 0
    negative_before_split: np.ndarray  # (R,) bool
    t_diverged: np.ndarray  # (R,) nan: finite throughout
    lambda2_final: np.ndarray  # (R,)
    estimate_final: np.ndarray  # (R,) mean of the final estimates


class Trace(NamedTuple):
    slot: np.ndarray  # (R,) index into the arrays below, -1: not recorded
    every: int
    p: np.ndarray  # (S, T, N, 2)
    lambda2: np.ndarray  # (S, T)
    estimates: np.ndarray  # (S, T, N)
    u_c: np.ndarray  # (S, T, N, 2)
    u_c_filtered: np.ndarray  # (S, T, N, 2)


MOMENTS = 16  # terms of the series of e^(-i phi x), |phi x| <= PHASE: error <= 0.5^16 / 16!
PHASE = 0.5
CHUNK_MAX = 4096  # longer chunks would save little and cost memory (the powers' table)


class Spectrum(NamedTuple):
    """How the kernel sums the low DFT bins X_b = sum_k u_k e^(-i theta_b k), theta_b = 2 pi b /
    steps, at a cost per step that does not grow with the bins (the moments), plus a flush per
    chunk that does (``spectrum_chunk``): the steps fall in chunks of C
    (chunk q: qC <= k < (q+1)C, centre c_q = qC + (C-1)/2); within a chunk e^(-i theta_b k) =
    e^(-i theta_b c_q) e^(-i theta_b C x), x = (k - c_q) / C in [-1/2, 1/2], and the second
    factor is its power series in x. So each step adds u_k x^m to MOMENTS moments per channel, and
    each chunk adds sum_m coef[b, m] moment_m, turned by e^(-i theta_b c_q), to the bins. C keeps
    |theta_b C x| <= PHASE, where the series' remainder is below 1e-18 of the chunk's sum |u|."""

    chunk: int  # C
    steps: int  # the mission's samples (the DFT's length)
    powers: np.ndarray  # (C, MOMENTS) x^m of the steps of a chunk
    coef: np.ndarray  # (B, MOMENTS) the real coefficient of moment m: (-i theta_b C)^m / m!
    # without its i (even m: the real part's, odd m: the imaginary part's)


def spectrum_chunk(steps: int, bins: int) -> int:
    """C of ``Spectrum`` for ``steps`` samples and bins 0..bins-1: the longest chunk whose turn of
    the highest bin stays within PHASE. Fixed by the cut-off and dt, not by the mission's length,
    so a mission's chunks x bins, the flushes' work, grow with the square of its length."""
    chunk = PHASE * steps // (math.pi * max(bins - 1, 1))
    return int(max(1, min(steps, CHUNK_MAX, chunk)))


def spectrum_plan(steps: int, bins: int) -> Spectrum:
    """The ``Spectrum`` of a mission of ``steps`` samples and bins 0..bins-1."""
    chunk = spectrum_chunk(steps, bins)
    m = np.arange(MOMENTS)
    x = (np.arange(chunk) - (chunk - 1) / 2.0) / chunk
    powers = x[:, None] ** m
    phi = 2.0 * math.pi * np.arange(bins) * chunk / steps
    sign = np.where(m % 4 < 2, 1.0, -1.0) * np.where(m % 2 == 1, -1.0, 1.0)
    fact = np.array([math.factorial(int(q)) for q in m], dtype=float)
    return Spectrum(chunk, steps, np.ascontiguousarray(powers), sign * phi[:, None] ** m / fact)


@parallel_jit
def advance(k0, k1, steps, prm, rp, chp, radio, team, links, sensing, monitor, stats, trace, sp):
    """Advance every run from step k0 to k1 (exclusive; k1 = steps + 1 ends with the final
    state); ``sp`` the mission's ``spectrum_plan``."""
    for r in prange(team.nu.shape[0]):
        _advance_run(
            r, k0, k1, steps, prm, rp, chp, radio, team, links, sensing, monitor, stats, trace, sp
        )


@allocating_jit
def _advance_run(
    r, k0, k1, steps, prm, rp, chp, radio, team, links, sensing, monitor, stats, trace, sp
):
    """One run: its arrays taken out of the named tuples once, as views of run r, and its scratch
    made, here where numba counts references; then its steps in ``_run_steps``, compiled without
    that counting (``core.jit``), which cost about a third of each step there."""
    direct = radio.period == 1 and chp.delay_max == 0
    own, nb, sources, sensed = _law_views(r, direct, team, links, radio, sensing)
    n = own.nu.shape[0]
    radio_run = _radio_run(radio, r, prm.gradient_noise > 0.0)
    grad_sd = radio.noise_sd[r] if prm.gradient_noise > 0.0 else 0.0  # (radio_run's is 0 then)
    mon = (
        monitor.x[r],
        monitor.min[r : r + 1],
        monitor.t_split[r : r + 1],
        monitor.solves[r : r + 1],
        monitor.tracked[r : r + 1],
        np.zeros((n - 1, n - 1)),
        np.zeros(n - 1),
        monitor.certified[r : r + 1],
    )
    acc = _load_acc(stats, r)
    spec = (stats.re[r], stats.im[r], stats.energy[r], stats.moments[r])
    step_scratch = (
        np.zeros((n, n)),
        np.zeros((n - 1, n - 1)),
        np.zeros(n),
        np.zeros((n, law.OUT_LEN)),
    )
    _run_steps(
        (r, k0, k1, steps, direct),
        (prm, rp, chp, sp),
        (own, nb, sources, sensed),
        (radio_run, radio.period, links.state[r], _radio_scratch(n), grad_sd),
        (sensing.p_ref[r], sensing.reach, mon, acc, spec, step_scratch),
        stats,
        trace,
    )
    _store_acc(stats, r, acc)


@jit
def _run_steps(span, params, law_views, radio_views, run_views, stats, trace):
    """Steps [k0, k1) of run r (``span``; the numbered list of the module's docstring). One
    function: split into act / observe / integrate helpers taking the views, the loop measured
    about 10 % slower at N = 5 (docs/BENCHMARKS.md)."""
    r, k0, k1, steps, direct = span
    prm, rp, chp, sp = params
    own, nb, sources, sensed = law_views
    radio_run, period, link_state, scratch, grad_sd = radio_views
    p_ref, sensing_reach, mon, acc, spec, (a, b, work, out) = run_views
    p, nu, z, w, uf = own.p, own.nu, own.z, own.w, own.uf
    n = nu.shape[0]
    t_split = mon[2]
    slot, every = trace.slot[r], trace.every
    for k in range(k0, k1):
        if not math.isnan(acc[3]):
            break
        spectrum.weight_matrix(p, prm.radio_range, prm.s2, a)
        tick = k % period == 0
        if tick:
            _radio_tick(k, period, a, rp, chp, radio_run, direct, own, nb, link_state, scratch)
        if prm.own_input + prm.gradient_noise > 0.0 and (tick or k == k0):
            # (a call may start between two ticks: the draws are those of the tick it is in)
            _reading_draws(prm, k - k % period, radio_run, grad_sd, own)
        for i in range(n):
            _refresh_sensing(i, p, sensed, p_ref, prm.sensing_radius, sensing_reach)
            _neighbour_weights(i, tick and direct, a, p, nb, sources.p, prm)
            law.robot_law(prm, i, own, nb, sources, sensed, out)
        spectrum.deflated_laplacian(a, b, work)
        intact = math.isnan(t_split[0])
        recording = slot >= 0 and (k % every == 0 or k == steps)
        l2 = math.nan
        if intact:
            l2 = _monitor_step(k, b, prm.dt, recording or k == steps, mon)
        split_now = intact and not math.isnan(t_split[0])
        _estimate_stats(k, steps, split_now, out, prm.dt, acc)
        if (recording or k == steps) and math.isnan(l2):  # split earlier: still recorded
            l2 = spectrum.smallest_eigenpair(b, mon[6])
        if recording:
            t = k // every if k % every == 0 else trace.lambda2.shape[1] - 1
            _record(trace, slot, t, l2, p, out)
        if k == steps:
            stats.lambda2_final[r] = l2
            stats.estimate_final[r] = _mean_estimate(out)
            break
        _spectrum_add(k % sp.chunk, out, spec, sp)
        for i in range(n):
            law.euler_step(i, p, nu, z, w, uf, out, prm.dt)
        if not _finite(p, nu, z, w, uf):
            acc[3] = (k + 1) * prm.dt
        if k % sp.chunk == sp.chunk - 1 or k == steps - 1 or not math.isnan(acc[3]):
            _spectrum_flush(k // sp.chunk, spec, sp)  # the chunk's end, the last step, divergence


@inline_jit
def _reading_draws(prm, tick_step, radio_run, grad_sd, own):
    """This tick's draws of the readings own (each robot's own nu as the failure model corrupts
    it) and gradient_noise (the noise on each robot's gradient) into ``own.draws``."""
    key0, key1, p_fail, noise_sd = radio_run[0], radio_run[1], radio_run[2], radio_run[3]
    for i in range(own.nu.shape[0]):
        if prm.own_input > 0.0:
            lost, noise = channel.own_corruption(key0, key1, tick_step, i, p_fail, noise_sd)
            own.draws[i, law.OWN_LOST], own.draws[i, law.OWN_NOISE] = lost, noise
        if prm.gradient_noise > 0.0:
            gx, gy = channel.gradient_noise(key0, key1, tick_step, i, grad_sd)
            own.draws[i, law.GRAD_X], own.draws[i, law.GRAD_Y] = gx, gy


@inline_jit
def _radio_run(radio, r, noise_off_nu=False):
    """Run r's radio: its keys, loss and noise, and the per-link state of its loss models
    (``noise_off_nu``: reading gradient_noise, whose noise goes to the gradient, not to nu)."""
    return (
        radio.key0[r],
        radio.key1[r],
        radio.p_fail[r],
        0.0 if noise_off_nu else radio.noise_sd[r],
        radio.noise_var[r],
        radio.ring[r],
        radio.last[r],
        radio.bad[r],
        radio.held[r],
    )


@allocating_jit
def _load_acc(stats, r):
    """The run's running statistics: spread, last_negative, negative_before_split, t_diverged."""
    acc = np.zeros(4)
    acc[0], acc[1] = stats.spread[r], stats.last_negative[r]
    acc[2] = 1.0 if stats.negative_before_split[r] else 0.0
    acc[3] = stats.t_diverged[r]
    return acc


@jit
def _store_acc(stats, r, acc):
    stats.spread[r], stats.last_negative[r] = acc[0], acc[1]
    stats.negative_before_split[r] = acc[2] > 0.0
    stats.t_diverged[r] = acc[3]


@allocating_jit
def _law_views(r, direct, team, links, radio, sensing):
    """Run r's arrays as the law takes them (``law.Row``, ``Neighbours``, ``Sources``,
    ``Sensed``, built in each tuple's field order). The neighbours' positions, z and w: the team's
    own where a packet is used the step it is sent, else the per-link packets the radio holds
    (rows i N + j)."""
    p, nu, z, w = team.p[r], team.nu[r], team.z[r], team.w[r]
    n = nu.shape[0]
    own = law.Row(p, nu, z, w, team.uf[r], team.off[r], np.zeros((n, law.DRAWS)))
    nb = law.Neighbours(
        links.count[r],
        links.sender[r],
        links.src[r],
        np.zeros((n, n)),
        links.nu[r],
        links.usable[r],
    )
    flat = radio.held[r].reshape(n * n, channel.PACKET)
    sources = law.Sources(
        p if direct else flat[:, channel.X : channel.Y + 1],
        z if direct else flat[:, channel.Z1 : channel.Z2 + 1],
        w if direct else flat[:, channel.W1 : channel.W2 + 1],
        nu if direct else flat[:, channel.NU],
        team.off[r],
    )
    sensed = law.Sensed(sensing.obst[r], sensing.cand[r], sensing.count[r])
    return own, nb, sources, sensed


@allocating_jit
def _radio_scratch(n):
    """(packets, listed, arrived, seq, value, noise, the sender draw cache) of one run."""
    return (
        np.zeros((n, channel.PACKET)),
        np.zeros((n, n), np.bool_),
        np.zeros((n, n), np.bool_),
        np.zeros((n, n), np.int64),
        np.zeros((n, n)),
        np.zeros((n, n)),
        channel.draw_cache(n),
    )


@inline_jit
def _radio_tick(k, period, a, rp, chp, radio_run, direct, own, nb, link_state, scratch):
    """Each receiver's inbox of tick k into ``nb`` (``law.Neighbours``): the radio
    (``core.channel``) decides what arrives, when and how corrupted, the receiver's policy
    (``core.receivers.receive``) the value it uses. Where each packet is used the tick it is sent
    and every receiver hears a sender alike (``channel.broadcasts``) the radio decides per sender
    (drawing nothing on a clean radio)."""
    key0, key1, p_fail, noise_sd, noise_var = radio_run[:5]
    if direct and receivers.passes_clean(rp) and channel.clean(chp, p_fail, noise_sd):
        # no draws and no policy to run: the broadcast inbox measured 3-7 % slower at N = 100
        _clean_inbox(a, own.nu, rp, nb, link_state)
    elif direct and channel.broadcasts(chp, p_fail, noise_sd):
        packets, listed, arrived, seq, value, noise, cache = scratch
        channel.sender_tick(chp, key0, key1, k, p_fail, noise_sd, arrived[0], noise[0], cache)
        _broadcast_inbox(a, own.nu, rp, nb, link_state, arrived[0], noise[0], noise_var)
    else:
        _link_inbox(k, period, a, rp, chp, radio_run, direct, own, nb, link_state, scratch)


@jit
def _link_inbox(k, period, a, rp, chp, radio_run, direct, own, nb, link_state, scratch):
    """``_radio_tick`` decided link by link (``channel.radio_tick``)."""
    n = a.shape[0]
    key0, key1, p_fail, noise_sd, noise_var, ring, last, bad, held = radio_run
    packets, listed, arrived, seq, value, noise, cache = scratch
    channel.fill_packets(own.nu, own.z, own.w, own.p, packets)
    channel.radio_tick(
        chp,
        key0,
        key1,
        k,
        period,
        p_fail,
        noise_sd,
        packets,
        a,
        not direct,
        (ring, last, bad, held),
        (listed, arrived, seq, value, noise),
        cache,
    )
    for i in range(n):
        m = 0
        for j in range(n):
            if not listed[i, j]:
                continue
            used, usable = receivers.receive(
                rp, link_state, i, j, arrived[i, j], value[i, j], noise[i, j], noise_var
            )
            _list_neighbour(nb, i, m, j, j if direct else i * n + j, used, usable)
            m += 1
        nb.count[i] = m


@inline_jit
def _broadcast_inbox(a, nu, rp, nb, link_state, arrived, noise, noise_var):
    """``_radio_tick`` where the radio ``broadcasts`` (``channel.sender_tick``): every
    neighbour j in range heard nu_j + noise[j], new if ``arrived[j]``; each link's policy
    decides the value it uses, as on any radio."""
    n = a.shape[0]
    for i in range(n):
        m = 0
        for j in range(n):
            if a[i, j] == 0.0:
                continue
            used, usable = receivers.receive(
                rp, link_state, i, j, arrived[j], nu[j] + noise[j], noise[j], noise_var
            )
            _list_neighbour(nb, i, m, j, j, used, usable)
            m += 1
        nb.count[i] = m


@inline_jit
def _clean_inbox(a, nu, rp, nb, link_state):
    """What ``_radio_tick`` gives on a radio that loses and corrupts nothing, each packet used the
    step it is sent (``channel.clean``, ``direct``), for a policy that passes an arrived value on
    as it came (``receivers.passes_clean``): every neighbour in range, its nu as sent, usable, the
    policy's state as ``receive`` leaves it. The radio's own state (last packet per link) is not
    kept: nothing reads it in such a run, whose radio stays clean for its whole length."""
    n = a.shape[0]
    for i in range(n):
        m = 0
        for j in range(n):
            if a[i, j] == 0.0:
                continue
            _list_neighbour(
                nb, i, m, j, j, receivers.pass_clean(rp, link_state, i, j, nu[j]), True
            )
            m += 1
        nb.count[i] = m


@inline_jit
def _list_neighbour(nb, i, m, j, src, nu_used, usable):
    """Slot m of receiver i's inbox: sender j, its values at row ``src`` of the sources."""
    nb.nu[i, m], nb.usable[i, m] = nu_used, usable
    nb.sender[i, m] = j
    nb.src[i, m] = src


@inline_jit
def _neighbour_weights(i, same_positions, a, p, nb, src_p, prm):
    """a_ij of robot i's held neighbours into nb.a: from the team's matrix where the positions
    held are this step's (a tick, no delay), else from its own position and the position held."""
    for q in range(nb.count[i]):
        if same_positions:
            nb.a[i, q] = a[i, nb.sender[i, q]]
        else:
            s = nb.src[i, q]
            nb.a[i, q] = law.neighbour_weight(prm, p[i, 0], p[i, 1], src_p[s, 0], src_p[s, 1])


@inline_jit
def _refresh_sensing(i, p, sensed, p_ref, radius, reach):
    """Rebuild robot i's obstacle candidates (``law.Sensed``) when it has moved more than
    ``reach`` since the last list."""
    dx = p[i, 0] - p_ref[i, 0]
    dy = p[i, 1] - p_ref[i, 1]
    if sensed.count[i] >= 0 and dx * dx + dy * dy <= reach * reach:
        return
    sensed.count[i] = law.sense_obstacles(
        p[i, 0], p[i, 1], sensed.obst, radius + reach, sensed.cand, i
    )
    p_ref[i, 0] = p[i, 0]
    p_ref[i, 1] = p[i, 1]


@inline_jit
def _monitor_step(k, b, dt, exact, mon):
    """The true lambda2 at step k of a run still connected, or nan where it is certainly above the
    run's minimum so far (a Cholesky factorisation of B - min I succeeds: neither a new minimum nor
    a split) and ``exact`` is not asked; a split is recorded at its first step. ``mon``: the run's
    (Fiedler estimate x, [min], [t_split], [solves], [tracked], scratch m, scratch y,
    [certified])."""
    x, run_min, t_split, solves, tracked, m, y, certified = mon
    if not exact and run_min[0] < math.inf and spectrum.positive_definite(b, run_min[0], m):
        certified[0] += 1
        return math.nan
    l2, solved = spectrum.track_lambda2(b, x, m, y)
    tracked[0] += 1
    if solved:
        solves[0] += 1
    run_min[0] = min(run_min[0], l2)
    if l2 <= spectrum.CONNECTED_TOL:
        t_split[0] = k * dt
    return l2


@inline_jit
def _estimate_stats(k, steps, split_now, out, dt, acc):
    """acc[0] += the std over robots of the estimates (steps < steps), acc[1] = the last time one
    was negative, acc[2] = 1 if the split of this step followed such a time by NEGATIVE_WINDOW or
    less."""
    n = out.shape[0]
    mean = 0.0
    lowest = math.inf
    for i in range(n):
        mean += out[i, law.LAM]
        lowest = min(lowest, out[i, law.LAM])
    mean /= n
    if lowest < 0.0:
        acc[1] = k * dt
    if split_now and k * dt - acc[1] <= NEGATIVE_WINDOW:
        acc[2] = 1.0
    if k < steps:
        var = 0.0
        for i in range(n):
            var += (out[i, law.LAM] - mean) ** 2
        acc[0] += math.sqrt(var / n)


@inline_jit
def _spectrum_add(t, out, spec, sp):
    """Step t of its chunk: this step's raw u^c into the energy and the chunk's moments."""
    energy, moments = spec[2], spec[3]
    powers = sp.powers[t]
    for i in range(out.shape[0]):
        for c in range(2):
            u = out[i, law.UC_X + c]
            energy[i, c] += u * u
            mom = moments[i, c]
            for q in range(MOMENTS):
                mom[q] += u * powers[q]


@jit
def _spectrum_flush(chunk, spec, sp):
    """Chunk ``chunk``'s moments into the DFT bins (``Spectrum``), then cleared. The turn
    theta_b c_q is reduced exactly in integers: pi ((b (2qC + C - 1)) mod 2 steps) / steps."""
    re, im, moments = spec[0], spec[1], spec[3]
    twice_centre = 2 * chunk * sp.chunk + sp.chunk - 1
    for b in range(re.shape[2]):
        turn = math.pi * ((b * twice_centre) % (2 * sp.steps)) / sp.steps
        rc, rs = math.cos(turn), math.sin(turn)
        coef = sp.coef[b]
        for i in range(moments.shape[0]):
            for c in range(2):
                mom = moments[i, c]
                real = 0.0
                imag = 0.0
                for q in range(0, MOMENTS, 2):
                    real += coef[q] * mom[q]
                    imag += coef[q + 1] * mom[q + 1]
                re[i, c, b] += real * rc + imag * rs
                im[i, c, b] += imag * rc - real * rs
    moments[:] = 0.0


@jit
def _record(trace, slot, t, l2, p, out):
    """Sample t of trace slot ``slot``: lambda2, positions, estimates, raw and filtered u^c."""
    trace.lambda2[slot, t] = l2
    for i in range(out.shape[0]):
        trace.estimates[slot, t, i] = out[i, law.LAM]
        for c in range(2):
            trace.p[slot, t, i, c] = p[i, c]
            trace.u_c[slot, t, i, c] = out[i, law.UC_X + c]
            trace.u_c_filtered[slot, t, i, c] = out[i, law.UF_X + c]


@jit
def _mean_estimate(out):
    total = 0.0
    for i in range(out.shape[0]):
        total += out[i, law.LAM]
    return total / out.shape[0]


@inline_jit
def _finite(p, nu, z, w, uf):
    """Every state value of a run is a finite number."""
    for i in range(nu.shape[0]):
        if not math.isfinite(nu[i]):
            return False
        for c in range(2):
            if not (math.isfinite(p[i, c]) and math.isfinite(z[i, c]) and math.isfinite(w[i, c])):
                return False
            if not math.isfinite(uf[i, c]):
                return False
    return True
