"""pdav's version, in one place: pyproject.toml reads it from here (setuptools ``attr``)."""

import functools

__version__ = "0.1.0"


@functools.cache
def code_digest() -> str:
    """A hash of pdav's own source and the versions of the libraries that compute results.

    The version number alone would let an edited (for example editable-installed) pdav
    serve results its current code would not produce. Caches whose entries are numbers
    (the report's studies, Monte Carlo chunks, JAX's traced programs) key them by it.
    Computed once per process (it reads every source file).
    """
    import hashlib
    from importlib.metadata import PackageNotFoundError, version
    from pathlib import Path

    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for p in sorted(root.rglob("*")):
        if p.suffix in (".py", ".toml") and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    for lib in ("numpy", "scipy", "jax", "jaxlib", "diffrax", "numba", "matplotlib", "plotly"):
        try:
            h.update(f"{lib}={version(lib)}".encode())
        except PackageNotFoundError:
            h.update(f"{lib}=missing".encode())
    return h.hexdigest()
