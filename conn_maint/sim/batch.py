"""Vectorised batch simulator: many runs x N robots advanced together, no per-robot Python loop.

State arrays carry a leading run axis: positions ``(R, N, 2)``, nu ``(R, N)``, z and w ``(R, N, 2)``,
filter state ``(R, N, 2)``, held values ``(R, N, N)`` (receiver, sender). Each step calls the one
``core.controller.law`` on the whole team, then integrates with forward Euler.

Step k at t_k = k dt: weights from p_k; channel draws of step k corrupt nu_k as sent; the law gives the
estimator rates and commands from the state at t_k; the filter output after step k is the applied
u^c; p_{k+1} = p_k + dt (u^c_filtered + u^d), and likewise for nu, z, w.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core import channel, control, controller, estimator, graph, metrics, scenario

DRAW_BLOCK = (
    64  # channel draws are computed for this many steps at once (fewer, larger numpy calls)
)
CANDIDATE_REACH = 1.0  # [m] margin of the per-robot obstacle candidate lists (see simulate)
CANDIDATE_GUARD = 0.25  # [m] the most a robot may travel between two checks of that margin
NEGATIVE_WINDOW = 0.5  # [s] a split "follows a negative estimate" if some robot's estimate was < 0 this long before


@dataclass
class Trace:
    """Decimated time series of the recorded runs (index r in ``runs``)."""

    runs: list[int]
    t: list = field(default_factory=list)  # [s]
    positions: list = field(default_factory=list)  # (r, N, 2)
    lambda2: list = field(default_factory=list)  # (r,)
    estimates: list = field(default_factory=list)  # (r, N)
    u_c: list = field(default_factory=list)  # (r, N, 2) raw
    u_c_filtered: list = field(default_factory=list)  # (r, N, 2) applied

    def arrays(self) -> dict:
        return {
            k: np.asarray(getattr(self, k))
            for k in ("t", "positions", "lambda2", "estimates", "u_c", "u_c_filtered")
        }


@dataclass
class BatchResult:
    cfg: object
    seeds: np.ndarray
    scenarios: list
    connected: np.ndarray
    min_lambda2: np.ndarray
    t_disconnect: np.ndarray  # NaN where never disconnected
    lambda2_final: np.ndarray
    estimate_final: np.ndarray
    formation_error_final: np.ndarray
    hf_power_ratio: np.ndarray
    estimate_spread_mean: np.ndarray  # time mean of the std over robots of the lambda2 estimates
    negative_before_split: (
        np.ndarray
    )  # a robot's estimate was < 0 within NEGATIVE_WINDOW before the split
    trace: Trace | None = None

    def summary(self) -> dict:
        """The JSON summary of ``conn-maint sim --json``."""
        num = metrics.finite_or_none
        runs = []
        for i, s in enumerate(self.seeds):
            runs.append(
                dict(
                    seed=int(s),
                    connected=bool(self.connected[i]),
                    min_lambda2=num(self.min_lambda2[i]),
                    t_disconnect=num(self.t_disconnect[i]),
                    lambda2_final=num(self.lambda2_final[i]),
                    estimate_final=num(self.estimate_final[i]),
                    formation_error_final=num(self.formation_error_final[i]),
                    hf_power_ratio=num(self.hf_power_ratio[i]),
                    estimate_spread_mean=num(self.estimate_spread_mean[i]),
                )
            )
        n = len(runs)
        k = int(np.sum(~self.connected))
        lo, hi = metrics.wilson_interval(k, n)
        return dict(
            runs=runs,
            p_disconnect=dict(
                estimate=k / n if n else None, ci95=[lo, hi], disconnected=k, runs=n
            ),
        )


class Lambda2Monitor:
    """Minimum true lambda2 and first disconnection per run, exact, with few eigen-solves.

    Each run keeps the last matrix it solved exactly, L0, with lambda2, lambda3 and the unit Fiedler
    vector v (orthogonal to 1). A later step's lambda2 then lies in an interval, without solving:
    - above: the Rayleigh quotient rho = v'Lv (lambda2 is the minimum of it over vectors orthogonal to 1);
    - below: Weyl, lambda2(L0) - ||L - L0||_F, and Temple's inequality, rho - |Lv - rho v|^2 / (beta - rho)
      for any beta with rho < beta <= lambda3(L), here beta = lambda3(L0) - ||L - L0||_F (Weyl again).
      Temple's bound is second order in the drift from L0, so the interval stays narrow.
    A step is solved now only if its lower bound reaches the connectivity tolerance (so the first
    disconnection is found in order) or it is forced (recorded runs, the final step). A step whose lower
    bound lies below the smallest upper bound seen so far may hold the minimum: it is kept as the run's
    one pending step; it is dropped as soon as an upper bound falls below its lower bound, and solved if
    another such step comes first (and at ``finish``). So ``min`` after ``finish`` equals the minimum of
    solving every run at every step.
    """

    SAFETY = 1e-12  # covers the eigen-solver's rounding

    def __init__(self, n_runs: int, dt: float):
        self.dt = dt
        self.min = np.full(n_runs, np.inf)
        self.t_disconnect = np.full(n_runs, np.nan)
        self.a_ref = None
        self.l2_ref = np.zeros(n_runs)
        self.l3_ref = np.zeros(n_runs)
        self.v_ref = None
        self.upper = np.full(n_runs, np.inf)  # smallest upper bound of any step's lambda2 so far
        self.pending_lower = np.full(
            n_runs, np.inf
        )  # lower bound of the run's pending step; inf: none
        self.pending_a = None
        self.solves = 0

    def _solve(self, idx: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Solve the matrices ``a`` of runs ``idx`` exactly, make them the runs' references, return lambda2."""
        l2, l3, v = graph.low_spectrum(a)
        self.solves += len(idx)
        self.a_ref[idx], self.l2_ref[idx], self.l3_ref[idx], self.v_ref[idx] = a, l2, l3, v
        self.min[idx] = np.minimum(self.min[idx], l2)
        self.upper[idx] = np.minimum(self.upper[idx], l2)
        return l2

    def _flush(self, idx: np.ndarray) -> None:
        if len(idx):
            self._solve(idx, self.pending_a[idx])
            self.pending_lower[idx] = np.inf

    def observe(self, k: int, a: np.ndarray, force=None) -> tuple[np.ndarray, np.ndarray]:
        """Account for step k with weights ``a (R, N, N)``; returns the runs solved exactly at this step
        (always including ``force``) and their lambda2, as (indices, values)."""
        if self.a_ref is None:
            self.a_ref, self.v_ref, self.pending_a = (
                np.empty_like(a),
                np.empty(a.shape[:-1]),
                np.empty_like(a),
            )
            idx = np.arange(len(a))
        else:
            da = a - self.a_ref
            ddeg = np.einsum("rij->ri", da)
            drift = np.sqrt(np.einsum("rij,rij->r", da, da) + np.einsum("ri,ri->r", ddeg, ddeg))
            v = self.v_ref
            lv = graph.diff_sum(a, v[..., None], v[..., None])[..., 0]  # L v
            rho = np.einsum("ri,ri->r", v, lv)
            res = lv - rho[:, None] * v
            gap = (
                self.l3_ref - drift - self.SAFETY - rho
            )  # beta - rho, beta a lower bound of lambda3(L)
            with np.errstate(divide="ignore", invalid="ignore"):
                temple = np.where(
                    gap > self.SAFETY, rho - np.einsum("ri,ri->r", res, res) / gap, -np.inf
                )
            lower = np.maximum(self.l2_ref - drift, temple) - self.SAFETY
            np.minimum(self.upper, rho + self.SAFETY, out=self.upper)
            self.pending_lower[self.pending_lower > self.upper] = (
                np.inf
            )  # ruled out: cannot hold the minimum
            now = lower <= metrics.CONNECTED_TOL
            if force is not None:
                now[force] = True
            maybe_min = ~now & (lower <= self.upper)
            self._flush(np.nonzero(maybe_min & (self.pending_lower < np.inf))[0])
            keep = np.nonzero(maybe_min)[0]
            self.pending_lower[keep], self.pending_a[keep] = lower[keep], a[keep]
            idx = np.nonzero(now)[0]
        if len(idx) == 0:
            return idx, np.zeros(0)
        l2 = self._solve(idx, a[idx])
        newly = (l2 <= metrics.CONNECTED_TOL) & np.isnan(self.t_disconnect[idx])
        self.t_disconnect[idx[newly]] = k * self.dt
        return idx, l2

    def finish(self) -> None:
        """Solve the pending steps that may still hold a run's minimum; ``min`` is exact afterwards."""
        self._flush(
            np.nonzero((self.pending_lower < np.inf) & (self.pending_lower <= self.upper))[0]
        )
        self.pending_lower[:] = np.inf


