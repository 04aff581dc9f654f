"""Statistics of sweep results: proportions with intervals, paired comparisons by seed, medians.

Rows come from ``results.rows`` (one per run, as written); ``Runs`` types them once. A diverged run
is no result: it is counted apart and left out of every proportion and median.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import metrics
from . import results


@dataclass(frozen=True)
class Proportion:
    k: int  # runs that split
    n: int  # runs that did not diverge
    diverged: int

    @property
    def p(self) -> float:
        return self.k / self.n if self.n else math.nan

    @property
    def ci(self) -> tuple[float, float]:
        return metrics.wilson_interval(self.k, self.n) if self.n else (math.nan, math.nan)

    def text(self) -> str:
        if not self.n:
            return f"no result ({self.diverged} diverged)"
        lo, hi = self.ci
        div = f", {self.diverged} diverged" if self.diverged else ""
        return f"{self.p:.2f} [{lo:.2f}, {hi:.2f}] ({self.k}/{self.n}{div})"


@dataclass(frozen=True)
class Paired:
    more: int  # seeds that split only in the first case
    fewer: int  # seeds that split only in the second
    n: int  # seeds with a result in both

    @property
    def p(self) -> float:
        return sign_test(self.more, self.fewer)

    def text(self) -> str:
        return (
            f"{self.more} vs {self.fewer} discordant seeds of {self.n} "
            f"(sign test p = {self.p:.3g})"
        )


def sign_test(more: int, fewer: int) -> float:
    """Two-sided exact sign test on discordant pairs: the p-value of ``more`` against ``fewer``."""
    from scipy.stats import binomtest

    return float(binomtest(more, more + fewer, 0.5).pvalue) if more + fewer else 1.0


def _value(text: str):
    if text in ("True", "False"):
        return text == "True"
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


class Runs:
    """Every run of a results file, typed, with selection by grid values."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.rows = [{k: _value(v) for k, v in row.items()} for _, row in results.rows(path)]
        for r in self.rows:
            r["seed"] = int(r["seed"])

    def select(self, **values) -> list[dict]:
        """The runs whose grid values equal ``values`` (dotted keys as ``__``-joined names)."""
        want = {k.replace("__", "."): v for k, v in values.items()}
        return [r for r in self.rows if all(_same(r.get(k), v) for k, v in want.items())]

    def values(self, key: str) -> list:
        return sorted({r[key] for r in self.rows}, key=lambda v: (str(type(v)), v))


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool):
        return abs(a - b) < 1e-12
    return a == b


def proportion(runs: list[dict]) -> Proportion:
    valid = [r for r in runs if not r["diverged"]]
    return Proportion(sum(not r["connected"] for r in valid), len(valid), len(runs) - len(valid))


def paired(first: list[dict], second: list[dict]) -> Paired:
    """Seed by seed: splits only in ``first`` against splits only in ``second``."""
    a = {r["seed"]: r for r in first if not r["diverged"]}
    b = {r["seed"]: r for r in second if not r["diverged"]}
    common = sorted(set(a) & set(b))
    more = sum(not a[s]["connected"] and b[s]["connected"] for s in common)
    fewer = sum(a[s]["connected"] and not b[s]["connected"] for s in common)
    return Paired(more, fewer, len(common))


def median(runs: list[dict], key: str) -> float:
    x = np.array([r[key] for r in runs if not r["diverged"] and r[key] is not None], dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else math.nan


def estimation_error(runs: list[dict]) -> float:
    """Median over runs of |mean final estimate - final lambda2|."""
    err = [
        abs(r["estimate_final"] - r["lambda2_final"])
        for r in runs
        if not r["diverged"] and r["estimate_final"] is not None
    ]
    return float(np.median(err)) if err else math.nan


def negative_first(runs: list[dict]) -> tuple[int, int]:
    """(splits that followed a negative estimate, splits)."""
    split = [r for r in runs if not r["diverged"] and not r["connected"]]
    return sum(bool(r["negative_before_split"]) for r in split), len(split)


def pattern(before: list[dict], after: list[dict]) -> tuple[int, int]:
    """(seeds connected in ``before`` and split in ``after``, seeds with a result in both): how
    often one run shows the paper's pattern (connected at 0.3, lost at 0.4)."""
    a = {r["seed"]: r for r in before if not r["diverged"]}
    b = {r["seed"]: r for r in after if not r["diverged"]}
    common = set(a) & set(b)
    return sum(a[s]["connected"] and not b[s]["connected"] for s in common), len(common)


def tolerated(curve: list[tuple[float, Proportion]]) -> float:
    """The largest p_fail up to which every point's upper 95 % bound stays within the undisturbed
    (first point's) upper bound."""
    if not curve:
        return math.nan
    limit = curve[0][1].ci[1]
    best = curve[0][0]
    for p_fail, prop in curve:
        if not prop.n or prop.ci[1] > limit + 1e-12:
            break
        best = p_fail
    return best
