"""Batch simulator: many runs x N robots, each run's whole time loop in the compiled kernel.

``simulate`` builds the runs' state from their seeds (scenario, channel keys), hands it to
``sim.kernel.advance`` in chunks of steps (so progress can be shown and Ctrl-C is honoured between
chunks), and turns the kernel's accumulators into per-run metrics. The law is
``core.law.robot_law``, the one the robot nodes call; the plain-Python ``sim.reference`` is the
oracle the tests hold this to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import channel, law, metrics, receivers, scenario
from . import kernel

CHUNK_STEPS = 500  # steps per kernel call: progress and interrupts between calls
SENSING_REACH = (
    1.0  # [m] margin of the obstacle candidate lists (rebuilt when a robot moved this far)
)
NEGATIVE_WINDOW = kernel.NEGATIVE_WINDOW


@dataclass
class Trace:
    """Time series of the recorded runs (index r of ``runs``), every ``record_every`` steps and the
    final step."""

    runs: list[int]
    t: np.ndarray  # (T,) [s]
    positions: np.ndarray  # (T, r, N, 2)
    lambda2: np.ndarray  # (T, r)
    estimates: np.ndarray  # (T, r, N)
    u_c: np.ndarray  # (T, r, N, 2) raw
    u_c_filtered: np.ndarray  # (T, r, N, 2) applied

    def arrays(self) -> dict:
        keys = ("t", "positions", "lambda2", "estimates", "u_c", "u_c_filtered")
        return {k: getattr(self, k) for k in keys}


@dataclass
class BatchResult:
    cfg: object
    seeds: np.ndarray
    scenarios: list
    connected: (
        np.ndarray
    )  # False where lambda2 <= CONNECTED_TOL at some step (diverged runs: False)
    diverged: np.ndarray  # the state went non-finite: not a result, counted on its own
    t_diverged: np.ndarray  # [s] NaN where finite throughout
    min_lambda2: np.ndarray
    t_disconnect: np.ndarray  # NaN where never disconnected
    lambda2_final: np.ndarray
    estimate_final: np.ndarray
    formation_error_final: np.ndarray
    hf_power_ratio: np.ndarray
    estimate_spread_mean: np.ndarray  # time mean of the std over robots of the lambda2 estimates
    negative_before_split: (
        np.ndarray
    )  # an estimate was < 0 within NEGATIVE_WINDOW before the split
    eigensolves: int = 0  # full eigensolves of the lambda2 monitor
    monitored_steps: int = 0  # steps whose lambda2 was computed
    certified_steps: int = 0  # steps settled by a Cholesky factorisation
    trace: Trace | None = None

    def summary(self) -> dict:
        """The JSON summary of ``conn-maint sim --json``."""
        runs = [run_summary(self, i) for i in range(len(self.seeds))]
        return dict(runs=runs, p_disconnect=metrics.p_disconnect(runs))


METRIC_FIELDS = metrics.METRIC_FIELDS


def run_summary(res: BatchResult, i: int) -> dict:
    """One run's summary: its metrics, or, for a diverged run, None in every metric."""
    diverged = bool(res.diverged[i])
    out = dict(
        seed=int(res.seeds[i]),
        diverged=diverged,
        t_diverged=metrics.finite_or_none(res.t_diverged[i]),
    )
    out["connected"] = None if diverged else bool(res.connected[i])
    for name in METRIC_FIELDS:
        out[name] = None if diverged else metrics.finite_or_none(getattr(res, name)[i])
    out["negative_before_split"] = None if diverged else bool(res.negative_before_split[i])
    return out


