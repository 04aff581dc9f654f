"""The radio's disturbance model on the transmitted nu values (seed eqs. 17-20), compiled.

Every random draw is a pure function of (run key, step, sender, receiver), computed with the
counter-based generator Philox4x32-10 (Salmon et al., SC'11). The ROS relay and the batch simulator
therefore see identical disturbances whatever the order in which they evaluate them.

One Philox block of four 32-bit words serves one (step, sender, receiver):
  word 0 -> loss uniform u in [0, 1): the nu value is lost when u < p_fail
  words 1, 2 -> one standard normal by Box-Muller (32-bit uniforms: tails cut at 6.7 sigma)
  word 3 -> a second uniform, for the radio models that need one more draw per link and step
With ``scope: sender`` the receiver word is ``SENDER_SCOPE`` and every receiver sees the same draw.

The radio only decides what arrives and how corrupted: a lost nu is reported as not arrived, never
replaced; what the receiver makes of it is its policy's business (``core.receivers``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .jit import allocating_jit, inline_jit, jit, owned

_M0 = np.uint64(0xD2511F53)
_M1 = np.uint64(0xCD9E8D57)
_W0 = np.uint64(0x9E3779B9)
_W1 = np.uint64(0xBB67AE85)
_MASK = np.uint64(0xFFFFFFFF)
_SHIFT = np.uint64(32)
SENDER_SCOPE = 0xFFFFFFFF  # receiver word used when one draw serves every receiver
CHANNEL_STREAM = 0x636F6E6E  # separates the channel's key from the scenario's random stream
_TWO_M32 = 2.0**-32


def run_key(seed: int) -> np.ndarray:
    """The channel key (two uint32 words) of a run, derived from its root seed."""
    return np.random.SeedSequence([int(seed), CHANNEL_STREAM]).generate_state(2, dtype=np.uint32)


@jit
def philox4x32(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 of one counter (four words < 2^32) under a key (two words): four uint64
    words."""
    c0, c1, c2, c3 = np.uint64(c0), np.uint64(c1), np.uint64(c2), np.uint64(c3)
    k0, k1 = np.uint64(k0), np.uint64(k1)
    for r in range(10):
        if r:
            k0 = (k0 + _W0) & _MASK
            k1 = (k1 + _W1) & _MASK
        p0 = _M0 * c0  # exact: both factors < 2^32
        p1 = _M1 * c2
        c0, c1, c2, c3 = (p1 >> _SHIFT) ^ c1 ^ k0, p1 & _MASK, (p0 >> _SHIFT) ^ c3 ^ k1, p0 & _MASK
    return c0, c1, c2, c3


@jit
def link_draws(key0, key1, step, sender, receiver):
    """(loss uniform, standard normal, second uniform) of one (step, sender, receiver word)."""
    s = np.uint64(step)
    w0, w1, w2, w3 = philox4x32(s & _MASK, s >> _SHIFT, sender, receiver, key0, key1)
    u_a = (np.float64(w1) + 0.5) * _TWO_M32
    normal = math.sqrt(-2.0 * math.log(u_a)) * math.cos(
        2.0 * math.pi * (np.float64(w2) * _TWO_M32)
    )
    return np.float64(w0) * _TWO_M32, normal, np.float64(w3) * _TWO_M32


@inline_jit
def loss_uniform(key0, key1, step, sender, receiver):
    """The loss uniform of ``link_draws`` alone (word 0 of the same block), without the normal."""
    s = np.uint64(step)
    w0, _, _, _ = philox4x32(s & _MASK, s >> _SHIFT, sender, receiver, key0, key1)
    return np.float64(w0) * _TWO_M32


@allocating_jit
def draw_cache(n):
    """Scratch of ``radio_tick`` for one team: per sender, the send step whose draws it holds
    (-1: none), its loss uniform and its standard normal (``scope: sender``: one draw serves
    every receiver). Draws are a pure function of (key, step, sender, receiver), so what it holds
    stays valid for the run (its key)."""
    return np.full(n, -1, np.int64), np.zeros(n), np.zeros(n)


