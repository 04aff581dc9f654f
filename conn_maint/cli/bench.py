"""conn-maint bench sim: throughput of the batch simulator (on one thread and on every core)
against the per-robot reference, the projected time of the paper's full grid on this machine, teams
of 100 robots x 100 runs (dense and sparse graphs: time and peak memory), peak memory of a large
batch, and what a robot node pays for its compiled code before it is ready (from the cache and
compiled from nothing). Figures are measured side by side in one invocation (machines here are
noisy); nothing is asserted."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HELP = "benchmark the batch simulator (prints figures; asserts nothing)"

DISTURBED = {"channel.p_fail": 0.3, "channel.noise_var": 0.5}  # every draw read
GRID_P_FAIL = 15  # 0, 0.05, ..., 0.70
GRID_NOISE = 6  # 0, 0.1, 0.3, 0.5, 1.0, 5.0
GRID_ROBOTS = range(3, 11)
PAPER_DT = 1e-4
# Teams of 100: the default geometry (every robot in range of every other: a dense graph, at the
# paper's dt, which its gains need at N = 100) and a wide one (formation and start spread over
# 60 m: about 16 neighbours each), where culling makes the cost follow the neighbours in range.
LARGE_TEAMS = {
    "dense": {"dt": 1e-4},
    "sparse": {"dt": 5e-4, "formation.radius": 60.0, "init.spread": 60.0},
}
LARGE_STEPS = 500
# What a robot node runs before it reports ready: its compiled functions, from wherever they are.
WARM_UP_ROBOT = (
    "import time; t = time.perf_counter(); from conn_maint import warmup; "
    "from conn_maint.core import config; warmup.warm_up_robot(config.Config()); "
    "print(time.perf_counter() - t)"
)


def add_arguments(parser) -> None:
    parser.add_argument(
        "target",
        choices=["sim", "ros", "memory", "async", "live"],
        help="what to benchmark: the batch simulator, the distributed system's speed, its "
        "memory over a long lockstep run, its asynchronous mode's statistics against the model, "
        "or what the Foxglove live view (run --foxglove) costs a lockstep mission",
    )
    parser.add_argument(
        "--live-rounds", type=int, default=3, help="bench live: interleaved rounds of the 3 modes"
    )
    parser.add_argument(
        "--async-seeds", type=int, default=40, help="async missions (seeds) of bench async"
    )
    parser.add_argument("--out", metavar="FILE.md", help="bench async: also write the report")
    parser.add_argument(
        "--ros-duration",
        type=float,
        default=10.0,
        help="mission length of each ros measurement [s]",
    )
    parser.add_argument(
        "--baseline",
        metavar="DIR",
        help="bench ros: also run every mission with the conn_maint checkout in DIR (e.g. a git "
        "worktree of an earlier commit, warmed up: bench/baseline.sh makes one), interleaved, "
        "and print today's figures beside it",
    )
    parser.add_argument(
        "--memory-steps", type=int, default=100_000, help="lockstep steps of the memory run"
    )
    parser.add_argument("--memory-robots", type=int, default=5, help="robots in the memory run")
    parser.add_argument("--runs", type=int, default=256, help="runs in the batch measurement")
    parser.add_argument("--steps", type=int, default=1000, help="steps of the batch measurement")
    parser.add_argument(
        "--ref-steps",
        type=int,
        default=1000,
        help="steps of the reference measurement (the "
        "default covers the same part of the mission as the batch measurement)",
    )
    parser.add_argument(
        "--seeds-per-cell", type=int, default=100, help="seeds per grid cell (projection)"
    )
    parser.add_argument(
        "--grid-steps",
        type=int,
        default=None,
        help="steps of each grid probe (default: the "
        "whole mission, so the projection sees the mission's mix of quiet and busy phases)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="parallel processes assumed and measured for the grid projection",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _cfg(robots=5, steps=200, **sets):
    """``steps`` steps of the reference scenario (at the dt in ``sets``, if any)."""
    from ..core import config

    dt = sets.get("dt", config.Config().dt)
    return config.load(None, {"robots": robots, "duration": steps * dt, **sets})


def _rate_batch(cfg, runs: int, threads: int | None = None) -> float:
    """Robot-steps per second of wall time of ``runs`` runs of ``cfg`` on ``threads``."""
    return _time_batch(cfg, runs, threads)[0]


def _time_batch(cfg, runs: int, threads: int | None = None) -> tuple[float, float]:
    """(robot-steps per wall second, CPU nanoseconds per robot-step) of ``runs`` runs of ``cfg``
    on ``threads`` (the process's CPU time: every thread's)."""
    import numba

    from ..sim import batch

    numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
    try:
        # compiled code loaded (a call of two steps, or of one radio tick where that is longer)
        batch.simulate(cfg.replace(duration=max(2 * cfg.dt, cfg.radio_tick)), range(2))
        wall, cpu = time.perf_counter(), time.process_time()
        batch.simulate(cfg, range(runs))
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        robot_steps = runs * cfg.robots * cfg.steps
        return robot_steps / wall, 1e9 * cpu / robot_steps
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def _large_probe(sets: dict) -> dict:
    """100 runs of a 100-robot team in this (fresh) process: time, rate, peak memory."""
    from ..sim import batch

    cfg = _cfg(100, LARGE_STEPS, **sets)
    batch.simulate(cfg.replace(duration=2 * cfg.dt), range(2))  # compiled code loaded
    t = time.perf_counter()
    batch.simulate(cfg, range(100))
    seconds = time.perf_counter() - t
    return dict(
        runs=100,
        robots=100,
        steps=cfg.steps,
        sets=sets,
        seconds=seconds,
        robot_steps_per_s=100 * 100 * cfg.steps / seconds,
        peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    )


def _robot_warm_up_seconds(cache_dir: str | None) -> float:
    """Seconds a fresh process spends loading (or, with an empty cache, compiling) a robot's
    compiled code."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", WARM_UP_ROBOT], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.split()[-1])


