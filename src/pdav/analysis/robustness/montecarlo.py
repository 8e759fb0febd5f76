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
SHA-256 of its values (:func:`pdav.analysis.robustness.sweep.chunk_checksum`); a rerun loads the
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
from collections.abc import Callable, Sequence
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
from pdav.analysis.robustness.sweep import BadChunkError, chunk_checksum, load_chunk, load_chunks
from pdav.errors import IntegrationError, ParameterError, PdavError
from pdav.io.scenario import scenario_toml
from pdav.model.dispersions import Specification
from pdav.model.params import Scenario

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

#: confidence level of the interval on the pass probability
CONFIDENCE = 0.95
#: where :func:`write_montecarlo` puts the worst samples' scenario files (their names' start)
WORST_PREFIX = "worst/sample_"


# -- metrics --------------------------------------------------------------------------------


@dataclass(frozen=True)
class SampleMetrics:
    """Per-sample metrics of B runs (SI units; see ``docs/montecarlo.md``).

    Attributes:
        pointing_error_percent: ``max_t Psi%``, ``Psi% = 100 Psi / 2`` (eq:psi; 100 % at 180 deg).
        pointing_error_deg: the largest angle between ``q`` and ``q_d``, ``arccos(1 - Psi_max)`` (deg).
        spin_error: ``max |e_omega3|`` (rad/s, eq:eo) over ``t >= spin_error_after``.
        torque: (B, 3) peak applied torque per body axis ``max_t |tau_i|`` (N m).
        settling_time: first sample instant after the last one with ``Psi%`` above the
            threshold (s; 0 if never above, NaN if still above at the end or no threshold).
        diverged: state not finite or ``Psi >= 1`` (90 deg off).
        orthogonality: ``|R^T R - I|_F`` at the end (the SO(3) drift of the integrator).
    """

    pointing_error_percent: np.ndarray
    pointing_error_deg: np.ndarray
    spin_error: np.ndarray
    torque: np.ndarray
    settling_time: np.ndarray
    diverged: np.ndarray
    orthogonality: np.ndarray


def _settling(t: np.ndarray, psi_pct: np.ndarray, threshold: float | None) -> np.ndarray:
    B = psi_pct.shape[0]
    if threshold is None:
        return np.full(B, math.nan)
    above = ~(psi_pct <= threshold)  # NaN (a diverged run) counts as above
    out = np.zeros(B)
    for b in range(B):
        idx = np.flatnonzero(above[b])
        if idx.size == 0:
            continue
        j = idx[-1]
        out[b] = t[j + 1] if j + 1 < t.size else math.nan
    return out


def _worst(x: np.ndarray, axis: int) -> np.ndarray:
    """``max |x|`` along ``axis``, ``inf`` where a value is not finite (a diverged run)."""
    a = np.abs(x)
    return np.where(
        np.all(np.isfinite(a), axis=axis), np.max(np.where(np.isfinite(a), a, 0.0), axis=axis), np.inf
    )


def _metrics(
    t, psi, e_w3, tau_peak, orth, spec: Specification, *, diverged=None, psi_settle=None
) -> SampleMetrics:
    """``psi_settle``: the Psi the settling time is read from (default ``psi``)."""
    psi_max = _worst(psi, 1)
    after = t >= spec.spin_error_after - 1e-12
    with np.errstate(invalid="ignore"):
        deg = np.degrees(np.arccos(np.clip(1.0 - psi_max, -1.0, 1.0)))
    deg = np.where(np.isfinite(psi_max), deg, np.inf)
    div = ~np.isfinite(psi_max) | (psi_max >= 1.0) if diverged is None else np.asarray(diverged)
    return SampleMetrics(
        pointing_error_percent=100.0 * psi_max / 2.0,  # Psi% = 100 Psi / 2 (the paper's Fig. 2)
        pointing_error_deg=deg,
        spin_error=_worst(e_w3[:, after], 1),
        torque=tau_peak,
        settling_time=_settling(
            t, 100.0 * (psi if psi_settle is None else psi_settle) / 2.0, spec.settling_threshold_percent
        ),
        diverged=div,
        orthogonality=np.asarray(orth, dtype=float),
    )


