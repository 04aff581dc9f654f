"""The results file of a sweep: one CSV row per run, appended a whole cell at a time, resumable.

A reader can trust it:
- one writer at a time: an exclusive lock for the whole sweep, held on a file of the user's private
  state directory named after the results file's real path (nothing is left beside the results);
- on resume every row is parsed (streaming, never the whole file at once); a torn last line (a kill
  in the middle of a write) and the rows of cells left short by an interrupted run are removed by
  rewriting the file under a temporary name and renaming it, and those cells run again; a malformed
  row anywhere else is refused with its line number;
- a cell of this sweep's grid values written with other fixed settings (another ``--duration``,
  say: a different configuration hash) is refused, so two cells never pass as one; so is a run
  written twice (one seed of one cell on two rows) and a metric that is not a finite number (the
  writer leaves a missing value empty); blank lines (line endings converted twice) are skipped;
- a run whose state went non-finite has ``diverged = True`` and no metrics; summaries count it
  apart and leave it out of P(disconnect).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .. import files
from ..core import metrics
from ..errors import ConnMaintError

METRICS = ("diverged", "connected", *metrics.METRIC_FIELDS, "negative_before_split")
BOOLEAN = ("connected", "negative_before_split")  # True, False, or empty for a diverged run


class ResultsError(ConnMaintError):
    """The results file cannot be used: locked, malformed, or made by another sweep."""


def header(grid_keys: list[str]) -> list[str]:
    return ["config_hash", *grid_keys, "seed", *METRICS]


def _lock(path: Path) -> files.OutputLock:
    """The results file's lock for the sweep's life, on the file itself (its directory entry,
    and its inode once it exists: two hard-linked names are one file)."""
    try:
        return files.OutputLock(path, "results file")
    except files.OutputFileError:
        raise ResultsError(
            f"{path}: another sweep is writing it (its lock is held); wait for it or use another "
            "--out"
        ) from None


def torn_tail(path: str | Path) -> bool:
    """True when the file does not end with a line break: its last line was cut mid-write."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        if fh.tell() == 0:
            return False
        fh.seek(-1, 2)
        return fh.read(1) != b"\n"


def rows(path: str | Path, fields: list[str] | None = None) -> Iterator[tuple[int, dict]]:
    """(line number, row) of every complete row of a results file, streamed. A torn last line is
    not yielded, blank lines are skipped; a row with the wrong number of fields, or a file that is
    not CSV text, is a ResultsError."""
    torn = torn_tail(files.check_regular(path, "results file"))
    try:
        yield from _rows(path, fields, torn)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ResultsError(
            f"{path}: not a results table (not CSV text: {exc}); use another --out"
        ) from None


def _rows(path, fields, torn: bool) -> Iterator[tuple[int, dict]]:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        head = next(reader, None)
        if head is None:
            return
        if fields is not None and head != fields:
            raise ResultsError(
                f"{path}: its columns {head[:12]} are not this sweep's {fields[:12]}; use another "
                "--out or the same --grid keys"
            )
        pending = None
        for values in reader:
            if not values:
                continue  # a blank line: "\r\r\n" endings read as a row and an empty one
            if pending is not None:
                yield _row(path, head, *pending)
            pending = (reader.line_num, values)
        if pending is not None and not torn:
            yield _row(path, head, *pending)


def _row(path, head: list[str], line: int, values: list[str]) -> tuple[int, dict]:
    if len(values) != len(head):
        raise ResultsError(f"{path}: line {line} has {len(values)} fields, not {len(head)}")
    return line, dict(zip(head, values, strict=True))


