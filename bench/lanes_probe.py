"""Issue 31's first step: is the law faster with runs in SIMD lanes? A prototype on the law alone.

The same per-step arithmetic as ``core.law.robot_law`` on a clean radio (edge weights, the
estimator's Laplacian sums, the consensus PI, the connectivity pull and gain, the formation terms,
forward Euler; no obstacles, radio, monitor or spectrum) for R runs of N robots, in these layouts:

- ``scalar``: runs outermost (today's kernel: ``team.p[r, i, c]``), one run's robots at a time;
- ``lanes``: runs innermost (``p[i, c, r]``), every loop over runs innermost and branch-free, so
  LLVM can evaluate 4 runs per AVX2 instruction; with ``math.exp`` (a call per lane: numba here
  has no SVML) and with ``exp_poly``, a branch-free polynomial that vectorises;
- ``blocks``: blocks of BLOCK runs in lanes (``p[b, i, c, l]``), each block advanced through all
  its steps while its state is in L1; the lane count passed at run time, or fixed at compile
  time (``constant``: a closure constant, a constant trip count for LLVM).

Prints one JSON line: ns of CPU per robot-step (one thread) for each, and the largest difference
of the lanes' final state from the scalar one (the same equations, so rounding only); with
``--asm``, how many double-precision arithmetic instructions of each compiled step are packed
(several runs at once) and how many scalar.

    python bench/lanes_probe.py [--runs 256] [--robots 5] [--steps 1000] [--asm]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import time

import numba
import numpy as np

RANGE, S2, DT = 16.0, 16.0**2 / (2.0 * math.log(5.0)), 1e-3
K1, K2, K3, GAMMA, KP, KI, KAPPA, EPS, FORM = 6.0, 1.2, 12.0, 25.0, 5.0, 2.0, 10.0, 0.1, 1.0
jit = numba.njit(error_model="numpy", fastmath=False)  # not cached: --asm reads fresh code


@jit
def exp_poly(x):
    """e^x for x in [-2, 0] (the weights in range: x = -d^2 / 2 sigma^2 >= ln 0.2), branch-free:
    Taylor of e^(x/16) to degree 10, squared four times (relative error ~1e-15)."""
    y = x * 0.0625
    s = 1.0 / 3628800.0  # Horner written out: a loop here would keep the lanes' loop scalar
    s = s * y + 1.0 / 362880.0
    s = s * y + 1.0 / 40320.0
    s = s * y + 1.0 / 5040.0
    s = s * y + 1.0 / 720.0
    s = s * y + 1.0 / 120.0
    s = s * y + 1.0 / 24.0
    s = s * y + 1.0 / 6.0
    s = s * y + 0.5
    s = s * y + 1.0
    s = s * y + 1.0
    s = s * s
    s = s * s
    s = s * s
    return s * s


@jit
def _csch2(x):
    s = math.sinh(min(max(x, -50.0), 50.0))
    return 1.0 / (s * s)


@jit
def scalar(p, nu, z, w, off, steps):
    """Runs outermost: p (R, N, 2), nu (R, N), z, w (R, N, 2), off (R, N, 2)."""
    n_runs, n = nu.shape
    a = np.zeros((n, n))
    rates = np.zeros((n, 7))
    for r in range(n_runs):
        for _ in range(steps):
            for i in range(n):
                for j in range(n):
                    dx = p[r, i, 0] - p[r, j, 0]
                    dy = p[r, i, 1] - p[r, j, 1]
                    d2 = dx * dx + dy * dy
                    a[i, j] = math.exp(-d2 / (2.0 * S2)) if 0.0 < d2 <= RANGE * RANGE else 0.0
            for i in range(n):
                lam = (K3 / K2) * (1.0 - z[r, i, 1])
                g = _csch2(lam - EPS)
                l_nu = l_z1 = l_z2 = l_w1 = l_w2 = px = py = cx = cy = 0.0
                for j in range(n):
                    aij = a[i, j]
                    dnu = nu[r, i] - nu[r, j]
                    l_nu += aij * dnu
                    l_z1 += aij * (z[r, i, 0] - z[r, j, 0])
                    l_z2 += aij * (z[r, i, 1] - z[r, j, 1])
                    l_w1 += aij * (w[r, i, 0] - w[r, j, 0])
                    l_w2 += aij * (w[r, i, 1] - w[r, j, 1])
                    wgt = aij * dnu * dnu
                    dx = p[r, i, 0] - p[r, j, 0]
                    dy = p[r, i, 1] - p[r, j, 1]
                    px += wgt * dx
                    py += wgt * dy
                    cx += aij * (dx - (off[r, i, 0] - off[r, j, 0]))
                    cy += aij * (dy - (off[r, i, 1] - off[r, j, 1]))
                k = -(KAPPA / S2) * g
                s1 = nu[r, i]
                rates[i, 0] = k * px - FORM * cx
                rates[i, 1] = k * py - FORM * cy
                rates[i, 2] = -K1 * z[r, i, 0] - K2 * l_nu - K3 * (z[r, i, 1] - 1.0) * s1
                rates[i, 3] = GAMMA * (s1 - z[r, i, 0]) - KP * l_z1 + KI * l_w1
                rates[i, 4] = GAMMA * (s1 * s1 - z[r, i, 1]) - KP * l_z2 + KI * l_w2
                rates[i, 5] = -KI * l_z1
                rates[i, 6] = -KI * l_z2
            for i in range(n):
                p[r, i, 0] += DT * rates[i, 0]
                p[r, i, 1] += DT * rates[i, 1]
                nu[r, i] += DT * rates[i, 2]
                z[r, i, 0] += DT * rates[i, 3]
                z[r, i, 1] += DT * rates[i, 4]
                w[r, i, 0] += DT * rates[i, 5]
                w[r, i, 1] += DT * rates[i, 6]


def make_lane_step(exp, block: int = 0):
    """One Euler step of every lane of arrays with runs last. ``block`` > 0 fixes the lane count
    at compile time (a closure constant), so LLVM sees a constant trip count."""

    @jit
    def step(p, nu, z, w, off, a, rates, g):
        n = nu.shape[0]
        n_runs = block if block > 0 else nu.shape[1]
        for i in range(n):
            for j in range(n):
                for r in range(n_runs):
                    dx = p[i, 0, r] - p[j, 0, r]
                    dy = p[i, 1, r] - p[j, 1, r]
                    d2 = dx * dx + dy * dy
                    inside = 0.0 < d2 <= RANGE * RANGE
                    e = exp(max(-d2 / (2.0 * S2), -2.0) if inside else 0.0)
                    a[i, j, r] = e if inside else 0.0
        for i in range(n):
            for r in range(n_runs):
                g[r] = _csch2((K3 / K2) * (1.0 - z[i, 1, r]) - EPS)
            rt = rates[i]
            rt[:] = 0.0
            for j in range(n):
                for r in range(n_runs):
                    aij = a[i, j, r]
                    dnu = nu[i, r] - nu[j, r]
                    dx = p[i, 0, r] - p[j, 0, r]
                    dy = p[i, 1, r] - p[j, 1, r]
                    wgt = aij * dnu * dnu
                    rt[0, r] += -(KAPPA / S2) * g[r] * wgt * dx - FORM * aij * (
                        dx - (off[i, 0, r] - off[j, 0, r])
                    )
                    rt[1, r] += -(KAPPA / S2) * g[r] * wgt * dy - FORM * aij * (
                        dy - (off[i, 1, r] - off[j, 1, r])
                    )
                    rt[2, r] += -K2 * aij * dnu
                    rt[3, r] += -KP * aij * (z[i, 0, r] - z[j, 0, r])
                    rt[3, r] += KI * aij * (w[i, 0, r] - w[j, 0, r])
                    rt[4, r] += -KP * aij * (z[i, 1, r] - z[j, 1, r])
                    rt[4, r] += KI * aij * (w[i, 1, r] - w[j, 1, r])
                    rt[5, r] += -KI * aij * (z[i, 0, r] - z[j, 0, r])
                    rt[6, r] += -KI * aij * (z[i, 1, r] - z[j, 1, r])
            for r in range(n_runs):
                s1 = nu[i, r]
                rt[2, r] += -K1 * z[i, 0, r] - K3 * (z[i, 1, r] - 1.0) * s1
                rt[3, r] += GAMMA * (s1 - z[i, 0, r])
                rt[4, r] += GAMMA * (s1 * s1 - z[i, 1, r])
        for i in range(n):
            for r in range(n_runs):
                p[i, 0, r] += DT * rates[i, 0, r]
                p[i, 1, r] += DT * rates[i, 1, r]
                nu[i, r] += DT * rates[i, 2, r]
                z[i, 0, r] += DT * rates[i, 3, r]
                z[i, 1, r] += DT * rates[i, 4, r]
                w[i, 0, r] += DT * rates[i, 5, r]
                w[i, 1, r] += DT * rates[i, 6, r]

    return step


def make_lanes(exp):
    step = make_lane_step(exp)

    @jit
    def lanes(p, nu, z, w, off, steps):
        """All runs in lanes, innermost: p (N, 2, R), nu (N, R), z, w (N, 2, R), off (N, 2, R)."""
        n, n_runs = nu.shape
        a = np.zeros((n, n, n_runs))
        rates = np.zeros((n, 7, n_runs))
        g = np.zeros(n_runs)
        for _ in range(steps):
            step(p, nu, z, w, off, a, rates, g)

    return lanes, step


def make_blocks(exp, width: int, constant: bool):
    step = make_lane_step(exp, width if constant else 0)

    @jit
    def blocks(p, nu, z, w, off, steps):
        """Blocks of ``width`` runs in lanes, blocks outermost: p (B, N, 2, width), nu (B, N,
        width), ...; each block's state stays in L1 through all its steps."""
        n = nu.shape[1]
        a = np.zeros((n, n, width))
        rates = np.zeros((n, 7, width))
        g = np.zeros(width)
        for b in range(nu.shape[0]):
            for _ in range(steps):
                step(p[b], nu[b], z[b], w[b], off[b], a, rates, g)

    return blocks, step


