"""Run metrics shared by the batch simulator, the reference and the summaries of recordings."""

from __future__ import annotations

import math

import numpy as np

CONNECTED_TOL = 1e-9  # lambda2 above this counts as connected
NEGATIVE_WINDOW = 0.5  # [s] a split "follows a negative estimate" if one was < 0 this long before
HF_CUTOFF_HZ = 10.0  # the paper's actuator bandwidth, 10 rad/s ~ its spectrum's 10 Hz mark
# The per-run figures every summary and results file carries (besides seed, diverged, connected
# and negative_before_split); None in each for a diverged run.
METRIC_FIELDS = (
    "min_lambda2",
    "t_disconnect",
    "lambda2_final",
    "estimate_final",
    "formation_error_final",
    "hf_power_ratio",
    "estimate_spread_mean",
)


def finite_or_none(x) -> float | None:
    """A metric for JSON: a float, or None where it is undefined (NaN, e.g. the spectrum of a zero
    u^c)."""
    x = float(x)
    return x if math.isfinite(x) else None


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95 % Wilson score interval for a binomial proportion (well-behaved at 0 and n)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # The bounds are exactly 0 (no successes) and 1 (all successes); don't let rounding say
    # otherwise.
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def formation_error(p: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """RMS over robots of the formation error up to translation, for ``p (..., N, 2)``."""
    e = p - offsets
    e = e - e.mean(axis=-2, keepdims=True)
    return np.sqrt(np.mean(np.sum(e * e, axis=-1), axis=-1))


def low_bins(steps: int, dt: float, cutoff: float = HF_CUTOFF_HZ) -> int:
    """Index of the highest DFT bin at or below ``cutoff`` for a record of ``steps`` samples."""
    return min(int(math.floor(cutoff * steps * dt + 1e-9)), steps // 2)


def power_spectrum(u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies [Hz], one-sided periodogram |DFT|^2 summed over every channel) of ``u (T,
    ...)``."""
    n = u.shape[0]
    spec = (np.abs(np.fft.rfft(u.reshape(n, -1), axis=0)) ** 2).sum(axis=1)
    return np.fft.rfftfreq(n, dt), spec


def hf_ratio_from_fft(u: np.ndarray, dt: float, cutoff: float = HF_CUTOFF_HZ) -> float:
    """Share of the power of ``u (T, ...)`` above ``cutoff`` Hz, from the periodogram (DC included
    in the total). Every channel (robot, axis) contributes its own power."""
    n = u.shape[0]
    _, spec = power_spectrum(u, dt)
    low = float(_low_power(spec, n, low_bins(n, dt, cutoff)))
    total = n * float(np.sum(u * u))
    return float("nan") if total <= 0.0 else float(max(0.0, 1.0 - low / total))


def _low_power(power: np.ndarray, n: int, k: int) -> np.ndarray:
    """Power at or below bin k of a length-n record from the one-sided bins 0..k (last axis)."""
    low = power[..., 0] + 2.0 * power[..., 1 : k + 1].sum(axis=-1)
    if k == n // 2 and n % 2 == 0 and k > 0:
        low = low - power[..., k]  # the Nyquist bin has no mirror
    return low


def hf_ratio_from_bins(re, im, energy, steps: int, dt: float) -> np.ndarray:
    """``hf_ratio_from_fft`` per run from accumulated DFT bins: ``re, im (R, N, 2, B)`` of bins
    0..B-1 (B - 1 = low_bins), ``energy (R, N, 2)`` the sum of squares (Parseval gives the
    total)."""
    k = re.shape[-1] - 1
    low = _low_power(re**2 + im**2, steps, k).reshape(len(re), -1).sum(axis=1)
    total = steps * energy.reshape(len(energy), -1).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, np.maximum(0.0, 1.0 - low / total), np.nan)


def p_disconnect(runs: list[dict]) -> dict:
    """P(disconnect) of run summaries with its 95 % Wilson interval. Diverged runs (non-finite
    state) are no result: they are counted on their own and left out of the proportion."""
    diverged = sum(bool(r.get("diverged")) for r in runs)
    valid = [r for r in runs if not r.get("diverged")]
    n = len(valid)
    k = sum(not r["connected"] for r in valid)
    lo, hi = wilson_interval(k, n)
    return dict(
        estimate=k / n if n else None, ci95=[lo, hi], disconnected=k, runs=n, diverged=diverged
    )