@inline_jit
def _link_draws_read(chp, key0, key1, sent, j, rx, need_noise, held_sent, held_u, held_g):
    """(loss uniform, normal) of the packet ``sent`` on link (rx, j), the normal only where noise
    reads it (else 0.0), once per sender where one draw serves every receiver (the arrays of
    ``draw_cache``): the values ``link_draws`` gives, so no result changes."""
    if not chp.link_scope and held_sent[j] == sent:
        return held_u[j], held_g[j]
    if need_noise:
        u, g, _ = link_draws(key0, key1, sent, j, rx)
    else:
        u, g = loss_uniform(key0, key1, sent, j, rx), 0.0
    if not chp.link_scope:
        held_sent[j], held_u[j], held_g[j] = sent, u, g
    return u, g


@inline_jit
def clean(chp, p_fail, noise_sd):
    """The radio loses and corrupts nothing: Bernoulli loss at p_fail 0, no noise, no delay (every
    packet in range arrives as sent, the tick it is sent)."""
    return chp.loss == BERNOULLI and p_fail == 0.0 and noise_sd == 0.0 and chp.delay_max == 0


@inline_jit
def broadcasts(chp, p_fail, noise_sd):
    """Every receiver in range hears a sender's packet alike, the tick it is sent: Bernoulli loss,
    no delay, and one draw per sender (scope sender) or none at all (``clean``). ``sender_tick``
    then gives what ``radio_tick`` gives, per sender instead of per link."""
    alike = not chp.link_scope or clean(chp, p_fail, noise_sd)
    return alike and chp.loss == BERNOULLI and chp.delay_max == 0


@jit
def sender_tick(chp, key0, key1, step, p_fail, noise_sd, arrived, noise, cache):
    """The radio of tick ``step`` where it ``broadcasts``: whether sender j's nu arrives
    (``arrived[j]``) and its noise (``noise[j]``) at every receiver in range, which hears nu_j +
    noise[j]. The draws (``_draws``, with ``cache`` from ``draw_cache``) and the loss test of
    ``radio_tick``, so the values are the same; the per-link state ``radio_tick`` keeps (the
    packet last delivered) is not: without delay each tick's packet is new."""
    held_sent, held_u, held_g = cache
    need_loss = _needs_loss(chp, p_fail)
    for j in range(arrived.shape[0]):
        u_loss, e = _draws(
            chp, key0, key1, step, j, SENDER_SCOPE, need_loss, noise_sd, held_sent, held_u, held_g
        )
        noise[j] = e
        arrived[j] = not (u_loss < p_fail)  # Bernoulli loss, as ``_lost`` tests it


@inline_jit
def receiver_word(link_scope, receiver):
    """The counter word of the receiver: its index (scope link) or SENDER_SCOPE (scope sender)."""
    return receiver if link_scope else SENDER_SCOPE


BERNOULLI, DISTANCE, BURST = 0, 1, 2
LOSS_MODELS = {"bernoulli": BERNOULLI, "distance": DISTANCE, "burst": BURST}
PACKET = 7  # what a robot broadcasts: nu, z1, z2, w1, w2 and (as the relay knows it) x, y
NU, Z1, Z2, W1, W2, X, Y = range(PACKET)
_BURST_STREAM = 1  # counter word 1 (the step's high word, 0 for any real step) of the burst draws
_GRADIENT_STREAM = 2  # the same word for the draws of the noise on the gradient


class ChannelParams(NamedTuple):
    """The radio model beyond p_fail and eta (which may differ per run of a batch)."""

    link_scope: bool  # one draw per (sender, receiver) instead of per sender
    loss: int  # BERNOULLI (the paper), DISTANCE or BURST
    loss_mid: float  # distance loss: half-way between p_fail and 1 at this fraction of R
    loss_width: float  # distance loss: logistic width, as a fraction of R
    burst_leave: float  # burst loss: P(a bad link turns good) per tick, 1 / mean burst length
    delay_max: int  # packets arrive up to this many radio ticks late
    delay_random: bool  # delay uniform in 0..delay_max per packet (else always delay_max)
    radio_range: float
    s2: float  # sigma^2 of the weights (the distance model reads distances from them)

    @classmethod
    def from_config(cls, cfg) -> ChannelParams:
        ch = cfg.channel
        return cls(
            ch.scope == "link",
            LOSS_MODELS[ch.loss],
            ch.loss_mid,
            ch.loss_width,
            1.0 / ch.burst_length,
            ch.delay,
            ch.delay_mode == "uniform",
            cfg.radio.range,
            cfg.sigma2,
        )

    @property
    def direct(self) -> bool:
        """No delay: every tick delivers the packets of that tick."""
        return self.delay_max == 0


