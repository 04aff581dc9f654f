"""Monte Carlo sweeps: a grid over any config keys, K seeds per cell, tidy results, resumable.

Cells that differ only in ``channel.p_fail`` / ``channel.noise_var`` share one call of the batch
simulator (one value per run), so a task is a group of cells x seeds. Tasks run on local processes
(``concurrent.futures``) or on an existing Dask cluster. One result row per run is appended to a
CSV file as each task finishes. A rerun reads the file and skips the cells already in it, so an
interrupted sweep loses only the tasks that were in flight.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
from dataclasses import dataclass

import numpy as np

from ..core import config
from ..errors import ConnMaintError
from . import results

CHANNEL_KEYS = ("channel.p_fail", "channel.noise_var")
METRICS = results.METRICS


class GridError(ConnMaintError, ValueError):
    pass


def parse_grid(item: str) -> tuple[str, list]:
    """``key=a:b:step`` (inclusive) or ``key=v1,v2,...``; values read as YAML scalars."""
    if "=" not in item:
        raise GridError(f"--grid {item!r}: expected key=start:stop:step or key=v1,v2,...")
    key, spec = (s.strip() for s in item.split("=", 1))
    parts = spec.split(":")
    if len(parts) in (2, 3):
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise GridError(f"--grid {item!r}: range bounds must be numbers") from None
        start, stop = nums[0], nums[1]
        step = nums[2] if len(nums) == 3 else 1.0
        if step <= 0 or stop < start:
            raise GridError(f"--grid {item!r}: need start <= stop and step > 0")
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        vals = [round(start + i * step, 12) for i in range(count)]
        if all(float(p).is_integer() for p in parts):
            vals = [int(v) for v in vals]
        return key, vals
    vals = [config.parse_set(f"{key}={v}")[1] for v in spec.split(",") if v.strip()]
    if not vals:
        raise GridError(f"--grid {item!r}: no values")
    return key, vals


@dataclass(frozen=True)
class Cell:
    values: tuple  # ((key, value), ...) in grid order
    cfg: config.Config
    seeds: int  # runs cfg.seed .. cfg.seed + seeds - 1

    @property
    def hash(self) -> str:
        """Identifies the cell: its configuration and its seed range. The ``ros`` section is left
        out: it configures the distributed runtime, which the batch simulator never reads."""
        simulated = {k: v for k, v in self.cfg.to_dict().items() if k != "ros"}
        d = dict(config=simulated, seeds=self.seeds)
        return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]

    @property
    def seed_list(self) -> list[int]:
        return [self.cfg.seed + i for i in range(self.seeds)]


def cells(base: config.Config, grid: list[tuple[str, list]], seeds: int) -> list[Cell]:
    """Every combination, validated before any work starts (a bad one names its values)."""
    out = []
    keys = [k for k, _ in grid]
    for combo in itertools.product(*[v for _, v in grid]):
        values = tuple(zip(keys, combo, strict=True))
        try:
            cfg = base.replace(**dict(values))
        except config.ConfigError as exc:
            raise GridError(f"grid cell {dict(values)}: {exc}") from None
        out.append(Cell(values, cfg, seeds))
    return out


TASK_RUNS = 600  # runs per batch: large enough for numpy, small enough to resume and show progress


def tasks(todo: list[Cell], max_runs: int = TASK_RUNS) -> list[list[Cell]]:
    """Group cells whose configurations differ only in the channel's p_fail and noise_var, in
    batches of about ``max_runs`` runs (at least one cell)."""
    groups: dict[str, list[Cell]] = {}
    for c in todo:
        key = c.cfg.replace(**dict.fromkeys(CHANNEL_KEYS, 0.0)).to_json()
        groups.setdefault(key, []).append(c)
    out = []
    for g in groups.values():
        per = max(1, max_runs // g[0].seeds)
        out += [g[i : i + per] for i in range(0, len(g), per)]
    return out


def run_task(cfgs: list[config.Config], seeds: list[int]) -> list[list[dict]]:
    """Run every (config, seed) of a task in one batch; returns rows per config. Picklable for
    workers."""
    from ..sim import batch

    base = cfgs[0]
    pf = np.repeat([c.channel.p_fail for c in cfgs], len(seeds))
    nv = np.repeat([c.channel.noise_var for c in cfgs], len(seeds))
    res = batch.simulate(base, np.tile(seeds, len(cfgs)), p_fail=pf, noise_var=nv)
    runs = res.summary()["runs"]
    return [runs[i * len(seeds) : (i + 1) * len(seeds)] for i in range(len(cfgs))]


def _worker_setup(parent: int, threads: int) -> None:
    """A sweep worker ends with the sweep, even after kill -9 of it, and uses its share of
    cores."""
    from ..processes import orphans

    orphans.die_with_parent(parent)
    import numba

    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def execute(
    work: list[list[Cell]], executor: str = "local", workers: int = 1, scheduler: str | None = None
):
    """Yield (cells, rows per cell) as tasks finish: local processes or an existing Dask
    cluster."""
    payload = [([c.cfg for c in group], group[0].seed_list) for group in work]
    if executor == "dask":
        from distributed import Client, as_completed

        with Client(scheduler) as client:
            futures = {
                client.submit(run_task, cfgs, seeds, pure=False): g
                for g, (cfgs, seeds) in zip(work, payload, strict=True)
            }
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        return
    if workers == 1:  # in this process: no pool to start, the kernel uses every core
        for group, (cfgs, seeds) in zip(work, payload, strict=True):
            yield group, run_task(cfgs, seeds)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import as_completed as finished

    threads = max(1, (os.cpu_count() or 1) // workers)
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_worker_setup,
        initargs=(os.getpid(), threads),
    )
    completed = False
    try:
        futures = {
            pool.submit(run_task, cfgs, seeds): g
            for g, (cfgs, seeds) in zip(work, payload, strict=True)
        }
        for fut in finished(futures):
            yield futures[fut], fut.result()
        completed = True
    finally:
        # interrupted: the batches in flight are lost anyway, so end their workers now
        end_pool(pool, now=not completed)


def end_pool(pool, now: bool) -> None:
    """Shut a process pool down; ``now``: its workers are terminated first (what they compute is
    lost anyway), so neither the shutdown nor the interpreter's exit waits for them."""
    if now:
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
    pool.shutdown(wait=True, cancel_futures=True)
    _reap_resource_tracker()


