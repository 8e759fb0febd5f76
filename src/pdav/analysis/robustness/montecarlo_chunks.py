"""A Monte Carlo campaign's chunks: one chunk of samples run, and kept on disk as NetCDF
under the campaign's digest (read back only when it matches)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from pdav.analysis.robustness.campaign import (
    Campaign,
    draw_sample,
)
from pdav.analysis.robustness.sample_metrics import (
    evaluate_scenarios,
)
from pdav.io.chunks import BadChunkError, chunk_checksum, load_chunk

__all__ = ["run_sample_chunks", "sample_chunk_dataset", "load_sample_chunk"]

# -- the campaign ---------------------------------------------------------------------------


_METRIC_VARS = (
    "pointing_error_percent",
    "pointing_error_deg",
    "spin_error",
    "settling_time",
    "orthogonality",
)


def run_sample_chunks(
    camp: Campaign,
    chunks: Sequence[tuple[int, ...]],
    progress: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> list[dict]:
    """Draw and run the samples of several chunks in one batch, so that the sampled loop's
    SIMD lanes get enough runs at once (a picklable Dask task); plain arrays back, one dict
    per chunk. A sample's numbers do not depend on its batch: it is drawn from its own
    generator, and its run gives the same numbers bit for bit in a lane as alone."""
    drawn = [draw_sample(camp, i) for ix in chunks for i in ix]
    m = evaluate_scenarios(
        [d.scenario for d in drawn],
        duration=camp.duration,
        steps_per_sample=camp.steps_per_sample,
        specification=camp.specification,
        progress=progress,
        workers=workers,
    )
    out = {name: np.asarray(getattr(m, name), dtype=float) for name in _METRIC_VARS}
    out["torque"] = np.asarray(m.torque, dtype=float)
    out["diverged"] = np.asarray(m.diverged, dtype=np.int64)
    out["steps"] = np.asarray(m.steps, dtype=np.int64)  # this run's work: not kept in the chunk files
    out["rejections"] = np.asarray([d.rejections for d in drawn], dtype=np.int64)
    out["values"] = np.stack([d.values for d in drawn]) if camp.columns else np.zeros((len(drawn), 0))
    edges = np.cumsum([0, *(len(ix) for ix in chunks)])
    return [{k: v[a:b] for k, v in out.items()} for a, b in zip(edges[:-1], edges[1:], strict=True)]


def sample_chunk_dataset(rows: Mapping[str, np.ndarray], indices: tuple[int, ...], digest: str) -> xr.Dataset:
    data: dict[str, tuple[tuple[str, ...], np.ndarray]] = {
        name: (("index",), rows[name]) for name in (*_METRIC_VARS, "diverged", "rejections")
    }
    data["torque"] = (("index", "axis"), rows["torque"])
    data["values"] = (("index", "column"), rows["values"])
    ds = xr.Dataset(
        data, coords={"index": np.asarray(indices, dtype=np.int64)}, attrs={"digest": digest, "steps": 0}
    )
    ds.attrs["checksum"] = chunk_checksum(ds)
    return ds


def load_sample_chunk(path: Path, digest: str, indices: tuple[int, ...]) -> xr.Dataset | None:
    """The verified chunk at ``path`` (:func:`pdav.io.chunks.load_chunk`), ``None`` if
    absent or of a shorter campaign; the first samples of a longer campaign's chunk."""
    ds = load_chunk(path, digest, "campaign (digest differs)")
    if ds is None:
        return None
    got = tuple(int(i) for i in ds["index"].values)
    if got != indices:
        if got == indices[: len(got)]:  # the last chunk of a campaign with fewer samples
            return None
        if got[: len(indices)] == indices:  # the last chunk of a campaign with more samples
            return ds.isel(index=slice(0, len(indices)))
        raise BadChunkError("its samples are not this chunk's")
    return ds