def _startup() -> dict:
    with tempfile.TemporaryDirectory() as empty:
        cold = _robot_warm_up_seconds(empty)
    return dict(robot_warm_up_cached_s=_robot_warm_up_seconds(None), robot_compile_s=cold)


def _time_reference(cfg) -> tuple[float, float]:
    """(robot-steps per wall second, CPU nanoseconds per robot-step) of the plain-Python
    reference on one run of ``cfg``."""
    from ..sim import reference

    reference.simulate(
        cfg.replace(duration=10 * cfg.dt), 0
    )  # warm-up: a first short call ran up to 2x slow
    wall, cpu = time.perf_counter(), time.process_time()
    reference.simulate(cfg, 0)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return cfg.robots * cfg.steps / wall, 1e9 * cpu / (cfg.robots * cfg.steps)


GRID_ETA = (0.0, 0.1, 0.3, 0.5, 1.0, 5.0)


def _grid_probe(args):
    """One batch as a sweep runs it: the six eta cells of one p_fail value, seeds_per_cell each."""
    from ..sim import batch

    robots, seeds_per_cell, steps, *sets = args
    cfg = _cfg(robots, steps, **{"channel.p_fail": 0.3, **(sets[0] if sets else {})})
    eta = np.repeat(GRID_ETA, seeds_per_cell)
    # compiled code loaded, for the same argument types as the timed call
    batch.simulate(cfg.replace(duration=2 * cfg.dt), np.arange(2), noise_var=eta[:2])
    t = time.perf_counter()
    batch.simulate(cfg, np.tile(np.arange(seeds_per_cell), len(GRID_ETA)), noise_var=eta)
    return robots, len(eta) * robots * cfg.steps / (time.perf_counter() - t)


def _memory_probe(args):
    runs, robots, steps = args
    _rate_batch(_cfg(robots, steps), runs)
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB -> MiB on Linux


