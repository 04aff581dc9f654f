"""Slow, obviously-correct reference: one run, plain Python loops over robots and neighbours.

Written from the equations (docs/PARAMETERS.md) with ``math`` on floats, independently of the
compiled ``core`` functions; it shares only the scenario generator and the configuration. Its
Philox is a scalar implementation on Python ints, each receiver policy is written out here again,
and lambda2 is numpy's eigvalsh of the whole Laplacian at every step. Tests hold the batch
simulator to this to 1e-12. It is deliberately naive: one long function, read top to bottom.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import metrics, scenario

_MASK = 0xFFFFFFFF


def philox4x32_scalar(ctr, key, rounds=10):
    c0, c1, c2, c3 = ctr
    k0, k1 = key
    for r in range(rounds):
        if r:
            k0 = (k0 + 0x9E3779B9) & _MASK
            k1 = (k1 + 0xBB67AE85) & _MASK
        p0 = 0xD2511F53 * c0
        p1 = 0xCD9E8D57 * c2
        c0, c1, c2, c3 = ((p1 >> 32) ^ c1 ^ k0, p1 & _MASK, (p0 >> 32) ^ c3 ^ k1, p0 & _MASK)
    return c0, c1, c2, c3


def channel_key(seed):
    w = np.random.SeedSequence([int(seed), 0x636F6E6E]).generate_state(2, dtype=np.uint32)
    return int(w[0]), int(w[1])


def draw(key, step, sender, receiver):
    w0, w1, w2, _ = philox4x32_scalar((step & _MASK, step >> 32, sender, receiver), key)
    u = w0 * 2.0**-32
    ua = (w1 + 0.5) * 2.0**-32
    ub = w2 * 2.0**-32
    return u, math.sqrt(-2.0 * math.log(ua)) * math.cos(2.0 * math.pi * ub)


def draw_aux(key, step, sender, receiver, stream=0):
    """The fourth word's uniform (and the first's) of a block, for the delay and burst models."""
    w0, _, _, w3 = philox4x32_scalar((step & _MASK, stream, sender, receiver), key)
    return w0 * 2.0**-32, w3 * 2.0**-32


def _gradient_noise(key, step, i, sd):
    """Two normals of deviation sd from the block (step, 2, i, sender scope): Box-Muller."""
    if sd <= 0.0:
        return 0.0, 0.0
    w0, w1, _, _ = philox4x32_scalar((step & _MASK, 2, i, 0xFFFFFFFF), key)
    r = sd * math.sqrt(-2.0 * math.log((w0 + 0.5) * 2.0**-32))
    angle = 2.0 * math.pi * (w1 * 2.0**-32)
    return r * math.cos(angle), r * math.sin(angle)


def _delay(key, sent, j, rx, ch):
    if ch.delay_mode == "fixed":
        return ch.delay
    return min(int(draw_aux(key, sent, j, rx)[1] * (ch.delay + 1)), ch.delay)


def _newest(key, k, j, rx, ch, period):
    """The send step of the newest packet of j that has reached the receiver by step k (a tick),
    or None; delays count radio ticks of ``period`` steps."""
    for age in range(ch.delay + 1):
        sent = k - age * period
        if sent < 0:
            return None
        if _delay(key, sent, j, rx, ch) <= age:
            return sent
    return None


def _burst_step(key, k, n, ch, bad):
    """Gilbert-Elliott: stationary start, then good -> bad with p_fail L^-1 / (1 - p_fail) and
    bad -> good with L^-1 (L: the mean burst length), one chain per link or per sender."""
    leave = 1.0 / ch.burst_length
    enter = 1.0 if ch.p_fail >= 1 else ch.p_fail * leave / (1.0 - ch.p_fail)
    for i in range(n if ch.scope == "link" else 1):
        rx = i if ch.scope == "link" else 0xFFFFFFFF
        for j in range(n):
            u0, u3 = draw_aux(key, k, j, rx, stream=1)
            if k == 0:
                bad[i][j] = u0 < ch.p_fail
            elif bad[i][j]:
                bad[i][j] = not u3 < leave
            else:
                bad[i][j] = u3 < enter


def _lost(ch, u, d2, R, bad, i, j):
    if ch.loss == "burst":
        return bad[i][j] if ch.scope == "link" else bad[0][j]
    if ch.loss == "distance":
        x = (math.sqrt(d2) / R - ch.loss_mid) / ch.loss_width
        return u < ch.p_fail + (1.0 - ch.p_fail) / (1.0 + math.exp(-x))
    return u < ch.p_fail


def _csch2(x):
    x = max(-300.0, min(300.0, x))
    s = math.sinh(x)
    return math.inf if s == 0.0 else 1.0 / (s * s)


def _cap(v, limit):
    n = math.hypot(v[0], v[1])
    return [v[0] * limit / n, v[1] * limit / n] if n > limit else list(v)


def _weight(pi, pj, R, s2):
    d2 = (pi[0] - pj[0]) ** 2 + (pi[1] - pj[1]) ** 2
    return math.exp(-d2 / (2 * s2)) if 0.0 < d2 <= R * R else 0.0


def _lambda2(pos, R, s2):
    n = len(pos)
    lap = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j:
                lap[i, j] = -_weight(pos[i], pos[j], R, s2)
        lap[i, i] = -lap[i].sum()
    return float(np.linalg.eigvalsh(lap)[1])


class _Link:
    """A receiver's memory of one sender, for the policies that keep one."""

    def __init__(self, default_value):
        self.held = default_value  # hold
        self.started = False  # lqe
        self.x = self.v = self.p11 = self.p12 = self.p22 = 0.0


