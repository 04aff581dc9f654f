"""Disturbance channel: failures and additive Gaussian noise on the transmitted nu values (seed eqs. 17-20).

Every random draw is a pure function of (run key, step, sender, receiver), computed with the
counter-based generator Philox4x32-10 (Salmon et al., SC'11). The ROS relay and the batch simulator
therefore see identical disturbances whatever the order in which they evaluate them.

One Philox block of four 32-bit words serves one (step, sender, receiver):
  word 0 -> failure uniform u in [0, 1): the value is lost when u < p_fail
  words 1, 2 -> one standard normal by Box-Muller (32-bit uniforms: tails cut at 6.7 sigma)
  word 3 -> reserved for extensions (e.g. packet loss of other fields)
With ``scope: sender`` the receiver word is ``SENDER_SCOPE`` and every receiver sees the same draw.
"""

from __future__ import annotations

import numpy as np

_M0 = np.uint64(0xD2511F53)
_M1 = np.uint64(0xCD9E8D57)
_W0 = np.uint64(0x9E3779B9)
_W1 = np.uint64(0xBB67AE85)
_MASK = np.uint64(0xFFFFFFFF)
_SHIFT = np.uint64(32)
SENDER_SCOPE = 0xFFFFFFFF  # receiver word used when one draw serves every receiver
CHANNEL_STREAM = 0x636F6E6E  # separates the channel's key from the scenario's random stream
_TWO_M32 = 2.0**-32


def philox4x32(c0, c1, c2, c3, k0, k1, rounds: int = 10):
    """Philox4x32 on broadcastable integer arrays (values < 2^32); returns four uint64 arrays of words."""
    c0, c1, c2, c3, k0, k1 = (
        np.asarray(x, dtype=np.uint64) & _MASK for x in (c0, c1, c2, c3, k0, k1)
    )
    for r in range(rounds):
        if r:
            k0 = (k0 + _W0) & _MASK
            k1 = (k1 + _W1) & _MASK
        p0 = _M0 * c0  # exact: both factors < 2^32
        p1 = _M1 * c2
        c0, c1, c2, c3 = (
            (p1 >> _SHIFT) ^ c1 ^ k0,
            p1 & _MASK,
            (p0 >> _SHIFT) ^ c3 ^ k1,
            p0 & _MASK,
        )
    return c0, c1, c2, c3


def run_key(seed: int) -> np.ndarray:
    """The channel key (two uint32 words) of a run, derived from its root seed."""
    return np.random.SeedSequence([int(seed), CHANNEL_STREAM]).generate_state(2, dtype=np.uint32)


def draws(key: np.ndarray, step, sender, receiver):
    """(failure uniform, standard normal) for broadcastable step, sender and receiver index arrays.

    ``key`` has shape ``(..., 2)``; its leading axes broadcast against the index arrays.
    """
    key = np.asarray(key, dtype=np.uint64)
    step = np.asarray(step, dtype=np.uint64)
    w0, w1, w2, _ = philox4x32(
        step & _MASK, step >> _SHIFT, sender, receiver, key[..., 0], key[..., 1]
    )
    u_fail = w0.astype(np.float64) * _TWO_M32
    u_a = (w1.astype(np.float64) + 0.5) * _TWO_M32
    u_b = w2.astype(np.float64) * _TWO_M32
    normal = np.sqrt(-2.0 * np.log(u_a)) * np.cos(2.0 * np.pi * u_b)
    return u_fail, normal


def receive(nu_sent, u_fail, normal, held, p_fail, noise_var, policy: str, default_value: float):
    """What the receivers make of the values sent to them.

    ``nu_sent`` is the senders' nu broadcast to ``(..., n, m)`` (receiver row, sender column);
    ``u_fail``/``normal`` the draws of those links; ``held`` the last value received per link (policy hold).
    Returns ``(received, usable, held_next)``: ``usable`` is False where the policy drops the link.
    Noise is added to the value as it enters the channel, after a failure's substitution (seed eq. 20);
    a held value is reused as it was received, without fresh noise. ``p_fail`` and ``noise_var`` are
    scalars or arrays broadcastable to the links (e.g. ``(R, 1, 1)``: one value per run).
    """
    failed = u_fail < p_fail
    noise = np.sqrt(noise_var) * normal if np.any(np.asarray(noise_var) > 0.0) else 0.0
    clean = nu_sent + noise
    usable = np.ones(np.shape(failed), dtype=bool)
    if policy == "default":
        received = np.where(failed, default_value + noise, clean)
        return received, usable, held
    if policy == "hold":
        received = np.where(failed, held, clean)
        return received, usable, received
    if policy == "drop":
        return clean, ~failed, held
    raise ValueError(f"channel.policy = {policy!r}: must be one of default, hold, drop")
