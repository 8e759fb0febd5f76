"""The metrics of one Monte Carlo sample, its verdict against the specification, the
interval on the pass probability and the sensitivities (semantics:
:mod:`pdav.analysis.robustness.montecarlo`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdav.errors import IntegrationError, ParameterError
from pdav.model.dispersions import Specification
from pdav.model.params import Scenario

__all__ = [
    "CONFIDENCE",
    "SampleMetrics",
    "evaluate_scenarios",
    "criteria",
    "wilson_interval",
    "spearman_sensitivity",
]

#: confidence level of the interval on the pass probability
CONFIDENCE = 0.95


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
        steps: (B,) integration steps each run took (0 for a run that failed at once).
    """

    pointing_error_percent: np.ndarray
    pointing_error_deg: np.ndarray
    spin_error: np.ndarray
    torque: np.ndarray
    settling_time: np.ndarray
    diverged: np.ndarray
    orthogonality: np.ndarray
    steps: np.ndarray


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
    t, psi, e_w3, tau_peak, orth, spec: Specification, steps, *, diverged=None, psi_settle=None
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
        steps=np.asarray(steps, dtype=np.int64),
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
            b.t, b.Psi, b.e_omega[:, :, 2], tau, b.orthogonality, specification, b.steps, diverged=b.diverged
        )
    from pdav.integrate.simulate import simulate

    # per run (None: it failed): t, Psi and |e_omega3| per step, torque maxima, orthogonality, Psi
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray] | None] = []
    steps = np.zeros(len(scenarios), dtype=np.int64)
    for k, sc in enumerate(scenarios):
        try:
            r = simulate(sc, duration=duration, loop="continuous")
            m = r.step_max  # per-step maxima: Psi, |e_omega3|, |u1..3|, |u|
            rows.append((r.t, m[:, 0], m[:, 1], m[:, 2:5].max(axis=0), r.orthogonality_error, r.Psi))
            steps[k] = r.steps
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
    return _metrics(t, psi_steps, ew3, tau, col(4, ()), specification, steps, psi_settle=col(5, (n,)))


def criteria(m: SampleMetrics, spec: Specification) -> tuple[dict[str, np.ndarray], np.ndarray]:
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


def spearman_sensitivity(
    values: np.ndarray, util: np.ndarray, columns: Sequence[str]
) -> list[dict[str, Any]]:
    """Spearman rank correlation (``scipy.stats.spearmanr``) of each dispersed value with
    the utilisation, largest ``|rho|`` first; constant columns are left out."""
    from scipy.stats import spearmanr

    u = np.where(np.isfinite(util), util, np.nanmax(np.where(np.isfinite(util), util, 0.0)) * 10 + 1)
    out: list[dict[str, Any]] = []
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
