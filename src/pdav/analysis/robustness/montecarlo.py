"""Monte Carlo robustness: the probability that an uncertain vehicle meets its specification.

The campaign (the file, the dispersions, the drawing) is :mod:`pdav.analysis.robustness.campaign`;
semantics in ``docs/montecarlo.md``. :func:`run_montecarlo` draws ``samples`` vehicles
(sample ``i`` from its own generator, so the numbers do not depend on chunking, worker
count or scheduler), runs each through the sampled loop
(:func:`pdav.integrate.sampled_batch.simulate_sampled_batch`; with no ``[implementation]``,
the continuous loop of :func:`pdav.integrate.simulate.simulate`), computes the per-sample
metrics (:func:`evaluate_scenarios`) and checks them against the specification. Chunks of
``chunk_samples`` samples are the unit of work (one Dask task each) and of resumption:
each is written to ``OUT/chunks/chunk_NNNNN.nc`` with the digest of the campaign
(everything but the sample count, so campaigns of different lengths share chunks) and a
SHA-256 of its values (:func:`pdav.io.chunks.chunk_checksum`); a rerun loads the
chunks that verify and recomputes those that do not.

Statistics: the pass probability with its Wilson score interval (:func:`wilson_interval`),
pass rates per criterion, the worst samples (largest *utilisation*, the largest ratio of
a metric to its limit: above 1 the sample fails) and a sensitivity ranking, the Spearman
rank correlation (``scipy.stats.spearmanr``) of each dispersed value with the utilisation.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from pdav.analysis.robustness.campaign import (
    MAX_REDRAWS,
    Campaign,
    DrawnSample,
    draw_sample,
    is_campaign,
    load_campaign,
    parse_campaign,
)
from pdav.analysis.robustness.montecarlo_chunks import (
    load_sample_chunk,
    run_sample_chunks,
    sample_chunk_dataset,
)
from pdav.analysis.robustness.montecarlo_files import (
    WORST_PREFIX,
    worst_file_name,
    worst_scenario_toml,
    write_montecarlo,
)
from pdav.analysis.robustness.sample_metrics import (
    CONFIDENCE,
    SampleMetrics,
    criteria,
    evaluate_scenarios,
    spearman_sensitivity,
    wilson_interval,
)
from pdav.errors import PdavError
from pdav.io.chunks import load_chunks

__all__ = [
    "Campaign",
    "DrawnSample",
    "SampleMetrics",
    "MonteCarloResult",
    "MAX_REDRAWS",
    "CONFIDENCE",
    "load_campaign",
    "parse_campaign",
    "is_campaign",
    "draw_sample",
    "evaluate_scenarios",
    "wilson_interval",
    "run_montecarlo",
    "write_montecarlo",
    "worst_scenario_toml",
]


@dataclass(frozen=True)
class MonteCarloResult:
    """A finished campaign: per-sample metrics, pass/fail, statistics (SI units).

    ``ratios``: (samples, criteria) metric / limit per criterion (above 1: fails);
    ``utilisation``: the largest ratio of each sample; ``values``: (samples, columns) the
    dispersed values; ``rejections``: redraws per sample (unphysical vehicles).
    """

    campaign: Campaign
    index: np.ndarray
    metrics: SampleMetrics
    values: np.ndarray
    rejections: np.ndarray
    criteria: tuple[str, ...]
    ratios: np.ndarray
    utilisation: np.ndarray
    chunks: int
    computed_chunks: int
    reused_chunks: int
    wall_time: float
    steps: int

    @property
    def samples(self) -> int:
        return int(self.index.size)

    @property
    def passed(self) -> np.ndarray:
        return self.utilisation <= 1.0

    @property
    def probability(self) -> float:
        return float(self.passed.mean())

    @property
    def confidence_interval(self) -> tuple[float, float]:
        return wilson_interval(int(self.passed.sum()), self.samples)

    @property
    def pass_rates(self) -> dict[str, float]:
        return {c: float((self.ratios[:, j] <= 1.0).mean()) for j, c in enumerate(self.criteria)}

    @functools.cached_property  # a ranking over every sample: JSON, text and figure read it
    def sensitivity(self) -> list[dict[str, Any]]:
        return spearman_sensitivity(self.values, self.utilisation, self.campaign.columns)

    def worst_indices(self) -> np.ndarray:
        """Positions of the worst samples (largest utilisation first, ties by index)."""
        k = min(self.campaign.settings.worst, self.samples)
        order = np.lexsort((self.index, -np.where(np.isfinite(self.utilisation), self.utilisation, 1e300)))
        return order[:k]

    def _sample_dict(self, j: int, worst_prefix: str = WORST_PREFIX) -> dict[str, Any]:
        m = self.metrics
        return {
            "sample": int(self.index[j]),
            "passed": bool(self.passed[j]),
            "utilisation": float(self.utilisation[j]),
            "metrics": {
                "pointing_error_percent": float(m.pointing_error_percent[j]),
                "pointing_error_deg": float(m.pointing_error_deg[j]),
                "spin_error": float(m.spin_error[j]),
                "torque": [float(x) for x in m.torque[j]],
                "settling_time": float(m.settling_time[j]),
                "diverged": bool(m.diverged[j]),
            },
            "ratios": {c: float(self.ratios[j, i]) for i, c in enumerate(self.criteria)},
            "parameters": {c: float(self.values[j, i]) for i, c in enumerate(self.campaign.columns)},
            "rejections": int(self.rejections[j]),
            "file": worst_file_name(int(self.index[j]), worst_prefix),
        }

    def to_dict(self, worst_prefix: str = WORST_PREFIX) -> dict[str, Any]:
        """The summary ``--json`` prints; ``worst_prefix``: as given to :func:`write_montecarlo`
        (the worst samples' ``file``)."""
        camp, m = self.campaign, self.metrics
        lo, hi = self.confidence_interval

        def stats(x: np.ndarray) -> dict[str, float]:
            x = np.asarray(x, dtype=float)
            f = x[np.isfinite(x)]
            if f.size == 0:
                return {"min": math.nan, "median": math.nan, "p95": math.nan, "max": math.nan}
            return {
                "min": float(f.min()),
                "median": float(np.median(f)),
                "p95": float(np.percentile(f, 95)),
                "max": float(x.max()),
            }

        base = camp.base
        return {
            "samples": self.samples,
            "seed": camp.settings.seed,
            "campaign": camp.source,
            "loop": "sampled" if camp.sampled else "continuous",
            "sample_rate_hz": None if base.implementation is None else base.implementation.sample_rate,
            "duration_s": camp.duration,
            "steps_per_sample": camp.steps_per_sample,
            "controller_model": camp.settings.model,
            "probability_meeting_spec": self.probability,
            "passed": int(self.passed.sum()),
            "confidence_interval": [lo, hi],
            "confidence_level": CONFIDENCE,
            "interval_method": "Wilson score",
            "pass_rates": self.pass_rates,
            "diverged": int(np.sum(m.diverged)),
            "specification": camp.specification.to_dict(),
            "dispersions": [
                {
                    "parameter": d.parameter,
                    "distribution": type(d.distribution).__name__.lower(),
                    **dataclasses.asdict(d.distribution),
                    "apply": d.apply,
                    "common": d.common,
                }
                for d in camp.dispersions
            ],
            "metrics": {
                "pointing_error_percent": stats(m.pointing_error_percent),
                "pointing_error_deg": stats(m.pointing_error_deg),
                "spin_error": stats(m.spin_error),
                **{f"torque_{a}": stats(m.torque[:, i]) for i, a in enumerate("xyz")},
                "settling_time": stats(m.settling_time),
            },
            "worst": [self._sample_dict(int(j), worst_prefix) for j in self.worst_indices()],
            "sensitivity": {
                "method": "Spearman rank correlation of each dispersed value with the utilisation "
                "(max over criteria of metric / limit; above 1 fails), scipy.stats.spearmanr",
                "ranking": self.sensitivity,
            },
            "rejected_draws": int(self.rejections.sum()),
            "chunks": self.chunks,
            "computed_chunks": self.computed_chunks,
            "reused_chunks": self.reused_chunks,
            "wall_time_s": self.wall_time,
            "steps": self.steps,
            "steps_per_second": self.steps / self.wall_time if self.wall_time > 0 else math.nan,
            "digest": camp.digest(),
        }

    def summary_rows(self) -> list[tuple[str, str]]:
        """``(quantity, value)`` text rows of the headline numbers (the command's table;
        ready for a report)."""
        base, s = self.campaign.base, self.campaign.settings
        lo, hi = self.confidence_interval
        loop = "sampled" if self.campaign.sampled else "continuous"
        loop += f", {self.campaign.duration:g} s"
        if base.implementation is not None:
            loop += f", {base.implementation.sample_rate:g} Hz"
        return [
            ("samples (seed)", f"{self.samples} ({s.seed})"),
            ("loop", loop),
            (
                "P(meets specification)",
                f"{self.probability:.4f} ({int(self.passed.sum())} of {self.samples})",
            ),
            (f"{CONFIDENCE:.0%} Wilson interval", f"[{lo:.4f}, {hi:.4f}]"),
            *((f"pass rate: {c}", f"{r:.4f}") for c, r in self.pass_rates.items()),
            ("diverged", str(int(np.sum(self.metrics.diverged)))),
            ("redrawn (unphysical) draws", str(int(self.rejections.sum()))),
            ("chunks computed / reused", f"{self.computed_chunks} / {self.reused_chunks}"),
            (
                "integration steps (per second)",
                f"{self.steps:.4g} ({self.steps / max(self.wall_time, 1e-9):.3g})",
            ),
        ]

    def to_xarray(self) -> xr.Dataset:
        m = self.metrics
        cols = list(self.campaign.columns)
        ds = xr.Dataset(
            {
                "pointing_error_percent": (
                    "sample",
                    m.pointing_error_percent,
                    {"units": "%", "long_name": "max Psi% = 100 Psi/2"},
                ),
                "pointing_error_deg": ("sample", m.pointing_error_deg, {"units": "deg"}),
                "spin_error": ("sample", m.spin_error, {"units": "rad/s", "long_name": "max |e_omega3|"}),
                "torque": (("sample", "axis"), m.torque, {"units": "N m", "long_name": "peak |tau_i|"}),
                "settling_time": ("sample", m.settling_time, {"units": "s"}),
                "diverged": ("sample", np.asarray(m.diverged, dtype=np.int8)),
                "orthogonality": ("sample", m.orthogonality),
                "values": (("sample", "parameter"), self.values),
                "rejections": ("sample", self.rejections),
                "ratio": (("sample", "criterion"), self.ratios),
                "utilisation": ("sample", self.utilisation),
                "passed": ("sample", self.passed.astype(np.int8)),
            },
            coords={
                "sample": self.index,
                "axis": ["x", "y", "z"],
                "parameter": cols,
                "criterion": list(self.criteria),
            },
        )
        lo, hi = self.confidence_interval
        ds.attrs.update(
            seed=self.campaign.settings.seed,
            probability_meeting_spec=self.probability,
            confidence_interval=[lo, hi],
            digest=self.campaign.digest(),
        )
        return ds


#: Samples run together in this process (whole chunks): enough for the sampled loop's SIMD
#: lanes (:data:`pdav.integrate.sampled_kernels.LANES_MIN` runs of a kind) on every thread,
#: few enough that an interrupted campaign loses little (its finished chunks are kept).
BATCH_SAMPLES = 128


def _batches(pending: list[int], groups: list[tuple[int, ...]], size: int) -> list[list[int]]:
    """``pending`` chunks in consecutive batches of at least ``size`` samples (the last fewer)."""
    out: list[list[int]] = [[]]
    count = 0
    for k in pending:
        if count >= size:
            out.append([])
            count = 0
        out[-1].append(k)
        count += len(groups[k])
    return [b for b in out if b]


def run_montecarlo(
    camp: Campaign,
    out: str | Path | None = None,
    *,
    client: object | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int | None = None,
) -> MonteCarloResult:
    """Run (or resume) a campaign; ``out``: the folder whose ``chunks/`` keeps finished
    chunks (``None``: keep nothing). ``client``: a Dask client (``None``: this process).
    ``progress(done, total)`` counts samples. ``workers``: threads in this process (default:
    its CPUs); a Dask task runs on one thread (the cluster's workers are the parallelism)."""
    from pdav.integrate.cluster import run_tasks
    from pdav.io.output import claim_output, write_netcdf

    tic = time.perf_counter()
    N, c = camp.settings.samples, camp.settings.chunk_samples
    groups = [tuple(range(s, min(s + c, N))) for s in range(0, N, c)]
    digest = camp.digest()
    results: dict[int, dict] = {}
    if out is not None:
        out = Path(out)
        claim_output(out, estimate_bytes=N * (len(camp.columns) + 16) * 16 + 40_000 * (len(groups) + 4))
        chunks_dir = out / "chunks"
        if chunks_dir.is_symlink() or (chunks_dir.exists() and not chunks_dir.is_dir()):
            raise PdavError(
                f"{str(chunks_dir)[:100]} is a link or not a folder: the campaign keeps its chunks there"
            )
        paths = [chunks_dir / f"chunk_{k:05d}.nc" for k in range(len(groups))]
        loaded = load_chunks(paths, lambda k, path: load_sample_chunk(path, digest, groups[k]), "montecarlo")
        results.update({k: {v: ds[v].values for v in ds.data_vars} for k, ds in loaded.items()})
    reused = len(results)
    pending = [k for k in range(len(groups)) if k not in results]
    done = sum(len(groups[k]) for k in results)
    if progress is not None:
        progress(done, N)

    steps = 0  # integration steps of the samples computed here (not of reused chunks)

    def store(k: int, rows: dict) -> None:
        nonlocal done, steps
        steps += int(np.sum(rows.get("steps", 0)))
        if out is not None:
            path = Path(out) / "chunks" / f"chunk_{k:05d}.nc"
            write_netcdf(sample_chunk_dataset(rows, groups[k], digest), path)
        results[k] = rows
        done += len(groups[k])
        if progress is not None:
            progress(done, N)

    if client is None:  # in-process: progress per run, not only per chunk
        for batch in _batches(pending, groups, BATCH_SAMPLES):
            base_done = done
            cb = None if progress is None else (lambda i, b=base_done: progress(b + i, N))
            ran = run_sample_chunks(camp, [groups[k] for k in batch], cb, workers)
            for k, rows in zip(batch, ran, strict=True):
                store(k, rows)
    else:  # one thread a task: the cluster's workers, not nested pools, use the cores
        from pdav.integrate.sampled_lanes_source import BLOCK

        # a task of one block of the sampled loop's SIMD lanes at least (whole chunks)
        batches = _batches(pending, groups, BLOCK)
        tasks = [partial(run_sample_chunks, camp, [groups[k] for k in batch], None, 1) for batch in batches]
        for j, ran in run_tasks(client, tasks):
            for k, rows in zip(batches[j], ran, strict=True):
                store(k, rows)
    order = range(len(groups))

    def cat(name: str) -> np.ndarray:
        return np.concatenate([np.asarray(results[k][name]) for k in order])

    metrics = SampleMetrics(
        pointing_error_percent=cat("pointing_error_percent"),
        pointing_error_deg=cat("pointing_error_deg"),
        spin_error=cat("spin_error"),
        torque=cat("torque"),
        settling_time=cat("settling_time"),
        diverged=cat("diverged").astype(bool),
        orthogonality=cat("orthogonality"),
        steps=np.concatenate(
            [np.asarray(results[k].get("steps", np.zeros(len(groups[k]), np.int64))) for k in order]
        ),
    )
    ratios, util = criteria(metrics, camp.specification)
    return MonteCarloResult(
        campaign=camp,
        index=np.arange(N),
        metrics=metrics,
        values=cat("values").reshape(N, len(camp.columns)),
        rejections=cat("rejections"),
        criteria=tuple(ratios),
        ratios=np.column_stack(list(ratios.values())),
        utilisation=util,
        chunks=len(groups),
        computed_chunks=len(pending),
        reused_chunks=reused,
        wall_time=time.perf_counter() - tic,
        steps=steps,
    )
