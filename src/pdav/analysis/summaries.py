"""Result objects of the grid commands: stability sweep, basin map, parameter sweep,
actuator demand.

Each wraps the analysis' xarray Dataset (``to_xarray()``) with the numbers the command
reports; ``to_dict()`` is exactly the ``--json`` object of the command (rates in 1/s,
spins in rad/s, times in s, torques in N m).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdav.model.params import Scenario

__all__ = [
    "StabilitySweepReport",
    "stability_sweep_report",
    "BasinReport",
    "basin_report",
    "SweepReport",
    "sweep_report",
    "ActuatorDemandReport",
    "actuator_demand_report",
]


@dataclass(frozen=True)
class StabilitySweepReport:
    """Frozen (paper) against true exponents over omega_d (see :mod:`pdav.analysis.linear.stability`)."""

    dataset: Any  # xarray.Dataset of pdav.analysis.linear.stability.stability_sweep
    critical_spins: tuple[float, ...]  # rad/s where the frozen desired equilibrium turns unstable
    false_instability_spins: tuple[float, ...]  # rad/s: frozen-unstable, nonlinearly stable
    rows: tuple[Mapping[str, Any], ...]  # pdav.analysis.linear.stability.sweep_table

    @property
    def spins(self) -> np.ndarray:
        return self.dataset["omega_d"].values

    def to_dict(self) -> dict[str, Any]:
        ds = self.dataset
        return {
            "omega_d": self.spins,
            "gains": {k: ds.attrs[k] for k in ("Lambda", "eta", "gamma")},
            "frozen_critical_spins": list(self.critical_spins),
            "frozen_false_instability_spins": list(self.false_instability_spins),
            "rows": [dict(r) for r in self.rows],
        }

    def to_xarray(self):
        return self.dataset


def stability_sweep_report(
    sc: Scenario,
    spins: Sequence[float],
    *,
    with_floquet: bool = False,
    refine: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> StabilitySweepReport:
    """:func:`pdav.analysis.linear.stability.stability_sweep` with the frozen critical spins,
    refined by bisection between grid points when ``refine``."""
    from pdav.analysis.linear.stability import (
        critical_brackets,
        refine_critical_spin,
        stability_sweep,
        sweep_table,
    )

    ds = stability_sweep(sc, np.asarray(spins, dtype=float), with_floquet=with_floquet, progress=progress)
    w = ds["omega_d"].values
    # the bracket holds a strict change of sign of the same function brentq evaluates; a
    # grid spin that is itself the zero (a spin equal to sqrt(gamma Lambda/eta)) stands
    crit = [
        refine_critical_spin(sc, lo, hi) if refine and lo < hi else c for lo, hi, c in critical_brackets(ds)
    ]
    false = [float(x) for x in w[ds["frozen_false_instability"].sel(equilibrium="desired").values]]
    return StabilitySweepReport(ds, tuple(crit), tuple(false), tuple(sweep_table(ds)))


@dataclass(frozen=True)
class BasinReport:
    """A convergence map over the sphere of initial pointing directions."""

    result: Any  # pdav.analysis.flows.basin.ConvergenceMap (NumPy arrays)
    points: int
    step: float  # s
    tol: float  # eq:dmet distance counted as converged
    saddle_radius: float
    scheduler: str
    wall_time: float  # s
    psi0_statistics: tuple[Mapping[str, float], ...]

    @functools.cached_property
    def dataset(self):
        """The map as the :class:`xarray.Dataset` of :func:`pdav.analysis.flows.basin.convergence_map`
        (built on first use: summaries need no xarray)."""
        return self.result.to_xarray()

    def to_dict(self) -> dict[str, Any]:
        m = self.result
        return {
            "points": self.points,
            "spins": m["spin"].tolist(),
            "trajectories": int(m["converged"].size),
            "fraction_converged": float(m["converged"].mean()),
            "fraction_near_saddle": float(m["near_saddle"].mean()),
            "fraction_diverged": float(m["diverged"].mean()),
            "steps": int(m.attrs["steps"]),
            "steps_per_second": m.attrs["steps"] / self.wall_time,
            "wall_time": self.wall_time,
            "horizon": m.attrs["horizon_s"],
            "step": self.step,
            "tol": self.tol,
            "saddle_radius": self.saddle_radius,
            "scheduler": self.scheduler,
            "max_orthogonality_error": float(m["orthogonality"].max()),
            "psi0_statistics": [dict(r) for r in self.psi0_statistics],
        }

    def to_xarray(self):
        return self.dataset

    def statistics_csv(self) -> str:
        cols = list(self.psi0_statistics[0])
        lines = [",".join(cols)] + [",".join(f"{r[c]:.6g}" for c in cols) for r in self.psi0_statistics]
        return "\n".join(lines) + "\n"


def basin_report(
    sc: Scenario,
    points: int,
    spins: Sequence[float] | None,
    settings,
    *,
    keep_reference: bool = False,
    client: object | None = None,
    scheduler: str = "none",
    progress: Callable[[int, int], None] | None = None,
    startup_s: float = 0.0,
) -> BasinReport:
    """:func:`pdav.analysis.flows.basin.convergence_map` and its Psi(0) statistics.

    ``startup_s``: seconds spent before the call that count in the wall time (the CLI passes
    what starting its Dask cluster took, so a distributed run's start-up is counted)."""
    from pdav.analysis.flows.basin import convergence_arrays, psi0_statistics

    t0 = time.perf_counter() - startup_s
    m = convergence_arrays(
        sc, points, spins, settings, keep_reference=keep_reference, client=client, progress=progress
    )
    stats = tuple(psi0_statistics(m))
    wall = time.perf_counter() - t0
    return BasinReport(
        result=m,
        points=points,
        step=settings.step,
        tol=settings.tol,
        saddle_radius=settings.saddle_radius,
        scheduler=scheduler,
        wall_time=wall,
        psi0_statistics=stats,
    )


@dataclass(frozen=True)
class SweepReport:
    """A finished (or resumed) parameter sweep (see :mod:`pdav.analysis.robustness.sweep`)."""

    spec: Any  # pdav.analysis.robustness.sweep.SweepSpec
    run: Any  # pdav.analysis.robustness.sweep.SweepRun
    scheduler: str

    def to_dict(self) -> dict[str, Any]:
        spec, run = self.spec, self.run
        ds = run.dataset
        out: dict[str, Any] = {
            "points": spec.n_points,
            "parameters": {name: list(vals) for name, vals in spec.parameters},
            "analysis": spec.analysis,
            "chunks": run.chunks,
            "computed_chunks": run.computed_chunks,
            "reused_chunks": run.reused_chunks,
            "steps": run.steps,
            "steps_per_second": run.steps / run.wall_time if run.wall_time > 0 else math.nan,
            "wall_time": run.wall_time,
            "path": str(run.path),
            "scheduler": self.scheduler,
        }
        if "fraction_converged" in ds:
            out["fraction_converged"] = float(np.nanmean(ds["fraction_converged"].values))
        elif "converged" in ds:
            out["fraction_converged"] = float(np.nanmean(ds["converged"].values))
        out["results"] = self.ranges()
        return out

    def ranges(self) -> dict[str, dict[str, float]]:
        """``result -> {min, max}`` over the grid, for every result with a finite value."""
        ds = self.run.dataset
        return {
            name: {"min": float(np.nanmin(ds[name].values)), "max": float(np.nanmax(ds[name].values))}
            for name in ds.data_vars
            if np.isfinite(ds[name].values).any()
        }

    def to_xarray(self):
        return self.run.dataset


def sweep_report(
    spec,
    out: str | Path,
    *,
    client: object | None = None,
    scheduler: str = "none",
    progress: Callable[[int, int], None] | None = None,
) -> SweepReport:
    """Run (or resume) the sweep ``spec`` (a :class:`pdav.analysis.robustness.sweep.SweepSpec`, or the
    path of its TOML file) into ``out``."""
    from pdav.analysis.robustness.sweep import load_sweep_spec, run_sweep

    if isinstance(spec, (str, Path)):
        spec = load_sweep_spec(spec)
    return SweepReport(spec, run_sweep(spec, out, client=client, progress=progress), scheduler)


@dataclass(frozen=True)
class ActuatorDemandReport:
    """Peak torque per axis and its frequency content over segment durations x spins."""

    dataset: Any  # xarray.Dataset of pdav.analysis.tracking.actuator.actuator_demand

    @property
    def durations(self) -> tuple[float, ...]:
        return tuple(float(v) for v in self.dataset.segment_duration.values)

    @property
    def spins(self) -> tuple[float, ...]:
        return tuple(float(v) for v in self.dataset.spin.values)

    def to_dict(self) -> dict[str, Any]:
        ds = self.dataset
        return {
            "segment_duration": self.durations,
            "spin": self.spins,
            "peak_torque": ds.peak_torque.values,
            "predicted_peak_torque": ds.predicted_peak_torque.values,
        }

    def to_xarray(self):
        return self.dataset


def actuator_demand_report(
    sc: Scenario,
    durations: Sequence[float],
    spins: Sequence[float],
    *,
    progress: Callable[[int, int], None] | None = None,
) -> ActuatorDemandReport:
    from pdav.analysis.tracking.actuator import actuator_demand

    return ActuatorDemandReport(actuator_demand(sc, durations, spins, progress=progress))