def main(args) -> int:
    if args.target == "ros":
        from . import bench_ros

        return bench_ros.main(args)
    if args.target == "async":
        from . import bench_async

        return bench_async.main(args)
    if args.target == "memory":
        from . import bench_memory

        return bench_memory.main(args)
    if args.target == "live":
        from . import bench_live

        return bench_live.main(args)
    out = _sim_figures(args)
    if args.json:
        print(json.dumps(out))
    else:
        _print_sim(out)
    return 0


def _sim_figures(args) -> dict:
    """Every figure of bench sim, measured in this one invocation."""
    cfg = _cfg(5, args.steps)
    batch_rate, _ = _time_batch(cfg, args.runs)
    one_thread, cpu_ns = _time_batch(cfg, args.runs, threads=1)
    disturbed = cfg.replace(**DISTURBED)
    disturbed_rate, _ = _time_batch(disturbed, args.runs)
    _, disturbed_cpu_ns = _time_batch(disturbed, args.runs, threads=1)
    ref_rate, ref_cpu_ns = _time_reference(_cfg(5, args.ref_steps))
    projection = _grid_projection(args)
    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:
        peak_mib = pool.map(_memory_probe, [(1024, 10, 20)])[0]
    large = {}
    for name, sets in LARGE_TEAMS.items():
        with ctx.Pool(1) as pool:  # a process each: its own peak memory
            large[name] = pool.apply(_large_probe, (sets,))
    return dict(
        batch_robot_steps_per_s=batch_rate,
        batch_one_thread_robot_steps_per_s=one_thread,
        threads=_threads(),
        reference_robot_steps_per_s=ref_rate,
        ratio=batch_rate / ref_rate,
        # the same unit on both sides: CPU time per robot-step, the kernel on one thread
        kernel_cpu_ns_per_robot_step=cpu_ns,
        reference_cpu_ns_per_robot_step=ref_cpu_ns,
        cpu_ratio=ref_cpu_ns / cpu_ns,
        disturbed=dict(
            sets=DISTURBED,
            robot_steps_per_s=disturbed_rate,
            cpu_ns_per_robot_step=disturbed_cpu_ns,
        ),
        batch=dict(runs=args.runs, robots=5, obstacles=cfg.obstacles.count, steps=args.steps),
        reference=dict(runs=1, robots=5, obstacles=cfg.obstacles.count, steps=args.ref_steps),
        grid_projection=projection,
        monitor=dict(undisturbed=_monitor_shares(cfg), disturbed=_monitor_shares(disturbed)),
        memory=dict(runs=1024, robots=10, peak_rss_mib=peak_mib),
        large_teams=large,
        startup=_startup(),
    )


def _monitor_shares(cfg, runs: int = 64) -> dict:
    """How the lambda2 monitor settled the steps of ``runs`` runs of ``cfg``: shares of the
    steps computed (of them, by a full eigensolve) and certified by a Cholesky factorisation."""
    from ..sim import batch

    res = batch.simulate(cfg, range(runs))
    steps = res.monitored_steps + res.certified_steps
    return dict(
        computed=res.monitored_steps / steps,
        eigensolves=res.eigensolves / steps,
        certified=res.certified_steps / steps,
    )


def _grid_projection(args) -> dict:
    """The paper's full grid on this machine: every worker measures the same cells at once, so
    contention is included."""
    from ..core import config

    full = config.Config()
    grid_steps = args.grid_steps or full.steps
    jobs = [(n, args.seeds_per_cell, grid_steps) for n in GRID_ROBOTS]
    with mp.get_context("spawn").Pool(args.workers) as pool:
        per_worker = {}
        for n in GRID_ROBOTS:
            rates = pool.map(_grid_probe, [jobs[n - GRID_ROBOTS.start]] * args.workers)
            per_worker[n] = sum(r for _, r in rates) / len(rates)
    cells = GRID_P_FAIL * GRID_NOISE
    grid_seconds = sum(
        cells * args.seeds_per_cell * n * full.steps / per_worker[n] for n in GRID_ROBOTS
    )
    # The paper's dt = 1e-4: ten times the steps, at the rate the same 5000 steps (the mission's
    # first half second there) run at each dt, measured here for N = 5.
    slowdown = _dt_slowdown(args.seeds_per_cell)
    return dict(
        robots=[GRID_ROBOTS.start, GRID_ROBOTS.stop - 1],
        p_fail_values=GRID_P_FAIL,
        noise_values=GRID_NOISE,
        seeds_per_cell=args.seeds_per_cell,
        duration_s=full.duration,
        dt=full.dt,
        workers=args.workers,
        probe=f"per N: one batch of {len(GRID_ETA)} eta cells x {args.seeds_per_cell} seeds, "
        f"p_fail 0.3, {grid_steps} steps, all workers at once",
        robot_steps_per_s_per_worker={str(k): v for k, v in per_worker.items()},
        projected_minutes=grid_seconds / args.workers / 60.0,
        paper_dt=dict(
            dt=PAPER_DT,
            rate_ratio_vs_default_dt=1.0 / slowdown,
            projected_minutes=grid_seconds * (full.dt / PAPER_DT) * slowdown / args.workers / 60,
        ),
    )