class ResultsFile:
    """Append-only CSV of one row per run for the cells of one sweep (see the module docstring)."""

    def __init__(self, path: str | Path, grid_keys: list[str], cells=(), log=None):
        self.path = Path(path)
        self.fields = header(grid_keys)
        self.log = log or (lambda s: print(s, file=sys.stderr))
        self._lock = _lock(self.path)  # before the file is read: the lock guards the resume too
        try:
            self.finished = self._resume({c.hash: c for c in cells}, grid_keys)
            new = not self.path.exists() or self.path.stat().st_size == 0
            self.fh = open(self.path, "a", newline="")  # noqa: SIM115 - closed in close()
            self._lock_inode()
            if new:
                self.fh.write(_csv_line(self.fields))
                self._sync()
        except BaseException:
            self._lock.release()
            raise

    def _lock_inode(self) -> None:
        """Also lock the file as it is now (made by this sweep, or rewritten by a repair)."""
        try:
            self._lock.add(self.path)
        except files.OutputFileError:
            raise ResultsError(
                f"{self.path}: another sweep is writing it under another name (a hard link); "
                "wait for it or use another --out"
            ) from None

    def _resume(self, cells: dict, grid_keys: list[str]) -> set[str]:
        """The hashes of this sweep's cells that the file holds complete; repairs what it must."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return set()
        seeds: dict[str, set[int]] = {}
        by_values = {tuple(str(v) for _, v in c.values): h for h, c in cells.items()}
        once = _Once(self.path)
        for line, row in rows(self.path, self.fields):
            h = row["config_hash"]
            _check_row(self.path, line, row)
            once.check(line, row)
            values = tuple(row[k] for k in grid_keys)
            if h not in cells and values in by_values:
                shown = dict(zip(grid_keys, values, strict=True))
                raise ResultsError(
                    f"{self.path}: line {line} holds a cell with this sweep's values {shown} but "
                    "other fixed settings (another configuration hash): use another --out"
                )
            seeds.setdefault(h, set()).add(int(row["seed"]))
        finished = {h for h, s in seeds.items() if h in cells and s == set(cells[h].seed_list)}
        short = {h for h in seeds if h in cells and h not in finished}
        torn = torn_tail(self.path)
        if short or torn:
            self._rewrite_without(short)
            self.log(
                f"sweep: repaired {self.path}: "
                + ("dropped a torn last line; " if torn else "")
                + f"{len(short)} cell(s) left short by an interrupted run will run again"
            )
        return finished

    def _rewrite_without(self, drop: set[str]) -> None:
        """The file without the rows of ``drop`` and without a torn last line (temporary +
        rename)."""
        with files.atomic_open(self.path, "w", newline="") as out:
            out.write(_csv_line(self.fields))
            for _, row in rows(self.path, self.fields):
                if row["config_hash"] not in drop:
                    out.write(_csv_line([row[f] for f in self.fields]))
        self._lock_inode()  # the file is another inode now

    def add(self, cell, results: list[dict]) -> None:
        """All rows of a cell in one write, synced (resume validates and repairs a torn one)."""
        buf = io.StringIO()
        w = csv.writer(buf)
        for r in results:
            values = ["" if r[m] is None else r[m] for m in METRICS]
            w.writerow([cell.hash, *[v for _, v in cell.values], r["seed"], *values])
        self.fh.write(buf.getvalue())
        self._sync()

    def _sync(self) -> None:
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        with contextlib.suppress(AttributeError):
            self.fh.close()
        if self._lock is not None:
            self._lock.release()
            self._lock = None


def _csv_line(values) -> str:
    buf = io.StringIO()
    csv.writer(buf).writerow(values)
    return buf.getvalue()


class _Once:
    """Each run (a seed of a cell) is on one row: a second one would be counted twice."""

    def __init__(self, path):
        self.path, self.seen = path, {}

    def check(self, line: int, row: dict) -> None:
        key = (row["config_hash"], row["seed"])
        first = self.seen.setdefault(key, line)
        if first != line:
            raise ResultsError(
                f"{self.path}: line {line} repeats the run of seed {row['seed']} of cell "
                f"{row['config_hash']} (line {first}); a run must be on one row: remove one"
            )


def _check_row(path, line: int, row: dict) -> None:
    """Every field of a row parses as what it is; metrics are finite numbers or empty."""
    try:
        int(row["seed"])
        if len(row["config_hash"]) != 12 or not all(
            ch in "0123456789abcdef" for ch in row["config_hash"]
        ):
            raise ValueError("config_hash")
        if row["diverged"] not in ("True", "False"):
            raise ValueError("diverged")
        for m in BOOLEAN:
            if row[m] not in ("True", "False", ""):
                raise ValueError(m)
        numeric = [m for m in METRICS if m not in BOOLEAN and m != "diverged" and row[m] != ""]
        for m in numeric:
            if not math.isfinite(float(row[m])):
                raise ValueError(f"{m} = {row[m]} is not a finite number")
    except ValueError as exc:
        raise ResultsError(f"{path}: line {line} does not parse ({exc})") from None


def _number(text: str) -> float:
    return float(text) if text != "" else math.nan


def summarize(path: str | Path, grid_keys: list[str]) -> list[dict]:
    """Per cell: runs, diverged, P(disconnect) over the runs that did not diverge with its 95 %
    Wilson interval, min lambda2 and estimation error statistics (None where no run is left)."""
    cells: dict[str, dict] = {}
    once = _Once(path)
    for line, row in rows(path):
        _check_row(path, line, row)
        once.check(line, row)
        c = cells.setdefault(
            row["config_hash"],
            dict(
                values={k: row[k] for k in grid_keys}, runs=0, diverged=0, split=0, ml2=[], err=[]
            ),
        )
        c["runs"] += 1
        if row["diverged"] == "True":
            c["diverged"] += 1
            continue
        c["split"] += row["connected"] != "True"
        c["ml2"].append(_number(row["min_lambda2"]))
        c["err"].append(abs(_number(row["estimate_final"]) - _number(row["lambda2_final"])))
    return [_cell_summary(h, c) for h, c in cells.items()]


def _stat(x: list[float], f):
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    return float(f(a)) if len(a) else None


def _cell_summary(h: str, c: dict) -> dict:
    n = c["runs"] - c["diverged"]
    lo, hi = metrics.wilson_interval(c["split"], n)
    return dict(
        config_hash=h,
        **c["values"],
        runs=c["runs"],
        diverged=c["diverged"],
        p_disconnect=c["split"] / n if n else None,
        ci95_lo=lo if n else None,
        ci95_hi=hi if n else None,
        min_lambda2_mean=_stat(c["ml2"], np.mean),
        min_lambda2_q05=_stat(c["ml2"], lambda a: np.quantile(a, 0.05)),
        min_lambda2_median=_stat(c["ml2"], np.median),
        est_err_mean=_stat(c["err"], np.mean),
        est_err_median=_stat(c["err"], np.median),
        est_err_q95=_stat(c["err"], lambda a: np.quantile(a, 0.95)),
    )


def write_summary(path: str | Path, keys: list[str]) -> tuple[list[dict], str]:
    """``summarize`` written next to the results as ``<name>_summary.csv`` (temporary + rename);
    returns (rows, its path)."""
    table = summarize(path, keys)
    dest = os.path.splitext(str(path))[0] + "_summary.csv"
    if table:
        with files.atomic_open(dest, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(table[0]))
            w.writeheader()
            w.writerows({k: "" if v is None else v for k, v in r.items()} for r in table)
    return table, dest
