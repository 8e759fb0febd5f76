"""The cyclic garbage collector's first threshold while a pdav command runs.

Compiling is what a first run of pdav mostly does, and compiling (Numba's typed IR and
LLVM modules, JAX's jaxprs and lowered modules) makes hundreds of thousands of Python
objects that live on. With CPython's default thresholds ``(700, 10, 10)`` the collector
therefore runs a full collection every few hundred thousand allocations over a heap that
keeps growing: a cold ``pdav reproduce`` of the slow head (``tests/test_vehicle_head.py``)
in one process (``PDAV_REPORT_WORKERS=1``, Numba's and pdav's JAX caches empty) spent
8.5 s of its 74 s in the collector, 7.0 s of them in 20 full collections of about 0.8
million objects each. With the first threshold at 10 000 (the other two kept), the
same run spent 3.3 s there (two full collections) and took 64 s; its peak resident
memory went from 1089 to 1176 MB (one process each, 25 Dec 2026, the 2-core Zen 5 of
``benchmarks/README.md``; the callbacks of :data:`gc.callbacks` timed each collection).

Nothing is computed differently: the collector only frees unreachable cycles, and a
larger first threshold only frees them later. The thresholds are the process's, so pdav
sets them only where it owns the process (the command line's ``main``, the report's
worker processes) and puts the caller's back afterwards; a library call changes nothing.
CPython 3.13's own default first threshold is 2000 (3.11's and 3.12's: 700).
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

__all__ = ["FIRST_THRESHOLD", "fewer_collections"]

#: The first generation's threshold (allocations less deallocations) while pdav works.
FIRST_THRESHOLD = 10_000


@contextlib.contextmanager
def fewer_collections() -> Iterator[None]:
    """Raise the collector's first threshold to :data:`FIRST_THRESHOLD` (never lower it)
    while the block runs, and put the previous thresholds back after it. A collector the
    process turned off (``gc.disable()`` or a first threshold of 0) is left alone."""
    old = gc.get_threshold()
    if not gc.isenabled() or old[0] == 0 or old[0] >= FIRST_THRESHOLD:
        yield
        return
    gc.set_threshold(FIRST_THRESHOLD, *old[1:])
    try:
        yield
    finally:
        gc.set_threshold(*old)
