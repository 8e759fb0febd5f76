"""JAX, set up once for all of pdav: float64, the persistent compilation cache, one ``jit``.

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
``$XDG_CACHE_HOME/pdav/jax`` (``~/.cache/pdav/jax``), and none (said once) where that
cannot be written. Entries are keyed by JAX, jaxlib and
the compiled program, so a stale entry is never used; deleting the folder is always safe
(it is not size-capped, JAX's default; entries are 10-100 kB).

Every pdav program is compiled through :func:`jit` (or :func:`jit_traced_cache`), which
gives it pdav's XLA options (:data:`CPU_OPTIONS`, where this XLA takes them).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import jax

from pdav._writable import can_create, notice_once

__all__ = ["cache_dir", "compiler_options", "jit", "jit_traced_cache"]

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
    path = os.path.join(base, "pdav", "jax")
    if not can_create(path):  # no writable home: JAX would warn at every cache read
        notice_once(
            f"no writable cache folder ({base}): JAX's compiled programs are not kept between runs; "
            "set XDG_CACHE_HOME or PDAV_JAX_CACHE to a writable folder"
        )
        return None
    return path


_dir = cache_dir()
if _dir is not None:
    jax.config.update("jax_compilation_cache_dir", _dir)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)


# --------------------------------------------------------------------------------------
# The XLA options of every program pdav compiles
# --------------------------------------------------------------------------------------

#: XLA:CPU options for pdav's programs (read-only). The MLIR fusion emitters (XLA:CPU's
#: default in recent jaxlibs) compile pdav's programs (small scalar state, the model source
#: unrolled inside ``lax`` loops) about 1.7x slower than the legacy LLVM emitters, and the
#: programs run far slower. On jaxlib 0.10.2 (2-core Zen 5, 25 Dec 2026, each pair
#: alternated in fresh processes, JAX's caches off): the one-sample map's Jacobian compiled
#: in 1.7-2.7 s against 4.3-5.1 s; a cold ``pdav reproduce`` in one process spent 13-16 s
#: in XLA against 23-26 s; ``benchmarks/bench_gpu.py --max-log2 12`` ran the batched JAX
#: engine on the CPU at 0.9-1.5e6 steps/s against 6-8e4 (256-4096 trajectories; the
#: baseline with these options emptied). Results agree to rounding (a few ulps: exp, sin
#: and FMA contraction are emitted differently).
CPU_OPTIONS: Mapping[str, Any] = MappingProxyType({"xla_cpu_use_fusion_emitters": False})


@functools.cache
def _xla_takes_options() -> bool:
    """Whether this JAX runs on the CPU and its XLA knows :data:`CPU_OPTIONS`: probed once,
    by compiling a one-operation program with them. An XLA that has dropped (or never had)
    an option says "No such compile option"; a JAX before 0.4.36 has no ``compiler_options``
    argument at all (``TypeError``)."""
    if jax.default_backend() != "cpu":
        return False
    try:
        jax.jit(lambda x: x + 1.0, compiler_options=dict(CPU_OPTIONS)).lower(0.0).compile()
    except Exception:  # noqa: BLE001  (an XLA or JAX without these options: its defaults)
        return False
    return True


def compiler_options() -> dict[str, Any] | None:
    """A copy of :data:`CPU_OPTIONS` where this XLA takes them, else ``None`` (XLA's
    defaults)."""
    return dict(CPU_OPTIONS) if _xla_takes_options() else None


def _with_options(fun: Callable[..., Any], **kwargs: Any) -> Any:
    """``jax.jit(fun, **kwargs)`` with :func:`compiler_options` where there are any (the
    argument is left out otherwise: a JAX before 0.4.36 does not have it)."""
    opts = compiler_options()
    return jax.jit(fun, **kwargs) if opts is None else jax.jit(fun, compiler_options=opts, **kwargs)


#: ``jax._src.core.trace_state_clean`` (not public, so looked up): whether no JAX trace is
#: active; ``None`` where JAX no longer has it, and then a call is nested when its arguments
#: hold a tracer (a tracer only closed over is then missed: JAX says so with a ValueError)
_TRACE_STATE_CLEAN = getattr(getattr(jax._src, "core", None), "trace_state_clean", None)


def _top_level(args: tuple, kwargs: dict) -> bool:
    """Whether a call is outside every JAX trace: XLA options may only be given to a
    top-level ``jit`` (inside another program they are that program's)."""
    if _TRACE_STATE_CLEAN is not None:
        return bool(_TRACE_STATE_CLEAN())
    leaves = jax.tree_util.tree_leaves((args, kwargs))
    return not any(isinstance(x, jax.core.Tracer) for x in leaves)


class _Jit:
    """:func:`jit` of one function: ``jax.jit`` with :func:`compiler_options`, built at the
    first use (the probe compiles, and importing a pdav module must not); called inside
    another trace (``jit``, ``vmap``, ``grad``), the plain ``jax.jit``. Two threads that
    call it first at once may each build the jit: the same program, compiled twice at worst."""

    def __init__(self, fun: Callable[..., Any], kwargs: dict[str, Any]) -> None:
        functools.update_wrapper(self, fun)  # first: a wrapped _Jit's attributes must not win
        self._fun = fun
        self._kwargs = kwargs
        self._jitted: Any = None
        self._nested = jax.jit(fun, **kwargs)

    def _get(self) -> Any:
        if self._jitted is None:
            self._jitted = _with_options(self._fun, **self._kwargs)
        return self._jitted

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if not _top_level(args, kwargs):
            return self._nested(*args, **kwargs)
        return self._get()(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # .lower, .trace, .eval_shape, ... of the jit
        if name.startswith("_"):  # not found on the instance (copy/pickle probe before __init__)
            raise AttributeError(name)
        return getattr(self._get(), name)


def jit(fun: Callable[..., Any] | None = None, /, **kwargs: Any) -> Any:
    """``jax.jit(fun, **kwargs)`` compiled with :func:`compiler_options`: every pdav program
    goes through here (or :func:`jit_traced_cache`), so each gets the same XLA options.
    Usable as ``@jit``, ``@partial(jit, static_argnames=...)`` or ``jit(f, ...)``."""
    if fun is None:
        return functools.partial(jit, **kwargs)
    return _Jit(fun, kwargs)


# --------------------------------------------------------------------------------------
# Traced programs on disk: a new process skips tracing as well as compiling
# --------------------------------------------------------------------------------------

#: Sub-folder of :func:`cache_dir` that keeps serialized traced programs (``jax.export``).
TRACED = "traced"


@functools.cache
def _code_key() -> str:
    """What a traced program depends on besides its inputs: pdav's source and the versions
    of the libraries (:func:`pdav._version.code_digest`: every module, so a change in any
    function it calls is seen), the float64 switch and the platform it is lowered for (a CPU
    program does not run on a GPU)."""
    from pdav._version import code_digest

    conf = f"{code_digest()} {jax.config.read('jax_enable_x64')} {jax.default_backend()}"
    return hashlib.sha256(conf.encode()).hexdigest()


@functools.cache
def _can_serialize() -> bool:
    """``jax.export`` serialization needs the ``flatbuffers`` package; without it the
    traced-program cache is off (pdav's :func:`jit`)."""
    try:
        import flatbuffers  # noqa: F401
    except ImportError:
        return False
    return True


#: a traced-program file: this tag, the SHA-256 of the program, the program
_MAGIC = b"pdav-traced-1\n"


def _verified(path: Path) -> bytes:
    """The program stored at ``path``, after checking it is a regular file (not a link
    pdav did not make) whose SHA-256 matches the one written with it; else ``ValueError``."""
    if path.is_symlink() or not path.is_file():
        raise ValueError(f"{path.name}: not a regular file")
    blob = path.read_bytes()
    n = len(_MAGIC)
    data, digest = blob[n + 32 :], blob[n : n + 32]
    if blob[:n] != _MAGIC or hashlib.sha256(data).digest() != digest:
        raise ValueError(f"{path.name}: corrupt (checksum mismatch)")
    return data


class _TracedCache:
    """:func:`jit_traced_cache` of one function."""

    def __init__(self, fun: Callable[..., Any], static_argnames: tuple[str, ...]) -> None:
        self._fun = fun
        self._jit = jit(fun, static_argnames=static_argnames)
        self._sig = inspect.signature(fun)
        self._static = static_argnames
        self._calls: dict[str, Callable[..., Any]] = {}
        functools.update_wrapper(self, fun)

    def __getattr__(self, name: str) -> Any:  # .lower, .trace, ... of the plain jit
        if name.startswith("_"):  # not found on the instance (copy/pickle probe before __init__)
            raise AttributeError(name)
        return getattr(self._jit, name)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        folder = cache_dir()
        # inside jit/vmap/grad/scan the program is the outer one's: decided before any binding
        if folder is None or not _can_serialize() or not _top_level(args, kwargs):
            return self._jit(*args, **kwargs)
        bound = self._sig.bind(*args, **kwargs)
        bound.apply_defaults()
        static = {n: bound.arguments.pop(n) for n in self._static}
        names = list(bound.arguments)
        leaves, tree = jax.tree_util.tree_flatten(tuple(bound.arguments.values()))
        avals = [jax.api_util.shaped_abstractify(x) for x in leaves]
        spec = repr((
            self._fun.__module__, self._fun.__qualname__, sorted(static.items()), str(tree),
            [(a.shape, str(a.dtype), a.weak_type) for a in avals], _code_key(),
        ))  # fmt: skip
        key = hashlib.sha256(spec.encode()).hexdigest()[:32]
        call = self._calls.get(key)
        if call is None:
            call = self._calls[key] = self._load(
                Path(folder) / TRACED / f"{key}.bin", names, tree, avals, static
            )
        return call(*leaves)

    def _load(self, path: Path, names, tree, avals, static) -> Callable[..., Any]:
        """The traced program from ``path``, or traced now and written there."""
        from jax import export

        def by_name(ls) -> dict[str, Any]:
            return dict(zip(names, jax.tree_util.tree_unflatten(tree, ls), strict=True))

        try:
            exp = export.deserialize(bytearray(_verified(path)))
        except Exception:  # absent, a link, corrupt, or from an incompatible JAX: trace again
            fun = self._fun
            specs = [jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=a.weak_type) for a in avals]
            try:
                exp = export.export(jax.jit(lambda *ls: fun(**by_name(ls), **static)))(*specs)
                data = exp.serialize()
            except Exception:  # a program export cannot write (a custom pytree result): jit
                return lambda *ls: self._jit(**by_name(ls), **static)
            try:  # atomic: a concurrent reader sees no file or the whole file
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_bytes(_MAGIC + hashlib.sha256(data).digest() + bytes(data))
                os.replace(tmp, path)
            except OSError:
                pass  # a read-only cache: this process still uses the program it traced
        return _with_options(exp.call)


def jit_traced_cache(fun: Callable[..., Any] | None = None, *, static_argnames: tuple[str, ...] = ()):
    """``jax.jit`` that also keeps the traced program on disk, in ``cache_dir()/traced``.

    The persistent compilation cache above saves XLA's compilation, but every new process
    still traces the function: for pdav's Jacobians (the model source is scalar code, a few
    thousand operations under ``jacfwd``) tracing is 0.2-0.7 s a function, most of what
    ``pdav linearize`` spends after importing JAX. Here the traced program is serialized
    with ``jax.export`` on the first call and read back in later processes; the program
    and so its XLA compilation are the same, so the results are bitwise those of :func:`jit`
    (a test checks it).

    The key holds the function, its static arguments, the shapes, dtypes and weak types of
    the other arguments (leaves of their pytrees), JAX's version and a digest of every
    pdav source file: a stale program is never used. Called inside another trace (``jit``,
    ``vmap``, ``grad``, a ``lax`` loop), without a cache folder, or without ``flatbuffers``
    (which serialization needs), it is pdav's :func:`jit`.
    """
    if fun is None:
        return functools.partial(jit_traced_cache, static_argnames=tuple(static_argnames))
    return _TracedCache(fun, tuple(static_argnames))
