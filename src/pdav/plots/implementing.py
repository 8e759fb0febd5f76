"""Figures of the hardware studies: the basin under a torque limit, Psi's spectrum with gyro noise."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pdav.analysis.flows.torque_basin import TorqueBasin
from pdav.analysis.sampled.saturation import NoiseEffect
from pdav.plots._common import save_png, set_caption

__all__ = ["torque_basin_figure", "write_torque_basin_figure", "noise_figure", "write_noise_figure"]


def torque_basin_figure(
    tb: TorqueBasin, manoeuvre_peak: float | None = None, manoeuvre_min: float | None = None
) -> Figure:
    """Fraction converged against the torque limit (largest axis, N m, log scale), with the
    exact lower bound (runs that never saturate) and, when given, the scenario manoeuvre's
    peak demand and the smallest limit it survives (N m, vertical lines)."""
    fig = Figure(figsize=(9.0, 4.8), layout="constrained")
    ax = fig.subplots()
    x = tb.limit_scale
    order = np.argsort(x)
    f, lo = tb.fraction_converged[order], tb.fraction_unsaturated[order]
    ax.plot(x[order], f, "o-", color="C0", lw=2, label="fraction converged (sampled loop)")
    ax.plot(
        x[order], lo, "s--", color="0.45", ms=4, label="never saturates and converges (exact lower bound)"
    )
    ax.axhline(tb.fraction_free, color="C2", ls=":", label=f"without a limit ({tb.fraction_free:.2f})")
    if manoeuvre_peak is not None:
        ax.axvline(
            manoeuvre_peak, color="C3", ls="-.", label=f"manoeuvre's peak demand {manoeuvre_peak:.3g} N m"
        )
    if manoeuvre_min is not None:
        ax.axvline(
            manoeuvre_min, color="C1", ls=(0, (1, 2)), label=f"manoeuvre fails below {manoeuvre_min:.3g} N m"
        )
    ax.set_xscale("log")
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel("torque limit, largest axis (N m)")
    ax.set_ylabel("fraction of initial attitudes")
    ax.set_title(
        f"Basin under a torque limit: {tb.points.shape[0]} attitudes on S^2, R_d = I held, sampled at "
        f"{tb.sample_rate_hz:.4g} Hz\nconverged: eq:dmet < {tb.tol:g} at t = {tb.horizon_s:.3g} s",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    full = x[tb.fraction_converged >= tb.fraction_free]
    half = x[tb.fraction_converged >= 0.5 * tb.fraction_free]
    need = (
        "every attitude that converges without a limit still does "
        + ("down to " if np.all(tb.fraction_converged[x >= full.min()] >= tb.fraction_free) else "at ")
        + f"{full.min():.3g} N m"
        if full.size
        else "no limit tried keeps all of them"
    )
    mid = (
        ""
        if half.size and full.size and half.min() == full.min()
        else f"at least half still do at {half.min():.3g} N m"
        if half.size
        else "fewer than half at every limit tried"
    )
    mono = "never rises" if tb.monotone else "is NOT monotone"
    peak = float(np.nanmax(tb.peak_demand))
    mark = ""
    if manoeuvre_peak is not None:
        k = int(np.argmin(np.abs(np.log(x / manoeuvre_peak))))
        mark = (
            f"; at about the manoeuvre's peak demand ({x[k]:.3g} N m) {tb.fraction_converged[k]:.0%} converge"
        )
    set_caption(
        fig,
        f"Large initial errors demand up to {peak:.3g} N m without a limit; {need}"
        f"{', ' + mid if mid else ''}{mark}; the fraction {mono} as the limit shrinks.",
    )
    return fig


def write_torque_basin_figure(tb: TorqueBasin, path: str | Path, **kwargs) -> Path:
    """:func:`torque_basin_figure` as a PNG at ``path``."""
    return save_png(torque_basin_figure(tb, **kwargs), path)


def noise_figure(ne: NoiseEffect) -> Figure:
    """Amplitude spectrum of Psi over the hold (log-log) for each gyro noise density, and the
    RMS pointing error (deg) against the density."""
    fig = Figure(figsize=(11.0, 4.6), layout="constrained")
    a, b = fig.subplots(1, 2, width_ratios=(2.2, 1.0))
    f = ne.freq_hz
    keep = f > 0.0
    silent = []
    for k, nd in enumerate(ne.densities):
        amp = ne.psi_spectrum[k][keep]
        if not np.all(np.isfinite(amp)):
            a.plot([], [], " ", label=f"{nd:g}: the loop diverges")
            continue
        if not np.any(amp > 0.0):
            silent.append(f"{nd:g}")  # Psi is exactly zero: nothing to draw on a log axis
            continue
        a.loglog(
            f[keep], np.where(amp > 0.0, amp, np.nan), lw=1, color=f"C{k}", label=f"{nd:g} rad/s/sqrt(Hz)"
        )
    if silent:
        a.plot([], [], " ", label=f"{', '.join(silent)}: Psi = 0 exactly")
    a.set_xlabel("f (Hz)")
    a.set_ylabel("amplitude of Psi (eq:psi, dimensionless)")
    a.set_title(f"Psi over the {ne.hold_s:g} s hold, sampled at {ne.sample_rate_hz:.4g} Hz (seed {ne.seed})")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=8, title="gyro noise density")
    pos = ne.densities > 0.0
    # an error of exactly 0 has no place on a log axis (and matplotlib warns about it)
    for y, style, label in ((ne.rms_deg, "o-", "RMS"), (ne.max_deg, "^--", "max")):
        show = pos & (y > 0.0)
        if show.any():
            b.loglog(ne.densities[show], y[show], style, label=label)
        else:
            b.plot([], [], " ", label=f"{label}: 0 at every density")
    if (~pos).any() and ne.rms_deg[~pos][0] > 0.0:
        b.axhline(float(ne.rms_deg[~pos][0]), color="0.5", ls=":", label="RMS without noise")
    b.set_xlabel("gyro noise density (rad/s/sqrt(Hz))")
    b.set_ylabel("pointing error (deg)")
    b.grid(True, which="both", alpha=0.3)
    b.legend(fontsize=8)
    top = int(np.argmax(ne.densities))
    slope = spec = ""
    if not np.all(np.isfinite(ne.max_deg)):
        bad = ", ".join(f"{d:g}" for d in ne.densities[~np.isfinite(ne.max_deg)])
        return set_caption(fig, f"The loop diverges (state not finite) with gyro noise {bad} rad/s/sqrt(Hz).")
    if pos.sum() >= 2:
        d, r = ne.densities[pos], ne.rms_deg[pos]
        lo, hi = int(np.argmin(d)), int(np.argmax(d))
        span = math.log(d[hi] / d[lo])
        rows = ne.psi_spectrum[pos]
        p_lo, p_hi = float(np.mean(rows[lo])), float(np.mean(rows[hi]))
        # a slope on log axes needs both ends above zero: a loop whose torque limit holds it
        # still (or a noise that never moves it) has an error of exactly 0 (issue 27, item 2)
        if r[lo] > 0.0 and r[hi] > 0.0:
            slope = f", growing as density^{math.log(r[hi] / r[lo]) / span:.2f}"
        if p_lo > 0.0 and p_hi > 0.0:
            spec = (
                f"; Psi's spectrum (Psi is about half the squared pointing angle) scales as "
                f"density^{math.log(p_hi / p_lo) / span:.2f}, its largest bin at "
                f"{float(f[int(np.argmax(rows[hi]))]):.3g} Hz"
            )
    if not np.any(ne.max_deg > 0.0):
        return set_caption(
            fig,
            "The pointing error over the hold is exactly 0 at every gyro noise density: the noisy "
            "commands never move the body (a torque limit or actuator that passes no torque does this).",
        )
    set_caption(
        fig,
        f"With {ne.densities[top]:g} rad/s/sqrt(Hz) of gyro noise the pointing error over the hold is "
        f"{ne.rms_deg[top]:.3g} deg RMS ({ne.max_deg[top]:.3g} deg max){slope}{spec}.",
    )
    return fig


def write_noise_figure(ne: NoiseEffect, path: str | Path) -> Path:
    """:func:`noise_figure` as a PNG at ``path``."""
    return save_png(noise_figure(ne), path)
