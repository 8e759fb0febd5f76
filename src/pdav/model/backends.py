"""Backends derived from the one model source, :mod:`pdav.model.equations`.

Each backend is the source functions' code with its globals rebound
(:func:`pdav._rebind.build_backend`): the few primitives the source uses (``sqrt``, ``sin``,
``cos``, ``exp``, ``select``, ``branch``, ``fmin``, ``fmax``) are swapped for the backend's, and every source
function is handed to the backend's compiler. Nothing is re-typed, so a term added to the
source reaches every backend.

- :func:`numba_backend`: each function ``numba.njit``-compiled (cached on disk); calls
  between them resolve to the compiled versions and are inlined by LLVM.
- :func:`jax_backend`: plain traceable functions over ``jnp`` scalars (or arrays that
  broadcast): autodiff, vmap, GPU.
- :func:`numpy_backend`: element-wise NumPy (vectorised over leading axes), for scipy
  baselines and predictions.

Backends are built once per process and kept (``functools.cache``); they are immutable
namespaces, not global state that anything mutates.
"""

from __future__ import annotations

import functools
import sys
import types
from typing import Any, cast

from pdav import _rebind, so3_scalar
from pdav._backend_types import ModelBackend
from pdav._rebind import build_backend, jax_primitives, numpy_primitives, source_digest
from pdav._writable import notice_once
from pdav.model import equations, layout, params, vector_exp

__all__ = [
    "numba_backend",
    "jax_backend",
    "numpy_backend",
    "numba_primitives",
    "compiled_exp",
    "compiled_selects",
    "model_modules",
    "NUMBA_OPTIONS",
    "numba_can_cache",
    "numba_options",
    "NUMBA_INLINE",
]

#: Options of every Numba compilation of the source. ``error_model="numpy"``: a division by
#: zero gives inf/NaN as in the other backends instead of raising (``select`` evaluates both
#: of its sides); ``fastmath`` stays off so that every backend rounds alike.
#: ``cache``: on where Numba can write its disk cache (:func:`numba_options`).
NUMBA_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@functools.cache
def numba_can_cache() -> bool:
    """Whether Numba can keep compiled functions on disk: a ``__pycache__`` it may write
    beside pdav's sources, or its user-wide cache (``$NUMBA_CACHE_DIR``, else under
    ``~/.cache``). Neither exists for a user without a writable home on a read-only install
    (a container, ``nobody``), where ``cache=True`` made every Numba command fail with
    "no locator available" (issue 27, item 5); there pdav compiles without a disk cache and
    says so once."""
    import numba as nb

    def probe(x):  # a function of this file: the same locators as every pdav build
        return x

    try:
        nb.njit(cache=True)(probe)
    except RuntimeError:
        notice_once(
            "Numba cannot write its disk cache (no writable __pycache__, $NUMBA_CACHE_DIR or ~/.cache): "
            "each run compiles again; set NUMBA_CACHE_DIR to a writable folder"
        )
        return False
    return True


def numba_options(**extra: Any) -> dict[str, Any]:
    """:data:`NUMBA_OPTIONS` with ``cache`` as :func:`numba_can_cache` finds, and ``extra``."""
    return {**NUMBA_OPTIONS, "cache": numba_can_cache(), **extra}


#: Source functions that Numba inlines into their callers at its own IR level. They return
#: nested tuples; compiled as separate functions their results travel through memory with
#: an error check per call, and LLVM does not inline across Numba's function boundaries:
#: measured on the paper scenario's RKMK4 kernel, inlining these five (plus the kernels'
#: vector fields) makes a step 2.2x faster for ~2 s more compilation (cached on disk).
NUMBA_INLINE = frozenset({"reference", "errors", "control_torque", "closed_loop_at", "closed_loop"})


def model_modules() -> tuple[types.ModuleType, ...]:
    """Every module whose text reaches a compiled build of the source (the layout's plant
    offsets come from the declaration in :mod:`pdav.model.params`): the digest of compiled
    names covers them all, since Numba's disk cache checks only a function's own file."""
    return (so3_scalar, equations, layout, params, vector_exp, _rebind, sys.modules[__name__])


def compiled_selects(jit: Any) -> dict[str, Any]:
    """``select``, ``fmin`` and ``fmax`` compiled by ``jit`` (a ``numba.njit`` decorator)."""

    @jit
    def select(c, a, b):
        return a if c else b

    @jit
    def fmin(a, b):
        return a if a < b else b

    @jit
    def fmax(a, b):
        return a if a > b else b

    return {"select": select, "fmin": fmin, "fmax": fmax}


@functools.cache
def compiled_exp() -> Any:
    """:func:`pdav.model.vector_exp.exp` compiled (cached on disk; LLVM inlines it), its bit
    casts written as LLVM ``bitcast`` (Numba has none for scalars; free, and it vectorizes)."""
    import numba as nb
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def as_bits(typingctx: Any, x: Any) -> Any:
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.IntType(64))

        return types.int64(types.float64), codegen

    @intrinsic
    def from_bits(typingctx: Any, n: Any) -> Any:
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.DoubleType())

        return types.float64(types.int64), codegen

    return _rebind.rebound(
        vector_exp.exp, "vector_exp", nb.njit(**numba_options()), as_bits=as_bits, from_bits=from_bits
    )


@functools.cache
def numba_primitives() -> dict[str, Any]:
    """``math`` functions, :mod:`pdav.model.vector_exp`'s ``exp`` and compiled
    ``select``/``branch``/``fmin``/``fmax`` for Numba builds."""
    import math

    import numba as nb

    @nb.njit(**numba_options(inline="always"))
    def branch(c, f, g, x):  # a branch: only the side taken is evaluated
        if c:
            return f(x)
        return g(x)

    # exp: one that vectorizes, the same in the SIMD lanes and in every one-run loop
    return {
        "sqrt": math.sqrt, "sin": math.sin, "cos": math.cos, "exp": compiled_exp(),
        "branch": branch, **compiled_selects(nb.njit(**numba_options())),
    }  # fmt: skip


@functools.cache
def numba_backend() -> ModelBackend:
    """The source compiled by Numba (scalars and tuples; flat float64 parameter arrays)."""
    import numba as nb

    # Numba's cache checks only a function's own file: the digest covers every text that
    # reaches the compiled code (the layout's offsets are folded in as constants)
    prefix = f"nb_{source_digest(*model_modules())}_"
    jit, jit_inline = nb.njit(**numba_options()), nb.njit(**numba_options(inline="always"))

    def compile_fn(f):
        return jit_inline(f) if f.__name__ in NUMBA_INLINE else jit(f)

    return cast(ModelBackend, build_backend(equations, numba_primitives(), compile_fn, prefix=prefix))


@functools.cache
def jax_backend() -> ModelBackend:
    """The source over JAX arrays (traceable, differentiable, vmappable)."""
    import pdav._jax  # noqa: F401  (float64 before any JAX array exists)

    return cast(ModelBackend, build_backend(equations, jax_primitives()))


@functools.cache
def numpy_backend() -> ModelBackend:
    """The source over NumPy arrays (element-wise over any leading shape)."""
    return cast(ModelBackend, build_backend(equations, numpy_primitives()))