def _max_displacement(p: np.ndarray, p0: np.ndarray) -> float:
    d = p - p0
    return float(np.sqrt(np.max(np.einsum("...k,...k->...", d, d), initial=0.0)))


def simulate(
    cfg, seeds, record_runs=(), record_every: int = 10, progress=None, p_fail=None, noise_var=None
) -> BatchResult:
    """Run every seed of ``seeds`` under ``cfg`` together; record the runs at indices ``record_runs``.

    ``p_fail``/``noise_var``, if given, are one value per run in place of the config's, so cells of a
    sweep that differ only in the channel share one batch (larger arrays, fewer numpy calls). Run i is
    then exactly the run of ``cfg`` with those two values and seed ``seeds[i]``.
    """
    seeds = np.asarray(list(seeds), dtype=np.int64)
    n_runs, n, steps, dt = len(seeds), cfg.robots, cfg.steps, cfg.dt
    scen = [scenario.generate(cfg, int(s)) for s in seeds]
    prm = controller.LawParams.from_config(cfg)
    ch = cfg.channel
    pf = np.broadcast_to(np.asarray(ch.p_fail if p_fail is None else p_fail, float), (n_runs,))
    nv = np.broadcast_to(
        np.asarray(ch.noise_var if noise_var is None else noise_var, float), (n_runs,)
    )
    if not (np.all((pf >= 0) & (pf <= 1)) and np.all(nv >= 0) and np.all(np.isfinite(nv))):
        raise ValueError("per-run p_fail must lie in [0, 1] and noise_var be finite and >= 0")
    disturbed = bool(np.any(pf > 0.0) or np.any(nv > 0.0))
    pf, nv = pf[:, None, None], nv[:, None, None]
    # Draw arrays are (block step, run, receiver, sender); sender scope has a receiver axis of 1.
    keys = np.stack([channel.run_key(int(s)) for s in seeds])[None, :, None, None, :]
    senders = np.arange(n)[None, None, None, :]
    receivers = np.arange(n)[None, None, :, None] if ch.scope == "link" else channel.SENDER_SCOPE

    p = np.stack([s.positions for s in scen])
    nu, z, w = estimator.initial_state(np.stack([s.nu0 for s in scen]))
    offsets = np.stack([s.offsets for s in scen])
    obstacles = (
        np.stack([s.obstacles for s in scen]) if cfg.obstacles.count else np.zeros((n_runs, 0, 2))
    )
    uf = np.zeros((n_runs, n, 2))
    held = np.full((n_runs, n, n), ch.default_value)
    no_fail = np.ones((n_runs, n, n), dtype=bool)

    monitor = Lambda2Monitor(n_runs, dt)
    hf = metrics.StreamingHF(steps, dt, (n_runs, n, 2))
    spread = np.zeros(n_runs)
    last_negative = np.full(n_runs, -np.inf)  # [s] last time some robot's estimate was below zero
    negative_before_split = np.zeros(n_runs, dtype=bool)
    trace = Trace(list(record_runs)) if len(record_runs) else None
    rec = np.asarray(list(record_runs), dtype=int)

    # Candidate obstacles per robot: those within sensing radius + CANDIDATE_REACH of where the robot was at
    # the last refresh, exact while no robot has moved CANDIDATE_REACH from there. Displacements are checked
    # every `guard` steps, in which nobody can travel more than CANDIDATE_GUARD (speed_bound), so the lists
    # are rebuilt when the robots have really moved, not as often as the worst-case speed would demand
    # (reference mission, 256 runs: 129 rebuilds in 5000 steps instead of one every 14 steps, 357).
    guard = max(1, int(CANDIDATE_GUARD / (prm.speed_bound * dt)))
    sense = cfg.obstacles.sensing_radius + CANDIDATE_REACH
    p_refresh = near = None

    # Steps 0..steps-1 are integrated; at k = steps the law is evaluated once more, without integrating, so
    # that a recording ends with the final state as the distributed system's does (robots answer step n too).
    u_fail = normal = None
    l2_final = None
    for k in range(steps + 1):
        final = k == steps
        if near is None or (
            k % guard == 0 and _max_displacement(p, p_refresh) > CANDIDATE_REACH - CANDIDATE_GUARD
        ):
            near, p_refresh = control.obstacle_pairs(p, obstacles, sense), p
        if disturbed:
            j = k % DRAW_BLOCK
            if j == 0:
                blk = np.arange(k, min(k + DRAW_BLOCK, steps + 1), dtype=np.uint64)[
                    :, None, None, None
                ]
                u_fail, normal = channel.draws(keys, blk, senders, receivers)
            nu_recv, usable, held_next = channel.receive(
                nu[:, None, :], u_fail[j], normal[j], held, pf, nv, ch.policy, ch.default_value
            )
        else:
            nu_recv, usable, held_next = (
                np.broadcast_to(nu[:, None, :], (n_runs, n, n)),
                no_fail,
                held,
            )
        out = controller.law(
            prm, p, p, nu, z, w, nu_recv, usable, z, w, offsets, offsets, near, uf
        )
        if ch.policy == "hold" and disturbed:
            held = np.where(out.in_range, held_next, held)
        recording = trace is not None and (k % record_every == 0 or final)
        intact = np.isnan(monitor.t_disconnect)
        solved, l2 = monitor.observe(
            k, out.a, force=np.arange(n_runs) if final else rec if recording else None
        )
        last_negative = np.where(out.lam_est.min(axis=-1) < 0.0, k * dt, last_negative)
        split = intact & ~np.isnan(monitor.t_disconnect)
        negative_before_split |= split & (k * dt - last_negative <= NEGATIVE_WINDOW)
        if recording:
            trace.t.append(k * dt)
            trace.positions.append(p[rec].copy())
            trace.lambda2.append(l2[np.searchsorted(solved, rec)])
            trace.estimates.append(out.lam_est[rec])
            trace.u_c.append(out.u_c[rec])
            trace.u_c_filtered.append(out.uf[rec])
        if final:
            l2_final = l2
            monitor.finish()
            break
        hf.add(out.u_c)
        spread += out.lam_est.std(axis=-1)
        p = p + dt * out.velocity
        nu = nu + dt * out.nu_dot
        z = z + dt * out.z_dot
        w = w + dt * out.w_dot
        uf = out.uf
        if progress is not None and (k + 1) % 500 == 0:
            progress(k + 1, steps)

    return BatchResult(
        cfg=cfg,
        seeds=seeds,
        scenarios=scen,
        connected=np.isnan(monitor.t_disconnect),
        min_lambda2=monitor.min,
        t_disconnect=monitor.t_disconnect,
        lambda2_final=l2_final,
        estimate_final=estimator.lambda2_estimate(z, prm.gains).mean(axis=-1),
        formation_error_final=metrics.formation_error(p, offsets),
        hf_power_ratio=hf.ratio(2 * n),
        estimate_spread_mean=spread / steps,
        negative_before_split=negative_before_split,
        trace=trace,
    )