def radio_state(n: int, chp: ChannelParams, runs: tuple = ()) -> tuple[np.ndarray, ...]:
    """Empty (ring, last, bad, held) for a team of n (with leading ``runs`` axes): the packets sent
    in the last delay_max + 1 ticks, the send tick of the packet last delivered per link (-1:
    none), the burst state per link, and the packet last delivered per link."""
    d = chp.delay_max + 1
    return (
        np.zeros(runs + (d, n, PACKET)),
        np.full(runs + (n, n), -1, np.int64),
        np.zeros(runs + (n, n), np.bool_),
        np.zeros(runs + (n, n, PACKET)),
    )


@jit
def fill_packets(nu, z, w, p, packets):
    """What every robot broadcasts: its nu, z, w and (as the relay knows it) its position."""
    for j in range(nu.shape[0]):
        packets[j, NU] = nu[j]
        packets[j, Z1], packets[j, Z2] = z[j, 0], z[j, 1]
        packets[j, W1], packets[j, W2] = w[j, 0], w[j, 1]
        packets[j, X], packets[j, Y] = p[j, 0], p[j, 1]


@inline_jit
def _loss_probability(chp, p_fail, d2):
    """The distance model's loss probability at squared distance d2: p_fail, rising to 1 along a
    logistic curve centred at loss_mid * R."""
    x = (math.sqrt(d2) / chp.radio_range - chp.loss_mid) / chp.loss_width
    return p_fail + (1.0 - p_fail) / (1.0 + math.exp(-x))


@jit
def _update_bursts(chp, key0, key1, step, n, p_fail, bad):
    """One Gilbert-Elliott step for every chain (per link, or per sender in row 0): a good chain
    turns bad with p_fail * leave / (1 - p_fail), so that the bad share is p_fail; at step 0 each
    starts in its stationary state."""
    enter = 1.0 if p_fail >= 1.0 else p_fail * chp.burst_leave / (1.0 - p_fail)
    rows = n if chp.link_scope else 1
    for i in range(rows):
        rx = i if chp.link_scope else SENDER_SCOPE
        for j in range(n):
            s = np.uint64(step)
            w0, _, _, w3 = philox4x32(s & _MASK, _BURST_STREAM, j, rx, key0, key1)
            u = np.float64(w3) * _TWO_M32
            if step == 0:
                bad[i, j] = np.float64(w0) * _TWO_M32 < p_fail
            elif bad[i, j]:
                bad[i, j] = not (u < chp.burst_leave)
            else:
                bad[i, j] = u < enter


@inline_jit
def _delay(chp, key0, key1, step, sender, rx):
    """How many ticks late the packet sent at ``step`` reaches the receiver."""
    if not chp.delay_random:
        return chp.delay_max
    _, _, u = link_draws(key0, key1, step, sender, rx)
    return min(int(u * (chp.delay_max + 1)), chp.delay_max)


@inline_jit
def _newest_arrived(chp, key0, key1, step, period, sender, rx):
    """The send step of the newest packet of ``sender`` that has reached the receiver by ``step``
    (a tick), -1 if none yet; delays count radio ticks of ``period`` steps."""
    for age in range(chp.delay_max + 1):
        sent = step - age * period
        if sent < 0:
            return -1
        if _delay(chp, key0, key1, sent, sender, rx) <= age:
            return sent
    return -1


