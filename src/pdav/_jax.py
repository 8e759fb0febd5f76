"""JAX, set up once for all of pdav: float64 and the persistent compilation cache.

Every pdav module that imports ``jax`` (or diffrax/equinox) imports this module first::

    import pdav._jax  # noqa: F401  (float64 before any JAX use)

so that ``jax_enable_x64`` is on before pdav creates its first array, whichever pdav
module a user imports first; ``import pdav`` alone imports no JAX at all (the package front
is lazy). The ruff isort configuration gives this module a section of its own, before the
third-party imports, so the line stays above ``import jax``.

The persistent compilation cache keeps XLA executables on disk between processes, so a
second ``pdav linearize`` loads its compiled Jacobians instead of compiling them again.
Where: ``$PDAV_JAX_CACHE`` if set (an empty value turns pdav's cache off), else JAX's own
``$JAX_COMPILATION_CACHE_DIR`` if set (JAX reads that itself), else
``$XDG_CACHE_HOME/pdav/jax`` (``~/.cache/pdav/jax``). Entries are keyed by JAX, jaxlib and
the compiled program, so a stale entry is never used; deleting the folder is always safe
(it is not size-capped: JAX's LRU eviction needs the ``filelock`` package, which pdav does
not depend on; entries are 10-100 kB).
"""

from __future__ import annotations

import os

import jax

__all__ = ["cache_dir"]

jax.config.update("jax_enable_x64", True)

#: Compilations shorter than this (s) are not written to the cache: JAX's default (1 s)
#: would skip pdav's Jacobians (0.1-0.5 s each on two cores), which are what it is for.
MIN_COMPILE_TIME_S = 0.05


def cache_dir() -> str | None:
    """The folder pdav gives JAX's persistent compilation cache (``None``: pdav sets none)."""
    env = os.environ.get("PDAV_JAX_CACHE")
    if env is not None:
        return env or None
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "pdav", "jax")


_dir = cache_dir()
if _dir is not None:
    jax.config.update("jax_compilation_cache_dir", _dir)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