def simulate(
    cfg, seeds, record_runs=(), record_every: int = 10, progress=None, p_fail=None, noise_var=None
) -> BatchResult:
    """Run every seed of ``seeds`` under ``cfg`` together; record the runs at indices
    ``record_runs``.

    ``p_fail``/``noise_var``, if given, are one value per run in place of the config's, so cells of
    a sweep that differ only in the channel share one batch. Run i is then exactly the run of
    ``cfg`` with those two values and seed ``seeds[i]``.
    """
    seeds = np.asarray(list(seeds), dtype=np.int64)
    scen = [scenario.generate(cfg, int(s)) for s in seeds]
    pf, nv = _channel_per_run(cfg, len(seeds), p_fail, noise_var)
    state = _initial_state(cfg, seeds, scen, pf, nv, list(record_runs), record_every)
    steps = cfg.steps
    prm = law.LawParams.from_config(cfg)
    rp = receivers.ReceiverParams.from_config(cfg)
    chp = channel.ChannelParams.from_config(cfg)
    plan = kernel.spectrum_plan(steps, state[5].re.shape[-1])
    for k0 in range(0, steps + 1, CHUNK_STEPS):
        k1 = min(k0 + CHUNK_STEPS, steps + 1)
        kernel.advance(k0, k1, steps, prm, rp, chp, *state, plan)
        if progress is not None:
            progress(min(k1, steps), steps)
    return _result(cfg, seeds, scen, state, list(record_runs), record_every)


def _channel_per_run(cfg, n_runs, p_fail, noise_var):
    ch = cfg.channel
    pf = np.broadcast_to(np.asarray(ch.p_fail if p_fail is None else p_fail, float), (n_runs,))
    nv = np.broadcast_to(
        np.asarray(ch.noise_var if noise_var is None else noise_var, float), (n_runs,)
    )
    if not (np.all((pf >= 0) & (pf <= 1)) and np.all(nv >= 0) and np.all(np.isfinite(nv))):
        raise ValueError("per-run p_fail must lie in [0, 1] and noise_var be finite and >= 0")
    return np.ascontiguousarray(pf), np.ascontiguousarray(nv)


def _initial_state(cfg, seeds, scen, pf, nv, record_runs, record_every):
    """The kernel's (radio, team, links, sensing, monitor, stats, trace) at t = 0."""
    n_runs, n = len(seeds), cfg.robots
    nu, z, w = law.initial_state(cfg, np.stack([s.nu0 for s in scen]))
    team = kernel.Team(
        np.stack([s.positions for s in scen]),
        nu,
        z,
        w,
        np.zeros((n_runs, n, 2)),
        np.stack([s.offsets for s in scen]),
    )
    keys = np.stack([channel.run_key(int(s)) for s in seeds]).astype(np.uint64)
    chp = channel.ChannelParams.from_config(cfg)
    radio = kernel.Radio(
        np.ascontiguousarray(keys[:, 0]),
        np.ascontiguousarray(keys[:, 1]),
        pf,
        np.sqrt(nv),
        nv,
        cfg.radio_steps,
        *channel.radio_state(n, chp, (n_runs,)),
    )
    return (
        radio,
        team,
        _links(cfg, n_runs),
        _sensing(cfg, scen),
        _monitor(n_runs, n),
        _stats(cfg, n_runs),
        _trace(cfg, n_runs, record_runs, record_every),
    )


def _links(cfg, n_runs):
    n = cfg.robots
    state = np.zeros((n_runs, n, n, receivers.STATE_WIDTH))
    rp = receivers.ReceiverParams.from_config(cfg)
    receivers.reset_all(rp, state)
    return kernel.Links(
        np.zeros((n_runs, n), np.int64),
        np.zeros((n_runs, n, n), np.int64),
        np.zeros((n_runs, n, n), np.int64),
        np.zeros((n_runs, n, n)),
        np.zeros((n_runs, n, n), np.bool_),
        state,
    )


def _sensing(cfg, scen):
    n_runs, n, k = len(scen), cfg.robots, cfg.obstacles.count
    obst = np.stack([s.obstacles for s in scen]) if k else np.zeros((n_runs, 0, 2))
    return kernel.Sensing(
        np.ascontiguousarray(obst),
        np.zeros((n_runs, n, max(k, 1)), np.int64),
        np.full((n_runs, n), -1, np.int64),
        np.zeros((n_runs, n, 2)),
        SENSING_REACH,
    )


def _monitor(n_runs, n):
    return kernel.Monitor(
        np.zeros((n_runs, n - 1)),
        np.full(n_runs, np.inf),
        np.full(n_runs, np.nan),
        np.zeros(n_runs, np.int64),
        np.zeros(n_runs, np.int64),
        np.zeros(n_runs, np.int64),
    )