@jit
def radio_tick(
    chp,
    key0,
    key1,
    step,
    period,
    p_fail,
    noise_sd,
    packets,
    a,
    keep_held,
    state,
    into,
    cache,
):
    """The radio of one tick for a team. ``packets (N, PACKET)``: what each robot sends now;
    ``a (N, N)``: weights at the current positions (a link is in range where a > 0); ``state``
    = (ring, last, bad, held) (``radio_state``); ``step`` is a tick, ``period`` steps after the
    last. Fills ``into`` = (listed, arrived, seq, value, noise), per link (receiver i, sender j):
    ``listed`` (in range and a packet has arrived, ever), ``arrived`` (a new packet came and its nu
    was not lost), ``seq`` (the send tick of the packet held), ``value`` (its nu as received,
    noise included), ``noise`` (that packet's noise, which the paper's receiver adds to upsilon*),
    and, with ``keep_held`` or a delay, ``held[i, j]`` (the packet held). Without delay
    (``chp.delay_max == 0``) the packet delivered is the one sent now. ``cache``
    (``draw_cache``) keeps a sender's draws where they serve every receiver; draws nothing reads
    (no noise; Bernoulli loss at p_fail 0, or burst loss, whose chains draw apart) are not made."""
    ring, last, bad, held = state
    if chp.delay_max > 0:
        _store_sent(ring, step // period, packets)
    if chp.loss == BURST:
        _update_bursts(chp, key0, key1, step, packets.shape[0], p_fail, bad)
    listed, arrived, seq, value, noise = into
    held_sent, held_u, held_g = cache
    need_loss = _needs_loss(chp, p_fail)
    for i in range(packets.shape[0]):
        rx = receiver_word(chp.link_scope, i)
        for j in range(packets.shape[0]):
            listed[i, j] = False
            arrived[i, j] = False
            if a[i, j] == 0.0:
                continue
            sent, fresh = _take_newest(
                chp, key0, key1, step, period, i, j, rx, packets, keep_held, state
            )
            if sent < 0:
                continue
            u_loss, e = _draws(
                chp, key0, key1, sent, j, rx, need_loss, noise_sd, held_sent, held_u, held_g
            )
            listed[i, j] = True
            seq[i, j] = sent
            value[i, j] = (packets[j, NU] if chp.delay_max == 0 else held[i, j, NU]) + e
            noise[i, j] = e
            arrived[i, j] = fresh and not _lost(chp, u_loss, p_fail, a[i, j], bad, i, j)


@inline_jit
def _store_sent(ring, tick, packets):
    """This tick's packets into their slot of the ring, element by element (a slice copy needs
    numba's allocator, which ``jit`` code does without)."""
    slot = tick % ring.shape[0]
    for j in range(packets.shape[0]):
        for c in range(PACKET):
            ring[slot, j, c] = packets[j, c]


@inline_jit
def _take_newest(chp, key0, key1, step, period, i, j, rx, packets, keep_held, state):
    """(send step of the packet link (i, j) holds after this tick, -1 if none has reached i yet;
    whether it is new): the newest that has arrived (the one sent now, without delay) replaces the
    packet held, taken from the ring with a delay, else as sent now where ``keep_held``."""
    ring, last, _, held = state
    sent = step if chp.delay_max == 0 else _newest_arrived(chp, key0, key1, step, period, j, rx)
    if sent < 0:
        return -1, False
    fresh = sent > last[i, j]
    if fresh:
        last[i, j] = sent
        if chp.delay_max > 0:
            _copy_packet(ring[(sent // period) % ring.shape[0]], j, held, i)
        elif keep_held:
            _copy_packet(packets, j, held, i)
    return last[i, j], fresh


@inline_jit
def _needs_loss(chp, p_fail):
    """A loss uniform is read: distance loss, or Bernoulli loss that can lose something (burst
    loss draws its chains apart)."""
    return chp.loss == DISTANCE or (chp.loss == BERNOULLI and p_fail > 0.0)


@inline_jit
def _copy_packet(packets, j, held, i):
    """Row j of ``packets`` becomes the packet held on link (i, j), element by element (a slice
    copy needs numba's allocator, which ``jit`` code does without)."""
    for c in range(PACKET):
        held[i, j, c] = packets[j, c]


@inline_jit
def _draws(chp, key0, key1, sent, j, rx, need_loss, noise_sd, held_sent, held_u, held_g):
    """(uniform of the loss test, noise) of the packet sent at ``sent`` by j as rx hears it:
    only the draws something reads (no loss draw where nothing can be lost, no normal without
    noise), zeros otherwise."""
    if not (need_loss or noise_sd > 0.0):  # tested here: the call alone cost ~12 ns a link
        return 0.0, 0.0
    u_loss, normal = _link_draws_read(
        chp, key0, key1, sent, j, rx, noise_sd > 0.0, held_sent, held_u, held_g
    )
    return u_loss, (noise_sd * normal if noise_sd > 0.0 else 0.0)


@inline_jit
def _lost(chp, u_loss, p_fail, a_ij, bad, i, j):
    if chp.loss == BURST:
        return bad[i, j] if chp.link_scope else bad[0, j]
    if chp.loss == DISTANCE:  # the distance from the weight: a = exp(-d^2 / (2 sigma^2))
        return u_loss < _loss_probability(chp, p_fail, -2.0 * chp.s2 * math.log(a_ij))
    return u_loss < p_fail


class Delivery(NamedTuple):
    """What ``deliver`` returns for a team: per link (receiver, sender)."""

    listed: np.ndarray  # (N, N) bool: in range and a packet has arrived, ever
    arrived: np.ndarray  # (N, N) bool: a new packet came this tick and its nu was not lost
    seq: np.ndarray  # (N, N) send step of the packet held
    value: np.ndarray  # (N, N) its nu as received (noise included)
    noise: np.ndarray  # (N, N) that packet's noise
    held: np.ndarray  # (N, N, PACKET) the packet held


def deliver(
    chp: ChannelParams,
    key,
    step: int,
    period: int,
    p_fail: float,
    noise_sd: float,
    sent: np.ndarray,
    a: np.ndarray,
    state: tuple,
) -> Delivery:
    """``radio_tick`` for one team with its own ``state`` (``radio_state``; the relay's), every
    packet held per link."""
    n = len(sent)
    listed, arrived = np.zeros((n, n), np.bool_), np.zeros((n, n), np.bool_)
    seq, value, noise = np.zeros((n, n), np.int64), np.zeros((n, n)), np.zeros((n, n))
    radio_tick(
        chp,
        np.uint64(key[0]),
        np.uint64(key[1]),
        step,
        period,
        p_fail,
        noise_sd,
        owned(sent, np.float64),
        owned(a, np.float64),
        True,
        tuple(state),
        (listed, arrived, seq, value, noise),
        draw_cache(n),
    )
    return Delivery(listed, arrived, seq, value, noise, state[3])


@jit
def link_noise(key0, key1, step, sender, rx_word, noise_sd):
    """The noise the nu sent at ``step`` carried on this link (what the paper's receiver adds to
    upsilon* when it is lost)."""
    if noise_sd <= 0.0:
        return 0.0
    _, normal, _ = link_draws(key0, key1, step, sender, rx_word)
    return noise_sd * normal


@jit
def own_corruption(key0, key1, step, sender, p_fail, noise_sd):
    """(lost, noise) of the nu ``sender`` sends at ``step`` as the paper's failure model corrupts
    it (eq. 17: one nu^{i'} per agent and step, sender scope, Bernoulli loss): the draws every
    receiver's copy of that packet is given, so it is the value its neighbours get."""
    u, g, _ = link_draws(key0, key1, step, sender, SENDER_SCOPE)
    return (1.0 if u < p_fail else 0.0), (noise_sd * g if noise_sd > 0.0 else 0.0)


@jit
def gradient_noise(key0, key1, step, sender, noise_sd):
    """(x, y) noise on the gradient d lambda2 / dp of agent ``sender`` at ``step`` (reading
    gradient_noise, Fig. 2): two independent normals of standard deviation ``noise_sd`` from one
    block of their own counter stream (Box-Muller's cosine and sine)."""
    if noise_sd <= 0.0:
        return 0.0, 0.0
    w0, w1, _, _ = philox4x32(
        np.uint64(step) & _MASK, np.uint64(_GRADIENT_STREAM), sender, SENDER_SCOPE, key0, key1
    )
    r = noise_sd * math.sqrt(-2.0 * math.log((np.float64(w0) + 0.5) * _TWO_M32))
    angle = 2.0 * math.pi * (np.float64(w1) * _TWO_M32)
    return r * math.cos(angle), r * math.sin(angle)


@jit
def _draws_flat(key0, key1, step, sender, receiver, u_out, g_out):
    for q in range(step.size):
        u_out[q], g_out[q], _ = link_draws(key0, key1, step[q], sender[q], receiver[q])


def draws(key, step, sender, receiver):
    """(loss uniform, standard normal) for broadcastable step, sender and receiver index arrays
    (tests, analysis); the compiled callers use ``link_draws`` one link at a time."""
    step, sender, receiver = np.broadcast_arrays(
        np.asarray(step, np.uint64), np.asarray(sender, np.uint64), np.asarray(receiver, np.uint64)
    )
    u = np.empty(step.shape)
    g = np.empty(step.shape)
    _draws_flat(
        np.uint64(key[0]),
        np.uint64(key[1]),
        step.ravel(),
        sender.ravel(),
        receiver.ravel(),
        u.reshape(-1),
        g.reshape(-1),
    )
    return (u[()], g[()]) if u.ndim == 0 else (u, g)
