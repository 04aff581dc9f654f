"""The per-robot law, compiled: one robot's row against its neighbours, the one implementation.

Equations (docs/PARAMETERS.md has every symbol, its value and its source):

- weights   a_ij = exp(-|p_i - p_j|^2 / (2 sigma^2)) for 0 < |p_i - p_j| <= R, else 0
- estimator (Yang et al. with the PI consensus of Freeman, Yang & Lynch), forward Euler outside:
      nu_dot_i   = -k1 z1_i - k2 sum_j a~_ij (nu_i - nu'_j) - k3 (z2_i - 1) nu_i
      z_dot_i^a  = gamma (s_i^a - z_i^a) - K_P sum_j a_ij (z_i^a - z_j^a)
                   + K_I sum_j a_ij (w_i^a - w_j^a)
      w_dot_i^a  = -K_I sum_j a_ij (z_i^a - z_j^a),     s_i = (nu_i, nu_i^2)
      lambda2_i  = (k3 / k2) (1 - z2_i)
- connectivity u^c_i = -(kappa / sigma^2) g(lambda2_i) sum_j a~_ij (nu_i - nu'_j)^2 (p_i - p_j),
  with g = csch^2(lambda2_i - eps), capped at ``gain_cap`` (inf: the paper's law), |u^c| <=
  ``uc_max``
- formation (seed eqs. 15-16) u^f_i = g_f [-sum_{j in N_i} (e_i - e_j) + sum_j a_bar_ij (pbar_i -
  pbar_j)], e = p - pbar, a_bar_ij = kappa csch^2(lambda_hat_i - eps) (nu_i - nu'_j)^2 a~_ij /
  sigma^2, lambda_hat_i = max(lambda2_i, k eps)
- obstacles u^o_i = g_o sum_o (1 - d_io / r_s)^2 (p_i - o) / d_io for 0 < d_io < r_s
- u^d_i = sat(u^f_i + v_ref + u^o_i, u_max); filter u_f <- u_f + alpha (u^c - u_f) (alpha = 1:
  ideal)
- p_dot_i = u_f,i + u^d_i

nu'_j is the neighbour's nu as the receiver's policy made of what the radio delivered, and a~_ij is
a_ij where that value is usable (0 where the policy drops the link); z, w and positions travel
clean. Where nu' enters is the reading of the failure model (``receiver.estimator_input``, docs/
PARAMETERS.md): everywhere above (received); only in u^c and a_bar, the estimator on nu as sent
(clean); as received, and s_i takes the agent's own nu as corrupted (own: ``consensus_input``);
as clean, with no noise on nu but the noise added to the gradient, u^c = kappa g (d lambda2/dp_i
+ n_i) (gradient_noise: ``connectivity_control``). The readings' per-tick draws are in
``Row.draws``.

Neighbours are given as arrays of at least ``m`` rows (the first ``m`` are used), so the batch
kernel passes preallocated buffers and a robot node passes what its inbox held.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .jit import inline_jit, jit, owned

X_LIMIT = 300.0  # |x| beyond which csch^2(x) underflows to 0 anyway; clipping avoids sinh overflow

# Slots of the ``out`` vector that ``robot_law`` fills.
LAM, NU_DOT, Z1_DOT, Z2_DOT, W1_DOT, W2_DOT = 0, 1, 2, 3, 4, 5
UC_X, UC_Y, UF_X, UF_Y, UD_X, UD_Y, V_X, V_Y = 6, 7, 8, 9, 10, 11, 12, 13
OUT_LEN = 14


class LawParams(NamedTuple):
    """Every constant of the law, as floats (the compiled functions take it whole)."""

    k1: float
    k2: float
    k3: float
    gamma: float
    kp: float
    ki: float
    radio_range: float
    s2: float  # sigma^2 of the edge weights
    kappa: float
    epsilon: float
    gain_cap: float  # inf: no cap
    saturate_below: (
        float  # 1.0: hold the cap below the point where it is reached; 0.0: csch^2 as is
    )
    x_cap: float  # asinh(1 / sqrt(gain_cap)): where the capped gain starts
    uc_max: float  # inf: no cap on |u^c|
    bias_k: float
    u_max: float
    formation_gain: float
    vx: float
    vy: float
    sensing_radius: float
    obstacle_gain: float
    alpha: float  # low-pass coefficient 1 - exp(-b dt); 1.0 for ideal agents (no filter)
    dt: float
    clean_estimator: float  # 1.0: the estimator exchanges clean nu (the paper's block diagram)
    own_input: float  # 1.0: the PI consensus inputs take the agent's own nu as corrupted (eq. 17)
    gradient_noise: float  # 1.0: the noise is added to u^c's gradient, not to nu (Fig. 2)
    default_value: float  # upsilon*, what a lost nu becomes

    @classmethod
    def from_config(cls, cfg) -> LawParams:
        c, e = cfg.control, cfg.estimator
        alpha = lowpass_coefficient(c.lowpass_bandwidth, cfg.dt, c.lowpass_discretisation)
        alpha = alpha if c.lowpass else 1.0
        x_cap = math.asinh(1.0 / math.sqrt(c.gain_cap))
        return cls(
            e.k1,
            e.k2,
            e.k3,
            e.gamma,
            e.kp,
            e.ki,
            cfg.radio.range,
            cfg.sigma2,
            c.kappa,
            c.epsilon,
            c.gain_cap,
            1.0 if c.below_epsilon == "saturate" else 0.0,
            x_cap,
            c.uc_max,
            c.bias_k,
            c.u_max,
            cfg.formation.gain,
            cfg.migration.vx,
            cfg.migration.vy,
            cfg.obstacles.sensing_radius,
            cfg.obstacles.gain,
            alpha,
            cfg.dt,
            1.0 if cfg.receiver.estimator_input in ("clean", "gradient_noise") else 0.0,
            1.0 if cfg.receiver.estimator_input == "own" else 0.0,
            1.0 if cfg.receiver.estimator_input == "gradient_noise" else 0.0,
            cfg.receiver.default_value,
        )

    @property
    def speed_bound(self) -> float:
        """No robot moves faster than this (|u^c| <= uc_max, so its filtered value, and |u^d| <=
        u_max)."""
        return self.uc_max + self.u_max


def lowpass_coefficient(bandwidth: float, dt: float, method: str = "zoh") -> float:
    """The step of H(s) = b/(s+b) as u_f <- u_f + alpha (u - u_f): alpha = 1 - e^(-b dt), the exact
    zero-order-hold discretisation ("zoh"), or b dt, forward Euler ("euler")."""
    return bandwidth * dt if method == "euler" else 1.0 - math.exp(-bandwidth * dt)


@inline_jit
def edge_weight(d2, radio_range, s2):
    """a_ij from the squared distance: exp(-d2 / (2 sigma^2)) within range, 0 outside and at d =
    0."""
    if d2 > 0.0 and d2 <= radio_range * radio_range:
        return math.exp(-d2 / (2.0 * s2))
    return 0.0


EXP_FORM = 0.5  # |x| from which csch2 takes one exp instead of sinh (about 3x dearer here)


@inline_jit
def csch2(x):
    """csch^2(x) = 1 / sinh^2(x), infinite at 0. From |x| = EXP_FORM on, 4 t / (1 - t)^2 with t =
    e^(-2|x|) <= 1/e, so 1 - t loses no digits: within a few ulps of 1 / sinh^2 (the plain-Python
    reference's), at a third of its cost."""
    x = min(abs(x), X_LIMIT)
    if x >= EXP_FORM:
        t = math.exp(-2.0 * x)
        return 4.0 * t / ((1.0 - t) * (1.0 - t))
    s = math.sinh(x)
    return 1.0 / (s * s)


@inline_jit
def lambda2_estimate(prm, z2):
    """lambda2_i = (k3 / k2)(1 - z2_i), robot i's estimate of lambda2."""
    return (prm.k3 / prm.k2) * (1.0 - z2)


@inline_jit
def connectivity_gain(prm, lam):
    """csch^2(lambda2_i - eps), capped at gain_cap. Below eps csch^2 is even, so the gain weakens
    as the estimate falls further (the paper's law); ``saturate_below`` holds the cap there
    instead."""
    x = lam - prm.epsilon
    if prm.saturate_below > 0.0 and x <= prm.x_cap:
        return prm.gain_cap
    return min(csch2(x), prm.gain_cap)


@inline_jit
def bias_gain(prm, lam):
    """csch^2(lambda_hat_i - eps) with lambda_hat_i = max(lambda2_i, k eps): bounded whatever
    lambda2_i."""
    return csch2(max(lam, prm.bias_k * prm.epsilon) - prm.epsilon)


@inline_jit
def gains(prm, lam):
    """(connectivity_gain, bias_gain) of an estimate; one csch^2 serves both while lambda2_i >= k
    eps, where their arguments are the same."""
    if lam >= prm.bias_k * prm.epsilon and not (
        prm.saturate_below > 0.0 and lam - prm.epsilon <= prm.x_cap
    ):
        g = csch2(lam - prm.epsilon)
        return min(g, prm.gain_cap), g
    return connectivity_gain(prm, lam), bias_gain(prm, lam)


@inline_jit
def saturate(x, y, limit):
    """(x, y) scaled down to norm <= limit, direction kept."""
    norm = math.sqrt(x * x + y * y)
    if norm > limit:
        s = limit / norm
        return x * s, y * s
    return x, y


@jit
def obstacle_repulsion(prm, px, py, obst, cand, i, count):
    """sum over the obstacles obst[cand[i, :count]] of g_o (1 - d/r_s)^2 (p - o)/d for 0 < d <
    r_s."""
    ux = 0.0
    uy = 0.0
    radius = prm.sensing_radius
    # candidates clearly out of range skip the square root; the test on d itself decides
    beyond = radius * radius * (1.0 + 1e-12)
    for q in range(count):
        o = cand[i, q]
        dx = px - obst[o, 0]
        dy = py - obst[o, 1]
        d2 = dx * dx + dy * dy
        if d2 >= beyond:
            continue
        d = math.sqrt(d2)
        if 0.0 < d < radius:
            m = prm.obstacle_gain * (1.0 - d / radius) ** 2 / d
            ux += m * dx
            uy += m * dy
    return ux, uy


@inline_jit
def neighbour_weight(prm, px, py, qx, qy):
    """a_ij between a robot at (px, py) and a neighbour at (qx, qy)."""
    dx = px - qx
    dy = py - qy
    return edge_weight(dx * dx + dy * dy, prm.radio_range, prm.s2)


@jit
def sense_obstacles(px, py, obst, radius, cand, i):
    """Indices (ascending, into ``cand[i]``) of the obstacles ``obst (K, 2)`` closer than
    ``radius`` to (px, py); returns how many."""
    count = 0
    r2 = radius * radius
    for o in range(obst.shape[0]):
        dx = px - obst[o, 0]
        dy = py - obst[o, 1]
        if dx * dx + dy * dy < r2:
            cand[i, count] = o
            count += 1
    return count


@inline_jit
def _neighbour_sums(prm, i, own, nb, src, g_bias):
    """Robot i's sums over its neighbours in range: the Laplacian terms of nu, z and w, the
    connectivity pull sum a nu'-weighted (p_i - p_j), the formation error sum (e_i - e_j) and the
    bias sum a_bar (pbar_i - pbar_j) (``robot_law``)."""
    px, py = own.p[i, 0], own.p[i, 1]
    nu_i, z1, z2 = own.nu[i], own.z[i, 0], own.z[i, 1]
    lap_nu = lap_z1 = lap_z2 = lap_w1 = lap_w2 = 0.0
    pull_x = pull_y = cons_x = cons_y = bias_x = bias_y = 0.0
    for q in range(nb.count[i]):
        a = nb.a[i, q]
        if a == 0.0:
            continue  # out of range (the neighbour list was made at the last radio tick)
        j = nb.src[i, q]
        o = nb.sender[i, q]
        a_nu = a if nb.usable[i, q] else 0.0
        dnu = nu_i - nb.nu[i, q]
        if prm.clean_estimator > 0.0:  # the estimator on clean values, every link in range
            lap_nu += a * (nu_i - src.nu[j])
        else:
            lap_nu += a_nu * dnu
        lap_z1 += a * (z1 - src.z[j, 0])
        lap_z2 += a * (z2 - src.z[j, 1])
        lap_w1 += a * (own.w[i, 0] - src.w[j, 0])
        lap_w2 += a * (own.w[i, 1] - src.w[j, 1])
        dx = px - src.p[j, 0]
        dy = py - src.p[j, 1]
        wgt = a_nu * dnu * dnu
        pull_x += wgt * dx
        pull_y += wgt * dy
        bx = own.off[i, 0] - src.off[o, 0]
        by = own.off[i, 1] - src.off[o, 1]
        cons_x += dx - bx
        cons_y += dy - by
        abar = prm.kappa * g_bias * wgt / prm.s2
        bias_x += abar * bx
        bias_y += abar * by
    return (lap_nu, lap_z1, lap_z2, lap_w1, lap_w2, pull_x, pull_y, cons_x, cons_y, bias_x, bias_y)


@inline_jit
def robot_law(prm, i, own, nb, src, sensed, out):
    """Rates and commands of robot i: fills ``out[i]`` (slots LAM .. V_Y, OUT_LEN of them).

    ``own`` (``Row``): the rows being advanced, row i is robot i's: p, z, w, uf (filter state),
    off (formation target) ``(., 2)``, nu ``(.,)``. ``nb`` (``Neighbours``), slots q < nb.count[i]:
    neighbour q's values are row nb.src[i, q] of ``src`` (``Sources``: p, z, w ``(., 2)`` and clean
    nu ``(.,)``, as held since the radio delivered them) and its formation target row
    nb.sender[i, q] of src.off; its weight is nb.a[i, q] (``neighbour_weight``), its nu as the
    receiver's policy made it nb.nu[i, q], usable nb.usable[i, q]. ``sensed`` (``Sensed``):
    obst[cand[i, :count[i]]], any superset of the obstacles within the sensing radius in
    ascending order (the others add exact zeros). Rows are indexed rather than sliced, so no array
    view is made per call: the batch kernel passes a whole run, a robot node its own row as row 0
    and its inbox as the source rows. Grouped in named tuples so that no two arrays of the same
    shape can swap places unnoticed.
    """
    p, uf = own.p, own.uf
    px, py = p[i, 0], p[i, 1]
    nu_i, z1, z2 = own.nu[i], own.z[i, 0], own.z[i, 1]
    lam = lambda2_estimate(prm, z2)
    g_conn, g_bias = gains(prm, lam)
    sums = _neighbour_sums(prm, i, own, nb, src, g_bias)
    lap_nu, lap_z1, lap_z2, lap_w1, lap_w2 = sums[:5]
    pull_x, pull_y, cons_x, cons_y, bias_x, bias_y = sums[5:]
    uc_x, uc_y = connectivity_control(prm, own, i, g_conn, pull_x, pull_y)
    ob_x, ob_y = obstacle_repulsion(prm, px, py, sensed.obst, sensed.cand, i, sensed.count[i])
    ud_x = prm.formation_gain * (bias_x - cons_x) + prm.vx + ob_x
    ud_y = prm.formation_gain * (bias_y - cons_y) + prm.vy + ob_y
    ud_x, ud_y = saturate(ud_x, ud_y, prm.u_max)
    if prm.alpha < 1.0:
        uf_x = uf[i, 0] + prm.alpha * (uc_x - uf[i, 0])
        uf_y = uf[i, 1] + prm.alpha * (uc_y - uf[i, 1])
    else:
        uf_x, uf_y = uc_x, uc_y
    out[i, LAM] = lam
    out[i, NU_DOT] = -prm.k1 * z1 - prm.k2 * lap_nu - prm.k3 * (z2 - 1.0) * nu_i
    s1 = consensus_input(prm, own, i)
    out[i, Z1_DOT] = prm.gamma * (s1 - z1) - prm.kp * lap_z1 + prm.ki * lap_w1
    out[i, Z2_DOT] = prm.gamma * (s1 * s1 - z2) - prm.kp * lap_z2 + prm.ki * lap_w2
    out[i, W1_DOT] = -prm.ki * lap_z1
    out[i, W2_DOT] = -prm.ki * lap_z2
    out[i, UC_X] = uc_x
    out[i, UC_Y] = uc_y
    out[i, UF_X] = uf_x
    out[i, UF_Y] = uf_y
    out[i, UD_X] = ud_x
    out[i, UD_Y] = ud_y
    out[i, V_X] = uf_x + ud_x
    out[i, V_Y] = uf_y + ud_y


@inline_jit
def euler_step(i, p, nu, z, w, uf, out, dt):
    """Row i's own state after one forward-Euler step of dt with the rates in ``out[i]``."""
    p[i, 0] += dt * out[i, V_X]
    p[i, 1] += dt * out[i, V_Y]
    nu[i] += dt * out[i, NU_DOT]
    z[i, 0] += dt * out[i, Z1_DOT]
    z[i, 1] += dt * out[i, Z2_DOT]
    w[i, 0] += dt * out[i, W1_DOT]
    w[i, 1] += dt * out[i, W2_DOT]
    uf[i, 0] = out[i, UF_X]
    uf[i, 1] = out[i, UF_Y]


def initial_state(cfg, nu0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(nu, z, w) at t = 0 for ``nu0 (..., N)``; integral states start at zero.

    ``estimator.init = own``: each z_i starts at its own input (nu_i, nu_i^2), so each robot's
    first estimate is (k3/k2)(1 - nu_i^2). ``common``: every robot starts at the same z = (0, z2_0)
    with z2_0 = 1 - k2 lambda_init / k3, so every estimate starts at ``estimator.lambda_init`` (the
    paper's trace starts with one estimate, about 10.17).
    """
    e = cfg.estimator
    nu = np.array(nu0, dtype=float)
    z = np.stack([nu, nu * nu], axis=-1)
    if e.init == "common":
        z[..., 0] = 0.0
        z[..., 1] = 1.0 - e.k2 * e.lambda_init / e.k3
    return nu, z, np.zeros_like(z)


@jit
def _fill_weights(prm, p, i, src_p, sender, nbrs, nb_a):
    for q in range(nbrs[i]):
        j = sender[i, q]
        nb_a[i, q] = neighbour_weight(prm, p[i, 0], p[i, 1], src_p[j, 0], src_p[j, 1])


class Row(NamedTuple):
    """Own state, one row per robot advanced: shapes (1, ...) in a robot node (what it holds),
    (N, ...) for a whole team in the batch kernel."""

    p: np.ndarray  # (1, 2)
    nu: np.ndarray  # (1,)
    z: np.ndarray  # (1, 2)
    w: np.ndarray  # (1, 2)
    uf: np.ndarray  # (1, 2)
    off: np.ndarray  # (1, 2)
    draws: np.ndarray  # (1, DRAWS): this tick's draws of the readings own and gradient_noise


# Columns of Row.draws: reading own, the robot's own nu lost (1.0) and its packet's noise;
# reading gradient_noise, the noise on its gradient d lambda2 / dp_i (x, y).
OWN_LOST, OWN_NOISE, GRAD_X, GRAD_Y = range(4)
DRAWS = 4


@inline_jit
def consensus_input(prm, own, i):
    """s_i^1 of the PI consensus: nu_i, or (reading own) nu_i as the failure model corrupts it,
    upsilon* where lost, plus its packet's noise."""
    nu_i = own.nu[i]
    if prm.own_input > 0.0:
        lost = own.draws[i, OWN_LOST] > 0.0
        return (prm.default_value if lost else nu_i) + own.draws[i, OWN_NOISE]
    return nu_i


@inline_jit
def connectivity_control(prm, own, i, g_conn, pull_x, pull_y):
    """u^c_i = kappa g (d lambda2 / dp_i), the gradient -(1/sigma^2) sum a~ (nu_i - nu'_j)^2
    (p_i - p_j), plus (reading gradient_noise) its noise; |u^c| capped at uc_max."""
    k_uc = -(prm.kappa / prm.s2) * g_conn
    ux, uy = k_uc * pull_x, k_uc * pull_y
    if prm.gradient_noise > 0.0:
        ux += prm.kappa * g_conn * own.draws[i, GRAD_X]
        uy += prm.kappa * g_conn * own.draws[i, GRAD_Y]
    return saturate(ux, uy, prm.uc_max)


class Neighbours(NamedTuple):
    """Row i's neighbour slots q < count[i] (``robot_law``)."""

    count: np.ndarray  # (n,) int64
    sender: np.ndarray  # (n, m) int64: the neighbour's robot index (its formation target row)
    src: np.ndarray  # (n, m) int64: its row in the ``Sources``
    a: np.ndarray  # (n, m) weights
    nu: np.ndarray  # (n, m) nu' as the receiver policy made it
    usable: np.ndarray  # (n, m) bool


class Sources(NamedTuple):
    """Rows the neighbours' values are read from (``Neighbours.src``, formation targets by
    ``Neighbours.sender``)."""

    p: np.ndarray  # (s, 2)
    z: np.ndarray  # (s, 2)
    w: np.ndarray  # (s, 2)
    nu: np.ndarray  # (s,) clean nu
    off: np.ndarray  # (N, 2) formation targets


class Sensed(NamedTuple):
    """Obstacle candidates per row: obst[cand[i, :count[i]]]."""

    obst: np.ndarray  # (k, 2)
    cand: np.ndarray  # (n, k) int64
    count: np.ndarray  # (n,) int64


class Inbox(NamedTuple):
    """What a robot holds of its m neighbours: as the radio delivered them, nu as its policy made
    it."""

    p: np.ndarray  # (m, 2) positions
    z: np.ndarray  # (m, 2)
    w: np.ndarray  # (m, 2)
    off: np.ndarray  # (m, 2) formation targets
    nu_sent: np.ndarray  # (m,) nu as sent (the paper's block diagram gives the estimator these)
    nu: np.ndarray  # (m,) nu' as used
    usable: np.ndarray  # (m,) bool


@jit
def _row_substeps(prm, substeps, own, nb, src, sensed, out, first, path):
    """``substeps`` steps of robot 0 between two radio ticks (its neighbours held): the law's
    output of the first step into ``first``, the position after each step into ``path``; 0 steps:
    the law once, nothing integrated (the final step)."""
    for s in range(max(substeps, 1)):
        _fill_weights(prm, own.p, 0, src.p, nb.sender, nb.count, nb.a)
        robot_law(prm, 0, own, nb, src, sensed, out)
        if s == 0:
            for c in range(OUT_LEN):  # element by element: a slice copy needs numba's allocator
                first[c] = out[0, c]
        if substeps == 0:
            return
        euler_step(0, own.p, own.nu, own.z, own.w, own.uf, out, prm.dt)
        path[s, 0] = own.p[0, 0]
        path[s, 1] = own.p[0, 1]


def row_tick(
    prm: LawParams, row: Row, inbox: Inbox, obstacles: np.ndarray, substeps: int
) -> tuple[np.ndarray, np.ndarray]:
    """A robot node's radio tick: ``substeps`` forward-Euler steps of its own state (``row``,
    updated in place) with its inbox held, as the batch kernel steps it between ticks. Returns (the
    law's ``out`` vector at the tick (OUT_LEN,), the positions after each step (substeps, 2)); with
    0 steps the law is evaluated once and nothing moves (the final step)."""
    m = len(inbox.nu)
    width = max(m, 1)
    k = len(obstacles)
    first, path = np.zeros(OUT_LEN), np.zeros((substeps, 2))
    slots = np.arange(width, dtype=np.int64)[None]  # neighbour q is inbox row q
    # inputs as owned arrays: one compiled signature whatever message views they came from
    nb = Neighbours(
        count=np.array([m], np.int64),
        sender=slots,
        src=slots,
        a=np.zeros((1, width)),
        nu=owned(inbox.nu, np.float64).reshape(1, -1),
        usable=owned(inbox.usable, np.bool_).reshape(1, -1),
    )
    src = Sources(
        p=owned(inbox.p, np.float64),
        z=owned(inbox.z, np.float64),
        w=owned(inbox.w, np.float64),
        nu=owned(inbox.nu_sent, np.float64),
        off=owned(inbox.off, np.float64),
    )
    sensed = Sensed(
        obst=owned(obstacles, np.float64).reshape(k, 2),
        cand=np.arange(max(k, 1), dtype=np.int64)[None],
        count=np.array([k], np.int64),
    )
    _row_substeps(prm, substeps, row, nb, src, sensed, np.zeros((1, OUT_LEN)), first, path)
    return first, path


def row_law(prm: LawParams, row: Row, inbox: Inbox, obstacles: np.ndarray) -> np.ndarray:
    """``robot_law`` for one robot at one instant (tests, analysis): its weights from its own
    position and its neighbours', every obstacle a candidate. Returns its ``out`` (OUT_LEN,)."""
    state = Row(*(np.array(x, dtype=float) for x in row))
    return row_tick(prm, state, inbox, obstacles, 0)[0]


def team_law(prm: LawParams, p, nu, z, w, uf, off, nu_recv=None, usable=None, obstacles=None):
    """``robot_law`` for every robot of a team at one instant, each with the neighbours in range at
    these positions (analysis and tests): ``nu_recv``/``usable`` ``(N, N)`` (receiver, sender),
    clean nu and every link usable by default. Returns ``out (N, OUT_LEN)``."""
    n = len(nu)
    p, z, w, uf, off = (np.ascontiguousarray(x, dtype=float) for x in (p, z, w, uf, off))
    nu = np.ascontiguousarray(nu, dtype=float)
    recv = np.broadcast_to(nu[None, :], (n, n)) if nu_recv is None else np.asarray(nu_recv)
    use = np.ones((n, n), bool) if usable is None else np.asarray(usable, bool)
    sender = np.zeros((n, n), np.int64)
    nbrs = np.zeros(n, np.int64)
    nb_nu = np.zeros((n, n))
    nb_use = np.zeros((n, n), np.bool_)
    for i in range(n):
        js = [j for j in range(n) if j != i and neighbour_weight(prm, *p[i], *p[j]) > 0.0]
        nbrs[i] = len(js)
        sender[i, : len(js)] = js
        nb_nu[i, : len(js)] = recv[i, js]
        nb_use[i, : len(js)] = use[i, js]
    nb_a = np.zeros((n, n))
    for i in range(n):
        _fill_weights(prm, p, i, p, sender, nbrs, nb_a)
    obst = np.zeros((0, 2)) if obstacles is None else np.ascontiguousarray(obstacles, dtype=float)
    cand = np.broadcast_to(np.arange(max(len(obst), 1), dtype=np.int64), (n, max(len(obst), 1)))
    out = np.zeros((n, OUT_LEN))
    own = Row(p=p, nu=nu, z=z, w=w, uf=uf, off=off, draws=np.zeros((n, DRAWS)))
    nb = Neighbours(count=nbrs, sender=sender, src=sender, a=nb_a, nu=nb_nu, usable=nb_use)
    src = Sources(p=p, z=z, w=w, nu=nu, off=off)
    counts = np.full(n, len(obst), np.int64)
    sensed = Sensed(obst=obst, cand=np.ascontiguousarray(cand), count=counts)
    for i in range(n):
        robot_law(prm, i, own, nb, src, sensed, out)
    return out
