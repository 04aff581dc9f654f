"""Run metrics shared by the batch simulator, the reference and (later) the monitor's records."""

from __future__ import annotations

import math

import numpy as np

CONNECTED_TOL = 1e-9  # lambda2 above this counts as connected
HF_CUTOFF_HZ = 10.0  # the paper's actuator bandwidth, 10 rad/s ~ its spectrum's 10 Hz mark


def finite_or_none(x) -> float | None:
    """A metric for JSON: a float, or None where it is undefined (NaN, e.g. the spectrum of a zero u^c)."""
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
    # The bounds are exactly 0 (no successes) and 1 (all successes); don't let rounding say otherwise.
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
    """(frequencies [Hz], one-sided periodogram |DFT|^2 summed over every channel) of ``u (T, ...)``."""
    n = u.shape[0]
    spec = (np.abs(np.fft.rfft(u.reshape(n, -1), axis=0)) ** 2).sum(axis=1)
    return np.fft.rfftfreq(n, dt), spec


def hf_ratio_from_fft(u: np.ndarray, dt: float, cutoff: float = HF_CUTOFF_HZ) -> float:
    """Share of the power of ``u (T, ...)`` above ``cutoff`` Hz, from the periodogram (DC included
    in the total). Every channel (robot, axis) contributes its own power."""
    n = u.shape[0]
    _, spec = power_spectrum(u, dt)
    k = low_bins(n, dt, cutoff)
    low = spec[0] + 2.0 * spec[1 : k + 1].sum()
    if k == n // 2 and n % 2 == 0 and k > 0:
        low -= spec[k]  # the Nyquist bin has no mirror
    total = n * float(np.sum(u * u))
    return float("nan") if total <= 0.0 else float(max(0.0, 1.0 - low / total))


class StreamingHF:
    """The same ratio as ``hf_ratio_from_fft``, accumulated block by block without storing the series:
    only the DFT bins at or below the cutoff are needed (Parseval gives the total)."""

    def __init__(
        self, steps: int, dt: float, shape: tuple, block: int = 256, cutoff: float = HF_CUTOFF_HZ
    ):
        self.n = steps
        self.k = low_bins(steps, dt, cutoff)
        self.block = block
        self.re = np.zeros((int(np.prod(shape)), self.k + 1))
        self.im = np.zeros_like(self.re)
        self.energy = np.zeros(int(np.prod(shape)))
        self.shape = shape
        self.buf = np.zeros((block, int(np.prod(shape))))
        self.fill = 0
        self.t0 = 0

    def add(self, u: np.ndarray) -> None:
        self.buf[self.fill] = u.reshape(-1)
        self.fill += 1
        if self.fill == self.block:
            self._flush()

    def _flush(self) -> None:
        if not self.fill:
            return
        t = self.t0 + np.arange(self.fill)
        ang = 2.0 * np.pi * np.outer(t, np.arange(self.k + 1)) / self.n
        chunk = self.buf[: self.fill]
        self.re += chunk.T @ np.cos(ang)
        self.im -= chunk.T @ np.sin(ang)
        self.energy += np.einsum("ti,ti->i", chunk, chunk)
        self.t0 += self.fill
        self.fill = 0

    def ratio(self, axes_per_run: int) -> np.ndarray:
        """Ratio per leading group of ``axes_per_run`` channels (e.g. N robots x 2 axes per run)."""
        self._flush()
        power = self.re**2 + self.im**2
        low = power[:, 0] + 2.0 * power[:, 1:].sum(axis=1)
        if self.k == self.n // 2 and self.n % 2 == 0 and self.k > 0:
            low -= power[:, self.k]
        low = low.reshape(-1, axes_per_run).sum(axis=1)
        total = self.n * self.energy.reshape(-1, axes_per_run).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0.0, np.maximum(0.0, 1.0 - low / total), np.nan)
