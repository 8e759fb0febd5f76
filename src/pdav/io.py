"""Writing results without half files: staging directories, atomic renames, JSON, NetCDF."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "staged_output",
    "check_output_folder",
    "remove_staging_folders",
    "atomic_write_text",
    "to_jsonable",
    "dumps_json",
    "write_netcdf",
]


#: staging folders of this process still open; the command line's signal handler removes
#: them before it exits (a handler cannot raise into a running Numba or XLA kernel, so it
#: cannot rely on ``finally`` blocks). Process state by nature, hence module level.
_ACTIVE_STAGES: set[Path] = set()


def remove_staging_folders() -> None:
    """Delete every staging folder this process has open (for signal handlers)."""
    for stage in list(_ACTIVE_STAGES):
        shutil.rmtree(stage, ignore_errors=True)


def _umask_mode() -> int:
    """The mode a plain ``open()`` would give a new file (mkstemp makes them private)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def check_output_folder(out: str | Path) -> Path:
    """Raise :class:`PdavError` unless ``out`` is a folder or can be created as one."""
    from .errors import PdavError

    out = Path(out)
    for p in (out, *out.parents):
        if p.exists():
            if not p.is_dir():
                what = "--out" if p == out else f"--out's parent {p}"
                raise PdavError(
                    f"{what} {out} is not a folder: give a folder path (it is created if missing)"
                )
            if not os.access(p, os.W_OK):
                raise PdavError(f"--out {out}: {p} is not writable")
            break
    return out


@contextlib.contextmanager
def staged_output(out: str | Path) -> Iterator[Path]:
    """Yield a private staging folder; on success move its files into ``out``.

    Nothing reaches ``out`` until the whole block has succeeded; an error or an interrupt
    (SIGINT, or SIGTERM, which the command line turns into an exit) leaves ``out`` as it
    was. Before moving, every destination is checked (no folder in the way of a file), so
    the moves cannot fail half-way for that reason; each file then lands by ``os.replace``,
    atomic on one file system.
    """
    out = check_output_folder(out)
    parent = out.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    _ACTIVE_STAGES.add(stage)
    try:
        yield stage
        files = [p for p in sorted(stage.rglob("*")) if p.is_file()]
        from .errors import PdavError

        for src in files:
            dst = out / src.relative_to(stage)
            if dst.is_dir():
                raise PdavError(f"cannot write {dst}: a folder of that name is in the way")
        out.mkdir(parents=True, exist_ok=True)
        for src in files:
            dst = out / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    finally:
        _ACTIVE_STAGES.discard(stage)
        shutil.rmtree(stage, ignore_errors=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def to_jsonable(x: Any) -> Any:
    """Convert NumPy/JAX scalars and arrays (and complex numbers as [re, im]) for JSON.

    Non-finite floats become ``None`` (JSON has no NaN).
    """
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if hasattr(x, "__array__") and not isinstance(x, (str, bytes)):
        arr = np.asarray(x)
        if arr.ndim == 0:
            return to_jsonable(arr.item())
        return [to_jsonable(v) for v in arr.tolist()]
    if isinstance(x, complex):
        return [to_jsonable(x.real), to_jsonable(x.imag)]
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return to_jsonable(float(x))
    return x


def dumps_json(obj: Any) -> str:
    return json.dumps(to_jsonable(obj), indent=2)


def write_netcdf(ds, path: str | Path) -> None:
    """Write an xarray Dataset to NetCDF-4 (h5netcdf engine) via a temporary file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".nc", dir=path.parent)
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine="h5netcdf")
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
