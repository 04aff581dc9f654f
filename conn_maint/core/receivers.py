"""Receiver policies: what a robot makes of the nu values its radio delivered, compiled.

The radio reports, per neighbour in range, whether that neighbour's nu arrived and its value as
received (noise included). The receiver keeps a small state per link and decides the value it uses
and whether the link takes part in the nu exchange at all:

- ``paper``: a lost value is taken as upsilon* plus the link's channel noise (seed eqs. 17, 20);
- ``hold``: a lost value is replaced by the last value received on that link (upsilon* before any);
- ``drop``: a link whose value was lost is left out of the nu terms this step;
- ``lqe``: a per-link Kalman filter (the paper's proposed next step) on the received nu, with a
  random-walk or constant-velocity process model; it predicts through losses and filters noise.

Interface (one implementation per policy, the batch kernel and the robot node call the same ones):
``reset(rp, state)`` gives a link its initial state, ``receive(rp, state, arrived, value, noise,
noise_var) -> (value used, usable)`` updates the state in place. ``state`` is one link's row of
``STATE_WIDTH`` floats. Only links in range at a radio tick are passed; the others keep their
state.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import inline_jit, jit

PAPER, HOLD, DROP, LQE = 0, 1, 2, 3
POLICIES = {"paper": PAPER, "hold": HOLD, "drop": DROP, "lqe": LQE}
RANDOM_WALK, CONSTANT_VELOCITY = 0, 1
LQE_MODELS = {"random_walk": RANDOM_WALK, "constant_velocity": CONSTANT_VELOCITY}
STATE_WIDTH = 6  # the widest per-link state: lqe constant velocity (x, v, P11, P12, P22, started)
# Slots of the lqe state
_X, _V, _P11, _P12, _P22, _STARTED = 0, 1, 2, 3, 4, 5


class ReceiverParams(NamedTuple):
    policy: int
    default_value: float  # upsilon*
    lqe_model: int
    lqe_q: float  # process noise intensity [1/s] (random walk) or [1/s^3] (constant velocity)
    lqe_r: float  # measurement variance; nan: the channel's noise variance eta
    lqe_v0: float  # initial variance of the rate of nu (constant velocity) [1/s^2]
    tick: float  # [s] time between two radio ticks

    @classmethod
    def from_config(cls, cfg) -> ReceiverParams:
        rc = cfg.receiver
        r = float("nan") if rc.lqe_r == "auto" else float(rc.lqe_r)
        return cls(
            POLICIES[rc.policy],
            rc.default_value,
            LQE_MODELS[rc.lqe_model],
            rc.lqe_q,
            r,
            rc.lqe_v0,
            cfg.radio_tick,
        )


@jit
def reset(rp, state):
    """A link's state before anything was received on it."""
    state[:] = 0.0
    if rp.policy == HOLD:
        state[0] = rp.default_value


@jit
def reset_all(rp, states):
    """``reset`` every link of ``states (..., STATE_WIDTH)``."""
    flat = states.reshape(-1, STATE_WIDTH)
    for q in range(flat.shape[0]):
        reset(rp, flat[q])


@inline_jit
def receive(rp, states, i, j, arrived, value, noise, noise_var):
    """(value used, usable) of link (receiver i, sender j) at a radio tick; updates its state
    ``states[i, j]`` (indexed, not sliced, so that no array view is made per link)."""
    if rp.policy == PAPER:
        return _paper(rp, arrived, value, noise)
    if rp.policy == HOLD:
        return _hold(states, i, j, arrived, value)
    if rp.policy == DROP:
        return value, arrived
    return _lqe(rp, states[i, j], arrived, value, noise_var)


@jit
def receive_links(rp, states, senders, arrived, value, noise, noise_var, used, usable):
    """``receive`` on each of one robot's links (receiver row 0 of ``states``): neighbour
    ``senders[q]``, whether its nu ``arrived[q]``, its ``value[q]`` as received and the channel
    ``noise[q]`` of a lost one; the values used and whether usable into ``used`` and ``usable``
    (a robot node's inbox, in one call)."""
    for q in range(senders.shape[0]):
        used[q], usable[q] = receive(
            rp, states, 0, senders[q], arrived[q], value[q], noise[q], noise_var
        )


@inline_jit
def passes_clean(rp):
    """The policy returns an arrived value as it came, usable (``pass_clean``): all but lqe,
    which filters every value."""
    return rp.policy != LQE


@inline_jit
def pass_clean(rp, states, i, j, value):
    """``receive`` of an arrived value under a policy that ``passes_clean``: the value, its
    state updated as ``receive`` updates it."""
    if rp.policy == HOLD:
        states[i, j, 0] = value
    return value


@inline_jit
def _paper(rp, arrived, value, noise):
    if arrived:
        return value, True
    return rp.default_value + noise, True


@inline_jit
def _hold(states, i, j, arrived, value):
    if arrived:
        states[i, j, 0] = value
    return states[i, j, 0], True


@jit
def _lqe(rp, state, arrived, value, noise_var):
    """Kalman filter of one link's nu; usable once a first value has arrived."""
    r = noise_var if np.isnan(rp.lqe_r) else rp.lqe_r
    started = state[_STARTED] > 0.0
    if started:
        _lqe_predict(rp, state)
    if arrived:
        if started:
            _lqe_update(state, value, r)
        else:
            state[_X], state[_V], state[_P11], state[_P12] = value, 0.0, r, 0.0
            state[_P22] = rp.lqe_v0 if rp.lqe_model == CONSTANT_VELOCITY else 0.0
            state[_STARTED] = 1.0
    return state[_X], state[_STARTED] > 0.0


@jit
def _lqe_predict(rp, state):
    tau, q = rp.tick, rp.lqe_q
    if rp.lqe_model == RANDOM_WALK:
        state[_P11] += q * tau
        return
    # constant velocity, white-noise acceleration of intensity q: x <- x + tau v, P <- F P F' + Q
    p11, p12, p22 = state[_P11], state[_P12], state[_P22]
    state[_X] += tau * state[_V]
    state[_P11] = p11 + 2.0 * tau * p12 + tau * tau * p22 + q * tau**3 / 3.0
    state[_P12] = p12 + tau * p22 + q * tau * tau / 2.0
    state[_P22] = p22 + q * tau


@jit
def _lqe_update(state, y, r):
    """Measurement y = x + noise of variance r (H = [1, 0])."""
    p11, p12, p22 = state[_P11], state[_P12], state[_P22]
    s = p11 + r
    k1 = p11 / s if s > 0.0 else 1.0
    k2 = p12 / s if s > 0.0 else 0.0
    innovation = y - state[_X]
    state[_X] += k1 * innovation
    state[_V] += k2 * innovation
    state[_P11] = (1.0 - k1) * p11
    state[_P12] = (1.0 - k1) * p12
    state[_P22] = p22 - k2 * p12