def _receive(rc, link, arrived, value, noise, eta, tick):
    """(value used, usable) of one link under the receiver policy ``rc.policy``."""
    if rc.policy == "paper":
        return (value if arrived else rc.default_value + noise), True
    if rc.policy == "hold":
        if arrived:
            link.held = value
        return link.held, True
    if rc.policy == "drop":
        return value, arrived
    # lqe: Kalman filter of the neighbour's nu, predicted every tick, updated on arrival
    r = (
        eta
        if rc.lqe_r == "auto" or (isinstance(rc.lqe_r, float) and math.isnan(rc.lqe_r))
        else rc.lqe_r
    )
    cv = rc.lqe_model == "constant_velocity"
    q = rc.lqe_q
    if link.started:
        if cv:
            p11, p12, p22 = link.p11, link.p12, link.p22
            link.x = link.x + tick * link.v
            link.p11 = p11 + 2 * tick * p12 + tick * tick * p22 + q * tick**3 / 3
            link.p12 = p12 + tick * p22 + q * tick * tick / 2
            link.p22 = p22 + q * tick
        else:
            link.p11 = link.p11 + q * tick
    if arrived:
        if not link.started:
            link.started = True
            link.x, link.v, link.p11, link.p12 = value, 0.0, r, 0.0
            link.p22 = rc.lqe_v0 if cv else 0.0
        else:
            s = link.p11 + r
            g1 = link.p11 / s if s > 0 else 1.0
            g2 = link.p12 / s if s > 0 else 0.0
            e = value - link.x
            p11, p12, p22 = link.p11, link.p12, link.p22
            link.x += g1 * e
            link.v += g2 * e
            link.p11 = (1 - g1) * p11
            link.p12 = (1 - g1) * p12
            link.p22 = p22 - g2 * p12
    return link.x, link.started