@jit
def _exp(x):
    return math.exp(x)


BLOCK = 8  # two AVX2 registers of doubles per operation
LAYOUTS = {  # name: (driver, its step, lanes per block; 0 = every run in one set of lanes)
    "lanes_math_exp": (*make_lanes(_exp), 0),
    "lanes_exp_poly": (*make_lanes(exp_poly), 0),
    f"blocks{BLOCK}_exp_poly": (*make_blocks(exp_poly, BLOCK, constant=False), BLOCK),
    f"blocks{BLOCK}_constant_exp_poly": (*make_blocks(exp_poly, BLOCK, constant=True), BLOCK),
}
ARITH = re.compile(r"\bv?(?:add|sub|mul|div|max|min|sqrt|f[n]?m(?:add|sub)\d*)([ps])d\b")


def to_lanes(x: np.ndarray, width: int) -> np.ndarray:
    """(R, ...) -> (..., R), or with blocks (R, ...) -> (R / width, ..., width)."""
    if width == 0:
        return np.ascontiguousarray(np.moveaxis(x, 0, -1))
    blocks = x.reshape(x.shape[0] // width, width, *x.shape[1:])
    return np.ascontiguousarray(np.moveaxis(blocks, 1, -1))


def from_lanes(x: np.ndarray, width: int) -> np.ndarray:
    if width == 0:
        return np.moveaxis(x, -1, 0)
    blocks = np.moveaxis(x, -1, 1)
    return blocks.reshape(blocks.shape[0] * width, *blocks.shape[2:])


def double_ops(fn) -> dict:
    """Packed and scalar double-precision arithmetic instructions in fn's compiled assembly."""
    asm = "".join(fn.inspect_asm().values())
    kinds = ARITH.findall(asm)
    return {"packed": kinds.count("p"), "scalar": kinds.count("s")}


def start(n_runs: int, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(n) / n
    ring = 5.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    p = ring + rng.normal(scale=0.5, size=(n_runs, n, 2))
    nu = rng.uniform(0.1, 1.0, (n_runs, n))
    z = np.stack([nu, nu * nu], axis=-1) * 0.5
    return p, nu, z, np.zeros((n_runs, n, 2)), np.broadcast_to(ring, (n_runs, n, 2)).copy()


def cpu_ns(fn, arrays, steps, robot_steps) -> float:
    fn(*[x.copy() for x in arrays], 2)  # compiled before timing
    t0 = time.process_time()
    fn(*arrays, steps)
    return (time.process_time() - t0) / robot_steps * 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=256)
    parser.add_argument("--robots", type=int, default=5)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument(
        "--asm", action="store_true", help="also count packed and scalar double arithmetic"
    )
    args = parser.parse_args()
    numba.set_num_threads(1)
    state = start(args.runs, args.robots)
    robot_steps = args.runs * args.robots * args.steps
    out = {"runs": args.runs, "robots": args.robots, "steps": args.steps}
    ref = [x.copy() for x in state]
    out["scalar_ns"] = round(cpu_ns(scalar, ref, args.steps, robot_steps), 1)
    for name, (fn, _, width) in LAYOUTS.items():
        if width and args.runs % width:
            parser.error(f"--runs must be a multiple of {width} for {name}")
        lanes = [to_lanes(x, width) for x in state]
        out[f"{name}_ns"] = round(cpu_ns(fn, lanes, args.steps, robot_steps), 1)
        pairs = zip((from_lanes(x, width) for x in lanes), ref, strict=True)
        diff = max(float(np.max(np.abs(a - b) / (1.0 + np.abs(b)))) for a, b in pairs)
        out[f"{name}_max_rel_diff"] = float(f"{diff:.2g}")
        out[f"{name}_speedup"] = round(out["scalar_ns"] / out[f"{name}_ns"], 2)
    if args.asm:
        fns = {"scalar": scalar} | {name: step for name, (_, step, _) in LAYOUTS.items()}
        out["double_ops"] = {name: double_ops(fn) for name, fn in fns.items()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
