"""The spectrum of u^c alone, per robot-step: the kernel's moments per chunk (``kernel.Spectrum``)
against the direct DFT it replaced (every bin updated every step), N = 5, 50 000 steps and 51
bins as at the paper's dt = 1e-4. CPU time on one thread; prints one JSON line.

    python bench/spectrum_probe.py
"""

import json
import time

import numba
import numpy as np

from conn_maint.core import law
from conn_maint.sim import kernel

N, STEPS, BINS = 5, 50_000, 51


@numba.njit
def moments(out, spec, sp, steps):
    for k in range(steps):
        t = k % sp.chunk
        kernel._spectrum_add(t, out, spec, sp)
        if t == sp.chunk - 1:
            kernel._spectrum_flush(k // sp.chunk, spec, sp)


@numba.njit
def direct(out, re, im, energy, cos, sin, steps):
    """The previous kernel's loop: every bin of every channel each step, twiddles by row."""
    for k in range(steps):
        tw_c, tw_s = cos[k % cos.shape[0]], sin[k % cos.shape[0]]
        for i in range(out.shape[0]):
            for c in range(2):
                u = out[i, law.UC_X + c]
                energy[i, c] += u * u
                re_ic, im_ic = re[i, c], im[i, c]
                for q in range(re.shape[2]):
                    re_ic[q] += u * tw_c[q]
                    im_ic[q] -= u * tw_s[q]


def cpu_ns(fn, *args) -> float:
    fn(*args[:-1], 100)  # compiled before timing
    t = time.process_time()
    fn(*args)
    return (time.process_time() - t) / (STEPS * N) * 1e9


def main() -> None:
    sp = kernel.spectrum_plan(STEPS, BINS)
    out = np.random.default_rng(0).normal(size=(N, law.OUT_LEN))
    bins = np.zeros((N, 2, BINS)), np.zeros((N, 2, BINS)), np.zeros((N, 2))
    spec = (*bins, np.zeros((N, 2, kernel.MOMENTS)))
    angle = 2 * np.pi * np.outer(np.arange(500), np.arange(BINS)) / STEPS
    twiddles = np.cos(angle), np.sin(angle)
    figures = dict(
        chunk=sp.chunk,
        moments_ns=round(cpu_ns(moments, out, spec, sp, STEPS), 1),
        direct_ns=round(cpu_ns(direct, out, *bins, *twiddles, STEPS), 1),
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
