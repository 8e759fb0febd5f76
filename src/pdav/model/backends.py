"""Backends derived from the one model source, :mod:`pdav.model.equations`.

Each backend is the same function objects' code with its globals rebound: the few
primitives the source uses (``sqrt``, ``sin``, ``cos``, ``select``, ``fmin``, ``fmax``)
are swapped for the backend's, and every source function is handed to the backend's
compiler. Nothing is re-typed, so a term added to the source reaches every backend.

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
import types
from collections.abc import Callable
from typing import Any

from pdav.model import equations

__all__ = ["numba_backend", "jax_backend", "numpy_backend", "build_backend", "NUMBA_OPTIONS"]

#: Options of every Numba compilation of the source. ``error_model="numpy"``: a division by
#: zero gives inf/NaN as in the other backends instead of raising (``select`` evaluates both
#: of its sides); ``fastmath`` stays off so that every backend rounds alike.
NUMBA_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


def build_backend(
    primitives: dict[str, Any],
    compile_fn: Callable[[Callable], Callable] | None = None,
    prefix: str = "",
) -> types.SimpleNamespace:
    """Rebind the source's functions to ``primitives`` and compile each with ``compile_fn``.

    ``prefix`` makes the compiled functions' qualified names distinct per backend (Numba
    keys its on-disk cache by them).
    """
    namespace = dict(vars(equations))
    namespace.update(primitives)
    for name in equations.__all__:
        if name in primitives:
            continue
        f = getattr(equations, name)
        g = types.FunctionType(f.__code__, namespace, name, f.__defaults__, f.__closure__)
        g.__qualname__ = prefix + name
        g.__doc__ = f.__doc__
        g.__module__ = equations.__name__
        namespace[name] = compile_fn(g) if compile_fn is not None else g
    return types.SimpleNamespace(**{n: namespace[n] for n in equations.__all__})


@functools.cache
def numba_backend() -> types.SimpleNamespace:
    """The source compiled by Numba (scalars and tuples; flat float64 parameter arrays)."""
    import math

    import numba as nb

    jit = nb.njit(**NUMBA_OPTIONS)

    @jit
    def select(c, a, b):
        return a if c else b

    @jit
    def fmin(a, b):
        return a if a < b else b

    @jit
    def fmax(a, b):
        return a if a > b else b

    prims = {"sqrt": math.sqrt, "sin": math.sin, "cos": math.cos, "select": select, "fmin": fmin, "fmax": fmax}
    return build_backend(prims, jit, prefix="nb_")


@functools.cache
def jax_backend() -> types.SimpleNamespace:
    """The source over JAX arrays (traceable, differentiable, vmappable)."""
    import jax.numpy as jnp

    import pdav._jax  # noqa: F401  (float64 on before any JAX array exists)

    prims = {
        "sqrt": jnp.sqrt,
        "sin": jnp.sin,
        "cos": jnp.cos,
        "select": jnp.where,
        "fmin": jnp.minimum,
        "fmax": jnp.maximum,
    }
    return build_backend(prims)


@functools.cache
def numpy_backend() -> types.SimpleNamespace:
    """The source over NumPy arrays (element-wise over any leading shape)."""
    import numpy as np

    prims = {
        "sqrt": np.sqrt,
        "sin": np.sin,
        "cos": np.cos,
        "select": np.where,
        "fmin": np.minimum,
        "fmax": np.maximum,
    }
    return build_backend(prims)
