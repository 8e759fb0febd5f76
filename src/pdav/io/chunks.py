"""Chunks of a long computation kept on disk, each verified when read back.

A sweep (:mod:`pdav.analysis.robustness.sweep`) and a Monte Carlo campaign
(:mod:`pdav.analysis.robustness.montecarlo`) store their results chunk by chunk as NetCDF,
each with the SHA-256 of its values and the digest of what it belongs to, so that a rerun
reuses what verifies and recomputes the rest (docs/reliability.md).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from pdav.errors import ScenarioError

__all__ = ["chunk_checksum", "BadChunkError", "load_chunk", "load_chunks"]


def chunk_checksum(ds: xr.Dataset) -> str:
    """SHA-256 of a chunk's values (every variable and coordinate) and its digest and steps."""
    h = hashlib.sha256()
    for name in sorted(map(str, ds.variables)):
        v = np.ascontiguousarray(ds[name].values)
        h.update(f"{name}|{v.dtype.str}|{v.shape}|".encode())
        h.update(v.tobytes())
    h.update(f"{ds.attrs.get('digest')}|{int(ds.attrs.get('steps', -1))}".encode())
    return h.hexdigest()


class BadChunkError(Exception):
    """A stored chunk failed verification (the reason is the message): recompute it."""


def load_chunk(path: Path, digest: str, owner: str = "sweep (spec digest differs)") -> xr.Dataset | None:
    """The verified chunk at ``path``; ``None`` if there is none; :class:`BadChunkError` if it
    fails verification (a link, unreadable, no or a wrong checksum); ScenarioError if it is a
    good chunk of another ``owner`` (sweeps and Monte Carlo campaigns share this check)."""
    if path.is_symlink():
        raise BadChunkError("a symbolic link")
    if not path.exists():
        return None
    if path.is_dir():
        raise ScenarioError(f"{str(path)[:100]} is a folder, not a chunk: remove it and rerun")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
        stored = ds.attrs.get("checksum")
        ok = stored is not None and chunk_checksum(ds) == stored
    except Exception as e:  # truncated, empty or garbage files fail in HDF5 in many ways
        raise BadChunkError(f"unreadable ({type(e).__name__})") from None
    if not ok:
        raise BadChunkError("checksum mismatch" if stored is not None else "no checksum")
    if ds.attrs.get("digest") != digest:
        raise ScenarioError(
            f"{str(path)[:100]} belongs to a different {owner}; "
            "use another --out folder or delete its chunks/"
        )
    return ds


def load_chunks(
    paths: Sequence[Path], load: Callable[[int, Path], xr.Dataset | None], what: str
) -> dict[int, xr.Dataset]:
    """The stored chunks that verify, by position in ``paths`` (``load(k, path)``:
    :func:`load_chunk` or a variant that also checks what chunk ``k`` holds). Those that
    fail are left out (recomputed), with one warning line for all of them; a link in
    pdav's own chunks folder is removed, not its target."""
    results: dict[int, xr.Dataset] = {}
    bad: list[str] = []
    for k, path in enumerate(paths):
        try:
            ds = load(k, path)
        except BadChunkError as e:
            bad.append(f"{path.name}: {e}")
            if path.is_symlink():
                os.unlink(path)
            continue
        if ds is not None:
            results[k] = ds
    if bad:
        more = f" and {len(bad) - 2} more" if len(bad) > 2 else ""
        warnings.warn(
            f"{what}: {len(bad)} stored chunk(s) failed verification "
            f"({'; '.join(bad[:2])}{more}); recomputing",
            stacklevel=3,
        )
    return results
