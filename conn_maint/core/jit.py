"""The one compilation setting of the package's hot equations (numba).

``jit`` compiles a function of scalars and small arrays to machine code once and caches it on disk
(``cache=True``): in ``__pycache__`` beside the source when that is writable (a source checkout, a
colcon or pip install into a writable prefix), otherwise in numba's user-wide cache directory, or
in ``NUMBA_CACHE_DIR`` when it is set (docs/BENCHMARKS.md, "Compiled engine").
``error_model="numpy"`` gives IEEE results (inf, nan) where plain Python would raise, as the numpy
core did; no fastmath, so the compiled arithmetic rounds as the plain-Python reference does.
"""

from __future__ import annotations

import numba

jit = numba.njit(cache=True, nogil=True, error_model="numpy")
# For the few-line helpers of the hot loop: inlined into their callers at numba's level, so the
# call (and its tuple of parameters) disappears; larger functions stay calls (inlining them
# everywhere was measured slower).
inline_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
parallel_jit = numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
prange = numba.prange