def evaluate_scenarios(
    scenarios: Sequence[Scenario],
    *,
    duration: float,
    steps_per_sample: int | None,
    specification: Specification,
    progress: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> SampleMetrics:
    """Run every scenario for ``duration`` s and return its metrics.

    With ``[implementation]`` (all or none of them): one
    :func:`~pdav.integrate.sampled_batch.simulate_sampled_batch` call, metrics at the
    sample instants (the applied torque is held between them). Without: the continuous
    loop (:func:`~pdav.integrate.simulate.simulate`) per scenario, with ``Psi``,
    ``|e_omega3|`` and torque maxima over every integration step. ``workers``: threads of
    the sampled batch (default: the CPUs this process may use; 1 inside a Dask task).
    """
    if scenarios[0].implementation is not None:
        from pdav.integrate.sampled_batch import simulate_sampled_batch

        b = simulate_sampled_batch(
            scenarios,
            duration=duration,
            steps_per_sample=steps_per_sample,
            progress=progress,
            workers=workers,
        )
        tau = _worst(b.torque_peak, 1) if b.torque.shape[1] else np.zeros((len(scenarios), 3))
        return _metrics(
            b.t, b.Psi, b.e_omega[:, :, 2], tau, b.orthogonality, specification, diverged=b.diverged
        )
    from pdav.integrate.simulate import simulate

    rows = []
    for k, sc in enumerate(scenarios):
        try:
            r = simulate(sc, duration=duration)
            m = r.step_max  # per-step maxima: Psi, |e_omega3|, |u1..3|, |u|
            rows.append((r.t, m[:, 0], m[:, 1], m[:, 2:5].max(axis=0), r.orthogonality_error, r.Psi))
        except IntegrationError:
            rows.append(None)
        if progress is not None:
            progress(k + 1)
    t = next((r[0] for r in rows if r is not None), np.array([0.0, duration]))
    n = t.size

    def col(i: int, shape: tuple[int, ...]) -> np.ndarray:
        return np.stack([np.full(shape, np.nan) if r is None else np.asarray(r[i]) for r in rows])

    psi_steps, ew3, tau = col(1, (n,)), col(2, (n,)), col(3, (3,))
    tau = np.where(np.isfinite(tau), tau, np.inf)
    # the settling time from Psi at the samples, the maxima from every step between them
    return _metrics(t, psi_steps, ew3, tau, col(4, ()), specification, psi_settle=col(5, (n,)))


def _criteria(m: SampleMetrics, spec: Specification) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``(criterion -> metric / limit, utilisation)``: a sample passes a criterion where the
    ratio is at most 1 (NaN and diverged runs count as infinitely far off)."""
    ratios: dict[str, np.ndarray] = {}
    for name in spec.criteria:  # each limits the metric of its name (max_<name>)
        r = getattr(m, name) / np.asarray(getattr(spec, f"max_{name}"))
        if name == "torque":  # per axis: the worst axis
            r = np.max(r, axis=1)
        ratios[name] = np.where(np.isfinite(r) & ~m.diverged, r, np.inf)
    util = np.max(np.stack(list(ratios.values())), axis=0)
    return ratios, util


# -- statistics -----------------------------------------------------------------------------


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n``.

    Written out (three lines) rather than taken from statsmodels, which pdav does not
    depend on; ``z`` from ``scipy.stats.norm.ppf``. ``(centre -+ half) `` with
    ``centre = (p + z^2/2n) / (1 + z^2/n)``, ``half = z sqrt(p(1-p)/n + z^2/4n^2) / (1 + z^2/n)``.
    """
    from scipy.stats import norm

    if not (isinstance(n, (int, np.integer)) and n >= 1 and 0 <= k <= n):
        raise ParameterError("wilson_interval (k, n)", (k, n), "needs n >= 1 and 0 <= k <= n")
    z = float(norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def _sensitivity(values: np.ndarray, util: np.ndarray, columns: Sequence[str]) -> list[dict[str, Any]]:
    """Spearman rank correlation (``scipy.stats.spearmanr``) of each dispersed value with
    the utilisation, largest ``|rho|`` first; constant columns are left out."""
    from scipy.stats import spearmanr

    u = np.where(np.isfinite(util), util, np.nanmax(np.where(np.isfinite(util), util, 0.0)) * 10 + 1)
    out = []
    if np.ptp(u) == 0.0:
        return out
    for j, name in enumerate(columns):
        x = values[:, j]
        if x.size < 3 or np.ptp(x) == 0.0:
            continue
        res = spearmanr(x, u)
        out.append({"parameter": name, "rho": float(res.statistic), "p_value": float(res.pvalue)})
    out.sort(key=lambda r: -abs(r["rho"]))
    return out


# -- the campaign ---------------------------------------------------------------------------


_METRIC_VARS = (
    "pointing_error_percent",
    "pointing_error_deg",
    "spin_error",
    "settling_time",
    "orthogonality",
)


def _run_chunk(
    camp: Campaign,
    indices: tuple[int, ...],
    progress: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> dict:
    """Draw and run the samples ``indices`` (a picklable Dask task); plain arrays back."""
    drawn = [draw_sample(camp, i) for i in indices]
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
    out["rejections"] = np.asarray([d.rejections for d in drawn], dtype=np.int64)
    out["values"] = np.stack([d.values for d in drawn]) if camp.columns else np.zeros((len(drawn), 0))
    return out


def _chunk_dataset(rows: dict, indices: tuple[int, ...], digest: str) -> xr.Dataset:
    data = {name: (("index",), rows[name]) for name in (*_METRIC_VARS, "diverged", "rejections")}
    data["torque"] = (("index", "axis"), rows["torque"])
    data["values"] = (("index", "column"), rows["values"])
    ds = xr.Dataset(
        data, coords={"index": np.asarray(indices, dtype=np.int64)}, attrs={"digest": digest, "steps": 0}
    )
    ds.attrs["checksum"] = chunk_checksum(ds)
    return ds


def _load_chunk(path: Path, digest: str, indices: tuple[int, ...]) -> xr.Dataset | None:
    """The verified chunk at ``path`` (:func:`pdav.analysis.robustness.sweep.load_chunk`), ``None`` if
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
        return _sensitivity(self.values, self.utilisation, self.campaign.columns)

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
        loaded = load_chunks(paths, lambda k, path: _load_chunk(path, digest, groups[k]), "montecarlo")
        results.update({k: {v: ds[v].values for v in ds.data_vars} for k, ds in loaded.items()})
    reused = len(results)
    pending = [k for k in range(len(groups)) if k not in results]
    done = sum(len(groups[k]) for k in results)
    if progress is not None:
        progress(done, N)

    def store(k: int, rows: dict) -> None:
        nonlocal done
        if out is not None:
            write_netcdf(_chunk_dataset(rows, groups[k], digest), Path(out) / "chunks" / f"chunk_{k:05d}.nc")
        results[k] = rows
        done += len(groups[k])
        if progress is not None:
            progress(done, N)

    if client is None:  # in-process: progress per run, not only per chunk
        for k in pending:
            base_done = done
            cb = None if progress is None else (lambda i, b=base_done: progress(b + i, N))
            store(k, _run_chunk(camp, groups[k], cb, workers))
    else:  # one thread a task: the cluster's workers, not nested pools, use the cores
        tasks = [partial(_run_chunk, camp, groups[k], None, 1) for k in pending]
        for j, rows in run_tasks(client, tasks):
            store(pending[j], rows)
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
    )
    ratios, util = _criteria(metrics, camp.specification)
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
    )


def worst_scenario_toml(res: MonteCarloResult, j: int) -> str:
    """Sample at position ``j`` as a scenario file, with how to reproduce its metrics."""
    camp = res.campaign
    i = int(res.index[j])
    d = res._sample_dict(j)
    header = (
        f"sample {i} of the Monte Carlo campaign {camp.source} (seed {camp.settings.seed}, "
        f"digest {camp.digest()[:16]})\n"
        f"utilisation {d['utilisation']:.6g} ({'passed' if d['passed'] else 'FAILED'}); "
        f"max Psi% {d['metrics']['pointing_error_percent']:.6g} %, spin error "
        f"{d['metrics']['spin_error']:.6g} rad/s, peak torque {d['metrics']['torque']} N m\n"
        f"reproduce: pdav.analysis.robustness.montecarlo.evaluate_scenarios([load_scenario(this file)], "
        f"duration={camp.duration!r}, steps_per_sample={camp.steps_per_sample!r}, specification=...)"
    )
    return scenario_toml(draw_sample(camp, i).scenario, header)


def worst_file_name(index: int, prefix: str = WORST_PREFIX) -> str:
    """The scenario file of sample ``index`` among the worst (relative to the output folder)."""
    return f"{prefix}{index:05d}.toml"


def write_montecarlo(
    res: MonteCarloResult, folder: str | Path, worst_prefix: str = WORST_PREFIX
) -> list[str]:
    """Write ``montecarlo.nc`` and the worst samples' scenario files (``worst_prefix`` +
    the sample number + ``.toml``; by default in ``worst/``) into ``folder`` (a staging
    folder); returns the names written. The figures are
    :func:`pdav.plots.montecarlo.write_montecarlo_figures`."""
    from pdav.io.output import atomic_write_text, write_netcdf

    folder = Path(folder)
    names = ["montecarlo.nc"]
    write_netcdf(res.to_xarray(), folder / "montecarlo.nc")
    for j in res.worst_indices():
        name = worst_file_name(int(res.index[j]), worst_prefix)
        (folder / name).parent.mkdir(exist_ok=True)
        atomic_write_text(folder / name, worst_scenario_toml(res, int(j)))
        names.append(name)
    return names
