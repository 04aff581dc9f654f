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

import numpy as np

from .jit import inline_jit, jit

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
def receiver_word(link_scope, receiver):
    """The counter word of the receiver: its index (scope link) or SENDER_SCOPE (scope sender)."""
    return receiver if link_scope else SENDER_SCOPE


@inline_jit
def transmit(key0, key1, step, sender, rx_word, nu_sent, p_fail, noise_sd):
    """One nu value through the paper's channel: (arrived, value as received, the noise of the
    link).

    The value enters the channel corrupted by noise_sd * Z (seed eq. 18) and is lost with
    probability p_fail (eq. 17). The noise sample is returned for lost values too: the paper's
    receiver assumes upsilon* + Z for them (eq. 20), with this link's Z. An undisturbed channel
    draws nothing.
    """
    if p_fail <= 0.0 and noise_sd <= 0.0:
        return True, nu_sent, 0.0
    u_loss, normal, _ = link_draws(key0, key1, step, sender, rx_word)
    noise = noise_sd * normal if noise_sd > 0.0 else 0.0
    return not (u_loss < p_fail), nu_sent + noise, noise


@jit
def deliver(key0, key1, step, nu, a, link_scope, p_fail, noise_sd, arrived, value, noise):
    """The radio of step k for a team: for every link (receiver i, sender j) with a[i, j] > 0 (in
    range), ``transmit`` nu[j]; fills ``arrived``, ``value``, ``noise`` (N, N). With scope sender
    one transmission serves every receiver of a sender, so it is drawn once."""
    n = nu.shape[0]
    for j in range(n):
        if not link_scope:
            ok, v, e = transmit(key0, key1, step, j, SENDER_SCOPE, nu[j], p_fail, noise_sd)
        for i in range(n):
            if a[i, j] == 0.0:
                continue
            if link_scope:
                ok, v, e = transmit(key0, key1, step, j, i, nu[j], p_fail, noise_sd)
            arrived[i, j] = ok
            value[i, j] = v
            noise[i, j] = e


@jit
def link_noise(key0, key1, step, sender, rx_word, noise_sd):
    """The noise this link's nu carried at step k (what the paper's receiver adds to upsilon*)."""
    return transmit(key0, key1, step, sender, rx_word, 0.0, 1.0, noise_sd)[2]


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
