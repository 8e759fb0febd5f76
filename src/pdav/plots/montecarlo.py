"""Monte Carlo figures: each metric's distribution against its limit, and the two most
sensitive dispersed parameters coloured by pass/fail (:mod:`pdav.analysis.robustness.montecarlo`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from pdav.plots._common import save_png, set_caption

if TYPE_CHECKING:
    from pdav.analysis.robustness.montecarlo import MonteCarloResult

__all__ = ["metrics_figure", "sensitivity_figure", "write_montecarlo_figures"]

_PASS, _FAIL = "#2a7ab0", "#d62728"


def _bins(x: np.ndarray, limit: float | None) -> tuple[np.ndarray, bool]:
    """Histogram bins covering the data and the limit; logarithmic if they span > 2 decades."""
    pts = x[np.isfinite(x)]
    if limit is not None:
        pts = np.append(pts, limit)
    if pts.size == 0:
        return np.linspace(0.0, 1.0, 11), False
    lo, hi = float(pts.min()), float(pts.max())
    n = int(np.clip(np.sqrt(x.size) * 2, 10, 60))
    if lo > 0 and hi / lo > 100:
        return np.geomspace(lo, hi * 1.0001, n + 1), True
    if hi == lo:
        hi = lo + (abs(lo) or 1.0) * 1e-3
    return np.linspace(lo, hi + (hi - lo) * 1e-6, n + 1), False


def metrics_figure(res: MonteCarloResult) -> Figure:
    """One histogram per metric (pointing error %, spin error, peak torque per axis,
    settling time when specified), passing and failing samples stacked, limit dashed."""
    m, spec = res.metrics, res.campaign.specification
    panels: list[tuple[str, np.ndarray, float | None]] = [
        ("max pointing error Psi% (%)", m.pointing_error_percent, spec.max_pointing_error_percent),
        ("max pointing error (deg)", m.pointing_error_deg, spec.max_pointing_error_deg),
        (f"max |e_omega3| after {spec.spin_error_after:g} s (rad/s)", m.spin_error, spec.max_spin_error),
    ]
    lim = spec.max_torque
    for i, a in enumerate("xyz"):
        panels.append((f"peak |torque_{a}| (N m)", m.torque[:, i], None if lim is None else lim[i]))
    if spec.max_settling_time is not None:
        label = f"settling time, Psi% <= {spec.settling_threshold_percent:g} % (s)"
        panels.append((label, m.settling_time, spec.max_settling_time))
    ncol = 3
    nrow = -(-len(panels) // ncol)
    fig = Figure(figsize=(4.2 * ncol, 3.2 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    ok = res.passed
    for ax, (label, x, limit) in zip(axes, panels, strict=False):
        bins, log = _bins(x, limit)
        fin = np.isfinite(x)
        ax.hist(
            [x[fin & ok], x[fin & ~ok]],
            bins=bins,
            stacked=True,
            color=[_PASS, _FAIL],
            label=["meets spec", "fails spec"],
        )
        if log:
            ax.set_xscale("log")
        if limit is not None:
            ax.axvline(limit, color="k", ls="--", lw=1.5, label=f"limit {limit:.3g}")
        off = int((~fin).sum())
        ax.set_xlabel(label + (f"; {off} not finite" if off else ""), fontsize=9)
        ax.set_ylabel("samples")
        ax.grid(True, alpha=0.3)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8)
    lo, hi = res.confidence_interval
    fig.suptitle(
        f"Monte Carlo, {res.samples} samples (seed {res.campaign.settings.seed}): "
        f"P(meets spec) = {res.probability:.3f}, 95 % Wilson [{lo:.3f}, {hi:.3f}]"
    )
    rates = ", ".join(f"{c} {r:.0%}" for c, r in res.pass_rates.items())
    set_caption(
        fig,
        f"{int(ok.sum())} of {res.samples} drawn vehicles meet the specification "
        f"(P = {res.probability:.3f}, 95 % interval {lo:.3f} to {hi:.3f}); per criterion: {rates}; "
        "each histogram shows a metric's spread against its dashed limit, failing samples in red.",
    )
    return fig


def _unit(column: str) -> str:
    """`` (unit)`` of a recorded column such as ``plant.inertia_moments[2]``."""
    from pdav.model.dispersions import PARAMETERS

    info = PARAMETERS.get(column.split("[", 1)[0])
    return f" ({info.unit})" if info is not None and info.unit != "1" else ""


def sensitivity_figure(res: MonteCarloResult) -> Figure:
    """The two dispersed values with the largest |Spearman rho| against the utilisation,
    one against the other, each sample coloured by pass/fail (one value: against the
    utilisation itself)."""
    rank = res.sensitivity
    cols = list(res.campaign.columns)
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    ok = res.passed
    if not rank:
        ax.text(0.5, 0.5, "no dispersed value varies with the outcome", ha="center", va="center")
        set_caption(
            fig, "No dispersed value varies together with the outcome, so there is no ranking to show."
        )
        return fig
    a = rank[0]
    xa = res.values[:, cols.index(a["parameter"])]
    if len(rank) >= 2:
        b = rank[1]
        yb = res.values[:, cols.index(b["parameter"])]
        ylabel = f"{b['parameter']}{_unit(b['parameter'])}, rho = {b['rho']:+.2f}"
    else:
        b, yb, ylabel = None, res.utilisation, "utilisation (max metric / limit)"
    ax.scatter(xa[ok], yb[ok], s=14, color=_PASS, label=f"meets spec ({int(ok.sum())})")
    ax.scatter(xa[~ok], yb[~ok], s=22, marker="x", color=_FAIL, label=f"fails spec ({int((~ok).sum())})")
    ax.set_xlabel(f"{a['parameter']}{_unit(a['parameter'])}, rho = {a['rho']:+.2f}")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=9)
    ax.set_title(
        (
            "The two most sensitive dispersed parameters"
            if b is not None
            else "The most sensitive dispersed parameter"
        )
        + " (Spearman rank correlation with utilisation)",
        fontsize=10,
    )
    second = f" and {b['parameter']} (rho {b['rho']:+.2f})" if b is not None else ""
    set_caption(
        fig,
        f"The outcome depends most on {a['parameter']} (Spearman rho {a['rho']:+.2f} with the "
        f"utilisation){second}; each dot is one drawn vehicle, red crosses fail the specification.",
    )
    return fig


def write_montecarlo_figures(res: MonteCarloResult, folder: str | Path) -> list[str]:
    """Write ``montecarlo_metrics.png`` and ``montecarlo_sensitivity.png``; returns the names."""
    folder = Path(folder)
    save_png(metrics_figure(res), folder / "montecarlo_metrics.png")
    save_png(sensitivity_figure(res), folder / "montecarlo_sensitivity.png")
    return ["montecarlo_metrics.png", "montecarlo_sensitivity.png"]
