"""Rebuild a source module's functions over other primitives: how pdav derives backends.

A source module (:mod:`pdav.so3_scalar`, :mod:`pdav.model.equations`,
:mod:`pdav.integrate.kernel_source`) is plain Python over scalars and tuples. Its functions'
code objects are re-created with a copy of the module's globals in which the primitives
(``sqrt``, ``sin``, ``select``, ``branch``, ...) and any placeholders are replaced, then optionally handed
to a compiler (``numba.njit``). Written by hand because no library does this: Numba and
JAX each compile Python functions, but neither rebinds a module's globals.
"""

from __future__ import annotations

import sys
import types
from collections.abc import Callable
from typing import Any

__all__ = ["build_backend", "rebound", "source_digest", "jax_primitives", "numpy_primitives"]


def build_backend(
    source: types.ModuleType,
    primitives: dict[str, Any],
    compile_fn: Callable[[Callable], Callable] | None = None,
    prefix: str = "",
) -> types.SimpleNamespace:
    """Rebind the functions of ``source`` to ``primitives`` and
    compile each with ``compile_fn(function)``.

    Names in ``primitives`` replace the source's own (placeholders or primitives); the
    others listed in ``source.__all__`` are rebuilt over the new globals. ``prefix`` makes
    the compiled functions' qualified names distinct per build (Numba keys its on-disk
    cache by them).
    """
    # a function of the source left out of __all__ would keep the source's own globals
    # (math.sqrt under JAX, the NumPy backend's scalar math under Numba): refuse it. A
    # placeholder that a build does not fill (its body only raises NotImplementedError)
    # has no globals to keep.
    stale = sorted(
        n for n, v in vars(source).items()
        if isinstance(v, types.FunctionType) and v.__module__ == source.__name__
        and n not in source.__all__ and n not in primitives
        and v.__code__.co_names != ("NotImplementedError",)
    )  # fmt: skip
    if stale:
        raise ValueError(
            f"{source.__name__}: {', '.join(stale)} not in __all__; a backend would not rebind them"
        )
    # globals of every module the listed functions come from (a source may re-export another
    # source's functions, as the model re-exports the geometry), then the source's own
    namespace: dict[str, Any] = {}
    for name in source.__all__:
        mod = sys.modules.get(getattr(getattr(source, name), "__module__", None) or "")
        if mod is not None and mod is not source:
            namespace.update(vars(mod))
    namespace.update(vars(source))
    namespace.update(primitives)
    for name in source.__all__:
        if name in primitives:
            continue
        f = getattr(source, name)
        g = types.FunctionType(f.__code__, namespace, name, f.__defaults__, f.__closure__)
        g.__qualname__ = prefix + name
        g.__doc__ = f.__doc__
        g.__module__ = f.__module__
        namespace[name] = compile_fn(g) if compile_fn is not None else g
    return types.SimpleNamespace(**{n: namespace[n] for n in source.__all__})


def rebound(src: Callable, name: str, compile_fn: Callable[[Callable], Any], **names: Any) -> Any:
    """One function ``src`` (or a compiled one's Python function) with ``names`` rebound in
    its own module's globals, named ``name`` (a compiled cache's key), then ``compile_fn``
    of it: :func:`build_backend` for a single function."""
    src = getattr(src, "py_func", src)
    g = dict(src.__globals__, **names)
    f = types.FunctionType(src.__code__, g, src.__name__, src.__defaults__, src.__closure__)
    f.__qualname__ = name
    return compile_fn(f)


def source_digest(*modules: types.ModuleType) -> str:
    """Eight hex digits of the modules' source text.

    Compiled builds put it in their functions' names: Numba keys its on-disk cache by a
    function's own file, so a kernel whose inlined model changed in another file would
    otherwise be loaded stale.
    """
    import hashlib

    h = hashlib.sha256()
    for m in modules:
        if m.__file__ is None:
            raise ValueError(f"{m.__name__} has no source file to digest")
        with open(m.__file__, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:8]


def jax_primitives() -> dict[str, Any]:
    """The primitives of the JAX backends (``jnp``; ``select`` is ``jnp.where``)."""
    import pdav._jax  # noqa: F401  (float64 before any JAX use)

    import jax.numpy as jnp

    def branch(c, f, g, x):  # both sides, picked per element (see pdav.so3_scalar.branch)
        return tuple(jnp.where(c, a, b) for a, b in zip(f(x), g(x), strict=True))

    return {
        "sqrt": jnp.sqrt,
        "sin": jnp.sin,
        "cos": jnp.cos,
        "exp": jnp.exp,
        "select": jnp.where,
        "branch": branch,
        "fmin": jnp.minimum,
        "fmax": jnp.maximum,
    }


def numpy_primitives() -> dict[str, Any]:
    """The primitives of the NumPy backends (element-wise over any leading shape)."""
    import numpy as np

    def branch(c, f, g, x):  # both sides, picked per element (see pdav.so3_scalar.branch)
        return tuple(np.where(c, a, b) for a, b in zip(f(x), g(x), strict=True))

    return {
        "sqrt": np.sqrt,
        "sin": np.sin,
        "cos": np.cos,
        "exp": np.exp,
        "select": np.where,
        "branch": branch,
        "fmin": np.minimum,
        "fmax": np.maximum,
    }