def _reap_resource_tracker() -> None:
    """End multiprocessing's resource tracker (the spawned pool started it) and wait for it: left
    to exit with us, it stays a zombie wherever PID 1 does not reap orphans, as in containers."""
    from multiprocessing import resource_tracker

    stop = getattr(resource_tracker._resource_tracker, "_stop", None)  # CPython 3.8+
    if stop is not None:
        stop()


def run(
    allcells: list[Cell],
    keys: list[str],
    out: str,
    workers: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
    on_progress=None,
    log=None,
) -> int:
    """Run the cells not yet complete in ``out`` (the sweep over grid ``keys``); returns the runs
    done this time. The file is locked, validated and repaired first (``results.ResultsFile``).
    ``on_progress(cells done now, cells to do now, runs done now)`` is called as batches finish."""
    log = log or (lambda s: print(s, file=sys.stderr))
    store = results.ResultsFile(out, keys, allcells, log=log)
    todo = [c for c in allcells if c.hash not in store.finished]
    log(
        f"sweep: {len(allcells)} cells x {allcells[0].seeds if allcells else 0} seeds; "
        f"{len(allcells) - len(todo)} already in {out}; {len(todo)} to run on {executor}"
    )
    done, runs = 0, 0
    try:
        for group, rows in execute(tasks(todo), executor, workers, scheduler):
            for cell, cell_rows in zip(group, rows, strict=True):
                store.add(cell, cell_rows)
            done += len(group)
            runs += sum(len(r) for r in rows)
            if on_progress:
                on_progress(done, len(todo), runs)
    finally:
        store.close()
    return runs


summarize = results.summarize
write_summary = results.write_summary
