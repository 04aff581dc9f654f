"""The one compilation setting of the package's hot equations (numba).

``jit`` compiles a function of scalars and small arrays to machine code once and caches it on disk
(``cache=True``): in ``__pycache__`` beside the source when that is writable (a source checkout, a
colcon or pip install into a writable prefix), otherwise in numba's user-wide cache directory, or
in ``NUMBA_CACHE_DIR`` when it is set (docs/BENCHMARKS.md, "Compiled engine"). An entry is valid
for the compiled sources as a whole (``_PackageCache``): any change to core/ or sim/ compiles
everything again (the warm-up, about a minute), never a mix of old and new code.
``error_model="numpy"`` gives IEEE results (inf, nan) where plain Python would raise, as the numpy
core did; no fastmath, so the compiled arithmetic rounds as the plain-Python reference does.
``_nrt=False`` (numba's private option; numba is pinned): no reference counting of arrays, which
such a function only borrows from its caller.
"""

from __future__ import annotations

import functools
import hashlib
import sys
from pathlib import Path

import numba
import numpy as np
from numba.core import caching
from numba.core.dispatcher import Dispatcher

# Every module whose code the compiled functions inline, call or read as constants: core and sim.
_COMPILED_SOURCES = ("core", "sim")


@functools.cache
def sources_digest() -> str:
    """SHA-256 of the package's compiled sources (``_COMPILED_SOURCES``), read once a process."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for part in _COMPILED_SOURCES:
        for path in sorted((root / part).glob("*.py")):
            digest.update(f"{part}/{path.name}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _stamped(locator: type) -> type:
    """``locator`` whose source stamp is also ``sources_digest``."""

    def get_source_stamp(self):
        return locator.get_source_stamp(self), sources_digest()

    return type(f"Package{locator.__name__}", (locator,), {"get_source_stamp": get_source_stamp})


class _PackageCacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_stamped(c) for c in caching.CompileResultCacheImpl._locator_classes]


class _PackageCache(caching.FunctionCache):
    """numba's on-disk cache, its entries valid only for the sources they were compiled from.
    numba itself stamps an entry with its own module's source alone, but a function inlines its
    helpers from other modules (the kernel's step loop inlines the law's) and bakes their
    constants in: after an in-place update of law.py it would load the kernel's old code, and the
    batch and the robot nodes (which call law.py's new code) would compute different laws."""

    _impl_class = _PackageCacheImpl


def _package_cached(decorator):
    """``decorator`` (a numba.njit with cache=True) with ``_PackageCache`` as its cache."""

    def compile_cached(py_func):
        dispatcher = decorator(py_func)
        dispatcher._cache = _PackageCache(py_func)
        return dispatcher

    return compile_cached


# ``jit``: no reference counting. Such a function reads and writes arrays its caller owns and makes
# none (numba refuses to compile one that does). In the batch kernel's step loop the counting cost
# about a third of a robot-step: two atomic calls per array per helper call (docs/BENCHMARKS.md,
# "Issue 31, round 4"). ``allocating_jit``: the few functions that make arrays keep the counting
# (set explicitly: numba lets a function that does not set it inherit its caller's setting).
jit = _package_cached(numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False))
allocating_jit = _package_cached(
    numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=True)
)
# For the few-line helpers of the hot loop, and for any function of it that takes many arrays:
# inlined into their callers at numba's level, so the call disappears with its parameters. A call
# passes each array as 5-13 machine words (the kernel's radio tick took about 260 a step, a fifth
# of the step loop's time under perf). Larger functions of few arguments stay calls (inlining
# everything was measured slower).
inline_jit = _package_cached(
    numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
)
parallel_jit = _package_cached(
    numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
)
prange = numba.prange


def owned(a, dtype) -> np.ndarray:
    """A copy of ``a`` as a writable, aligned, C-contiguous array of ``dtype``.

    numba compiles one version per argument type, and a read-only or strided view is another type
    (a Point[] of one obstacle read straight from CDR is a read-only (1, 2) view). The functions
    that Python callers reach with arrays built from messages pass them through this, so each has
    exactly one signature whatever the message, and the warm-up compiles it. (Always a copy: for
    the few rows a message holds, cheaper than checking whether one is needed.)
    """
    return np.array(a, dtype=dtype, order="C")


def dispatchers(package: str = __package__.rsplit(".", 1)[0]) -> list[Dispatcher]:
    """Every compiled function of ``package``'s modules imported so far."""
    found = {}
    for name, module in list(sys.modules.items()):
        if module is None or not (name == package or name.startswith(package + ".")):
            continue
        for obj in vars(module).values():
            if isinstance(obj, Dispatcher):
                found[id(obj)] = obj
    return list(found.values())


def freeze() -> int:
    """Forbid compilation from now on (a node after its warm-up): a call whose argument types have
    no compiled version raises at once (numba's TypeError naming the function and the types)
    instead of compiling for seconds mid-mission. Returns how many functions were frozen."""
    frozen = dispatchers()
    for d in frozen:
        if d.signatures:
            d.disable_compile()
        else:  # never called from Python (only inlined or called by compiled code): stays so
            d._can_compile = False  # disable_compile() asserts a signature exists
    return len(frozen)
