"""The stability sweep's figure: frozen against true exponents over the spin, and the flow.

The shading marks the spins where the frozen analysis (the paper's eq:mat at one instant)
calls an equilibrium unstable while the nonlinear flow decays. Its edges are not grid points:
where the frozen largest real part changes sign between two grid spins, the edge is the
crossing itself. For the desired equilibrium that crossing is known in closed form,
``omega_d = sqrt(gamma Lambda / eta)`` (1020.6 rad/s for the paper's gains; the frozen
Re lambda_1 changes sign there), so it is computed from the gains in the dataset's attributes
rather than interpolated; elsewhere the sign change is interpolated linearly
(:func:`pdav.analysis.linear.stability.critical_spins`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from pdav.analysis.linear.stability import critical_spins
from pdav.plots._common import save_png, set_caption

__all__ = ["frozen_crossing", "false_instability_spans", "sweep_figure_mpl", "sweep_figure"]


def frozen_crossing(ds: xr.Dataset) -> float:
    """``sqrt(gamma Lambda / eta)`` (rad/s) from the sweep's gains: where the frozen analysis of
    the desired equilibrium turns unstable."""
    return math.sqrt(float(ds.attrs["gamma"]) * float(ds.attrs["Lambda"]) / float(ds.attrs["eta"]))


def _edge(ds: xr.Dataset, which: str, lo: float, hi: float) -> float | None:
    """The frozen sign change between the grid spins ``lo < hi`` (rad/s), if there is one."""
    if which == "desired":
        c = frozen_crossing(ds)
        if lo <= c <= hi:
            return c
    inside = [c for c in critical_spins(ds, which) if lo <= c <= hi]
    return inside[0] if inside else None


def false_instability_spans(ds: xr.Dataset, which: str = "desired") -> list[tuple[float, float]]:
    """Spin intervals (rad/s) where the frozen analysis predicts an instability the flow lacks.

    A run of grid spins flagged ``frozen_false_instability`` gives one interval; an end next to
    an unflagged grid spin where the frozen real part has the other sign is moved to the
    crossing (:func:`frozen_crossing` for the desired equilibrium, else linear interpolation);
    an end at the edge of the grid or next to a spin unflagged for another reason stays on the
    grid spin.
    """
    w = ds["omega_d"].values.astype(float)
    bad = ds["frozen_false_instability"].sel(equilibrium=which).values.astype(bool)
    spans = []
    k = 0
    while k < w.size:
        if not bad[k]:
            k += 1
            continue
        j = k
        while j + 1 < w.size and bad[j + 1]:
            j += 1
        lo = _edge(ds, which, w[k - 1], w[k]) if k > 0 else None
        hi = _edge(ds, which, w[j], w[j + 1]) if j + 1 < w.size else None
        spans.append((float(w[k] if lo is None else lo), float(w[j] if hi is None else hi)))
        k = j + 1
    return spans


def sweep_figure_mpl(ds: xr.Dataset) -> Figure:
    """The figure of :func:`sweep_figure`, with its caption attached."""
    w = ds["omega_d"].values
    fig = Figure(figsize=(11.5, 4.6), layout="constrained")
    axes = fig.subplots(1, 2)
    crossing = frozen_crossing(ds)
    texts = []
    for ax, which in zip(axes, ds["equilibrium"].values, strict=True):
        which = str(which)
        s = ds.sel(equilibrium=which)
        ax.plot(w, s["frozen_max_re"], "o-", color="tab:blue", label="frozen eq:mat (paper)")
        ax.plot(w, s["true_max_re"], "s-", color="tab:orange", label="true (body-frame autodiff)")
        ax.plot(w, s["nonlinear_rate"], "x", color="tab:green", ms=8, label="measured, nonlinear flow")
        if np.any(np.isfinite(s["floquet_max_re"].values)):
            ax.plot(w, s["floquet_max_re"], "+", color="tab:purple", ms=10, label="Floquet (monodromy)")
        spans = false_instability_spans(ds, which)
        for i, (lo, hi) in enumerate(spans):
            ax.axvspan(lo, hi, color="tab:red", alpha=0.12, lw=0,
                       label="frozen predicts an instability the flow lacks" if i == 0 else None)  # fmt: skip
        ax.axhline(0.0, color="k", lw=0.6)
        if which == "desired" and w.min() <= crossing <= w.max():
            ax.axvline(crossing, color="tab:red", ls="--", lw=0.9)
            ax.annotate(
                f"sqrt(gamma Lambda/eta)\n= {crossing:.1f} rad/s",
                (crossing, 0.0),
                textcoords="offset points",
                xytext=(8, -12),
                va="top",
                fontsize=8,
                color="tab:red",
            )
        for c in critical_spins(ds, which):
            if which == "desired" and abs(c - crossing) < np.max(np.diff(w), initial=0.0):
                continue  # the computed crossing above replaces the interpolated one
            ax.axvline(c, color="tab:blue", ls="--", lw=0.8)
            ax.annotate(f"frozen Re = 0 at {c:.0f} rad/s", (c, 0.0), textcoords="offset points",
                        xytext=(4, 6), fontsize=8, color="tab:blue")  # fmt: skip
        ax.set_xlabel("omega_d (rad/s)")
        ax.set_ylabel("largest Re of admissible exponents (1/s)")
        ax.set_title(f"{which} equilibrium", fontsize=10)
        ax.legend(fontsize=7.5, loc="best")
        ax.grid(alpha=0.3)
        if spans:
            sel = np.zeros(w.size, dtype=bool)
            for lo, hi in spans:
                sel |= (w >= lo) & (w <= hi)
            lo_r, hi_r = (
                np.nanmin(s["nonlinear_rate"].values[sel]),
                np.nanmax(s["nonlinear_rate"].values[sel]),
            )
            rates = f"{hi_r:.4g}" if f"{lo_r:.4g}" == f"{hi_r:.4g}" else f"{lo_r:.4g} to {hi_r:.4g}"
            texts.append(
                f"the frozen analysis calls the {which} equilibrium unstable for omega_d in "
                + ", ".join(f"[{lo:.1f}, {hi:.1f}]" for lo, hi in spans)
                + f" rad/s (shaded, from the crossing sqrt(gamma Lambda/eta) = {crossing:.1f} rad/s) "
                f"while the nonlinear flow decays there at a measured {rates} 1/s"
            )
    fig.suptitle(
        f"Frozen against true stability over the spin (Lambda = {ds.attrs['Lambda']:g}, "
        f"eta = {ds.attrs['eta']:g}, gamma = {ds.attrs['gamma']:g})",
        fontsize=10,
    )
    body = "; ".join(texts) if texts else "no spin of the grid has a frozen instability the flow lacks"
    return set_caption(fig, body[0].upper() + body[1:] + ".")


def sweep_figure(ds: xr.Dataset, path: str | Path) -> Path:
    """PNG: frozen vs true max real part (admissible modes) and the measured nonlinear rate,
    one panel per equilibrium, the false instabilities shaded from the computed crossing
    (folders created, caption embedded). Returns the path."""
    return save_png(sweep_figure_mpl(ds), path, dpi=120)