def simulate(cfg, seed):
    """One run; returns (metrics dict, per-step trace dict of numpy arrays)."""
    sc = scenario.generate(cfg, seed)
    n, dt, steps = cfg.robots, cfg.dt, cfg.steps
    R, s2 = cfg.radio.range, cfg.sigma2
    e, c, ch, rc, ob = cfg.estimator, cfg.control, cfg.channel, cfg.receiver, cfg.obstacles
    period = max(1, round(cfg.radio.period / dt)) if cfg.radio.period > 0 else 1
    tick = period * dt
    if not c.lowpass:
        alpha = 1.0
    elif c.lowpass_discretisation == "euler":
        alpha = c.lowpass_bandwidth * dt
    else:
        alpha = 1.0 - math.exp(-c.lowpass_bandwidth * dt)
    key = channel_key(seed)
    pos = [list(map(float, p)) for p in sc.positions]
    off = [list(map(float, o)) for o in sc.offsets]
    obst = [list(map(float, o)) for o in sc.obstacles]
    nu = [float(v) for v in sc.nu0]
    if e.init == "common":
        z = [[0.0, 1.0 - e.k2 * e.lambda_init / e.k3] for _ in nu]
    else:
        z = [[v, v * v] for v in nu]
    w = [[0.0, 0.0] for _ in range(n)]
    uf = [[0.0, 0.0] for _ in range(n)]
    links = [[_Link(rc.default_value) for _ in range(n)] for _ in range(n)]
    # per receiver: (sender, p_j, nu'_j, usable, z_j, w_j) as held
    inbox = [[] for _ in range(n)]
    sent_log = {}  # step of a tick -> what every robot sent then (nu, z1, z2, w1, w2, x, y)
    last = [[-1] * n for _ in range(n)]  # send step of the packet last delivered per link
    kept = [[None] * n for _ in range(n)]  # that packet
    bad = [[False] * n for _ in range(n)]  # burst state per link (row 0: per sender)
    x_cap = math.asinh(1.0 / math.sqrt(c.gain_cap))
    tr = dict(positions=[], lambda2=[], estimates=[], u_c=[], u_c_filtered=[])
    diverged_at = None

    for k in range(steps):
        if k % period == 0:  # radio tick: who hears whom, what arrives, what the receiver uses
            sent_log[k] = [(nu[j], *z[j], *w[j], *pos[j]) for j in range(n)]
            for old in [t for t in sent_log if t < k - ch.delay * period]:
                del sent_log[old]
            if ch.loss == "burst":
                _burst_step(key, k, n, ch, bad)
            for i in range(n):
                inbox[i] = []
                rx = i if ch.scope == "link" else 0xFFFFFFFF
                for j in range(n):
                    if j == i or _weight(pos[i], pos[j], R, s2) == 0.0:
                        continue
                    newest = _newest(key, k, j, rx, ch, period)
                    if newest is None:
                        continue
                    fresh = newest > last[i][j]
                    if fresh:
                        last[i][j] = newest
                        kept[i][j] = sent_log[newest][j]
                    packet = kept[i][j]
                    u, g = draw(key, last[i][j], j, rx)
                    noise = math.sqrt(ch.noise_var) * g if ch.noise_var > 0 else 0.0
                    if rc.estimator_input == "gradient_noise":  # its noise is the gradient's
                        noise = 0.0
                    value = packet[0] + noise
                    d2 = (pos[i][0] - pos[j][0]) ** 2 + (pos[i][1] - pos[j][1]) ** 2
                    lost = _lost(ch, u, d2, R, bad, i, j)
                    used, usable = _receive(
                        rc, links[i][j], fresh and not lost, value, noise, ch.noise_var, tick
                    )
                    z_j, w_j, p_j = list(packet[1:3]), list(packet[3:5]), list(packet[5:7])
                    inbox[i].append((j, p_j, used, usable, z_j, w_j, packet[0]))
        new = []
        for i in range(n):
            lam = (e.k3 / e.k2) * (1.0 - z[i][1])
            lap_nu = 0.0
            lap_z = [0.0, 0.0]
            lap_w = [0.0, 0.0]
            pull = [0.0, 0.0]
            uform = [0.0, 0.0]
            lam_hat = max(lam, c.bias_k * c.epsilon)
            gbias = _csch2(lam_hat - c.epsilon)
            for j, pj, nu_j, usable, zj, wj, nu_clean in inbox[i]:
                a = _weight(pos[i], pj, R, s2)
                if a == 0.0:
                    continue
                dx, dy = pos[i][0] - pj[0], pos[i][1] - pj[1]
                a_nu = a if usable else 0.0
                dnu = nu[i] - nu_j
                if rc.estimator_input in ("clean", "gradient_noise"):  # only f gets nu'
                    lap_nu += a * (nu[i] - nu_clean)
                else:
                    lap_nu += a_nu * dnu
                for q in range(2):
                    lap_z[q] += a * (z[i][q] - zj[q])
                    lap_w[q] += a * (w[i][q] - wj[q])
                pull[0] += a_nu * dnu * dnu * dx
                pull[1] += a_nu * dnu * dnu * dy
                abar = c.kappa * gbias * dnu * dnu * a_nu / s2
                # u^d = -L* p + b, b_i = sum (1 + abar)(pbar_i - pbar_j): seed eqs. 15-16 as
                # written
                bx, by = off[i][0] - off[j][0], off[i][1] - off[j][1]
                uform[0] += cfg.formation.gain * (-dx + (1.0 + abar) * bx)
                uform[1] += cfg.formation.gain * (-dy + (1.0 + abar) * by)
            xg = lam - c.epsilon
            gain = min(_csch2(xg), c.gain_cap)
            if c.below_epsilon == "saturate" and xg <= x_cap:
                gain = c.gain_cap
            uc = [-(c.kappa / s2) * gain * pull[0], -(c.kappa / s2) * gain * pull[1]]
            if rc.estimator_input == "gradient_noise":  # Fig. 2: noise on d lambda2 / dp_i
                nx, ny = _gradient_noise(key, k - k % period, i, math.sqrt(ch.noise_var))
                uc = [uc[0] + c.kappa * gain * nx, uc[1] + c.kappa * gain * ny]
            uc = _cap(uc, c.uc_max)
            uobs = [0.0, 0.0]
            for o in obst:
                dx, dy = pos[i][0] - o[0], pos[i][1] - o[1]
                dist = math.hypot(dx, dy)
                if 0.0 < dist < ob.sensing_radius:
                    m = ob.gain * (1.0 - dist / ob.sensing_radius) ** 2 / dist
                    uobs[0] += m * dx
                    uobs[1] += m * dy
            ud = _cap(
                [uform[0] + cfg.migration.vx + uobs[0], uform[1] + cfg.migration.vy + uobs[1]],
                c.u_max,
            )
            ufn = [uf[i][q] + alpha * (uc[q] - uf[i][q]) for q in range(2)] if alpha < 1.0 else uc
            nu_dot = -e.k1 * z[i][0] - e.k2 * lap_nu - e.k3 * (z[i][1] - 1.0) * nu[i]
            s1 = nu[i]
            if rc.estimator_input == "own":  # eq. 17's nu^{i'}, the draws its packet got
                u, g = draw(key, k - k % period, i, 0xFFFFFFFF)
                s1 = (rc.default_value if u < ch.p_fail else nu[i]) + (
                    math.sqrt(ch.noise_var) * g if ch.noise_var > 0 else 0.0
                )
            s = [s1, s1 * s1]
            z_dot = [
                e.gamma * (s[q] - z[i][q]) - e.kp * lap_z[q] + e.ki * lap_w[q] for q in range(2)
            ]
            w_dot = [-e.ki * lap_z[q] for q in range(2)]
            new.append((lam, uc, ufn, ud, nu_dot, z_dot, w_dot))
        tr["positions"].append([p[:] for p in pos])
        tr["lambda2"].append(_lambda2(pos, R, s2))
        tr["estimates"].append([x[0] for x in new])
        tr["u_c"].append([x[1] for x in new])
        tr["u_c_filtered"].append([x[2] for x in new])
        for i, (_, _, ufn, ud, nu_dot, z_dot, w_dot) in enumerate(new):
            pos[i] = [pos[i][q] + dt * (ufn[q] + ud[q]) for q in range(2)]
            nu[i] = nu[i] + dt * nu_dot
            z[i] = [z[i][q] + dt * z_dot[q] for q in range(2)]
            w[i] = [w[i][q] + dt * w_dot[q] for q in range(2)]
            uf[i] = ufn
        values = [v for i in range(n) for v in (*pos[i], nu[i], *z[i], *w[i], *uf[i])]
        if not all(math.isfinite(v) for v in values):
            diverged_at = (k + 1) * dt
            break

    trace = {k: np.asarray(v) for k, v in tr.items()}
    if diverged_at is not None:
        out = dict(seed=int(seed), diverged=True, t_diverged=diverged_at, connected=None)
        return out, trace
    l2 = np.append(trace["lambda2"], _lambda2(pos, R, s2))
    bad = np.nonzero(l2 <= metrics.CONNECTED_TOL)[0]
    final_est = [(e.k3 / e.k2) * (1.0 - z[i][1]) for i in range(n)]
    out = dict(
        seed=int(seed),
        diverged=False,
        t_diverged=None,
        connected=len(bad) == 0,
        min_lambda2=float(l2.min()),
        t_disconnect=float(bad[0] * dt) if len(bad) else None,
        lambda2_final=float(l2[-1]),
        estimate_final=float(np.mean(final_est)),
        formation_error_final=float(metrics.formation_error(np.asarray(pos), sc.offsets)),
        hf_power_ratio=metrics.hf_ratio_from_fft(trace["u_c"], dt),
        estimate_spread_mean=float(np.mean(np.std(trace["estimates"], axis=1))),
    )
    return out, trace