def _stats(cfg, n_runs):
    n, steps = cfg.robots, cfg.steps
    bins = metrics.low_bins(steps, cfg.dt) + 1
    return kernel.Stats(
        np.zeros((n_runs, n, 2, bins)),
        np.zeros((n_runs, n, 2, bins)),
        np.zeros((n_runs, n, 2)),
        np.zeros((n_runs, n, 2, kernel.MOMENTS)),
        np.zeros(n_runs),
        np.full(n_runs, -np.inf),
        np.zeros(n_runs, np.bool_),
        np.full(n_runs, np.nan),
        np.full(n_runs, np.nan),
        np.full(n_runs, np.nan),
    )


def memory_bytes(cfg, runs: int, recorded: int = 0, samples: int = 0) -> int:
    """About how much memory ``simulate`` needs for ``runs`` runs, ``recorded`` of them traced over
    ``samples`` steps (the state arrays dominate: per-link policy state, DFT bins, candidates)."""
    n, k = cfg.robots, max(cfg.obstacles.count, 1)
    bins = metrics.low_bins(cfg.steps, cfg.dt) + 1
    per_run = 8 * (
        n * n * (3 + receivers.STATE_WIDTH) + n * k + 4 * n * (bins + kernel.MOMENTS) + 24 * n + 40
    )
    trace = 8 * recorded * samples * n * 7
    plan = 8 * kernel.MOMENTS * (bins + kernel.CHUNK_MAX)  # ``kernel.Spectrum``
    return runs * per_run + trace + plan + (64 << 20)


def record_steps(steps: int, every: int) -> np.ndarray:
    """The recorded steps: 0, every, 2 every, ... and the final step."""
    ks = np.arange(0, steps + 1, every)
    return ks if ks[-1] == steps else np.append(ks, steps)


def _trace(cfg, n_runs, record_runs, every):
    n = cfg.robots
    slot = np.full(n_runs, -1, np.int64)
    slot[np.asarray(record_runs, dtype=np.int64)] = np.arange(len(record_runs))
    s, t = len(record_runs), len(record_steps(cfg.steps, every))
    return kernel.Trace(
        slot,
        int(every),
        np.zeros((s, t, n, 2)),
        np.zeros((s, t)),
        np.zeros((s, t, n)),
        np.zeros((s, t, n, 2)),
        np.zeros((s, t, n, 2)),
    )


def _trace_of(cfg, tr, record_runs, record_every) -> Trace | None:
    if not record_runs:
        return None
    return Trace(
        runs=record_runs,
        t=record_steps(cfg.steps, record_every) * cfg.dt,
        positions=tr.p.swapaxes(0, 1),
        lambda2=tr.lambda2.swapaxes(0, 1),
        estimates=tr.estimates.swapaxes(0, 1),
        u_c=tr.u_c.swapaxes(0, 1),
        u_c_filtered=tr.u_c_filtered.swapaxes(0, 1),
    )


def _result(cfg, seeds, scen, state, record_runs, record_every) -> BatchResult:
    _, team, _, _, monitor, stats, tr = state
    diverged = ~np.isnan(stats.t_diverged)
    hf = metrics.hf_ratio_from_bins(stats.re, stats.im, stats.energy, cfg.steps, cfg.dt)
    return BatchResult(
        cfg=cfg,
        seeds=seeds,
        scenarios=scen,
        connected=np.isnan(monitor.t_split) & ~diverged,
        diverged=diverged,
        t_diverged=stats.t_diverged,
        min_lambda2=monitor.min,
        t_disconnect=monitor.t_split,
        lambda2_final=stats.lambda2_final,
        estimate_final=stats.estimate_final,
        formation_error_final=metrics.formation_error(team.p, team.off),
        hf_power_ratio=hf,
        estimate_spread_mean=stats.spread / cfg.steps,
        negative_before_split=stats.negative_before_split,
        eigensolves=int(monitor.solves.sum()),
        monitored_steps=int(monitor.tracked.sum()),
        certified_steps=int(monitor.certified.sum()),
        trace=_trace_of(cfg, tr, record_runs, record_every),
    )