def _dt_slowdown(seeds_per_cell: int) -> float:
    """How much slower a robot-step runs at the paper's dt than at the default one (N = 5, the
    same number of steps, the same runs): rate at dt / rate at PAPER_DT."""
    from ..core import config

    rates = []
    for dt in (config.Config().dt, PAPER_DT):
        rates.append(_grid_probe((5, seeds_per_cell, 5000, {"dt": dt}))[1])
    return rates[0] / rates[1]


def _print_sim(out: dict) -> None:
    b, g = out["batch"], out["grid_projection"]
    print(
        f"batch:     {out['batch_robot_steps_per_s']:12.0f} robot-steps/s ({b['runs']} runs, N=5, "
        f"{b['obstacles']} obstacles, {out['threads']} threads, wall time)"
    )
    print(
        f"CPU time per robot-step: kernel on 1 thread {out['kernel_cpu_ns_per_robot_step']:.0f} "
        f"ns, reference {out['reference_cpu_ns_per_robot_step']:.0f} ns: {out['cpu_ratio']:.0f}x"
    )
    d = out["disturbed"]
    print(
        f"disturbed ({d['sets']}): {d['robot_steps_per_s']:.0f} robot-steps/s, "
        f"{d['cpu_ns_per_robot_step']:.0f} ns of CPU per robot-step on 1 thread"
    )
    print(
        f"full grid (N=3..10 x {GRID_P_FAIL} p_fail x {GRID_NOISE} eta x {g['seeds_per_cell']} "
        f"seeds, T={g['duration_s']:g} s, dt={g['dt']:g}) on {g['workers']} workers: "
        f"{g['projected_minutes']:.1f} min; at the paper's dt = {PAPER_DT:g}: "
        f"{g['paper_dt']['projected_minutes']:.0f} min"
    )
    print(f"peak memory, 1024 runs of N=10: {out['memory']['peak_rss_mib']:.0f} MiB")
    _print_more(out)


def _threads() -> int:
    import numba

    return numba.config.NUMBA_NUM_THREADS


def _print_more(out: dict) -> None:
    print(
        f"batch on 1 thread: {out['batch_one_thread_robot_steps_per_s']:.0f} robot-steps/s; on "
        f"{out['threads']}: {out['batch_robot_steps_per_s']:.0f}"
    )
    for name, r in out["large_teams"].items():
        print(
            f"N=100 x 100 runs, {name} ({r['sets']}), {r['steps']} steps: {r['seconds']:.1f} s, "
            f"{r['robot_steps_per_s']:.0f} robot-steps/s, peak {r['peak_rss_mib']:.0f} MiB"
        )
    for name, m in out["monitor"].items():
        print(
            f"lambda2 monitor, {name}: {m['computed']:.1%} of steps computed "
            f"({m['eigensolves']:.2%} by a full eigensolve), {m['certified']:.1%} certified "
            "above the minimum by one Cholesky factorisation"
        )
    s = out["startup"]
    print(
        f"robot node's compiled code: {s['robot_warm_up_cached_s']:.2f} s from the cache, "
        f"{s['robot_compile_s']:.1f} s compiled from nothing"
    )
